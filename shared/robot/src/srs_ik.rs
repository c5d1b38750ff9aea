//! Closed-form inverse kinematics of 7-joint S-R-S arms, used to refuse
//! unsolvable IK targets without running every descent seed.
//!
//! An S-R-S arm has a spherical shoulder (the first three joint axes meet
//! at a point `S`), an elbow (the fourth joint) and a spherical wrist (the
//! last three axes meet at the wrist centre `W`); the SDA10F's arms are
//! such arms. With the chain written as a product of exponentials
//! `T(q) = e^{ξ₁q₁}…e^{ξ₇q₇}·T₀`:
//! - the wrist joints leave `W` in place and the shoulder joints rotate
//!   about `S`, so `|W − S|` depends on the elbow alone: the elbow angle has
//!   at most two values (Paden–Kahan subproblem 3);
//! - the shoulder rotation must carry the elbow-bent `W` onto the target's
//!   `W`: a one-parameter family, the *arm angle* ψ, the rotation about
//!   the line `S`–`W`;
//! - each shoulder and each wrist rotation splits into its three joint
//!   angles in at most two ways (subproblems 2 and 1).
//!
//! [`SrsArm::sweep`] samples the arm angle outwards from a seed's and
//! returns the solution within the joint limits nearest the seed, or says
//! whether any lies within the limits widened by a slack. It is a
//! resolution-limited search: a target whose solutions all lie in an
//! arm-angle interval narrower than the sampling step is missed, which is
//! why [`RobotModel::solve_ik`](crate::RobotModel::solve_ik) runs it only
//! after the descent from the caller's seed has failed, and why the tests
//! compare it with the descent on many targets.

use crate::model::{Motion, RobotModel, Source};
use nalgebra::{Isometry3, Point3, Rotation3, Unit, Vector3};
use std::f64::consts::PI;

/// Lines closer than this (m) meet.
const MEET: f64 = 1e-7;

/// The closed-form structure of a 7-joint S-R-S chain (root frame, zero
/// configuration).
#[derive(Clone, Debug, PartialEq)]
pub struct SrsArm {
    /// Unit joint axes at the zero configuration.
    axes: [Vector3<f64>; 7],
    /// The shoulder point `S`, where the first three axes meet.
    shoulder: Point3<f64>,
    /// A point on the elbow (fourth) axis.
    elbow: Point3<f64>,
    /// The wrist centre at the zero configuration.
    wrist: Point3<f64>,
    /// The tip link's pose at the zero configuration.
    tip0: Isometry3<f64>,
    /// The wrist centre in the tip link's frame.
    wrist_in_tip: Point3<f64>,
    lower: [f64; 7],
    upper: [f64; 7],
}

/// Rotation about the unit axis `w` (through the origin) by `t`.
fn rot(w: &Vector3<f64>, t: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Unit::new_unchecked(*w), t)
}

/// Subproblem 1: the angle about the unit axis `w` (through the origin)
/// that turns `p`'s component normal to `w` onto `q`'s.
fn sp1(w: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>) -> f64 {
    let pp = p - w * w.dot(p);
    let qq = q - w * w.dot(q);
    w.dot(&pp.cross(&qq)).atan2(pp.dot(&qq))
}

/// An angle with its sine and cosine.
#[derive(Clone, Copy, Debug, Default)]
struct Angle {
    t: f64,
    s: f64,
    c: f64,
}

/// [`sp1`] with the sine and cosine of the angle.
fn sp1a(w: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>) -> Angle {
    let pp = p - w * w.dot(p);
    let qq = q - w * w.dot(q);
    let (y, x) = (w.dot(&pp.cross(&qq)), pp.dot(&qq));
    let r = (x * x + y * y).sqrt();
    if r < 1e-300 {
        return Angle {
            t: 0.0,
            s: 0.0,
            c: 1.0,
        };
    }
    Angle {
        t: y.atan2(x),
        s: y / r,
        c: x / r,
    }
}

/// Subproblem 2: the angle pairs `(t1, t2)` with `R(w1,t1)·R(w2,t2)·p = q`
/// for unit, non-parallel axes through the origin (at most two).
fn sp2(
    w1: &Vector3<f64>,
    w2: &Vector3<f64>,
    p: &Vector3<f64>,
    q: &Vector3<f64>,
) -> ([(Angle, Angle); 2], usize) {
    let w12 = w1.dot(w2);
    let den = w12 * w12 - 1.0;
    let a = (w12 * w2.dot(p) - w1.dot(q)) / den;
    let b = (w12 * w1.dot(q) - w2.dot(p)) / den;
    let n = w1.cross(w2);
    let g2 = (p.norm_squared() - a * a - b * b - 2.0 * a * b * w12) / n.norm_squared();
    let mut out = [(Angle::default(), Angle::default()); 2];
    if g2 < -1e-9 {
        return (out, 0);
    }
    let g = g2.max(0.0).sqrt();
    let count = if g < 1e-9 { 1 } else { 2 };
    for (k, s) in [g, -g].iter().take(count).enumerate() {
        let c = w1 * a + w2 * b + n * *s;
        out[k] = (sp1a(w1, &c, q), sp1a(w2, p, &c));
    }
    (out, count)
}

