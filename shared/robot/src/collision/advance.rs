//! The fast motion check: conservative advancement, scheduled per body.
//!
//! A body whose sphere cover is `d` away from everything it may touch at
//! the motion parameter `s`, and whose points move at most `rate` per unit
//! parameter, cannot touch anything within `d / rate` of `s` on either
//! side. Each piece of the check (a moving link against the environment, a
//! checked pair of links, the held object against the environment, against
//! a moving link, against a fixed link) keeps the parameter up to which it
//! is certified free and is checked again only when the motion reaches the
//! end of that certificate: a link far from everything is checked a few
//! times over a motion that takes the gripper past the clutter in dozens
//! of steps.
//!
//! A check at `s` extends a piece's certificate only when its distance
//! also covers the stretch back to the certificate's end (the check asks
//! for that much clearance); when it does not, the piece is checked again
//! right at the end of its certificate. A piece is checked a little past
//! the end of its certificate (by a margin in distance, half the motion
//! resolution's Cartesian step), so that the certificates of bodies passing
//! near something grow by steps of that margin, and a body closer than a
//! twentieth of the margin where its certificate ends counts as a contact.
//! So a free answer covers the continuous motion.

use super::{held_extent, spheres_gap, Body, CheckOptions, CollisionModel, MotionRates, Prepared};
use crate::environment::Environment;
use nalgebra::{Isometry3, Point3};

/// One separately scheduled piece of the fast motion check.
#[derive(Clone, Copy, Debug)]
enum Piece {
    /// A moving link's spheres against the environment.
    Link(usize),
    /// A checked pair of links (index into the model's pairs).
    Pair(usize),
    /// The held object's cover against the environment.
    Held,
    /// The held object against a moving link.
    HeldLink(usize),
    /// The held object against a fixed link.
    HeldFixed(usize),
}

/// A piece's schedule.
#[derive(Clone, Copy, Debug)]
struct Schedule {
    piece: Piece,
    /// Displacement bound per unit motion parameter.
    rate: f64,
    /// The margin (distance) a check past the certificate's end asks for.
    margin: f64,
    /// Certified free on `[0, covered]`.
    covered: f64,
    /// Where to check next.
    next: f64,
}

/// What the fast check of one motion of a path leaves to the next: the
/// clearance each piece's certificate still holds in distance past the
/// motion's end (empty before the first motion). A piece whose sphere
/// model was `d` away from everything when last checked, and has moved at
/// most `m` since, is still free for another `d - m` of displacement,
/// whatever the motion; so the next motion of the path (the same pieces,
/// other displacement bounds) starts from these certificates instead of
/// checking every piece at its start.
#[derive(Clone, Debug, Default)]
pub(crate) struct Carry(Vec<f64>);

impl Carry {
    /// Starts `pieces` (of the next motion) from the carried certificates.
    fn resume(&self, pieces: &mut [Schedule]) {
        if self.0.len() != pieces.len() {
            return;
        }
        for (p, left) in pieces.iter_mut().zip(&self.0) {
            if *left > 0.0 {
                p.covered = left / p.rate;
                p.next = if p.covered >= 1.0 {
                    f64::INFINITY
                } else {
                    p.covered + p.margin / p.rate
                };
            }
        }
    }

    /// Keeps what `pieces` (of a free motion) certify past its end.
    fn keep(&mut self, pieces: &[Schedule]) {
        self.0.clear();
        self.0
            .extend(pieces.iter().map(|p| ((p.covered - 1.0) * p.rate).max(0.0)));
    }
}

/// The held object's cover at the current sample.
struct HeldCover {
    /// Bounding sphere (world).
    bound: (Point3<f64>, f64),
    /// Cover spheres (world).
    spheres: Vec<(Point3<f64>, f64)>,
}

