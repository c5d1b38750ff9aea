//! Time parameterisation of joint waypoint paths under the joints'
//! velocity, acceleration and jerk limits, with gripper time.
//!
//! The path (straight joint segments between waypoints, as planned and
//! verified) is cut into **runs** at stops: its ends, every waypoint with
//! a gripper event, and every waypoint where the path turns by more than
//! [`TimingConfig::max_turn_rad`]. Along a run the arm follows the polyline
//! with one jerk-limited rest-to-rest profile of its arc length `s`
//! (Ruckig, through `rsruckig`; time-optimal for one degree of freedom)
//! under scalar limits that keep every joint within its own on every
//! segment of the run (joint `j` moves at `u_j · ṡ` on a segment of unit
//! direction `u`). A run is sampled at equal times at most
//! [`TimingConfig::sample_period_s`] apart plus at each of its waypoints,
//! so the sampled motion (linear between samples, the driver's reading)
//! is the planned polyline itself. At a gripper event the arm stands still
//! for [`TimingConfig::gripper_s`].
//!
//! At an interior waypoint of a run the joint velocities change direction
//! at once; the driver's rule ([`rummage_robot::dynamics::check_dynamics`])
//! reads that change over the neighbouring samples as acceleration and
//! jerk. Each run's profile keeps [`HEADROOM`] of the acceleration and
//! jerk limits for it, and the sampled trajectory is checked with that
//! rule at the given limits: a run that fails (a bend taken too fast) is
//! timed again with its speed lowered until it passes.

use rsruckig::prelude::*;
use rummage_msgs::robot::{GripperEvent, JointTrajectory, TrajectoryPoint};
use rummage_robot::dynamics::{check_dynamics, DynamicLimits, MAX_SAMPLE_INTERVAL};

/// Share of the acceleration and jerk limits the profiles leave unused,
/// for the velocity changes at the bends of a run.
pub const HEADROOM: f64 = 0.2;

/// Times a run is timed again, each slower, before giving up.
const MAX_RETIMES: usize = 40;

/// Settings of the time parameterisation.
#[derive(Clone, Debug, PartialEq)]
pub struct TimingConfig {
    /// Largest time between samples while the arm moves (s; at most
    /// [`MAX_SAMPLE_INTERVAL`]).
    pub sample_period_s: f64,
    /// Time the arm stands still at a gripper event (s).
    pub gripper_s: f64,
    /// Waypoints where the path turns by more than this (rad, between the
    /// joint-space directions before and after) are stops.
    pub max_turn_rad: f64,
}

impl Default for TimingConfig {
    fn default() -> Self {
        TimingConfig {
            sample_period_s: 0.04,
            gripper_s: 0.5,
            max_turn_rad: 0.3,
        }
    }
}

/// Why a path cannot be timed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TimingError {
    /// No waypoints.
    #[error("the path has no waypoints")]
    Empty,
    /// Waypoints or limits of different lengths, or a limit that is not positive.
    #[error("bad input: {0}")]
    Input(String),
    /// The profile generator failed.
    #[error("the profile generator failed: {0}")]
    Profile(String),
    /// No timing within the limits was found.
    #[error("no timing keeps the limits: {0}")]
    Limits(String),
}

/// One run: waypoints `first..=last`, all segments moving together.
struct Run {
    first: usize,
    last: usize,
    /// Speed factor (1 at first, lowered when the run fails the check).
    factor: f64,
}

/// A run's samples after its first point: (time from the run's start,
/// position, velocity).
struct RunSamples {
    samples: Vec<(f64, Vec<f64>, Vec<f64>)>,
}

/// Unit direction and length of the segment `a → b`.
fn direction(a: &[f64], b: &[f64]) -> (Vec<f64>, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
    if len > 0.0 {
        (d.iter().map(|x| x / len).collect(), len)
    } else {
        (d, 0.0)
    }
}

/// The scalar limit along direction `u`: the largest rate of `s` at which
/// no joint exceeds `limit`.
fn along(u: &[f64], limit: &[f64]) -> f64 {
    u.iter()
        .zip(limit)
        .filter(|(x, _)| x.abs() > 1e-12)
        .map(|(x, l)| l / x.abs())
        .fold(f64::INFINITY, f64::min)
}

