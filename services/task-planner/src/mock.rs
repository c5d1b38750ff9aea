//! A scripted tiny world implementing [`Cell`], for unit tests.
//!
//! Rules: an object is pickable when nothing rests on it and no configured
//! blocker is still at its initial spot; places succeed at the first
//! candidate that overlaps no other object (unless configured to fail);
//! executing moves objects; an occlusion region hides what is inside it
//! while its occluder stays at its initial spot. Safety violations (picking
//! from under a stack, placing into unseen space, acting on a stale plan)
//! are recorded, and every test asserts there are none.

use crate::cell::{CameraModel, Cell, CellError, Observation};
use crate::gridworld::{
    aabb, fill_box, planned, scripted_grasp, scripted_joints, token_trajectory,
};
use rummage_geom::{CameraIntrinsics, GridSpec, Pose, Shape};
use rummage_msgs::map::{StackVolume, VoxelMap, VoxelState};
use rummage_msgs::motion::{
    BlockCount, GraspReport, PlanFailure, PlanGoal, PlanOutcome, PlanReply, PlanRequest,
};
use rummage_msgs::objects::{
    ModelLibrary, ObjectModel, ObjectStatus, PerceivedObject, PerceivedObjects, TARGET_MODEL_NAME,
};
use rummage_msgs::robot::{
    ExecuteOutcome, ExecuteReply, ExecuteRequest, JointState, JointTrajectory,
};
use rummage_msgs::{ModelId, ObjectId};
use std::collections::{BTreeMap, BTreeSet};

/// A box object of the mock world.
#[derive(Clone, Debug)]
pub struct MockObject {
    pub id: ObjectId,
    pub model: ModelId,
    pub pose: Pose,
    pub initial: Pose,
}

/// A voxel box hidden while `by` stays put (`None`: hidden forever).
#[derive(Clone, Debug)]
pub struct Region {
    pub by: Option<ObjectId>,
    pub min: [f64; 3],
    pub max: [f64; 3],
}

#[derive(Clone, Debug)]
enum Effect {
    Pick(ObjectId),
    Place(ObjectId, Pose),
    MoveOut(ObjectId),
    Retrieve(ObjectId),
}

/// The mock cell.
pub struct MockCell {
    pub library: ModelLibrary,
    pub objects: Vec<MockObject>,
    pub grid: GridSpec,
    pub regions: Vec<Region>,
    /// `(a, b)`: a's grasps are blocked by b while b is at its initial spot.
    pub blocks: Vec<(ObjectId, ObjectId)>,
    /// `(a, b)`: a's grasps are blocked by b wherever b stands (every spot
    /// b can be put down on lies in a's approach).
    pub blocks_anywhere: Vec<(ObjectId, ObjectId)>,
    /// Every non-object voxel is unknown (no free placement anywhere).
    pub unknown_space: bool,
    pub place_fails: bool,
    /// Pick plans fail when `seed % m == 0` (a flaky planner).
    pub pick_fail_mod: Option<u64>,
    /// Place plans fail when `seed % m == 0`.
    pub place_fail_mod: Option<u64>,
    pub workers: usize,
    /// Picks of these objects are refused at execution unless planned
    /// with `strict_unseen` (a finger would enter a hidden object).
    pub refuse_loose_picks: BTreeSet<ObjectId>,
    /// Tokens of trajectories the robot refuses.
    refused_tokens: BTreeSet<u64>,
    pub exec_time_s: f64,
    /// The task is cancelled once this many actions have run.
    pub cancel_after: Option<usize>,
    /// Direct occlusion each stack member adds besides its regions
    /// (default 10 voxels; 0 = an object that hides nothing).
    pub self_volume: u32,
    pub held: Option<ObjectId>,
    pub out_of_view: bool,
    pub retrieved: Option<ObjectId>,
    pub known: BTreeSet<ObjectId>,
    pub executed: Vec<(String, String)>,
    pub plan_log: Vec<(u64, String)>,
    pub violations: Vec<String>,
    version: u64,
    token: u64,
    pending: BTreeMap<u64, (u64, Effect)>,
    results: BTreeMap<String, ExecuteReply>,
}

pub const TABLE_Z: f64 = 0.90;

