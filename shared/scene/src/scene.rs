//! [`PlanningScene`]: the world as the planner knows it, built only from
//! messages (model library, perceived objects, voxel map) and the static
//! workspace boxes of the configuration.
//!
//! # Obstacle rules
//! - Static boxes come from [`SceneRules::static_boxes`], grown by
//!   [`SceneRules::static_box_margin`] on every face but the top.
//! - Every **recognised** object becomes an exact shape (its model at its
//!   estimated pose), reported by id. Its voxels are *replaced* by that
//!   shape: every `Occupied(id)` voxel of a recognised object, and every
//!   other blocked voxel whose cube intersects a recognised object's shape
//!   (the object's own rim, at most one voxel thick, unless it holds a
//!   partially seen object's voxel or points), is removed from the
//!   voxel obstacles. The held or grasped object can then be exempted
//!   exactly (the robot crate ignores the held object's record and the
//!   fingers may touch the grasped one at the grasp), and other objects are
//!   checked with their exact shapes instead of 1 cm blocks. **Except**
//!   the voxels that reach below the object's bottom face (by more than
//!   half a millimetre) when it does not stand on the grid's floor: below
//!   that face is whatever it stands on, which may be recognised by
//!   nobody (hidden under it, or seen only in part), so they stay
//!   blocked, attributed to the object above.
//! - **Partially seen** objects stay voxels: their `Occupied` voxels and the
//!   voxels containing their points are blocked and attributed to them.
//! - Every other voxel that is not `Free` (`Occluded`, `Unknown`, occupied
//!   by an object perception no longer reports) is blocked: the arm never
//!   enters space not seen to be free. Space outside the map's grid is free.
//! - **Outline replacement.** The map marks a voxel occluded when any of
//!   its nine samples falls behind an object's silhouette dilated by one
//!   pixel, so a recognised object is wrapped in a one-to-two-voxel outline
//!   of "occluded" space beside its visible faces — exactly where the
//!   fingers of a grasp go. When the map names the camera, a voxel hidden
//!   by one recognised object `X` alone (its occluder set is `{X}`) is
//!   unblocked (unless it holds a partially seen object's points) if
//!   none of a 4 × 4 × 4 lattice of its points (2.5 mm apart,
//!   corners included) lies in the shadow that `X`, grown by
//!   [`SceneRules::shadow_margin`], casts from the camera. The voxel is
//!   then provably seen free, up to the margin: every point of it is in
//!   front of the measured surface along its ray or inside the grown `X`.
//!   Voxels behind `X` (its true shadow) stay blocked.
//! - **Own-shadow shell.** The blocked voxels hidden by a recognised object
//!   `X` alone and within [`SceneRules::own_shadow_reach`] of it form
//!   `X`'s shell: the strip of its own shadow the far finger of a grasp of
//!   `X` must pass through (a camera that is not straight overhead cannot
//!   see it). [`PlanningScene::pick_environment`] turns the shell into
//!   boxes of whole voxels (exactly its voxels) with id [`shell_id`]`(X)`, so a plan that picks `X` can
//!   let the **fingers alone** enter them; every other link, the held
//!   object, and every plan that does not pick `X` still treat them as
//!   blocked. A voxel holding a partially seen object's points is never
//!   part of a shell. This is the one place where the planner accepts unseen space,
//!   bounded to a few centimetres next to the object being grasped (the
//!   paper's MoveIt set-up removed octomap cells around the target the same
//!   way); the driver's pre-flight check against the true world refuses a
//!   finger that would touch a hidden object there.

use crate::rules::SceneRules;
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::query::{intersection_test, Ray};
use parry3d_f64::shape::Cuboid;
use rummage_geom::{GridSpec, Pose, Shape, VoxelCounts};
use rummage_msgs::map::{MapError, VoxelMap, VoxelState};
use rummage_msgs::motion::PlanFailure;
use rummage_msgs::objects::{ModelLibrary, ObjectStatus, PerceivedObjects};
use rummage_msgs::{ModelId, ObjectId};
use rummage_robot::collision::{Contact, ExemptScope, Obstacle, PreparedEnvironment};
use rummage_robot::environment::{EnvObject, Environment, VoxelObstacles, WorkspaceBox};
use std::collections::HashMap;
use std::sync::Arc;

/// Why a planning scene cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    /// The voxel map is malformed.
    #[error("voxel map: {0}")]
    Map(#[from] MapError),
    /// A static box has a bad size or centre.
    #[error("static box `{name}`: size and centre must be finite, sizes positive")]
    BadBox {
        /// The box.
        name: String,
    },
}

