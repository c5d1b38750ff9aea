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
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::query::{distance, intersection_test};
use parry3d_f64::shape::{Cuboid, Shape as ParryShape, SharedShape};
use serde::Serialize;
use std::collections::HashSet;
use std::hash::{BuildHasherDefault, Hasher};

mod advance;
mod exact;
mod exact_walk;
mod spheres;
pub mod sweep;
mod view;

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
    /// Finger opening (m) of the model's finger geometry as loaded (the
    /// widest opening; [`CollisionModel::with_opening`] narrows it).
    pub nominal_finger_opening: f64,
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
            nominal_finger_opening: crate::sda10f::GRIPPER_MAX_OPENING,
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
    /// The finger links and the held object (a lift through the held
    /// object's own surroundings).
    FingersAndHeld,
    /// All gripper links and the held object.
    GripperAndHeld,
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
    /// With `all_contacts`, the exact checks report at most one voxel per
    /// body and voxel group ([`crate::environment::VoxelObstacles::with_groups`]),
    /// the first found, and test no further voxel of a group already met:
    /// for callers that only ask which groups each body meets. No effect
    /// on voxels without groups.
    pub one_voxel_per_group: bool,
}

/// The colliding body of the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Body {
    /// A link (index).
    Link(usize),
    /// The held object (id).
    Held(u32),
}

/// What the body collides with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct Contact {
    /// The robot body.
    pub body: Body,
    /// What it touches.
    pub obstacle: Obstacle,
}

/// Whether anything in `env` could meet a body inside the box `[lo, hi]`:
/// a workspace box's bounding box, an object run's bounding sphere (not
/// the held object's) or a blocked voxel cube overlaps it. `false` means
/// no sphere within the box meets the environment.
fn may_meet_environment(
    env: &Environment,
    prep: &Prepared,
    body: Body,
    lo: &Point3<f64>,
    hi: &Point3<f64>,
) -> bool {
    let overlaps = |c: &Point3<f64>, h: &nalgebra::Vector3<f64>| {
        (0..3).all(|a| c[a] - h[a] <= hi[a] && c[a] + h[a] >= lo[a])
    };
    for b in &env.boxes {
        let r = b.pose.rotation.to_rotation_matrix();
        let h = r.matrix().abs() * b.half_extents;
        if overlaps(&Point3::from(b.pose.translation.vector), &h) {
            return true;
        }
    }
    for (range, gc, gr) in &prep.groups {
        let id = env.objects[range.start].id;
        if *gr < 0.0 || matches!(body, Body::Held(h) if h == id) {
            continue;
        }
        let d2: f64 = (0..3)
            .map(|a| (lo[a] - gc[a]).max(gc[a] - hi[a]).max(0.0).powi(2))
            .sum();
        if d2 <= gr * gr {
            return true;
        }
    }
    if let Some(v) = &env.voxels {
        // Half a voxel more on each side: cubes that only touch count too.
        let e = v.grid().resolution * 0.5;
        let range = v.grid().index_range(
            [lo.x - e, lo.y - e, lo.z - e],
            [hi.x + e, hi.y + e, hi.z + e],
        );
        if let Some((a, b)) = range {
            if v.count_in(a, b) > 0 {
                return true;
            }
        }
    }
    false
}

/// A multiply-rotate hasher for the contact set: contacts are a few small
/// integers, and the default SipHash took about 15 % of a report's exact checks.
#[derive(Clone, Copy, Debug, Default)]
struct ContactHasher(u64);

