//! Continuous exact re-check of a planned motion with the robot crate's
//! independent parry-based checker (the swept check,
//! [`rummage_robot::collision::GripperView::swept_check_motion`], the one
//! the driver's truth audit uses: every instant of each motion, not
//! samples) before anything is returned.
//!
//! Rules, per segment (straight joint motion between consecutive waypoints):
//! - The held object follows the gripper events: the request's held object
//!   from the start, the grasped object after `Attach`, nothing after
//!   `Detach`. The scene record of an object held at the start or attached
//!   during the motion is stale and ignored; a released object is added at
//!   the pose it was released at.
//! - [`SegmentMode::Approach`] ending at the grasp: the grasped object is
//!   exempt for the finger links at the grasp configuration only.
//! - [`SegmentMode::Support`] (lift off and descent onto a support): the
//!   held object's bottom `support_clearance` slab is trimmed (it only
//!   sweeps the object's own space, or the placement volume the planner
//!   checked exactly).
//! - [`SegmentMode::Retreat`]: the fingers may touch the just-released object.
//! - The fingers are at [`PlannedMotion::finger_opening`] throughout.
//! - With a pick environment ([`PlanningScene::pick_environment`]), the
//!   picked object's own-shadow shell is checked as boxes that the fingers
//!   (only) may enter up to the end of the lift after the grasp, and the
//!   held object during that lift (it rises through the column above its
//!   old spot); the other voxels are checked without it.
//! - The workspace boxes, objects and blocked voxels are prepared for the
//!   exact checks once, and again only when a gripper event changes which
//!   objects are held, stale or placed; each segment is swept once against
//!   all of them (the exact check's bounding boxes cull what a segment
//!   cannot reach).

use crate::scene::{PickEnvironment, PlanningScene};
use nalgebra::Isometry3;
use rummage_geom::Shape;
use rummage_msgs::robot::{GripperAction, GripperEvent};
use rummage_msgs::ObjectId;
use rummage_robot::collision::{
    CheckOptions, ExemptScope, Exemption, MotionCheck, PreparedEnvironment,
};
use rummage_robot::environment::{EnvObject, Environment, HeldObject};
use rummage_robot::CollisionModel;

/// How a segment is checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentMode {
    /// Free motion (the held object, if any, with its full shape).
    Transit,
    /// Straight approach towards `object`; `to_grasp` when the segment ends
    /// at the grasp (where the fingers may touch the object).
    Approach {
        /// The object to be grasped.
        object: ObjectId,
        /// The segment ends at the grasp configuration.
        to_grasp: bool,
    },
    /// Lift off or descent onto a support while holding.
    Support,
    /// Moving away from the just-released `object`.
    Retreat {
        /// The released object.
        object: ObjectId,
    },
}

/// A planned joint path with per-segment check modes and gripper events.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlannedMotion {
    /// Waypoints, the start configuration first.
    pub points: Vec<Vec<f64>>,
    /// One mode per segment (`points.len() − 1`).
    pub modes: Vec<SegmentMode>,
    /// Gripper events (waypoint indices into `points`).
    pub events: Vec<GripperEvent>,
    /// Finger opening throughout the motion (m; `None`: the widest).
    pub finger_opening: Option<f64>,
}

impl PlannedMotion {
    /// A motion starting at `q`.
    pub fn start_at(q: &[f64]) -> Self {
        PlannedMotion {
            points: vec![q.to_vec()],
            modes: Vec::new(),
            events: Vec::new(),
            finger_opening: None,
        }
    }

    /// Appends `path` (whose first waypoint must equal the current last one
    /// and is skipped) with one mode for all its segments.
    pub fn extend(&mut self, path: &[Vec<f64>], mode: SegmentMode) {
        for q in path.iter().skip(1) {
            self.points.push(q.clone());
            self.modes.push(mode);
        }
    }

    /// Appends `path` whose last segment gets `last` and the others `mode`.
    pub fn extend_with_last(&mut self, path: &[Vec<f64>], mode: SegmentMode, last: SegmentMode) {
        let n = path.len();
        for (k, q) in path.iter().enumerate().skip(1) {
            self.points.push(q.clone());
            self.modes.push(if k + 1 == n { last } else { mode });
        }
    }

    /// Index of the last waypoint.
    pub fn last_index(&self) -> u32 {
        self.points.len() as u32 - 1
    }
}

/// An object in the gripper (planner side).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeldSpec {
    /// The object.
    pub id: ObjectId,
    /// Its shape.
    pub shape: Shape,
    /// Its pose in the tool frame.
    pub tool_to_object: Isometry3<f64>,
}

