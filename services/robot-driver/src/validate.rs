//! Checks every trajectory gets before any backend sees it: joint names,
//! finite values, increasing time, position limits, a start at the
//! current position, gripper events in order, and the motion within the
//! joints' velocity, acceleration and jerk limits by the rule of
//! [`rummage_robot::dynamics::check_dynamics_from_rest`] (samples at most
//! 0.05 s apart while moving; divided differences, so no sampling hides
//! a limit; the arm is at rest before and after).

use crate::backend::JointLimits;
use rummage_msgs::robot::{GripperAction, JointState, JointTrajectory};
use rummage_robot::dynamics::{check_dynamics_from_rest, DynamicLimits};

/// Position tolerance for limits and continuity (rad or m).
pub const POSITION_TOL: f64 = 1e-3;
/// Velocity, acceleration and jerk limits may be exceeded by this factor
/// (rounding of times and positions).
pub const VELOCITY_SLACK: f64 = 1.05;

/// Validates `t` against the limits and the current state; the error says why.
pub fn validate(
    t: &JointTrajectory,
    limits: &JointLimits,
    current: &JointState,
) -> Result<(), String> {
    let n = limits.names.len();
    if t.joint_names != limits.names {
        return Err(format!(
            "joint names {:?} do not match the robot's {:?}",
            t.joint_names, limits.names
        ));
    }
    if t.points.is_empty() {
        return Err("trajectory has no points".into());
    }
    let mut prev_t = -1.0f64;
    for (i, p) in t.points.iter().enumerate() {
        if p.positions.len() != n {
            return Err(format!(
                "point {i} has {} positions, expected {n}",
                p.positions.len()
            ));
        }
        if !p.velocities.is_empty() && p.velocities.len() != n {
            return Err(format!(
                "point {i} has {} velocities, expected {n} or none",
                p.velocities.len()
            ));
        }
        if p.positions
            .iter()
            .chain(&p.velocities)
            .any(|v| !v.is_finite())
            || !p.time_from_start_s.is_finite()
        {
            return Err(format!("point {i} has a non-finite value"));
        }
        if p.time_from_start_s < prev_t
            || (i > 0 && p.time_from_start_s == prev_t && p.positions != t.points[i - 1].positions)
        {
            return Err(format!(
                "point {i}: time {} does not increase",
                p.time_from_start_s
            ));
        }
        for j in 0..n {
            let q = p.positions[j];
            if q < limits.lower[j] - POSITION_TOL || q > limits.upper[j] + POSITION_TOL {
                return Err(format!(
                    "point {i}: joint {} at {q:.4} is outside [{:.4}, {:.4}]",
                    limits.names[j], limits.lower[j], limits.upper[j]
                ));
            }
            if let Some(v) = p.velocities.get(j) {
                if v.abs() > limits.velocity[j] * VELOCITY_SLACK {
                    return Err(format!(
                        "point {i}: joint {} velocity {v:.3} exceeds {:.3}",
                        limits.names[j], limits.velocity[j]
                    ));
                }
            }
        }
        prev_t = p.time_from_start_s;
    }
    let times: Vec<f64> = t.points.iter().map(|p| p.time_from_start_s).collect();
    let positions: Vec<&[f64]> = t.points.iter().map(|p| p.positions.as_slice()).collect();
    let dynamic = DynamicLimits {
        velocity: limits.velocity.clone(),
        acceleration: limits.acceleration.clone(),
        jerk: limits.jerk.clone(),
    };
    check_dynamics_from_rest(&times, &positions, &dynamic, VELOCITY_SLACK).map_err(|e| {
        let name = |j: usize| limits.names.get(j).cloned().unwrap_or_default();
        use rummage_robot::dynamics::DynamicsViolation as V;
        match &e {
            V::Exceeds { joint, .. } | V::NoTime { joint, .. } => {
                format!("{e} (joint {}); faster than the robot allows", name(*joint))
            }
            V::SparseSamples { .. } => e.to_string(),
        }
    })?;
    if current.positions.len() == n {
        for j in 0..n {
            let d = (t.points[0].positions[j] - current.positions[j]).abs();
            if d > POSITION_TOL * 10.0 {
                return Err(format!(
                    "trajectory starts {d:.4} away from the current position of joint {}",
                    limits.names[j]
                ));
            }
        }
    }
    let mut held = current.held;
    let mut last = 0u32;
    for e in &t.events {
        if e.at_point as usize >= t.points.len() || e.at_point < last {
            return Err(format!(
                "gripper event at point {} is out of order or range",
                e.at_point
            ));
        }
        last = e.at_point;
        match &e.action {
            GripperAction::Attach {
                object,
                tool_to_object,
            } => {
                if let Some(h) = held {
                    return Err(format!("attach {object} while already holding {h}"));
                }
                if !tool_to_object.is_valid() {
                    return Err(format!("attach {object}: invalid grasp transform"));
                }
                held = Some(*object);
            }
            GripperAction::Detach { object } => {
                if held != Some(*object) {
                    return Err(format!("detach {object} which is not held"));
                }
                held = None;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_msgs::robot::{GripperEvent, TrajectoryPoint};
    use rummage_msgs::ObjectId;

    fn limits() -> JointLimits {
        JointLimits {
            names: vec!["a".into(), "b".into()],
            lower: vec![-1.0; 2],
            upper: vec![1.0; 2],
            velocity: vec![1.0; 2],
            acceleration: vec![2.0; 2],
            jerk: vec![20.0; 2],
        }
    }

    fn pt(q: [f64; 2], t: f64) -> TrajectoryPoint {
        TrajectoryPoint {
            positions: q.to_vec(),
            velocities: vec![],
            time_from_start_s: t,
        }
    }

    fn traj(points: Vec<TrajectoryPoint>) -> JointTrajectory {
        JointTrajectory {
            joint_names: vec!["a".into(), "b".into()],
            points,
            events: vec![],
        }
    }

    fn state() -> JointState {
        JointState {
            positions: vec![0.0, 0.0],
            names: vec!["a".into(), "b".into()],
            ..Default::default()
        }
    }

    /// Joints a and b moving `d` and `−d` from rest to rest in `secs`
    /// (minimum jerk), sampled every 20 ms.
    fn smooth(d: f64, secs: f64) -> JointTrajectory {
        traj(
            rummage_robot::dynamics::min_jerk_samples(&[0.0, 0.0], &[d, -d], secs)
                .into_iter()
                .map(|(t, q)| pt([q[0], q[1]], t))
                .collect(),
        )
    }

    #[test]
    fn accepts_a_good_trajectory() {
        assert_eq!(validate(&smooth(0.5, 2.0), &limits(), &state()), Ok(()));
    }

    #[test]
    fn a_path_of_sub_milliradian_steps_at_near_zero_time_is_too_fast() {
        // 0.9 mrad per step, 1 µs apart: 0.09 rad in 0.1 ms.
        let points = (0..=100)
            .map(|k| pt([k as f64 * 0.0009, 0.0], k as f64 * 1e-6))
            .collect();
        let e = validate(&traj(points), &limits(), &state()).unwrap_err();
        assert!(e.contains("faster"), "{e}");
        // The same distance, smoothly in 2 s, passes; in 0.2 s it is too
        // fast, too, however finely it is sampled.
        assert_eq!(validate(&smooth(0.09, 2.0), &limits(), &state()), Ok(()));
        let mut quick = smooth(0.09, 0.2);
        assert!(validate(&quick, &limits(), &state()).is_err());
        // Cut into 0.1 ms samples: still too fast.
        let fine: Vec<TrajectoryPoint> = (0..=2000)
            .map(|k| {
                let x = k as f64 / 2000.0;
                let f = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x) * 0.09;
                pt([f, -f], 0.2 * x)
            })
            .collect();
        quick.points = fine;
        let e = validate(&quick, &limits(), &state()).unwrap_err();
        assert!(e.contains("acceleration") || e.contains("jerk"), "{e}");
    }

    #[test]
    fn refuses_bad_ones_with_reasons() {
        let l = limits();
        let s = state();
        let cases = [
            (
                traj(vec![pt([0.0, 0.0], 0.0), pt([1.5, 0.0], 2.0)]),
                "outside",
            ),
            (
                traj(vec![pt([0.0, 0.0], 0.0), pt([0.9, 0.0], 0.1)]),
                "faster",
            ),
            (traj(vec![pt([0.0, f64::NAN], 0.0)]), "non-finite"),
            (traj(vec![pt([0.3, 0.0], 0.0)]), "starts"),
            (
                traj(vec![pt([0.0, 0.0], 1.0), pt([0.1, 0.0], 0.5)]),
                "increase",
            ),
            (traj(vec![]), "no points"),
        ];
        for (t, why) in cases {
            let e = validate(&t, &l, &s).unwrap_err();
            assert!(e.contains(why), "{e} should say {why}");
        }
        let mut t = traj(vec![pt([0.0, 0.0], 0.0)]);
        t.joint_names = vec!["x".into(), "b".into()];
        assert!(validate(&t, &l, &s).unwrap_err().contains("joint names"));
        let mut t = traj(vec![pt([0.0, 0.0], 0.0)]);
        t.events = vec![GripperEvent {
            at_point: 0,
            action: GripperAction::Detach {
                object: ObjectId(3),
            },
        }];
        assert!(validate(&t, &l, &s).unwrap_err().contains("not held"));
        t.events[0].at_point = 5;
        assert!(validate(&t, &l, &s).unwrap_err().contains("range"));
    }
}
