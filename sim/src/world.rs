//! The world's state and its rules for picking and placing.

use crate::render::{Renderable, Rendered, Renderer};
use crate::scene::Scene;
use crate::support::{rests_on, stably_supported_by, Resting, CONTACT_TOL};
use nalgebra::{Isometry3, Point3};
use parry3d_f64::query;
use parry3d_f64::shape::{Cuboid, SharedShape};
use rummage_geom::{Pose, Shape};
use rummage_msgs::sensor::{LABEL_OBJECT_BASE, LABEL_WORKSPACE};
use rummage_msgs::ObjectId;

/// Penetration depth tolerated between resting objects (m).
pub const PENETRATION_TOL: f64 = 5e-4;
/// Largest tilt of a placed object from upright (rad).
pub const UPRIGHT_TOL: f64 = 0.02;
/// Margin by which a supported object's centre must lie inside its support's top face (m).
pub const SUPPORT_MARGIN: f64 = 0.003;

/// A pick or place the world refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// No such object in the world.
    #[error("no object {0} in the world")]
    UnknownObject(ObjectId),
    /// The gripper already holds an object.
    #[error("cannot pick {wanted}: the gripper already holds {held}")]
    AlreadyHolding {
        /// Object requested.
        wanted: ObjectId,
        /// Object held.
        held: ObjectId,
    },
    /// The object is not the one held.
    #[error("cannot place {0}: it is not held")]
    NotHeld(ObjectId),
    /// Objects rest on the object to pick.
    #[error("cannot pick {object}: it supports {supported:?}")]
    SupportsOthers {
        /// Object requested.
        object: ObjectId,
        /// Objects resting on it.
        supported: Vec<ObjectId>,
    },
    /// The placement intersects another object.
    #[error("cannot place {object}: it would intersect {other}")]
    IntersectsObject {
        /// Object placed.
        object: ObjectId,
        /// Object hit.
        other: ObjectId,
    },
    /// The placement intersects the workspace (table, walls).
    #[error("cannot place {object}: it would intersect the workspace's `{part}`")]
    IntersectsWorkspace {
        /// Object placed.
        object: ObjectId,
        /// Workspace box hit.
        part: String,
    },
    /// The placement leaves the table top (or the workspace, without a table).
    #[error("cannot place {0}: it would leave the table top")]
    OutsideWorkspace(ObjectId),
    /// The placement does not rest on the table or stably on an object.
    #[error("cannot place {0}: it would not rest on the table or stably on another object")]
    Unsupported(ObjectId),
    /// The placement is not upright.
    #[error("cannot place {0}: it must stand upright")]
    NotUpright(ObjectId),
}

/// The simulated world: the scene plus what has changed since.
#[derive(Clone)]
pub struct World {
    scene: Scene,
    poses: Vec<Isometry3<f64>>,
    shapes: Vec<Shape>,
    held: Option<(usize, Isometry3<f64>)>,
    removed: Vec<bool>,
    joints: Vec<f64>,
}

impl World {
    /// The world in the scene's initial state.
    pub fn new(scene: Scene) -> Self {
        let poses = scene.objects.iter().map(|o| o.pose.to_isometry()).collect();
        let shapes = scene.objects.iter().map(|o| scene.shape_of(o)).collect();
        let n = scene.objects.len();
        World {
            scene,
            poses,
            shapes,
            held: None,
            removed: vec![false; n],
            joints: Vec::new(),
        }
    }