/// Subproblem 3: the angles about the unit axis `w` (through the origin)
/// that put `R(w,t)·u` at distance `d` from `v` (at most two). A `d` up to
/// `eps` outside the distances the rotation can reach is taken as the
/// nearest one it reaches.
fn sp3(
    w: &Vector3<f64>,
    u: &Vector3<f64>,
    v: &Vector3<f64>,
    d: f64,
    eps: f64,
) -> ([f64; 2], usize) {
    let uu = u - w * w.dot(u);
    let vv = v - w * w.dot(v);
    let axial = w.dot(&(u - v));
    let (nu, nv) = (uu.norm(), vv.norm());
    let mut out = [0.0; 2];
    if nu < 1e-12 || nv < 1e-12 {
        return (out, 0);
    }
    let dmin = ((nu - nv).powi(2) + axial * axial).sqrt();
    let dmax = ((nu + nv).powi(2) + axial * axial).sqrt();
    let d = if d > dmax && d - dmax <= eps {
        dmax
    } else if d < dmin && dmin - d <= eps {
        dmin
    } else {
        d
    };
    let dd = d * d - axial * axial;
    if dd < 0.0 {
        return (out, 0);
    }
    let c = (nu * nu + nv * nv - dd) / (2.0 * nu * nv);
    if c.abs() > 1.0 + 1e-12 {
        return (out, 0);
    }
    let phi = c.clamp(-1.0, 1.0).acos();
    let t0 = sp1(w, u, v);
    out[0] = t0 - phi;
    out[1] = t0 + phi;
    (out, if phi < 1e-12 { 1 } else { 2 })
}

/// `t` or `t ± 2π`, whichever lies within `[lo, hi]` widened by `slack`.
fn within(t: f64, lo: f64, hi: f64, slack: f64) -> Option<f64> {
    [t, t - 2.0 * PI, t + 2.0 * PI]
        .into_iter()
        .find(|v| *v >= lo - slack && *v <= hi + slack)
}

/// The point where the lines `(a, da)` and `(b, db)` meet, if they do.
fn meet(
    a: &Point3<f64>,
    da: &Vector3<f64>,
    b: &Point3<f64>,
    db: &Vector3<f64>,
) -> Option<Point3<f64>> {
    let n = da.cross(db);
    let nn = n.norm_squared();
    if nn < 1e-12 {
        return None;
    }
    let w = b - a;
    if w.dot(&n).abs() / nn.sqrt() > MEET {
        return None;
    }
    Some(a + da * (w.cross(db).dot(&n) / nn))
}

fn off_line(p: &Point3<f64>, a: &Point3<f64>, d: &Vector3<f64>) -> f64 {
    let v = p - a;
    (v - d * v.dot(d)).norm()
}

