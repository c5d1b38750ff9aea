//! Machinery shared by the RC pipeline and the random baseline: sensing,
//! batched planning with derived seeds, execution with safe retries,
//! placement candidates, putting down a held object, retrieving the
//! target, and the [`run`] entry point.

use crate::cell::{Cell, CellError, Observation};
use crate::config::{Level, PlannerConfig};
use crate::graph::{self, find_target, shape_of};
use crate::log::{action_id, failure_text, pose_text, ActionKind};
use crate::placement::{self, KeepClear, PlacementParams, PlacementScene};
use crate::seeds::{self, Purpose};
use crate::state::{Observer, Tracker};
use rummage_msgs::graph::{DependencyGraph, Relation};
use rummage_msgs::map::VoxelState;
use rummage_msgs::motion::{
    GraspReport, HeldObject, PlanFailure, PlanGoal, PlanOutcome, PlanReply, PlanRequest,
    PlanSuccess,
};
use rummage_msgs::robot::{ExecuteOutcome, ExecuteRequest, JointTrajectory};
use rummage_msgs::task::{
    ActionOutcome, Algorithm, Phase, PlannerState, TargetPrior, TargetSpec, TargetStatus,
    TaskRequest,
};
use rummage_msgs::{ModelId, ObjectId, Pose};
use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

/// How a task ended.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskOutcome {
    /// True when the target was retrieved.
    pub success: bool,
    /// Why it failed (`None` on success).
    pub failure: Option<String>,
    /// The final planner state (action log, last graph, timings).
    pub state: PlannerState,
    /// Outer-loop iterations run.
    pub iterations: u64,
    /// Resolution level reached.
    pub resolution_level: u32,
    /// Actions executed on the robot.
    pub actions_executed: u32,
}

/// Runs one retrieval task to the end with the request's algorithm (or the
/// configured one), reporting progress to `observer`.
pub fn run<C: Cell + ?Sized>(
    cell: &mut C,
    request: &TaskRequest,
    config: &PlannerConfig,
    observer: &mut dyn FnMut(&PlannerState, &str),
) -> TaskOutcome {
    let algorithm = request.algorithm.unwrap_or(config.algorithm);
    let mut runner = Runner::new(cell, request, config, algorithm, observer);
    runner.tracker.set_prior(request.prior.clone());
    runner.tracker.event(&format!(
        "task started: {algorithm}, seed {}, time limit {:.0} s{}",
        runner.seed,
        runner.time_limit_s,
        match &request.prior {
            Some(p) => format!(", target prior of {} regions", p.regions.len()),
            None => String::new(),
        }
    ));
    let result = match request.prior.as_ref().map(|p| p.validate()) {
        Some(Err(e)) => Err(Halt(format!("bad target prior: {e}"))),
        _ => match algorithm {
            Algorithm::RcHeuristic | Algorithm::RcUniform => crate::pipeline::run_rc(&mut runner),
            Algorithm::Random => crate::random::run_random(&mut runner),
        },
    };
    let mut failure = result.err().map(|h| h.0);
    if failure.is_some() {
        if let Some(why) = runner.put_down_before_stopping() {
            // A task that stopped because it could not put the object
            // down says so once.
            failure = failure.map(|f| {
                if f == why {
                    f
                } else {
                    format!("{f}; the held object was not put down: {why}")
                }
            });
        }
    }
    runner.tracker.finish(failure.clone());
    let iterations = runner.iteration;
    let resolution_level = runner.level;
    let actions_executed = runner.executed;
    let state = runner.tracker.into_state();
    TaskOutcome {
        success: failure.is_none(),
        failure,
        state,
        iterations,
        resolution_level,
        actions_executed,
    }
}

/// The task must stop, for this reason.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Halt(pub String);

impl From<CellError> for Halt {
    fn from(e: CellError) -> Self {
        Halt(match e {
            CellError::Cancelled => "cancelled".into(),
            other => format!("cell error: {other}"),
        })
    }
}

/// An object in the gripper and where it came from.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Held {
    pub object: ObjectId,
    pub tool_to_object: Pose,
    pub origin: Pose,
    /// Its shape (perception may drop an object while it is out of view).
    pub shape: Option<rummage_msgs::Shape>,
    /// The executed pick and lift, reversed (set when MoveOrPlaceback
    /// lifted it out of view): the fallback when no put-down plans.
    pub way_back: Option<JointTrajectory>,
}

/// A planned pick.
#[derive(Clone, Debug)]
pub(crate) struct PickPlan {
    pub trajectory: JointTrajectory,
    pub grasp: Pose,
    pub planning_s: f64,
}

impl PickPlan {
    /// Joint positions at the end of the pick.
    pub fn end(&self) -> Vec<f64> {
        self.trajectory
            .points
            .last()
            .map(|p| p.positions.clone())
            .unwrap_or_default()
    }
}

/// How an execution ended.
#[derive(Clone, Debug)]
pub(crate) enum Exec {
    /// Executed to the end.
    Done,
    /// Refused before moving.
    Refused,
    /// Started but did not finish: the world is not what we think.
    Broken,
}

/// What the retrieval attempt did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RetrieveResult {
    /// The target left the workspace.
    Retrieved,
    /// Not possible now (plan failed or refused); nothing moved.
    NotPossible,
    /// Execution broke off; re-sense.
    Disturbed,
}

