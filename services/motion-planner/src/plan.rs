//! The planner: answers a [`PlanRequest`] against a [`PlanningScene`].
//!
//! Plan kinds:
//! - `GraspCheck`: enumerate grasps, solve IK, report blockers; always
//!   `Planned` with an empty trajectory and the report (no path).
//! - `Pick`: grasps in enumeration order; the first with a collision-free
//!   IK solution at grasp and pre-grasp, a free straight approach and lift
//!   and a transit path wins: start → pre-grasp → grasp (Attach) → lift.
//!   A grasp's arm postures (its first IK solution, then alternatives from
//!   random seeds) each get a quick RRT-Connect attempt first, then the
//!   full budget ([`crate::config::RrtConfig::quick_iterations`]).
//! - `Place`: candidates in order; the first whose placed volume is free,
//!   with IK at place and pre-place, a free descent, a free retreat and a
//!   transit path wins: start → pre-place → place (Detach) → pre-place.
//! - `MoveOutOfView`, `Home`, `Retrieve` (pick, then carry to
//!   [`PlannerConfig::retrieve_position`]).
//!
//! Every trajectory is verified by [`crate::verify::verify_motion`] before
//! it is returned (unless [`PlannerConfig::verify`] is off). Deterministic:
//! the random streams derive from [`PlanRequest::seed`] only (a planning
//! budget that runs out can cut a search short, which is the one source of
//! timing dependence).

use crate::cartesian::{line_steps, straight_line};
use crate::config::PlannerConfig;
use crate::grasps::{enumerate_grasps, tool_frame, Grasp, GraspGeometry};
use crate::rrt::{rrt_connect, RrtStats};
use crate::scene::{Blocker, PickEnvironment, PlanningScene, SceneObject};
use crate::shortcut::shortcut;
use crate::timing::{planning_limits, time_parameterize, TimingConfig};
use crate::verify::{verify_motion, HeldSpec, PlannedMotion, SegmentMode};
use nalgebra::{Isometry3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rummage_geom::{Pose, Shape};
use rummage_msgs::motion::{
    BlockCount, GraspReport, PlanFailure, PlanGoal, PlanOutcome, PlanRequest, PlanSuccess,
};
use rummage_msgs::robot::{GripperAction, GripperEvent, JointTrajectory};
use rummage_msgs::ObjectId;
use rummage_robot::collision::{
    CheckOptions, CollisionReport, ExemptScope, Exemption, GripperView, PreparedEnvironment,
};
use rummage_robot::environment::{EnvObject, Environment, HeldObject};
use rummage_robot::sda10f::{finger_opening_for, finger_opening_for_width};
use rummage_robot::{CollisionConfig, CollisionModel, IkConfig, IkTarget, IkWarmStart, RobotModel};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod reach;
mod trace;

/// Budget used when a request gives 0 ms (the paper's MoveIt budget).
pub const DEFAULT_BUDGET_MS: u32 = 14_000;

/// The default robot's collision model (builds the allowed-pair matrix:
/// about a second; build it once and share it).
pub fn default_collision_model() -> CollisionModel {
    CollisionModel::new(RobotModel::default_sda10f(), CollisionConfig::default())
}

/// Counters and timings of one plan request.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PlanStats {
    /// IK solves (grasp poses, goals and Cartesian waypoints).
    pub ik_calls: u64,
    /// Time in IK (s).
    pub ik_s: f64,
    /// Grasp-pose IK solves (full multi-seed solves).
    pub grasp_ik_calls: u64,
    /// Fast configuration checks.
    pub config_checks: u64,
    /// Fast motion checks.
    pub motion_checks: u64,
    /// Exact checks after a fast check reported a contact near the grasp.
    pub exact_checks: u64,
    /// RRT-Connect extensions.
    pub rrt_iterations: u64,
    /// Grasps evaluated.
    pub grasps_evaluated: u64,
    /// Time in the final exact verification (s).
    pub verify_s: f64,
    /// Segments verified.
    pub verify_segments: u64,
    /// Wall time of the whole request (s).
    pub total_s: f64,
    /// Time preparing the request's environments (the robot's own space
    /// cleared, the pick environment with its shell) (s).
    pub setup_s: f64,
    /// Time evaluating grasps (IK, stand-off, approach) (s).
    pub grasps_s: f64,
    /// Time planning transits (direct tries, hover tries, RRT-Connect,
    /// shortcutting) (s).
    pub transit_s: f64,
    /// Time checking lifts (s).
    pub lift_s: f64,
    /// Time building grasp reports (s).
    pub report_s: f64,
    /// Time computing the arm postures of the objects a put-down keeps
    /// reachable and ordering its candidates by them (s).
    pub reach_s: f64,
}

/// A motion planner for one robot and configuration (cheap to share:
/// the collision model is behind an `Arc`).
#[derive(Clone, Debug)]
pub struct Planner {
    cm: Arc<CollisionModel>,
    cfg: PlannerConfig,
    joint_names: Vec<String>,
    /// Unique per constructed planner (clones share it): part of the key
    /// of scenes derived for a request.
    id: u64,
}

/// Source of [`Planner::id`].
static PLANNER_IDS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Evaluation of one grasp (lazily extended).
#[derive(Clone, Debug, Default)]
struct GraspEval {
    /// Finger opening of the grasp.
    open: Option<f64>,
    q_grasp: Option<Vec<f64>>,
    /// Pre-grasp → grasp joint waypoints.
    approach: Option<Vec<Vec<f64>>>,
    grasp_free: bool,
    pre_free: bool,
    approach_free: bool,
}

impl GraspEval {
    fn with_ik(&self) -> bool {
        self.approach.is_some()
    }
    fn feasible(&self) -> bool {
        self.with_ik() && self.grasp_free && self.pre_free && self.approach_free
    }
}

impl Planner {
    /// A planner for the default SDA10F (builds its collision model).
    pub fn new(cfg: PlannerConfig) -> Self {
        Self::with_collision_model(Arc::new(default_collision_model()), cfg)
    }