impl MockCell {
    /// An empty world on the paper's workspace: models `target` (0),
    /// `cube` (1), `wall` (2), `slab` (3).
    pub fn new() -> Self {
        let m = |id: u32, name: &str, size: [f64; 3]| ObjectModel {
            id: ModelId(id),
            name: name.into(),
            shape: Shape::Box { size },
            color: [id as u8 * 40, 0, 0],
        };
        MockCell {
            library: ModelLibrary {
                models: vec![
                    m(0, TARGET_MODEL_NAME, [0.03, 0.03, 0.06]),
                    m(1, "cube", [0.04, 0.04, 0.06]),
                    m(2, "wall", [0.03, 0.15, 0.15]),
                    m(3, "slab", [0.06, 0.06, 0.03]),
                ],
            },
            objects: vec![],
            grid: GridSpec::covering([0.67, -0.35, 0.90], [1.07, 0.35, 1.20], 0.01).unwrap(),
            regions: vec![],
            blocks: vec![],
            blocks_anywhere: vec![],
            unknown_space: false,
            place_fails: false,
            pick_fail_mod: None,
            place_fail_mod: None,
            workers: 1,
            exec_time_s: 1.0,
            cancel_after: None,
            self_volume: 10,
            held: None,
            out_of_view: false,
            retrieved: None,
            known: BTreeSet::new(),
            executed: vec![],
            plan_log: vec![],
            violations: vec![],
            version: 0,
            token: 0,
            pending: BTreeMap::new(),
            results: BTreeMap::new(),
            refuse_loose_picks: BTreeSet::new(),
            refused_tokens: BTreeSet::new(),
        }
    }

    /// Adds an object of `model` resting at `(x, y)` on `z_base`, yaw 0.
    pub fn add(&mut self, id: u32, model: u32, x: f64, y: f64, z_base: f64) -> &mut Self {
        let h = self.shape(ModelId(model)).height();
        let pose = Pose::from_xyz_yaw([x, y, z_base + h / 2.0], 0.0);
        self.objects.push(MockObject {
            id: ObjectId(id),
            model: ModelId(model),
            pose,
            initial: pose,
        });
        self
    }

    /// The top of object `id`.
    pub fn top(&self, id: u32) -> f64 {
        let o = self.obj(ObjectId(id)).unwrap();
        o.pose.position[2] + self.shape(o.model).height() / 2.0
    }

    fn shape(&self, m: ModelId) -> Shape {
        self.library.get(m).unwrap().shape
    }

    fn obj(&self, id: ObjectId) -> Option<&MockObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    fn aabb(&self, o: &MockObject) -> ([f64; 3], [f64; 3]) {
        aabb(&self.shape(o.model), &o.pose)
    }

    fn at_initial(&self, id: ObjectId) -> bool {
        self.held != Some(id)
            && self.retrieved != Some(id)
            && self.obj(id).is_some_and(|o| {
                let d: f64 = (0..3)
                    .map(|k| (o.pose.position[k] - o.initial.position[k]).powi(2))
                    .sum();
                d.sqrt() < 0.01
            })
    }

    fn on_table(&self, id: ObjectId) -> bool {
        self.held != Some(id) && self.retrieved != Some(id)
    }

    fn region_active(&self, r: &Region) -> bool {
        r.by.is_none_or(|b| self.at_initial(b))
    }

    fn visible(&self, o: &MockObject) -> bool {
        let c = o.pose.position;
        !self
            .regions
            .iter()
            .any(|r| self.region_active(r) && (0..3).all(|k| c[k] >= r.min[k] && c[k] <= r.max[k]))
    }

    /// Objects resting on `id` (bottom within 3 mm of its top, xy overlap).
    fn above(&self, id: ObjectId) -> Vec<ObjectId> {
        let Some(o) = self.obj(id) else { return vec![] };
        let (amin, amax) = self.aabb(o);
        self.objects
            .iter()
            .filter(|b| b.id != id && self.on_table(b.id))
            .filter(|b| {
                let (bmin, bmax) = self.aabb(b);
                (bmin[2] - amax[2]).abs() < 0.003
                    && bmin[0] < amax[0]
                    && bmax[0] > amin[0]
                    && bmin[1] < amax[1]
                    && bmax[1] > amin[1]
            })
            .map(|b| b.id)
            .collect()
    }

