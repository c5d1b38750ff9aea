//! The map pre-flight every backend gets: each trajectory is checked
//! against a voxel map and perceived objects the driver itself received,
//! by the obstacle rules the motion planner plans with
//! ([`rummage_scene`], "What the arm may enter" in
//! `docs/architecture.md`), before the backend sees it. A hardware backend
//! has no ground truth: this check is what keeps a wrong plan from moving
//! the arm into space the map does not show free.
//!
//! **Which map.** The map the request names (the one the motion was
//! planned against; the latest when it names none), if the driver has
//! received it and has released nothing since: only the robot moves
//! objects, so that map and what the driver did since (the object it
//! holds, taken out of the map's objects) is the world, while a newer map
//! may not show free what the held object now hides. After a release,
//! only maps newer than every map received before it count: they show
//! where the object came to rest.
//!
//! The planner labels its segments (approach, lift, descent, retreat) for
//! its own final check; a trajectory carries no labels, so the driver
//! reads them off the trajectory itself:
//! - the segment that ends at an `Attach` waypoint ends at the grasp (the
//!   fingers may touch the grasped object there);
//! - after an `Attach`, the segments along which the tool rises straight
//!   up (within [`LINE_TOLERANCE`] of the vertical through the grasp, at
//!   most [`MAX_SUPPORT_TRAVEL`]) are the lift; before a `Detach`, those
//!   along which it comes straight down to the release are the descent
//!   (the held object's bottom slab is not checked there);
//! - after a `Detach`, those along which it rises straight up are the
//!   retreat (the fingers may touch the released object);
//! - every other segment is free motion.
//!
//! The held object is the driver's own record: the last `Attach` it
//! executed, with the shape the scene gave that object then.
//!
//! **Retrace rule.** A trajectory that runs the driver's own executed
//! motions since the last grasp exactly backwards, releasing the object
//! where it was grasped (the task planner's put-back after a
//! lift-and-look), passes without the map: the robot swept exactly that
//! space holding exactly this object a moment ago, each motion passed this
//! check then, and only the robot moves objects. The new map cannot show
//! that space free (the held object hides the spot it left).

use nalgebra::Isometry3;
use rummage_msgs::map::VoxelMap;
use rummage_msgs::objects::{ModelLibrary, PerceivedObjects};
use rummage_msgs::robot::{GripperAction, JointTrajectory};
use rummage_msgs::ObjectId;
use rummage_robot::sda10f::finger_opening_for;
use rummage_robot::CollisionModel;
use rummage_scene::{
    clear_robot_space, verify_motion, HeldSpec, PlannedMotion, PlanningScene, SceneRules,
    SegmentMode,
};
use std::collections::VecDeque;
use std::sync::Arc;

/// How far (m) the tool may stray from the vertical line of a lift,
/// descent or retreat for its segments to count as one: the planner's
/// Cartesian lines hold it to its IK tolerance (about 1 mm measured).
pub const LINE_TOLERANCE: f64 = 0.003;
/// Longest vertical travel (m) read as a lift, descent or retreat. The
/// planner's lift rises by its `lift_height` (0.12 m) or the object's
/// height plus 4 cm, plus 0.15 m when that is blocked; its descent is
/// 0.08 m. The bottom slab of an object moved straight up only sweeps
/// the cross-section its upper part swept before, so the bound is loose.
pub const MAX_SUPPORT_TRAVEL: f64 = 0.5;
/// Perceived-object messages kept to pair with a later map.
const OBJECTS_KEPT: usize = 8;
/// Maps kept for requests naming an older version.
const MAPS_KEPT: usize = 4;
/// Largest joint difference (rad) at which a waypoint retraces another.
pub const RETRACE_TOLERANCE: f64 = 1e-6;