/// A recognised object: its model's shape at its estimated pose.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    /// Perception's id.
    pub id: ObjectId,
    /// The recognised model.
    pub model: ModelId,
    /// The model's shape.
    pub shape: Shape,
    /// Estimated pose (world).
    pub pose: Isometry3<f64>,
}

/// What a contact was attributed to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Blocker {
    /// A known object (recognised or partially seen).
    Object(ObjectId),
    /// Unseen space no known object hides.
    Environment,
    /// The workspace's static boxes or the robot itself: nothing the task
    /// planner can move.
    Static,
}

/// The planner's world, built from messages.
#[derive(Clone, Debug)]
pub struct PlanningScene {
    map_version: u64,
    objects_version: u64,
    objects: Vec<SceneObject>,
    partial: Vec<ObjectId>,
    unusable: Vec<ObjectId>,
    box_names: Vec<String>,
    grid: Option<GridSpec>,
    /// Per voxel: the object it is attributed to (partially seen objects).
    owner: Vec<Option<ObjectId>>,
    /// Per voxel: the known object whose shadow it is (occluded voxels,
    /// the direct occluder): moving that object reveals the voxel.
    shadow: Vec<Option<ObjectId>>,
    blocked: Vec<bool>,
    /// Summed-volume table of `blocked` ((nx+1)(ny+1)(nz+1)).
    blocked_sum: VoxelCounts,
    env: Environment,
    env_voxels: Option<Environment>,
    shadow_margin: f64,
    outline_cleared: usize,
    own_shadow_reach: f64,
    own_shadow_gripper: bool,
    /// Own-shadow shells: object and voxel indices.
    shells: Vec<(ObjectId, Vec<usize>)>,
    /// Pick environments built so far (see [`PickCache`]).
    pick_cache: PickCache,
    /// The last scene derived from this one for a request's start (see
    /// [`PlanningScene::derived`]).
    derived: DerivedCache,
    /// `env` prepared for exact checks.
    prepared: PreparedCell,
}

/// One scene derived from this one and the key it was derived for.
#[derive(Default)]
struct DerivedCache(std::sync::Mutex<Option<(String, Option<Arc<PlanningScene>>)>>);

impl Clone for DerivedCache {
    fn clone(&self) -> Self {
        DerivedCache::default()
    }
}

impl std::fmt::Debug for DerivedCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("DerivedCache")
    }
}

/// The scene's environment prepared for exact checks, on first use (a
/// clone of the scene, and a scene whose blocked voxels change, start
/// without it).
#[derive(Default)]
struct PreparedCell(std::sync::OnceLock<PreparedEnvironment>);

impl Clone for PreparedCell {
    fn clone(&self) -> Self {
        PreparedCell::default()
    }
}

impl std::fmt::Debug for PreparedCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PreparedCell")
    }
}

/// The pick environments of a scene, built on first use: each one copies
/// the blocked voxels and turns the object's shell into boxes, and a worker
/// answers many requests against one scene. A clone of the scene starts
/// empty, and so does a scene whose blocked voxels change.
#[derive(Default)]
struct PickCache(std::sync::Mutex<HashMap<ObjectId, Option<Arc<PickEnvironment>>>>);

impl Clone for PickCache {
    fn clone(&self) -> Self {
        PickCache::default()
    }
}

impl std::fmt::Debug for PickCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self.0.lock().map(|m| m.len()).unwrap_or(0);
        write!(f, "PickCache({n} entries)")
    }
}

/// The collision environments of a plan that picks an object with an
/// own-shadow shell ([`PlanningScene::pick_environment`]).
#[derive(Clone, Debug)]
pub struct PickEnvironment {
    /// Boxes, recognised objects, the shell boxes and the other voxels,
    /// prepared for exact checks.
    pub full: PreparedEnvironment,
    /// The voxel obstacles without the shell.
    pub voxels: Environment,
    /// The shell as boxes of whole voxels (exactly its voxels,
    /// [`crate::cell_boxes::merge_cells`]).
    pub shell: Vec<EnvObject>,
    /// Their environment id.
    pub shell_id: u32,
    /// The links that may enter the shell at the grasp:
    /// [`ExemptScope::Fingers`], or [`ExemptScope::Gripper`] with
    /// [`SceneRules::own_shadow_gripper`].
    pub scope: ExemptScope,
}

impl PickEnvironment {
    /// The links (and the held object) that may enter the shell during the
    /// lift after the grasp.
    pub fn lift_scope(&self) -> ExemptScope {
        match self.scope {
            ExemptScope::Gripper => ExemptScope::GripperAndHeld,
            _ => ExemptScope::FingersAndHeld,
        }
    }
}