/// Per-observation data the planners reuse.
pub(crate) struct Scene {
    pub obs: Observation,
    pub states: Vec<VoxelState>,
    pub target_model: ModelId,
    pub target: Option<ObjectId>,
}

impl Scene {
    /// Shape (if recognised) and current pose of a perceived object.
    pub fn shape_and_pose(&self, o: ObjectId) -> (Option<rummage_geom::Shape>, rummage_geom::Pose) {
        let found = self.obs.objects.objects.iter().find(|x| x.id == o);
        (
            found.and_then(|x| crate::graph::shape_of(x, &self.obs.library)),
            found.map(|x| x.pose).unwrap_or_default(),
        )
    }

    /// Perceived position (world xy) of object `o`.
    pub fn xy_of(&self, o: ObjectId) -> Option<[f64; 2]> {
        self.obs
            .objects
            .objects
            .iter()
            .find(|x| x.id == o)
            .map(|x| [x.pose.position[0], x.pose.position[1]])
    }
}

/// The object a pick-like goal is about (picks, grasp checks, retrieval).
fn goal_object(goal: &PlanGoal) -> Option<ObjectId> {
    match *goal {
        PlanGoal::Pick { object }
        | PlanGoal::GraspCheck { object }
        | PlanGoal::Retrieve { object } => Some(object),
        _ => None,
    }
}

/// `from` and every node a path of `graph` from it reaches, breadth first
/// (nearest first, ties in edge order).
pub fn reached_from(graph: &DependencyGraph, from: ObjectId) -> Vec<ObjectId> {
    let mut out = vec![from];
    let mut next = 0;
    while next < out.len() {
        let at = out[next];
        next += 1;
        for e in graph.edges.iter().filter(|e| e.from == at) {
            if !out.contains(&e.to) {
                out.push(e.to);
            }
        }
    }
    out
}

/// Most spots remembered per object in [`Runner::blocking_spots`].
const MAX_BLOCKING_SPOTS: usize = 16;

/// A hash of the unseen voxels `object` directly hides in `states` (their
/// indices): equal signatures mean the space behind it has not changed.
/// After a look behind it, what it still hides directly was hidden from
/// the lifted view by others too; a voxel joins only when the nearer
/// object that hid it leaves, so only then would another look show more.
/// (The occluder set indices are left out: the map numbers its sets in
/// scan order, so they change whenever any object elsewhere moves.)
pub fn behind_signature(states: &[VoxelState], object: ObjectId) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    object.0.hash(&mut h);
    for (i, s) in states.iter().enumerate() {
        if let VoxelState::Occluded { direct, .. } = s {
            if *direct == object {
                i.hash(&mut h);
            }
        }
    }
    h.finish()
}

/// `order` with the objects whose last failure (`failed_at`) lies within
/// `back` iterations of `iteration` moved to the end, both parts keeping
/// their order; `back` 0 changes nothing.
pub fn demote_recent(
    order: Vec<ObjectId>,
    failed_at: &BTreeMap<ObjectId, u64>,
    iteration: u64,
    back: u64,
) -> Vec<ObjectId> {
    demote(order, |o| {
        failed_at
            .get(o)
            .is_some_and(|&i| back > 0 && iteration <= i + back)
    })
}

/// `order` with the objects for which `late` holds moved to the end, both
/// parts in their order. Nothing is dropped.
pub fn demote(order: Vec<ObjectId>, late: impl Fn(&ObjectId) -> bool) -> Vec<ObjectId> {
    let (late, mut early): (Vec<ObjectId>, Vec<ObjectId>) = order.into_iter().partition(late);
    early.extend(late);
    early
}

/// The running task.
pub(crate) struct Runner<'a, C: Cell + ?Sized> {
    pub cell: &'a mut C,
    pub cfg: PlannerConfig,
    pub algorithm: Algorithm,
    pub seed: u64,
    pub time_limit_s: f64,
    pub task_id: String,
    pub target_spec: TargetSpec,
    pub tracker: Tracker<'a>,
    pub level: u32,
    pub iteration: u64,
    pub held: Option<Held>,
    pub executed: u32,
    /// Per object, the objects whose grasps it has blocked in some
    /// iteration's graph (placements keep it clear of them).
    pub blocked_by_it: BTreeMap<ObjectId, BTreeSet<ObjectId>>,
    /// Objects the target is below (its stack), from the latest graph.
    pub on_target: Vec<ObjectId>,
    /// The target and every object a path from it reaches in the latest
    /// graph (what must move before it), nearest first; empty while the
    /// target is undiscovered.
    pub target_needs: Vec<ObjectId>,
    /// Objects a pick of which the robot refused (their later plans ask
    /// for [`PlanRequest::strict_unseen`]).
    pub refused_picks: BTreeSet<ObjectId>,
    /// Per object, the spots (xy) where it stood while it blocked another
    /// object's grasps (its new spots keep clear of them).
    pub blocking_spots: BTreeMap<ObjectId, Vec<[f64; 2]>>,
    /// Per object, the last iteration in which planning its place failed.
    pub place_failed_at: BTreeMap<ObjectId, u64>,
    /// Per object, in the current TryMoveOne call: the places (xy, and the
    /// footprint radius of the object they would take) that its leaving
    /// would open for an object that fits nowhere now; its new spots keep
    /// clear of them.
    pub opened_by: BTreeMap<ObjectId, Vec<([f64; 2], f64)>>,
    /// The sinks a path from the target reaches in the current iteration
    /// (every sink, when none does): only their lack of a place makes
    /// TryMoveOne try what would open one first.
    pub relevant: BTreeSet<ObjectId>,
    /// `(s, x)`: sink `x` was tried early because its leaving would open a
    /// place for `s`, and it moved, yet `s` has not been placed since. It
    /// is not tried early for `s` again (its new spot may block the same
    /// place), so a blocker never shuttles for nothing.
    pub opening_tried: BTreeSet<(ObjectId, ObjectId)>,
    /// The `(s, x)` pairs of the current TryMoveOne call's order.
    pub opening_now: Vec<(ObjectId, ObjectId)>,
    /// The request's target prior (validated).
    pub prior: Option<TargetPrior>,
    /// In the current iteration, why each sink tried could not be moved
    /// (named by a detected failure).
    pub why_not: BTreeMap<ObjectId, String>,
    /// Per sink lifted out of view with nothing discovered: the signature
    /// of the space it hid then ([`behind_signature`]); while it is the
    /// same, MoveOrPlaceback lifts it after every other sink.
    pub looked: BTreeMap<ObjectId, u64>,
    request_seq: u64,
    /// Set while the task puts a held object down before it stops
    /// ([`Runner::put_down_before_stopping`]): a cancel no longer halts.
    stopping: bool,
    /// Map version of the latest plan request (what the next execution
    /// was planned against).
    planned_on: u64,
}

