//! Joint velocity, acceleration and jerk limits and the rule that checks a
//! sampled trajectory against them.
//!
//! A trajectory is a list of samples (time, joint positions); between two
//! samples the arm moves linearly in joint space (a position-streaming
//! interface). [`check_dynamics`] judges exactly that motion:
//! - while the arm moves, samples are at most [`MAX_SAMPLE_INTERVAL`]
//!   apart (sparse samples would hide what happens between them); a pause
//!   (two equal samples) may last any time;
//! - velocity: every joint's change between consecutive samples over their
//!   time difference, however small the change;
//! - acceleration and jerk: the second and third divided differences of
//!   each joint's positions over the sample times (2 and 6 times the
//!   divided difference). For a smooth motion sampled at any times these
//!   equal the derivative at some instant in between (the mean value
//!   theorem for divided differences), so a trajectory within its limits
//!   passes however it is sampled, and cutting a fast motion into tiny
//!   steps at near-zero time shows its real speed.
//!
//! Limits come from the robot description ([`crate::RobotModel`]):
//! velocity from the URDF, acceleration and jerk from the model spec (a
//! data sheet) or, where it gives none, [`DEFAULT_SECONDS_TO_FULL_SPEED`]
//! and [`DEFAULT_SECONDS_TO_FULL_ACCELERATION`].

// Per-joint index loops over parallel arrays read clearer here.
#![allow(clippy::needless_range_loop)]

/// Largest time (s) between two samples while the arm moves.
pub const MAX_SAMPLE_INTERVAL: f64 = 0.05;

/// Acceleration limit where the description gives none: full speed in
/// this many seconds (`a = v / 0.5 s`).
pub const DEFAULT_SECONDS_TO_FULL_SPEED: f64 = 0.5;

/// Jerk limit where the description gives none: full acceleration in this
/// many seconds (`j = a / 0.1 s`).
pub const DEFAULT_SECONDS_TO_FULL_ACCELERATION: f64 = 0.1;

/// Per-joint limits of motion (absolute values, active-joint order).
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicLimits {
    /// Velocity (rad/s or m/s).
    pub velocity: Vec<f64>,
    /// Acceleration (rad/s² or m/s²).
    pub acceleration: Vec<f64>,
    /// Jerk (rad/s³ or m/s³).
    pub jerk: Vec<f64>,
}

impl DynamicLimits {
    /// Limits with acceleration and jerk derived from `velocity` by the
    /// default ramp times.
    pub fn from_velocity(velocity: &[f64]) -> Self {
        let acceleration: Vec<f64> = velocity
            .iter()
            .map(|v| v / DEFAULT_SECONDS_TO_FULL_SPEED)
            .collect();
        let jerk = acceleration
            .iter()
            .map(|a| a / DEFAULT_SECONDS_TO_FULL_ACCELERATION)
            .collect();
        DynamicLimits {
            velocity: velocity.to_vec(),
            acceleration,
            jerk,
        }
    }

    /// Every limit multiplied by `factor`.
    pub fn scaled(&self, velocity: f64, acceleration: f64, jerk: f64) -> Self {
        let s = |v: &[f64], f: f64| v.iter().map(|x| x * f).collect();
        DynamicLimits {
            velocity: s(&self.velocity, velocity),
            acceleration: s(&self.acceleration, acceleration),
            jerk: s(&self.jerk, jerk),
        }
    }
}

/// Which derivative a violation is of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// First derivative.
    Velocity,
    /// Second derivative.
    Acceleration,
    /// Third derivative.
    Jerk,
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Quantity::Velocity => "velocity",
            Quantity::Acceleration => "acceleration",
            Quantity::Jerk => "jerk",
        })
    }
}

