//! Checks every trajectory gets before any backend sees it.

use crate::backend::JointLimits;
use rummage_msgs::robot::{GripperAction, JointState, JointTrajectory};

/// Position tolerance for limits and continuity (rad or m).
pub const POSITION_TOL: f64 = 1e-3;
/// Velocity limits may be exceeded by this factor (finite-difference slack).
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
        if i > 0 {
            let a = &t.points[i - 1];
            let dt = p.time_from_start_s - a.time_from_start_s;
            for j in 0..n {
                let dq = (p.positions[j] - a.positions[j]).abs();
                if dq > POSITION_TOL && (dt <= 0.0 || dq / dt > limits.velocity[j] * VELOCITY_SLACK)
                {
                    return Err(format!(
                        "segment {}→{i}: joint {} moves {dq:.4} in {dt:.4} s, faster than {:.3}/s",
                        i - 1,
                        limits.names[j],
                        limits.velocity[j]
                    ));
                }
            }
        }
        prev_t = p.time_from_start_s;
    }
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

    #[test]
    fn accepts_a_good_trajectory() {
        assert_eq!(
            validate(
                &traj(vec![pt([0.0, 0.0], 0.0), pt([0.5, -0.5], 1.0)]),
                &limits(),
                &state()
            ),
            Ok(())
        );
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