/// How far (m) a voxel may reach below a recognised object's bottom face
/// and still count as the object's own (pose estimates are a fraction of a
/// millimetre off).
const RIM_BOTTOM_TOLERANCE: f64 = 0.0005;

/// An object whose bottom face is less than this (m) above the floor of
/// the map's grid stands on that floor (the table top): nothing can be
/// under it.
const ON_FLOOR: f64 = 0.005;

/// Bit that marks the environment id of an own-shadow shell.
pub const SHELL_BIT: u32 = 0x8000_0000;

/// The voxel group of blocked voxels attributed to no object (unseen
/// space): [`Blocker::Environment`].
pub const ENVIRONMENT_GROUP: u32 = u32::MAX;

/// Environment object id of `object`'s own-shadow shell (module docs).
pub fn shell_id(object: ObjectId) -> u32 {
    object.0 | SHELL_BIT
}

impl PlanningScene {
    /// Builds the scene (see the module docs for the obstacle rules).
    /// Recognised objects whose model is missing from the library, or whose
    /// pose or shape is unusable, are treated as partially seen.
    pub fn build(
        library: &ModelLibrary,
        objects: &PerceivedObjects,
        map: Option<&VoxelMap>,
        cfg: &SceneRules,
    ) -> Result<PlanningScene, SceneError> {
        let mut env = Environment::new();
        let mut box_names = Vec::new();
        for b in &cfg.static_boxes {
            let ok = b.center.iter().all(|v| v.is_finite())
                && b.size.iter().all(|v| v.is_finite() && *v > 0.0);
            if !ok {
                return Err(SceneError::BadBox {
                    name: b.name.clone(),
                });
            }
            let h = Vector3::from(b.size) * 0.5;
            let c = Vector3::from(b.center);
            let m = cfg.static_box_margin.max(0.0);
            let lo = c - h - Vector3::new(m, m, m);
            let hi = c + h + Vector3::new(m, m, 0.0);
            env.add_box(WorkspaceBox::aabb(lo.into(), hi.into()));
            box_names.push(b.name.clone());
        }
        let mut recognised = Vec::new();
        let mut partial = Vec::new();
        let mut unusable = Vec::new();
        for o in &objects.objects {
            let model = o.model.and_then(|m| library.get(m));
            match (o.status, model) {
                (ObjectStatus::Recognised, Some(m))
                    if o.pose.is_valid() && m.shape.validate().is_ok() =>
                {
                    recognised.push(SceneObject {
                        id: o.id,
                        model: m.id,
                        shape: m.shape,
                        pose: o.pose.to_isometry(),
                    });
                }
                (ObjectStatus::Recognised, _) => {
                    unusable.push(o.id);
                    partial.push(o.id);
                }
                (ObjectStatus::PartiallySeen, _) => partial.push(o.id),
            }
        }
        for o in &recognised {
            env.add_object(EnvObject {
                id: o.id.0,
                shape: o.shape,
                pose: o.pose,
            });
        }
        let mut scene = PlanningScene {
            map_version: map.map_or(0, |m| m.version),
            objects_version: objects.version,
            objects: recognised,
            partial,
            unusable,
            box_names,
            grid: None,
            owner: Vec::new(),
            shadow: Vec::new(),
            blocked: Vec::new(),
            blocked_sum: VoxelCounts::default(),
            env,
            env_voxels: None,
            shadow_margin: cfg.shadow_margin,
            outline_cleared: 0,
            own_shadow_reach: cfg.own_shadow_reach,
            own_shadow_gripper: cfg.own_shadow_gripper,
            shells: Vec::new(),
            pick_cache: PickCache::default(),
            derived: DerivedCache::default(),
            prepared: PreparedCell::default(),
        };
        if let Some(map) = map {
            scene.add_voxels(map, objects)?;
        }
        Ok(scene)
    }