/// Why a sampled trajectory breaks the limits.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DynamicsViolation {
    /// Two samples of a motion are too far apart in time.
    #[error("samples {from}→{to} are {dt:.3} s apart while the arm moves (at most {max:.3} s)")]
    SparseSamples {
        /// First sample.
        from: usize,
        /// Second sample.
        to: usize,
        /// Their time difference (s).
        dt: f64,
        /// The largest allowed (s).
        max: f64,
    },
    /// A joint moves without time passing.
    #[error("samples {from}→{to}: joint {joint} moves {dq:.2e} in no time")]
    NoTime {
        /// First sample.
        from: usize,
        /// Second sample.
        to: usize,
        /// The joint's index.
        joint: usize,
        /// How far it moves.
        dq: f64,
    },
    /// A derivative exceeds its limit.
    #[error("samples {from}→{to}: joint {joint} {quantity} {value:.3} exceeds {limit:.3}")]
    Exceeds {
        /// First sample of the divided difference.
        from: usize,
        /// Last sample of the divided difference.
        to: usize,
        /// The joint's index.
        joint: usize,
        /// Which derivative.
        quantity: Quantity,
        /// Its value (absolute).
        value: f64,
        /// The limit times the slack.
        limit: f64,
    },
}

impl DynamicsViolation {
    /// The first and last sample the violation spans.
    pub fn span(&self) -> (usize, usize) {
        match *self {
            DynamicsViolation::SparseSamples { from, to, .. }
            | DynamicsViolation::NoTime { from, to, .. }
            | DynamicsViolation::Exceeds { from, to, .. } => (from, to),
        }
    }

    /// The span's first and last sample, to renumber them.
    fn span_mut(&mut self) -> (&mut usize, &mut usize) {
        match self {
            DynamicsViolation::SparseSamples { from, to, .. }
            | DynamicsViolation::NoTime { from, to, .. }
            | DynamicsViolation::Exceeds { from, to, .. } => (from, to),
        }
    }
}

/// Checks samples `(times[i], positions[i])` against `limits` (each times
/// `slack`, ≥ 1 for rounding): see the module documentation. A limit that
/// is not positive and finite is not checked.
pub fn check_dynamics(
    times: &[f64],
    positions: &[&[f64]],
    limits: &DynamicLimits,
    slack: f64,
) -> Result<(), DynamicsViolation> {
    let n = times.len().min(positions.len());
    let dof = limits.velocity.len();
    let lim = |v: &[f64], j: usize| {
        v.get(j)
            .copied()
            .filter(|x| x.is_finite() && *x > 0.0)
            .map(|x| x * slack)
    };
    // Velocity of each segment, per joint.
    let mut vel: Vec<Vec<f64>> = Vec::with_capacity(n.saturating_sub(1));
    for i in 1..n {
        let dt = times[i] - times[i - 1];
        let dq: Vec<f64> = (0..dof)
            .map(|j| positions[i][j] - positions[i - 1][j])
            .collect();
        let mut v = vec![0.0; dof];
        for j in 0..dof {
            if dq[j] == 0.0 {
                continue;
            }
            if dt <= 0.0 {
                return Err(DynamicsViolation::NoTime {
                    from: i - 1,
                    to: i,
                    joint: j,
                    dq: dq[j].abs(),
                });
            }
            v[j] = dq[j] / dt;
            if let Some(l) = lim(&limits.velocity, j) {
                if v[j].abs() > l {
                    return Err(DynamicsViolation::Exceeds {
                        from: i - 1,
                        to: i,
                        joint: j,
                        quantity: Quantity::Velocity,
                        value: v[j].abs(),
                        limit: l,
                    });
                }
            }
        }
        if dq.iter().any(|d| *d != 0.0) && dt > MAX_SAMPLE_INTERVAL * slack {
            return Err(DynamicsViolation::SparseSamples {
                from: i - 1,
                to: i,
                dt,
                max: MAX_SAMPLE_INTERVAL,
            });
        }
        vel.push(v);
    }
    // Second divided differences × 2 over samples i−1, i, i+1.
    let mut acc: Vec<Vec<f64>> = Vec::with_capacity(n.saturating_sub(2));
    for i in 1..n.saturating_sub(1) {
        let span = times[i + 1] - times[i - 1];
        let mut a = vec![0.0; dof];
        if span > 0.0 {
            for j in 0..dof {
                a[j] = 2.0 * (vel[i][j] - vel[i - 1][j]) / span;
                if let Some(l) = lim(&limits.acceleration, j) {
                    if a[j].abs() > l {
                        return Err(DynamicsViolation::Exceeds {
                            from: i - 1,
                            to: i + 1,
                            joint: j,
                            quantity: Quantity::Acceleration,
                            value: a[j].abs(),
                            limit: l,
                        });
                    }
                }
            }
        }
        acc.push(a);
    }
    // Third divided differences × 6 over samples i−1 … i+2 (from the
    // second ones: f[x0..x3] = (f[x1..x3] − f[x0..x2]) / (x3 − x0)).
    for i in 1..n.saturating_sub(2) {
        let span = times[i + 2] - times[i - 1];
        if span <= 0.0 {
            continue;
        }
        for j in 0..dof {
            let jerk = 3.0 * (acc[i][j] - acc[i - 1][j]) / span;
            if let Some(l) = lim(&limits.jerk, j) {
                if jerk.abs() > l {
                    return Err(DynamicsViolation::Exceeds {
                        from: i - 1,
                        to: i + 2,
                        joint: j,
                        quantity: Quantity::Jerk,
                        value: jerk.abs(),
                        limit: l,
                    });
                }
            }
        }
    }
    Ok(())
}