impl ContactHasher {
    #[inline]
    fn add(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

impl Hasher for ContactHasher {
    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            self.add(u64::from_le_bytes(c.try_into().unwrap_or_default()));
        }
        let mut last = [0u8; 8];
        let rest = chunks.remainder();
        if !rest.is_empty() {
            last[..rest.len()].copy_from_slice(rest);
            self.add(u64::from_le_bytes(last));
        }
    }
    #[inline]
    fn write_u8(&mut self, v: u8) {
        self.add(v as u64);
    }
    #[inline]
    fn write_u32(&mut self, v: u32) {
        self.add(v as u64);
    }
    #[inline]
    fn write_u64(&mut self, v: u64) {
        self.add(v);
    }
    #[inline]
    fn write_usize(&mut self, v: usize) {
        self.add(v as u64);
    }
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }
}

/// Result of a configuration check.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CollisionReport {
    /// Contacts found (the first only, unless all were asked for), each
    /// once, in the order found.
    pub contacts: Vec<Contact>,
    /// The contacts, for constant-time de-duplication (a report of every
    /// contact can list thousands of voxels).
    #[serde(skip)]
    seen: HashSet<Contact, BuildHasherDefault<ContactHasher>>,
}

impl PartialEq for CollisionReport {
    fn eq(&self, other: &Self) -> bool {
        self.contacts == other.contacts
    }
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
        if self.seen.insert(c) {
            self.contacts.push(c);
        }
    }

    fn clear(&mut self) {
        self.contacts.clear();
        self.seen.clear();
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
    /// Bounding sphere (centre in the link frame, radius) of each `exact` shape.
    exact_bounds: Vec<Vec<(Point3<f64>, f64)>>,
    /// Per active joint: bound on the displacement of any robot point per
    /// unit joint motion, without a held object.
    reach: Vec<f64>,
    /// Per active joint: distance bound from the joint to the tool frame
    /// (for a held object), and whether the joint is upstream of the tool.
    tool_reach: Vec<f64>,
    /// Per link, per active joint: bound on the displacement of the link's
    /// points per unit joint motion.
    link_reach: Vec<Vec<f64>>,
    /// Per active joint driving exactly one revolute step one-to-one: that
    /// step's index and its axis in the link frame (the motion checks
    /// tighten the reach bounds with the joint's axis at a motion's start).
    joint_axes: Vec<Option<(usize, Vector3<f64>)>>,
    /// Links with spheres whose pose depends on some active joint.
    moving: Vec<usize>,
    /// Links with spheres that never move (base, pedestal, fixed torso).
    fixed: Vec<usize>,
    /// Per link: the unit direction (link frame) a finger moves in when the
    /// gripper opens; `None` for other links.
    finger_dir: Vec<Option<Vector3<f64>>>,
    cfg: CollisionConfig,
}

/// Obstacle data prepared once per query (bounding spheres of objects).
struct Prepared {
    /// Per environment object: world bounding sphere (centre, radius);
    /// radius < 0 for objects the query ignores entirely (the held one).
    objects: Vec<(Point3<f64>, f64)>,
    /// Runs of consecutive objects with one id (an own-shadow shell is
    /// hundreds of voxel boxes): index range and a bounding sphere of the
    /// run (radius < 0 when the query ignores the id).
    groups: Vec<(std::ops::Range<usize>, Point3<f64>, f64)>,
    /// The held object's cover in its own frame and its bounding sphere.
    cover: Vec<(Point3<f64>, f64)>,
    cover_bound: (Point3<f64>, f64),
}

/// Exact obstacle shapes prepared once per query.
#[derive(Clone, Debug)]
struct ExactPrepared {
    boxes: Vec<(Isometry3<f64>, Cuboid, Aabb)>,
    /// Per object: id, shape, world pose of its parry shape, bounding box.
    objects: Vec<(u32, rummage_geom::Shape, Isometry3<f64>, Aabb)>,
    /// Runs of consecutive objects with one id and the union of their boxes.
    groups: Vec<(std::ops::Range<usize>, Aabb)>,
}

/// An environment with the exact checks' bounding data computed once, for
/// many checks against it (it cannot change afterwards).
#[derive(Clone, Debug)]
pub struct PreparedEnvironment {
    env: Environment,
    exact: ExactPrepared,
}

