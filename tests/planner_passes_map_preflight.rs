//! Every pick the motion planner plans passes the robot driver's map
//! pre-flight against the map it was planned with: the two apply one set
//! of obstacle rules, and the driver reads the segment roles (approach,
//! lift, put-down, retreat) off the trajectory itself.

use rummage_motion_planner::{Planner, PlannerConfig, PlanningScene};
use rummage_msgs::motion::{PlanGoal, PlanOutcome, PlanRequest, PlanResolution};
use rummage_msgs::robot::GripperAction;
use rummage_robot::collision::{CollisionConfig, CollisionModel};
use rummage_robot::RobotModel;
use rummage_robot_driver::MapCheck;
use rummage_scene::synthetic::{
    paper_grid, perceived_objects, voxel_map, TruthObject, PAPER_CAMERA,
};
use rummage_sim::{generate, GenerateOptions};

#[test]
fn planned_picks_pass_the_drivers_map_preflight() {
    let mut planned = 0;
    let mut own_shadow = 0;
    for seed in [1u64, 3] {
        let sim = generate(&GenerateOptions {
            objects: 8,
            seed,
            ..Default::default()
        })
        .unwrap();
        let truth: Vec<TruthObject> = sim
            .objects
            .iter()
            .map(|o| TruthObject {
                id: o.id,
                model: o.model,
                shape: sim.shape_of(o),
                pose: o.pose,
            })
            .collect();
        let library = sim.library();
        let objects = perceived_objects(&truth, 1);
        let map = voxel_map(&truth, paper_grid(), PAPER_CAMERA, 1, 1);
        let cfg = PlannerConfig::default();
        let scene =
            PlanningScene::build(&library, &objects, Some(&map), &cfg.scene_rules()).unwrap();
        let planner = Planner::new(cfg.clone());
        let robot = RobotModel::default_sda10f();
        for o in &truth {
            let req = PlanRequest {
                request_id: o.id.0 as u64,
                map_version: 1,
                objects_version: 1,
                start: robot.home().to_vec(),
                held: None,
                goal: PlanGoal::Pick { object: o.id },
                resolution: PlanResolution::default(),
                seed,
                budget_ms: 0,
                strict_unseen: false,
            };
            let PlanOutcome::Planned(s) = planner.plan(&scene, &req) else {
                continue;
            };
            planned += 1;
            let mut check = MapCheck::new(
                cfg.scene_rules(),
                CollisionModel::new(robot.clone(), CollisionConfig::default()),
                library.clone(),
            );
            check.observe_objects(objects.clone());
            check.observe_map(map.clone());
            let t = &s.trajectory;
            let cleared = check.check(t, 1);
            if let Ok(c) = &cleared {
                own_shadow += usize::from(c.own_shadow_segments > 0);
            }
            if let Err(e) = cleared {
                let at = t
                    .events
                    .iter()
                    .find(|e| matches!(e.action, GripperAction::Attach { .. }))
                    .map_or(0, |e| e.at_point as usize);
                let tool: Vec<String> = t.points
                    [at.saturating_sub(2)..(at + 60).min(t.points.len())]
                    .iter()
                    .map(|p| {
                        let v = robot.tool_pose(&p.positions).translation.vector;
                        format!("({:.4},{:.4},{:.4})", v.x, v.y, v.z)
                    })
                    .collect();
                panic!(
                    "seed {seed} pick {}: {e}\nattach at {at}; tool from {}: {}",
                    o.id,
                    at.saturating_sub(2),
                    tool.join(" ")
                );
            }
        }
    }
    assert!(planned >= 8, "only {planned} picks planned");
    // The far finger of a grasp passes behind the object, where the
    // camera sees nothing: the clearance says which picks need that.
    assert!(own_shadow > 0, "no pick relied on the own-shadow allowance");
    eprintln!("{own_shadow} of {planned} picks rely on the own-shadow allowance");
}
