//! The IK reach bound: sound for every configuration, tight for the
//! SDA10F, and refusing only targets that IK cannot meet.

use super::kinematics::models;
use crate::ik::{IkConfig, IkError, IkTarget};
use crate::rng::SplitMix64;
use crate::RobotModel;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// The wrist centre in the tool frame and the shoulder in the world.
fn ends(m: &RobotModel) -> (Point3<f64>, Point3<f64>, f64) {
    let rb = m.reach_bound().expect("a revolute chain has a reach bound");
    let c_tool = m.tool_offset().inverse_transform_point(&rb.wrist_in_tip);
    (c_tool, m.base_pose() * rb.shoulder_in_root, rb.reach)
}

#[test]
fn the_sda10f_wrist_centre_is_its_spherical_wrist_and_reaches_0_72_m() {
    let m = RobotModel::default_sda10f();
    let rb = m.reach_bound().unwrap();
    assert_eq!(rb.wrist_joints, 3);
    assert!((rb.reach - 0.72).abs() < 1e-9, "{}", rb.reach);
    let (c_tool, shoulder, _) = ends(&m);
    // 0.155 m wrist → flange, 0.135 m flange → grasp centre, along tool z.
    assert!(
        (c_tool.coords - Vector3::new(0.0, 0.0, -0.29)).norm() < 1e-9,
        "{c_tool}"
    );
    // The arm stretched along −y at zero: wrist centre 0.72 m from the shoulder.
    let c = m.tool_pose(&[0.0; 7]) * c_tool;
    assert!(((c - shoulder).norm() - 0.72).abs() < 1e-9);
}

#[test]
fn no_configuration_carries_the_wrist_centre_beyond_the_reach() {
    for m in models() {
        let (c_tool, shoulder, reach) = ends(&m);
        let mut rng = SplitMix64::new(3);
        let mut far: f64 = 0.0;
        for _ in 0..5000 {
            let q = m.random_config(&mut rng);
            let d = (m.tool_pose(&q) * c_tool - shoulder).norm();
            assert!(d <= reach + 1e-9, "{d} > {reach} at {q:?}");
            far = far.max(d);
        }
        // Not vacuous: random configurations come close to it.
        assert!(far > 0.85 * reach, "{far} vs {reach}");
    }
}

/// A random unit quaternion.
fn random_rotation(rng: &mut SplitMix64) -> UnitQuaternion<f64> {
    let mut r = || rng.next_f64() * 2.0 - 1.0;
    UnitQuaternion::from_scaled_axis(Vector3::new(r(), r(), r()) * 3.0)
}

#[test]
fn ik_refuses_only_targets_it_cannot_meet_and_otherwise_answers_as_before() {
    for m in models() {
        let (c_tool, shoulder, reach) = ends(&m);
        let on = IkConfig {
            max_attempts: 3,
            max_iterations: 120,
            ..IkConfig::default()
        };
        let off = IkConfig {
            reach_check: false,
            ..on.clone()
        };
        let mut rng = SplitMix64::new(17);
        let (mut refused, mut solved) = (0, 0);
        for k in 0..300 {
            // Wrist centres from well inside to just beyond the reach.
            let rot = random_rotation(&mut rng);
            let dir = Vector3::new(
                rng.next_f64() - 0.5,
                rng.next_f64() - 0.5,
                rng.next_f64() - 0.5,
            )
            .normalize();
            let dist = reach * (0.6 + 0.5 * rng.next_f64());
            let c = shoulder + dir * dist;
            let tool =
                Isometry3::from_parts(Translation3::from(c.coords - rot * c_tool.coords), rot);
            let target = if k % 2 == 0 {
                IkTarget::pose(tool)
            } else {
                IkTarget::free_z(tool)
            };
            let with = m.solve_ik(&target, None, &on);
            let without = m.solve_ik(&target, None, &off);
            match with {
                Err(IkError::OutOfReach { excess, .. }) => {
                    refused += 1;
                    assert!(excess > 0.0 && dist > reach);
                    assert!(without.is_err(), "refused a target IK meets: {without:?}");
                }
                other => {
                    assert_eq!(other, without);
                    solved += other.is_ok() as usize;
                }
            }
        }
        assert!(
            refused > 30 && solved > 10,
            "refused {refused}, solved {solved}"
        );
        // Poses the arm does reach are never refused, even at full stretch.
        let mut rng = SplitMix64::new(5);
        for _ in 0..300 {
            let q = m.random_config(&mut rng);
            let target = IkTarget::pose(m.tool_pose(&q));
            assert!(!matches!(
                m.solve_ik(&target, Some(&q), &on),
                Err(IkError::OutOfReach { .. })
            ));
        }
        let stretched = IkTarget::pose(m.tool_pose(&vec![0.0; m.dof()]));
        assert!(m.solve_ik(&stretched, None, &on).is_ok() || m.dof() != 7);
    }
}