impl SrsArm {
    /// The closed-form structure of `model`'s chain, or `None` unless it has
    /// exactly seven revolute moving joints in S-R-S form (each driven
    /// one-to-one by its own active joint, in chain order).
    pub fn from_model(model: &RobotModel) -> Option<SrsArm> {
        if model.dof() != 7 {
            return None;
        }
        let zero = [0.0; 7];
        let mut t = Isometry3::identity();
        let mut points = Vec::with_capacity(7);
        let mut axes = Vec::with_capacity(7);
        for &k in &model.chain_steps {
            let s = &model.steps[k];
            t *= s.origin;
            if let Source::Active {
                index, multiplier, ..
            } = s.source
            {
                let Motion::Revolute(a) = s.motion else {
                    return None;
                };
                if index != axes.len() || (multiplier - 1.0).abs() > 1e-12 {
                    return None;
                }
                points.push(Point3::from(t.translation.vector));
                axes.push(t.rotation * a.into_inner());
            }
            if let Some(m) = crate::kinematics::motion_transform(&s.motion, s.source.value(&zero)) {
                t *= m;
            }
        }
        if axes.len() != 7 {
            return None;
        }
        let shoulder = meet(&points[0], &axes[0], &points[1], &axes[1])?;
        let wrist = meet(&points[5], &axes[5], &points[6], &axes[6])?;
        if off_line(&shoulder, &points[2], &axes[2]) > MEET
            || off_line(&wrist, &points[4], &axes[4]) > MEET
            || off_line(&shoulder, &points[3], &axes[3]) < 1e-3
            || off_line(&wrist, &points[3], &axes[3]) < 1e-3
            || [0, 1, 4, 5]
                .iter()
                .any(|&i| axes[i].cross(&axes[i + 1]).norm() < 1e-6)
        {
            return None;
        }
        let mut lower = [0.0; 7];
        let mut upper = [0.0; 7];
        lower.copy_from_slice(model.lower_limits());
        upper.copy_from_slice(model.upper_limits());
        let arm = SrsArm {
            axes: std::array::from_fn(|i| axes[i]),
            shoulder,
            elbow: points[3],
            wrist,
            tip0: t,
            wrist_in_tip: t.inverse_transform_point(&wrist),
            lower,
            upper,
        };
        // The product of exponentials must be the model's FK.
        let mut rng = crate::rng::SplitMix64::new(0x5125);
        let root = model.base_pose.inverse();
        for _ in 0..8 {
            let q = model.random_config(&mut rng);
            let a = arm.tip_pose(&q);
            let b = root * model.tip_pose(&q);
            if (a.translation.vector - b.translation.vector).norm() > 1e-9
                || a.rotation.angle_to(&b.rotation) > 1e-9
            {
                return None;
            }
        }
        Some(arm)
    }

