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
mod exact_walk;
pub mod sweep;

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

impl<'a> GripperView<'a> {
    /// The finger opening of this view (m).
    pub fn opening(&self) -> f64 {
        self.cm.cfg.nominal_finger_opening + 2.0 * self.shift
    }

    /// Link poses with the fingers at this view's opening.
    pub fn link_poses_into(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        self.cm.poses_into(q, self.shift, out)
    }

    /// The exact collision shapes of every link at `q`, in world poses.
    pub fn world_shapes(&self, q: &[f64]) -> Vec<(SharedShape, Isometry3<f64>)> {
        let mut poses = vec![Isometry3::identity(); self.cm.model.link_count()];
        self.link_poses_into(q, &mut poses);
        self.cm
            .exact
            .iter()
            .zip(&poses)
            .flat_map(|(shapes, p)| shapes.iter().map(move |(s, l)| (s.clone(), p * l)))
            .collect()
    }

    /// Fast conservative check of configuration `q`.
    pub fn check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        self.cm.check_config_shift(env, q, opts, self.shift)
    }

    /// Fast conservative check of the straight joint-space motion `q0 → q1`.
    pub fn check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.cm
            .check_motion_shift(env, q0, q1, opts, self.shift, true)
    }

    /// True when [`GripperView::check_motion`] finds the motion free (the
    /// same check, without building a collision's report).
    pub fn motion_free(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        self.cm
            .check_motion_shift(env, q0, q1, opts, self.shift, false)
            .is_free()
    }

    /// The fast check of the motions along `path` (consecutive waypoints),
    /// as [`GripperView::motion_free`] of each in turn but carrying each
    /// body's clearance certificate from one motion to the next: `None`
    /// when all are free, else the index of the first motion (from
    /// `path[i]` to `path[i + 1]`) not proved free.
    pub fn path_blocked_at(
        &self,
        env: &Environment,
        path: &[Vec<f64>],
        opts: &CheckOptions,
    ) -> Option<usize> {
        self.cm.check_path_shift(env, path, opts, self.shift)
    }

    /// True when the sphere model at `q` clears everything by `margin`
    /// (self pairs by twice that).
    #[cfg(test)]
    pub(crate) fn clear_by(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
        margin: f64,
    ) -> bool {
        let cm = self.cm;
        let mut poses = vec![Isometry3::identity(); cm.model.link_count()];
        cm.poses_into(q, self.shift, &mut poses);
        let prep = cm.prepare(env, opts);
        cm.clearance(env, &prep, opts, &poses, margin, &cm.moving, None)
            .is_some()
    }

    /// Exact check of configuration `q`.
    pub fn exact_check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        let prep = CollisionModel::exact_prepare(env);
        self.cm
            .exact_check_config_shift(env, &prep, q, opts, self.shift)
    }

    /// [`GripperView::exact_check_config`] in a prepared environment.
    pub fn exact_check_config_prepared(
        &self,
        env: &PreparedEnvironment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        self.cm
            .exact_check_config_shift(&env.env, &env.exact, q, opts, self.shift)
    }

    /// True when, at `q`, some gripper link's exact shape meets the
    /// environment (not the robot, not the held object). The gripper's
    /// pose is the tool's, so every arm posture with this tool pose meets
    /// it too.
    pub fn exact_gripper_meets_environment(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        self.gripper_meets(env, &CollisionModel::exact_prepare(env), q, opts)
    }

    /// [`GripperView::exact_gripper_meets_environment`] in a prepared
    /// environment.
    pub fn exact_gripper_meets_prepared(
        &self,
        env: &PreparedEnvironment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        self.gripper_meets(&env.env, &env.exact, q, opts)
    }

    fn gripper_meets(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        q: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        let cm = self.cm;
        let mut poses = vec![Isometry3::identity(); cm.model.link_count()];
        cm.poses_into(q, self.shift, &mut poses);
        let first = CheckOptions {
            all_contacts: false,
            ..opts.clone()
        };
        let mut rep = CollisionReport::default();
        for l in (0..cm.model.link_count()).filter(|&l| cm.model.is_gripper_link(l)) {
            for (s, local) in &cm.exact[l] {
                let p = poses[l] * local;
                let a = s.compute_aabb(&p);
                cm.exact_env(
                    env,
                    prep,
                    &first,
                    Body::Link(l),
                    s.as_ref(),
                    &p,
                    &a,
                    &mut rep,
                );
                if !rep.is_free() {
                    return true;
                }
            }
        }
        false
    }

    /// Exact dense check of the straight joint-space motion `q0 → q1`.
    pub fn exact_check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let prep = CollisionModel::exact_prepare(env);
        self.cm.exact_check_motion_shift(
            env,
            &prep,
            q0,
            q1,
            opts,
            self.shift,
            &mut exact_walk::Carry::default(),
        )
    }

    /// The continuous exact check of the straight joint-space motion
    /// `q0 → q1`: every instant of it, not samples ([`sweep`]).
    pub fn swept_check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let prep = CollisionModel::exact_prepare(env);
        self.cm
            .swept_check_motion_shift(env, &prep, q0, q1, opts, self.shift)
    }

    /// [`GripperView::swept_check_motion`] in a prepared environment.
    pub fn swept_check_motion_prepared(
        &self,
        env: &PreparedEnvironment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.cm
            .swept_check_motion_shift(&env.env, &env.exact, q0, q1, opts, self.shift)
    }

    /// The exact dense check of the motions between consecutive waypoints
    /// of `path`, as [`GripperView::exact_check_motion`] of each in turn
    /// (the same answer) but carrying each body's clearance certificate
    /// from one motion to the next: `None` when all are free, else the
    /// index of the first motion with a contact and its check.
    pub fn exact_check_path(
        &self,
        env: &Environment,
        path: &[Vec<f64>],
        opts: &CheckOptions,
    ) -> Option<(usize, MotionCheck)> {
        let prep = CollisionModel::exact_prepare(env);
        self.cm
            .exact_check_path_shift(env, &prep, path, opts, self.shift)
    }

    /// [`GripperView::exact_check_path`] in a prepared environment.
    pub fn exact_check_path_prepared(
        &self,
        env: &PreparedEnvironment,
        path: &[Vec<f64>],
        opts: &CheckOptions,
    ) -> Option<(usize, MotionCheck)> {
        self.cm
            .exact_check_path_shift(&env.env, &env.exact, path, opts, self.shift)
    }

    /// [`GripperView::exact_check_motion`] in a prepared environment
    /// (its bounding data computed once for many checks).
    pub fn exact_check_motion_prepared(
        &self,
        env: &PreparedEnvironment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.cm.exact_check_motion_shift(
            &env.env,
            &env.exact,
            q0,
            q1,
            opts,
            self.shift,
            &mut exact_walk::Carry::default(),
        )
    }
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

    /// Sphere against the environment; pushes contacts; returns true when
    /// the check may stop.
    #[allow(clippy::too_many_arguments)]
    fn sphere_env(
        &self,
        env: &Environment,
        prep: &Prepared,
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
        for (range, gc, gr) in &prep.groups {
            let id = env.objects[range.start].id;
            if *gr < 0.0
                || matches!(body, Body::Held(h) if h == id)
                || (c - gc).norm() > r + gr
                || self.exempt(opts, id, body)
            {
                continue;
            }
            for k in range.clone() {
                let (o, (oc, or)) = (&env.objects[k], prep.objects[k]);
                if (c - oc).norm() > r + or {
                    continue;
                }
                if shape_distance(&o.shape, &o.pose.inverse_transform_point(c)) <= r {
                    rep.push(Contact {
                        body,
                        obstacle: Obstacle::Object(id),
                    });
                    if !opts.all_contacts {
                        return true;
                    }
                    // One contact per run: its members share the id.
                    break;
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

    fn prepare(&self, env: &Environment, opts: &CheckOptions) -> Prepared {
        let held_id = opts.held.as_ref().map(|h| h.id);
        let objects: Vec<(Point3<f64>, f64)> = env
            .objects
            .iter()
            .map(|o| {
                let r = if Some(o.id) == held_id {
                    -1.0
                } else {
                    o.shape.half_extents().norm()
                };
                (Point3::from(o.pose.translation.vector), r)
            })
            .collect();
        let groups = object_groups(env, &objects);
        let (cover, cover_bound) = match &opts.held {
            Some(h) => {
                let cover = cover_shape(&shape_as_link_shape(&h.shape), &Isometry3::identity());
                let r = cover
                    .iter()
                    .map(|(c, r)| c.coords.norm() + r)
                    .fold(0.0, f64::max);
                (cover, (Point3::origin(), r))
            }
            None => (Vec::new(), (Point3::origin(), 0.0)),
        };
        Prepared {
            objects,
            groups,
            cover,
            cover_bound,
        }
    }

    /// Lower bound of the clearance of spheres `sph` (world centres through
    /// `pose`, bounding sphere `bound` in world) to the environment, or
    /// `None` when one of them inflated by `margin` touches an obstacle.
    #[allow(clippy::too_many_arguments)]
    fn spheres_env_clearance<'s>(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        body: Body,
        bound: (Point3<f64>, f64),
        sph: impl Iterator<Item = (Point3<f64>, f64)> + Clone + 's,
        margin: f64,
    ) -> Option<f64> {
        let (bc, br) = bound;
        let mut min = f64::INFINITY;
        // The spheres are placed once, when the first obstacle is near
        // enough to need them (most calls need none).
        let mut sph = PlacedSpheres::new(sph);
        for b in &env.boxes {
            let g = box_distance(&b.pose.inverse_transform_point(&bc), &b.half_extents) - br;
            if g > margin {
                min = min.min(g);
                continue;
            }
            for &(c, r) in sph.get() {
                let d = box_distance(&b.pose.inverse_transform_point(&c), &b.half_extents) - r;
                if d <= margin {
                    return None;
                }
                min = min.min(d);
            }
        }
        for (range, gc, gr) in &prep.groups {
            let id = env.objects[range.start].id;
            if *gr < 0.0 || matches!(body, Body::Held(h) if h == id) {
                continue;
            }
            let g = (bc - gc).norm() - br - gr;
            if g > margin {
                min = min.min(g);
                continue;
            }
            if self.exempt(opts, id, body) {
                continue;
            }
            for k in range.clone() {
                let (o, (oc, or)) = (&env.objects[k], prep.objects[k]);
                let g = (bc - oc).norm() - br - or;
                if g > margin {
                    min = min.min(g);
                    continue;
                }
                for &(c, r) in sph.get() {
                    // A sphere whose gap to the object's bounding sphere is
                    // already no less than the minimum cannot lower it (nor
                    // reach `margin`, which the minimum exceeds).
                    let reach = min + r + or;
                    if reach.is_finite() && (c - oc).norm_squared() >= reach * reach {
                        continue;
                    }
                    let d = shape_distance(&o.shape, &o.pose.inverse_transform_point(&c)) - r;
                    if d <= margin {
                        return None;
                    }
                    min = min.min(d);
                }
            }
        }
        if let Some(v) = &env.voxels {
            let half_diag = v.grid().resolution * 0.5 * 3f64.sqrt();
            let g = v.field().lower_bound(&bc) - half_diag - br;
            if g > margin {
                min = min.min(g);
            } else {
                let reach = margin.max(v.grid().resolution);
                for &(c, r) in sph.get() {
                    let d = v.field().lower_bound(&c) - half_diag - r;
                    if d > margin {
                        min = min.min(d);
                        continue;
                    }
                    let d = v.sphere_clearance(&c, r, reach);
                    if d <= margin {
                        return None;
                    }
                    min = min.min(d);
                }
            }
        }
        Some(min)
    }

    /// Lower bound of the sphere model's clearance at `poses` (self pairs and
    /// the held object against the links count half: both sides move), or
    /// `None` when something is within `margin`.
    #[allow(clippy::too_many_arguments)]
    fn clearance(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        poses: &[Isometry3<f64>],
        margin: f64,
        links: &[usize],
        rates: Option<(&[f64], &[f64], f64)>,
    ) -> Option<f64> {
        // Displacement bounds of each link and of the held object over the
        // motion: the result is a time (motion parameter) to contact.
        let rate = |l: usize| rates.map_or(1.0, |(r, _, _)| r[l]).max(1e-12);
        let pair_rate = |k: usize| rates.map_or(2.0, |(_, p, _)| p[k]).max(1e-12);
        let held_rate = rates.map_or(1.0, |(_, _, h)| h).max(1e-12);
        let mut min = f64::INFINITY;
        for &l in links {
            let p = &poses[l];
            let (c, r) = self.spheres.link_bound(l);
            let sph = self
                .spheres
                .link_spheres(l)
                .iter()
                .map(move |s| (p * s.center, s.radius));
            let d = self.spheres_env_clearance(
                env,
                prep,
                opts,
                Body::Link(l),
                (p * c, r),
                sph,
                margin,
            )?;
            min = min.min(d / rate(l));
        }
        if !opts.skip_self {
            for (k, &(a, b)) in self.pairs.iter().enumerate() {
                let (ca, ra) = self.spheres.link_bound(a);
                let (cb, rb) = self.spheres.link_bound(b);
                let g = (poses[a] * ca - poses[b] * cb).norm() - ra - rb;
                let pr = pair_rate(k);
                if g > 2.0 * margin {
                    min = min.min(g / pr);
                    continue;
                }
                let ab = poses[b].inv_mul(&poses[a]);
                let sa = self
                    .spheres
                    .link_spheres(a)
                    .iter()
                    .map(|s| (ab * s.center, s.radius));
                let sb = self
                    .spheres
                    .link_spheres(b)
                    .iter()
                    .map(|t| (t.center, t.radius));
                // The sphere covers overshoot the links by up to a
                // centimetre: when they touch, the exact shapes decide.
                let g = match spheres_gap(sa, sb, 2.0 * margin) {
                    Some(g) => g,
                    None => self.exact_pair_distance(poses, a, b),
                };
                if g <= 2.0 * margin {
                    return None;
                }
                min = min.min(g / pr);
            }
        }
        if let Some(h) = &opts.held {
            let pose = poses[self.model.tip_link] * self.model.tool_offset * h.tool_from_object;
            let body = Body::Held(h.id);
            let (cc, cr) = prep.cover_bound;
            let hb = (pose * cc, cr);
            let sph = prep.cover.iter().map(|(c, r)| (pose * c, *r));
            let d = self.spheres_env_clearance(env, prep, opts, body, hb, sph.clone(), margin)?;
            min = min.min(d / held_rate);
            for &l in &self.moving {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let (c, r) = self.spheres.link_bound(l);
                let g = (poses[l] * c - hb.0).norm() - r - hb.1;
                let pr = rate(l) + held_rate;
                if g > 2.0 * margin {
                    min = min.min(g / pr);
                    continue;
                }
                let sl = self
                    .spheres
                    .link_spheres(l)
                    .iter()
                    .map(|s| (poses[l] * s.center, s.radius));
                // Both covers overshoot: when they touch, the exact shapes decide.
                let g = match spheres_gap(sl, sph.clone(), 2.0 * margin) {
                    Some(g) => g,
                    None => self.exact_held_distance(poses, h, l),
                };
                if g <= 2.0 * margin {
                    return None;
                }
                min = min.min(g / pr);
            }
            // Fixed links against the held object.
            for &l in &self.fixed {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let (c, r) = self.spheres.link_bound(l);
                let g = (poses[l] * c - hb.0).norm() - r - hb.1;
                if g > margin {
                    min = min.min(g / held_rate);
                    continue;
                }
                for s in self.spheres.link_spheres(l) {
                    let c = poses[l] * s.center;
                    for (d, r) in sph.clone() {
                        let g = (c - d).norm() - s.radius - r;
                        if g <= margin {
                            return None;
                        }
                        min = min.min(g / held_rate);
                    }
                }
            }
        }
        Some(min)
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

    /// The exact check of each motion of `path` in turn, each starting
    /// from the certificates the previous one left: the first motion with a
    /// contact and its check, or `None`.
    fn exact_check_path_shift(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        path: &[Vec<f64>],
        opts: &CheckOptions,
        shift: f64,
    ) -> Option<(usize, MotionCheck)> {
        let mut carry = exact_walk::Carry::default();
        for (i, w) in path.windows(2).enumerate() {
            let r = self.exact_check_motion_shift(env, prep, &w[0], &w[1], opts, shift, &mut carry);
            if !r.is_free() {
                return Some((i, r));
            }
        }
        None
    }

    /// Checks the samples `k / n` of the motion `q0 → q1` with `check`,
    /// which reports the contacts at a sample and returns how many of the
    /// following samples are certified free (skipped; 0 to check every
    /// one). Stops at the first contact unless all are asked for.
    fn walk(
        &self,
        q0: &[f64],
        q1: &[f64],
        n: usize,
        opts: &CheckOptions,
        mut check: impl FnMut(&[f64], &mut CollisionReport) -> usize,
    ) -> MotionCheck {
        let mut q = q0.to_vec();
        let mut first: Option<(f64, Vec<f64>)> = None;
        let mut all = CollisionReport::default();
        let mut rep = CollisionReport::default();
        let mut k = 0usize;
        loop {
            let t = k as f64 / n as f64;
            for i in 0..q.len() {
                q[i] = q0[i] + (q1[i] - q0[i]) * t;
            }
            rep.clear();
            let skip = check(&q, &mut rep);
            if !rep.is_free() {
                if first.is_none() {
                    first = Some((t, q.clone()));
                }
                for c in std::mem::take(&mut rep).contacts {
                    all.push(c);
                }
                if !opts.all_contacts {
                    break;
                }
            }
            if k >= n {
                break;
            }
            k = (k + 1 + skip).min(n);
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
        self.exact_check_config_shift(env, &Self::exact_prepare(env), q, opts, 0.0)
    }

    fn exact_check_config_shift(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        q: &[f64],
        opts: &CheckOptions,
        shift: f64,
    ) -> CollisionReport {
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        self.poses_into(q, shift, &mut poses);
        let mut aabbs = Vec::new();
        let mut rep = CollisionReport::default();
        self.exact_at(env, prep, &poses, opts, &mut aabbs, &mut rep);
        rep
    }

    /// Exact dense check of the straight joint-space motion `q0 → q1` at
    /// the exact-motion resolution (discrete: configurations between samples
    /// are not checked). Each body (link, pair of links, held object)
    /// skips the samples where its distances certify it free (bounding
    /// spheres of the exact shapes against the obstacles it may touch,
    /// exact distances between close links, per-link and per-pair
    /// displacement bounds; see the `exact_walk` module), so the answer is
    /// the one of checking every sample.
    pub fn exact_check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.exact_check_motion_shift(
            env,
            &Self::exact_prepare(env),
            q0,
            q1,
            opts,
            0.0,
            &mut exact_walk::Carry::default(),
        )
    }

    /// Per link: a bound on the displacement of its points over the motion
    /// `q0 → q1` (per unit motion parameter), from the reach bounds alone
    /// (the tests' reference for [`CollisionModel::motion_rates`]).
    #[cfg(test)]
    pub(crate) fn link_rates(&self, q0: &[f64], q1: &[f64]) -> Vec<f64> {
        self.link_reach
            .iter()
            .map(|r| {
                r.iter()
                    .zip(q0.iter().zip(q1))
                    .map(|(k, (a, b))| k * (b - a).abs())
                    .sum()
            })
            .collect()
    }

    /// Displacement bounds (per unit motion parameter) over the motion
    /// `q0 → q1` of every link, every checked pair of links relative to
    /// each other, and, with `held_extra`, of points up to that far from
    /// the tool frame's origin (a held object); `poses0` are the link poses
    /// at `q0`. Each is the sum over joints of the joint's motion times its
    /// reach (the model's bound for any configuration), the reach replaced,
    /// where smaller, by the distance of
    /// the link's bounding sphere (or the tool's) from the joint's axis at
    /// `q0` plus how far the joints after it can carry the link over the
    /// motion (the distance to an axis changes only through them).
    pub(crate) fn motion_rates(
        &self,
        q0: &[f64],
        q1: &[f64],
        poses0: &[Isometry3<f64>],
        held_extra: Option<f64>,
    ) -> MotionRates {
        let dof = q0.len();
        let dq: Vec<f64> = q0.iter().zip(q1).map(|(a, b)| (b - a).abs()).collect();
        let axes: Vec<Option<(Point3<f64>, Vector3<f64>)>> = self
            .joint_axes
            .iter()
            .map(|ja| {
                ja.map(|(step, a)| {
                    let p = &poses0[self.model.steps[step].link];
                    (Point3::from(p.translation.vector), p.rotation * a)
                })
            })
            .collect();
        let off_axis = |x: &Point3<f64>, (p, w): &(Point3<f64>, Vector3<f64>)| {
            let v = x - p;
            (v - w * w.dot(&v)).norm()
        };
        // Per link and joint: the tightened reach.
        let n_links = self.link_reach.len();
        let mut eff = vec![0.0; n_links * dof];
        for (l, k) in self.link_reach.iter().enumerate() {
            let (c, r) = self.spheres.link_bound(l);
            let has = !self.spheres.link_spheres(l).is_empty();
            let c = poses0[l] * c;
            let mut growth = 0.0;
            for j in (0..dof).rev() {
                eff[l * dof + j] = match &axes[j] {
                    Some(ax) if has && k[j] > 0.0 => k[j].min(off_axis(&c, ax) + r + growth),
                    _ => k[j],
                };
                growth += k[j] * dq[j];
            }
        }
        let links = (0..n_links)
            .map(|l| (0..dof).map(|j| eff[l * dof + j] * dq[j]).sum())
            .collect();
        let pairs = self
            .pairs
            .iter()
            .map(|&(a, b)| {
                let (ra, rb) = (&self.link_reach[a], &self.link_reach[b]);
                (0..dof)
                    .filter(|&j| (ra[j] > 0.0) != (rb[j] > 0.0))
                    .map(|j| (eff[a * dof + j] + eff[b * dof + j]) * dq[j])
                    .sum()
            })
            .collect();
        let held = held_extra.map_or(0.0, |extra| {
            let tool = poses0[self.model.tip_link] * self.model.tool_offset;
            let t = Point3::from(tool.translation.vector);
            let mut growth = 0.0;
            let mut rate = 0.0;
            for j in (0..dof).rev() {
                let k = self.tool_reach[j] + extra;
                let e = match &axes[j] {
                    Some(ax) if self.tool_reach[j] > 0.0 => {
                        k.min(off_axis(&t, ax) + extra + growth)
                    }
                    _ => k,
                };
                rate += e * dq[j];
                growth += k * dq[j];
            }
            rate
        });
        MotionRates { links, pairs, held }
    }

    /// A bound on the displacement over the motion `q0 → q1` of points up
    /// to `extra` from the tool frame's origin (a held object), from the
    /// reach bounds alone.
    #[cfg(test)]
    pub(crate) fn tool_rate(&self, q0: &[f64], q1: &[f64], extra: f64) -> f64 {
        q0.iter()
            .zip(q1)
            .enumerate()
            .map(|(i, (a, b))| (b - a).abs() * (self.tool_reach[i] + extra))
            .sum()
    }

    /// Per checked pair of links: a bound on how fast their points move
    /// relative to each other over the motion `q0 → q1` (per unit motion
    /// parameter). They move relative to each other only through the
    /// joints that move one of them and not the other. From the reach
    /// bounds alone.
    #[cfg(test)]
    pub(crate) fn pair_rates(&self, q0: &[f64], q1: &[f64]) -> Vec<f64> {
        self.pairs
            .iter()
            .map(|&(a, b)| {
                let (ra, rb) = (&self.link_reach[a], &self.link_reach[b]);
                (0..q0.len())
                    .filter(|&j| (ra[j] > 0.0) != (rb[j] > 0.0))
                    .map(|j| (ra[j] + rb[j]) * (q1[j] - q0[j]).abs())
                    .sum()
            })
            .collect()
    }

    /// The dense walk at every sample `k / n` (what
    /// [`CollisionModel::exact_check_motion`] answers, checked sample by
    /// sample).
    #[cfg(test)]
    pub(crate) fn exact_check_motion_every_sample(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let (n, _) = self.steps(q0, q1, &self.cfg.exact_motion, opts.held.as_ref());
        let prep = Self::exact_prepare(env);
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        let mut aabbs = Vec::new();
        self.walk(q0, q1, n, opts, |q, rep| {
            self.poses_into(q, 0.0, &mut poses);
            self.exact_at(env, &prep, &poses, opts, &mut aabbs, rep);
            0
        })
    }

    fn exact_prepare(env: &Environment) -> ExactPrepared {
        let mut p = ExactPrepared {
            groups: Vec::new(),
            boxes: env
                .boxes
                .iter()
                .map(|b| {
                    let c = Cuboid::new(b.half_extents);
                    let a = c.compute_aabb(&b.pose);
                    (b.pose, c, a)
                })
                .collect(),
            objects: env
                .objects
                .iter()
                .map(|o| {
                    o.shape.with_parry(|s, l| {
                        let p = o.pose * l;
                        (o.id, o.shape, p, s.compute_aabb(&p))
                    })
                })
                .collect(),
        };
        p.groups = same_id_runs(&env.objects)
            .into_iter()
            .map(|r| {
                let mut a = p.objects[r.start].3;
                for o in &p.objects[r.clone()] {
                    a.merge(&o.3);
                }
                (r, a)
            })
            .collect();
        p
    }

    fn exact_at(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        poses: &[Isometry3<f64>],
        opts: &CheckOptions,
        aabbs: &mut Vec<(Isometry3<f64>, Aabb)>,
        rep: &mut CollisionReport,
    ) {
        let stop = |rep: &CollisionReport| !opts.all_contacts && !rep.is_free();
        // World pose and AABB of every link shape, flat in link order.
        aabbs.clear();
        for l in 0..self.model.link_count() {
            for (s, local) in &self.exact[l] {
                let p = poses[l] * local;
                aabbs.push((p, s.compute_aabb(&p)));
            }
        }
        let mut k = 0;
        for l in 0..self.model.link_count() {
            for (s, _) in &self.exact[l] {
                let (p, a) = aabbs[k];
                k += 1;
                self.exact_env(env, prep, opts, Body::Link(l), s.as_ref(), &p, &a, rep);
                if stop(rep) {
                    return;
                }
            }
        }
        let offset = |l: usize| -> usize { (0..l).map(|i| self.exact[i].len()).sum() };
        if !opts.skip_self {
            for &(a, b) in &self.pairs {
                let (oa, ob) = (offset(a), offset(b));
                let hit = placed_shapes_meet(
                    &self.exact[a],
                    &aabbs[oa..oa + self.exact[a].len()],
                    &self.exact[b],
                    &aabbs[ob..ob + self.exact[b].len()],
                );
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
            let ha = s.compute_aabb(&p);
            let body = Body::Held(h.id);
            self.exact_env(env, prep, opts, body, s.as_ref(), &p, &ha, rep);
            if stop(rep) {
                return;
            }
            for l in 0..self.model.link_count() {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let ol = offset(l);
                let hit = self.exact[l].iter().enumerate().any(|(i, (sl, _))| {
                    let (pl, al) = &aabbs[ol + i];
                    al.intersects(&ha)
                        && intersection_test(pl, sl.as_ref(), &p, s.as_ref()).unwrap_or(true)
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

    #[allow(clippy::too_many_arguments)]
    fn exact_env(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        opts: &CheckOptions,
        body: Body,
        s: &dyn ParryShape,
        p: &Isometry3<f64>,
        aabb: &Aabb,
        rep: &mut CollisionReport,
    ) {
        let stop = |rep: &CollisionReport| !opts.all_contacts && !rep.is_free();
        for (i, (bp, c, ba)) in prep.boxes.iter().enumerate() {
            if aabb.intersects(ba) && intersection_test(p, s, bp, c).unwrap_or(true) {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::WorkspaceBox(i),
                });
                if stop(rep) {
                    return;
                }
            }
        }
        for (range, ga) in &prep.groups {
            let id = prep.objects[range.start].0;
            if !aabb.intersects(ga) || self.exact_ignores(opts, body, id) {
                continue;
            }
            for (_, os, op, oa) in &prep.objects[range.clone()] {
                if aabb.intersects(oa)
                    && os.with_parry(|os, _| intersection_test(p, s, op, os).unwrap_or(true))
                {
                    rep.push(Contact {
                        body,
                        obstacle: Obstacle::Object(id),
                    });
                    if stop(rep) {
                        return;
                    }
                }
            }
        }
        if let Some(v) = &env.voxels {
            let g = v.grid();
            let Some((lo, hi)) = g.index_range(aabb.mins.into(), aabb.maxs.into()) else {
                return;
            };
            if v.count_in(lo, hi) == 0 {
                return;
            }
            let cube = Cuboid::new(nalgebra::Vector3::repeat(g.resolution * 0.5));
            let half_diag = g.resolution * 0.5 * 3f64.sqrt();
            // Groups this body already meets (one voxel per group asked).
            let groups = v
                .groups()
                .filter(|_| opts.all_contacts && opts.one_voxel_per_group);
            let mut met: Vec<u32> = match groups {
                Some(gr) => rep
                    .contacts
                    .iter()
                    .filter(|c| c.body == body)
                    .filter_map(|c| match c.obstacle {
                        Obstacle::Voxel(ijk) => Some(gr[g.linear(ijk)]),
                        _ => None,
                    })
                    .collect(),
                None => Vec::new(),
            };
            // For a convex shape the distance from a voxel's centre settles
            // most voxels: farther than the cube's half diagonal, apart;
            // inside the shape, meeting it.
            let convex = s.is_convex();
            for k in lo[2]..hi[2] {
                for j in lo[1]..hi[1] {
                    for i in lo[0]..hi[0] {
                        let ijk = [i, j, k];
                        let idx = g.linear(ijk);
                        if !v.blocked()[idx] || groups.is_some_and(|gr| met.contains(&gr[idx])) {
                            continue;
                        }
                        let c = g.center(ijk);
                        let meets = if convex {
                            let d = s.distance_to_point(p, &c, true);
                            d <= half_diag
                                && (d <= 0.0
                                    || intersection_test(
                                        p,
                                        s,
                                        &Isometry3::translation(c.x, c.y, c.z),
                                        &cube,
                                    )
                                    .unwrap_or(true))
                        } else {
                            intersection_test(p, s, &Isometry3::translation(c.x, c.y, c.z), &cube)
                                .unwrap_or(true)
                        };
                        if meets {
                            if let Some(gr) = groups {
                                met.push(gr[idx]);
                            }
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
mod unit_tests {
    use super::*;
    #[test]
    fn fixed_links_clear_answers_as_testing_every_sphere() {
        use crate::environment::{EnvObject, WorkspaceBox};
        use crate::rng::SplitMix64;
        use nalgebra::UnitQuaternion;
        use rummage_geom::{GridSpec, Shape};
        let cm = CollisionModel::new(RobotModel::default_sda10f(), CollisionConfig::default());
        let mut poses = vec![Isometry3::identity(); cm.model.link_count()];
        cm.poses_into(cm.model.home(), 0.0, &mut poses);
        // Obstacles scattered around the pedestal and the torso.
        let (lo, hi) = cm.fixed.iter().fold(
            ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(mut lo, mut hi), &l| {
                for s in cm.spheres.link_spheres(l) {
                    let c = poses[l] * s.center;
                    for a in 0..3 {
                        lo[a] = lo[a].min(c[a] - 0.3);
                        hi[a] = hi[a].max(c[a] + 0.3);
                    }
                }
                (lo, hi)
            },
        );
        let mut rng = SplitMix64::new(41);
        let at = |rng: &mut SplitMix64| {
            Point3::new(
                rng.uniform(lo[0], hi[0]),
                rng.uniform(lo[1], hi[1]),
                rng.uniform(lo[2], hi[2]),
            )
        };
        let (mut clear, mut met) = (0, 0);
        for k in 0..400 {
            let mut env = Environment::new();
            match k % 3 {
                0 => {
                    let c = at(&mut rng);
                    let mut b = WorkspaceBox::aabb(
                        [c.x - 0.05, c.y - 0.05, c.z - 0.05],
                        [c.x + 0.05, c.y + 0.05, c.z + 0.05],
                    );
                    b.pose.rotation =
                        UnitQuaternion::from_euler_angles(0.3, rng.uniform(-1.0, 1.0), 0.7);
                    env.boxes.push(b);
                }
                1 => {
                    let c = at(&mut rng);
                    env.objects.push(EnvObject {
                        id: 3,
                        shape: Shape::Box {
                            size: [0.04, 0.06, 0.08],
                        },
                        pose: Isometry3::translation(c.x, c.y, c.z),
                    });
                }
                _ => {
                    let c = at(&mut rng);
                    let grid = GridSpec::covering(
                        [c.x - 0.1, c.y - 0.1, c.z - 0.1],
                        [c.x + 0.1, c.y + 0.1, c.z + 0.1],
                        0.01,
                    )
                    .unwrap();
                    let blocked = (0..grid.len()).map(|_| rng.next_f64() < 0.01).collect();
                    env.set_voxels(grid, blocked);
                }
            }
            let opts = CheckOptions::default();
            let prep = cm.prepare(&env, &opts);
            let every = cm
                .fixed
                .iter()
                .all(|&l| cm.link_spheres_clear(&env, &prep, &opts, &poses, l));
            assert_eq!(
                cm.fixed_links_clear(&env, &prep, &opts, &poses),
                every,
                "case {k}"
            );
            if every {
                clear += 1;
            } else {
                met += 1;
            }
        }
        assert!(clear > 50 && met > 50, "{clear} clear, {met} met");
    }

    #[test]
    fn a_report_keeps_each_contact_once_in_the_order_found() {
        let mut rep = CollisionReport::default();
        let mut expected = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        let mut x = 12345u64;
        for _ in 0..20_000 {
            // Many repeats among voxels, objects, boxes and links.
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let v = (x >> 33) as u32;
            let body = if v % 7 == 0 {
                Body::Held(v % 3)
            } else {
                Body::Link((v % 5) as usize)
            };
            let obstacle = match v % 4 {
                0 => Obstacle::Voxel([v % 9, (v / 9) % 9, (v / 81) % 5]),
                1 => Obstacle::Object(v % 11),
                2 => Obstacle::WorkspaceBox((v % 3) as usize),
                _ => Obstacle::Link((v % 13) as usize),
            };
            let c = Contact { body, obstacle };
            let key = format!("{c:?}");
            if seen.insert(key) {
                expected.push(c);
            }
            rep.push(c);
        }
        assert!(expected.len() > 500);
        assert_eq!(rep.contacts, expected);
        rep.clear();
        assert!(rep.is_free());
        rep.push(expected[0]);
        assert_eq!(rep.contacts, vec![expected[0]]);
    }

    #[test]
    fn placed_spheres_are_the_source_in_order_on_the_stack_or_spilled() {
        for n in [0usize, 1, 31, 32, 33, 70] {
            let source = (0..n).map(|i| (Point3::new(i as f64, 0.0, 0.0), i as f64 * 0.5));
            let mut placed = PlacedSpheres::new(source.clone());
            let expected: Vec<_> = source.collect();
            assert_eq!(placed.get(), &expected[..], "{n} spheres");
            // A second use gives the same spheres without drawing again.
            assert_eq!(placed.get(), &expected[..], "{n} spheres, again");
        }
    }
}