    fn add_voxels(&mut self, map: &VoxelMap, objects: &PerceivedObjects) -> Result<(), SceneError> {
        let states = map.expand()?;
        let g = map.grid;
        let mut recognised: Vec<u32> = self.objects.iter().map(|o| o.id.0).collect();
        recognised.sort_unstable();
        let is_rec = |id: ObjectId| recognised.binary_search(&id.0).is_ok();
        let mut blocked = Vec::with_capacity(states.len());
        let mut owner = vec![None; states.len()];
        let known = |id: ObjectId| is_rec(id) || objects.objects.iter().any(|o| o.id == id);
        let mut shadow: Vec<Option<ObjectId>> = states
            .iter()
            .map(|s| match *s {
                VoxelState::Occluded { direct, .. } if known(direct) => Some(direct),
                _ => None,
            })
            .collect();
        // A voxel reaching below a recognised object's bottom face (by
        // more than the tolerance) holds what the object stands on as well
        // as the object: see the rims below.
        let bottoms: HashMap<ObjectId, f64> = self
            .objects
            .iter()
            .map(|o| (o.id, o.shape.world_aabb(&o.pose).mins.z))
            .filter(|&(_, z)| z >= g.origin[2] + ON_FLOOR)
            .map(|(id, z)| (id, z - RIM_BOTTOM_TOLERANCE))
            .collect();
        let below = |id: ObjectId, idx: usize| {
            bottoms
                .get(&id)
                .is_some_and(|&b| g.center(g.ijk(idx)).z - g.resolution * 0.5 < b)
        };
        for (i, s) in states.iter().enumerate() {
            let b = match *s {
                VoxelState::Free => false,
                // Hidden under the object: moving it reveals the voxel.
                VoxelState::Occupied(id) if is_rec(id) && below(id, i) => {
                    shadow[i] = Some(id);
                    true
                }
                VoxelState::Occupied(id) if is_rec(id) => false,
                VoxelState::Occupied(id) => {
                    owner[i] = Some(id);
                    true
                }
                VoxelState::Unknown | VoxelState::Occluded { .. } => true,
            };
            blocked.push(b);
        }
        // Points of partially seen objects.
        for o in &objects.objects {
            if !self.partial.contains(&o.id) {
                continue;
            }
            for p in &o.points {
                let p = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                if let Some(ijk) = g.locate(&p) {
                    let i = g.linear(ijk);
                    blocked[i] = true;
                    owner[i] = Some(o.id);
                }
            }
        }
        // Recognised objects' rims: voxels whose cube meets the exact shape,
        // except those of a partially seen object (its voxels, or its
        // points) and those reaching below its bottom face. Below that face is
        // whatever the object stands on (the table lies below the grid), and
        // a support perception does not recognise (hidden under the object,
        // or seen only in part) has nothing but these voxels to stand for
        // its top.
        let cube = Cuboid::new(Vector3::repeat(g.resolution * 0.5));
        for o in &self.objects {
            let aabb = o.shape.world_aabb(&o.pose);
            let Some((lo, hi)) = g.index_range(aabb.mins.into(), aabb.maxs.into()) else {
                continue;
            };
            let (s, local) = o.shape.to_parry();
            let sp = o.pose * local;
            let rim: Vec<usize> = blocked_in(&g, &blocked, lo, hi)
                .filter(|&idx| {
                    // Below its bottom, or holding a partially seen
                    // neighbour: not the object's alone.
                    if below(o.id, idx) || owner[idx].is_some_and(|y| y != o.id) {
                        return false;
                    }
                    let c = g.center(g.ijk(idx));
                    let cp = Isometry3::translation(c.x, c.y, c.z);
                    intersection_test(&sp, s.as_ref(), &cp, &cube).unwrap_or(false)
                })
                .collect();
            for idx in rim {
                blocked[idx] = false;
                owner[idx] = None;
            }
        }
        if let (Some(eye), true) = (map.camera_eye, self.shadow_margin >= 0.0) {
            self.replace_outlines(map, &states, eye, &mut blocked, &owner);
        }
        if self.own_shadow_reach >= 0.0 {
            self.collect_shells(map, &states, &blocked, &owner);
        }
        self.owner = owner;
        self.shadow = shadow;
        self.grid = Some(g);
        self.set_blocked(blocked);
        Ok(())
    }

    /// Replaces the blocked voxels (and their distance field and sums).
    fn set_blocked(&mut self, blocked: Vec<bool>) {
        let Some(g) = self.grid else {
            return;
        };
        self.blocked_sum = VoxelCounts::new(&g, &blocked);
        // Voxels only cleared (the robot's own space) keep the old field.
        let mut vox_env = Environment::new();
        vox_env.voxels = Some(match &self.env.voxels {
            Some(v) => VoxelObstacles::subset_of(v, blocked.clone()),
            None => {
                let v = VoxelObstacles::new(g, blocked.clone());
                let groups = self.voxel_groups();
                if groups.len() == blocked.len() {
                    v.with_groups(Arc::new(groups))
                } else {
                    v
                }
            }
        });
        self.env.voxels = vox_env.voxels.clone();
        self.env_voxels = Some(vox_env);
        for (_, cells) in &mut self.shells {
            cells.retain(|&i| blocked[i]);
        }
        self.shells.retain(|(_, c)| !c.is_empty());
        self.blocked = blocked;
        self.pick_cache = PickCache::default();
        self.derived = DerivedCache::default();
        self.prepared = PreparedCell::default();
    }