impl PreparedEnvironment {
    /// Prepares `env`.
    pub fn new(env: Environment) -> Self {
        let exact = CollisionModel::exact_prepare(&env);
        PreparedEnvironment { env, exact }
    }

    /// The environment.
    pub fn env(&self) -> &Environment {
        &self.env
    }
}

/// Checks with the fingers at a given opening (see
/// [`CollisionModel::with_opening`]); the same checks as the model's own
/// methods, which use the nominal (widest) opening.
#[derive(Clone, Copy, Debug)]
pub struct GripperView<'a> {
    cm: &'a CollisionModel,
    /// Displacement of each finger along its opening direction (≤ 0).
    shift: f64,
}

/// World spheres from an iterator, placed on first use and kept (on the
/// stack for up to 32 spheres).
struct PlacedSpheres<I> {
    source: Option<I>,
    buf: [(Point3<f64>, f64); 32],
    len: usize,
    spill: Vec<(Point3<f64>, f64)>,
}

impl<I: Iterator<Item = (Point3<f64>, f64)>> PlacedSpheres<I> {
    fn new(source: I) -> Self {
        PlacedSpheres {
            source: Some(source),
            buf: [(Point3::origin(), 0.0); 32],
            len: 0,
            spill: Vec::new(),
        }
    }

    /// The spheres, placing them the first time.
    fn get(&mut self) -> &[(Point3<f64>, f64)] {
        if let Some(it) = self.source.take() {
            for s in it {
                if self.spill.is_empty() && self.len < self.buf.len() {
                    self.buf[self.len] = s;
                    self.len += 1;
                } else {
                    if self.spill.is_empty() {
                        self.spill.extend_from_slice(&self.buf[..self.len]);
                    }
                    self.spill.push(s);
                }
            }
        }
        if self.spill.is_empty() {
            &self.buf[..self.len]
        } else {
            &self.spill
        }
    }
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
        let exact: Vec<Vec<(SharedShape, Isometry3<f64>)>> = model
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
        let exact_bounds = exact
            .iter()
            .map(|shapes| {
                shapes
                    .iter()
                    .map(|(s, local)| {
                        let bs = s.compute_bounding_sphere(local);
                        (bs.center, bs.radius)
                    })
                    .collect()
            })
            .collect();
        let n = model.link_count();
        // Static links: not downstream of any active joint.
        let mut is_static = vec![false; n];
        is_static[model.tree.root] = true;
        for s in &model.steps {
            let moves =
                matches!(s.source, Source::Active { .. }) && !matches!(s.motion, Motion::Fixed);
            is_static[s.link] = is_static[s.parent] && !moves;
        }
        let with_spheres = |l: &usize| !spheres.link_spheres(*l).is_empty();
        let moving = (0..n)
            .filter(|l| !is_static[*l])
            .filter(with_spheres)
            .collect();
        let fixed = (0..n)
            .filter(|l| is_static[*l])
            .filter(with_spheres)
            .collect();
        // Finger opening directions, from the home configuration: away from
        // the tool's z axis along the tool's y (closing) axis.
        let poses = model.link_poses(model.home());
        let tool = poses[model.tip_link] * model.tool_offset;
        let finger_dir = (0..n)
            .map(|l| {
                if !model.is_finger_link(l) {
                    return None;
                }
                let rel = tool.inverse_transform_point(&Point3::from(poses[l].translation.vector));
                if rel.y.abs() < 1e-9 {
                    return None;
                }
                let w = tool.rotation * Vector3::new(0.0, rel.y.signum(), 0.0);
                Some(poses[l].rotation.inverse_transform_vector(&w))
            })
            .collect();
        let (reach, tool_reach, link_reach) =
            motion_bounds(&model, &spheres, cfg.nominal_finger_opening);
        let joint_axes = single_revolute_steps(&model);
        CollisionModel {
            model,
            spheres,
            allowed,
            pairs,
            exact,
            exact_bounds,
            reach,
            tool_reach,
            link_reach,
            joint_axes,
            moving,
            fixed,
            finger_dir,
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

    /// The finger opening of the model's geometry (the widest, m).
    pub fn nominal_finger_opening(&self) -> f64 {
        self.cfg.nominal_finger_opening
    }

    /// Checks with the fingers at `opening` (m, clamped to
    /// `[0, nominal]`; `None` = nominal). The fingers move along the
    /// closing axis; every other link is unchanged.
    pub fn with_opening(&self, opening: Option<f64>) -> GripperView<'_> {
        let nom = self.cfg.nominal_finger_opening;
        let shift = opening.map_or(0.0, |o| (o.clamp(0.0, nom) - nom) * 0.5);
        GripperView { cm: self, shift }
    }