impl CollisionModel {
    /// The conservative advancement of the straight motion `q0 → q1` (see
    /// the module documentation), after the fixed links' check: `None`
    /// when free, else the motion parameter where a contact could not be
    /// ruled out and the inflation of the spheres for its report (the
    /// margin, 0 for the fixed links at the start).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn advance(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        q0: &[f64],
        q1: &[f64],
        shift: f64,
        poses: &mut [Isometry3<f64>],
        carry: &mut Carry,
    ) -> Option<(f64, f64)> {
        self.poses_into(q0, shift, poses);
        if carry.0.is_empty() && !self.fixed_links_clear(env, prep, opts, poses) {
            return Some((0.0, 0.0));
        }
        // The cover's spheres may reach slightly past the held shape.
        let extra = opts.held.as_ref().map(|h| {
            held_extent(&self.model, h)
                .max(h.tool_from_object.translation.vector.norm() + prep.cover_bound.1)
        });
        let rates = self.motion_rates(q0, q1, poses, extra);
        let mut pieces = self.advance_pieces(opts, &rates);
        carry.resume(&mut pieces);
        let bound = rates.links.iter().fold(rates.held, |a, b| a.max(*b));
        let inflate = (self.cfg.motion.max_cartesian_step * 0.5).min(bound * 0.5);
        let mut q = q0.to_vec();
        let mut s = 0.0f64;
        loop {
            for i in 0..q.len() {
                q[i] = q0[i] + (q1[i] - q0[i]) * s;
            }
            self.poses_into(&q, shift, poses);
            let mut cover: Option<HeldCover> = None;
            for p in pieces.iter_mut() {
                // Due, or due within half its margin; at the motion's
                // end, every piece not yet certified that far (pieces
                // certified to the end are done).
                if p.next == f64::INFINITY || (p.next > s + 0.5 * p.margin / p.rate && s < 1.0) {
                    continue;
                }
                let need = p.rate * (s - p.covered).max(0.0);
                let ask = need.max(p.margin);
                let d = match self.piece_clearance(env, prep, opts, p.piece, poses, &mut cover, ask)
                {
                    Some(d) => Some(d),
                    None => self.piece_clearance(env, prep, opts, p.piece, poses, &mut cover, need),
                };
                let early = s < p.covered;
                match d {
                    // Where the certificate ends, too close is a contact.
                    Some(d) if !early && need == 0.0 && d < 0.05 * p.margin => {
                        return Some((s, inflate));
                    }
                    // The distance covers the stretch back to the
                    // certificate's end.
                    Some(d) => {
                        p.covered = p.covered.max(s + d / p.rate);
                        p.next = if p.covered >= 1.0 {
                            f64::INFINITY
                        } else {
                            p.covered + p.margin / p.rate
                        };
                    }
                    // Checked before its certificate ends: it stands.
                    None if early => {}
                    // Free here, but not certainly before: back to where
                    // the certificate ends.
                    None if need > 0.0 => p.next = p.covered,
                    None => return Some((s, inflate)),
                }
            }
            let next = pieces.iter().map(|p| p.next).fold(f64::INFINITY, f64::min);
            if !next.is_finite() {
                carry.keep(&pieces);
                return None;
            }
            s = next.min(1.0);
        }
    }

    /// The pieces of the fast motion check under `opts` with displacement
    /// bounds `rates`; pieces that do not move are checked once.
    fn advance_pieces(&self, opts: &CheckOptions, rates: &MotionRates) -> Vec<Schedule> {
        let base = self.cfg.motion.max_cartesian_step * 0.5;
        let mut out = Vec::new();
        let mut add = |piece: Piece, rate: f64, factor: f64| {
            let rate = rate.max(1e-12);
            out.push(Schedule {
                piece,
                rate,
                margin: factor * base.min(rate * 0.5),
                covered: 0.0,
                next: 0.0,
            });
        };
        for &l in &self.moving {
            add(Piece::Link(l), rates.links[l], 1.0);
        }
        if !opts.skip_self {
            for (k, r) in rates.pairs.iter().enumerate() {
                add(Piece::Pair(k), *r, 2.0);
            }
        }
        if let Some(h) = &opts.held {
            add(Piece::Held, rates.held, 1.0);
            let may_touch = |l: usize| {
                !self.model.is_gripper_link(l) && !self.exempt(opts, h.id, Body::Link(l))
            };
            for &l in self.moving.iter().filter(|&&l| may_touch(l)) {
                add(Piece::HeldLink(l), rates.links[l] + rates.held, 2.0);
            }
            for &l in self.fixed.iter().filter(|&&l| may_touch(l)) {
                add(Piece::HeldFixed(l), rates.held, 1.0);
            }
        }
        out
    }

    /// A lower bound of `piece`'s clearance at `poses`, or `None` when it
    /// may be within `limit` (the held object's cover is placed in `cover`
    /// when first needed).
    #[allow(clippy::too_many_arguments)]
    fn piece_clearance(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        piece: Piece,
        poses: &[Isometry3<f64>],
        cover: &mut Option<HeldCover>,
        limit: f64,
    ) -> Option<f64> {
        let link_spheres = |l: usize| {
            let p = poses[l];
            self.spheres
                .link_spheres(l)
                .iter()
                .map(move |s| (p * s.center, s.radius))
        };
        let link_bound = |l: usize| {
            let (c, r) = self.spheres.link_bound(l);
            (poses[l] * c, r)
        };
        if matches!(
            piece,
            Piece::Held | Piece::HeldLink(_) | Piece::HeldFixed(_)
        ) && cover.is_none()
        {
            let h = opts.held.as_ref().expect("a held piece has a held object");
            let pose = poses[self.model.tip_link] * self.model.tool_offset * h.tool_from_object;
            let (cc, cr) = prep.cover_bound;
            *cover = Some(HeldCover {
                bound: (pose * cc, cr),
                spheres: prep.cover.iter().map(|(c, r)| (pose * c, *r)).collect(),
            });
        }
        let held = || cover.as_ref().expect("the cover is placed above");
        let checked = |g: f64| (g > limit).then_some(g);
        match piece {
            Piece::Link(l) => self.spheres_env_clearance(
                env,
                prep,
                opts,
                Body::Link(l),
                link_bound(l),
                link_spheres(l),
                limit,
            ),
            Piece::Pair(k) => {
                let (a, b) = self.pairs[k];
                let ((ca, ra), (cb, rb)) = (link_bound(a), link_bound(b));
                let g = (ca - cb).norm() - ra - rb;
                if g > limit {
                    return Some(g);
                }
                // The sphere covers overshoot the links by up to a
                // centimetre: when they touch, the exact shapes decide.
                let g = spheres_gap(link_spheres(a), link_spheres(b), limit)
                    .unwrap_or_else(|| self.exact_pair_distance(poses, a, b));
                checked(g)
            }
            Piece::Held => {
                let h = opts.held.as_ref().expect("a held piece has a held object");
                let c = held();
                self.spheres_env_clearance(
                    env,
                    prep,
                    opts,
                    Body::Held(h.id),
                    c.bound,
                    c.spheres.iter().copied(),
                    limit,
                )
            }
            Piece::HeldLink(l) => {
                let c = held();
                let (lc, lr) = link_bound(l);
                let g = (lc - c.bound.0).norm() - lr - c.bound.1;
                if g > limit {
                    return Some(g);
                }
                // Both covers overshoot: when they touch, the exact shapes decide.
                let g = spheres_gap(link_spheres(l), c.spheres.iter().copied(), limit)
                    .unwrap_or_else(|| {
                        let h = opts.held.as_ref().expect("a held piece has a held object");
                        self.exact_held_distance(poses, h, l)
                    });
                checked(g)
            }
            Piece::HeldFixed(l) => {
                let c = held();
                let (lc, lr) = link_bound(l);
                let g = (lc - c.bound.0).norm() - lr - c.bound.1;
                if g > limit {
                    return Some(g);
                }
                spheres_gap(link_spheres(l), c.spheres.iter().copied(), limit)
            }
        }
    }
}
