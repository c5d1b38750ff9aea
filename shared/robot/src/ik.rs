//! Inverse kinematics: damped least squares with joint-limit clamping,
//! null-space bias towards the preferred configuration and deterministic
//! restarts; on S-R-S arms the closed form ([`crate::srs_ik`]) replaces the
//! restarts once the descent from the caller's seed has failed or run
//! [`IkConfig::arm_angle_after`] iterations.

// Index loops over parallel per-link / per-joint arrays read clearer here.
#![allow(clippy::needless_range_loop)]

use crate::model::RobotModel;
use crate::rng::SplitMix64;
use nalgebra::{Isometry3, Matrix6, Point3, Vector3, Vector6};

/// IK settings.
#[derive(Clone, Debug)]
pub struct IkConfig {
    /// Position tolerance (m).
    pub position_tolerance: f64,
    /// Orientation tolerance (rad).
    pub orientation_tolerance: f64,
    /// Iterations per seed.
    pub max_iterations: usize,
    /// Number of seeds tried: the given seed, the home configuration, then
    /// random configurations from a PRNG seeded with `rng_seed`. With a
    /// given seed on a chain with the closed form, the closed form's
    /// solution replaces the others (see `arm_angle_samples`).
    pub max_attempts: usize,
    /// Damping factor λ of `Jᵀ(JJᵀ + λ²I)⁻¹`.
    pub damping: f64,
    /// Gain of the null-space pull towards the home configuration.
    pub nullspace_gain: f64,
    /// Largest joint change per iteration (rad or m).
    pub max_step: f64,
    /// Seed of the restart PRNG.
    pub rng_seed: u64,
    /// Refuse at once a target whose wrist centre lies beyond the chain's
    /// reach ([`crate::ReachBound`]); such a target has no solution, so
    /// this only saves the descents.
    pub reach_check: bool,
    /// On a chain with a closed-form S-R-S structure ([`crate::SrsArm`]),
    /// once the descent from the caller's seed has failed: the closed-form
    /// solutions at this many arm angles replace the other seeds. The one
    /// within the joint limits nearest to the caller's seed is polished by
    /// a descent and returned; with none, the target is refused
    /// ([`IkError::NoArmAngle`]) unless some lies within the limits
    /// widened by `arm_angle_limit_slack`, when a descent from the one
    /// least beyond them (clamped) decides. No other seed runs after the
    /// closed form: over targets on both sides of the solvable set's edge,
    /// twenty descents solve none it misses (test
    /// `the_closed_form_solves_what_twenty_descents_solve_after_a_short_seeded_one`).
    /// 0 turns this off.
    pub arm_angle_samples: usize,
    /// On such a chain, the descent from the caller's seed hands over to
    /// the closed form after this many iterations without converging (a
    /// descent that converges from a useful seed does so within about
    /// twenty; the rest of a failing one is wasted): a target with no
    /// solution is refused then, and one with a solution is polished from
    /// the closed form's instead of descending on. 0: only once the
    /// descent has ended.
    pub arm_angle_after: usize,
    /// Widening of the joint limits in the arm-angle screen (rad), so that
    /// targets the descent meets within its tolerances just beyond a limit
    /// are not refused.
    pub arm_angle_limit_slack: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            position_tolerance: 1e-3,
            orientation_tolerance: 0.01,
            max_iterations: 200,
            max_attempts: 40,
            damping: 0.02,
            nullspace_gain: 0.05,
            max_step: 0.25,
            rng_seed: 0x5EED_1C0D,
            reach_check: true,
            arm_angle_samples: 180,
            arm_angle_after: 30,
            arm_angle_limit_slack: 0.05,
        }
    }
}

/// An IK target: a tool pose in the world frame.
#[derive(Clone, Copy, Debug)]
pub struct IkTarget {
    /// Desired tool pose.
    pub pose: Isometry3<f64>,
    /// When true, any rotation about the target's z axis is accepted (only
    /// the tool's z axis must match).
    pub free_z_rotation: bool,
}

impl IkTarget {
    /// A full 6-D pose target.
    pub fn pose(pose: Isometry3<f64>) -> Self {
        IkTarget {
            pose,
            free_z_rotation: false,
        }
    }

    /// A target whose rotation about its z axis is free.
    pub fn free_z(pose: Isometry3<f64>) -> Self {
        IkTarget {
            pose,
            free_z_rotation: true,
        }
    }
}

