//! The continuous exact motion check: conservative advancement with exact
//! distances.
//!
//! The dense walk ([`super::exact_walk`]) tests samples, so a thin obstacle
//! that a body crosses between two samples goes unseen. The sweep instead
//! certifies every instant of a straight joint motion `q0 → q1`: at a
//! parameter `t` it measures each piece's exact clearance `d` (the smallest
//! distance between the piece's real shapes and what it may not touch),
//! and since no point of the piece moves farther than `rate · Δt` over a
//! parameter step `Δt` (the motion's displacement bounds,
//! [`CollisionModel::motion_rates`]), the piece stays free on
//! `[t, t + d / rate)`; it is measured again where that ends. A piece whose
//! clearance falls to [`SWEEP_CONTACT`] or less is in contact there. The
//! bound is proven, not sampled: a free answer holds for the continuous
//! motion.
//!
//! Voxels are measured exactly within [`VOXEL_SEARCH`] of a shape's
//! bounding box (a voxel farther away is at least that far from the
//! shape), the distance field's lower bound first settling shapes that are
//! farther from every voxel than that.

use super::{
    held_extent, Body, CheckOptions, CollisionModel, CollisionReport, Contact, ExactPrepared,
    MotionCheck, Obstacle,
};
use crate::environment::Environment;
use nalgebra::{Isometry3, Vector3};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::query::distance;
use parry3d_f64::shape::{Cuboid, Shape as ParryShape, SharedShape};

/// Clearance (m) at or below which the sweep reports a contact.
pub const SWEEP_CONTACT: f64 = 2e-5;

/// How far (m) around a shape's bounding box voxels are measured exactly.
pub const VOXEL_SEARCH: f64 = 0.05;

/// Clearance measurements after which a motion counts as colliding (a
/// motion that grazes an obstacle for this long is not certified free).
const MAX_MEASUREMENTS: usize = 500_000;

/// The smallest clearance found so far and what it is to.
struct Nearest {
    d: f64,
    obstacle: Obstacle,
}

impl Nearest {
    fn new() -> Self {
        Nearest {
            d: f64::INFINITY,
            obstacle: Obstacle::WorkspaceBox(0),
        }
    }

    fn offer(&mut self, d: f64, obstacle: Obstacle) {
        if d < self.d {
            self.d = d;
            self.obstacle = obstacle;
        }
    }
}

/// Distance between two boxes (0 when they overlap).
fn aabb_distance(a: &Aabb, b: &Aabb) -> f64 {
    let d = Vector3::from_fn(|i, _| (a.mins[i] - b.maxs[i]).max(b.mins[i] - a.maxs[i]).max(0.0));
    d.norm()
}

/// Exact distance between two placed shapes; 0 when parry cannot tell
/// (conservative: counted as touching).
fn exact(
    p1: &Isometry3<f64>,
    s1: &dyn ParryShape,
    p2: &Isometry3<f64>,
    s2: &dyn ParryShape,
) -> f64 {
    distance(p1, s1, p2, s2).unwrap_or(0.0)
}

impl CollisionModel {
    /// The continuous exact check of `q0 → q1` (see the module
    /// documentation), fingers displaced by `shift`.
    pub(super) fn swept_check_motion_shift(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
        shift: f64,
    ) -> MotionCheck {
        let n_links = self.model.link_count();
        let mut poses = vec![Isometry3::identity(); n_links];
        self.poses_into(q0, shift, &mut poses);
        let extra = opts.held.as_ref().map(|h| held_extent(&self.model, h));
        let rates = self.motion_rates(q0, q1, &poses, extra);
        let pieces = self.pieces(opts);
        let piece_rates: Vec<f64> = pieces
            .iter()
            .map(|p| super::exact_walk::piece_rate(*p, &rates))
            .collect();
        let held = opts.held.as_ref().map(|h| {
            let (shape, local) = h.shape.to_parry();
            (h.id, shape, h.tool_from_object * local)
        });
        // Each piece is certified free up to its due parameter.
        let mut due = vec![0.0f64; pieces.len()];
        let mut measured = 0usize;
        let mut q = q0.to_vec();
        loop {
            let t = due.iter().copied().fold(f64::INFINITY, f64::min);
            if t > 1.0 {
                return MotionCheck::Free;
            }
            for (j, v) in q.iter_mut().enumerate() {
                *v = q0[j] + (q1[j] - q0[j]) * t;
            }
            self.poses_into(&q, shift, &mut poses);
            let held_pose = held
                .as_ref()
                .map(|(_, _, local)| poses[self.model.tip_link] * self.model.tool_offset * local);
            for (i, piece) in pieces.iter().enumerate() {
                if due[i] > t {
                    continue;
                }
                measured += 1;
                let (body, near) = self.exact_piece_clearance(
                    env,
                    prep,
                    opts,
                    *piece,
                    &poses,
                    held.as_ref().zip(held_pose.as_ref()),
                );
                if near.d <= SWEEP_CONTACT || measured > MAX_MEASUREMENTS {
                    let mut report = CollisionReport::default();
                    report.push(Contact {
                        body,
                        obstacle: near.obstacle,
                    });
                    return MotionCheck::Collision {
                        t,
                        q: q.clone(),
                        report,
                    };
                }
                let rate = piece_rates[i];
                let until = if rate > 0.0 {
                    t + near.d / rate
                } else {
                    f64::INFINITY
                };
                // Certified past the end; a piece measured at t = 1 is done.
                due[i] = if t >= 1.0 || until > 1.0 {
                    f64::INFINITY
                } else {
                    until
                };
            }
        }
    }