/// Why the map pre-flight refused a trajectory.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapRefusal {
    /// The map (or the perceived objects of its version) was not received.
    #[error("no map to check against (map {map:?}, objects of version {objects:?} missing)")]
    NoMap {
        /// Version of the map wanted, if any.
        map: Option<u64>,
        /// The objects version that map needs.
        objects: Option<u64>,
    },
    /// The map predates the driver's last release.
    #[error("map {map} predates the last release (maps from version {fresh} on show it)")]
    StaleMap {
        /// Version of the map named.
        map: u64,
        /// Oldest version that shows the release.
        fresh: u64,
    },
    /// The scene could not be built from the messages.
    #[error("map pre-flight: {0}")]
    Scene(String),
    /// The motion meets space the map does not show free.
    #[error("map pre-flight: {0}")]
    Collision(String),
}

/// Which rule cleared a trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClearedBy {
    /// Every segment against the map (module docs).
    Map,
    /// The retrace rule (module docs).
    Retrace,
}

/// What a passed map pre-flight checked.
#[derive(Clone, Debug, PartialEq)]
pub struct MapClearance {
    /// Map version checked against (of the latest map).
    pub map_version: u64,
    /// Segments checked against the map (0 for a retrace).
    pub segments: u64,
    /// Of those, the ones cleared only by the own-shadow allowance (a
    /// picking finger in unseen space behind the picked object; the
    /// allowance is not certified by the map).
    pub own_shadow_segments: u64,
    /// The rule that cleared the trajectory.
    pub cleared_by: ClearedBy,
    /// What the gripper holds once the trajectory has run.
    held_after: Option<HeldSpec>,
}

/// The driver's map pre-flight: its own copy of the map and objects, and
/// the held object it tracks.
pub struct MapCheck {
    rules: SceneRules,
    collision: CollisionModel,
    library: ModelLibrary,
    objects: VecDeque<PerceivedObjects>,
    maps: VecDeque<VoxelMap>,
    /// Oldest map version that postdates the last release.
    fresh_from: u64,
    /// The scene of one map version.
    scene: Option<(u64, Arc<PlanningScene>)>,
    held: Option<HeldSpec>,
    /// Waypoints executed since the last grasp (from the start of the
    /// trajectory that grasped) and the grasp's index among them, while
    /// the object is held.
    since_grasp: Option<(Vec<Vec<f64>>, usize)>,
}

impl MapCheck {
    /// A map pre-flight with these rules, the robot's collision model and
    /// the model library perception recognises objects from.
    pub fn new(rules: SceneRules, collision: CollisionModel, library: ModelLibrary) -> Self {
        MapCheck {
            rules,
            collision,
            library,
            objects: VecDeque::new(),
            maps: VecDeque::new(),
            fresh_from: 0,
            scene: None,
            held: None,
            since_grasp: None,
        }
    }

    /// Takes a perceived-objects message.
    pub fn observe_objects(&mut self, objects: PerceivedObjects) {
        if self.objects.iter().any(|o| o.version == objects.version) {
            return;
        }
        self.objects.push_back(objects);
        while self.objects.len() > OBJECTS_KEPT {
            self.objects.pop_front();
        }
    }

    /// Takes a voxel map; one not newer than the latest held is ignored.
    pub fn observe_map(&mut self, map: VoxelMap) {
        if self.maps.back().is_some_and(|m| m.version >= map.version) {
            return;
        }
        self.maps.push_back(map);
        while self.maps.len() > MAPS_KEPT {
            self.maps.pop_front();
        }
    }

    /// Version of the latest map received.
    pub fn map_version(&self) -> Option<u64> {
        self.maps.back().map(|m| m.version)
    }

    /// The object the driver believes it holds.
    pub fn held(&self) -> Option<ObjectId> {
        self.held.as_ref().map(|h| h.id)
    }