impl<'a, C: Cell + ?Sized> Runner<'a, C> {
    fn new(
        cell: &'a mut C,
        request: &TaskRequest,
        config: &PlannerConfig,
        algorithm: Algorithm,
        observer: Observer<'a>,
    ) -> Self {
        let seed = request.seed.unwrap_or(config.seed);
        let task_id = config
            .task_id
            .clone()
            .unwrap_or_else(|| format!("task-{seed}"));
        Runner {
            cell,
            cfg: config.clone(),
            algorithm,
            seed,
            time_limit_s: request.time_limit_s.unwrap_or(config.time_limit_s),
            tracker: Tracker::new(&task_id, algorithm, observer),
            task_id,
            target_spec: request.target.clone(),
            level: 0,
            iteration: 0,
            held: None,
            executed: 0,
            blocked_by_it: BTreeMap::new(),
            on_target: Vec::new(),
            target_needs: Vec::new(),
            blocking_spots: BTreeMap::new(),
            refused_picks: BTreeSet::new(),
            place_failed_at: BTreeMap::new(),
            opened_by: BTreeMap::new(),
            relevant: BTreeSet::new(),
            opening_tried: BTreeSet::new(),
            opening_now: Vec::new(),
            prior: request.prior.clone(),
            why_not: BTreeMap::new(),
            looked: BTreeMap::new(),
            request_seq: 0,
            stopping: false,
            planned_on: 0,
        }
    }

    /// Remembers the grasp-blocked-by edges of `graph`, where each blocker
    /// stands, and the target's stack (see [`Runner::keep_clear_of`]).
    pub fn note_graph(&mut self, scene: &Scene, graph: &DependencyGraph, target: Option<ObjectId>) {
        for e in &graph.edges {
            if e.relation == Relation::GraspBlockedBy {
                self.blocked_by_it.entry(e.to).or_default().insert(e.from);
                if let Some(at) = scene.xy_of(e.to) {
                    let spots = self.blocking_spots.entry(e.to).or_default();
                    let seen = spots
                        .iter()
                        .any(|s| (s[0] - at[0]).hypot(s[1] - at[1]) < 0.01);
                    if !seen && spots.len() < MAX_BLOCKING_SPOTS {
                        spots.push(at);
                    }
                }
            }
        }
        self.target_needs = target.map_or_else(Vec::new, |t| reached_from(graph, t));
        self.on_target = match target {
            Some(t) => graph
                .edges
                .iter()
                .filter(|e| e.relation == Relation::Below && e.from == t)
                .map(|e| e.to)
                .collect(),
            None => Vec::new(),
        };
    }