    /// The scene `derive` makes from this one for `key`, remembered for the
    /// last key asked: requests from one start (a round of grasp checks)
    /// share the derived scene and its pick environments. `derive` must
    /// depend on `key` alone (besides this scene).
    pub fn derived(
        &self,
        key: String,
        derive: impl FnOnce() -> Option<PlanningScene>,
    ) -> Option<Arc<PlanningScene>> {
        if let Ok(g) = self.derived.0.lock() {
            if let Some((k, s)) = g.as_ref() {
                if *k == key {
                    return s.clone();
                }
            }
        }
        let s = derive().map(Arc::new);
        if let Ok(mut g) = self.derived.0.lock() {
            *g = Some((key, s.clone()));
        }
        s
    }

    /// This scene without the blocked voxels that meet `shapes` (world
    /// poses) grown by `grow`, or `None` when none do. For the robot's own
    /// body at a request's start: the space the robot occupies holds
    /// nothing else, whatever the map says about it (a frame taken with the
    /// arm in view, a gripper pixel mislabelled).
    pub fn without_space_of(
        &self,
        shapes: &[(parry3d_f64::shape::SharedShape, Isometry3<f64>)],
        grow: f64,
    ) -> Option<(PlanningScene, usize)> {
        let g = self.grid?;
        let cube = Cuboid::new(Vector3::repeat(g.resolution * 0.5 + grow.max(0.0)));
        let mut blocked = self.blocked.clone();
        let mut cleared = 0;
        for (s, p) in shapes {
            let aabb = s.compute_aabb(p);
            let pad = Vector3::repeat(grow.max(0.0));
            let Some((lo, hi)) = g.index_range((aabb.mins - pad).into(), (aabb.maxs + pad).into())
            else {
                continue;
            };
            let cells: Vec<usize> = blocked_in(&g, &blocked, lo, hi)
                .filter(|&idx| {
                    let c = g.center(g.ijk(idx));
                    let cp = Isometry3::translation(c.x, c.y, c.z);
                    intersection_test(p, s.as_ref(), &cp, &cube).unwrap_or(true)
                })
                .collect();
            for idx in cells {
                blocked[idx] = false;
                cleared += 1;
            }
        }
        if cleared == 0 {
            return None;
        }
        let mut out = self.clone();
        out.set_blocked(blocked);
        Some((out, cleared))
    }

    /// Unblocks the outline voxels of recognised objects (module docs).
    fn replace_outlines(
        &mut self,
        map: &VoxelMap,
        states: &[VoxelState],
        eye: [f64; 3],
        blocked: &mut [bool],
        owner: &[Option<ObjectId>],
    ) {
        let g = map.grid;
        let eye = Point3::from(eye);
        if !eye.coords.iter().all(|v| v.is_finite()) {
            return;
        }
        let r = g.resolution;
        const N: usize = 4;
        for o in &self.objects {
            let grown = o.shape.grown(self.shadow_margin);
            let (s, local) = grown.to_parry();
            let sp = o.pose * local;
            let aabb = o.shape.world_aabb(&o.pose);
            let pad = Vector3::repeat(2.0 * r);
            let Some((lo, hi)) = g.index_range((aabb.mins - pad).into(), (aabb.maxs + pad).into())
            else {
                continue;
            };
            // A voxel holding another object's points stays blocked, lit
            // or not.
            for idx in hidden_by_alone(map, states, blocked, o.id, lo, hi)
                .into_iter()
                .filter(|&idx| owner[idx].is_none())
            {
                let c = g.center(g.ijk(idx));
                let lit = (0..N * N * N).all(|n| {
                    let f = |d: usize| (d as f64 / (N - 1) as f64 - 0.5) * r;
                    let p = c + Vector3::new(f(n % N), f(n / N % N), f(n / (N * N)));
                    if s.contains_point(&sp, &p) {
                        return true;
                    }
                    let ray = Ray::new(eye, p - eye);
                    s.cast_ray(&sp, &ray, 1.0, true).is_none()
                });
                if lit {
                    blocked[idx] = false;
                    self.outline_cleared += 1;
                }
            }
        }
    }

