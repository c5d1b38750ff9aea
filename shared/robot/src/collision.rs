//! Collision checking of configurations and motions.
//!
//! Two independent checkers:
//! - the fast one ([`CollisionModel::check_config`], [`CollisionModel::check_motion`])
//!   tests the conservative sphere model against exact obstacle distances
//!   (box, cylinder) and the voxel distance field; it never reports free
//!   when the exact geometry collides, and its motion check inflates the
//!   spheres by half the Cartesian step bound, so a free answer holds for
//!   the continuous straight-line joint motion;
//! - the exact one ([`CollisionModel::exact_check_config`],
//!   [`CollisionModel::exact_check_motion`]) tests the links' real shapes
//!   with parry3d at a dense resolution.

// Index loops over parallel per-link / per-joint arrays read clearer here.
#![allow(clippy::needless_range_loop)]

use crate::environment::{
    box_distance, shape_as_link_shape, shape_distance, Environment, HeldObject,
};
use crate::model::{Motion, RobotModel, Source};
use crate::self_collision::AllowedPairs;
use crate::spheres::{cover_shape, SphereConfig, SphereModel};
use nalgebra::{Isometry3, Point3};
use parry3d_f64::query::intersection_test;
use parry3d_f64::shape::{Cuboid, Shape as ParryShape, SharedShape};
use serde::Serialize;

/// Resolution of a motion check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionResolution {
    /// Largest change of any joint between checked configurations (rad or m).
    pub max_joint_step: f64,
    /// Largest bound on the Cartesian motion of any robot point between
    /// checked configurations (m).
    pub max_cartesian_step: f64,
}

/// Settings of a [`CollisionModel`].
#[derive(Clone, Debug)]
pub struct CollisionConfig {
    /// Sphere-model padding.
    pub spheres: SphereConfig,
    /// Random configurations sampled for the allowed-pair matrix.
    pub self_collision_samples: usize,
    /// Fraction of samples in contact above which a pair is "always" in contact.
    pub always_colliding_fraction: f64,
    /// PRNG seed of the sampling.
    pub seed: u64,
    /// Resolution of the fast motion check.
    pub motion: MotionResolution,
    /// Resolution of the exact dense motion check.
    pub exact_motion: MotionResolution,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            spheres: SphereConfig::default(),
            self_collision_samples: 1000,
            always_colliding_fraction: 0.95,
            seed: 0xC011_1DE5,
            motion: MotionResolution {
                max_joint_step: 0.02,
                max_cartesian_step: 0.01,
            },
            exact_motion: MotionResolution {
                max_joint_step: 0.005,
                max_cartesian_step: 0.003,
            },
        }
    }
}

/// Which robot links an object exemption applies to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ExemptScope {
    /// Only the finger links (an object being grasped, at the grasp).
    Fingers,
    /// All gripper links.
    Gripper,
    /// The whole robot (and the held object).
    All,
}

/// An object that some links may touch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Exemption {
    /// The object id.
    pub object: u32,
    /// Which links may touch it.
    pub scope: ExemptScope,
}

/// Per-query options.
#[derive(Clone, Debug, Default)]
pub struct CheckOptions {
    /// An object fixed to the tool frame.
    pub held: Option<HeldObject>,
    /// Objects some links may touch.
    pub exemptions: Vec<Exemption>,
    /// Collect every contact instead of stopping at the first.
    pub all_contacts: bool,
    /// Skip self-collision checks.
    pub skip_self: bool,
}

/// The colliding body of the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Body {
    /// A link (index).
    Link(usize),
    /// The held object (id).
    Held(u32),
}

/// What the body collides with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Obstacle {
    /// A workspace box (index into [`Environment::boxes`]).
    WorkspaceBox(usize),
    /// An object (id).
    Object(u32),
    /// A blocked voxel.
    Voxel([u32; 3]),
    /// Another link of the robot (index).
    Link(usize),
    /// The held object (id).
    Held(u32),
}

/// One contact.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Contact {
    /// The robot body.
    pub body: Body,
    /// What it touches.
    pub obstacle: Obstacle,
}

/// Result of a configuration check.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct CollisionReport {
    /// Contacts found (the first only, unless all were asked for).
    pub contacts: Vec<Contact>,
}

impl CollisionReport {
    /// True when nothing collides.
    pub fn is_free(&self) -> bool {
        self.contacts.is_empty()
    }