    /// Regions a new spot of `object` (footprint radius `reach`) keeps
    /// clear of (RC variants only; `keep_clear_m` 0 turns it off):
    /// - around the objects whose grasps it has blocked, the target and
    ///   what stands on it: a disc of `keep_clear_m + reach`, and the
    ///   corridor the arm reaches them through (`keep_clear_corridor_m`
    ///   towards `reach_origin_xy`, half as wide);
    /// - the spots where `object` itself stood while it blocked a grasp
    ///   (`keep_clear_m`, centre to centre);
    /// - the places its leaving opens for an object that fits nowhere now
    ///   ([`Runner::opened_by`]; the two footprint radii, centre to centre).
    pub fn keep_clear_of(&self, scene: &Scene, object: ObjectId, reach: f64) -> Vec<KeepClear> {
        let c = &self.cfg;
        if self.algorithm == Algorithm::Random || c.keep_clear_m <= 0.0 {
            return Vec::new();
        }
        let mut ids: BTreeSet<ObjectId> =
            self.blocked_by_it.get(&object).cloned().unwrap_or_default();
        ids.extend(scene.target);
        ids.extend(self.on_target.iter().copied());
        ids.remove(&object);
        let mut out = Vec::new();
        for at in ids.iter().filter_map(|&id| scene.xy_of(id)) {
            out.push(KeepClear::disc(at, c.keep_clear_m + reach));
            let (dx, dy) = (c.reach_origin_xy[0] - at[0], c.reach_origin_xy[1] - at[1]);
            let d = dx.hypot(dy);
            if c.keep_clear_corridor_m > 0.0 && d > 1e-9 {
                let t = c.keep_clear_corridor_m.min(d) / d;
                out.push(KeepClear {
                    a: at,
                    b: [at[0] + t * dx, at[1] + t * dy],
                    radius: 0.5 * c.keep_clear_m + reach,
                });
            }
        }
        if let Some(spots) = self.blocking_spots.get(&object) {
            out.extend(spots.iter().map(|&s| KeepClear::disc(s, c.keep_clear_m)));
        }
        if let Some(opened) = self.opened_by.get(&object) {
            out.extend(opened.iter().map(|&(at, r)| KeepClear::disc(at, r + reach)));
        }
        out
    }

    /// The objects a put-down of `object` keeps reachable
    /// ([`PlannerConfig::keep_reachable_max`]): [`Runner::target_needs`],
    /// then the objects whose grasps `object` has blocked; never `object`
    /// itself (RC variants only).
    pub fn keep_reachable_for(&self, object: ObjectId) -> Vec<ObjectId> {
        if self.algorithm == Algorithm::Random {
            return Vec::new();
        }
        let blocked = self.blocked_by_it.get(&object).into_iter().flatten();
        let mut out: Vec<ObjectId> = Vec::new();
        for &id in self.target_needs.iter().chain(blocked) {
            if out.len() >= self.cfg.keep_reachable_max {
                break;
            }
            if id != object && !out.contains(&id) {
                out.push(id);
            }
        }
        out
    }

    /// `order` with the sinks whose place failed within the last
    /// `place_failure_backoff` iterations moved to the end (in their
    /// order): a place that exhausted its budget is likely to again, and
    /// TryMoveOne waits for the slowest request of a batch. Nothing is
    /// dropped.
    pub fn after_recent_place_failures(&self, order: Vec<ObjectId>) -> Vec<ObjectId> {
        demote_recent(
            order,
            &self.place_failed_at,
            self.iteration,
            self.cfg.place_failure_backoff as u64,
        )
    }

    /// Adds why `object` could not be moved to this iteration's reasons
    /// (each distinct reason once, in order).
    pub fn note_why(&mut self, object: ObjectId, reason: impl Into<String>) {
        let reason = reason.into();
        let e = self.why_not.entry(object).or_default();
        if !e.split(", then ").any(|r| r == reason) {
            if !e.is_empty() {
                e.push_str(", then ");
            }
            e.push_str(&reason);
        }
    }

    /// The current resolution level.
    pub fn level(&self) -> Level {
        self.cfg.level(self.level)
    }

    /// Candidates planned at once.
    pub fn top_k(&self) -> usize {
        if self.cfg.top_k > 0 {
            self.cfg.top_k
        } else {
            self.cell.workers().max(1)
        }
    }

    /// Stops on cancellation, time limit or iteration cap.
    pub fn check_limits(&mut self) -> Result<(), Halt> {
        if self.cancel_requested() {
            return Err(Halt("cancelled".into()));
        }
        if self.tracker.charged_s() >= self.time_limit_s {
            return Err(Halt("time limit".into()));
        }
        if self.iteration > self.cfg.max_iterations {
            return Err(Halt(format!(
                "iteration limit ({})",
                self.cfg.max_iterations
            )));
        }
        Ok(())
    }

    /// True when the task was cancelled and is not already stopping.
    fn cancel_requested(&self) -> bool {
        !self.stopping && self.cell.cancelled()
    }

    /// When the task stops (cancelled, time limit, a failure) with an
    /// object in the gripper, puts it down (a new spot or where it came
    /// from, [`Runner::release_held`]) so the robot is left safe and the
    /// next task starts with an empty gripper. The reason it could not,
    /// if it could not.
    pub fn put_down_before_stopping(&mut self) -> Option<String> {
        let object = self.held.as_ref()?.object;
        self.stopping = true;
        self.tracker
            .event(&format!("stopping: putting down the held {object} first"));
        let done = self.sense().and_then(|scene| self.release_held(&scene));
        done.err().map(|h| h.0)
    }

    /// Starts the next outer-loop iteration.
    pub fn next_iteration(&mut self) -> Result<(), Halt> {
        self.iteration += 1;
        self.tracker.set_iteration(self.iteration);
        self.check_limits()
    }

    /// The target's model in `obs`' library.
    fn target_model(&self, obs: &Observation) -> Result<ModelId, Halt> {
        match &self.target_spec {
            TargetSpec::Model(m) => obs
                .library
                .get(*m)
                .map(|m| m.id)
                .ok_or_else(|| Halt(format!("target model {m} is not in the model library"))),
            TargetSpec::Name(n) => obs
                .library
                .by_name(n)
                .map(|m| m.id)
                .ok_or_else(|| Halt(format!("target model `{n}` is not in the model library"))),
        }
    }

