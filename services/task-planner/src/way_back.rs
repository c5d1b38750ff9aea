//! The way back: an executed pick (and lift) replayed in reverse.
//!
//! MoveOrPlaceback lifts an object out of the camera's view. The spot it
//! came from is then often unseen space in the new map (the object filled
//! it, other objects hide it from the camera), so a planned put-back can
//! find no way down. Yet the robot swept exactly that space a moment ago,
//! holding exactly this object, without touching anything, and only the
//! robot moves objects: the executed trajectories, run backwards, cross
//! known free space. [`reversed`] builds that motion: waypoints in reverse
//! order, times mirrored, velocities negated, and every `Attach` turned
//! into a `Detach` at the mirrored waypoint.

use rummage_msgs::robot::{GripperAction, GripperEvent, JointTrajectory, TrajectoryPoint};

/// Why a trajectory cannot be replayed backwards.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WayBackError {
    /// Nothing to replay.
    #[error("the trajectory has no waypoints")]
    Empty,
    /// The trajectories do not join (the second must start where the first ends).
    #[error("the trajectories do not join: joint {joint} differs by {gap:.4} rad")]
    Gap {
        /// Index of the joint.
        joint: usize,
        /// Difference (rad).
        gap: f64,
    },
    /// Joint names differ between the trajectories.
    #[error("the trajectories name different joints")]
    Joints,
    /// A release cannot be undone by grasping blindly.
    #[error("the trajectory releases an object; only grasps can be reversed")]
    Release,
}

/// Largest joint difference (rad) at which two trajectories still join.
pub const JOIN_TOLERANCE: f64 = 1e-6;

/// `a` followed by `b` (which must start where `a` ends; the shared
/// waypoint appears once).
pub fn joined(a: &JointTrajectory, b: &JointTrajectory) -> Result<JointTrajectory, WayBackError> {
    let (Some(end), Some(start)) = (a.points.last(), b.points.first()) else {
        return Err(WayBackError::Empty);
    };
    if a.joint_names != b.joint_names {
        return Err(WayBackError::Joints);
    }
    if let Some((joint, gap)) = end
        .positions
        .iter()
        .zip(&start.positions)
        .map(|(x, y)| (x - y).abs())
        .enumerate()
        .find(|(_, g)| *g > JOIN_TOLERANCE)
    {
        return Err(WayBackError::Gap { joint, gap });
    }
    let mut out = a.clone();
    let offset = end.time_from_start_s - start.time_from_start_s;
    let base = a.points.len() as u32 - 1;
    out.points
        .extend(b.points.iter().skip(1).map(|p| TrajectoryPoint {
            positions: p.positions.clone(),
            velocities: p.velocities.clone(),
            time_from_start_s: p.time_from_start_s + offset,
        }));
    out.events.extend(b.events.iter().map(|e| GripperEvent {
        at_point: base + e.at_point,
        action: e.action.clone(),
    }));
    Ok(out)
}

/// `t` run backwards (module docs).
pub fn reversed(t: &JointTrajectory) -> Result<JointTrajectory, WayBackError> {
    let Some(last) = t.points.last() else {
        return Err(WayBackError::Empty);
    };
    let total = last.time_from_start_s;
    let n = t.points.len() as u32;
    let mut events = Vec::with_capacity(t.events.len());
    for e in t.events.iter().rev() {
        let action = match &e.action {
            GripperAction::Attach { object, .. } => GripperAction::Detach { object: *object },
            GripperAction::Detach { .. } => return Err(WayBackError::Release),
        };
        events.push(GripperEvent {
            at_point: n - 1 - e.at_point.min(n - 1),
            action,
        });
    }
    Ok(JointTrajectory {
        joint_names: t.joint_names.clone(),
        points: t
            .points
            .iter()
            .rev()
            .map(|p| TrajectoryPoint {
                positions: p.positions.clone(),
                velocities: p.velocities.iter().map(|v| -v).collect(),
                time_from_start_s: total - p.time_from_start_s,
            })
            .collect(),
        events,
    })
}

/// True when `t` starts at `positions` (within [`JOIN_TOLERANCE`] × 1000,
/// the driver's own continuity check decides the rest).
pub fn starts_at(t: &JointTrajectory, positions: &[f64]) -> bool {
    t.points.first().is_some_and(|p| {
        p.positions.len() == positions.len()
            && p.positions
                .iter()
                .zip(positions)
                .all(|(a, b)| (a - b).abs() <= JOIN_TOLERANCE * 1e3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_msgs::{ObjectId, Pose};

    fn traj(qs: &[f64], times: &[f64]) -> JointTrajectory {
        JointTrajectory {
            joint_names: vec!["j".into()],
            points: qs
                .iter()
                .zip(times)
                .map(|(q, t)| TrajectoryPoint {
                    positions: vec![*q],
                    velocities: vec![*q * 0.1],
                    time_from_start_s: *t,
                })
                .collect(),
            events: vec![],
        }
    }

    #[test]
    fn a_pick_and_lift_reversed_release_at_the_grasp_and_end_at_the_start() {
        let mut pick = traj(&[0.0, 1.0, 2.0, 3.0], &[0.0, 1.0, 1.5, 2.5]);
        pick.events.push(GripperEvent {
            at_point: 2,
            action: GripperAction::Attach {
                object: ObjectId(4),
                tool_to_object: Pose::default(),
            },
        });
        let lift = traj(&[3.0, 5.0], &[0.0, 2.0]);
        let both = joined(&pick, &lift).unwrap();
        assert_eq!(both.points.len(), 5);
        assert_eq!(both.points[4].time_from_start_s, 4.5);
        let back = reversed(&both).unwrap();
        let qs: Vec<f64> = back.points.iter().map(|p| p.positions[0]).collect();
        assert_eq!(qs, vec![5.0, 3.0, 2.0, 1.0, 0.0]);
        let ts: Vec<f64> = back.points.iter().map(|p| p.time_from_start_s).collect();
        assert_eq!(ts, vec![0.0, 2.0, 3.0, 3.5, 4.5]);
        assert_eq!(
            back.points[1].velocities,
            vec![-both.points[3].velocities[0]]
        );
        // Released where it was grasped: waypoint 2 of 5 forwards, 2 backwards.
        assert_eq!(
            back.events,
            vec![GripperEvent {
                at_point: 2,
                action: GripperAction::Detach {
                    object: ObjectId(4)
                },
            }]
        );
        assert_eq!(back.points[2].positions, pick.points[2].positions);
        assert!(starts_at(&back, &[5.0]));
        assert!(!starts_at(&back, &[4.0]));
    }

    #[test]
    fn trajectories_that_do_not_join_or_release_are_refused() {
        let a = traj(&[0.0, 1.0], &[0.0, 1.0]);
        let b = traj(&[1.5, 2.0], &[0.0, 1.0]);
        assert!(matches!(
            joined(&a, &b),
            Err(WayBackError::Gap { joint: 0, .. })
        ));
        let mut place = a.clone();
        place.events.push(GripperEvent {
            at_point: 1,
            action: GripperAction::Detach {
                object: ObjectId(1),
            },
        });
        assert_eq!(reversed(&place), Err(WayBackError::Release));
        assert_eq!(
            reversed(&JointTrajectory::default()),
            Err(WayBackError::Empty)
        );
    }
}