/// A converged IK solution.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSolution {
    /// Joint values (within limits).
    pub q: Vec<f64>,
    /// Final position error (m).
    pub position_error: f64,
    /// Final orientation error (rad).
    pub orientation_error: f64,
    /// Seeds tried (1 = the first seed converged).
    pub attempts: usize,
}

/// Why IK failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IkError {
    /// No seed converged within the tolerances.
    #[error("IK did not converge after {attempts} seeds (best position error {best_position_error:.4} m, orientation error {best_orientation_error:.4} rad)")]
    NoSolution {
        /// Seeds tried.
        attempts: usize,
        /// Smallest position error reached.
        best_position_error: f64,
        /// Orientation error at that point.
        best_orientation_error: f64,
    },
    /// The target puts the wrist centre beyond the chain's reach, so no
    /// configuration meets it (no descent was run).
    #[error("IK target out of reach: the wrist centre would be {excess:.3} m beyond the arm's {reach:.3} m shoulder-to-wrist reach")]
    OutOfReach {
        /// Distance beyond the reach, tolerances allowed for (m).
        excess: f64,
        /// The chain's shoulder-to-wrist reach (m).
        reach: f64,
    },
    /// The descent from the caller's seed failed and the chain's closed
    /// form has no branch within the joint limits at any sampled arm angle
    /// ([`IkConfig::arm_angle_samples`]), so the other seeds were not run.
    #[error("IK target has no closed-form solution within the joint limits at any of {samples} arm angles (best position error of the seeded descent {best_position_error:.4} m)")]
    NoArmAngle {
        /// Arm angles sampled.
        samples: usize,
        /// Position error reached by the seeded descent.
        best_position_error: f64,
    },
    /// Solutions were found, but the caller's test refused every one
    /// offered ([`RobotModel::solve_ik_accepting`]).
    #[error("IK found {offered} solution(s), all refused (e.g. in self-collision)")]
    Refused {
        /// Distinct solutions offered to the test.
        offered: usize,
    },
    /// The seed has the wrong length.
    #[error("IK seed has {got} values, the model has {expected} active joints")]
    BadSeed {
        /// Model dof.
        expected: usize,
        /// Seed length.
        got: usize,
    },
}

/// Position and orientation error (world frame) of `cur` w.r.t. the target.
fn pose_error(cur: &Isometry3<f64>, target: &IkTarget) -> (Vector3<f64>, Vector3<f64>) {
    let dp = target.pose.translation.vector - cur.translation.vector;
    let dr = if target.free_z_rotation {
        let zc = cur.rotation * Vector3::z();
        let zt = target.pose.rotation * Vector3::z();
        let c = zc.cross(&zt);
        let s = c.norm();
        let ang = s.atan2(zc.dot(&zt));
        if s > 1e-12 {
            c * (ang / s)
        } else if zc.dot(&zt) < 0.0 {
            // Antiparallel: rotate about any axis orthogonal to z.
            (cur.rotation * Vector3::x()) * std::f64::consts::PI
        } else {
            Vector3::zeros()
        }
    } else {
        (target.pose.rotation * cur.rotation.inverse()).scaled_axis()
    };
    (dp, dr)
}

/// The tool pose and Jacobian at the configuration where a solve last
/// converged. A solve seeded with exactly that configuration (the next
/// waypoint of a straight line, say) starts from them instead of
/// computing them again: the same iterations, one forward pass fewer.
/// Keep one per robot model: it does not record which model it was
/// computed for.
#[derive(Clone, Debug, Default)]
pub struct IkWarmStart {
    q: Vec<f64>,
    tool: Isometry3<f64>,
    cols: Vec<Vector6<f64>>,
}

impl IkWarmStart {
    /// The kept tool pose and Jacobian (into `cols`) when they are the ones
    /// at `q` (bit for bit).
    fn at(&self, q: &[f64], cols: &mut [Vector6<f64>]) -> Option<Isometry3<f64>> {
        let same = self.q.len() == q.len()
            && self
                .q
                .iter()
                .zip(q)
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            return None;
        }
        cols[..self.cols.len()].copy_from_slice(&self.cols);
        Some(self.tool)
    }

    /// Keeps the tool pose and Jacobian at `q`.
    fn keep(&mut self, q: &[f64], tool: Isometry3<f64>, cols: &[Vector6<f64>]) {
        self.q.clear();
        self.q.extend_from_slice(q);
        self.tool = tool;
        self.cols.clear();
        self.cols.extend_from_slice(cols);
    }
}

