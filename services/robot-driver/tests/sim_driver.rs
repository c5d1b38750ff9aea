//! The driver over the simulator backend.

use rummage_msgs::robot::{ExecuteOutcome, ExecuteRequest, JointTrajectory, TrajectoryPoint};
use rummage_msgs::sensor::LABEL_ROBOT;
use rummage_robot::RobotModel;
use rummage_robot_driver::{Driver, RobotBackend, SimBackend};
use rummage_sim::{generate, GenerateOptions};

fn driver() -> Driver<SimBackend> {
    let scene = generate(&GenerateOptions {
        objects: 8,
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    Driver::new(SimBackend::new(scene, RobotModel::default_sda10f()))
}

fn traj(d: &Driver<SimBackend>, to: &[f64], seconds: f64) -> JointTrajectory {
    let js = d.backend().joint_state();
    JointTrajectory {
        joint_names: js.names.clone(),
        points: vec![
            TrajectoryPoint {
                positions: js.positions.clone(),
                velocities: vec![],
                time_from_start_s: 0.0,
            },
            TrajectoryPoint {
                positions: to.to_vec(),
                velocities: vec![],
                time_from_start_s: seconds,
            },
        ],
        events: vec![],
    }
}

fn req(id: &str, t: JointTrajectory) -> ExecuteRequest {
    ExecuteRequest {
        action_id: id.into(),
        description: id.into(),
        trajectory: t,
    }
}

#[test]
fn frames_show_the_scene_and_validate() {
    let mut d = driver();
    let f = d.backend_mut().capture(true).unwrap();
    f.validate().unwrap();
    let seg = f.segmentation.as_ref().unwrap();
    // The table and objects are in view; the arm at home does not hide the workspace centre.
    let centre =
        seg[(f.intrinsics.height / 2 * f.intrinsics.width + f.intrinsics.width / 2) as usize];
    assert_ne!(centre, LABEL_ROBOT);
    if let Ok(dir) = std::env::var("RUMMAGE_DUMP_DIR") {
        let rgb = f.color.clone().unwrap();
        let mut ppm =
            format!("P6 {} {} 255\n", f.intrinsics.width, f.intrinsics.height).into_bytes();
        ppm.extend_from_slice(&rgb);
        std::fs::write(format!("{dir}/driver_view.ppm"), ppm).unwrap();
    }
}

#[test]
fn executes_safe_motion_refuses_unsafe_and_is_idempotent() {
    let mut d = driver();
    let home = d.backend().joint_state().positions;
    let mut small = home.clone();
    small[0] += 0.1;
    let r = d.execute(&req("a1", traj(&d, &small, 1.0)));
    assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
    assert!((d.backend().joint_state().positions[0] - small[0]).abs() < 1e-12);
    // Repeating the id returns the first result and does not move again.
    let again = d.execute(&req("a1", traj(&d, &home, 1.0)));
    assert_eq!(again, r);
    assert!((d.backend().joint_state().positions[0] - small[0]).abs() < 1e-12);
    // Too fast: refused, nothing moves.
    let mut far = small.clone();
    far[1] += 1.0;
    let r = d.execute(&req("a2", traj(&d, &far, 0.01)));
    assert!(
        matches!(r.outcome, ExecuteOutcome::Refused { ref reason } if reason.contains("faster")),
        "{:?}",
        r.outcome
    );
    assert_eq!(d.backend().joint_state().positions, small);
    assert_eq!(d.stats().refusals, 1);
    assert_eq!(d.stats().executed, 1);
}

#[test]
fn motion_into_the_table_is_refused_as_a_collision() {
    let mut d = driver();
    let robot = RobotModel::default_sda10f();
    // IK to a tool pose 5 cm inside the table top.
    let start = d.backend().joint_state().positions;
    let target = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(0.85, 0.0, 0.85),
        nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    );
    let q = robot
        .solve_ik(
            &rummage_robot::ik::IkTarget::pose(target),
            Some(&start),
            &Default::default(),
        )
        .expect("reachable below the table top");
    let r = d.execute(&req("into-table", traj(&d, &q.q, 20.0)));
    match r.outcome {
        ExecuteOutcome::Refused { reason } => assert!(reason.contains("collide"), "{reason}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(d.backend().joint_state().positions, start);
    assert_eq!(d.stats().collisions, 1);
}