    /// Records every recognised object's own-shadow shell (module docs).
    fn collect_shells(
        &mut self,
        map: &VoxelMap,
        states: &[VoxelState],
        blocked: &[bool],
        owner: &[Option<ObjectId>],
    ) {
        let g = map.grid;
        let r = g.resolution;
        let cube = Cuboid::new(Vector3::repeat(r * 0.5));
        let mut shells = Vec::new();
        for o in &self.objects {
            let grown = o.shape.grown(self.own_shadow_reach);
            let (s, local) = grown.to_parry();
            let sp = o.pose * local;
            let aabb = grown.world_aabb(&o.pose);
            let Some((lo, hi)) = g.index_range(aabb.mins.into(), aabb.maxs.into()) else {
                continue;
            };
            let mut cells: Vec<usize> = hidden_by_alone(map, states, blocked, o.id, lo, hi)
                .into_iter()
                .filter(|&idx| owner[idx].is_none())
                .filter(|&idx| {
                    let c = g.center(g.ijk(idx));
                    let cp = Isometry3::translation(c.x, c.y, c.z);
                    intersection_test(&sp, s.as_ref(), &cp, &cube).unwrap_or(false)
                })
                .collect();
            cells.sort_unstable();
            if !cells.is_empty() {
                shells.push((o.id, cells));
            }
        }
        self.shells = shells;
    }

    /// Voxels of `id`'s own-shadow shell (module docs).
    pub fn shell_voxels(&self, id: ObjectId) -> usize {
        self.shell(id).len()
    }

    /// The voxel indices (sorted) of `id`'s own-shadow shell; empty when
    /// it has none.
    fn shell(&self, id: ObjectId) -> &[usize] {
        self.shells
            .iter()
            .find(|(o, _)| *o == id)
            .map_or(&[][..], |(_, c)| &c[..])
    }

    /// The environments of a plan that picks `id`: `id`'s own-shadow shell
    /// leaves the voxel obstacles and becomes boxes of whole voxels with id
    /// [`shell_id`]`(id)` that an exemption can let the fingers enter
    /// (module docs). `None` when `id` has no shell.
    pub fn pick_environment(&self, id: ObjectId) -> Option<Arc<PickEnvironment>> {
        if let Some(hit) = self.pick_cache.0.lock().ok()?.get(&id) {
            return hit.clone();
        }
        let built = self.build_pick_environment(id).map(Arc::new);
        if let Ok(mut m) = self.pick_cache.0.lock() {
            m.insert(id, built.clone());
        }
        built
    }

    fn build_pick_environment(&self, id: ObjectId) -> Option<PickEnvironment> {
        let cells = self.shell(id);
        if cells.is_empty() {
            return None;
        }
        let g = self.grid?;
        let mut blocked = self.blocked.clone();
        for &idx in cells {
            blocked[idx] = false;
        }
        // Exactly the shell's voxels, as few boxes as runs allow.
        let shell: Vec<EnvObject> = crate::cell_boxes::merge_cells(&g, cells)
            .iter()
            .map(|b| {
                let (c, size) = b.center_and_size(&g);
                EnvObject {
                    id: shell_id(id),
                    shape: Shape::Box { size },
                    pose: Isometry3::translation(c[0], c[1], c[2]),
                }
            })
            .collect();
        // The shell is taken out of the scene's blocked voxels: its
        // distance field and counts still bound the rest.
        let mut voxels = Environment::new();
        voxels.voxels = Some(match &self.env.voxels {
            Some(v) => VoxelObstacles::subset_of(v, blocked),
            None => VoxelObstacles::new(g, blocked),
        });
        let mut full = Environment::new();
        full.boxes = self.env.boxes.clone();
        full.objects = self.env.objects.clone();
        full.objects.extend(shell.iter().cloned());
        full.voxels = voxels.voxels.clone();
        Some(PickEnvironment {
            full: PreparedEnvironment::new(full),
            voxels,
            shell,
            shell_id: shell_id(id),
            scope: if self.own_shadow_gripper {
                ExemptScope::Gripper
            } else {
                ExemptScope::Fingers
            },
        })
    }

    /// Outline voxels unblocked by the exact shadow test (module docs).
    pub fn outline_voxels_cleared(&self) -> usize {
        self.outline_cleared
    }

    /// Version of the voxel map the scene was built from (0 without a map).
    pub fn map_version(&self) -> u64 {
        self.map_version
    }

    /// Version of the perceived objects the scene was built from.
    pub fn objects_version(&self) -> u64 {
        self.objects_version
    }