    /// Ids of the colliding objects (sorted, unique).
    pub fn objects(&self) -> Vec<u32> {
        let mut v: Vec<u32> = self
            .contacts
            .iter()
            .filter_map(|c| match c.obstacle {
                Obstacle::Object(id) => Some(id),
                _ => None,
            })
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    fn push(&mut self, c: Contact) {
        if !self.contacts.contains(&c) {
            self.contacts.push(c);
        }
    }

    /// Human-readable contact descriptions.
    pub fn describe(&self, model: &RobotModel) -> Vec<String> {
        let body = |b: &Body| match b {
            Body::Link(l) => format!("link {}", model.link_name(*l)),
            Body::Held(id) => format!("held object {id}"),
        };
        self.contacts
            .iter()
            .map(|c| {
                let what = match c.obstacle {
                    Obstacle::WorkspaceBox(i) => format!("workspace box {i}"),
                    Obstacle::Object(id) => format!("object {id}"),
                    Obstacle::Voxel(v) => format!("voxel {v:?}"),
                    Obstacle::Link(l) => format!("link {}", model.link_name(l)),
                    Obstacle::Held(id) => format!("held object {id}"),
                };
                format!("{} collides with {what}", body(&c.body))
            })
            .collect()
    }
}

/// Result of a motion check.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum MotionCheck {
    /// Every checked configuration is free.
    Free,
    /// A configuration collides.
    Collision {
        /// Interpolation parameter in `[0, 1]` of the first colliding configuration.
        t: f64,
        /// That configuration.
        q: Vec<f64>,
        /// Its contacts (all contacts along the motion when asked for).
        report: CollisionReport,
    },
}

impl MotionCheck {
    /// True for [`MotionCheck::Free`].
    pub fn is_free(&self) -> bool {
        matches!(self, MotionCheck::Free)
    }
}

/// A robot ready for collision checking: the model, its sphere model,
/// the allowed-pair matrix and exact shapes.
#[derive(Clone, Debug)]
pub struct CollisionModel {
    model: RobotModel,
    spheres: SphereModel,
    allowed: AllowedPairs,
    pairs: Vec<(usize, usize)>,
    exact: Vec<Vec<(SharedShape, Isometry3<f64>)>>,
    /// Per active joint: bound on the displacement of any robot point per
    /// unit joint motion, without a held object.
    reach: Vec<f64>,
    /// Per active joint: distance bound from the joint to the tool frame
    /// (for a held object), and whether the joint is upstream of the tool.
    tool_reach: Vec<f64>,
    cfg: CollisionConfig,
}