    /// The scene (initial state, static parts and library).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    fn index(&self, id: ObjectId) -> Result<usize, WorldError> {
        self.scene
            .objects
            .iter()
            .position(|o| o.id == id)
            .ok_or(WorldError::UnknownObject(id))
    }

    /// Current pose of an object.
    pub fn pose(&self, id: ObjectId) -> Option<Isometry3<f64>> {
        self.index(id).ok().map(|i| self.poses[i])
    }

    /// Shape of an object.
    pub fn shape(&self, id: ObjectId) -> Option<Shape> {
        self.index(id).ok().map(|i| self.shapes[i])
    }

    /// Objects still in the world (not carried away), with their current poses.
    pub fn objects(&self) -> impl Iterator<Item = (ObjectId, Shape, Isometry3<f64>)> + '_ {
        self.scene
            .objects
            .iter()
            .enumerate()
            .filter(|(i, _)| !self.removed[*i])
            .map(|(i, o)| (o.id, self.shapes[i], self.poses[i]))
    }

    /// The held object and its pose in the tool frame.
    pub fn held(&self) -> Option<(ObjectId, Isometry3<f64>)> {
        self.held.map(|(i, t)| (self.scene.objects[i].id, t))
    }

    /// The robot's joint positions.
    pub fn joints(&self) -> &[f64] {
        &self.joints
    }

    /// Sets the robot's joint positions.
    pub fn set_joints(&mut self, q: &[f64]) {
        self.joints.clear();
        self.joints.extend_from_slice(q);
    }

    fn resting(&self, i: usize) -> Resting {
        Resting {
            shape: self.shapes[i],
            pose: self.poses[i],
        }
    }

    fn on_table(&self, i: usize) -> bool {
        (self.resting(i).bottom() - self.scene.workspace.table_z()).abs() <= CONTACT_TOL
    }

    /// Objects resting directly on `id`.
    pub fn supported_by(&self, id: ObjectId) -> Vec<ObjectId> {
        let Ok(j) = self.index(id) else {
            return Vec::new();
        };
        (0..self.poses.len())
            .filter(|&i| i != j && !self.removed[i] && Some(i) != self.held.map(|h| h.0))
            .filter(|&i| rests_on(&self.resting(i), &self.resting(j)))
            .map(|i| self.scene.objects[i].id)
            .collect()
    }

    /// Number of objects resting on `id`, directly or through others.
    pub fn count_above(&self, id: ObjectId) -> usize {
        let mut seen = vec![id];
        let mut frontier = vec![id];
        while let Some(o) = frontier.pop() {
            for s in self.supported_by(o) {
                if !seen.contains(&s) {
                    seen.push(s);
                    frontier.push(s);
                }
            }
        }
        seen.len() - 1
    }

    /// Grasps `id`: refused when something rests on it or an object is held.
    /// The object then moves with the tool at `tool_to_object`.
    pub fn attach(
        &mut self,
        id: ObjectId,
        tool_to_object: Isometry3<f64>,
    ) -> Result<(), WorldError> {
        let i = self.index(id)?;
        if self.removed[i] {
            return Err(WorldError::UnknownObject(id));
        }
        if let Some((h, _)) = self.held {
            return Err(WorldError::AlreadyHolding {
                wanted: id,
                held: self.scene.objects[h].id,
            });
        }
        let supported = self.supported_by(id);
        if !supported.is_empty() {
            return Err(WorldError::SupportsOthers {
                object: id,
                supported,
            });
        }
        self.held = Some((i, tool_to_object));
        Ok(())
    }

    /// Moves the held object with the tool (tool pose in the world).
    pub fn move_held(&mut self, tool: &Isometry3<f64>) {
        if let Some((i, t)) = self.held {
            self.poses[i] = tool * t;
        }
    }

    /// Checks whether object `i` could rest at `pose` (ignoring object `i` itself).
    fn check_rest(&self, i: usize, pose: &Isometry3<f64>) -> Result<(), WorldError> {
        let id = self.scene.objects[i].id;
        let shape = self.shapes[i];
        if !Pose::from_isometry(pose).is_upright(UPRIGHT_TOL) {
            return Err(WorldError::NotUpright(id));
        }
        let ws = &self.scene.workspace;
        let aabb = shape.world_aabb(pose);
        let eps = 1e-6;
        let (lo, hi) = ws.rest_bounds();
        if aabb.mins.x < lo[0] - eps
            || aabb.mins.y < lo[1] - eps
            || aabb.maxs.x > hi[0] + eps
            || aabb.maxs.y > hi[1] + eps
            || aabb.maxs.z > ws.max[2] + eps
        {
            return Err(WorldError::OutsideWorkspace(id));
        }
        let me = Resting { shape, pose: *pose };
        let (ps, local) = shape.to_parry();
        let iso = pose * local;
        for b in &ws.boxes {
            let bs = Cuboid::new(nalgebra::Vector3::from(b.size) * 0.5);
            let biso = Isometry3::translation(b.center[0], b.center[1], b.center[2]);
            if penetrates(&iso, ps.as_ref(), &biso, &bs) {
                return Err(WorldError::IntersectsWorkspace {
                    object: id,
                    part: b.name.clone(),
                });
            }
        }
        let mut supported = (me.bottom() - ws.table_z()).abs() <= CONTACT_TOL;
        for j in 0..self.poses.len() {
            if j == i || self.removed[j] || Some(j) == self.held.map(|h| h.0) {
                continue;
            }
            let (os, olocal) = self.shapes[j].to_parry();
            if penetrates(&iso, ps.as_ref(), &(self.poses[j] * olocal), os.as_ref()) {
                return Err(WorldError::IntersectsObject {
                    object: id,
                    other: self.scene.objects[j].id,
                });
            }
            if !supported && stably_supported_by(&me, &self.resting(j), SUPPORT_MARGIN) {
                supported = true;
            }
        }
        if !supported {
            return Err(WorldError::Unsupported(id));
        }
        Ok(())
    }

    /// Whether object `id` may rest at `pose` (the rules [`World::place`]
    /// applies), without changing anything: for checks before the robot
    /// moves.
    pub fn check_placement(&self, id: ObjectId, pose: &Isometry3<f64>) -> Result<(), WorldError> {
        let i = self.index(id)?;
        self.check_rest(i, pose)
    }

    /// Whether object `id` may be grasped now (the rules [`World::attach`]
    /// applies, other than what is already held), without changing anything.
    pub fn check_grasp(&self, id: ObjectId) -> Result<(), WorldError> {
        let i = self.index(id)?;
        if self.removed[i] {
            return Err(WorldError::UnknownObject(id));
        }
        let supported = self.supported_by(id);
        if !supported.is_empty() {
            return Err(WorldError::SupportsOthers {
                object: id,
                supported,
            });
        }
        Ok(())
    }

    /// Places the held object `id` at `pose` and opens the gripper.
    /// Refused, with nothing changed, when the placement breaks a rule.
    pub fn place(&mut self, id: ObjectId, pose: &Isometry3<f64>) -> Result<(), WorldError> {
        let i = self.index(id)?;
        if self.held.map(|h| h.0) != Some(i) {
            return Err(WorldError::NotHeld(id));
        }
        self.check_rest(i, pose)?;
        self.poses[i] = *pose;
        self.held = None;
        Ok(())
    }

    /// Removes the held object from the world (carried out of the workspace).
    pub fn remove_held(&mut self) -> Option<ObjectId> {
        let (i, _) = self.held.take()?;
        self.removed[i] = true;
        Some(self.scene.objects[i].id)
    }

    /// True when the object has been carried out of the workspace.
    pub fn is_removed(&self, id: ObjectId) -> bool {
        self.index(id).map(|i| self.removed[i]).unwrap_or(false)
    }

    /// Checks every resting object (not held) against the rules: inside the
    /// workspace, no interpenetration, stably supported. Used to verify
    /// generated scenes.
    pub fn check_resting(&self) -> Result<(), WorldError> {
        for i in 0..self.poses.len() {
            if self.removed[i] || Some(i) == self.held.map(|h| h.0) {
                continue;
            }
            self.check_rest(i, &self.poses[i])?;
        }
        Ok(())
    }

    /// Whether object `id` rests directly on the table.
    pub fn rests_on_table(&self, id: ObjectId) -> bool {
        self.index(id).map(|i| self.on_table(i)).unwrap_or(false)
    }

    /// Everything the camera can see: workspace boxes and objects, plus `extra` (robot links).
    pub fn renderables(&self, extra: &[Renderable]) -> Vec<Renderable> {
        let mut out: Vec<Renderable> = self
            .scene
            .workspace
            .boxes
            .iter()
            .map(|b| Renderable {
                shape: SharedShape::cuboid(b.size[0] * 0.5, b.size[1] * 0.5, b.size[2] * 0.5),
                iso: Isometry3::translation(b.center[0], b.center[1], b.center[2]),
                label: LABEL_WORKSPACE,
                color: b.color,
            })
            .collect();
        for (i, o) in self.scene.objects.iter().enumerate() {
            if self.removed[i] {
                continue;
            }
            let (s, local) = self.shapes[i].to_parry();
            out.push(Renderable {
                shape: s,
                iso: self.poses[i] * local,
                label: LABEL_OBJECT_BASE + o.id.0,
                color: o.color,
            });
        }
        out.extend_from_slice(extra);
        out
    }

    /// Renders the scene's camera at `width × height`, with `extra` items.
    pub fn render(&self, width: u32, height: u32, extra: &[Renderable]) -> Rendered {
        Renderer::new(self.renderables(extra)).render(&self.scene.camera, width, height)
    }

    /// True when the world point lies inside some object (ground truth, for tests).
    pub fn point_in_object(&self, p: &Point3<f64>) -> Option<ObjectId> {
        self.objects()
            .find(|(_, s, pose)| s.contains_world(pose, p))
            .map(|(id, _, _)| id)
    }
}

fn penetrates(
    a: &Isometry3<f64>,
    sa: &dyn parry3d_f64::shape::Shape,
    b: &Isometry3<f64>,
    sb: &dyn parry3d_f64::shape::Shape,
) -> bool {
    match query::contact(a, sa, b, sb, 0.0) {
        Ok(Some(c)) => c.dist < -PENETRATION_TOL,
        Ok(None) => false,
        // Unsupported pair: fall back to a plain intersection test (conservative).
        Err(_) => query::intersection_test(a, sa, b, sb).unwrap_or(true),
    }
}