    /// The scene of map `version` (0: the latest) and its objects.
    fn scene(&mut self, version: u64) -> Result<Arc<PlanningScene>, MapRefusal> {
        let map = match version {
            0 => self.maps.back(),
            v => self.maps.iter().find(|m| m.version == v),
        }
        .ok_or(MapRefusal::NoMap {
            map: (version > 0).then_some(version),
            objects: None,
        })?;
        if map.version < self.fresh_from {
            return Err(MapRefusal::StaleMap {
                map: map.version,
                fresh: self.fresh_from,
            });
        }
        if let Some((v, s)) = &self.scene {
            if *v == map.version {
                return Ok(s.clone());
            }
        }
        let objects = self
            .objects
            .iter()
            .find(|o| o.version == map.objects_version)
            .ok_or(MapRefusal::NoMap {
                map: Some(map.version),
                objects: Some(map.objects_version),
            })?;
        let s = PlanningScene::build(&self.library, objects, Some(map), &self.rules)
            .map_err(|e| MapRefusal::Scene(e.to_string()))?;
        let s = Arc::new(s);
        self.scene = Some((map.version, s.clone()));
        Ok(s)
    }

    /// Checks a validated trajectory planned against map `map_version`
    /// (0: the latest; module docs).
    pub fn check(
        &mut self,
        t: &JointTrajectory,
        map_version: u64,
    ) -> Result<MapClearance, MapRefusal> {
        if self.retraces(t) {
            return Ok(MapClearance {
                map_version: self.map_version().unwrap_or(0),
                segments: 0,
                own_shadow_segments: 0,
                cleared_by: ClearedBy::Retrace,
                held_after: None,
            });
        }
        let scene = self.scene(map_version)?;
        let points: Vec<Vec<f64>> = t.points.iter().map(|p| p.positions.clone()).collect();
        let Some(start) = points.first() else {
            return Err(MapRefusal::Scene("trajectory has no points".into()));
        };
        let held = self.held;
        let cleared = clear_robot_space(
            &self.collision,
            &scene,
            start,
            held.as_ref(),
            self.rules.robot_space_margin,
        );
        let scene: &PlanningScene = cleared.as_ref().unwrap_or(&scene);
        let attach = t.events.iter().find_map(|e| match &e.action {
            GripperAction::Attach {
                object,
                tool_to_object,
            } => Some((e.at_point as usize, *object, tool_to_object.to_isometry())),
            GripperAction::Detach { .. } => None,
        });
        let opening = match (&held, attach) {
            (Some(h), _) => Some(finger_opening_for(&h.shape, &h.tool_to_object)),
            (None, Some((_, object, tf))) => scene
                .object(object)
                .map(|o| finger_opening_for(&o.shape, &tf)),
            (None, None) => None,
        };
        let motion = PlannedMotion {
            modes: self.modes(t, &points),
            points,
            events: t.events.clone(),
            finger_opening: opening,
        };
        let pick = attach.and_then(|(_, object, _)| scene.pick_environment(object));
        let stats = verify_motion(
            &self.collision,
            scene,
            held,
            &motion,
            self.rules.support_clearance,
            pick.as_deref(),
        )
        .map_err(MapRefusal::Collision)?;
        let mut held_after = held;
        for e in &t.events {
            held_after = match &e.action {
                GripperAction::Attach {
                    object,
                    tool_to_object,
                } => scene.object(*object).map(|o| HeldSpec {
                    id: *object,
                    shape: o.shape,
                    tool_to_object: tool_to_object.to_isometry(),
                }),
                GripperAction::Detach { .. } => None,
            };
        }
        Ok(MapClearance {
            map_version: scene.map_version(),
            segments: stats.segments,
            own_shadow_segments: stats.own_shadow_segments,
            cleared_by: ClearedBy::Map,
            held_after,
        })
    }

    /// True when `t` runs the motions since the last grasp backwards and
    /// releases the held object where it was grasped (module docs).
    fn retraces(&self, t: &JointTrajectory) -> bool {
        let (Some((chain, grasp)), Some(h)) = (&self.since_grasp, &self.held) else {
            return false;
        };
        let released_at_grasp = matches!(
            t.events.as_slice(),
            [e] if matches!(e.action, GripperAction::Detach { object } if object == h.id)
        );
        released_at_grasp
            && t.points.len() == chain.len()
            && t.points.iter().zip(chain.iter().rev()).all(|(p, q)| {
                p.positions.len() == q.len()
                    && p.positions
                        .iter()
                        .zip(q)
                        .all(|(a, b)| (a - b).abs() <= RETRACE_TOLERANCE)
            })
            && t.events[0].at_point as usize + grasp + 1 == chain.len()
    }

