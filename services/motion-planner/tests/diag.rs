//! Diagnostics (run with `--ignored --nocapture`).

mod common;

use common::*;
use rummage_msgs::motion::{PlanGoal, PlanOutcome};
use std::time::Instant;

#[test]
#[ignore]
fn print_pick_outcomes() {
    let pl = planner();
    for seed in [5u64, 11, 21] {
        let t = Instant::now();
        let p = problem(seed, 14);
        eprintln!(
            "scene {seed}: {} objects, {} blocked voxels, built in {:.1} ms",
            p.scene.objects().len(),
            p.scene.blocked_voxels(),
            t.elapsed().as_secs_f64() * 1e3
        );
        for o in p.scene.objects() {
            let (gc, _) =
                pl.plan_with_stats(&p.scene, &request(PlanGoal::GraspCheck { object: o.id }, 1));
            let rep = match gc {
                PlanOutcome::Planned(s) => s.grasp_report.unwrap(),
                PlanOutcome::Failed(f) => panic!("{f:?}"),
            };
            let (out, st) =
                pl.plan_with_stats(&p.scene, &request(PlanGoal::Pick { object: o.id }, 1));
            let what = match out {
                PlanOutcome::Planned(s) => format!("planned {} points", s.trajectory.points.len()),
                PlanOutcome::Failed(f) => format!("{f:?}"),
            };
            eprintln!(
                "  {} {:?}: total {} ik {} feasible {} env {} by {:?} | {:.2} ms (ik {:.2} ms, {} ik, verify {:.2} ms, rrt {} mc {} cc {}) {}",
                o.id, o.shape, rep.total, rep.with_ik, rep.feasible, rep.blocked_by_environment,
                rep.blocked_by.iter().map(|b| (b.object.0, b.grasps)).collect::<Vec<_>>(),
                st.total_s * 1e3, st.ik_s * 1e3, st.ik_calls, st.verify_s * 1e3, st.rrt_iterations, st.motion_checks, st.config_checks, what
            );
        }
    }
}

#[test]
#[ignore]
fn print_grasp_contacts() {
    use rummage_motion_planner::{enumerate_grasps, GraspGeometry, PlannerConfig};
    use rummage_robot::collision::CheckOptions;
    use rummage_robot::{IkConfig, IkTarget};
    let p = problem(5, 14);
    let cm = cm();
    let m = cm.model();
    let env = p.scene.environment();
    for o in p.scene.objects().iter().take(3) {
        let gs = enumerate_grasps(
            &o.shape,
            &o.pose,
            &Default::default(),
            &GraspGeometry::from_config(&PlannerConfig::default()),
        );
        for g in &gs {
            let Ok(sol) = m.solve_ik(
                &IkTarget::pose(g.grasp),
                Some(&rummage_robot::sda10f::START_CONFIG),
                &IkConfig::default(),
            ) else {
                continue;
            };
            let all = CheckOptions {
                all_contacts: true,
                exemptions: vec![rummage_robot::collision::Exemption {
                    object: o.id.0,
                    scope: rummage_robot::collision::ExemptScope::Fingers,
                }],
                ..Default::default()
            };
            let r = cm.check_config(env, &sol.q, &all);
            let ex = cm.exact_check_config(env, &sol.q, &all);
            let mut d = r.describe(m);
            d.sort();
            d.dedup();
            let mut e = ex.describe(m);
            e.sort();
            e.dedup();
            eprintln!(
                "{} grasp {} {:?} q={:.2?}\n   fast: {:?}\n   exact: {:?}",
                o.id, g.index, g.kind, sol.q, d, e
            );
        }
    }
    for l in 0..m.link_count() {
        let (c, r) = cm.spheres().link_bound(l);
        eprintln!(
            "link {} spheres {} bound r {:.3} at {:?}",
            m.link_name(l),
            cm.spheres().link_spheres(l).len(),
            r,
            c
        );
    }
}

#[test]
#[ignore]
fn print_place_failures() {
    use rummage_msgs::motion::HeldObject;
    let p = problem(11, 14);
    let pl = planner();
    for o in p.scene.objects() {
        let PlanOutcome::Planned(s) =
            pl.plan(&p.scene, &request(PlanGoal::Pick { object: o.id }, 7))
        else {
            continue;
        };
        let mut r = request(
            PlanGoal::Place {
                object: o.id,
                candidates: vec![rummage_geom::Pose::from_isometry(&o.pose)],
                keep_reachable: vec![],
            },
            9,
        );
        r.start = s.trajectory.points.last().unwrap().positions.clone();
        r.held = Some(HeldObject {
            object: o.id,
            tool_to_object: s.grasp.unwrap(),
            shape: None,
        });
        let (out, st) = pl.plan_with_stats(&p.scene, &r);
        let h = rummage_motion_planner::HeldSpec {
            id: o.id,
            shape: o.shape,
            tool_to_object: s.grasp.unwrap().to_isometry(),
        };
        let rep = cm().check_config(
            p.scene.environment(),
            &r.start,
            &rummage_robot::collision::CheckOptions {
                held: Some(h.full()),
                all_contacts: true,
                ..Default::default()
            },
        );
        eprintln!(
            "{}: {:?} {:?}\n  start contacts {:?}",
            o.id,
            out,
            st,
            rep.describe(cm().model())
        );
    }
}

/// `bench_motion` on generated 14-object scenes (prints the JSON figures).
#[test]
#[ignore]
fn bench_figures() {
    use rummage_motion_planner::synthetic::{
        paper_grid, perceived_objects, voxel_map, PAPER_CAMERA,
    };
    use rummage_motion_planner::{bench_motion, MotionProblem};
    let problems: Vec<MotionProblem> = (0..6u64)
        .map(|seed| {
            let sim = rummage_sim::generate(&rummage_sim::GenerateOptions {
                objects: 14,
                seed: 300 + seed,
                ..Default::default()
            })
            .unwrap();
            let truth = truth_of(&sim);
            MotionProblem {
                library: sim.library(),
                objects: perceived_objects(&truth, 1),
                map: voxel_map(&truth, paper_grid(), PAPER_CAMERA, 1, 1),
                start: rummage_robot::sda10f::START_CONFIG.to_vec(),
            }
        })
        .collect();
    let f = bench_motion(&planner(), &problems, Default::default(), 1);
    eprintln!("{}", serde_json::to_string_pretty(&f).unwrap());
}