impl HeldSpec {
    /// The robot crate's held object, full shape.
    pub fn full(&self) -> HeldObject {
        HeldObject {
            id: self.id.0,
            shape: self.shape,
            tool_from_object: self.tool_to_object,
        }
    }

    /// The held object with its bottom slab (local −z) of `cut` metres
    /// removed (kept at least a quarter of the height).
    pub fn trimmed(&self, cut: f64) -> HeldObject {
        let h = self.shape.height();
        let cut = cut.clamp(0.0, 0.75 * h);
        let shape = match self.shape {
            Shape::Box { size } => Shape::Box {
                size: [size[0], size[1], size[2] - cut],
            },
            Shape::Cylinder { radius, height } => Shape::Cylinder {
                radius,
                height: height - cut,
            },
        };
        HeldObject {
            id: self.id.0,
            shape,
            tool_from_object: self.tool_to_object * Isometry3::translation(0.0, 0.0, cut * 0.5),
        }
    }
}

/// Counters of one verification.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VerifyStats {
    /// Segments checked.
    pub segments: u64,
    /// Segments cleared only by the own-shadow allowance: with the
    /// picked object's shell as an obstacle for every link they would
    /// collide (the one place the motion enters space the map has not
    /// seen free).
    pub own_shadow_segments: u64,
}

/// Checks `motion` continuously and exactly; `Err` names the first collision.
pub fn verify_motion(
    cm: &CollisionModel,
    scene: &PlanningScene,
    held_at_start: Option<HeldSpec>,
    motion: &PlannedMotion,
    support_clearance: f64,
    pick: Option<&PickEnvironment>,
) -> Result<VerifyStats, String> {
    // The fingers may enter the shell until the lift after the grasp ends.
    let mut shell_open = pick.is_some();
    let mut lifting = false;
    let model = cm.model();
    let view = cm.with_opening(motion.finger_opening);
    let mut stats = VerifyStats::default();
    if motion.modes.len() + 1 != motion.points.len() {
        return Err("motion has a mode count that does not match its waypoints".into());
    }
    let mut held = held_at_start;
    let mut stale: Vec<ObjectId> = held.iter().map(|h| h.id).collect();
    let mut placed: Vec<EnvObject> = Vec::new();
    let apply_events = |k: usize,
                        held: &mut Option<HeldSpec>,
                        stale: &mut Vec<ObjectId>,
                        placed: &mut Vec<EnvObject>|
     -> Result<bool, String> {
        let mut any = false;
        for e in motion.events.iter().filter(|e| e.at_point as usize == k) {
            any = true;
            match &e.action {
                GripperAction::Attach {
                    object,
                    tool_to_object,
                } => {
                    let o = scene
                        .object(*object)
                        .ok_or_else(|| format!("attach of unknown object {object}"))?;
                    *held = Some(HeldSpec {
                        id: *object,
                        shape: o.shape,
                        tool_to_object: tool_to_object.to_isometry(),
                    });
                    stale.push(*object);
                    placed.retain(|p| p.id != object.0);
                }
                GripperAction::Detach { object } => {
                    let h = held
                        .take()
                        .filter(|h| h.id == *object)
                        .ok_or_else(|| format!("detach of {object}, which is not held"))?;
                    let tool = model.tool_pose(&motion.points[k]);
                    placed.push(EnvObject {
                        id: object.0,
                        shape: h.shape,
                        pose: tool * h.tool_to_object,
                    });
                }
            }
        }
        Ok(any)
    };
    apply_events(0, &mut held, &mut stale, &mut placed)?;
    // Every object the motion can meet, prepared once per change of the
    // held, stale and placed objects; the exact check's own bounding boxes
    // cull what a segment cannot reach.
    let mut env_cache: Option<PreparedEnvironment> = None;
    let venv = pick.map(|p| &p.voxels).or(scene.voxel_environment());
    // The shell's boxes alone, to count the segments that need them.
    let shell_env = pick.map(|p| {
        let mut e = Environment::new();
        e.objects = p.shell.clone();
        PreparedEnvironment::new(e)
    });
    // Runs of segments in one mode with no gripper event between them are
    // checked as one path (each body's certificate carried from segment
    // to segment; the same answer as checking them one by one).
    let mut s = 0;
    while s < motion.modes.len() {
        let mode = &motion.modes[s];
        let mut e = s + 1;
        while e < motion.modes.len()
            && motion.modes[e] == *mode
            && !motion.events.iter().any(|ev| ev.at_point as usize == e)
        {
            e += 1;
        }
        let robot_held = match (mode, &held) {
            (SegmentMode::Support, Some(h)) => Some(h.trimmed(support_clearance)),
            (_, Some(h)) => Some(h.full()),
            _ => None,
        };
        if lifting && !matches!(mode, SegmentMode::Support) {
            shell_open = false;
        }
        lifting = matches!(mode, SegmentMode::Support) && held.is_some();
        let mut exemptions = match mode {
            SegmentMode::Retreat { object } => vec![Exemption {
                object: object.0,
                scope: ExemptScope::Fingers,
            }],
            _ => Vec::new(),
        };
        if let (true, Some(p)) = (shell_open, pick) {
            // During the lift the held object rises through the column
            // above its old spot (see `PlanningScene::lift_blocked`).
            let scope = if lifting { p.lift_scope() } else { p.scope };
            exemptions.push(Exemption {
                object: p.shell_id,
                scope,
            });
        }
        let opts = CheckOptions {
            held: robot_held.clone(),
            exemptions,
            ..Default::default()
        };
        let env = env_cache
            .get_or_insert_with(|| objects_environment(scene, &stale, &placed, pick, venv));
        let grasp_end = match mode {
            SegmentMode::Approach {
                object,
                to_grasp: true,
            } => Some(*object),
            _ => None,
        };
        let judge = |s: usize,
                     res: MotionCheck,
                     env: &Environment,
                     opts: &CheckOptions|
         -> Result<(), String> {
            let q1 = &motion.points[s + 1];
            match res {
                MotionCheck::Free => Ok(()),
                MotionCheck::Collision { t, report, .. } => {
                    if let (Some(obj), true) = (grasp_end, t >= 1.0 - 1e-12) {
                        let mut o2 = opts.clone();
                        o2.exemptions.push(Exemption {
                            object: obj.0,
                            scope: ExemptScope::Fingers,
                        });
                        let r = view.exact_check_config(env, q1, &o2);
                        if r.is_free() {
                            return Ok(());
                        }
                        return Err(format!(
                            "segment {s} ({mode:?}) at the grasp: {}",
                            r.describe(model).join("; ")
                        ));
                    }
                    Err(format!(
                        "segment {s} ({mode:?}) at t = {t:.3}: {}",
                        report.describe(model).join("; ")
                    ))
                }
            }
        };
        // Continuous: every instant of each motion, as the driver's audit
        // checks it ([`GripperView::swept_check_motion`]).
        // A segment that passed with the shell exempt needs the
        // allowance exactly when it meets the shell without the exemption:
        // checked against the shell's boxes alone.
        let strict = shell_exempt(&opts, pick);
        for k in s..e {
            let (q0, q1) = (&motion.points[k], &motion.points[k + 1]);
            let res = view.swept_check_motion_prepared(env, q0, q1, &opts);
            if res != MotionCheck::Free {
                judge(k, res, env.env(), &opts)?;
                // A contact the grasp's exemption allows ends the run
                // early: the rest is checked from the next segment on.
                e = k + 1;
                break;
            }
            if let (Some(strict), Some(shell)) = (&strict, &shell_env) {
                if view.swept_check_motion_prepared(shell, q0, q1, strict) != MotionCheck::Free {
                    stats.own_shadow_segments += 1;
                }
            }
        }
        stats.segments += (e - s) as u64;
        if apply_events(e, &mut held, &mut stale, &mut placed)? {
            // The scene's objects changed: rebuild for the next segment.
            env_cache = None;
        }
        s = e;
    }
    Ok(stats)
}