    /// Senses (with retries), expands the map and updates the target status.
    pub fn sense(&mut self) -> Result<Scene, Halt> {
        self.tracker.phase(Phase::Sensing, "sensing");
        let mut attempt = 0;
        let obs = loop {
            if self.cancel_requested() {
                return Err(Halt("cancelled".into()));
            }
            match self.cell.sense() {
                Ok(o) => break o,
                Err(CellError::Cancelled) => return Err(Halt("cancelled".into())),
                Err(e) if attempt < self.cfg.sense_retries => {
                    attempt += 1;
                    self.tracker
                        .event(&format!("sensing failed, retrying: {e}"));
                }
                Err(e) => return Err(e.into()),
            }
        };
        let states = obs
            .map
            .expand()
            .map_err(|e| Halt(format!("unusable voxel map: {e}")))?;
        let target_model = self.target_model(&obs)?;
        let target = find_target(&obs.objects, target_model);
        if let Some(t) = target {
            self.tracker
                .set_target(TargetStatus::Discovered { object: t });
        }
        if obs.joints.held.is_none() {
            self.held = None;
        }
        Ok(Scene {
            obs,
            states,
            target_model,
            target,
        })
    }

    /// A plan request against `obs`.
    pub fn request(
        &mut self,
        obs: &Observation,
        start: Vec<f64>,
        held: Option<HeldObject>,
        goal: PlanGoal,
        seed: u64,
    ) -> PlanRequest {
        self.request_seq += 1;
        self.planned_on = obs.map.version;
        PlanRequest {
            request_id: self.request_seq,
            map_version: obs.map.version,
            objects_version: obs.objects.version,
            start,
            held,
            resolution: self.level().resolution,
            seed,
            budget_ms: self.cfg.plan_budget_ms,
            strict_unseen: goal_object(&goal).is_some_and(|o| self.refused_picks.contains(&o)),
            goal,
        }
    }

    /// A derived seed at the current iteration.
    pub fn seed_for(&self, purpose: Purpose, object: ObjectId, attempt: u64) -> u64 {
        seeds::derive(self.seed, purpose, self.iteration, object.0 as u64, attempt)
    }

