//! Robot self-filtering for depth-only frames: the mask computed from the
//! robot model and joint state matches the robot's true pixels.

use rummage::serve::perception::robot_mask;
use rummage_msgs::robot::{ExecuteOutcome, ExecuteRequest, JointTrajectory, TrajectoryPoint};
use rummage_msgs::sensor::LABEL_ROBOT;
use rummage_robot::collision::CollisionModel;
use rummage_robot::RobotModel;
use rummage_robot_driver::{Driver, MapCheck, RobotBackend, SimBackend};
use rummage_scene::synthetic::paper_grid;
use rummage_scene::SceneRules;
use rummage_sim::{generate, GenerateOptions};

#[test]
fn mask_matches_the_robots_pixels() {
    let scene = generate(&GenerateOptions {
        objects: 6,
        seed: 3,
        ..Default::default()
    })
    .unwrap();
    let robot = RobotModel::default_sda10f();
    let check = MapCheck::new(
        SceneRules::default(),
        CollisionModel::new(robot.clone(), Default::default()),
        scene.library(),
    );
    let mut d = Driver::new(SimBackend::new(scene, robot.clone()), check);
    // Move the arm into the camera's view: the first of a few joint-space
    // moves from home that the driver accepts and that shows enough robot.
    let js = d.backend().joint_state();
    let mut found = None;
    'search: for j1 in [-0.4, -0.8, -1.2, 0.4] {
        for j2 in [0.0, -0.3, 0.3] {
            let mut q = js.positions.clone();
            q[0] += j1;
            q[1] += j2;
            let t = JointTrajectory {
                joint_names: js.names.clone(),
                points: rummage_robot::dynamics::min_jerk_samples(
                    &d.backend().joint_state().positions,
                    &q,
                    10.0,
                )
                .into_iter()
                .map(|(t, positions)| TrajectoryPoint {
                    positions,
                    velocities: vec![],
                    time_from_start_s: t,
                })
                .collect(),
                events: vec![],
            };
            let id = format!("m{j1}{j2}");
            // A map that agrees with the truth, for the map pre-flight.
            let version = d.map_check().map_version().unwrap_or(0) + 1;
            let (objects, map) = d.backend().perfect_view(paper_grid(), version);
            d.map_check_mut().observe_objects(objects);
            d.map_check_mut().observe_map(map);
            let r = d.execute(&ExecuteRequest {
                action_id: id.clone(),
                description: id,
                trajectory: t,
                map_version: 0,
            });
            if r.outcome != ExecuteOutcome::Executed {
                continue;
            }
            let mut frame = d.backend_mut().capture(true).unwrap();
            let truth: Vec<bool> = frame
                .segmentation
                .take()
                .unwrap()
                .iter()
                .map(|&l| l == LABEL_ROBOT)
                .collect();
            if truth.iter().filter(|&&b| b).count() > 300 {
                found = Some((q, frame, truth));
                break 'search;
            }
        }
    }
    let (q, frame, truth) = found.expect("some accepted move brings the arm into view");
    let robot_px = truth.iter().filter(|&&b| b).count();
    let mask = robot_mask(&robot, &q, &frame);
    let both = mask.iter().zip(&truth).filter(|(a, b)| **a && **b).count();
    let precision = both as f64 / mask.iter().filter(|&&b| b).count().max(1) as f64;
    let recall = both as f64 / robot_px as f64;
    assert!(
        precision > 0.97 && recall > 0.97,
        "precision {precision:.3} recall {recall:.3}"
    );
}