/// `opts` without the exemption that lets links into the picked object's
/// own-shadow shell, when it has one (`None`: nothing to take away).
fn shell_exempt(opts: &CheckOptions, pick: Option<&PickEnvironment>) -> Option<CheckOptions> {
    let shell = pick?.shell_id;
    if !opts.exemptions.iter().any(|x| x.object == shell) {
        return None;
    }
    let mut strict = opts.clone();
    strict.exemptions.retain(|x| x.object != shell);
    Some(strict)
}

/// The workspace boxes, the scene's objects but the `stale` ones, the
/// `placed` ones, the pick environment's shell boxes and the blocked
/// voxels of `voxels`, prepared for exact checks.
fn objects_environment(
    scene: &PlanningScene,
    stale: &[ObjectId],
    placed: &[EnvObject],
    pick: Option<&PickEnvironment>,
    voxels: Option<&Environment>,
) -> PreparedEnvironment {
    let mut env = Environment::new();
    env.voxels = voxels.and_then(|v| v.voxels.clone());
    env.boxes = scene.environment().boxes.clone();
    for o in scene.objects() {
        if !stale.contains(&o.id) {
            env.add_object(EnvObject {
                id: o.id.0,
                shape: o.shape,
                pose: o.pose,
            });
        }
    }
    for p in placed {
        env.add_object(p.clone());
    }
    for b in pick.iter().flat_map(|p| &p.shell) {
        env.add_object(b.clone());
    }
    PreparedEnvironment::new(env)
}