/// The limits a path is timed within: the robot's `limits`, where a joint
/// has none (not positive and finite) those of `fallback_velocity` with
/// the default ramps ([`DynamicLimits::from_velocity`]), scaled by
/// `scales` (velocity, acceleration, jerk; each clamped into
/// `[0.001, 1]`).
pub fn planning_limits(
    limits: &DynamicLimits,
    scales: [f64; 3],
    fallback_velocity: f64,
) -> DynamicLimits {
    let fallback = DynamicLimits::from_velocity(&[fallback_velocity]);
    let pick = |v: &[f64], f: f64| -> Vec<f64> {
        v.iter()
            .map(|&x| if x.is_finite() && x > 0.0 { x } else { f })
            .collect()
    };
    DynamicLimits {
        velocity: pick(&limits.velocity, fallback.velocity[0]),
        acceleration: pick(&limits.acceleration, fallback.acceleration[0]),
        jerk: pick(&limits.jerk, fallback.jerk[0]),
    }
    .scaled(
        scales[0].clamp(1e-3, 1.0),
        scales[1].clamp(1e-3, 1.0),
        scales[2].clamp(1e-3, 1.0),
    )
}

/// Times `points` (the first is the start configuration) with gripper
/// `events` at waypoint indices; the events of the result index its
/// samples.
pub fn time_parameterize(
    joint_names: Vec<String>,
    points: &[Vec<f64>],
    events: &[GripperEvent],
    limits: &DynamicLimits,
    cfg: &TimingConfig,
) -> Result<JointTrajectory, TimingError> {
    let n = points.len();
    if n == 0 {
        return Err(TimingError::Empty);
    }
    let dof = points[0].len();
    if points.iter().any(|p| p.len() != dof)
        || [&limits.velocity, &limits.acceleration, &limits.jerk]
            .iter()
            .any(|l| l.len() != dof || l.iter().any(|x| !x.is_finite() || *x <= 0.0))
    {
        return Err(TimingError::Input(format!(
            "{n} waypoints of {dof} joints, limits {limits:?}"
        )));
    }
    let period = cfg.sample_period_s.clamp(1e-3, MAX_SAMPLE_INTERVAL);
    let mut stop = vec![false; n];
    stop[0] = true;
    stop[n - 1] = true;
    for e in events {
        if let Some(s) = stop.get_mut(e.at_point as usize) {
            *s = true;
        }
    }
    let segs: Vec<(Vec<f64>, f64)> = points.windows(2).map(|w| direction(&w[0], &w[1])).collect();
    for i in 1..n.saturating_sub(1) {
        let before = segs[..i].iter().rev().find(|s| s.1 > 0.0);
        let after = segs[i..].iter().find(|s| s.1 > 0.0);
        if let (Some(a), Some(b)) = (before, after) {
            let cos: f64 = a.0.iter().zip(&b.0).map(|(x, y)| x * y).sum();
            if cos.clamp(-1.0, 1.0).acos() > cfg.max_turn_rad {
                stop[i] = true;
            }
        }
    }
    let stops: Vec<usize> = (0..n).filter(|&i| stop[i]).collect();
    let mut runs: Vec<Run> = stops
        .windows(2)
        .map(|w| Run {
            first: w[0],
            last: w[1],
            factor: 1.0,
        })
        .collect();
    let mut timed: Vec<Option<RunSamples>> = (0..runs.len()).map(|_| None).collect();
    for round in 0..MAX_RETIMES {
        for (r, run) in runs.iter().enumerate() {
            if timed[r].is_none() {
                timed[r] = Some(time_run(points, &segs, run, limits, period)?);
            }
        }
        let (trajectory, run_of_sample) =
            assemble(joint_names.clone(), points, events, &runs, &timed, cfg);
        let times: Vec<f64> = trajectory
            .points
            .iter()
            .map(|p| p.time_from_start_s)
            .collect();
        let positions: Vec<&[f64]> = trajectory
            .points
            .iter()
            .map(|p| p.positions.as_slice())
            .collect();
        match check_dynamics(&times, &positions, limits, 1.0 + 1e-9) {
            Ok(()) => {
                if tracing::enabled!(tracing::Level::DEBUG) {
                    let per_run: Vec<String> = runs
                        .iter()
                        .zip(&timed)
                        .map(|(r, t)| {
                            let secs = t
                                .as_ref()
                                .and_then(|t| t.samples.last())
                                .map_or(0.0, |s| s.0);
                            format!("{}..{} {:.2} s ×{:.2}", r.first, r.last, secs, r.factor)
                        })
                        .collect();
                    tracing::debug!(
                        "timed {n} waypoints in {:.2} s after {round} retimings: runs {}",
                        trajectory.duration_s(),
                        per_run.join(", ")
                    );
                }
                return Ok(trajectory);
            }
            Err(v) => {
                let (from, to) = v.span();
                let mut slowed = false;
                for r in run_of_sample
                    [from.min(run_of_sample.len() - 1)..=to.min(run_of_sample.len() - 1)]
                    .iter()
                    .flatten()
                    .copied()
                {
                    if timed[r].is_some() {
                        runs[r].factor *= 0.7;
                        timed[r] = None;
                        slowed = true;
                    }
                }
                if !slowed {
                    return Err(TimingError::Limits(v.to_string()));
                }
            }
        }
    }
    Err(TimingError::Limits(format!(
        "still beyond the limits after {MAX_RETIMES} slower timings"
    )))
}