/// Samples, every 20 ms, of the minimum-jerk rest-to-rest move from
/// `from` to `to` in `seconds` (`s(x) = 10x³ − 15x⁴ + 6x⁵`: peak velocity
/// 1.875·d/T, acceleration 5.77·d/T², jerk 60·d/T³ for a distance `d`),
/// as `(time, positions)`, the first at time 0. For scripted motions
/// (tools, tests); planned ones are timed by the motion planner.
pub fn min_jerk_samples(from: &[f64], to: &[f64], seconds: f64) -> Vec<(f64, Vec<f64>)> {
    let n = (seconds / 0.02).ceil().max(1.0) as usize;
    (0..=n)
        .map(|k| {
            let x = k as f64 / n as f64;
            let f = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
            let q = from.iter().zip(to).map(|(a, b)| a + (b - a) * f).collect();
            (seconds * x, q)
        })
        .collect()
}

/// [`check_dynamics`] of a motion that starts and ends at rest: two
/// samples equal to the first are put before it and two equal to the last
/// after it, as far apart as its first and last samples, so that a start
/// or stop at speed counts as the jump it is. Sample indices in the error
/// are the trajectory's own.
pub fn check_dynamics_from_rest(
    times: &[f64],
    positions: &[&[f64]],
    limits: &DynamicLimits,
    slack: f64,
) -> Result<(), DynamicsViolation> {
    let n = times.len().min(positions.len());
    if n < 2 {
        return check_dynamics(times, positions, limits, slack);
    }
    let first = (times[1] - times[0]).max(1e-3);
    let last = (times[n - 1] - times[n - 2]).max(1e-3);
    let mut t = vec![times[0] - 2.0 * first, times[0] - first];
    t.extend_from_slice(&times[..n]);
    t.extend([times[n - 1] + last, times[n - 1] + 2.0 * last]);
    let mut p = vec![positions[0], positions[0]];
    p.extend_from_slice(&positions[..n]);
    p.extend([positions[n - 1], positions[n - 1]]);
    check_dynamics(&t, &p, limits, slack).map_err(|mut e| {
        let (from, to) = e.span_mut();
        *from = from.saturating_sub(2).min(n - 1);
        *to = to.saturating_sub(2).min(n - 1);
        e
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> DynamicLimits {
        DynamicLimits {
            velocity: vec![1.0],
            acceleration: vec![2.0],
            jerk: vec![20.0],
        }
    }

    fn check(f: impl Fn(f64) -> f64, times: &[f64]) -> Result<(), DynamicsViolation> {
        let q: Vec<[f64; 1]> = times.iter().map(|&t| [f(t)]).collect();
        let p: Vec<&[f64]> = q.iter().map(|x| x.as_slice()).collect();
        check_dynamics(times, &p, &limits(), 1.0)
    }

    #[test]
    fn a_smooth_motion_within_its_limits_passes_however_it_is_sampled() {
        // q = t³ on [0, 0.5]: v ≤ 0.75, a ≤ 3 ... scaled to fit: q = t³/2.
        let f = |t: f64| t * t * t / 2.0 * 1.2;
        let uniform: Vec<f64> = (0..=25).map(|k| k as f64 * 0.02).collect();
        let mut uneven = vec![0.0, 0.001, 0.0015, 0.03, 0.07, 0.071, 0.12];
        uneven.extend((7..=25).map(|k| k as f64 * 0.02));
        for times in [&uniform, &uneven] {
            assert_eq!(check(f, times), Ok(()), "{times:?}");
        }
    }

    #[test]
    fn fast_sparse_and_jerky_samples_are_refused() {
        // Cut into sub-milliradian steps at near-zero time: too fast.
        let times: Vec<f64> = (0..=100).map(|k| k as f64 * 1e-6).collect();
        let e = check(|t| t * 900.0, &times).unwrap_err();
        assert!(matches!(
            e,
            DynamicsViolation::Exceeds {
                quantity: Quantity::Velocity,
                ..
            }
        ));
        // A step of velocity 0 → 1 rad/s between two samples 10 ms apart.
        let times: Vec<f64> = (0..=10).map(|k| k as f64 * 0.01).collect();
        let e = check(|t| (t - 0.05).max(0.0), &times).unwrap_err();
        assert!(
            matches!(
                e,
                DynamicsViolation::Exceeds {
                    quantity: Quantity::Acceleration,
                    ..
                }
            ),
            "{e}"
        );
        // Samples a second apart while moving.
        let e = check(|t| t * 0.1, &[0.0, 1.0]).unwrap_err();
        assert!(matches!(e, DynamicsViolation::SparseSamples { .. }));
        // Motion in no time.
        let (a, b) = ([0.0], [1e-4]);
        let e = check_dynamics(&[0.0, 0.0], &[&a, &b], &limits(), 1.0).unwrap_err();
        assert!(matches!(e, DynamicsViolation::NoTime { .. }), "{e}");
        // Acceleration switching from +2 to −2 at once: jerk beyond 20.
        let times: Vec<f64> = (0..=20).map(|k| k as f64 * 0.01).collect();
        let bang = |t: f64| {
            if t < 0.1 {
                0.95 * t * t
            } else {
                0.0095 + 0.19 * (t - 0.1) - 0.95 * (t - 0.1) * (t - 0.1)
            }
        };
        let e = check(bang, &times).unwrap_err();
        assert!(
            matches!(
                e,
                DynamicsViolation::Exceeds {
                    quantity: Quantity::Jerk,
                    ..
                }
            ),
            "{e}"
        );
        // Starting at full speed from rest is a jump.
        let times: Vec<f64> = (0..=10).map(|k| k as f64 * 0.01).collect();
        let q: Vec<[f64; 1]> = times.iter().map(|&t| [t * 0.9]).collect();
        let p: Vec<&[f64]> = q.iter().map(|x| x.as_slice()).collect();
        assert_eq!(check_dynamics(&times, &p, &limits(), 1.0), Ok(()));
        let e = check_dynamics_from_rest(&times, &p, &limits(), 1.0).unwrap_err();
        assert!(
            matches!(
                e,
                DynamicsViolation::Exceeds {
                    quantity: Quantity::Acceleration,
                    from: 0,
                    ..
                }
            ),
            "{e}"
        );
        // A pause of any length is fine.
        assert_eq!(check(|_| 0.3, &[0.0, 5.0, 9.0]), Ok(()));
    }
}