    /// Plans a batch; requests refused with `StaleMap` by a worker that has
    /// not received their map yet are re-sent a few times (same request,
    /// same seed); a worker already past it never will. Planning wall
    /// time is accounted.
    pub fn plan_batch(&mut self, requests: Vec<PlanRequest>) -> Vec<Result<PlanReply, CellError>> {
        if requests.is_empty() {
            return vec![];
        }
        let t0 = Instant::now();
        let mut replies = self.cell.plan(requests.clone());
        replies.resize_with(requests.len(), || Err(CellError::Plan("no reply".into())));
        for retry in 0..self.cfg.stale_retries {
            let stale: Vec<usize> = replies
                .iter()
                .enumerate()
                .filter(|(_, r)| {
                    matches!(
                        r,
                        Ok(PlanReply {
                            outcome: PlanOutcome::Failed(PlanFailure::StaleMap { requested, latest }),
                            ..
                        }) if latest < requested
                    )
                })
                .map(|(i, _)| i)
                .collect();
            if stale.is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50 * (retry as u64 + 1)));
            let again = self
                .cell
                .plan(stale.iter().map(|&i| requests[i].clone()).collect());
            for (&i, r) in stale.iter().zip(again) {
                replies[i] = r;
            }
        }
        self.tracker.add_planning(t0.elapsed().as_secs_f64());
        replies
    }

    /// Grasp checks for every recognised object, in one batch.
    pub fn grasp_checks(&mut self, scene: &Scene) -> BTreeMap<ObjectId, GraspReport> {
        let mut ids: Vec<ObjectId> = scene
            .obs
            .objects
            .objects
            .iter()
            .filter(|o| shape_of(o, &scene.obs.library).is_some())
            .map(|o| o.id)
            .collect();
        ids.sort();
        ids.dedup();
        let start = scene.obs.joints.positions.clone();
        let reqs: Vec<PlanRequest> = ids
            .iter()
            .map(|&o| {
                let seed = self.seed_for(Purpose::GraspCheck, o, 0);
                self.request(
                    &scene.obs,
                    start.clone(),
                    None,
                    PlanGoal::GraspCheck { object: o },
                    seed,
                )
            })
            .collect();
        let replies = self.plan_batch(reqs);
        let mut out = BTreeMap::new();
        for (o, r) in ids.into_iter().zip(replies) {
            match r {
                Ok(reply) => {
                    tracing::debug!("grasp check of {o}: {:?}", reply.outcome);
                    if let Some(rep) = graph::grasp_report(&reply.outcome, o) {
                        out.insert(o, rep);
                    }
                }
                Err(e) => tracing::warn!("grasp check of {o} failed: {e}"),
            }
        }
        out
    }

    /// How `object` is placed at the current resolution: its shape (the
    /// held object's when it is not in the scene), the sampling's
    /// parameters, and its footprint radius (m); `None` without a shape.
    pub fn placement_setup(
        &self,
        scene: &Scene,
        object: ObjectId,
        uniform: bool,
    ) -> Option<(rummage_msgs::Shape, PlacementParams, f64)> {
        let known = self
            .held
            .as_ref()
            .filter(|h| h.object == object)
            .and_then(|h| h.shape);
        let shape = scene
            .obs
            .objects
            .objects
            .iter()
            .find(|o| o.id == object)
            .and_then(|o| shape_of(o, &scene.obs.library))
            .or(known)?;
        let lvl = self.level();
        let grid = &scene.obs.map.grid;
        let yaw_steps = match shape {
            rummage_msgs::Shape::Box { .. } => lvl.box_yaw_steps,
            rummage_msgs::Shape::Cylinder { .. } => lvl.cylinder_yaw_steps,
        };
        let params = PlacementParams {
            yaw_steps,
            padding: self.cfg.footprint_padding,
            stride: lvl.stride,
            temperature: if uniform {
                f64::INFINITY
            } else {
                self.cfg.shadow_temperature
            },
            max_candidates: self.cfg.max_place_candidates.max(1),
            pool: self.cfg.shadow_pool,
            // RAND-ACT stays the paper's: it never re-stacks.
            allow_restacking: self.cfg.allow_restacking && self.algorithm != Algorithm::Random,
            table_z: self.cfg.table_z.unwrap_or(grid.origin[2]),
            unseen_weight: if uniform || self.algorithm == Algorithm::Random {
                0.0
            } else {
                self.cfg.unseen_shadow_weight
            },
            compact_weight: if uniform || self.algorithm == Algorithm::Random {
                0.0
            } else {
                self.cfg.compact_weight
            },
            restack_last: self.algorithm != Algorithm::Random,
            // RAND-ACT keeps the one padding it samples with.
            tight_padding: Some(self.cfg.tight_padding)
                .filter(|&t| t < self.cfg.footprint_padding && self.algorithm != Algorithm::Random),
            region: self.cfg.place_bounds(),
            spread_cell: if uniform || self.algorithm == Algorithm::Random {
                0.0
            } else {
                self.cfg.place_spread_m
            },
            spread_per_cell: self.cfg.place_per_cell,
            reach: (self.algorithm != Algorithm::Random).then_some((
                self.cfg.reach_origin_xy,
                self.cfg.place_reach_m[0],
                self.cfg.place_reach_m[1],
            )),
        };
        // Centre to centre: the clearance plus the moved object's reach.
        let reach = match shape {
            rummage_msgs::Shape::Box { size } => 0.5 * size[0].hypot(size[1]),
            rummage_msgs::Shape::Cylinder { radius, .. } => radius,
        };
        Some((shape, params, reach))
    }

    /// Placement candidates for `object` in `scene` (best first, at most the
    /// configured number); `uniform` ignores the shadow bias (the random
    /// baseline). Never on the target when re-stacking.
    pub fn placements(
        &self,
        scene: &Scene,
        object: ObjectId,
        attempt: u64,
        uniform: bool,
    ) -> Vec<Pose> {
        let Some((shape, params, reach)) = self.placement_setup(scene, object, uniform) else {
            return vec![];
        };
        let grid = &scene.obs.map.grid;
        let keep_clear = self.keep_clear_of(scene, object, reach);
        let ps = PlacementScene {
            grid,
            states: &scene.states,
            objects: &scene.obs.objects,
            library: &scene.obs.library,
            camera: scene.obs.camera.pose.position,
            keep_clear: &keep_clear,
        };
        // Never on the target, what stands on it, or a sink the target
        // depends on (stacking on it would make it wait for this object).
        let mut no_support: Vec<ObjectId> = scene.target.into_iter().collect();
        no_support.extend(self.on_target.iter().copied());
        no_support.extend(self.relevant.iter().copied());
        let mut rng = seeds::rng(
            self.seed,
            Purpose::Placement,
            self.iteration,
            object.0 as u64,
            attempt,
        );
        let mut out = placement::sample(&ps, object, &no_support, &shape, &params, &mut rng);
        if self.cfg.avoid_current_spot {
            let own = placement::own_columns(grid, &scene.states, object);
            out.retain(|p| !placement::overlaps(&own, &shape, p, grid.resolution));
        }
        if tracing::enabled!(tracing::Level::DEBUG) {
            let kept = |p: &placement::Placement| {
                keep_clear
                    .iter()
                    .any(|k| k.contains(p.pose.position[0], p.pose.position[1]))
            };
            tracing::debug!(
                "placements of {object}: {} candidates, {} in kept-clear regions ({} regions)",
                out.len(),
                out.iter().filter(|p| kept(p)).count(),
                keep_clear.len()
            );
        }
        out.into_iter().map(|p| p.pose).collect()
    }

    /// The pick plan in a reply, or why there is none.
    pub fn pick_plan(reply: &Result<PlanReply, CellError>) -> Result<PickPlan, String> {
        let r = reply.as_ref().map_err(|e| e.to_string())?;
        match &r.outcome {
            PlanOutcome::Planned(PlanSuccess {
                trajectory,
                grasp: Some(grasp),
                ..
            }) if !trajectory.points.is_empty() => Ok(PickPlan {
                trajectory: trajectory.clone(),
                grasp: *grasp,
                planning_s: r.planning_ms / 1000.0,
            }),
            PlanOutcome::Planned(_) => Err("pick plan without grasp or trajectory".into()),
            PlanOutcome::Failed(f) => Err(failure_text(f)),
        }
    }

    /// The trajectory (and chosen placement index) in a reply, or why there is none.
    pub fn motion_plan(
        reply: &Result<PlanReply, CellError>,
    ) -> Result<(JointTrajectory, Option<u32>, f64), String> {
        let r = reply.as_ref().map_err(|e| e.to_string())?;
        match &r.outcome {
            PlanOutcome::Planned(s) if !s.trajectory.points.is_empty() => Ok((
                s.trajectory.clone(),
                s.placement_index,
                r.planning_ms / 1000.0,
            )),
            PlanOutcome::Planned(_) => Err("empty trajectory".into()),
            PlanOutcome::Failed(f) => Err(failure_text(f)),
        }
    }

    /// Planning time of a reply (s), 0 on transport errors.
    pub fn planning_s(reply: &Result<PlanReply, CellError>) -> f64 {
        reply.as_ref().map_or(0.0, |r| r.planning_ms / 1000.0)
    }

    /// Executes the action logged at `index` (retrying lost replies with
    /// the same id), updating the record.
    /// Limits are not checked here: a pick is always followed by its place.
    pub fn execute(
        &mut self,
        index: u32,
        kind: ActionKind,
        object: Option<ObjectId>,
        trajectory: JointTrajectory,
    ) -> Result<Exec, Halt> {
        let description = self
            .tracker
            .state()
            .actions
            .get(index as usize)
            .map(|r| r.description.clone())
            .unwrap_or_default();
        let request = ExecuteRequest {
            action_id: action_id(&self.task_id, self.iteration, index, kind, object),
            description,
            trajectory,
            map_version: self.planned_on,
        };
        let mut attempt = 0;
        let reply = loop {
            let t0 = Instant::now();
            let r = self.cell.execute(request.clone());
            match r {
                Ok(reply) => {
                    self.tracker.add_execution(t0.elapsed(), reply.execution_s);
                    break reply;
                }
                Err(CellError::Cancelled) => return Err(Halt("cancelled".into())),
                Err(e) if attempt < self.cfg.execute_retries => {
                    self.tracker.add_execution(t0.elapsed(), 0.0);
                    attempt += 1;
                    self.tracker.event(&format!(
                        "execute reply lost, retrying {}: {e}",
                        request.action_id
                    ));
                }
                Err(e) => {
                    self.tracker.update(
                        index,
                        ActionOutcome::Failed {
                            reason: e.to_string(),
                        },
                        0.0,
                    );
                    return Err(e.into());
                }
            }
        };
        Ok(match reply.outcome.clone() {
            ExecuteOutcome::Executed => {
                self.executed += 1;
                self.tracker
                    .update(index, ActionOutcome::Executed, reply.execution_s);
                Exec::Done
            }
            ExecuteOutcome::Refused { reason } => {
                if let (ActionKind::Pick | ActionKind::Retrieve, Some(o)) = (kind, object) {
                    // The true world disagrees with the plan: later plans
                    // for it grant no allowance of unseen space.
                    self.refused_picks.insert(o);
                }
                self.tracker
                    .update(index, ActionOutcome::Refused { reason }, reply.execution_s);
                Exec::Refused
            }
            ExecuteOutcome::Failed { reason } => {
                self.tracker
                    .update(index, ActionOutcome::Failed { reason }, reply.execution_s);
                Exec::Broken
            }
        })
    }

    /// Puts down the held object (new placements, its origin last).
    /// Failing to put it down stops the task: nothing else is safe to do.
    pub fn release_held(&mut self, scene: &Scene) -> Result<(), Halt> {
        let Some(held) = self.held.clone() else {
            return Err(Halt(format!(
                "the robot holds {} which the planner did not pick",
                scene
                    .obs
                    .joints
                    .held
                    .map_or("an object".to_string(), |o| o.to_string())
            )));
        };
        let mut candidates = self.placements(scene, held.object, u64::MAX, false);
        candidates.truncate(self.cfg.max_place_candidates.saturating_sub(1));
        candidates.push(held.origin);
        let seed = self.seed_for(Purpose::Place, held.object, u64::MAX);
        let req = self.request(
            &scene.obs,
            scene.obs.joints.positions.clone(),
            Some(HeldObject {
                object: held.object,
                tool_to_object: held.tool_to_object,
                shape: held.shape,
            }),
            PlanGoal::Place {
                object: held.object,
                candidates: candidates.clone(),
                keep_reachable: vec![],
            },
            seed,
        );
        let reply = self
            .plan_batch(vec![req])
            .pop()
            .unwrap_or(Err(CellError::Plan("no reply".into())));
        match Self::motion_plan(&reply) {
            Ok((traj, idx, planning_s)) => {
                let i = idx.map_or(0, |i| i as usize).min(candidates.len() - 1);
                let kind = if i + 1 == candidates.len() {
                    ActionKind::PlaceBack
                } else {
                    ActionKind::Place
                };
                let rec = self.tracker.record(
                    kind,
                    Some(held.object),
                    ActionOutcome::Planned,
                    planning_s,
                    format!(
                        "put down held {} at {}",
                        held.object,
                        pose_text(&candidates[i])
                    ),
                );
                match self.execute(rec, kind, Some(held.object), traj)? {
                    Exec::Done => {
                        self.held = None;
                        Ok(())
                    }
                    // Refused: nothing moved, so the way back still starts here.
                    Exec::Refused if self.retrace(scene, &held)? => Ok(()),
                    Exec::Refused | Exec::Broken => Err(Halt(format!(
                        "cannot put down the held object {}",
                        held.object
                    ))),
                }
            }
            Err(reason) => {
                self.tracker.record(
                    ActionKind::Place,
                    Some(held.object),
                    ActionOutcome::Failed {
                        reason: reason.clone(),
                    },
                    Self::planning_s(&reply),
                    format!("put down held {}", held.object),
                );
                if self.retrace(scene, &held)? {
                    return Ok(());
                }
                Err(Halt(format!(
                    "cannot put down the held object {}: {reason}",
                    held.object
                )))
            }
        }
    }

    /// Puts `held` back where it was by running its executed pick and lift
    /// backwards ([`crate::way_back`]), when the robot has not moved since.
    /// True when it is back.
    fn retrace(&mut self, scene: &Scene, held: &Held) -> Result<bool, Halt> {
        let Some(back) = held
            .way_back
            .as_ref()
            .filter(|t| crate::way_back::starts_at(t, &scene.obs.joints.positions))
        else {
            return Ok(false);
        };
        let rec = self.tracker.record(
            ActionKind::PlaceBack,
            Some(held.object),
            ActionOutcome::Planned,
            0.0,
            format!(
                "put {} back at {} by retracing its pick",
                held.object,
                pose_text(&held.origin)
            ),
        );
        match self.execute(rec, ActionKind::PlaceBack, Some(held.object), back.clone())? {
            Exec::Done => {
                self.held = None;
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    /// Tries to retrieve the discovered target `t`.
    pub fn retrieve(&mut self, scene: &Scene, t: ObjectId) -> Result<RetrieveResult, Halt> {
        self.tracker
            .phase(Phase::Retrieving, &format!("retrieving the target {t}"));
        let seed = self.seed_for(Purpose::Retrieve, t, self.level as u64);
        let req = self.request(
            &scene.obs,
            scene.obs.joints.positions.clone(),
            None,
            PlanGoal::Retrieve { object: t },
            seed,
        );
        let reply = self
            .plan_batch(vec![req])
            .pop()
            .unwrap_or(Err(CellError::Plan("no reply".into())));
        match Self::motion_plan(&reply) {
            Ok((traj, _, planning_s)) => {
                let rec = self.tracker.record(
                    ActionKind::Retrieve,
                    Some(t),
                    ActionOutcome::Planned,
                    planning_s,
                    format!("retrieve the target {t}"),
                );
                Ok(
                    match self.execute(rec, ActionKind::Retrieve, Some(t), traj)? {
                        Exec::Done => {
                            self.tracker.set_target(TargetStatus::Retrieved);
                            RetrieveResult::Retrieved
                        }
                        Exec::Refused => RetrieveResult::NotPossible,
                        Exec::Broken => RetrieveResult::Disturbed,
                    },
                )
            }
            Err(reason) => {
                self.tracker.record(
                    ActionKind::Retrieve,
                    Some(t),
                    ActionOutcome::Failed { reason },
                    Self::planning_s(&reply),
                    format!("retrieve the target {t}"),
                );
                Ok(RetrieveResult::NotPossible)
            }
        }
    }
}

#[cfg(test)]
mod demote_tests {
    use super::*;

    #[test]
    fn recent_place_failures_go_last_in_order_and_expire() {
        let ids = |v: &[u32]| v.iter().map(|&i| ObjectId(i)).collect::<Vec<_>>();
        let failed: BTreeMap<ObjectId, u64> = [(ObjectId(2), 5), (ObjectId(4), 3)].into();
        let order = ids(&[1, 2, 3, 4, 5]);
        // Iteration 6: 2 failed 1 ago, 4 failed 3 ago (past a backoff of 2).
        assert_eq!(
            demote_recent(order.clone(), &failed, 6, 2),
            ids(&[1, 3, 4, 5, 2])
        );
        assert_eq!(
            demote_recent(order.clone(), &failed, 6, 3),
            ids(&[1, 3, 5, 2, 4])
        );
        assert_eq!(demote_recent(order.clone(), &failed, 8, 2), order);
        assert_eq!(demote_recent(order.clone(), &failed, 6, 0), order);
    }

    #[test]
    fn behind_signature_names_the_hidden_voxels_not_the_set_numbering() {
        let (x, y) = (ObjectId(1), ObjectId(2));
        let occ = |direct, set| VoxelState::Occluded { direct, set };
        let a = [occ(x, 0), VoxelState::Free, occ(y, 1), occ(x, 1)];
        // The map renumbered its occluder sets (something moved elsewhere).
        let renumbered = [occ(x, 3), VoxelState::Free, occ(y, 0), occ(x, 2)];
        assert_eq!(behind_signature(&a, x), behind_signature(&renumbered, x));
        // A voxel y hid is hidden by x now (y left): x hides more.
        let more = [occ(x, 0), VoxelState::Free, occ(x, 1), occ(x, 1)];
        assert_ne!(behind_signature(&a, x), behind_signature(&more, x));
        // Seen free now: x hides less.
        let less = [VoxelState::Free, VoxelState::Free, occ(y, 1), occ(x, 1)];
        assert_ne!(behind_signature(&a, x), behind_signature(&less, x));
    }
}

#[cfg(test)]
mod keep_tests;