    /// A planner sharing an existing collision model.
    pub fn with_collision_model(cm: Arc<CollisionModel>, cfg: PlannerConfig) -> Self {
        let joint_names = cm
            .model()
            .active_joint_names()
            .into_iter()
            .map(String::from)
            .collect();
        Planner {
            cm,
            cfg,
            joint_names,
            id: PLANNER_IDS.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// The collision model.
    pub fn collision_model(&self) -> &Arc<CollisionModel> {
        &self.cm
    }

    /// The configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// Plans `req` against `scene` (versions are not checked: see
    /// [`PlanningScene::check_versions`]).
    pub fn plan(&self, scene: &PlanningScene, req: &PlanRequest) -> PlanOutcome {
        self.plan_with_stats(scene, req).0
    }

    /// Plans and returns the request's counters.
    pub fn plan_with_stats(
        &self,
        scene: &PlanningScene,
        req: &PlanRequest,
    ) -> (PlanOutcome, PlanStats) {
        let t0 = Instant::now();
        let budget = if req.budget_ms == 0 {
            DEFAULT_BUDGET_MS
        } else {
            req.budget_ms
        };
        // The key names everything `without_robot_space` reads besides
        // the scene: this planner's model and configuration (its id).
        let key = format!("{:?}|{:?}|{}", req.start, req.held, self.id);
        let cleared = scene.derived(key, || self.without_robot_space(scene, req));
        let scene = cleared.as_deref().unwrap_or(scene);
        // A plan that picks an object may let the fingers into its
        // own-shadow shell (see the scene's module docs).
        let picked = match req.goal {
            PlanGoal::Pick { object } | PlanGoal::GraspCheck { object } => Some(object),
            PlanGoal::Retrieve { object } if req.held.is_none() => Some(object),
            _ => None,
        };
        let pick_env = picked
            .filter(|_| !req.strict_unseen)
            .and_then(|o| scene.pick_environment(o));
        let setup_s = t0.elapsed().as_secs_f64();
        let prepared = pick_env
            .as_ref()
            .map_or_else(|| scene.prepared_environment(), |p| &p.full);
        let mut ctx = Ctx {
            p: self,
            scene,
            env: prepared.env(),
            prepared,
            shell: pick_env.as_ref().map(|p| (p.shell_id, p.scope)),
            pick_env: pick_env.as_deref(),
            req,
            rng: ChaCha8Rng::seed_from_u64(req.seed ^ 0x6D6F_7469_6F6E),
            stats: PlanStats {
                setup_s,
                ..PlanStats::default()
            },
            deadline: t0 + Duration::from_millis(budget as u64),
            ik: IkConfig {
                max_attempts: self.cfg.ik_attempts.max(1),
                max_iterations: self.cfg.ik_iterations.max(1),
                arm_angle_samples: self.cfg.ik_arm_angle_samples,
                arm_angle_after: self.cfg.ik_arm_angle_after,
                ..IkConfig::default()
            },
            geo: GraspGeometry::from_config(&self.cfg),
            open: None,
            warm: IkWarmStart::default(),
            rrt_quick: false,
            rrt_cut_short: false,
        };
        let out = match ctx.validate() {
            Err(f) => Err(f),
            Ok(held) => ctx.run(held),
        };
        ctx.stats.total_s = t0.elapsed().as_secs_f64();
        let outcome = match out {
            Ok(s) => PlanOutcome::Planned(s),
            Err(f) => PlanOutcome::Failed(f),
        };
        (outcome, ctx.stats)
    }
}

impl Planner {
    /// The scene without the blocked voxels the robot (and the held
    /// object) occupies at the request's start, grown by
    /// [`PlannerConfig::robot_space_margin`], when there are any; see
    /// [`PlanningScene::without_space_of`].
    fn without_robot_space(
        &self,
        scene: &PlanningScene,
        req: &PlanRequest,
    ) -> Option<PlanningScene> {
        let m = self.cm.model();
        let vox = scene.voxel_environment()?;
        if req.start.len() != m.dof() || req.start.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let held = req.held.as_ref().and_then(|h| held_spec(scene, h).ok());
        let view = self.cm.with_opening(
            held.as_ref()
                .map(|h| finger_opening_for(&h.shape, &h.tool_to_object)),
        );
        let opts = CheckOptions {
            held: held.as_ref().map(|h| h.full()),
            ..Default::default()
        };
        // The conservative fast check first: free there means free exactly.
        if view.check_config(vox, &req.start, &opts).is_free()
            || view.exact_check_config(vox, &req.start, &opts).is_free()
        {
            return None;
        }
        let mut shapes = view.world_shapes(&req.start);
        if let Some(h) = &held {
            let (s, local) = h.shape.to_parry();
            shapes.push((s, m.tool_pose(&req.start) * h.tool_to_object * local));
        }
        let (out, n) = scene.without_space_of(&shapes, self.cfg.robot_space_margin)?;
        tracing::debug!(
            voxels = n,
            "blocked voxels inside the robot at the start cleared"
        );
        Some(out)
    }
}

/// The held object of a request: its shape from the scene (or, when
/// perception no longer reports it, the request's own) and its grasp.
fn held_spec(
    scene: &PlanningScene,
    h: &rummage_msgs::motion::HeldObject,
) -> Result<HeldSpec, PlanFailure> {
    if !h.tool_to_object.is_valid() {
        return Err(bad("held.tool_to_object is not a valid pose"));
    }
    let shape = match (scene.object(h.object), h.shape) {
        (Some(o), _) => o.shape,
        (None, Some(s)) if s.validate().is_ok() => s,
        _ => return Err(PlanFailure::UnknownObject { object: h.object }),
    };
    Ok(HeldSpec {
        id: h.object,
        shape,
        tool_to_object: h.tool_to_object.to_isometry(),
    })
}

struct Ctx<'a> {
    p: &'a Planner,
    scene: &'a PlanningScene,
    /// The collision environment of this plan (the scene's, or its pick
    /// environment with the picked object's own-shadow shell).
    env: &'a Environment,
    /// `env` prepared for exact checks.
    prepared: &'a PreparedEnvironment,
    /// Environment id of the picked object's shell, when there is one, and
    /// the links that may enter it.
    shell: Option<(u32, ExemptScope)>,
    /// The pick environments (for the final check).
    pick_env: Option<&'a PickEnvironment>,
    req: &'a PlanRequest,
    rng: ChaCha8Rng,
    stats: PlanStats,
    deadline: Instant,
    ik: IkConfig,
    /// Where the last IK solve converged, for the next solve seeded there.
    warm: IkWarmStart,
    geo: GraspGeometry,
    /// Finger opening of the current plan (`None`: the widest).
    open: Option<f64>,
    /// Transits run RRT-Connect once with the quick budget
    /// ([`crate::config::RrtConfig::quick_iterations`]) instead of the full one.
    rrt_quick: bool,
    /// The last transit's RRT-Connect ran out of the quick budget.
    rrt_cut_short: bool,
}

fn bad(reason: impl Into<String>) -> PlanFailure {
    PlanFailure::BadRequest {
        reason: reason.into(),
    }
}

fn no_path(detail: impl Into<String>) -> PlanFailure {
    PlanFailure::NoPath {
        detail: detail.into(),
    }
}

/// The fast motion check's own joint step (the robot crate's default).
const MODEL_JOINT_STEP: f64 = 0.02;

/// Largest joint change (rad) of a motion short enough that checking its
/// far end first does not pay.
const LONG_MOTION: f64 = 0.1;

/// `path` with each motion split so that no joint moves more than
/// `max_step` between waypoints when that is finer than the model's step
/// (a request's resolution; [`motion_free`] splits a motion so too).
fn refined(path: &[Vec<f64>], max_step: f64) -> std::borrow::Cow<'_, [Vec<f64>]> {
    if max_step >= MODEL_JOINT_STEP {
        return std::borrow::Cow::Borrowed(path);
    }
    let mut out = Vec::with_capacity(path.len());
    for w in path.windows(2) {
        let dmax = w[0]
            .iter()
            .zip(&w[1])
            .map(|(x, y)| (y - x).abs())
            .fold(0.0, f64::max);
        let n = ((dmax / max_step).ceil() as usize).max(1);
        for k in 0..n {
            let t = k as f64 / n as f64;
            out.push(
                w[0].iter()
                    .zip(&w[1])
                    .map(|(a, b)| a + (b - a) * t)
                    .collect(),
            );
        }
    }
    out.extend(path.last().cloned());
    std::borrow::Cow::Owned(out)
}

/// Fast conservative motion check, split so that no joint moves more than
/// `max_step` between checked pieces when that is finer than the model's
/// (the pieces are checked as one path, see [`refined`]).
fn motion_free(
    cm: GripperView<'_>,
    env: &Environment,
    a: &[f64],
    b: &[f64],
    o: &CheckOptions,
    max_step: f64,
    stats: &mut PlanStats,
) -> bool {
    let dmax = a
        .iter()
        .zip(b)
        .map(|(x, y)| (y - x).abs())
        .fold(0.0, f64::max);
    // The far end and the middle of a long motion first: a configuration
    // check settles most blocked ones (RRT extensions into obstacles,
    // shortcuts across one) in one step, where the motion check would
    // advance up to the contact. Both belong to the motion, so the answer
    // is the same.
    if dmax > LONG_MOTION {
        stats.config_checks += 2;
        let mid: Vec<f64> = a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect();
        if !cm.check_config(env, b, o).is_free() || !cm.check_config(env, &mid, o).is_free() {
            return false;
        }
    }
    if max_step >= MODEL_JOINT_STEP {
        stats.motion_checks += 1;
        return cm.motion_free(env, a, b, o);
    }
    let ends = [a.to_vec(), b.to_vec()];
    let path = refined(&ends, max_step);
    let blocked = cm.path_blocked_at(env, &path, o);
    stats.motion_checks += blocked.map_or(path.len() - 1, |i| i + 1) as u64;
    blocked.is_none()
}