    fn blockers(&self, id: ObjectId) -> Vec<ObjectId> {
        let mut b = self.above(id);
        for &(a, by) in &self.blocks {
            if a == id && self.at_initial(by) && !b.contains(&by) {
                b.push(by);
            }
        }
        for &(a, by) in &self.blocks_anywhere {
            let standing = self.held != Some(by) && self.retrieved != Some(by);
            if a == id && standing && !b.contains(&by) {
                b.push(by);
            }
        }
        b
    }

    fn report(&self, id: ObjectId) -> GraspReport {
        let blockers = self.blockers(id);
        GraspReport {
            object: id,
            total: 8,
            with_ik: 8,
            feasible: if blockers.is_empty() { 8 } else { 0 },
            blocked_by: blockers
                .iter()
                .map(|&b| BlockCount {
                    object: b,
                    grasps: 4,
                })
                .collect(),
            blocked_by_environment: 0,
        }
    }

    fn traj(
        &mut self,
        start: &[f64],
        effect: Effect,
        attach: Option<ObjectId>,
        detach: Option<ObjectId>,
    ) -> JointTrajectory {
        self.token += 1;
        self.pending.insert(self.token, (self.version, effect));
        token_trajectory(start.to_vec(), self.token, attach, detach)
    }

    fn place_ok(&self, object: ObjectId, pose: &Pose) -> bool {
        let Some(o) = self.obj(object) else {
            return false;
        };
        let moved = MockObject {
            pose: *pose,
            ..o.clone()
        };
        let (amin, amax) = self.aabb(&moved);
        let g = self.grid.max_corner();
        if (0..2).any(|k| amin[k] < self.grid.origin[k] - 1e-9 || amax[k] > g[k] + 1e-9) {
            return false;
        }
        self.objects
            .iter()
            .filter(|b| b.id != object && self.on_table(b.id))
            .all(|b| {
                let (bmin, bmax) = self.aabb(b);
                (0..3).any(|k| amin[k] >= bmax[k] - 1e-6 || bmin[k] >= amax[k] - 1e-6)
            })
    }

    fn plan_one(&mut self, r: &PlanRequest) -> PlanOutcome {
        if r.map_version != self.version {
            return PlanOutcome::Failed(PlanFailure::StaleMap {
                requested: r.map_version,
                latest: self.version,
            });
        }
        match &r.goal {
            PlanGoal::GraspCheck { object } => {
                let rep = self.report(*object);
                if rep.feasible > 0 {
                    planned(JointTrajectory::default(), None, None, Some(rep))
                } else {
                    PlanOutcome::Failed(PlanFailure::AllGraspsInCollision { report: rep })
                }
            }
            PlanGoal::Pick { object } | PlanGoal::Retrieve { object } => {
                if self.obj(*object).is_none() || !self.on_table(*object) {
                    return PlanOutcome::Failed(PlanFailure::UnknownObject { object: *object });
                }
                let rep = self.report(*object);
                if rep.feasible == 0 {
                    return PlanOutcome::Failed(PlanFailure::AllGraspsInCollision { report: rep });
                }
                if self.pick_fail_mod.is_some_and(|m| r.seed % m == 0) {
                    return PlanOutcome::Failed(PlanFailure::NoPath {
                        detail: "flaky".into(),
                    });
                }
                let retrieve = matches!(r.goal, PlanGoal::Retrieve { .. });
                let effect = if retrieve {
                    Effect::Retrieve(*object)
                } else {
                    Effect::Pick(*object)
                };
                let t = self.traj(&r.start, effect, Some(*object), None);
                if self.refuse_loose_picks.contains(object) && !r.strict_unseen {
                    self.refused_tokens.insert(self.token);
                }
                planned(t, Some(scripted_grasp()), None, Some(rep))
            }
            PlanGoal::Place {
                object, candidates, ..
            } => {
                if r.held.map(|h| h.object) != Some(*object) {
                    return PlanOutcome::Failed(PlanFailure::BadRequest {
                        reason: "place without holding the object".into(),
                    });
                }
                if self.place_fails || self.place_fail_mod.is_some_and(|m| r.seed % m == 0) {
                    return PlanOutcome::Failed(PlanFailure::PlacementInfeasible {
                        tried: candidates.len() as u32,
                    });
                }
                match candidates.iter().position(|p| self.place_ok(*object, p)) {
                    Some(i) => {
                        let t = self.traj(
                            &r.start,
                            Effect::Place(*object, candidates[i]),
                            None,
                            Some(*object),
                        );
                        planned(t, None, Some(i as u32), None)
                    }
                    None => PlanOutcome::Failed(PlanFailure::PlacementInfeasible {
                        tried: candidates.len() as u32,
                    }),
                }
            }
            PlanGoal::MoveOutOfView { object } => {
                let t = self.traj(&r.start, Effect::MoveOut(*object), None, None);
                planned(t, None, None, None)
            }
            PlanGoal::Home => PlanOutcome::Failed(PlanFailure::BadRequest {
                reason: "home not scripted".into(),
            }),
        }
    }

