//! Time parameterisation of joint waypoint paths.
//!
//! Each straight joint segment is traversed at the constant velocity that
//! brings its slowest joint to `scale ×` its limit (max-velocity scaling per
//! segment). Waypoint velocities are 0 at the ends and where a joint
//! reverses; elsewhere they take the smaller of the adjacent segment
//! velocities (same sign), so they never exceed the limits.

use rummage_msgs::robot::{JointTrajectory, TrajectoryPoint};

/// Times `points` (the first is the start configuration).
pub fn time_parameterize(
    joint_names: Vec<String>,
    points: &[Vec<f64>],
    velocity_limits: &[f64],
    scale: f64,
    fallback_velocity: f64,
) -> JointTrajectory {
    let dof = velocity_limits.len();
    let vmax: Vec<f64> = velocity_limits
        .iter()
        .map(|&v| {
            let v = if v.is_finite() && v > 0.0 {
                v
            } else {
                fallback_velocity
            };
            v * scale.clamp(1e-3, 1.0)
        })
        .collect();
    // Segment durations and velocities.
    let mut seg_v: Vec<Vec<f64>> = Vec::with_capacity(points.len().saturating_sub(1));
    let mut seg_t = Vec::with_capacity(points.len().saturating_sub(1));
    for w in points.windows(2) {
        let dt = (0..dof)
            .map(|i| (w[1][i] - w[0][i]).abs() / vmax[i])
            .fold(0.0, f64::max);
        let dt = if dt > 0.0 { dt.max(1e-3) } else { 0.0 };
        seg_v.push(
            (0..dof)
                .map(|i| {
                    if dt > 0.0 {
                        (w[1][i] - w[0][i]) / dt
                    } else {
                        0.0
                    }
                })
                .collect(),
        );
        seg_t.push(dt);
    }
    let mut t = 0.0;
    let mut out = Vec::with_capacity(points.len());
    for (k, q) in points.iter().enumerate() {
        if k > 0 {
            t += seg_t[k - 1];
        }
        let v: Vec<f64> = if k == 0 || k + 1 == points.len() {
            vec![0.0; dof]
        } else {
            (0..dof)
                .map(|i| {
                    let (a, b) = (seg_v[k - 1][i], seg_v[k][i]);
                    if a * b <= 0.0 {
                        0.0
                    } else if a.abs() < b.abs() {
                        a
                    } else {
                        b
                    }
                })
                .collect()
        };
        out.push(TrajectoryPoint {
            positions: q.clone(),
            velocities: v,
            time_from_start_s: t,
        });
    }
    JointTrajectory {
        joint_names,
        points: out,
        events: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn respects_limits_and_starts_at_start() {
        let pts = vec![
            vec![0.0, 0.0],
            vec![1.0, 0.5],
            vec![1.5, -0.5],
            vec![1.5, -0.5],
        ];
        let tr = time_parameterize(vec!["a".into(), "b".into()], &pts, &[2.0, 1.0], 0.5, 1.0);
        assert_eq!(tr.points[0].positions, pts[0]);
        assert_eq!(tr.points[0].time_from_start_s, 0.0);
        for w in tr.points.windows(2) {
            let dt = w[1].time_from_start_s - w[0].time_from_start_s;
            assert!(dt >= 0.0);
            for i in 0..2 {
                let lim = [2.0, 1.0][i] * 0.5;
                assert!((w[1].positions[i] - w[0].positions[i]).abs() <= lim * dt + 1e-9);
                assert!(w[1].velocities[i].abs() <= lim + 1e-9);
            }
        }
        assert_eq!(tr.points.last().unwrap().velocities, vec![0.0, 0.0]);
    }
}
