//! Straight-line Cartesian tool motions solved as chains of IK problems.

use nalgebra::Isometry3;
use rummage_robot::{IkConfig, IkTarget, IkWarmStart, RobotModel};

/// The number of IK solves of the straight line from `from` to `to`: one
/// per `step` metres and per 0.1 rad of rotation, at least one.
pub fn line_steps(from: &Isometry3<f64>, to: &Isometry3<f64>, step: f64) -> usize {
    let dist = (to.translation.vector - from.translation.vector).norm();
    let ang = from.rotation.angle_to(&to.rotation);
    ((dist / step.max(1e-4)).ceil().max((ang / 0.1).ceil()) as usize).max(1)
}

/// Joint waypoints moving the tool in a straight line (linear translation,
/// slerped rotation) from the pose at `q_from` to `to`, one IK solve per
/// `step` metres seeded with the previous waypoint. `q_from` is the first
/// waypoint. `None` when a solve fails or a joint jumps more than
/// `max_jump` between waypoints (a flip or a singularity). Each solve
/// starts from where the last one converged (`warm`, see
/// [`IkWarmStart`]).
#[allow(clippy::too_many_arguments)]
pub fn straight_line(
    model: &RobotModel,
    q_from: &[f64],
    to: &Isometry3<f64>,
    step: f64,
    max_jump: f64,
    ik: &IkConfig,
    warm: &mut IkWarmStart,
    ik_calls: &mut u64,
) -> Option<Vec<Vec<f64>>> {
    let from = model.tool_pose(q_from);
    let n = line_steps(&from, to, step);
    let cfg = IkConfig {
        max_attempts: 1,
        ..ik.clone()
    };
    let mut out = vec![q_from.to_vec()];
    for k in 1..=n {
        let t = k as f64 / n as f64;
        let pose = from.lerp_slerp(to, t);
        *ik_calls += 1;
        let prev = out.last()?;
        let sol = model
            .solve_ik_warm(&IkTarget::pose(pose), Some(prev), &cfg, warm)
            .ok()?;
        let jump = sol
            .q
            .iter()
            .zip(prev)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if jump > max_jump {
            return None;
        }
        out.push(sol.q);
    }
    Some(out)
}