    /// Link poses for `q` with the fingers moved by `shift`.
    fn poses_into(&self, q: &[f64], shift: f64, out: &mut [Isometry3<f64>]) {
        self.model.link_poses_into(q, out);
        if shift != 0.0 {
            for (l, d) in self.finger_dir.iter().enumerate() {
                if let Some(d) = d {
                    out[l] *= Translation3::from(d * shift);
                }
            }
        }
    }

    /// Whether the exact checks skip object `id` for `body`: the held
    /// object (its scene record is stale) and objects `body` is exempt from.
    fn exact_ignores(&self, opts: &CheckOptions, body: Body, id: u32) -> bool {
        matches!(body, Body::Held(h) if h == id)
            || opts.held.as_ref().is_some_and(|h| h.id == id)
            || self.exempt(opts, id, body)
    }

    fn exempt(&self, opts: &CheckOptions, object: u32, body: Body) -> bool {
        opts.exemptions.iter().any(|e| {
            e.object == object
                && match (e.scope, body) {
                    (ExemptScope::All, _) => true,
                    (ExemptScope::Fingers, Body::Link(l)) => self.model.is_finger_link(l),
                    (ExemptScope::Gripper, Body::Link(l)) => self.model.is_gripper_link(l),
                    (ExemptScope::FingersAndHeld, Body::Link(l)) => self.model.is_finger_link(l),
                    (ExemptScope::FingersAndHeld, Body::Held(_)) => true,
                    (ExemptScope::GripperAndHeld, Body::Link(l)) => self.model.is_gripper_link(l),
                    (ExemptScope::GripperAndHeld, Body::Held(_)) => true,
                    (_, Body::Held(_)) => false,
                }
        })
    }

