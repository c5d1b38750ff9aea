//! The planner: answers a [`PlanRequest`] against a [`PlanningScene`].
//!
//! Plan kinds:
//! - `GraspCheck`: enumerate grasps, solve IK, report blockers; always
//!   `Planned` with an empty trajectory and the report (no path).
//! - `Pick`: grasps in enumeration order; the first with a collision-free
//!   IK solution at grasp and pre-grasp, a free straight approach and lift
//!   and a transit path wins: start → pre-grasp → grasp (Attach) → lift.
//!   A grasp's arm postures (its first IK solution, then alternatives from
//!   random seeds) each get a quick RRT-Connect attempt; the postures that
//!   ran out of it get the full budget after every grasp had its quick
//!   try ([`crate::config::RrtConfig::quick_iterations`]).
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

mod grasp_eval;
mod pick;
mod place;
mod reach;
mod trace;
mod transit;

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
    /// Of those, the segments cleared only by the own-shadow allowance
    /// ([`crate::verify::VerifyStats::own_shadow_segments`]).
    pub own_shadow_segments: u64,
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
        tracing::debug!(goal = ?req.goal, ok = out.is_ok(), stats = ?ctx.stats, "planned");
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
    /// [`rummage_scene::clear_robot_space`].
    fn without_robot_space(
        &self,
        scene: &PlanningScene,
        req: &PlanRequest,
    ) -> Option<PlanningScene> {
        let held = req.held.as_ref().and_then(|h| held_spec(scene, h).ok());
        rummage_scene::clear_robot_space(
            &self.cm,
            scene,
            &req.start,
            held.as_ref(),
            self.cfg.robot_space_margin,
        )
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
                Ok(s) => {
                    self.stats.verify_segments += s.segments;
                    self.stats.own_shadow_segments += s.own_shadow_segments;
                }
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