impl RobotModel {
    /// [`RobotModel::solve_ik`] keeping in `warm` the tool pose and
    /// Jacobian where it converges, and starting from the ones `warm`
    /// holds when its seed is that configuration: the same answer, with
    /// less work for chains of solves each seeded with the last one's
    /// solution.
    pub fn solve_ik_warm(
        &self,
        target: &IkTarget,
        seed: Option<&[f64]>,
        cfg: &IkConfig,
        warm: &mut IkWarmStart,
    ) -> Result<IkSolution, IkError> {
        let n = self.dof();
        if let Some(s) = seed {
            if s.len() != n {
                return Err(IkError::BadSeed {
                    expected: n,
                    got: s.len(),
                });
            }
        }
        if let (true, Some(rb)) = (cfg.reach_check, &self.reach) {
            let excess = rb.excess(
                &self.base_pose,
                &self.tool_offset,
                &target.pose,
                target.free_z_rotation,
                cfg.position_tolerance,
                cfg.orientation_tolerance,
            );
            if let Some(excess) = excess.filter(|&e| e > 0.0) {
                return Err(IkError::OutOfReach {
                    excess,
                    reach: rb.reach,
                });
            }
        }
        let mut rng = SplitMix64::new(cfg.rng_seed);
        let mut best = (f64::INFINITY, f64::INFINITY);
        let mut q = vec![0.0; n];
        let mut scratch = IkScratch::new(n);
        let converged =
            |(pe, oe): (f64, f64)| pe <= cfg.position_tolerance && oe <= cfg.orientation_tolerance;
        let solution = |q: Vec<f64>, (pe, oe): (f64, f64), attempts| IkSolution {
            q,
            position_error: pe,
            orientation_error: oe,
            attempts,
        };
        if let Some(s) = seed {
            // The caller's seed; on an S-R-S chain the closed form takes
            // over after `arm_angle_after` iterations (or once the descent
            // has ended).
            let closed = self.closed_form_applies(target, cfg);
            let k = cfg.arm_angle_after;
            let iterations = match (closed, k) {
                (true, k) if k > 0 => k.min(cfg.max_iterations),
                _ => cfg.max_iterations,
            };
            q.copy_from_slice(s);
            self.clamp(&mut q);
            let e = self.dls(target, &mut q, cfg, &mut scratch, iterations, warm);
            if converged(e) {
                return Ok(solution(q, e, 1));
            }
            best = e;
            if closed {
                let polish_from = match self.closed_form(target, cfg, s) {
                    ClosedForm::Nearest(qc) => Some(qc),
                    ClosedForm::Unsure(Some(qw)) => Some(qw),
                    ClosedForm::Unsure(None) | ClosedForm::NotApplicable => None,
                    ClosedForm::Nothing => {
                        return Err(IkError::NoArmAngle {
                            samples: cfg.arm_angle_samples,
                            best_position_error: best.0,
                        })
                    }
                };
                if let Some(qc) = polish_from {
                    q.copy_from_slice(&qc);
                    self.clamp(&mut q);
                    let e = self.dls(target, &mut q, cfg, &mut scratch, cfg.max_iterations, warm);
                    if converged(e) {
                        return Ok(solution(q, e, 2));
                    }
                    if e.0 < best.0 {
                        best = e;
                    }
                }
                // The closed form has decided: the other seeds would
                // descend towards the solutions it found (or had none).
                return Err(IkError::NoSolution {
                    attempts: 2,
                    best_position_error: best.0,
                    best_orientation_error: best.1,
                });
            }
        }
        // The home configuration, then random seeds.
        let mut attempt = usize::from(seed.is_some());
        while attempt < cfg.max_attempts.max(1) {
            if attempt == usize::from(seed.is_some()) {
                q.copy_from_slice(&self.home);
            } else {
                q = self.random_config(&mut rng);
            }
            attempt += 1;
            self.clamp(&mut q);
            let e = self.dls(target, &mut q, cfg, &mut scratch, cfg.max_iterations, warm);
            if converged(e) {
                return Ok(solution(q, e, attempt));
            }
            if e.0 < best.0 {
                best = e;
            }
        }
        Err(IkError::NoSolution {
            attempts: attempt,
            best_position_error: best.0,
            best_orientation_error: best.1,
        })
    }