    /// `Err(StaleMap)` unless the request names exactly this scene's map and
    /// objects versions (for the motion planner's service shell).
    pub fn check_versions(
        &self,
        map_version: u64,
        objects_version: u64,
    ) -> Result<(), PlanFailure> {
        if map_version != self.map_version {
            return Err(PlanFailure::StaleMap {
                requested: map_version,
                latest: self.map_version,
            });
        }
        if objects_version != self.objects_version {
            return Err(PlanFailure::StaleMap {
                requested: objects_version,
                latest: self.objects_version,
            });
        }
        Ok(())
    }

    /// Recognised objects.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }

    /// The recognised object with this id.
    pub fn object(&self, id: ObjectId) -> Option<&SceneObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Partially seen objects (obstacles only, never grasped), including
    /// recognised ones whose model or pose was unusable.
    pub fn partial_objects(&self) -> &[ObjectId] {
        &self.partial
    }

    /// Recognised objects that had to be treated as partially seen.
    pub fn unusable_objects(&self) -> &[ObjectId] {
        &self.unusable
    }

    /// Names of the static boxes (indexed like the environment's boxes).
    pub fn box_names(&self) -> &[String] {
        &self.box_names
    }

    /// The full collision environment (boxes, recognised objects, voxels).
    pub fn environment(&self) -> &Environment {
        &self.env
    }

    /// [`PlanningScene::environment`] prepared for exact checks (once).
    pub fn prepared_environment(&self) -> &PreparedEnvironment {
        self.prepared
            .0
            .get_or_init(|| PreparedEnvironment::new(self.env.clone()))
    }

    /// The voxel obstacles alone, if the scene has a map.
    pub fn voxel_environment(&self) -> Option<&Environment> {
        self.env_voxels.as_ref()
    }

    /// The map's grid, if any.
    pub fn grid(&self) -> Option<&GridSpec> {
        self.grid.as_ref()
    }

    /// Number of blocked voxels.
    pub fn blocked_voxels(&self) -> usize {
        self.blocked.iter().filter(|b| **b).count()
    }

    /// True when some blocked voxel lies in the world box `[min, max]`.
    pub fn any_blocked_in(&self, min: [f64; 3], max: [f64; 3]) -> bool {
        let Some(g) = &self.grid else {
            return false;
        };
        let Some((lo, hi)) = g.index_range(min, max) else {
            return false;
        };
        self.blocked_sum.count(lo, hi) > 0
    }

    /// What a contact is attributed to: an object's body, the voxels of a
    /// partially seen object, or unseen space that a known object hides
    /// (its own-shadow shell, or an occluded voxel whose nearest occluder
    /// it is) count as that object, since moving it frees or reveals the
    /// space; other unseen space is the environment's; the workspace and
    /// the robot itself are static.
    pub fn attribute(&self, c: &Contact) -> Blocker {
        match c.obstacle {
            Obstacle::Object(id) => Blocker::Object(ObjectId(id & !SHELL_BIT)),
            Obstacle::Voxel(ijk) => self.voxel_blocker(ijk),
            _ => Blocker::Static,
        }
    }

    /// Every voxel's group for the collision checks: the id of the object it
    /// is attributed to, or [`ENVIRONMENT_GROUP`] (see
    /// [`PlanningScene::attribute`]); voxels of one group are attributed
    /// alike, so one contact per group names every blocker.
    fn voxel_groups(&self) -> Vec<u32> {
        (0..self.owner.len())
            .map(|i| {
                self.owner[i]
                    .or(self.shadow[i])
                    .map_or(ENVIRONMENT_GROUP, |o| o.0)
            })
            .collect()
    }

    /// What the blocked voxel `ijk` is attributed to (see
    /// [`PlanningScene::attribute`]).
    fn voxel_blocker(&self, ijk: [u32; 3]) -> Blocker {
        let Some(g) = &self.grid else {
            return Blocker::Environment;
        };
        let i = g.linear(ijk);
        self.owner[i]
            .or(self.shadow[i])
            .map_or(Blocker::Environment, Blocker::Object)
    }

    /// Why the object `shape` at `pose` (raised by `clearance`) would
    /// collide with the scene, ignoring object `ignore`; `None` when free.
    /// Exact (parry) against boxes, recognised objects and blocked voxels.
    pub fn volume_blocked(
        &self,
        shape: &Shape,
        pose: &Isometry3<f64>,
        clearance: f64,
        ignore: ObjectId,
    ) -> Option<String> {
        self.volume_blocker_except(shape, pose, clearance, ignore, &[])
            .map(|(_, why)| why)
    }