impl<'a> Ctx<'a> {
    fn cm(&self) -> &'a CollisionModel {
        &self.p.cm
    }

    /// The collision model with the fingers at the current opening.
    fn view(&self) -> GripperView<'a> {
        self.p.cm.with_opening(self.open)
    }

    /// Sets the finger opening for holding `h`.
    fn open_for(&mut self, h: &HeldSpec) {
        self.open = Some(finger_opening_for(&h.shape, &h.tool_to_object));
    }

    fn model(&self) -> &'a RobotModel {
        self.p.cm.model()
    }

    /// Checks the request; returns the held object.
    fn validate(&self) -> Result<Option<HeldSpec>, PlanFailure> {
        let m = self.model();
        let r = &self.req;
        if r.start.len() != m.dof() {
            return Err(bad(format!(
                "start has {} joint values, the robot has {}",
                r.start.len(),
                m.dof()
            )));
        }
        if r.start.iter().any(|v| !v.is_finite()) {
            return Err(bad("start has a non-finite joint value"));
        }
        if !m.within_limits(&r.start, 1e-6) {
            return Err(bad(format!(
                "start {:?} is outside the joint limits",
                r.start
            )));
        }
        let res = &r.resolution;
        if !(res.max_joint_step_rad.is_finite() && res.max_joint_step_rad > 0.0) {
            return Err(bad(
                "resolution.max_joint_step_rad must be finite and positive",
            ));
        }
        if res.top_grasp_steps > 720 || res.side_grasp_steps > 720 || res.grasp_heights > 64 {
            return Err(bad(
                "resolution too fine (at most 720 yaw or direction steps, 64 heights)",
            ));
        }
        let Some(h) = &r.held else {
            return Ok(None);
        };
        held_spec(self.scene, h).map(Some)
    }

    fn run(&mut self, held: Option<HeldSpec>) -> Result<PlanSuccess, PlanFailure> {
        let goal = self.req.goal.clone();
        let require_held = |object: ObjectId| -> Result<HeldSpec, PlanFailure> {
            match held {
                Some(h) if h.id == object => Ok(h),
                Some(h) => Err(bad(format!("{object} is not held (holding {})", h.id))),
                None => Err(bad(format!("{object} is not held (the gripper is empty)"))),
            }
        };
        match goal {
            PlanGoal::GraspCheck { object } => {
                let obj = self.object(object)?;
                let grasps = self.grasps(&obj);
                let mut evals = Vec::new();
                let report = self.report(&obj, &grasps, &mut evals);
                Ok(PlanSuccess {
                    trajectory: JointTrajectory {
                        joint_names: self.p.joint_names.clone(),
                        ..Default::default()
                    },
                    grasp: None,
                    placement_index: None,
                    grasp_report: Some(report),
                })
            }
            PlanGoal::Pick { object } => {
                if let Some(h) = held {
                    return Err(bad(format!("cannot pick {object} while holding {}", h.id)));
                }
                let (motion, t2o, report) = self.pick(object)?;
                self.finish(held, motion, Some(t2o), None, report)
            }
            PlanGoal::Place {
                object,
                candidates,
                keep_reachable,
            } => {
                let h = require_held(object)?;
                self.open_for(&h);
                if candidates.is_empty() {
                    return Err(bad("place without candidates"));
                }
                let (motion, idx) = self.place(&h, &candidates, &keep_reachable)?;
                self.finish(Some(h), motion, None, Some(idx), None)
            }
            PlanGoal::MoveOutOfView { object } => {
                let h = require_held(object)?;
                self.open_for(&h);
                let pos = self.p.cfg.out_of_view_position;
                let motion = self.carry(&self.req.start.clone(), &h, pos)?;
                self.finish(Some(h), motion, None, None, None)
            }
            PlanGoal::Home => {
                if let Some(h) = &held {
                    self.open_for(h);
                }
                let start = self.req.start.clone();
                let home = self.model().home().to_vec();
                let opts = CheckOptions {
                    held: held.map(|h| h.full()),
                    ..Default::default()
                };
                let path = self.transit(&start, &home, &opts)?;
                let mut motion = PlannedMotion::start_at(&start);
                motion.extend(&path, SegmentMode::Transit);
                self.finish(held, motion, None, None, None)
            }
            PlanGoal::Retrieve { object } => {
                let pos = self.p.cfg.retrieve_position;
                match held {
                    Some(h) if h.id == object => {
                        self.open_for(&h);
                        let motion = self.carry(&self.req.start.clone(), &h, pos)?;
                        self.finish(Some(h), motion, None, None, None)
                    }
                    Some(h) => Err(bad(format!(
                        "cannot retrieve {object} while holding {}",
                        h.id
                    ))),
                    None => {
                        let (mut motion, t2o, report) = self.pick(object)?;
                        let obj = self.object(object)?;
                        let h = HeldSpec {
                            id: object,
                            shape: obj.shape,
                            tool_to_object: t2o,
                        };
                        let lift = motion.points.last().cloned().unwrap_or_default();
                        let carry = self.carry(&lift, &h, pos)?;
                        motion.extend(&carry.points, SegmentMode::Transit);
                        self.finish(None, motion, Some(t2o), None, report)
                    }
                }
            }
        }
    }

    fn object(&self, id: ObjectId) -> Result<SceneObject, PlanFailure> {
        self.scene
            .object(id)
            .cloned()
            .ok_or(PlanFailure::UnknownObject { object: id })
    }

    fn grasps(&self, obj: &SceneObject) -> Vec<Grasp> {
        enumerate_grasps(&obj.shape, &obj.pose, &self.req.resolution, &self.geo)
    }

    fn solve(&mut self, target: IkTarget, seed: &[f64]) -> Option<Vec<f64>> {
        let t = Instant::now();
        self.stats.ik_calls += 1;
        self.stats.grasp_ik_calls += 1;
        let r = self
            .model()
            .solve_ik_warm(&target, Some(seed), &self.ik, &mut self.warm)
            .ok();
        self.stats.ik_s += t.elapsed().as_secs_f64();
        r.map(|s| s.q)
    }

    /// The arm posture that puts the held object `h` down with the tool
    /// at `tool`: the IK solution nearest `seed` whose arm is free of
    /// itself and of the held object and, the held object's own record
    /// aside, of the scene; when the nearest is not, the closed form's
    /// other solutions (other arm angles and branches, up to
    /// `place_ik_alternatives`), nearest first. Most refused place
    /// postures fold the elbow into the upper arm, and another arm angle
    /// reaches the same tool pose without doing so.
    fn place_ik(&mut self, h: &HeldSpec, tool: &Isometry3<f64>, seed: &[f64]) -> Option<Vec<f64>> {
        let t = Instant::now();
        self.stats.ik_calls += 1;
        let view = self.view();
        let env = self.env;
        let empty = Environment::new();
        let links = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let robot = CheckOptions {
            exemptions: vec![Exemption {
                object: h.id.0,
                scope: ExemptScope::All,
            }],
            ..Default::default()
        };
        let mut checks = 0;
        let mut accept = |q: &[f64]| {
            checks += 2;
            view.check_config(&empty, q, &links).is_free()
                && view.check_config(env, q, &robot).is_free()
        };
        let r = self
            .model()
            .solve_ik_accepting(
                &IkTarget::pose(*tool),
                seed,
                &self.ik,
                &mut self.warm,
                self.p.cfg.place_ik_alternatives as usize,
                &mut accept,
            )
            .ok();
        self.stats.config_checks += checks;
        self.stats.ik_s += t.elapsed().as_secs_f64();
        r.map(|s| s.q)
    }

    fn line(&mut self, q: &[f64], to: &Isometry3<f64>) -> Option<Vec<Vec<f64>>> {
        let t = Instant::now();
        let c = &self.p.cfg;
        let r = straight_line(
            self.model(),
            q,
            to,
            c.cartesian_step,
            c.cartesian_max_joint_jump,
            &self.ik,
            &mut self.warm,
            &mut self.stats.ik_calls,
        );
        self.stats.ik_s += t.elapsed().as_secs_f64();
        r
    }

    /// The arm posture at `standoff` from one IK solve seeded at the grasp
    /// posture `qg`: `None` when it fails, or when a joint moves further
    /// than the straight line from `qg` to `standoff` ([`Ctx::line`]) could
    /// move it (its steps times the largest jump it allows per step).
    fn standoff_posture(&mut self, qg: &[f64], standoff: &Isometry3<f64>) -> Option<Vec<f64>> {
        let t = Instant::now();
        let c = &self.p.cfg;
        let from = self.model().tool_pose(qg);
        let reach =
            line_steps(&from, standoff, c.cartesian_step) as f64 * c.cartesian_max_joint_jump;
        let ik = IkConfig {
            max_attempts: 1,
            ..self.ik.clone()
        };
        self.stats.ik_calls += 1;
        let r = self
            .model()
            .solve_ik_warm(&IkTarget::pose(*standoff), Some(qg), &ik, &mut self.warm)
            .ok()
            .map(|s| s.q)
            .filter(|q| q.iter().zip(qg).all(|(a, b)| (a - b).abs() <= reach));
        self.stats.ik_s += t.elapsed().as_secs_f64();
        r
    }

    /// The exact check of configuration `q` in `env` (the plan's own
    /// environment through its prepared data).
    fn exact_config(&self, env: &Environment, q: &[f64], o: &CheckOptions) -> CollisionReport {
        if std::ptr::eq(env, self.env) {
            self.view().exact_check_config_prepared(self.prepared, q, o)
        } else {
            self.view().exact_check_config(env, q, o)
        }
    }

    /// The exact check of the motion `a → b` in `env` (as [`Ctx::exact_config`]).
    fn exact_motion(&self, env: &Environment, a: &[f64], b: &[f64], o: &CheckOptions) -> bool {
        if std::ptr::eq(env, self.env) {
            self.view()
                .exact_check_motion_prepared(self.prepared, a, b, o)
                .is_free()
        } else {
            self.view().exact_check_motion(env, a, b, o).is_free()
        }
    }

    fn config_free(&mut self, env: &Environment, q: &[f64], o: &CheckOptions) -> bool {
        self.stats.config_checks += 1;
        self.view().check_config(env, q, o).is_free()
    }

    fn motion_free(&mut self, env: &Environment, a: &[f64], b: &[f64], o: &CheckOptions) -> bool {
        motion_free(
            self.view(),
            env,
            a,
            b,
            o,
            self.req.resolution.max_joint_step_rad,
            &mut self.stats,
        )
    }

    /// The fast check, and the exact one when the fast check reports a
    /// contact: for the few configurations next to the grasped object (the
    /// sphere cover reaches up to about a centimetre past the fingers, which
    /// there turns most grasps into false positives).
    fn config_free_near(&mut self, env: &Environment, q: &[f64], o: &CheckOptions) -> bool {
        if self.config_free(env, q, o) {
            return true;
        }
        self.stats.exact_checks += 1;
        self.exact_config(env, q, o).is_free()
    }

    /// [`Ctx::config_free_near`] for a short motion.
    fn motion_free_near(
        &mut self,
        env: &Environment,
        a: &[f64],
        b: &[f64],
        o: &CheckOptions,
    ) -> bool {
        if self.motion_free(env, a, b, o) {
            return true;
        }
        self.stats.exact_checks += 1;
        self.exact_motion(env, a, b, o)
    }

    /// [`Ctx::motion_free_near`] along a finely sampled path (a straight
    /// tool line): the fast check of the whole path carries each body's
    /// certificate from one waypoint to the next; from the first motion it
    /// cannot prove free on, the rest is checked exactly (as one path too).
    fn path_free_near(&mut self, env: &Environment, path: &[Vec<f64>], o: &CheckOptions) -> bool {
        let path = refined(path, self.req.resolution.max_joint_step_rad);
        let Some(i) = self.fast_path_blocked(env, &path, o) else {
            return true;
        };
        // The rest, from the motion the fast check could not prove free,
        // exactly (the fast check's free answers imply the exact one's).
        self.stats.exact_checks += 1;
        let rest = &path[i..];
        if std::ptr::eq(env, self.env) {
            self.view()
                .exact_check_path_prepared(self.prepared, rest, o)
        } else {
            self.view().exact_check_path(env, rest, o)
        }
        .is_none()
    }

    /// The fast check along a finely sampled path (as
    /// [`Ctx::path_free_near`], without the exact checks).
    fn line_free(&mut self, env: &Environment, path: &[Vec<f64>], o: &CheckOptions) -> bool {
        let path = refined(path, self.req.resolution.max_joint_step_rad);
        self.fast_path_blocked(env, &path, o).is_none()
    }

    /// The first motion of `path` the fast path check does not prove free.
    fn fast_path_blocked(
        &mut self,
        env: &Environment,
        path: &[Vec<f64>],
        o: &CheckOptions,
    ) -> Option<usize> {
        let r = self.view().path_blocked_at(env, path, o);
        self.stats.motion_checks += r.map_or(path.len().saturating_sub(1), |i| i + 1) as u64;
        r
    }

    fn path_free(&mut self, env: &Environment, path: &[Vec<f64>], o: &CheckOptions) -> bool {
        path.windows(2)
            .all(|w| self.motion_free(env, &w[0], &w[1], o))
    }

    fn fingers(object: ObjectId) -> Vec<Exemption> {
        vec![Exemption {
            object: object.0,
            scope: ExemptScope::Fingers,
        }]
    }

    /// `o` with the fingers let into the picked object's own-shadow shell.
    fn pick_opts(&self, mut o: CheckOptions) -> CheckOptions {
        if let Some((id, scope)) = self.shell {
            o.exemptions.push(Exemption { object: id, scope });
        }
        o
    }

    /// IK and quick checks of one grasp.
    fn eval_grasp(&mut self, obj: &SceneObject, g: &Grasp) -> GraspEval {
        let start = self.req.start.clone();
        let first = self.eval_grasp_from(obj, g, &start);
        if first.feasible() || !first.with_ik() {
            return first;
        }
        // Another arm posture cannot free a blocked gripper: its retries
        // would all fail. Their seeds are still drawn, so that the rest of
        // the request (RRT-Connect) sees the random stream it would have.
        let futile = self.gripper_blocked(obj, &first);
        // The first posture collides (an elbow in the table or the
        // torso): other IK branches, from seeds of the request's stream.
        for _ in 0..self.p.cfg.ik_retries {
            if Instant::now() >= self.deadline {
                break;
            }
            let seed = self.random_config();
            if futile {
                continue;
            }
            let alt = self.eval_grasp_from(obj, g, &seed);
            if alt.feasible() {
                return alt;
            }
        }
        first
    }

    /// True when the grasp evaluated as `ev` failed at its grasp or
    /// stand-off configuration because the gripper itself meets the scene
    /// there: another arm posture puts the gripper at the same pose, so it
    /// cannot help.
    fn gripper_blocked(&mut self, obj: &SceneObject, ev: &GraspEval) -> bool {
        let (at, opts) = match (&ev.q_grasp, &ev.approach) {
            (Some(qg), _) if !ev.grasp_free => (
                qg,
                self.pick_opts(CheckOptions {
                    exemptions: Self::fingers(obj.id),
                    ..Default::default()
                }),
            ),
            (_, Some(app)) if !ev.pre_free => (&app[0], self.pick_opts(CheckOptions::default())),
            _ => return false,
        };
        self.stats.exact_checks += 1;
        self.view()
            .exact_gripper_meets_prepared(self.prepared, at, &opts)
    }

    /// A configuration drawn uniformly within the joint limits.
    fn random_config(&mut self) -> Vec<f64> {
        let m = self.model();
        (0..m.dof())
            .map(|i| {
                let (lo, hi) = (m.lower_limits()[i], m.upper_limits()[i]);
                lo + (hi - lo) * self.rng.random::<f64>()
            })
            .collect()
    }

    /// Another arm posture for the feasible grasp `g` (first evaluated as
    /// `first`): IK from random seeds, up to `ik_alternatives` tries counted
    /// in `tries`, kept when feasible and different from the first solution.
    fn alternative(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        first: &GraspEval,
        tries: &mut u32,
    ) -> Option<GraspEval> {
        while *tries < self.p.cfg.ik_alternatives && Instant::now() < self.deadline {
            *tries += 1;
            let seed = self.random_config();
            let alt = self.eval_grasp_from(obj, g, &seed);
            let differs = match (&alt.q_grasp, &first.q_grasp) {
                (Some(a), Some(b)) => a.iter().zip(b).any(|(x, y)| (x - y).abs() > 0.3),
                _ => false,
            };
            if alt.feasible() && differs {
                return Some(alt);
            }
        }
        None
    }

    /// [`Ctx::eval_grasp`] with the grasp's IK seeded from `seed`.
    fn eval_grasp_from(&mut self, obj: &SceneObject, g: &Grasp, seed: &[f64]) -> GraspEval {
        let t = Instant::now();
        let ev = self.eval_grasp_from_untimed(obj, g, seed);
        self.stats.grasps_s += t.elapsed().as_secs_f64();
        ev
    }

    fn eval_grasp_from_untimed(&mut self, obj: &SceneObject, g: &Grasp, seed: &[f64]) -> GraspEval {
        self.stats.grasps_evaluated += 1;
        self.open = Some(finger_opening_for_width(g.width));
        let mut ev = GraspEval {
            open: self.open,
            ..Default::default()
        };
        let a = g.grasp.rotation * Vector3::z();
        let Some(qg) = self.solve(IkTarget::pose(g.grasp), seed) else {
            tracing::trace!(
                "grasp {} of {} ({:?}, approach {:.2?}, at {:.3?}): no IK",
                g.index,
                obj.id,
                g.kind,
                a.as_slice(),
                g.grasp.translation.vector.as_slice()
            );
            return ev;
        };
        let standoff = Isometry3::from_parts(
            Translation3::from(
                g.pre_grasp.translation.vector - a * self.p.cfg.approach_standoff.max(0.0),
            ),
            g.grasp.rotation,
        );
        let env = self.env;
        let grasp_opts = self.pick_opts(CheckOptions {
            exemptions: Self::fingers(obj.id),
            ..Default::default()
        });
        ev.grasp_free = self.config_free_near(env, &qg, &grasp_opts);
        if !ev.grasp_free {
            // Blocked at the grasp itself: no approach can make it
            // feasible, and what blocks it is read at the grasp and at the
            // stand-off (see `report_inner`), so the stand-off posture of
            // one solve seeded at the grasp stands in for the end of the
            // straight line (one IK solve instead of one per centimetre).
            // The line's own end when that solve fails or jumps further
            // than the line could.
            if let Some(q) = self.standoff_posture(&qg, &standoff) {
                ev.approach = Some(vec![q, qg.clone()]);
                ev.q_grasp = Some(qg);
                return ev;
            }
        }
        let Some(mut back) = self.line(&qg, &standoff) else {
            ev.q_grasp = Some(qg);
            return ev;
        };
        back.reverse();
        let free = self.pick_opts(CheckOptions::default());
        ev.pre_free = ev.grasp_free && self.config_free_near(env, &back[0], &free);
        if ev.pre_free {
            let n = back.len();
            // The last motion (into the grasp) with the fingers let in.
            ev.approach_free = n < 2
                || (self.path_free_near(env, &back[..n - 1], &free)
                    && self.motion_free_near(env, &back[n - 2], &back[n - 1], &grasp_opts));
        }
        ev.q_grasp = Some(qg);
        ev.approach = Some(back);
        ev
    }

    /// What blocks the lift (robot, swept held volume, held object against
    /// the arm and against the scene): `None` when it is free, else the
    /// blockers found (see [`movable_blockers`] for which of them count).
    fn lift_blockers(
        &mut self,
        obj: &SceneObject,
        held: &HeldSpec,
        lift: &[Vec<f64>],
        height: f64,
    ) -> Option<Vec<Blocker>> {
        let env = self.env;
        let cfg = &self.p.cfg;
        if !is_upright(&obj.pose) {
            let o = CheckOptions {
                held: Some(held.trimmed(cfg.support_clearance)),
                ..Default::default()
            };
            if self.line_free(env, lift, &o) {
                return None;
            }
            return Some(self.path_blockers(env, lift, &o));
        }
        let (shape, pose) = extruded(&obj.shape, &obj.pose, height);
        if let Some((blocker, why)) =
            self.scene
                .lift_blocked(&shape, &pose, cfg.support_clearance, obj.id)
        {
            tracing::trace!("lift of {}: swept volume meets {why}", obj.id);
            return Some(vec![blocker]);
        }
        let robot = self.pick_opts(CheckOptions {
            exemptions: vec![Exemption {
                object: obj.id.0,
                scope: ExemptScope::Gripper,
            }],
            ..Default::default()
        });
        let links = CheckOptions {
            held: Some(held.full()),
            ..Default::default()
        };
        if !self.config_free(&Environment::new(), &lift[0], &links) {
            tracing::trace!("lift of {}: the held object meets the arm", obj.id);
            return Some(vec![Blocker::Static]);
        }
        if !self.path_free_near(env, lift, &robot) {
            if tracing::enabled!(tracing::Level::TRACE) {
                let o = CheckOptions {
                    all_contacts: true,
                    ..robot.clone()
                };
                for q in lift {
                    let r = self.view().exact_check_config(env, q, &o);
                    if !r.is_free() {
                        tracing::trace!(
                            "lift of {}: {}",
                            obj.id,
                            r.describe(self.model()).join("; ")
                        );
                        break;
                    }
                }
            }
            return Some(self.path_blockers(env, lift, &robot));
        }
        // The held object itself (its bottom trimmed, its own shell open),
        // as the final exact check sees it.
        if let Some(p) = self.pick_env {
            let o = CheckOptions {
                held: Some(held.trimmed(cfg.support_clearance)),
                exemptions: vec![
                    Exemption {
                        object: obj.id.0,
                        scope: ExemptScope::All,
                    },
                    Exemption {
                        object: p.shell_id,
                        scope: p.lift_scope(),
                    },
                ],
                ..Default::default()
            };
            if !self.path_free_near(env, lift, &o) {
                tracing::trace!("lift of {}: the held object meets the scene", obj.id);
                return Some(self.path_blockers(env, lift, &o));
            }
        }
        None
    }

    /// What the exact checker finds along the waypoints of `path`, each
    /// contact attributed (duplicates dropped, order of discovery).
    fn path_blockers(
        &mut self,
        env: &Environment,
        path: &[Vec<f64>],
        o: &CheckOptions,
    ) -> Vec<Blocker> {
        let o = CheckOptions {
            all_contacts: true,
            one_voxel_per_group: true,
            ..o.clone()
        };
        let mut out = Vec::new();
        for q in path {
            self.stats.exact_checks += 1;
            for c in self.exact_config(env, q, &o).contacts {
                let b = self.scene.attribute(&c);
                if !out.contains(&b) {
                    out.push(b);
                }
            }
        }
        out
    }

    /// The straight lift from the grasp configuration `qg` of `obj` (held
    /// as `held`): the usual height, or higher by the hover height when the
    /// held object's cover does not clear the neighbours there. `Err` holds
    /// what blocks both (see [`Ctx::lift_blockers`]).
    fn lift_from(
        &mut self,
        obj: &SceneObject,
        held: &HeldSpec,
        qg: &[f64],
    ) -> Result<Vec<Vec<f64>>, Vec<Blocker>> {
        let t = Instant::now();
        let r = self.lift_from_untimed(obj, held, qg);
        self.stats.lift_s += t.elapsed().as_secs_f64();
        r
    }

    fn lift_from_untimed(
        &mut self,
        obj: &SceneObject,
        held: &HeldSpec,
        qg: &[f64],
    ) -> Result<Vec<Vec<f64>>, Vec<Blocker>> {
        let env = self.env;
        let tool = self.model().tool_pose(qg);
        let full = CheckOptions {
            held: Some(held.full()),
            ..Default::default()
        };
        let mut blockers = Vec::new();
        for extra in [0.0, self.p.cfg.hover_height] {
            // High enough that the object leaves its old place (and the
            // unseen space around it in this map) entirely.
            let height = self.p.cfg.lift_height.max(obj.shape.height() + 0.04) + extra;
            let lift_pose = Isometry3::from_parts(
                Translation3::from(tool.translation.vector + Vector3::z() * height),
                tool.rotation,
            );
            let Some(lift) = self.line(qg, &lift_pose) else {
                tracing::trace!("lift of {}: no straight lift line", obj.id);
                continue;
            };
            let top = &lift[lift.len() - 1];
            let found = match self.lift_blockers(obj, held, &lift, height) {
                None if self.config_free_near(env, top, &full) => return Ok(lift),
                None => {
                    tracing::trace!(
                        "lift of {}: lifted configuration: {}",
                        obj.id,
                        self.view()
                            .check_config(env, top, &full)
                            .describe(self.model())
                            .join("; ")
                    );
                    self.path_blockers(env, std::slice::from_ref(top), &full)
                }
                Some(b) => b,
            };
            for b in found {
                if !blockers.contains(&b) {
                    blockers.push(b);
                }
            }
        }
        Err(blockers)
    }

    /// The place descent (robot, swept held volume, held object against the arm).
    fn descent_free(
        &mut self,
        h: &HeldSpec,
        obj_pose: &Isometry3<f64>,
        descent: &[Vec<f64>],
        height: f64,
    ) -> bool {
        let env = self.env;
        let cfg = &self.p.cfg;
        if !is_upright(obj_pose) {
            let o = CheckOptions {
                held: Some(h.trimmed(cfg.support_clearance)),
                ..Default::default()
            };
            return self
                .scene
                .volume_blocked(&h.shape, obj_pose, cfg.place_clearance, h.id)
                .is_none()
                && self.line_free(env, descent, &o);
        }
        let (shape, pose) = extruded(&h.shape, obj_pose, height);
        if let Some(why) = self
            .scene
            .volume_blocked(&shape, &pose, cfg.place_clearance, h.id)
        {
            tracing::trace!("descent of {}: swept volume meets {why}", h.id);
            return false;
        }
        // The held object's scene record is stale: ignore it for the arm.
        let robot = CheckOptions {
            exemptions: vec![Exemption {
                object: h.id.0,
                scope: ExemptScope::All,
            }],
            ..Default::default()
        };
        let links = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let last = descent.len() - 1;
        if !self.config_free(&Environment::new(), &descent[last], &links) {
            tracing::trace!("descent of {}: the held object meets the arm", h.id);
            return false;
        }
        if !self.line_free(env, descent, &robot) {
            if tracing::enabled!(tracing::Level::TRACE) {
                let o = CheckOptions {
                    all_contacts: true,
                    ..robot.clone()
                };
                let fine = refined(descent, self.req.resolution.max_joint_step_rad);
                let hit = fine.iter().enumerate().find_map(|(k, q)| {
                    let r = self.view().check_config(env, q, &o);
                    (!r.is_free()).then(|| (k, r.describe(self.model()).join("; ")))
                });
                tracing::trace!(
                    "descent of {} ({} waypoints): the arm meets {hit:?} top {:.2?} bottom {:.2?}",
                    h.id,
                    descent.len(),
                    descent[0],
                    descent[last]
                );
            }
            return false;
        }
        true
    }

    /// A straight tool line backwards along `axis` (the approach
    /// direction) from `from` to the first point, 2 to 10 cm back, whose
    /// configuration the cover finds free, with the line free by the
    /// exact fallback; returned from that entry point to `from`.
    fn lead_in(
        &mut self,
        env: &Environment,
        from: &[f64],
        axis: &Vector3<f64>,
        opts: &CheckOptions,
    ) -> Option<Vec<Vec<f64>>> {
        let tool = self.model().tool_pose(from);
        for k in 1..=5 {
            let back = Translation3::from(-axis * (0.02 * k as f64)) * tool;
            let Some(mut line) = self.line(from, &back) else {
                continue;
            };
            let entry = line.last()?.clone();
            if self.config_free(env, &entry, opts) && self.path_free_near(env, &line, opts) {
                line.reverse();
                return Some(line);
            }
        }
        None
    }

    /// Approach, lift and transit of a feasible grasp.
    fn complete_pick(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        ev: &GraspEval,
    ) -> Result<(PlannedMotion, Isometry3<f64>), String> {
        let approach = ev.approach.clone().ok_or("no approach")?;
        let qg = ev.q_grasp.clone().ok_or("no grasp configuration")?;
        let free = CheckOptions::default();
        let held = held_at(obj, &self.model().tool_pose(&qg));
        let t2o = held.tool_to_object;
        // Lift straight up (the vertical sweep is checked exactly, the next
        // transit uses the cover).
        let lift = self
            .lift_from(obj, &held, &qg)
            .map_err(|_| format!("grasp {}: no free lift", g.index))?;
        tracing::trace!("grasp {} of {}: lifted", g.index, obj.id);
        let start = self.req.start.clone();
        // The transit ends at the stand-off, normally clear of the shell:
        // plan it in the scene's environment (the shell as voxels, checked
        // through the distance field) unless the stand-off needs the shell.
        let plain = self.scene.environment();
        let (env, opts) = if self.shell.is_some() && !self.config_free(plain, &approach[0], &free) {
            (self.env, self.pick_opts(free))
        } else {
            (plain, free)
        };
        // A stand-off that only the exact check finds free (the sphere
        // cover overshoots next to neighbours) cannot end a transit, which
        // the cover checks: enter through a point farther back on the
        // approach axis instead.
        let lead_in = if self.config_free(env, &approach[0], &opts) {
            Vec::new()
        } else {
            let axis = g.grasp.rotation * Vector3::z();
            self.lead_in(env, &approach[0], &axis, &opts)
                .unwrap_or_default()
        };
        let entry = lead_in.first().unwrap_or(&approach[0]).clone();
        let transit = self
            .transit_in(env, &start, &entry, &opts)
            .map_err(|f| format!("grasp {}: {f:?}", g.index))?;
        let mut m = PlannedMotion::start_at(&start);
        m.extend(&transit, SegmentMode::Transit);
        m.extend(
            &lead_in,
            SegmentMode::Approach {
                object: obj.id,
                to_grasp: false,
            },
        );
        m.extend_with_last(
            &approach,
            SegmentMode::Approach {
                object: obj.id,
                to_grasp: false,
            },
            SegmentMode::Approach {
                object: obj.id,
                to_grasp: true,
            },
        );
        m.events.push(GripperEvent {
            at_point: m.last_index(),
            action: GripperAction::Attach {
                object: obj.id,
                tool_to_object: Pose::from_isometry(&t2o),
            },
        });
        m.extend(&lift, SegmentMode::Support);
        Ok((m, t2o))
    }

    #[allow(clippy::type_complexity)]
    fn pick(
        &mut self,
        object: ObjectId,
    ) -> Result<(PlannedMotion, Isometry3<f64>, Option<GraspReport>), PlanFailure> {
        let obj = self.object(object)?;
        let grasps = self.grasps(&obj);
        if grasps.is_empty() {
            return Err(PlanFailure::NoIk {
                detail: format!(
                    "no grasp of {object} fits the gripper width {:.3} m",
                    self.p.cfg.gripper_width
                ),
            });
        }
        let mut evals = Vec::with_capacity(grasps.len());
        let mut last_failure = String::new();
        // Grasps that could not put the object down on the table (the
        // wrist would meet it) come after every other: they can only put
        // it back.
        let mut deferred = Vec::new();
        for (i, g) in grasps.iter().enumerate() {
            let ev = self.eval_grasp(&obj, g);
            if ev.feasible()
                && self.p.cfg.prefer_table_placeable
                && !self.table_placeable(&obj, &ev)
            {
                tracing::trace!(
                    "grasp {} of {}: deferred (not placeable on the table)",
                    g.index,
                    obj.id
                );
                deferred.push(i);
            } else if ev.feasible() {
                if let Some(done) = self.try_complete(&obj, g, &ev, &mut last_failure) {
                    evals.push(ev);
                    return Ok(self.picked(done, &obj, &grasps, &mut evals));
                }
            }
            evals.push(ev);
            if Instant::now() >= self.deadline {
                break;
            }
        }
        for i in deferred {
            if Instant::now() >= self.deadline {
                break;
            }
            let ev = evals[i].clone();
            if let Some(done) = self.try_complete(&obj, &grasps[i], &ev, &mut last_failure) {
                return Ok(self.picked(done, &obj, &grasps, &mut evals));
            }
        }
        let report = self.report(&obj, &grasps, &mut evals);
        if report.with_ik == 0 {
            Err(PlanFailure::NoIk {
                detail: format!(
                    "none of the {} grasps of {object} has an IK solution",
                    report.total
                ),
            })
        } else if report.feasible == 0 {
            Err(PlanFailure::AllGraspsInCollision { report })
        } else {
            Err(no_path(format!(
                "{} feasible grasps of {object}, none with a free approach, lift and path (last: {last_failure})",
                report.feasible
            )))
        }
    }

    /// Completes the feasible grasp `g` (its evaluation `ev`, then IK
    /// alternatives): the motion and the object's pose in the tool frame,
    /// or `None` (the reason in `last_failure`).
    fn try_complete(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        ev: &GraspEval,
        last_failure: &mut String,
    ) -> Option<(PlannedMotion, Isometry3<f64>)> {
        // First every posture with the quick transit budget: a posture
        // whose transit goal lies in a pocket that RRT-Connect takes
        // thousands of extensions to enter should not hold up another
        // posture that it reaches in a few. Then, with the full budget,
        // those whose transit only ran out of the quick one.
        self.rrt_quick = self.p.cfg.rrt.quick_iterations > 0;
        let mut again = Vec::new();
        let mut tries = 0;
        let mut alt: Option<GraspEval> = None;
        loop {
            let cand = alt.as_ref().unwrap_or(ev);
            self.open = cand.open;
            self.rrt_cut_short = false;
            match self.complete_pick(obj, g, cand) {
                Ok(done) => {
                    self.rrt_quick = false;
                    return Some(done);
                }
                Err(e) => *last_failure = e,
            }
            if self.rrt_cut_short {
                again.push(alt.clone().unwrap_or_else(|| ev.clone()));
            }
            alt = self.alternative(obj, g, ev, &mut tries);
            if alt.is_none() {
                break;
            }
        }
        self.rrt_quick = false;
        for cand in again {
            if Instant::now() >= self.deadline {
                break;
            }
            self.open = cand.open;
            match self.complete_pick(obj, g, &cand) {
                Ok(done) => return Some(done),
                Err(e) => *last_failure = e,
            }
        }
        None
    }

    /// A completed pick with its report when configured.
    fn picked(
        &mut self,
        (m, t2o): (PlannedMotion, Isometry3<f64>),
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &mut Vec<GraspEval>,
    ) -> (PlannedMotion, Isometry3<f64>, Option<GraspReport>) {
        let report = if self.p.cfg.report_on_pick {
            Some(self.report(obj, grasps, evals))
        } else {
            None
        };
        (m, t2o, report)
    }

    /// True unless the object stands above a static support box (another
    /// object, say) and, lowered onto it in this grasp, the arm would meet
    /// the box: such a grasp can put the object back but nowhere on the
    /// table. Checked with the boxes raised by the object's height above
    /// them instead (exact shapes, no self-collision).
    fn table_placeable(&mut self, obj: &SceneObject, ev: &GraspEval) -> bool {
        let Some(qg) = &ev.q_grasp else {
            return true;
        };
        let bottom = obj.shape.world_aabb(&obj.pose).mins.z;
        let mut raised = Environment::new();
        for b in &self.scene.environment().boxes {
            let top = b.pose.translation.z + b.half_extents.z;
            let dz = bottom - top;
            if dz > 0.01 {
                let mut up = b.clone();
                up.pose = Isometry3::translation(0.0, 0.0, dz) * up.pose;
                raised.boxes.push(up);
            }
        }
        if raised.boxes.is_empty() {
            return true;
        }
        let o = CheckOptions {
            skip_self: true,
            ..Default::default()
        };
        self.open = ev.open;
        self.stats.exact_checks += 1;
        self.view().exact_check_config(&raised, qg, &o).is_free()
    }

    /// The grasp report (evaluates the grasps `evals` lacks).
    fn report(
        &mut self,
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &mut Vec<GraspEval>,
    ) -> GraspReport {
        let open = self.open;
        let t = Instant::now();
        let rep = self.report_inner(obj, grasps, evals);
        self.stats.report_s += t.elapsed().as_secs_f64();
        self.open = open;
        rep
    }

    fn report_inner(
        &mut self,
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &mut Vec<GraspEval>,
    ) -> GraspReport {
        while evals.len() < grasps.len() {
            let g = grasps[evals.len()].clone();
            let ev = self.eval_grasp(obj, &g);
            evals.push(ev);
        }
        let env = self.env;
        let mut rep = GraspReport {
            object: obj.id,
            total: grasps.len() as u32,
            with_ik: 0,
            feasible: 0,
            blocked_by: Vec::new(),
            blocked_by_environment: 0,
        };
        let mut counts: BTreeMap<ObjectId, u32> = BTreeMap::new();
        for ev in evals.iter() {
            let (Some(qg), Some(app)) = (&ev.q_grasp, &ev.approach) else {
                continue;
            };
            rep.with_ik += 1;
            if ev.feasible() {
                rep.feasible += 1;
                continue;
            }
            // Only which objects block counts: one voxel per group.
            let all = self.pick_opts(CheckOptions {
                all_contacts: true,
                one_voxel_per_group: true,
                ..Default::default()
            });
            let grasp_all = self.pick_opts(CheckOptions {
                exemptions: Self::fingers(obj.id),
                all_contacts: true,
                one_voxel_per_group: true,
                ..Default::default()
            });
            self.stats.exact_checks += 2;
            self.open = ev.open;
            // Exact contacts: the sphere cover overshoots by up to a
            // centimetre and would name neighbours the arm does not touch.
            let r1 = self.exact_config(env, qg, &grasp_all);
            let r2 = self.exact_config(env, &app[0], &all);
            let mut rest = Vec::new();
            if r1.is_free() && r2.is_free() {
                // Blocked along the approach only.
                for (k, q) in app.iter().enumerate().skip(1) {
                    let o = if k + 1 == app.len() { &grasp_all } else { &all };
                    self.stats.exact_checks += 1;
                    rest.extend(self.exact_config(env, q, o).contacts);
                }
            }
            let found: Vec<Blocker> = r1
                .contacts
                .iter()
                .chain(&r2.contacts)
                .chain(&rest)
                .map(|c| self.scene.attribute(c))
                .collect();
            let blockers = movable_blockers(&found, obj.id);
            if blockers.is_empty() {
                rep.blocked_by_environment += 1;
            }
            if tracing::enabled!(tracing::Level::TRACE) {
                let e1 = self.exact_config(env, qg, &grasp_all);
                let e2 = self.exact_config(env, &app[0], &all);
                tracing::trace!(
                    "grasp of {} infeasible (free: grasp {}, pre {}, approach {}); exact contacts at grasp: {}; at the stand-off: {}",
                    obj.id,
                    ev.grasp_free,
                    ev.pre_free,
                    ev.approach_free,
                    e1.describe(self.model()).join("; "),
                    e2.describe(self.model()).join("; ")
                );
            }
            for b in blockers {
                *counts.entry(b).or_default() += 1;
            }
        }
        if rep.feasible > 0 && self.p.cfg.lift_in_grasp_check {
            self.check_lifts(obj, grasps, evals, &mut rep, &mut counts);
        }
        rep.blocked_by = counts
            .into_iter()
            .map(|(object, grasps)| BlockCount { object, grasps })
            .collect();
        rep
    }

    /// The lifts of the grasps with a free approach, in order, until one is
    /// free; a grasp whose first arm posture cannot lift tries the
    /// `ik_alternatives` postures a pick would. When none is free, no grasp
    /// is feasible after all: each one counts as blocked by what blocks its
    /// first posture's lift (the environment when that is only the object
    /// itself, unseen space or the workspace).
    fn check_lifts(
        &mut self,
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &[GraspEval],
        rep: &mut GraspReport,
        counts: &mut BTreeMap<ObjectId, u32>,
    ) {
        let mut blocked = Vec::new();
        for (g, ev) in grasps.iter().zip(evals).filter(|(_, e)| e.feasible()) {
            let mut tries = 0;
            let mut cand: Option<GraspEval> = None;
            loop {
                let c = cand.as_ref().unwrap_or(ev);
                let Some(qg) = c.q_grasp.clone() else { break };
                self.open = c.open;
                let held = held_at(obj, &self.model().tool_pose(&qg));
                match self.lift_from(obj, &held, &qg) {
                    Ok(_) => return,
                    Err(b) if cand.is_none() => blocked.push(b),
                    Err(_) => {}
                }
                cand = self.alternative(obj, g, ev, &mut tries);
                if cand.is_none() {
                    break;
                }
            }
        }
        rep.feasible = 0;
        for found in blocked {
            let ids = movable_blockers(&found, obj.id);
            if ids.is_empty() {
                rep.blocked_by_environment += 1;
            }
            for id in ids {
                *counts.entry(id).or_default() += 1;
            }
        }
    }

    /// Transit path (RRT-Connect + shortcutting), start and goal included.
    fn transit(
        &mut self,
        start: &[f64],
        goal: &[f64],
        opts: &CheckOptions,
    ) -> Result<Vec<Vec<f64>>, PlanFailure> {
        let env = self.env;
        self.transit_in(env, start, goal, opts)
    }

    /// [`Ctx::transit`] in `env`.
    fn transit_in(
        &mut self,
        env: &Environment,
        start: &[f64],
        goal: &[f64],
        opts: &CheckOptions,
    ) -> Result<Vec<Vec<f64>>, PlanFailure> {
        let t = Instant::now();
        let r = self.transit_in_untimed(env, start, goal, opts);
        self.stats.transit_s += t.elapsed().as_secs_f64();
        r
    }

    fn transit_in_untimed(
        &mut self,
        env: &Environment,
        start: &[f64],
        goal: &[f64],
        opts: &CheckOptions,
    ) -> Result<Vec<Vec<f64>>, PlanFailure> {
        if !self.config_free(env, start, opts) {
            let r = self.view().check_config(env, start, opts);
            return Err(no_path(format!(
                "start configuration in collision: {}",
                r.describe(self.model()).join("; ")
            )));
        }
        if !self.config_free(env, goal, opts) {
            return Err(no_path("goal configuration in collision"));
        }
        if self.motion_free(env, start, goal, opts) {
            return Ok(vec![start.to_vec(), goal.to_vec()]);
        }
        if tracing::enabled!(tracing::Level::TRACE) {
            let o = CheckOptions {
                all_contacts: false,
                ..opts.clone()
            };
            let r = self.view().exact_check_motion(env, start, goal, &o);
            let f = self.view().check_motion(env, start, goal, &o);
            tracing::trace!("transit: direct motion blocked: exact {r:?}; fast {f:?}");
            if let rummage_robot::collision::MotionCheck::Collision { q, .. } = &f {
                let all = CheckOptions {
                    all_contacts: true,
                    ..opts.clone()
                };
                let fa = self.view().check_config(env, q, &all);
                let ea = self.view().exact_check_config(env, q, &all);
                tracing::trace!("transit: at the fast contact: fast {fa:?}; exact {ea:?}");
            }
        }
        // Straight vertical tool lines up from the goal and the start (free
        // space above the clutter), joined by a joint motion.
        let lines: Vec<Option<Vec<Vec<f64>>>> = [goal, start]
            .iter()
            .map(|q| {
                let t = self.model().tool_pose(q);
                let up = Isometry3::translation(0.0, 0.0, self.p.cfg.hover_height) * t;
                self.line(q, &up)
            })
            .collect();
        tracing::trace!(
            "transit: vertical lines from goal {} and start {}",
            lines[0].is_some(),
            lines[1].is_some()
        );
        if let Some(g) = &lines[0] {
            let mut down = g.clone();
            down.reverse();
            let mut c = vec![start.to_vec()];
            c.extend(down.iter().cloned());
            if self.path_free(env, &c, opts) {
                return Ok(c);
            }
            if let Some(up) = &lines[1] {
                let mut c = up.clone();
                c.extend(down.iter().cloned());
                if self.path_free(env, &c, opts) {
                    return Ok(c);
                }
            }
        }
        tracing::trace!("transit: RRT-Connect");
        let cm = self.view();
        let model = self.model();
        let step = self.req.resolution.max_joint_step_rad;
        let mut rrt = self.p.cfg.rrt.clone();
        if self.rrt_quick {
            rrt.attempts = 1;
            rrt.max_iterations = rrt.quick_iterations.min(rrt.max_iterations);
        }
        for _ in 0..rrt.attempts.max(1) {
            let mut st = RrtStats::default();
            let stats = &mut self.stats;
            let found = rrt_connect(
                start,
                goal,
                model.lower_limits(),
                model.upper_limits(),
                &rrt,
                &mut self.rng,
                Some(self.deadline),
                &mut st,
                |a, b| motion_free(cm, env, a, b, opts, step, stats),
            );
            self.stats.rrt_iterations += st.iterations;
            if let Some(path) = found {
                let stats = &mut self.stats;
                let path = shortcut(path, rrt.shortcut_iterations, &mut self.rng, |a, b| {
                    motion_free(cm, env, a, b, opts, step, stats)
                });
                return Ok(path);
            }
            if Instant::now() >= self.deadline {
                return Err(no_path("planning budget exhausted"));
            }
        }
        self.rrt_cut_short = self.rrt_quick;
        Err(no_path(format!(
            "RRT-Connect found no path in {} attempts of {} iterations",
            rrt.attempts, rrt.max_iterations
        )))
    }

    /// IK for a goal tool position keeping the start's tool rotation (the
    /// held object keeps its orientation), else any top-down rotation.
    fn goal_config(
        &mut self,
        from: &[f64],
        pos: [f64; 3],
        opts: &CheckOptions,
    ) -> Result<Vec<f64>, PlanFailure> {
        let rot = self.model().tool_pose(from).rotation;
        let t = Translation3::new(pos[0], pos[1], pos[2]);
        let env = self.env;
        let targets = [
            IkTarget::pose(Isometry3::from_parts(t, rot)),
            IkTarget::free_z(Isometry3::from_parts(
                t,
                tool_frame(-Vector3::z(), Vector3::y()),
            )),
        ];
        let mut any_ik = false;
        for target in targets {
            if let Some(q) = self.solve(target, from) {
                any_ik = true;
                if self.config_free(env, &q, opts) {
                    return Ok(q);
                }
            }
        }
        if any_ik {
            Err(no_path(format!(
                "goal tool position {pos:?} is in collision"
            )))
        } else {
            Err(PlanFailure::NoIk {
                detail: format!("no IK solution for the tool at {pos:?}"),
            })
        }
    }

    /// Carry the held object from `from` to a tool position.
    fn carry(
        &mut self,
        from: &[f64],
        h: &HeldSpec,
        pos: [f64; 3],
    ) -> Result<PlannedMotion, PlanFailure> {
        let opts = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let goal = self.goal_config(from, pos, &opts)?;
        let path = self.transit(from, &goal, &opts)?;
        let mut m = PlannedMotion::start_at(from);
        m.extend(&path, SegmentMode::Transit);
        Ok(m)
    }

    fn place(
        &mut self,
        h: &HeldSpec,
        candidates: &[Pose],
        keep_reachable: &[ObjectId],
    ) -> Result<(PlannedMotion, u32), PlanFailure> {
        let start = self.req.start.clone();
        let held_full = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let order = if keep_reachable.is_empty() {
            (0..candidates.len()).collect()
        } else {
            let t = Instant::now();
            let postures = self.reach_postures(keep_reachable, h.id);
            let (order, blocking) = self.reach_ordered(candidates, &h.shape, &postures);
            tracing::debug!(
                keep = ?keep_reachable,
                grasps = postures.grasps(),
                blocking,
                ms = t.elapsed().as_secs_f64() * 1e3,
                "place: candidates in the arm's way to kept grasps tried later"
            );
            self.stats.reach_s += t.elapsed().as_secs_f64();
            order
        };
        let mut tried = 0;
        for i in order {
            let c = &candidates[i];
            if Instant::now() >= self.deadline {
                break;
            }
            tried += 1;
            if !c.is_valid() {
                continue;
            }
            for (turn, obj_pose) in same_volume_poses(&h.shape, &c.to_isometry())
                .into_iter()
                .enumerate()
            {
                if turn > 0 && Instant::now() >= self.deadline {
                    break;
                }
                if let Some(m) = self.place_at(h, &obj_pose, &start, &held_full, i, turn) {
                    return Ok((m, i as u32));
                }
            }
        }
        Err(PlanFailure::PlacementInfeasible { tried })
    }

    /// The motion that puts the held object `h` down at `obj_pose` from
    /// `start` (transit, descent, release, retreat, and home when
    /// configured), or `None` when some part of it is blocked; `i` and
    /// `turn` name the candidate in the log.
    fn place_at(
        &mut self,
        h: &HeldSpec,
        obj_pose: &Isometry3<f64>,
        start: &[f64],
        held_full: &CheckOptions,
        i: usize,
        turn: usize,
    ) -> Option<PlannedMotion> {
        let (pre_place, hover) = (self.p.cfg.pre_place_offset, self.p.cfg.hover_height);
        // Released a little above the spot: what the gripper holds may sit
        // a millimetre lower than perception measured.
        let obj_pose = Isometry3::translation(0.0, 0.0, self.p.cfg.release_height) * obj_pose;
        let tool = obj_pose * h.tool_to_object.inverse();
        let Some(qp) = self.place_ik(h, &tool, start) else {
            if tracing::enabled!(tracing::Level::TRACE) {
                self.trace_place_ik(h, &tool, start);
            }
            tracing::debug!(candidate = i, turn, "place: no IK");
            return None;
        };
        // Descent from the pre-place (or from higher up, through the
        // pre-place, when the held cover does not clear the neighbours).
        let mut found = None;
        for extra in [0.0, hover] {
            let height = pre_place + extra;
            let pre = Isometry3::translation(0.0, 0.0, height) * tool;
            let Some(mut d) = self.line(&qp, &pre) else {
                continue;
            };
            d.reverse();
            if self.descent_free(h, &obj_pose, &d, height)
                && self.config_free(self.env, &d[0], held_full)
            {
                found = Some(d);
                break;
            }
        }
        let Some(descent) = found else {
            tracing::debug!(candidate = i, turn, "place: descent blocked");
            return None;
        };
        // Retreat: the descent reversed, against the released object.
        let placed = EnvObject {
            id: h.id.0,
            shape: h.shape,
            pose: self.model().tool_pose(&qp) * h.tool_to_object,
        };
        let mut local = Environment::new();
        local.add_object(placed);
        let retreat_opts = CheckOptions {
            exemptions: Self::fingers(h.id),
            skip_self: true,
            ..Default::default()
        };
        let retreat: Vec<Vec<f64>> = descent.iter().rev().cloned().collect();
        if !self.line_free(&local, &retreat, &retreat_opts) {
            tracing::debug!(candidate = i, turn, "place: retreat blocked");
            return None;
        }
        let transit = match self.transit(start, &descent[0], held_full) {
            Ok(t) => t,
            Err(e) => {
                tracing::debug!(candidate = i, turn, "place: no transit: {e:?}");
                return None;
            }
        };
        let mut m = PlannedMotion::start_at(start);
        m.extend(&transit, SegmentMode::Transit);
        m.extend(&descent, SegmentMode::Support);
        m.events.push(GripperEvent {
            at_point: m.last_index(),
            action: GripperAction::Detach { object: h.id },
        });
        m.extend(&retreat, SegmentMode::Retreat { object: h.id });
        if self.p.cfg.home_after_place {
            // Out of the camera's way before the next frame, around the
            // object just released.
            let mut after = self.env.clone();
            after.add_object(EnvObject {
                id: h.id.0,
                shape: h.shape,
                pose: self.model().tool_pose(&qp) * h.tool_to_object,
            });
            let home = self.model().home().to_vec();
            let from = descent[0].clone();
            match self.transit_in(&after, &from, &home, &CheckOptions::default()) {
                Ok(back) => m.extend(&back, SegmentMode::Transit),
                Err(e) => tracing::debug!(candidate = i, turn, "place: no way home: {e:?}"),
            }
        }
        Some(m)
    }

    /// Times, verifies and packages a motion.
    fn finish(
        &mut self,
        held_at_start: Option<HeldSpec>,
        motion: PlannedMotion,
        grasp: Option<Isometry3<f64>>,
        placement_index: Option<u32>,
        grasp_report: Option<GraspReport>,
    ) -> Result<PlanSuccess, PlanFailure> {
        let mut motion = motion;
        motion.finger_opening = self.open;
        if self.p.cfg.verify {
            let t = Instant::now();
            let r = verify_motion(
                self.cm(),
                self.scene,
                held_at_start,
                &motion,
                self.p.cfg.support_clearance,
                self.pick_env,
            );
            self.stats.verify_s += t.elapsed().as_secs_f64();
            match r {
                Ok(s) => self.stats.verify_segments += s.segments,
                Err(e) => return Err(no_path(format!("final exact check failed: {e}"))),
            }
        }
        let cfg = &self.p.cfg;
        let trajectory = time_parameterize(
            self.p.joint_names.clone(),
            &motion.points,
            &motion.events,
            &planning_limits(
                self.model().dynamic_limits(),
                [cfg.velocity_scale, cfg.acceleration_scale, cfg.jerk_scale],
                cfg.fallback_velocity,
            ),
            &TimingConfig {
                sample_period_s: cfg.sample_period_s,
                gripper_s: cfg.gripper_seconds,
                max_turn_rad: cfg.max_turn_rad,
            },
        )
        .map_err(|e| no_path(format!("time parameterisation: {e}")))?;
        Ok(PlanSuccess {
            trajectory,
            grasp: grasp.map(|g| Pose::from_isometry(&g)),
            placement_index,
            grasp_report,
        })
    }
}