    /// The exact clearance of `piece` at link poses `poses` (the held
    /// object at its pose, when held) and the body it is measured for.
    #[allow(clippy::type_complexity)]
    fn exact_piece_clearance(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        opts: &CheckOptions,
        piece: super::exact_walk::Piece,
        poses: &[Isometry3<f64>],
        held: Option<(&(u32, SharedShape, Isometry3<f64>), &Isometry3<f64>)>,
    ) -> (Body, Nearest) {
        use super::exact_walk::Piece;
        let mut near = Nearest::new();
        match piece {
            Piece::Link(l) => {
                let body = Body::Link(l);
                for (s, local) in &self.exact[l] {
                    let p = poses[l] * local;
                    self.env_clearance(env, prep, opts, body, s.as_ref(), &p, &mut near);
                }
                (body, near)
            }
            Piece::Pair(i) => {
                let (a, b) = self.pairs[i];
                near.offer(self.exact_pair_distance(poses, a, b), Obstacle::Link(b));
                (Body::Link(a), near)
            }
            Piece::Held => {
                let ((id, shape, _), pose) = held.expect("a held piece has a held object");
                let body = Body::Held(*id);
                self.env_clearance(env, prep, opts, body, shape.as_ref(), pose, &mut near);
                (body, near)
            }
            Piece::HeldLink(l) => {
                let ((id, shape, _), pose) = held.expect("a held piece has a held object");
                for (sl, ll) in &self.exact[l] {
                    near.offer(
                        exact(&(poses[l] * ll), sl.as_ref(), pose, shape.as_ref()),
                        Obstacle::Link(l),
                    );
                }
                (Body::Held(*id), near)
            }
        }
    }