    /// Fast conservative check of configuration `q`.
    pub fn check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        self.check_config_shift(env, q, opts, 0.0)
    }

    /// Distance between the exact collision shapes of links `a` and `b` at
    /// `poses` (0 when they intersect).
    fn exact_pair_distance(&self, poses: &[Isometry3<f64>], a: usize, b: usize) -> f64 {
        let mut min = f64::INFINITY;
        for (sa, la) in &self.exact[a] {
            let pa = poses[a] * la;
            for (sb, lb) in &self.exact[b] {
                let pb = poses[b] * lb;
                let d = distance(&pa, sa.as_ref(), &pb, sb.as_ref()).unwrap_or(0.0);
                min = min.min(d);
            }
        }
        min
    }

    /// Distance between the exact shapes of link `l` and of the held
    /// object at `poses` (0 when they intersect).
    fn exact_held_distance(&self, poses: &[Isometry3<f64>], h: &HeldObject, l: usize) -> f64 {
        let (s, local) = h.shape.to_parry();
        let p = poses[self.model.tip_link] * self.model.tool_offset * h.tool_from_object * local;
        self.exact[l]
            .iter()
            .map(|(sl, ll)| distance(&(poses[l] * ll), sl.as_ref(), &p, s.as_ref()).unwrap_or(0.0))
            .fold(f64::INFINITY, f64::min)
    }

    fn check_config_shift(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
        shift: f64,
    ) -> CollisionReport {
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        self.poses_into(q, shift, &mut poses);
        let mut rep = CollisionReport::default();
        let prep = self.prepare(env, opts);
        if !opts.all_contacts
            && self
                .clearance(env, &prep, opts, &poses, 0.0, &self.moving, None)
                .is_some()
            && self.fixed_links_clear(env, &prep, opts, &poses)
        {
            return rep;
        }
        self.report_at(env, &prep, opts, 0.0, &poses, &mut rep);
        rep
    }

    /// True when no sphere of a fixed link meets the environment (they do
    /// not move). A link whose spheres' bounding box meets no box, object
    /// bounding sphere or blocked voxel cube is clear without testing its
    /// spheres one by one.
    fn fixed_links_clear(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        poses: &[Isometry3<f64>],
    ) -> bool {
        self.fixed.iter().all(|&l| {
            let p = &poses[l];
            let (mut lo, mut hi) = (
                Point3::from([f64::INFINITY; 3]),
                Point3::from([f64::NEG_INFINITY; 3]),
            );
            for s in self.spheres.link_spheres(l) {
                let c = p * s.center;
                for a in 0..3 {
                    lo[a] = lo[a].min(c[a] - s.radius);
                    hi[a] = hi[a].max(c[a] + s.radius);
                }
            }
            !may_meet_environment(env, prep, Body::Link(l), &lo, &hi)
                || self.link_spheres_clear(env, prep, opts, poses, l)
        })
    }

    /// True when no sphere of link `l` (at `poses`) meets the environment,
    /// testing them one by one.
    fn link_spheres_clear(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        poses: &[Isometry3<f64>],
        l: usize,
    ) -> bool {
        let p = &poses[l];
        let sph = self
            .spheres
            .link_spheres(l)
            .iter()
            .map(move |s| (p * s.center, s.radius));
        let (c, r) = self.spheres.link_bound(l);
        self.spheres_env_clearance(env, prep, opts, Body::Link(l), (p * c, r), sph, 0.0)
            .is_some()
    }

    /// The contacts of the sphere model at `poses` with spheres inflated by
    /// `inflate` (first contact only unless all are asked for).
    fn report_at(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        inflate: f64,
        poses: &[Isometry3<f64>],
        rep: &mut CollisionReport,
    ) {
        // Links against the environment.
        for l in 0..self.model.link_count() {
            let sph = self.spheres.link_spheres(l);
            if sph.is_empty() {
                continue;
            }
            for s in sph {
                let c = poses[l] * s.center;
                if self.sphere_env(env, prep, opts, Body::Link(l), &c, s.radius + inflate, rep) {
                    return;
                }
            }
        }
        // Self-collision.
        if !opts.skip_self {
            for &(a, b) in &self.pairs {
                if crate::self_collision::links_touch(&self.spheres, poses, a, b, inflate)
                    && self.exact_pair_distance(poses, a, b) <= 2.0 * inflate
                {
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
                if self.sphere_env(env, prep, opts, body, c, r + inflate, rep) {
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
    /// held object) for the straight joint-space motion `q0 → q1` (at any
    /// finger opening).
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
    /// (both ends included). Conservative advancement per body (see the
    /// `advance` module): each piece of the check covers the motion for as
    /// long as its clearance lower bound allows and is checked again where
    /// that ends, so a free answer covers the continuous motion. With
    /// `all_contacts`, uniform steps with spheres inflated by half the step.
    pub fn check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.check_motion_shift(env, q0, q1, opts, 0.0, true)
    }

    /// [`CollisionModel::check_motion`] at finger shift `shift`; without
    /// `report`, a collision's report stays empty (its time and
    /// configuration are still given).
    fn check_motion_shift(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
        shift: f64,
        report: bool,
    ) -> MotionCheck {
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        let prep = self.prepare(env, opts);
        if opts.all_contacts {
            let (n, step) = self.steps(q0, q1, &self.cfg.motion, opts.held.as_ref());
            return self.walk(q0, q1, n, opts, |q, rep| {
                self.poses_into(q, shift, &mut poses);
                self.report_at(env, &prep, opts, step * 0.5, &poses, rep);
                0
            });
        }
        match self.advance(
            env,
            &prep,
            opts,
            q0,
            q1,
            shift,
            &mut poses,
            &mut advance::Carry::default(),
        ) {
            None => MotionCheck::Free,
            Some((t, inflate)) => {
                let q: Vec<f64> = q0.iter().zip(q1).map(|(a, b)| a + (b - a) * t).collect();
                self.poses_into(&q, shift, &mut poses);
                let mut rep = CollisionReport::default();
                if report {
                    self.report_at(env, &prep, opts, inflate, &poses, &mut rep);
                }
                MotionCheck::Collision { t, q, report: rep }
            }
        }
    }

    /// The fast check of the motions between consecutive waypoints of
    /// `path` at finger shift `shift`: `None` when all are free, else the
    /// index of the first motion not proved free. Each motion starts from
    /// the certificates the previous one left (see `advance::Carry`), so
    /// a body far from everything is not checked again at every waypoint of
    /// a finely sampled path.
    fn check_path_shift(
        &self,
        env: &Environment,
        path: &[Vec<f64>],
        opts: &CheckOptions,
        shift: f64,
    ) -> Option<usize> {
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        let prep = self.prepare(env, opts);
        let mut carry = advance::Carry::default();
        for (i, w) in path.windows(2).enumerate() {
            let blocked = if opts.all_contacts {
                !self
                    .check_motion_shift(env, &w[0], &w[1], opts, shift, false)
                    .is_free()
            } else {
                self.advance(
                    env, &prep, opts, &w[0], &w[1], shift, &mut poses, &mut carry,
                )
                .is_some()
            };
            if blocked {
                return Some(i);
            }
        }
        None
    }
}

/// True when some shape of one link meets some shape of another: `a` and
/// `b` are the links' shapes, `pa` and `pb` their world poses and bounding
/// boxes (in the same order); boxes first, then parry.
fn placed_shapes_meet(
    a: &[(SharedShape, Isometry3<f64>)],
    pa: &[(Isometry3<f64>, Aabb)],
    b: &[(SharedShape, Isometry3<f64>)],
    pb: &[(Isometry3<f64>, Aabb)],
) -> bool {
    a.iter().zip(pa).any(|((sa, _), (xa, aa))| {
        b.iter().zip(pb).any(|((sb, _), (xb, ab))| {
            aa.intersects(ab) && intersection_test(xa, sa.as_ref(), xb, sb.as_ref()).unwrap_or(true)
        })
    })
}

/// Distance from `p` to the box `a` (0 inside).
fn aabb_point_distance(a: &Aabb, p: &Point3<f64>) -> f64 {
    let d = Vector3::from_fn(|i, _| (a.mins[i] - p[i]).max(p[i] - a.maxs[i]).max(0.0));
    d.norm()
}

/// Runs of consecutive objects of `env` with one id, each with a sphere
/// bounding the members' spheres `bounds` (radius −1 when a member's
/// radius is negative: the query ignores that id).
fn object_groups(
    env: &Environment,
    bounds: &[(Point3<f64>, f64)],
) -> Vec<(std::ops::Range<usize>, Point3<f64>, f64)> {
    same_id_runs(&env.objects)
        .into_iter()
        .map(|range| {
            let members = &bounds[range.clone()];
            let (c, r) = if members.iter().any(|(_, r)| *r < 0.0) {
                (Point3::origin(), -1.0)
            } else if members.len() == 1 {
                members[0]
            } else {
                let n = members.len() as f64;
                let c = Point3::from(
                    members
                        .iter()
                        .fold(nalgebra::Vector3::zeros(), |a, (c, _)| a + c.coords)
                        / n,
                );
                let r = members
                    .iter()
                    .map(|(m, r)| (m - c).norm() + r)
                    .fold(0.0, f64::max);
                (c, r)
            };
            (range, c, r)
        })
        .collect()
}

/// Index ranges of the runs of consecutive objects with one id.
fn same_id_runs(objects: &[crate::environment::EnvObject]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    while start < objects.len() {
        let mut end = start + 1;
        while end < objects.len() && objects[end].id == objects[start].id {
            end += 1;
        }
        out.push(start..end);
        start = end;
    }
    out
}

/// Largest distance from the tool frame's origin to a point of the held object.
/// Smallest gap between two sphere sets, or `None` as soon as one pair is
/// within `limit`.
fn spheres_gap(
    a: impl Iterator<Item = (Point3<f64>, f64)>,
    b: impl Iterator<Item = (Point3<f64>, f64)> + Clone,
    limit: f64,
) -> Option<f64> {
    let mut min = f64::INFINITY;
    for (c, r) in a {
        for (d, q) in b.clone() {
            // The root only when the pair may be the closest one so far.
            let d2 = (c - d).norm_squared();
            let reach = min + r + q;
            if reach > 0.0 && d2 >= reach * reach {
                continue;
            }
            let g = d2.sqrt() - r - q;
            if g <= limit {
                return None;
            }
            min = min.min(g);
        }
    }
    Some(min)
}

fn held_extent(_model: &RobotModel, h: &HeldObject) -> f64 {
    let e = h.shape.half_extents();
    h.tool_from_object.translation.vector.norm() + e.norm()
}

/// Displacement bounds of one motion (see [`CollisionModel::motion_rates`]).
pub(crate) struct MotionRates {
    /// Per link.
    pub links: Vec<f64>,
    /// Per checked pair of links.
    pub pairs: Vec<f64>,
    /// Of the held object's points (0 without one).
    pub held: f64,
}

/// Per active joint: the step it drives and the step's axis (link frame),
/// when it drives exactly one revolute step with multiplier ±1.
fn single_revolute_steps(model: &RobotModel) -> Vec<Option<(usize, Vector3<f64>)>> {
    let mut out: Vec<Option<(usize, Vector3<f64>)>> = vec![None; model.dof()];
    let mut count = vec![0usize; model.dof()];
    for (k, s) in model.steps.iter().enumerate() {
        let Source::Active {
            index, multiplier, ..
        } = s.source
        else {
            continue;
        };
        count[index] += 1;
        if let (Motion::Revolute(a), true) = (s.motion, (multiplier.abs() - 1.0).abs() < 1e-12) {
            out[index] = Some((k, a.into_inner()));
        }
    }
    for (o, c) in out.iter_mut().zip(count) {
        if c != 1 {
            *o = None;
        }
    }
    out
}

/// Per active joint: (bound on point displacement per unit motion over all
/// link spheres, bound on the tool origin's distance to the joint).
#[allow(clippy::type_complexity)]
fn motion_bounds(
    model: &RobotModel,
    spheres: &SphereModel,
    finger_travel: f64,
) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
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
                + if model.is_finger_link(l) {
                    finger_travel
                } else {
                    0.0
                }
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
    let mut link_reach = vec![vec![0.0; model.dof()]; n_links];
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
        for l in 0..n_links {
            if !dist[l].is_nan() {
                link_reach[l][index] += m * per(dist[l] + extent[l]);
            }
        }
        let r = (0..n_links)
            .filter(|&l| !dist[l].is_nan())
            .map(|l| per(dist[l] + extent[l]))
            .fold(0.0, f64::max);
        reach[index] += m * r;
        if !dist[model.tip_link].is_nan() {
            tool_reach[index] += m * per(dist[model.tip_link] + tool_len);
        }
    }
    (reach, tool_reach, link_reach)
}

#[cfg(test)]
mod unit_tests;