    fn states(&self) -> Vec<VoxelState> {
        let g = self.grid;
        let base = if self.unknown_space {
            VoxelState::Unknown
        } else {
            VoxelState::Free
        };
        let mut states = vec![base; g.len()];
        let fill = |min: [f64; 3], max: [f64; 3], s: VoxelState, states: &mut Vec<VoxelState>| {
            fill_box(&g, states, min, max, s)
        };
        for (n, r) in self.regions.iter().enumerate() {
            if self.region_active(r) {
                let direct = r.by.unwrap_or(ObjectId(u32::MAX - 1));
                fill(
                    r.min,
                    r.max,
                    VoxelState::Occluded {
                        direct,
                        set: n as u32,
                    },
                    &mut states,
                );
            }
        }
        for o in &self.objects {
            if self.known.contains(&o.id) && self.on_table(o.id) {
                let (min, max) = self.aabb(o);
                // Shrink by a hair so touching objects do not share voxels.
                let e = 1e-4;
                fill(
                    [min[0] + e, min[1] + e, min[2] + e],
                    [max[0] - e, max[1] - e, max[2] - e],
                    VoxelState::Occupied(o.id),
                    &mut states,
                );
            }
        }
        states
    }

    fn stacks(&self) -> Vec<StackVolume> {
        let mut out = vec![];
        for o in &self.objects {
            if !self.known.contains(&o.id) || !self.on_table(o.id) {
                continue;
            }
            let (min, _) = self.aabb(o);
            if min[2] > TABLE_Z + 0.003 {
                continue;
            }
            let mut members = vec![o.id];
            let mut i = 0;
            while i < members.len() {
                for a in self.above(members[i]) {
                    if !members.contains(&a) {
                        members.push(a);
                    }
                }
                i += 1;
            }
            let mut direct = self.self_volume * members.len() as u32;
            for r in &self.regions {
                if r.by.is_some_and(|b| members.contains(&b)) && self.region_active(r) {
                    let v: f64 = (0..3).map(|k| r.max[k] - r.min[k]).product();
                    direct += (v / 1e-6) as u32;
                }
            }
            out.push(StackVolume {
                base: o.id,
                members,
                direct,
            });
        }
        out
    }

    fn joints(&self) -> JointState {
        scripted_joints(self.version, self.held)
    }
}

impl Cell for MockCell {
    fn sense(&mut self) -> Result<Observation, CellError> {
        self.version += 1;
        let mut discovered = vec![];
        for o in &self.objects {
            if self.retrieved != Some(o.id) && !self.known.contains(&o.id) && self.visible(o) {
                discovered.push(o.id);
            }
        }
        self.known.extend(discovered.iter().copied());
        let perceived = self
            .objects
            .iter()
            .filter(|o| self.known.contains(&o.id) && self.retrieved != Some(o.id))
            .map(|o| {
                let mut pose = o.pose;
                if self.held == Some(o.id) {
                    pose.position[2] += 0.5;
                }
                PerceivedObject {
                    id: o.id,
                    model: Some(o.model),
                    pose,
                    confidence: 1.0,
                    visible_fraction: 1.0,
                    status: ObjectStatus::Recognised,
                    points: vec![],
                    last_seen_seq: self.version,
                }
            })
            .collect();
        let states = self.states();
        Ok(Observation {
            library: self.library.clone(),
            objects: PerceivedObjects {
                version: self.version,
                frame_seq: self.version,
                objects: perceived,
                discovered,
            },
            map: VoxelMap {
                version: self.version,
                frame_seq: self.version,
                objects_version: self.version,
                grid: self.grid,
                runs: VoxelMap::encode_runs(&states),
                occluder_sets: self
                    .regions
                    .iter()
                    .map(|r| r.by.into_iter().collect())
                    .collect(),
                volumes: vec![],
                stacks: self.stacks(),
                camera_eye: None,
            },
            joints: self.joints(),
            camera: CameraModel {
                intrinsics: CameraIntrinsics::from_fov(320, 320, 100f64.to_radians()),
                pose: Pose::look_at_optical([0.33, -0.04, 1.25], [0.87, 0.0, 0.9]),
            },
        })
    }

