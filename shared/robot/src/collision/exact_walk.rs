//! The exact dense motion check, scheduled per body.
//!
//! The dense walk checks the samples `k / n` of a straight joint motion
//! with the exact shapes. Most samples need not be checked for most bodies:
//! a link far from everything cannot reach an obstacle before its distance
//! divided by its displacement bound has passed. So each piece of the
//! check (a link against the environment, a pair of links, the held object
//! against the environment, the held object against a link) keeps its own
//! next sample: checked there, it certifies itself free for as many
//! samples as its distances allow, and only the pieces due at a sample are
//! checked at it. Every piece is free at every sample it skips, so the
//! answer (the first contact, and every contact when all are asked for,
//! in the dense walk's order) is the walk's over every sample.

use super::{
    aabb_point_distance, held_extent, placed_shapes_meet, Body, CheckOptions, CollisionModel,
    CollisionReport, Contact, ExactPrepared, MotionCheck, MotionRates, Obstacle,
};
use crate::environment::{box_distance, Environment};
use nalgebra::{Isometry3, Point3};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::query::intersection_test;
use parry3d_f64::shape::SharedShape;

/// One separately scheduled piece of the exact check, in the order the
/// dense walk checks them at a sample.
#[derive(Clone, Copy, Debug)]
pub(super) enum Piece {
    /// A link's shapes against the environment.
    Link(usize),
    /// A checked pair of links (index into the model's pairs).
    Pair(usize),
    /// The held object against the environment.
    Held,
    /// The held object against a link.
    HeldLink(usize),
}

/// World poses and bounding boxes of the link shapes at the current
/// sample, computed for a link when a piece first needs them.
struct LinkShapes {
    /// Offset of each link's first shape in `placed`.
    offsets: Vec<usize>,
    /// World pose and box per shape.
    placed: Vec<(Isometry3<f64>, Aabb)>,
    /// The sample each link's entries were computed at.
    stamp: Vec<usize>,
}

impl LinkShapes {
    fn new(cm: &CollisionModel) -> Self {
        let mut offsets = Vec::with_capacity(cm.exact.len());
        let mut total = 0;
        for shapes in &cm.exact {
            offsets.push(total);
            total += shapes.len();
        }
        LinkShapes {
            offsets,
            placed: vec![(Isometry3::identity(), Aabb::new_invalid()); total],
            stamp: vec![usize::MAX; cm.exact.len()],
        }
    }

    /// Places the shapes of link `l` at `poses` (sample `k`) unless done.
    fn place(&mut self, cm: &CollisionModel, poses: &[Isometry3<f64>], l: usize, k: usize) {
        if self.stamp[l] != k {
            let o = self.offsets[l];
            for (i, (s, local)) in cm.exact[l].iter().enumerate() {
                let p = poses[l] * local;
                self.placed[o + i] = (p, s.compute_aabb(&p));
            }
            self.stamp[l] = k;
        }
    }

    /// The shapes of link `l` as last placed.
    fn get(&self, cm: &CollisionModel, l: usize) -> &[(Isometry3<f64>, Aabb)] {
        let o = self.offsets[l];
        &self.placed[o..o + cm.exact[l].len()]
    }
}

/// What the exact walk of one motion of a path leaves to the next: per
/// piece, the clearance its certificate still holds past the motion's end
/// (in distance; empty before the first motion). The next motion (the same
/// pieces under the same options) starts from these certificates instead
/// of checking every piece at its first sample, which is the previous
/// motion's last.
#[derive(Clone, Debug, Default)]
pub(crate) struct Carry(Vec<f64>);

/// The displacement bound of `piece` per unit motion parameter (as
/// `piece_time_to_contact` divides by).
pub(super) fn piece_rate(piece: Piece, rates: &MotionRates) -> f64 {
    match piece {
        Piece::Link(l) => rates.links[l],
        Piece::Pair(i) => rates.pairs[i],
        Piece::Held => rates.held,
        Piece::HeldLink(l) => rates.held + rates.links[l],
    }
}

/// The held object's exact shape, its pose at the current sample and
/// bounding box.
struct HeldShape {
    id: u32,
    shape: SharedShape,
    local: Isometry3<f64>,
    pose: Isometry3<f64>,
    aabb: Aabb,
}

impl CollisionModel {
    /// The pieces of the exact check under `opts`, in the dense walk's order.
    pub(super) fn pieces(&self, opts: &CheckOptions) -> Vec<Piece> {
        let mut out: Vec<Piece> = (0..self.model.link_count())
            .filter(|&l| !self.exact[l].is_empty())
            .map(Piece::Link)
            .collect();
        if !opts.skip_self {
            out.extend((0..self.pairs.len()).map(Piece::Pair));
        }
        if let Some(h) = &opts.held {
            out.push(Piece::Held);
            out.extend(
                (0..self.model.link_count())
                    .filter(|&l| {
                        !self.exact[l].is_empty()
                            && !self.model.is_gripper_link(l)
                            && !self.exempt(opts, h.id, Body::Link(l))
                    })
                    .map(Piece::HeldLink),
            );
        }
        out
    }