/// The objects other than `own` among `found` (each once) — none when
/// something static (the workspace, the robot itself) is among them too:
/// moving objects would not free such a grasp.
fn movable_blockers(found: &[Blocker], own: ObjectId) -> Vec<ObjectId> {
    if found.contains(&Blocker::Static) {
        return Vec::new();
    }
    let mut ids = Vec::new();
    for b in found {
        if let Blocker::Object(id) = *b {
            if id != own && !ids.contains(&id) {
                ids.push(id);
            }
        }
    }
    ids
}

/// `obj` held at the tool pose `tool` (its pose relative to the tool).
fn held_at(obj: &SceneObject, tool: &Isometry3<f64>) -> HeldSpec {
    HeldSpec {
        id: obj.id,
        shape: obj.shape,
        tool_to_object: tool.inverse() * obj.pose,
    }
}

fn is_upright(pose: &Isometry3<f64>) -> bool {
    (pose.rotation * Vector3::z()).z > 0.9999
}

/// The shape extruded `up` metres along its (vertical) z axis: the volume
/// it sweeps in a straight vertical motion of `up` from `pose`.
fn extruded(shape: &Shape, pose: &Isometry3<f64>, up: f64) -> (Shape, Isometry3<f64>) {
    let s = match *shape {
        Shape::Box { size } => Shape::Box {
            size: [size[0], size[1], size[2] + up],
        },
        Shape::Cylinder { radius, height } => Shape::Cylinder {
            radius,
            height: height + up,
        },
    };
    (s, Isometry3::translation(0.0, 0.0, up * 0.5) * pose)
}