    /// The tip link's pose (root frame) at `q`, by the product of exponentials.
    pub fn tip_pose(&self, q: &[f64]) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        for (i, (w, &angle)) in self.axes.iter().zip(q).enumerate() {
            let r = rot(w, angle);
            let p = self.joint_point(i);
            let shift = p.coords - r * p.coords;
            t *= Isometry3::from_parts(shift.into(), r.into());
        }
        t * self.tip0
    }

    /// A point on joint `i`'s axis at the zero configuration.
    fn joint_point(&self, i: usize) -> Point3<f64> {
        match i {
            0..=2 => self.shoulder,
            3 => self.elbow,
            _ => self.wrist,
        }
    }

    /// The joint solutions (within the limits widened by `slack`) that put
    /// the tip link at `target` (root frame) with arm angle `psi`, measured
    /// from the minimal shoulder rotation; pushed onto `out`.
    pub fn solutions_at(
        &self,
        target: &Isometry3<f64>,
        psi: f64,
        slack: f64,
        out: &mut Vec<[f64; 7]>,
    ) {
        let (sp, cp) = psi.sin_cos();
        for e in self.elbows(target, slack, 0.0) {
            e.solutions(self, sp, cp, slack, out);
        }
    }

    /// The wrist centre in the tip link's frame.
    pub fn wrist_in_tip(&self) -> Point3<f64> {
        self.wrist_in_tip
    }

    /// A solution of `target` (the tip link's pose, root frame) near
    /// `seed`, over `samples` evenly spaced arm angles and within the joint
    /// limits widened by `slack`; a target whose wrist centre lies up to
    /// `reach_eps` (m) beyond the distances the elbow can make counts as at
    /// the nearest of them. The arm angles are visited outwards from
    /// `seed`'s own (per elbow branch); at the first step where some
    /// solution lies within the joint limits, the one nearest to `seed`
    /// (squared joint distance) is taken. Without one, every sample is
    /// visited and the sweep says whether any solution lies within the
    /// widened limits.
    pub fn sweep(
        &self,
        target: &Isometry3<f64>,
        samples: usize,
        slack: f64,
        reach_eps: f64,
        seed: &[f64],
    ) -> Sweep {
        let mut found = Sweep {
            nearest: None,
            within_slack: false,
            least_outside: None,
        };
        let mut least = f64::INFINITY;
        let n = samples.max(1);
        let step = 2.0 * PI / n as f64;
        let elbows = self.elbows(target, slack, reach_eps);
        let starts: Vec<f64> = elbows.iter().map(|e| e.arm_angle_of(self, seed)).collect();
        let (lo, hi) = (&self.lower, &self.upper);
        let mut out = Vec::new();
        let mut best = f64::INFINITY;
        // Rank 0 is the sample nearest the seed's arm angle, then
        // alternately one step further on either side.
        for rank in 0..n {
            let k = (rank as i64 + 1) / 2;
            let offset = if rank % 2 == 1 { k } else { -k };
            for (e, start) in elbows.iter().zip(&starts) {
                let base = ((start + PI) / step).round() as i64;
                let psi = -PI + step * (base + offset).rem_euclid(n as i64) as f64;
                let (sp, cp) = psi.sin_cos();
                out.clear();
                e.solutions(self, sp, cp, slack, &mut out);
                for q in &out {
                    found.within_slack = true;
                    let outside = (0..7)
                        .map(|i| (lo[i] - q[i]).max(q[i] - hi[i]))
                        .fold(0.0, f64::max);
                    if found.nearest.is_none() && outside < least {
                        least = outside;
                        found.least_outside = Some(*q);
                    }
                    if outside <= 0.0 {
                        let d: f64 = q.iter().zip(seed).map(|(a, b)| (a - b) * (a - b)).sum();
                        if d < best {
                            best = d;
                            found.nearest = Some(*q);
                        }
                    }
                }
            }
            if found.nearest.is_some() {
                break;
            }
        }
        found
    }

    /// Every solution of `target` (the tip link's pose, root frame) within
    /// the joint limits at `samples` evenly spaced arm angles (both elbow
    /// branches, every shoulder and wrist branch), nearest to `seed`
    /// (squared joint distance) first, at most `limit`. The alternatives
    /// to [`SrsArm::sweep`]'s nearest one, for a caller that must reject
    /// some (for example a posture in self-collision).
    pub fn ranked_solutions(
        &self,
        target: &Isometry3<f64>,
        samples: usize,
        reach_eps: f64,
        seed: &[f64],
        limit: usize,
    ) -> Vec<[f64; 7]> {
        let n = samples.max(1);
        let step = 2.0 * PI / n as f64;
        let (lo, hi) = (&self.lower, &self.upper);
        let mut all: Vec<(f64, [f64; 7])> = Vec::new();
        let mut out = Vec::new();
        for e in self.elbows(target, 0.0, reach_eps) {
            for k in 0..n {
                let psi = -PI + step * k as f64;
                let (sp, cp) = psi.sin_cos();
                out.clear();
                e.solutions(self, sp, cp, 0.0, &mut out);
                for q in &out {
                    if (0..7).all(|i| q[i] >= lo[i] && q[i] <= hi[i]) {
                        let d: f64 = q.iter().zip(seed).map(|(a, b)| (a - b) * (a - b)).sum();
                        all.push((d, *q));
                    }
                }
            }
        }
        all.sort_by(|a, b| a.0.total_cmp(&b.0));
        all.into_iter().take(limit).map(|(_, q)| q).collect()
    }

    /// The elbow branches of `target` (at most two).
    fn elbows(&self, target: &Isometry3<f64>, slack: f64, reach_eps: f64) -> Vec<Elbow> {
        let ax = &self.axes;
        let s = self.shoulder;
        let to_wt = target * self.wrist_in_tip - s;
        let d = to_wt.norm();
        if d < 1e-9 {
            return Vec::new();
        }
        let n = to_wt / d;
        // The rotation R1…R7 must make (the tip's at zero undone).
        let r_goal = target.rotation.to_rotation_matrix()
            * self.tip0.rotation.to_rotation_matrix().inverse();
        let (u, v) = (any_normal(&ax[2]), any_normal(&ax[6]));
        let (q4s, c4) = sp3(
            &ax[3],
            &(self.wrist - self.elbow),
            &(s - self.elbow),
            d,
            reach_eps,
        );
        let mut out = Vec::with_capacity(2);
        for &t4 in &q4s[..c4] {
            let Some(t4) = within(t4, self.lower[3], self.upper[3], slack) else {
                continue;
            };
            let r4 = rot(&ax[3], t4);
            let w4 = self.elbow + r4 * (self.wrist - self.elbow);
            let Some(r_min) = Rotation3::rotation_between(&(w4 - s), &to_wt) else {
                continue;
            };
            let m = (r_min * r4).inverse();
            out.push(Elbow {
                t4,
                n,
                r_min,
                a3: r_min * ax[2],
                au: r_min * u,
                g6: m * (r_goal * ax[6]),
                gv: m * (r_goal * v),
                m,
                u,
                v,
            });
        }
        out
    }
}

/// One elbow branch of a target: what every arm angle shares. The
/// shoulder rotation at arm angle ψ is `R(n, ψ)·r_min`, which carries
/// axis 3 and `u` to `a3` and `au` turned about `n`; the wrist rotation is
/// `(r_min·R4)ᵀ·R(n, −ψ)·r_goal`.
struct Elbow {
    t4: f64,
    n: Vector3<f64>,
    r_min: Rotation3<f64>,
    a3: Vector3<f64>,
    au: Vector3<f64>,
    m: Rotation3<f64>,
    /// `m·r_goal` applied to axis 7 and to `v` (the turn by −ψ about `n`
    /// becomes one about `m·n` after `m`).
    g6: Vector3<f64>,
    gv: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
}