    /// The exact dense check of `q0 → q1` (see the module documentation),
    /// starting from the certificates in `carry` (those the previous motion
    /// of a path left; none when empty) and, when free, leaving in it the
    /// ones it ends with.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn exact_check_motion_shift(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
        shift: f64,
        carry: &mut Carry,
    ) -> MotionCheck {
        let (n, _) = self.steps(q0, q1, &self.cfg.exact_motion, opts.held.as_ref());
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        self.poses_into(q0, shift, &mut poses);
        let extra = opts.held.as_ref().map(|h| held_extent(&self.model, h));
        let rates = self.motion_rates(q0, q1, &poses, extra);
        let pieces = self.pieces(opts);
        let piece_rates: Vec<f64> = pieces.iter().map(|p| piece_rate(*p, &rates)).collect();
        // Certified free up to this motion parameter (infinite: the piece
        // does not move, its clearance was not measured).
        let mut until = vec![0.0f64; pieces.len()];
        let mut next = vec![0usize; pieces.len()];
        // The certificates the previous motion of a path left.
        if carry.0.len() == pieces.len() {
            for i in 0..pieces.len() {
                let left = carry.0[i];
                if left > 0.0 && piece_rates[i] > 0.0 {
                    until[i] = left / piece_rates[i];
                    let certified = (until[i] * n as f64 * (1.0 - 1e-9)).floor();
                    next[i] = if certified < n as f64 {
                        1 + certified as usize
                    } else {
                        n + 1
                    };
                }
            }
        }
        let mut shapes = LinkShapes::new(self);
        let mut held = opts.held.as_ref().map(|h| {
            let (shape, local) = h.shape.to_parry();
            HeldShape {
                id: h.id,
                shape,
                local: h.tool_from_object * local,
                pose: Isometry3::identity(),
                aabb: Aabb::new_invalid(),
            }
        });
        // The sample `walk` is at (it moves to the sample the closure's
        // skip count names, at most the last).
        let mut k = 0usize;
        let r = self.walk(q0, q1, n, opts, |q, rep| {
            self.poses_into(q, shift, &mut poses);
            if let Some(h) = &mut held {
                h.pose = poses[self.model.tip_link] * self.model.tool_offset * h.local;
                h.aabb = h.shape.compute_aabb(&h.pose);
            }
            for (i, piece) in pieces.iter().enumerate() {
                if next[i] > k {
                    continue;
                }
                let before = rep.contacts.len();
                self.check_piece(
                    env,
                    prep,
                    opts,
                    *piece,
                    &poses,
                    k,
                    &mut shapes,
                    held.as_ref(),
                    rep,
                );
                if rep.contacts.len() > before {
                    next[i] = k + 1;
                    if !opts.all_contacts {
                        break;
                    }
                    continue;
                }
                let time = self.piece_time_to_contact(
                    env,
                    prep,
                    opts,
                    *piece,
                    &poses,
                    held.as_ref(),
                    &rates,
                );
                until[i] = k as f64 / n as f64 + time;
                let certified = (time * n as f64 * (1.0 - 1e-9)).floor();
                next[i] = if certified.is_finite() && certified < n as f64 {
                    k + 1 + certified as usize
                } else {
                    n + 1
                };
            }
            // Samples before the first piece due again are certified.
            let due = next.iter().copied().min().unwrap_or(n + 1).min(n);
            let skip = due.saturating_sub(k + 1);
            k = (k + 1 + skip).min(n);
            skip
        });
        if r.is_free() {
            // What each certificate still holds past the motion's end, in
            // distance (none for a piece that did not move: its clearance
            // was not measured).
            carry.0.clear();
            carry.0.extend(until.iter().zip(&piece_rates).map(|(u, r)| {
                if u.is_finite() {
                    ((u - 1.0) * r).max(0.0)
                } else {
                    0.0
                }
            }));
        }
        r
    }

    /// Checks `piece` exactly at the sample `k` (link poses `poses`),
    /// pushing its contacts (the first only, unless all are asked for).
    #[allow(clippy::too_many_arguments)]
    fn check_piece(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        opts: &CheckOptions,
        piece: Piece,
        poses: &[Isometry3<f64>],
        k: usize,
        shapes: &mut LinkShapes,
        held: Option<&HeldShape>,
        rep: &mut CollisionReport,
    ) {
        let stop = |rep: &CollisionReport| !opts.all_contacts && !rep.is_free();
        match piece {
            Piece::Link(l) => {
                shapes.place(self, poses, l, k);
                let placed = shapes.get(self, l);
                for ((s, _), (p, a)) in self.exact[l].iter().zip(placed) {
                    self.exact_env(env, prep, opts, Body::Link(l), s.as_ref(), p, a, rep);
                    if stop(rep) {
                        return;
                    }
                }
            }
            Piece::Pair(i) => {
                let (a, b) = self.pairs[i];
                shapes.place(self, poses, a, k);
                shapes.place(self, poses, b, k);
                let hit = placed_shapes_meet(
                    &self.exact[a],
                    shapes.get(self, a),
                    &self.exact[b],
                    shapes.get(self, b),
                );
                if hit {
                    rep.push(Contact {
                        body: Body::Link(a),
                        obstacle: Obstacle::Link(b),
                    });
                }
            }
            Piece::Held => {
                let h = held.expect("a held piece has a held object");
                let body = Body::Held(h.id);
                self.exact_env(
                    env,
                    prep,
                    opts,
                    body,
                    h.shape.as_ref(),
                    &h.pose,
                    &h.aabb,
                    rep,
                );
            }
            Piece::HeldLink(l) => {
                let h = held.expect("a held piece has a held object");
                shapes.place(self, poses, l, k);
                let placed = shapes.get(self, l);
                let hit = self.exact[l].iter().zip(placed).any(|((sl, _), (pl, al))| {
                    al.intersects(&h.aabb)
                        && intersection_test(pl, sl.as_ref(), &h.pose, h.shape.as_ref())
                            .unwrap_or(true)
                });
                if hit {
                    rep.push(Contact {
                        body: Body::Held(h.id),
                        obstacle: Obstacle::Link(l),
                    });
                }
            }
        }
    }

    /// A lower bound on the motion time (parameter) before `piece`, free
    /// at `poses`, can reach contact: distances of the bounding spheres of
    /// its exact shapes to the boxes, the bounding boxes of the objects it
    /// may touch and the voxels (through the distance field), or exact
    /// distances between robot shapes whose spheres meet, over its
    /// displacement bound. Infinite for a piece that does not move.
    #[allow(clippy::too_many_arguments)]
    fn piece_time_to_contact(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        opts: &CheckOptions,
        piece: Piece,
        poses: &[Isometry3<f64>],
        held: Option<&HeldShape>,
        rates: &MotionRates,
    ) -> f64 {
        let held_id = opts.held.as_ref().map(|h| h.id);
        let half_diag = env
            .voxels
            .as_ref()
            .map_or(0.0, |v| v.grid().resolution * 0.5 * 3f64.sqrt());
        // Distance from a sphere of `body` to everything static it may
        // touch (a lower bound): the objects it is exempt from do not count.
        let env_gap = |c: &Point3<f64>, r: f64, body: Body| -> f64 {
            let mut d = f64::INFINITY;
            for (bp, cub, _) in &prep.boxes {
                d = d.min(box_distance(&bp.inverse_transform_point(c), &cub.half_extents) - r);
            }
            for (range, ga) in &prep.groups {
                let id = prep.objects[range.start].0;
                if Some(id) == held_id || self.exempt(opts, id, body) {
                    continue;
                }
                d = d.min(aabb_point_distance(ga, c) - r);
            }
            if let Some(v) = &env.voxels {
                d = d.min(v.field().lower_bound(c) - half_diag - r);
            }
            d
        };
        let spheres = |l: usize| {
            self.exact_bounds[l]
                .iter()
                .map(move |(c, r)| (poses[l] * c, *r))
        };
        let held_sphere = |h: &HeldShape| {
            let bs = h.shape.compute_bounding_sphere(&h.pose);
            (bs.center, bs.radius)
        };
        let over = |gap: f64, rate: f64| {
            if rate <= 0.0 {
                f64::INFINITY
            } else {
                gap.max(0.0) / rate
            }
        };
        match piece {
            Piece::Link(l) => {
                let rate = rates.links[l];
                if rate <= 0.0 {
                    return f64::INFINITY;
                }
                let gap = spheres(l)
                    .map(|(c, r)| env_gap(&c, r, Body::Link(l)))
                    .fold(f64::INFINITY, f64::min);
                over(gap, rate)
            }
            Piece::Pair(i) => {
                let rate = rates.pairs[i];
                if rate <= 0.0 {
                    return f64::INFINITY;
                }
                let (a, b) = self.pairs[i];
                let mut g = f64::INFINITY;
                for (ca, ra) in spheres(a) {
                    for (cb, rb) in spheres(b) {
                        g = g.min((ca - cb).norm() - ra - rb);
                    }
                }
                if g <= 0.0 {
                    g = self.exact_pair_distance(poses, a, b);
                }
                over(g, rate)
            }
            Piece::Held => {
                let h = held.expect("a held piece has a held object");
                if rates.held <= 0.0 {
                    return f64::INFINITY;
                }
                let (hc, hr) = held_sphere(h);
                over(env_gap(&hc, hr, Body::Held(h.id)), rates.held)
            }
            Piece::HeldLink(l) => {
                let h = held.expect("a held piece has a held object");
                let rate = rates.held + rates.links[l];
                if rate <= 0.0 {
                    return f64::INFINITY;
                }
                let (hc, hr) = held_sphere(h);
                let mut g = spheres(l)
                    .map(|(c, r)| (c - hc).norm() - r - hr)
                    .fold(f64::INFINITY, f64::min);
                if g <= 0.0 {
                    let oh = opts.held.as_ref().expect("a held piece has a held object");
                    g = self.exact_held_distance(poses, oh, l);
                }
                over(g, rate)
            }
        }
    }
}