    fn plan(&mut self, requests: Vec<PlanRequest>) -> Vec<Result<PlanReply, CellError>> {
        // Answer in reverse order internally: replies must not depend on it.
        let mut out: Vec<_> = requests
            .iter()
            .rev()
            .map(|r| {
                self.plan_log
                    .push((r.seed, format!("{:?}", r.goal).chars().take(40).collect()));
                Ok(PlanReply {
                    request_id: r.request_id,
                    worker: "mock".into(),
                    outcome: self.plan_one(r),
                    planning_ms: 5.0,
                })
            })
            .collect();
        out.reverse();
        out
    }

    fn execute(&mut self, request: ExecuteRequest) -> Result<ExecuteReply, CellError> {
        if let Some(r) = self.results.get(&request.action_id) {
            return Ok(r.clone());
        }
        let token = request
            .trajectory
            .points
            .last()
            .map_or(0, |p| p.positions[0] as u64);
        let outcome = match self.pending.get(&token).cloned() {
            None => ExecuteOutcome::Refused {
                reason: "unknown trajectory".into(),
            },
            Some(_) if self.refused_tokens.contains(&token) => ExecuteOutcome::Refused {
                reason: "a finger would enter a hidden object".into(),
            },
            Some((version, _)) if version != self.version => {
                self.violations
                    .push(format!("{}: planned on a stale map", request.action_id));
                ExecuteOutcome::Refused {
                    reason: "stale".into(),
                }
            }
            Some((_, effect)) => {
                match effect {
                    Effect::Pick(o) | Effect::Retrieve(o) => {
                        if !self.above(o).is_empty() {
                            self.violations.push(format!(
                                "{}: picked {o} from under a stack",
                                request.action_id
                            ));
                        }
                        if self.held.is_some() {
                            self.violations
                                .push(format!("{}: pick while holding", request.action_id));
                        }
                        if matches!(effect, Effect::Retrieve(_)) {
                            self.retrieved = Some(o);
                        } else {
                            self.held = Some(o);
                        }
                    }
                    Effect::Place(o, pose) => {
                        let unseen = {
                            let probe = MockObject {
                                pose,
                                ..self.obj(o).unwrap().clone()
                            };
                            let (min, max) = self.aabb(&probe);
                            self.regions.iter().any(|r| {
                                self.region_active(r)
                                    && r.by != Some(o)
                                    && (0..3).all(|k| min[k] < r.max[k] && max[k] > r.min[k])
                            })
                        };
                        if unseen || (self.unknown_space && pose != self.obj(o).unwrap().pose) {
                            self.violations.push(format!(
                                "{}: placed {o} into unseen space",
                                request.action_id
                            ));
                        }
                        if self.held != Some(o) {
                            self.violations.push(format!(
                                "{}: placed {o} without holding it",
                                request.action_id
                            ));
                        }
                        if let Some(x) = self.objects.iter_mut().find(|x| x.id == o) {
                            x.pose = pose;
                        }
                        self.held = None;
                        self.out_of_view = false;
                    }
                    Effect::MoveOut(o) => {
                        if self.held != Some(o) {
                            self.violations.push(format!(
                                "{}: moved {o} without holding it",
                                request.action_id
                            ));
                        }
                        self.out_of_view = true;
                    }
                }
                self.executed
                    .push((request.action_id.clone(), request.description.clone()));
                ExecuteOutcome::Executed
            }
        };
        let reply = ExecuteReply {
            action_id: request.action_id.clone(),
            outcome,
            execution_s: self.exec_time_s,
            joint_state: self.joints(),
            frame_seq: Some(self.version + 1),
        };
        self.results.insert(request.action_id, reply.clone());
        Ok(reply)
    }

    fn workers(&self) -> usize {
        self.workers
    }

    fn cancelled(&self) -> bool {
        self.cancel_after.is_some_and(|n| self.executed.len() >= n)
    }
}