/// Convenience for callers holding a robot-crate held object.
pub fn held_from_robot(h: &HeldObject) -> HeldSpec {
    HeldSpec {
        id: ObjectId(h.id),
        shape: h.shape,
        tool_to_object: h.tool_from_object,
    }
}

/// The poses that put `shape` in the same volume as the upright pose `c`:
/// `c` itself, then `c` turned about its vertical axis by half a turn (a
/// box) or by each further quarter turn (a cylinder). For the same held
/// grasp a turn puts the wrist on another side of the object, which can
/// turn an unreachable or elbow-folding put-down into a reachable one.
pub(crate) fn same_volume_poses(shape: &Shape, c: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
    let turns: &[f64] = match shape {
        Shape::Box { .. } => &[0.0, std::f64::consts::PI],
        Shape::Cylinder { .. } => &[
            0.0,
            std::f64::consts::PI,
            std::f64::consts::FRAC_PI_2,
            -std::f64::consts::FRAC_PI_2,
        ],
    };
    turns
        .iter()
        .map(|&a| c * nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_geom::GridSpec;
    use rummage_robot::environment::WorkspaceBox;
    use rummage_robot::SplitMix64;

    #[test]
    fn same_volume_poses_turn_about_the_vertical_and_keep_the_volume() {
        let c = Pose::from_xyz_yaw([0.9, -0.1, 0.95], 0.4).to_isometry();
        let boxed = Shape::Box {
            size: [0.03, 0.15, 0.12],
        };
        let cyl = Shape::Cylinder {
            radius: 0.02,
            height: 0.12,
        };
        for (shape, n) in [(boxed, 2), (cyl, 4)] {
            let poses = same_volume_poses(&shape, &c);
            assert_eq!(poses.len(), n);
            assert_eq!(poses[0], c);
            let corners = |p: &Isometry3<f64>| {
                let h = match shape {
                    Shape::Box { size } => [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0],
                    Shape::Cylinder { radius, height } => [radius, radius, height / 2.0],
                };
                let mut v: Vec<[i64; 3]> = [-1.0, 1.0]
                    .iter()
                    .flat_map(|&sx| [-1.0, 1.0].map(move |sy| (sx, sy)))
                    .flat_map(|(sx, sy)| [-1.0, 1.0].map(move |sz| (sx, sy, sz)))
                    .map(|(sx, sy, sz)| {
                        let w = p * nalgebra::Point3::new(sx * h[0], sy * h[1], sz * h[2]);
                        [w.x, w.y, w.z].map(|x| (x * 1e6).round() as i64)
                    })
                    .collect();
                v.sort();
                v
            };
            for p in &poses[1..] {
                assert!((p.translation.vector - c.translation.vector).norm() < 1e-12);
                let up = p.rotation * Vector3::z();
                assert!((up - Vector3::z()).norm() < 1e-9, "still upright");
                assert!(p.rotation.angle_to(&c.rotation) > 1.0, "a real turn");
                if matches!(shape, Shape::Box { .. }) {
                    assert_eq!(corners(p), corners(&c), "the box fills the same volume");
                }
            }
        }
    }

    /// The table and blobs of blocked voxels over it.
    fn cluttered_env() -> Environment {
        let mut env = Environment::new();
        env.add_box(WorkspaceBox::aabb([0.62, -0.4, 0.85], [1.12, 0.4, 0.9]));
        let grid = GridSpec::covering([0.67, -0.35, 0.90], [1.07, 0.35, 1.25], 0.01).unwrap();
        let mut rng = SplitMix64::new(3);
        let blobs: Vec<[f64; 4]> = (0..10)
            .map(|_| {
                [
                    rng.uniform(0.67, 1.07),
                    rng.uniform(-0.35, 0.35),
                    rng.uniform(0.9, 1.15),
                    rng.uniform(0.03, 0.08),
                ]
            })
            .collect();
        let blocked = (0..grid.len())
            .map(|i| {
                let c = grid.center(grid.ijk(i));
                blobs
                    .iter()
                    .any(|b| (c.x - b[0]).hypot(c.y - b[1]).hypot(c.z - b[2]) < b[3])
            })
            .collect();
        env.set_voxels(grid, blocked);
        env
    }

    /// A path is split as a single motion is: no joint moves more than a
    /// step finer than the model's between waypoints, the waypoints stay,
    /// and a coarser step leaves the path as it is.
    #[test]
    fn refined_paths_split_each_motion_into_steps_no_longer_than_asked() {
        let path = vec![vec![0.0, 0.0], vec![0.05, -0.01], vec![0.05, 0.02]];
        let fine = refined(&path, 0.01);
        assert_eq!(fine.len(), 1 + 5 + 3);
        for w in fine.windows(2) {
            let d = w[0]
                .iter()
                .zip(&w[1])
                .map(|(a, b)| (b - a).abs())
                .fold(0.0, f64::max);
            assert!(d <= 0.01 + 1e-12, "{w:?}");
        }
        for q in &path {
            assert!(fine.iter().any(|p| p == q), "waypoint {q:?} kept");
        }
        assert_eq!(refined(&path, MODEL_JOINT_STEP).as_ref(), path.as_slice());
    }

    /// A configuration within 0.3 rad of home in every joint, when free.
    fn free_start_near_home(
        rng: &mut SplitMix64,
        home: &[f64],
        view: GripperView<'_>,
        env: &Environment,
        o: &CheckOptions,
    ) -> Option<Vec<f64>> {
        let a: Vec<f64> = home.iter().map(|h| h + rng.uniform(-0.3, 0.3)).collect();
        view.check_config(env, &a, o).is_free().then_some(a)
    }

    /// With a request's joint step finer than the model's, a motion is
    /// checked as a path of pieces that short: every piece is counted, and
    /// a motion it calls free is free for the exact check.
    #[test]
    fn a_finer_joint_step_checks_the_motion_in_pieces_as_one_path() {
        let cm = default_collision_model();
        let view = cm.with_opening(None);
        let env = cluttered_env();
        let o = CheckOptions::default();
        let mut rng = SplitMix64::new(11);
        let model = cm.model();
        let (mut free, mut blocked) = (0, 0);
        for _ in 0..200 {
            let Some(a) = free_start_near_home(&mut rng, model.home(), view, &env, &o) else {
                continue;
            };
            let b: Vec<f64> = a.iter().map(|q| q + rng.uniform(-0.1, 0.1)).collect();
            let mut st = PlanStats::default();
            if motion_free(view, &env, &a, &b, &o, 0.005, &mut st) {
                free += 1;
                // Joints move up to 0.1 rad: 20 pieces of 0.005 at most.
                let dmax = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| (y - x).abs())
                    .fold(0.0, f64::max);
                assert_eq!(st.motion_checks, (dmax / 0.005).ceil() as u64);
                assert!(view.exact_check_motion(&env, &a, &b, &o).is_free());
            } else {
                blocked += 1;
            }
        }
        eprintln!("{free} free, {blocked} blocked");
        assert!(free > 20 && blocked > 5, "{free} free, {blocked} blocked");
    }

    #[test]
    fn checking_the_far_end_and_middle_first_gives_the_motion_checks_answer() {
        let cm = default_collision_model();
        let view = cm.with_opening(None);
        let env = cluttered_env();
        let o = CheckOptions::default();
        let mut rng = SplitMix64::new(9);
        let model = cm.model();
        let (mut free, mut blocked, mut settled_early) = (0, 0, 0);
        for _ in 0..300 {
            // A free start near home, an end anywhere within the limits.
            let Some(a) = free_start_near_home(&mut rng, model.home(), view, &env, &o) else {
                continue;
            };
            let b = model.random_config(&mut rng);
            let mut st = PlanStats::default();
            let got = motion_free(view, &env, &a, &b, &o, 1.0, &mut st);
            let want = view.check_motion(&env, &a, &b, &o).is_free();
            assert_eq!(got, want, "{a:?} -> {b:?}");
            if want {
                free += 1;
            } else {
                blocked += 1;
                if st.motion_checks == 0 {
                    settled_early += 1;
                }
            }
        }
        assert!(
            free > 10 && blocked > 10 && settled_early > 10,
            "{free} free, {blocked} blocked, {settled_early} settled by a configuration"
        );
    }
}