impl Elbow {
    /// The arm angle (this branch's measure) of configuration `q`'s elbow.
    fn arm_angle_of(&self, arm: &SrsArm, q: &[f64]) -> f64 {
        let ax = &arm.axes;
        let r_s = rot(&ax[0], q[0]) * rot(&ax[1], q[1]) * rot(&ax[2], q[2]);
        let e = arm.elbow - arm.shoulder;
        sp1(&self.n, &(self.r_min * e), &(r_s * e))
    }

    /// The solutions at the arm angle with sine `sp` and cosine `cp`
    /// within the limits widened by `slack`, pushed onto `out`.
    fn solutions(&self, arm: &SrsArm, sp: f64, cp: f64, slack: f64, out: &mut Vec<[f64; 7]>) {
        let ax = &arm.axes;
        let n = &self.n;
        // Shoulder: its rotation R(n, ψ)·r_min applied to axis 3 and to u.
        let (shoulders, count) = spherical(
            [&ax[0], &ax[1], &ax[2]],
            (&arm.lower[..3], &arm.upper[..3], slack),
            &turn(n, sp, cp, &self.a3),
            (&self.u, &turn(n, sp, cp, &self.au)),
        );
        if count == 0 {
            return;
        }
        // Wrist: its rotation m·R(n, −ψ)·r_goal applied to axis 7 and to v.
        let mn = self.m * n;
        let (wrists, wcount) = spherical(
            [&ax[4], &ax[5], &ax[6]],
            (&arm.lower[4..], &arm.upper[4..], slack),
            &turn(&mn, -sp, cp, &self.g6),
            (&self.v, &turn(&mn, -sp, cp, &self.gv)),
        );
        for &[t5, t6, t7] in &wrists[..wcount] {
            for sh in &shoulders[..count] {
                out.push([sh[0], sh[1], sh[2], self.t4, t5, t6, t7]);
            }
        }
    }
}

/// The angles of three joints whose unit axes `w` meet at a point (a
/// spherical shoulder or wrist) that make the rotation `R = R1·R2·R3`,
/// given by its images of the third axis (`w3_image`) and of a vector `u`
/// normal to it (`u_image`), within the limits `(lo, hi)` widened by the
/// slack: at most two.
fn spherical(
    w: [&Vector3<f64>; 3],
    (lo, hi, slack): (&[f64], &[f64], f64),
    w3_image: &Vector3<f64>,
    (u, u_image): (&Vector3<f64>, &Vector3<f64>),
) -> ([[f64; 3]; 2], usize) {
    let mut out = [[0.0; 3]; 2];
    let mut count = 0;
    // R3 leaves axis 3 alone, so R1·R2 carries it to its image.
    let (pairs, np) = sp2(w[0], w[1], w[2], w3_image);
    for (a1, a2) in &pairs[..np] {
        let (Some(t1), Some(t2)) = (
            within(a1.t, lo[0], hi[0], slack),
            within(a2.t, lo[1], hi[1], slack),
        ) else {
            continue;
        };
        // R3·u = R2ᵀ·R1ᵀ·R·u.
        let x = turn(w[1], -a2.s, a2.c, &turn(w[0], -a1.s, a1.c, u_image));
        if let Some(t3) = within(sp1(w[2], u, &x), lo[2], hi[2], slack) {
            out[count] = [t1, t2, t3];
            count += 1;
        }
    }
    (out, count)
}

/// What [`SrsArm::sweep`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sweep {
    /// The solution within the joint limits nearest to the seed.
    pub nearest: Option<[f64; 7]>,
    /// Some solution lies within the widened joint limits.
    pub within_slack: bool,
    /// Without a solution within the limits: the one within the widened
    /// limits that lies least beyond them (the largest excess over the
    /// joints), a seed for a descent that may find a solution between the
    /// sampled arm angles.
    pub least_outside: Option<[f64; 7]>,
}

/// `v` turned about the unit axis `w` by the angle with sine `s` and
/// cosine `c` (Rodrigues' formula).
fn turn(w: &Vector3<f64>, s: f64, c: f64, v: &Vector3<f64>) -> Vector3<f64> {
    v * c + w.cross(v) * s + w * (w.dot(v) * (1.0 - c))
}

/// A unit vector normal to the unit vector `w`.
fn any_normal(w: &Vector3<f64>) -> Vector3<f64> {
    let a = if w.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    w.cross(&a).normalize()
}