    /// Solves IK for `target`, trying `seed` (if any), the home
    /// configuration, then deterministic random seeds; a target beyond the
    /// chain's reach is refused first (see [`IkConfig::reach_check`]). On
    /// an S-R-S arm, the closed form decides after a descent from `seed`
    /// that failed or ran [`IkConfig::arm_angle_after`] iterations (see
    /// [`IkConfig::arm_angle_samples`]).
    pub fn solve_ik(
        &self,
        target: &IkTarget,
        seed: Option<&[f64]>,
        cfg: &IkConfig,
    ) -> Result<IkSolution, IkError> {
        self.solve_ik_warm(target, seed, cfg, &mut IkWarmStart::default())
    }

    /// [`RobotModel::solve_ik_warm`] from `seed`, where the solution must
    /// also pass `accept` (for example: free of self-collision). When the
    /// solver's own solution is refused, on an S-R-S arm the closed form's
    /// other solutions ([`crate::SrsArm::ranked_solutions`]: other arm
    /// angles, elbow, shoulder and wrist branches) are polished and
    /// offered, nearest to `seed` first, at most `alternatives` of them.
    /// Without a closed form, or when every offer is refused:
    /// [`IkError::Refused`].
    pub fn solve_ik_accepting(
        &self,
        target: &IkTarget,
        seed: &[f64],
        cfg: &IkConfig,
        warm: &mut IkWarmStart,
        alternatives: usize,
        accept: &mut dyn FnMut(&[f64]) -> bool,
    ) -> Result<IkSolution, IkError> {
        let first = self.solve_ik_warm(target, Some(seed), cfg, warm)?;
        if accept(&first.q) {
            return Ok(first);
        }
        let mut offered = 1;
        let (Some(arm), true) = (self.srs.as_ref(), self.closed_form_applies(target, cfg)) else {
            return Err(IkError::Refused { offered });
        };
        let tip = self.base_pose.inverse() * target.pose * self.tool_offset.inverse();
        let tool_origin = Point3::from(self.tool_offset.translation.vector);
        let lever = (arm.wrist_in_tip() - tool_origin).norm();
        let eps = cfg.position_tolerance + cfg.orientation_tolerance * lever;
        let mut scratch = IkScratch::new(self.dof());
        let mut q = vec![0.0; self.dof()];
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-3);
        let mut tried: Vec<Vec<f64>> = vec![first.q];
        for qc in arm.ranked_solutions(&tip, cfg.arm_angle_samples, eps, seed, alternatives) {
            q.copy_from_slice(&qc);
            self.clamp(&mut q);
            let e = self.dls(target, &mut q, cfg, &mut scratch, cfg.max_iterations, warm);
            if e.0 > cfg.position_tolerance || e.1 > cfg.orientation_tolerance {
                continue;
            }
            if tried.iter().any(|t| same(t, &q)) {
                continue;
            }
            offered += 1;
            if accept(&q) {
                return Ok(IkSolution {
                    q,
                    position_error: e.0,
                    orientation_error: e.1,
                    attempts: offered,
                });
            }
            tried.push(q.clone());
        }
        Err(IkError::Refused { offered })
    }

    /// Whether the closed form ([`RobotModel::closed_form`]) can answer
    /// for `target` under `cfg`.
    fn closed_form_applies(&self, target: &IkTarget, cfg: &IkConfig) -> bool {
        self.srs.is_some()
            && cfg.arm_angle_samples > 0
            && !target.free_z_rotation
            && cfg.max_attempts > 1
    }

    /// The closed-form sweep of `target` (see [`IkConfig::arm_angle_samples`]).
    fn closed_form(&self, target: &IkTarget, cfg: &IkConfig, seed: &[f64]) -> ClosedForm {
        let (Some(arm), true) = (self.srs.as_ref(), self.closed_form_applies(target, cfg)) else {
            return ClosedForm::NotApplicable;
        };
        let tip = self.base_pose.inverse() * target.pose * self.tool_offset.inverse();
        // Within the tolerances the wrist centre may sit off the target's by
        // the position tolerance plus the rotation's lever on it: its
        // distance from the tool origin (both in the tip frame).
        let tool_origin = Point3::from(self.tool_offset.translation.vector);
        let lever = (arm.wrist_in_tip() - tool_origin).norm();
        let eps = cfg.position_tolerance + cfg.orientation_tolerance * lever;
        let sw = arm.sweep(
            &tip,
            cfg.arm_angle_samples,
            cfg.arm_angle_limit_slack,
            eps,
            seed,
        );
        match (sw.nearest, sw.within_slack) {
            (Some(q), _) => ClosedForm::Nearest(q),
            (None, true) => ClosedForm::Unsure(sw.least_outside),
            (None, false) => ClosedForm::Nothing,
        }
    }

    /// One DLS descent from `q` (modified in place) of at most `iterations`
    /// iterations; returns the final errors. Starts from `warm`'s tool pose
    /// and Jacobian when they are those at `q`, and keeps there the ones
    /// where it converges.
    #[allow(clippy::too_many_arguments)]
    fn dls(
        &self,
        target: &IkTarget,
        q: &mut [f64],
        cfg: &IkConfig,
        s: &mut IkScratch,
        iterations: usize,
        warm: &mut IkWarmStart,
    ) -> (f64, f64) {
        let n = self.dof();
        let lambda2 = cfg.damping * cfg.damping;
        let mut last = f64::INFINITY;
        let mut stall = 0;
        for it in 0..iterations {
            let tool = match (it == 0).then(|| warm.at(q, &mut s.cols)).flatten() {
                Some(tool) => tool,
                None => self.jacobian_into(q, &mut s.cols),
            };
            let (dp, dr) = pose_error(&tool, target);
            let (pe, oe) = (dp.norm(), dr.norm());
            if pe <= cfg.position_tolerance && oe <= cfg.orientation_tolerance {
                warm.keep(q, tool, &s.cols[..n]);
                return (pe, oe);
            }
            // Stall detection: restart from another seed early.
            let score = pe + 0.2 * oe;
            if score > last * 0.999 {
                stall += 1;
                if stall > 40 {
                    return (pe, oe);
                }
            } else {
                stall = 0;
            }
            last = last.min(score);
            // Clamp the task-space step for stability.
            let dp = if pe > 0.1 { dp * (0.1 / pe) } else { dp };
            let dr = if oe > 0.5 { dr * (0.5 / oe) } else { dr };
            let mut e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
            if target.free_z_rotation {
                // The rotation about the target z is free: drop it from the
                // Jacobian's angular rows.
                let zt = target.pose.rotation * Vector3::z();
                for c in s.cols.iter_mut().take(n) {
                    let w = Vector3::new(c[3], c[4], c[5]);
                    let w = w - zt * zt.dot(&w);
                    c[3] = w.x;
                    c[4] = w.y;
                    c[5] = w.z;
                }
                let w = Vector3::new(e[3], e[4], e[5]);
                let w = w - zt * zt.dot(&w);
                e[3] = w.x;
                e[4] = w.y;
                e[5] = w.z;
            }
            let mut a = Matrix6::identity() * lambda2;
            for c in s.cols.iter().take(n) {
                a += c * c.transpose();
            }
            let Some(chol) = a.cholesky() else {
                return (pe, oe);
            };
            let y = chol.solve(&e);
            // Null-space bias: z - J⁺ J z with z = k (home - q).
            let mut jz = Vector6::zeros();
            // Fade the bias out near convergence so it cannot hold the
            // solution away from the target through the damping.
            let gain = cfg.nullspace_gain * (score / 0.05).min(1.0);
            for i in 0..n {
                s.z[i] = gain * (self.home[i] - q[i]);
                jz += s.cols[i] * s.z[i];
            }
            let yz = chol.solve(&jz);
            let mut biggest: f64 = 0.0;
            for i in 0..n {
                s.dq[i] = s.cols[i].dot(&y) + s.z[i] - s.cols[i].dot(&yz);
                biggest = biggest.max(s.dq[i].abs());
            }
            let scale = if biggest > cfg.max_step {
                cfg.max_step / biggest
            } else {
                1.0
            };
            for i in 0..n {
                q[i] = (q[i] + s.dq[i] * scale).clamp(self.lower[i], self.upper[i]);
            }
        }
        let (dp, dr) = pose_error(&self.tool_pose(q), target);
        (dp.norm(), dr.norm())
    }
}

/// What the closed-form sweep says about a target.
enum ClosedForm {
    /// No S-R-S structure, a free z rotation, or the sweep is off.
    NotApplicable,
    /// The solution within the limits nearest to the seed.
    Nearest([f64; 7]),
    /// Solutions only within the widened limits: a descent from the one
    /// least beyond them (clamped) decides, then the other seeds.
    Unsure(Option<[f64; 7]>),
    /// No solution even within the widened limits.
    Nothing,
}

struct IkScratch {
    cols: Vec<Vector6<f64>>,
    z: Vec<f64>,
    dq: Vec<f64>,
}

impl IkScratch {
    fn new(n: usize) -> Self {
        IkScratch {
            cols: vec![Vector6::zeros(); n],
            z: vec![0.0; n],
            dq: vec![0.0; n],
        }
    }
}