    /// [`PlanningScene::volume_blocked`] for the straight lift of the
    /// recognised object `id` (`shape` at `pose`: its column swept up):
    /// `id`'s own-shadow shell does not count. Whatever lies in the column
    /// above an object rests on it and is in the camera's view of its top
    /// face, so nothing that `id` alone hides can be in the column; shell
    /// voxels meet the column only through the voxels' 1 cm cubes and the
    /// shadow margin along its edges.
    pub fn lift_blocked(
        &self,
        shape: &Shape,
        pose: &Isometry3<f64>,
        clearance: f64,
        id: ObjectId,
    ) -> Option<(Blocker, String)> {
        self.volume_blocker_except(shape, pose, clearance, id, self.shell(id))
    }

    /// [`PlanningScene::volume_blocked`] ignoring the voxels in `skip`
    /// (sorted indices), with what the first obstacle found is attributed
    /// to.
    fn volume_blocker_except(
        &self,
        shape: &Shape,
        pose: &Isometry3<f64>,
        clearance: f64,
        ignore: ObjectId,
        skip: &[usize],
    ) -> Option<(Blocker, String)> {
        let pose = Isometry3::translation(0.0, 0.0, clearance) * pose;
        let (s, local) = shape.to_parry();
        let sp = pose * local;
        for (i, b) in self.env.boxes.iter().enumerate() {
            if intersection_test(&sp, s.as_ref(), &b.pose, &Cuboid::new(b.half_extents))
                .unwrap_or(true)
            {
                return Some((
                    Blocker::Static,
                    format!("static box `{}`", self.box_names[i]),
                ));
            }
        }
        for o in &self.objects {
            if o.id == ignore {
                continue;
            }
            let (os, ol) = o.shape.to_parry();
            if intersection_test(&sp, s.as_ref(), &(o.pose * ol), os.as_ref()).unwrap_or(true) {
                return Some((Blocker::Object(o.id), format!("object {}", o.id)));
            }
        }
        let g = self.grid.as_ref()?;
        let aabb = shape.world_aabb(&pose);
        let (lo, hi) = g.index_range(aabb.mins.into(), aabb.maxs.into())?;
        if self.blocked_sum.count(lo, hi) == 0 {
            return None;
        }
        let cube = Cuboid::new(Vector3::repeat(g.resolution * 0.5));
        blocked_in(g, &self.blocked, lo, hi)
            .filter(|idx| skip.binary_search(idx).is_err())
            .find(|&idx| {
                let c = g.center(g.ijk(idx));
                intersection_test(
                    &sp,
                    s.as_ref(),
                    &Isometry3::translation(c.x, c.y, c.z),
                    &cube,
                )
                .unwrap_or(true)
            })
            .map(|idx| {
                let [i, j, k] = g.ijk(idx);
                let c = g.center([i, j, k]);
                let blocker = self.voxel_blocker([i, j, k]);
                let owner = match blocker {
                    Blocker::Object(o) => format!(", attributed to {o}"),
                    Blocker::Environment | Blocker::Static => String::new(),
                };
                let why = format!(
                    "unseen or occupied voxel [{i}, {j}, {k}] at ({:.3}, {:.3}, {:.3}){owner}",
                    c.x, c.y, c.z
                );
                (blocker, why)
            })
    }

    /// The pose message of a recognised object.
    pub fn object_pose(&self, id: ObjectId) -> Option<Pose> {
        self.object(id).map(|o| Pose::from_isometry(&o.pose))
    }
}

/// Blocked voxels in the index box `[lo, hi)` hidden by object `id` alone
/// (occluded, with occluder set `{id}`).
fn hidden_by_alone(
    map: &VoxelMap,
    states: &[VoxelState],
    blocked: &[bool],
    id: ObjectId,
    lo: [u32; 3],
    hi: [u32; 3],
) -> Vec<usize> {
    blocked_in(&map.grid, blocked, lo, hi)
        .filter(|&idx| match states[idx] {
            VoxelState::Occluded { set, .. } => {
                map.occluder_sets.get(set as usize).map(Vec::as_slice) == Some(&[id])
            }
            _ => false,
        })
        .collect()
}

/// Linear indices of the blocked voxels in the index box `[lo, hi)`.
fn blocked_in<'a>(
    g: &'a GridSpec,
    blocked: &'a [bool],
    lo: [u32; 3],
    hi: [u32; 3],
) -> impl Iterator<Item = usize> + 'a {
    (lo[2]..hi[2])
        .flat_map(move |k| (lo[1]..hi[1]).flat_map(move |j| (lo[0]..hi[0]).map(move |i| [i, j, k])))
        .map(|ijk| g.linear(ijk))
        .filter(|&idx| blocked[idx])
}

#[cfg(test)]
mod tests;
