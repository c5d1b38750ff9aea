//! The task planner over the real perception, mapping, motion-planner and
//! simulator libraries, in one process (no Zenoh).

use rummage::inprocess::{InProcessCell, InProcessConfig};
use rummage_msgs::task::{Algorithm, TargetSpec, TaskRequest};
use rummage_sim::{generate, GenerateOptions};
use rummage_task_planner::config::PlannerConfig;

fn run(
    objects: usize,
    seed: u64,
    algorithm: Algorithm,
) -> (
    rummage_task_planner::TaskOutcome,
    rummage_msgs::robot::DriverStats,
) {
    let scene = generate(&GenerateOptions {
        objects,
        seed,
        ..Default::default()
    })
    .unwrap();
    let mut cell = InProcessCell::new(
        scene,
        InProcessConfig {
            workers: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let req = TaskRequest {
        target: TargetSpec::Name("target".into()),
        algorithm: Some(algorithm),
        seed: Some(seed),
        time_limit_s: Some(120.0),
    };
    let cfg = PlannerConfig::default();
    let out = rummage_task_planner::run(&mut cell, &req, &cfg, &mut |_, msg| eprintln!("  {msg}"));
    (out, cell.stats())
}

#[test]
fn rc_heuristic_on_a_small_scene() {
    let (out, stats) = run(6, 1, Algorithm::RcHeuristic);
    eprintln!(
        "outcome: success={} failure={:?} actions={} stats={stats:?}",
        out.success, out.failure, out.actions_executed
    );
    assert_eq!(stats.collisions, 0);
    assert_eq!(stats.refusals, 0);
}

/// Diagnostic: grasp reports of every perceived object of a sensed scene.
#[test]
#[ignore]
fn grasp_report_diagnostic() {
    use rummage_msgs::motion::{PlanGoal, PlanOutcome, PlanRequest, PlanResolution};
    use rummage_task_planner::cell::Cell;
    for seed in 0..3u64 {
        let scene = generate(&GenerateOptions {
            objects: 8,
            seed,
            ..Default::default()
        })
        .unwrap();
        let mut cell = InProcessCell::new(
            scene,
            InProcessConfig {
                workers: 2,
                ..Default::default()
            },
        )
        .unwrap();
        let obs = cell.sense().unwrap();
        let reqs: Vec<PlanRequest> = obs
            .objects
            .objects
            .iter()
            .map(|o| PlanRequest {
                request_id: o.id.0 as u64,
                map_version: obs.map.version,
                objects_version: obs.objects.version,
                start: obs.joints.positions.clone(),
                held: None,
                goal: PlanGoal::GraspCheck { object: o.id },
                resolution: PlanResolution::default(),
                seed: 1,
                budget_ms: 2000,
            })
            .collect();
        for r in cell.plan(reqs) {
            match r.unwrap().outcome {
                PlanOutcome::Planned(s) => eprintln!("seed {seed}: {:?}", s.grasp_report),
                PlanOutcome::Failed(f) => eprintln!("seed {seed}: failed {f:?}"),
            }
        }
    }
}