/// Times one run: a rest-to-rest profile of its arc length, sampled.
fn time_run(
    points: &[Vec<f64>],
    segs: &[(Vec<f64>, f64)],
    run: &Run,
    limits: &DynamicLimits,
    period: f64,
) -> Result<RunSamples, TimingError> {
    let run_segs = &segs[run.first..run.last];
    let total: f64 = run_segs.iter().map(|s| s.1).sum();
    if total <= 0.0 {
        // Nothing moves: the run's waypoints at its start time.
        return Ok(RunSamples {
            samples: (run.first + 1..=run.last)
                .map(|k| (0.0, points[k].clone(), vec![0.0; points[k].len()]))
                .collect(),
        });
    }
    let moving = run_segs.iter().filter(|s| s.1 > 0.0);
    let (mut v, mut a, mut j) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for (u, _) in moving {
        v = v.min(along(u, &limits.velocity));
        a = a.min(along(u, &limits.acceleration));
        j = j.min(along(u, &limits.jerk));
    }
    let keep = 1.0 - HEADROOM;
    let mut otg = Ruckig::<1, ThrowErrorHandler>::new(None, period);
    let mut input = InputParameter::new(None);
    input.current_position[0] = 0.0;
    input.target_position[0] = total;
    input.max_velocity[0] = v * run.factor;
    input.max_acceleration[0] = a * keep;
    input.max_jerk[0] = j * keep;
    let mut profile = Trajectory::new(None);
    otg.calculate(&input, &mut profile)
        .map_err(|e| TimingError::Profile(e.to_string()))?;
    let duration = profile.get_duration();
    let state = |t: f64| {
        let (mut p, mut v) = (daov_stack![0.0; 1], daov_stack![0.0; 1]);
        profile.at_time(
            t,
            &mut Some(&mut p),
            &mut Some(&mut v),
            &mut None,
            &mut None,
            &mut None,
        );
        (p[0].clamp(0.0, total), v[0].max(0.0))
    };
    // Arc length at each waypoint of the run, and the time it is reached.
    let mut at = Vec::with_capacity(run_segs.len() + 1);
    let mut s_acc = 0.0;
    at.push(0.0);
    for (_, len) in run_segs {
        s_acc += len;
        at.push(s_acc.min(total));
    }
    let time_of = |s: f64| {
        let (mut lo, mut hi) = (0.0, duration);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if state(mid).0 < s {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        hi
    };
    let mut times: Vec<(f64, Option<usize>)> = Vec::new();
    let m = (duration / period).ceil().max(1.0) as usize;
    for i in 1..m {
        times.push((duration * i as f64 / m as f64, None));
    }
    for (k, s) in at.iter().enumerate().take(run_segs.len()).skip(1) {
        times.push((time_of(*s), Some(run.first + k)));
    }
    times.push((duration, Some(run.last)));
    times.sort_by(|x, y| x.0.total_cmp(&y.0));
    // A uniform sample within a millisecond of a waypoint gives way to it.
    let mut kept: Vec<(f64, Option<usize>)> = Vec::with_capacity(times.len());
    for t in times {
        if let Some(last) = kept.last_mut() {
            if (t.0 - last.0).abs() < 1e-3 && (t.1.is_none() || last.1.is_none()) {
                if t.1.is_some() {
                    *last = t;
                }
                continue;
            }
        }
        kept.push(t);
    }
    let mut samples = Vec::with_capacity(kept.len());
    let mut seg = 0usize;
    for (t, wp) in kept {
        let (s, sd) = state(t);
        let (q, u) = match wp {
            Some(k) => {
                let u = &segs[(k.max(run.first + 1) - 1).min(run.last - 1)].0;
                (points[k].clone(), u.clone())
            }
            None => {
                while seg + 1 < run_segs.len() && s > at[seg + 1] {
                    seg += 1;
                }
                let (u, _) = &run_segs[seg];
                let off = (s - at[seg]).max(0.0);
                let q: Vec<f64> = points[run.first + seg]
                    .iter()
                    .zip(u)
                    .map(|(p, d)| p + d * off)
                    .collect();
                (q, u.clone())
            }
        };
        let vel = u.iter().map(|d| d * sd).collect();
        samples.push((t, q, vel));
    }
    Ok(RunSamples { samples })
}

/// The trajectory of the timed runs, with a pause at every gripper event
/// and the events moved to their samples; per sample, the run it belongs
/// to (`None` for the start and the pauses).
fn assemble(
    joint_names: Vec<String>,
    points: &[Vec<f64>],
    events: &[GripperEvent],
    runs: &[Run],
    timed: &[Option<RunSamples>],
    cfg: &TimingConfig,
) -> (JointTrajectory, Vec<Option<usize>>) {
    let dof = points[0].len();
    let mut out = vec![TrajectoryPoint {
        positions: points[0].clone(),
        velocities: vec![0.0; dof],
        time_from_start_s: 0.0,
    }];
    let mut run_of = vec![None];
    let mut index_of_waypoint = vec![0u32; points.len()];
    let mut t0 = 0.0;
    let pause = |out: &mut Vec<TrajectoryPoint>,
                 run_of: &mut Vec<Option<usize>>,
                 t0: &mut f64,
                 at: usize| {
        if cfg.gripper_s > 0.0 && events.iter().any(|e| e.at_point as usize == at) {
            *t0 += cfg.gripper_s;
            out.push(TrajectoryPoint {
                positions: points[at].clone(),
                velocities: vec![0.0; dof],
                time_from_start_s: *t0,
            });
            run_of.push(None);
        }
    };
    pause(&mut out, &mut run_of, &mut t0, 0);
    for (r, run) in runs.iter().enumerate() {
        let samples = &timed[r].as_ref().expect("every run is timed").samples;
        let mut next_wp = run.first + 1;
        for (t, q, v) in samples {
            out.push(TrajectoryPoint {
                positions: q.clone(),
                velocities: v.clone(),
                time_from_start_s: t0 + t,
            });
            run_of.push(Some(r));
            // Waypoints appear in order; a sample equal to the next one is it.
            while next_wp <= run.last && *q == points[next_wp] {
                index_of_waypoint[next_wp] = (out.len() - 1) as u32;
                next_wp += 1;
            }
        }
        if let Some(last) = out.last_mut() {
            last.velocities = vec![0.0; dof];
        }
        t0 += samples.last().map_or(0.0, |s| s.0);
        pause(&mut out, &mut run_of, &mut t0, run.last);
    }
    let events = events
        .iter()
        .map(|e| GripperEvent {
            at_point: index_of_waypoint
                .get(e.at_point as usize)
                .copied()
                .unwrap_or(e.at_point),
            action: e.action.clone(),
        })
        .collect();
    (
        JointTrajectory {
            joint_names,
            points: out,
            events,
        },
        run_of,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_msgs::robot::GripperAction;
    use rummage_msgs::ObjectId;

    fn limits() -> DynamicLimits {
        DynamicLimits::from_velocity(&[1.0, 2.0])
    }

    fn names() -> Vec<String> {
        vec!["a".into(), "b".into()]
    }

    fn check(t: &JointTrajectory, l: &DynamicLimits) {
        let times: Vec<f64> = t.points.iter().map(|p| p.time_from_start_s).collect();
        let pos: Vec<&[f64]> = t.points.iter().map(|p| p.positions.as_slice()).collect();
        check_dynamics(&times, &pos, l, 1.0 + 1e-9).unwrap();
    }

    #[test]
    fn a_sharp_path_stops_at_its_corners_and_keeps_every_limit() {
        let pts = vec![
            vec![0.0, 0.0],
            vec![1.0, 0.5],
            vec![1.5, -0.5],
            vec![1.5, -0.5],
        ];
        let tr =
            time_parameterize(names(), &pts, &[], &limits(), &TimingConfig::default()).unwrap();
        check(&tr, &limits());
        // Every waypoint is a sample, in order, and the corners are stops.
        for p in &pts {
            assert!(tr.points.iter().any(|s| &s.positions == p), "{p:?}");
        }
        let corner = tr.points.iter().find(|s| s.positions == pts[1]).unwrap();
        assert_eq!(corner.velocities, vec![0.0, 0.0]);
        assert_eq!(tr.points.last().unwrap().positions, pts[3]);
        // Slower than constant top speed (1 rad/s on joint a for 1.5 rad).
        assert!(tr.duration_s() > 1.5 + 0.4, "{}", tr.duration_s());
    }

    #[test]
    fn a_gently_curving_path_is_one_run_and_a_gripper_event_pauses_it() {
        // A quarter circle of radius 1 in 40 steps (2.25° turns), with an
        // attach halfway.
        let pts: Vec<Vec<f64>> = (0..=40)
            .map(|k| {
                let a = k as f64 / 40.0 * std::f64::consts::FRAC_PI_2;
                vec![a.sin(), 1.0 - a.cos()]
            })
            .collect();
        let events = vec![GripperEvent {
            at_point: 20,
            action: GripperAction::Detach {
                object: ObjectId(4),
            },
        }];
        let cfg = TimingConfig::default();
        let tr = time_parameterize(names(), &pts, &events, &limits(), &cfg).unwrap();
        check(&tr, &limits());
        let e = tr.events[0].at_point as usize;
        assert_eq!(tr.points[e].positions, pts[20]);
        // The arm pauses there for the gripper.
        assert_eq!(tr.points[e + 1].positions, pts[20]);
        let pause = tr.points[e + 1].time_from_start_s - tr.points[e].time_from_start_s;
        assert!((pause - cfg.gripper_s).abs() < 1e-12);
        // Between the stops the arm does not stop at every waypoint.
        let mid = tr.points.iter().find(|s| s.positions == pts[10]).unwrap();
        assert!(mid.velocities.iter().any(|v| v.abs() > 0.1), "{mid:?}");
    }

    #[test]
    fn a_joint_without_limits_gets_the_fallbacks_and_everything_is_scaled() {
        let robot = DynamicLimits {
            velocity: vec![2.0, 0.0],
            acceleration: vec![4.0, 0.0],
            jerk: vec![40.0, f64::NAN],
        };
        let l = planning_limits(&robot, [0.5, 0.25, 2.0], 1.0);
        assert_eq!(l.velocity, vec![1.0, 0.5]);
        assert_eq!(l.acceleration, vec![1.0, 0.5]);
        assert_eq!(l.jerk, vec![40.0, 20.0]);
    }

    #[test]
    fn a_one_point_path_is_the_start_and_bad_input_is_named() {
        let tr = time_parameterize(
            names(),
            &[vec![0.1, 0.2]],
            &[],
            &limits(),
            &TimingConfig::default(),
        )
        .unwrap();
        assert_eq!(tr.points.len(), 1);
        assert_eq!(
            time_parameterize(names(), &[], &[], &limits(), &TimingConfig::default()),
            Err(TimingError::Empty)
        );
        let mut bad = limits();
        bad.jerk[1] = 0.0;
        assert!(matches!(
            time_parameterize(
                names(),
                &[vec![0.0, 0.0], vec![1.0, 1.0]],
                &[],
                &bad,
                &TimingConfig::default()
            ),
            Err(TimingError::Input(_))
        ));
    }
}