    /// The segment modes read off the trajectory (module docs).
    fn modes(&self, t: &JointTrajectory, points: &[Vec<f64>]) -> Vec<SegmentMode> {
        let model = self.collision.model();
        let tool: Vec<Isometry3<f64>> = points.iter().map(|q| model.tool_pose(q)).collect();
        let n = points.len().saturating_sub(1);
        let mut modes = vec![SegmentMode::Transit; n];
        // The run of segments from waypoint `from` along which the tool
        // moves straight up (`up`) or, walking backwards, came straight
        // down; returns the segment indices.
        let vertical = |from: usize, forward: bool| -> Vec<usize> {
            let origin = tool[from].translation.vector;
            let mut out = Vec::new();
            let mut k = from;
            loop {
                let next = if forward { k + 1 } else { k.wrapping_sub(1) };
                if next >= tool.len() {
                    break;
                }
                let p = tool[next].translation.vector;
                let d = p - origin;
                let horizontal = (d.x * d.x + d.y * d.y).sqrt();
                let prev_z = tool[k].translation.vector.z;
                // Standing still (the gripper closing or opening) keeps
                // the run going; any fall ends it.
                if horizontal > LINE_TOLERANCE || p.z < prev_z || d.z > MAX_SUPPORT_TRAVEL {
                    break;
                }
                out.push(if forward { k } else { next });
                k = next;
            }
            out
        };
        for e in &t.events {
            let at = e.at_point as usize;
            match &e.action {
                GripperAction::Attach { object, .. } => {
                    if at >= 1 && at <= n {
                        modes[at - 1] = SegmentMode::Approach {
                            object: *object,
                            to_grasp: true,
                        };
                    }
                    for k in vertical(at, true) {
                        modes[k] = SegmentMode::Support;
                    }
                }
                GripperAction::Detach { object } => {
                    for k in vertical(at, false) {
                        modes[k] = SegmentMode::Support;
                    }
                    for k in vertical(at, true) {
                        modes[k] = SegmentMode::Retreat { object: *object };
                    }
                }
            }
        }
        modes
    }

    /// Records what `t`, which passed the check with `clearance`, did once
    /// executed: the gripper now holds what the clearance says, and the
    /// motion joins the record the retrace rule reads.
    pub fn executed(&mut self, clearance: &MapClearance, t: &JointTrajectory) {
        self.held = clearance.held_after;
        let released = t
            .events
            .iter()
            .any(|e| matches!(e.action, GripperAction::Detach { .. }));
        if released {
            self.fresh_from = self.map_version().map_or(0, |v| v + 1);
        }
        if self.held.is_none() {
            self.since_grasp = None;
            return;
        }
        let grasp = t.events.iter().rev().find_map(|e| match e.action {
            GripperAction::Attach { .. } => Some(e.at_point as usize),
            GripperAction::Detach { .. } => None,
        });
        let points = t.points.iter().map(|p| p.positions.clone());
        match (grasp, &mut self.since_grasp) {
            (Some(g), _) => self.since_grasp = Some((points.collect(), g)),
            (None, Some((chain, _))) if t.events.is_empty() => chain.extend(points.skip(1)),
            (None, _) => self.since_grasp = None,
        }
    }

    /// An execution broke off: the world may not be what any map received
    /// so far shows, the motions since the grasp no longer retrace to
    /// where it was, and unless the backend still reports an object in
    /// the gripper (`holding`), nothing is held.
    pub fn disturbed(&mut self, holding: bool) {
        self.since_grasp = None;
        if !holding {
            self.held = None;
        }
        self.fresh_from = self.map_version().map_or(0, |v| v + 1);
    }
}