    /// Lowers `near` to the exact distance of shape `s` at `p` (robot body
    /// `body`) from the workspace boxes, the objects it may touch and the
    /// blocked voxels.
    #[allow(clippy::too_many_arguments)]
    fn env_clearance(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        opts: &CheckOptions,
        body: Body,
        s: &dyn ParryShape,
        p: &Isometry3<f64>,
        near: &mut Nearest,
    ) {
        let aabb = s.compute_aabb(p);
        for (i, (bp, c, ba)) in prep.boxes.iter().enumerate() {
            if aabb_distance(&aabb, ba) < near.d {
                near.offer(exact(p, s, bp, c), Obstacle::WorkspaceBox(i));
            }
        }
        for (range, ga) in &prep.groups {
            let id = prep.objects[range.start].0;
            if self.exact_ignores(opts, body, id) || aabb_distance(&aabb, ga) >= near.d {
                continue;
            }
            for (_, os, op, oa) in &prep.objects[range.clone()] {
                if aabb_distance(&aabb, oa) < near.d {
                    let d = os.with_parry(|os, _| exact(p, s, op, os));
                    near.offer(d, Obstacle::Object(id));
                }
            }
        }
        let Some(v) = &env.voxels else { return };
        let g = v.grid();
        let half_diag = g.resolution * 0.5 * 3f64.sqrt();
        let bs = s.compute_bounding_sphere(p);
        let lower = v.field().lower_bound(&bs.center) - half_diag - bs.radius;
        if lower >= near.d.min(VOXEL_SEARCH) {
            near.offer(lower, Obstacle::Voxel([0; 3]));
            return;
        }
        let reach = near.d.min(VOXEL_SEARCH);
        let wide = aabb.loosened(reach);
        // Voxels outside the loosened box are at least `reach` away.
        near.offer(reach.max(lower), Obstacle::Voxel([0; 3]));
        let Some((lo, hi)) = g.index_range(wide.mins.into(), wide.maxs.into()) else {
            return;
        };
        if v.count_in(lo, hi) == 0 {
            return;
        }
        let cube = Cuboid::new(Vector3::repeat(g.resolution * 0.5));
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    let ijk = [i, j, k];
                    if !v.blocked()[g.linear(ijk)] {
                        continue;
                    }
                    let c = g.center(ijk);
                    // The distance to the centre bounds the cube's from below.
                    let lb = s.distance_to_point(p, &c, true) - half_diag;
                    if lb >= near.d {
                        continue;
                    }
                    let d = exact(p, s, &Isometry3::translation(c.x, c.y, c.z), &cube);
                    near.offer(d, Obstacle::Voxel(ijk));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::MotionResolution;
    use super::*;
    use crate::environment::{EnvObject, HeldObject};
    use crate::{CollisionConfig, RobotModel};
    use rummage_geom::{GridSpec, Shape};

    /// A model whose dense walk samples only every 0.5 rad / 1 m (so thin
    /// obstacles fit between its samples).
    fn coarse() -> CollisionModel {
        let cfg = CollisionConfig {
            exact_motion: MotionResolution {
                max_joint_step: 0.5,
                max_cartesian_step: 1.0,
            },
            ..Default::default()
        };
        CollisionModel::new(RobotModel::default_sda10f(), cfg)
    }

    /// The home configuration with the shoulder turned by `a`.
    fn turned(cm: &CollisionModel, a: f64) -> Vec<f64> {
        let mut q = cm.model().home().to_vec();
        q[0] += a;
        q
    }

    /// A 2 mm plate across the tool's path at parameter `t` of the motion
    /// `q0 → q1` (its normal along the tool's direction of travel there).
    fn plate_at(cm: &CollisionModel, q0: &[f64], q1: &[f64], t: f64) -> Environment {
        let at = |s: f64| {
            let q: Vec<f64> = q0.iter().zip(q1).map(|(a, b)| a + (b - a) * s).collect();
            cm.model().tool_pose(&q).translation.vector
        };
        let c = at(t);
        let dir = (at(t + 1e-3) - at(t - 1e-3)).normalize();
        let yaw = dir.y.atan2(dir.x);
        let mut env = Environment::new();
        env.add_object(EnvObject {
            id: 7,
            shape: Shape::Box {
                size: [0.002, 0.03, 0.03],
            },
            pose: Isometry3::from_parts(
                nalgebra::Translation3::from(c),
                nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            ),
        });
        env
    }

    #[test]
    fn a_thin_plate_between_two_samples_is_found() {
        let cm = coarse();
        let (q0, q1) = (turned(&cm, -0.5), turned(&cm, 0.5));
        // Samples of the coarse walk: t = 0, 0.5, 1; the plate is at 0.25.
        let env = plate_at(&cm, &q0, &q1, 0.25);
        let opts = CheckOptions::default();
        let view = cm.with_opening(None);
        assert!(
            view.exact_check_motion(&env, &q0, &q1, &opts).is_free(),
            "the coarse dense walk steps over the plate"
        );
        match view.swept_check_motion(&env, &q0, &q1, &opts) {
            MotionCheck::Collision { t, report, .. } => {
                assert!(t > 0.1 && t < 0.3, "met at t = {t}");
                assert_eq!(report.contacts[0].obstacle, Obstacle::Object(7));
            }
            MotionCheck::Free => panic!("the sweep must meet the plate"),
        }
        // The same motion without the plate is free, as is the plate
        // moved out of the way.
        let mut clear = env.clone();
        clear.objects[0].pose.translation.x += 2.0;
        let r = view.swept_check_motion(&clear, &q0, &q1, &opts);
        assert!(
            r.is_free(),
            "{r:?} {}",
            match &r {
                MotionCheck::Collision { report, .. } => report.describe(cm.model()).join(";"),
                _ => String::new(),
            }
        );
        assert!(view
            .swept_check_motion(&Environment::new(), &q0, &q1, &opts)
            .is_free());
    }

    #[test]
    fn the_sweep_agrees_with_a_fine_walk_on_a_held_object_and_voxels() {
        let cm = CollisionModel::new(RobotModel::default_sda10f(), CollisionConfig::default());
        let (q0, q1) = (turned(&cm, -0.3), turned(&cm, 0.3));
        let held = HeldObject {
            id: 3,
            shape: Shape::Box {
                size: [0.03, 0.03, 0.08],
            },
            tool_from_object: Isometry3::identity(),
        };
        let opts = CheckOptions {
            held: Some(held),
            ..Default::default()
        };
        let view = cm.with_opening(None);
        // A voxel block on the held object's path, then moved aside.
        let mid: Vec<f64> = q0.iter().zip(&q1).map(|(a, b)| (a + b) / 2.0).collect();
        let c = cm.model().tool_pose(&mid).translation.vector;
        let grid = GridSpec {
            origin: [c.x - 0.2, c.y - 0.2, c.z - 0.2],
            resolution: 0.01,
            dims: [40, 40, 40],
        };
        for (dz, expect_free) in [(0.0, false), (0.3, true)] {
            let mut env = Environment::new();
            let blocked: Vec<bool> = (0..grid.len())
                .map(|i| {
                    let p = grid.center(grid.ijk(i));
                    (p.x - c.x).abs() < 0.015
                        && (p.y - c.y).abs() < 0.015
                        && (p.z - c.z + dz).abs() < 0.015
                })
                .collect();
            env.set_voxels(grid, blocked);
            let swept = view.swept_check_motion(&env, &q0, &q1, &opts);
            let dense = view.exact_check_motion(&env, &q0, &q1, &opts);
            assert_eq!(swept.is_free(), expect_free, "{swept:?}");
            assert_eq!(dense.is_free(), expect_free);
        }
    }
}