impl CollisionModel {
    /// Prepares `model` for collision checking.
    pub fn new(model: RobotModel, cfg: CollisionConfig) -> Self {
        let spheres = SphereModel::build(&model, &cfg.spheres);
        let allowed = AllowedPairs::compute(
            &model,
            &spheres,
            cfg.self_collision_samples,
            cfg.always_colliding_fraction,
            cfg.seed,
        );
        let pairs = allowed.checked_pairs();
        let exact = model
            .tree
            .links
            .iter()
            .map(|l| {
                l.collisions
                    .iter()
                    .map(|g| {
                        let (s, local) = g.shape.to_parry();
                        (s, g.origin * local)
                    })
                    .collect()
            })
            .collect();
        let (reach, tool_reach) = motion_bounds(&model, &spheres);
        CollisionModel {
            model,
            spheres,
            allowed,
            pairs,
            exact,
            reach,
            tool_reach,
            cfg,
        }
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The sphere model.
    pub fn spheres(&self) -> &SphereModel {
        &self.spheres
    }

    /// The allowed-pair matrix.
    pub fn allowed_pairs(&self) -> &AllowedPairs {
        &self.allowed
    }

    /// The settings.
    pub fn config(&self) -> &CollisionConfig {
        &self.cfg
    }

    fn exempt(&self, opts: &CheckOptions, object: u32, body: Body) -> bool {
        opts.exemptions.iter().any(|e| {
            e.object == object
                && match (e.scope, body) {
                    (ExemptScope::All, _) => true,
                    (ExemptScope::Fingers, Body::Link(l)) => self.model.is_finger_link(l),
                    (ExemptScope::Gripper, Body::Link(l)) => self.model.is_gripper_link(l),
                    (_, Body::Held(_)) => false,
                }
        })
    }

    /// Sphere against the environment; pushes contacts; returns true when
    /// the check may stop.
    fn sphere_env(
        &self,
        env: &Environment,
        opts: &CheckOptions,
        body: Body,
        c: &Point3<f64>,
        r: f64,
        rep: &mut CollisionReport,
    ) -> bool {
        for (i, b) in env.boxes.iter().enumerate() {
            if box_distance(&b.pose.inverse_transform_point(c), &b.half_extents) <= r {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::WorkspaceBox(i),
                });
                if !opts.all_contacts {
                    return true;
                }
            }
        }
        for o in &env.objects {
            if matches!(body, Body::Held(id) if id == o.id)
                || opts.held.as_ref().is_some_and(|h| h.id == o.id)
            {
                continue;
            }
            if shape_distance(&o.shape, &o.pose.inverse_transform_point(c)) <= r
                && !self.exempt(opts, o.id, body)
            {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::Object(o.id),
                });
                if !opts.all_contacts {
                    return true;
                }
            }
        }
        if let Some(v) = &env.voxels {
            if let Some(ijk) = v.sphere_hit(c, r) {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::Voxel(ijk),
                });
                if !opts.all_contacts {
                    return true;
                }
            }
        }
        false
    }

    /// Fast conservative check of configuration `q`.
    pub fn check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        let mut rep = CollisionReport::default();
        self.check_config_inflated(env, q, opts, 0.0, &mut poses, &mut rep);
        rep
    }

    fn check_config_inflated(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
        inflate: f64,
        poses: &mut [Isometry3<f64>],
        rep: &mut CollisionReport,
    ) {
        self.model.link_poses_into(q, poses);
        // Links against the environment.
        for l in 0..self.model.link_count() {
            let sph = self.spheres.link_spheres(l);
            if sph.is_empty() {
                continue;
            }
            for s in sph {
                let c = poses[l] * s.center;
                if self.sphere_env(env, opts, Body::Link(l), &c, s.radius + inflate, rep) {
                    return;
                }
            }
        }
        // Self-collision.
        if !opts.skip_self {
            for &(a, b) in &self.pairs {
                if crate::self_collision::links_touch(&self.spheres, poses, a, b, inflate) {
                    rep.push(Contact {
                        body: Body::Link(a),
                        obstacle: Obstacle::Link(b),
                    });
                    if !opts.all_contacts {
                        return;
                    }
                }
            }
        }
        // The held object.
        if let Some(h) = &opts.held {
            let pose = poses[self.model.tip_link] * self.model.tool_offset * h.tool_from_object;
            let cover = cover_shape(&shape_as_link_shape(&h.shape), &pose);
            let body = Body::Held(h.id);
            for (c, r) in &cover {
                if self.sphere_env(env, opts, body, c, r + inflate, rep) {
                    return;
                }
            }
            for l in 0..self.model.link_count() {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let hit = self.spheres.link_spheres(l).iter().any(|s| {
                    let c = poses[l] * s.center;
                    cover
                        .iter()
                        .any(|(d, r)| (c - d).norm() <= s.radius + r + 2.0 * inflate)
                });
                if hit {
                    rep.push(Contact {
                        body,
                        obstacle: Obstacle::Link(l),
                    });
                    if !opts.all_contacts {
                        return;
                    }
                }
            }
        }
    }

    /// Bound on the Cartesian displacement of any robot point (and of the
    /// held object) for the straight joint-space motion `q0 → q1`.
    pub fn displacement_bound(&self, q0: &[f64], q1: &[f64], held: Option<&HeldObject>) -> f64 {
        let extra = held.map(|h| held_extent(&self.model, h)).unwrap_or(0.0);
        q0.iter()
            .zip(q1)
            .enumerate()
            .map(|(i, (a, b))| (b - a).abs() * self.reach[i].max(self.tool_reach[i] + extra))
            .sum()
    }

    fn steps(
        &self,
        q0: &[f64],
        q1: &[f64],
        res: &MotionResolution,
        held: Option<&HeldObject>,
    ) -> (usize, f64) {
        let dmax = q0
            .iter()
            .zip(q1)
            .map(|(a, b)| (b - a).abs())
            .fold(0.0, f64::max);
        let bound = self.displacement_bound(q0, q1, held);
        let n = ((dmax / res.max_joint_step)
            .ceil()
            .max((bound / res.max_cartesian_step).ceil()) as usize)
            .max(1);
        (n, bound / n as f64)
    }

    /// Fast conservative check of the straight joint-space motion `q0 → q1`
    /// (both ends included). Spheres are inflated by half the Cartesian step
    /// bound, so a free answer covers the continuous motion.
    pub fn check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let (n, step) = self.steps(q0, q1, &self.cfg.motion, opts.held.as_ref());
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        self.walk(q0, q1, n, opts, |q, rep| {
            self.check_config_inflated(env, q, opts, step * 0.5, &mut poses, rep)
        })
    }

    fn walk(
        &self,
        q0: &[f64],
        q1: &[f64],
        n: usize,
        opts: &CheckOptions,
        mut check: impl FnMut(&[f64], &mut CollisionReport),
    ) -> MotionCheck {
        let mut q = q0.to_vec();
        let mut first: Option<(f64, Vec<f64>)> = None;
        let mut all = CollisionReport::default();
        for k in 0..=n {
            let t = k as f64 / n as f64;
            for i in 0..q.len() {
                q[i] = q0[i] + (q1[i] - q0[i]) * t;
            }
            let mut rep = CollisionReport::default();
            check(&q, &mut rep);
            if !rep.is_free() {
                if first.is_none() {
                    first = Some((t, q.clone()));
                }
                for c in rep.contacts {
                    all.push(c);
                }
                if !opts.all_contacts {
                    break;
                }
            }
        }
        match first {
            None => MotionCheck::Free,
            Some((t, q)) => MotionCheck::Collision { t, q, report: all },
        }
    }

    /// Exact check of configuration `q` with the links' real shapes (parry).
    pub fn exact_check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        let poses = self.model.link_poses(q);
        let mut rep = CollisionReport::default();
        self.exact_at(env, &poses, opts, &mut rep);
        rep
    }

    /// Exact dense check of the straight joint-space motion `q0 → q1` at
    /// the exact-motion resolution (discrete: configurations between samples
    /// are not checked).
    pub fn exact_check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let (n, _) = self.steps(q0, q1, &self.cfg.exact_motion, opts.held.as_ref());
        self.walk(q0, q1, n, opts, |q, rep| {
            let poses = self.model.link_poses(q);
            self.exact_at(env, &poses, opts, rep)
        })
    }

    fn exact_at(
        &self,
        env: &Environment,
        poses: &[Isometry3<f64>],
        opts: &CheckOptions,
        rep: &mut CollisionReport,
    ) {
        let stop = |rep: &CollisionReport| !opts.all_contacts && !rep.is_free();
        for l in 0..self.model.link_count() {
            for (s, local) in &self.exact[l] {
                let p = poses[l] * local;
                self.exact_env(env, opts, Body::Link(l), s.as_ref(), &p, rep);
                if stop(rep) {
                    return;
                }
            }
        }
        if !opts.skip_self {
            for &(a, b) in &self.pairs {
                let hit = self.exact[a].iter().any(|(sa, la)| {
                    self.exact[b].iter().any(|(sb, lb)| {
                        intersection_test(
                            &(poses[a] * la),
                            sa.as_ref(),
                            &(poses[b] * lb),
                            sb.as_ref(),
                        )
                        .unwrap_or(true)
                    })
                });
                if hit {
                    rep.push(Contact {
                        body: Body::Link(a),
                        obstacle: Obstacle::Link(b),
                    });
                    if stop(rep) {
                        return;
                    }
                }
            }
        }
        if let Some(h) = &opts.held {
            let (s, local) = h.shape.to_parry();
            let p =
                poses[self.model.tip_link] * self.model.tool_offset * h.tool_from_object * local;
            let body = Body::Held(h.id);
            self.exact_env(env, opts, body, s.as_ref(), &p, rep);
            if stop(rep) {
                return;
            }
            for l in 0..self.model.link_count() {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let hit = self.exact[l].iter().any(|(sl, ll)| {
                    intersection_test(&(poses[l] * ll), sl.as_ref(), &p, s.as_ref()).unwrap_or(true)
                });
                if hit {
                    rep.push(Contact {
                        body,
                        obstacle: Obstacle::Link(l),
                    });
                    if stop(rep) {
                        return;
                    }
                }
            }
        }
    }

    fn exact_env(
        &self,
        env: &Environment,
        opts: &CheckOptions,
        body: Body,
        s: &dyn ParryShape,
        p: &Isometry3<f64>,
        rep: &mut CollisionReport,
    ) {
        let stop = |rep: &CollisionReport| !opts.all_contacts && !rep.is_free();
        for (i, b) in env.boxes.iter().enumerate() {
            if intersection_test(p, s, &b.pose, &Cuboid::new(b.half_extents)).unwrap_or(true) {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::WorkspaceBox(i),
                });
                if stop(rep) {
                    return;
                }
            }
        }
        for o in &env.objects {
            if matches!(body, Body::Held(id) if id == o.id)
                || opts.held.as_ref().is_some_and(|h| h.id == o.id)
                || self.exempt(opts, o.id, body)
            {
                continue;
            }
            let (os, ol) = o.shape.to_parry();
            if intersection_test(p, s, &(o.pose * ol), os.as_ref()).unwrap_or(true) {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::Object(o.id),
                });
                if stop(rep) {
                    return;
                }
            }
        }
        if let Some(v) = &env.voxels {
            let aabb = s.compute_aabb(p);
            let g = v.grid();
            let Some((lo, hi)) = g.index_range(aabb.mins.into(), aabb.maxs.into()) else {
                return;
            };
            let cube = Cuboid::new(nalgebra::Vector3::repeat(g.resolution * 0.5));
            for k in lo[2]..hi[2] {
                for j in lo[1]..hi[1] {
                    for i in lo[0]..hi[0] {
                        let ijk = [i, j, k];
                        if !v.blocked()[g.linear(ijk)] {
                            continue;
                        }
                        let c = g.center(ijk);
                        if intersection_test(p, s, &Isometry3::translation(c.x, c.y, c.z), &cube)
                            .unwrap_or(true)
                        {
                            rep.push(Contact {
                                body,
                                obstacle: Obstacle::Voxel(ijk),
                            });
                            if stop(rep) {
                                return;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Largest distance from the tool frame's origin to a point of the held object.
fn held_extent(_model: &RobotModel, h: &HeldObject) -> f64 {
    let e = h.shape.half_extents();
    h.tool_from_object.translation.vector.norm() + e.norm()
}

/// Per active joint: (bound on point displacement per unit motion over all
/// link spheres, bound on the tool origin's distance to the joint).
fn motion_bounds(model: &RobotModel, spheres: &SphereModel) -> (Vec<f64>, Vec<f64>) {
    let tree = &model.tree;
    let n_links = tree.links.len();
    // Extent of each link's spheres from its origin.
    let extent: Vec<f64> = (0..n_links)
        .map(|l| {
            spheres
                .link_spheres(l)
                .iter()
                .map(|s| s.center.coords.norm() + s.radius)
                .fold(0.0, f64::max)
        })
        .collect();
    // Prismatic travel adds to lengths.
    let step_len = |s: &crate::model::FkStep| {
        let travel = match (s.motion, tree.parent_joint[s.link]) {
            (Motion::Prismatic(_), Some(j)) => {
                tree.joints[j].lower.abs().max(tree.joints[j].upper.abs())
            }
            _ => 0.0,
        };
        s.origin.translation.vector.norm() + travel
    };
    let mut reach = vec![0.0; model.dof()];
    let mut tool_reach = vec![0.0; model.dof()];
    let tool_len = model.tool_offset.translation.vector.norm();
    for (k, s) in model.steps.iter().enumerate() {
        let Source::Active {
            index, multiplier, ..
        } = s.source
        else {
            continue;
        };
        if matches!(s.motion, Motion::Fixed) {
            continue;
        }
        // Distance bound from this joint to every downstream link origin.
        let mut dist = vec![f64::NAN; n_links];
        dist[s.link] = 0.0;
        for s2 in &model.steps[k + 1..] {
            if !dist[s2.parent].is_nan() {
                dist[s2.link] = dist[s2.parent] + step_len(s2);
            }
        }
        let revolute = matches!(s.motion, Motion::Revolute(_));
        let per = |d: f64| if revolute { d } else { 1.0 };
        let m = multiplier.abs();
        let r = (0..n_links)
            .filter(|&l| !dist[l].is_nan())
            .map(|l| per(dist[l] + extent[l]))
            .fold(0.0, f64::max);
        reach[index] += m * r;
        if !dist[model.tip_link].is_nan() {
            tool_reach[index] += m * per(dist[model.tip_link] + tool_len);
        }
    }
    (reach, tool_reach)
}
