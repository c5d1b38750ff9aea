//! [`GridWorld`]: the grid world's state as a [`Cell`] (sense, plan,
//! execute), under the rules of [`super`].

use super::*;

/// The grid world as a [`Cell`]: the pipeline senses, plans and executes
/// against it; it records safety violations instead of failing.
pub struct GridWorld {
    /// The problem.
    pub instance: Instance,
    /// Where the objects are now.
    pub layout: Layout,
    /// Objects perception has discovered (bit per index).
    pub known: u16,
    /// The object in the gripper.
    pub held: Option<usize>,
    /// Where the held object was picked from.
    pub origin: Option<Placed>,
    /// True while the held object is lifted out of the camera's view.
    pub out_of_view: bool,
    /// The object carried out of the workspace by a retrieve action.
    pub retrieved: Option<usize>,
    /// Safety violations (every test asserts there are none).
    pub violations: Vec<String>,
    /// Executed actions: (action id, description).
    pub executed: Vec<(String, String)>,
    /// Execution time reported per action (s).
    pub exec_time_s: f64,
    library: ModelLibrary,
    grid: GridSpec,
    version: u64,
    token: u64,
    last_states: Vec<VoxelState>,
    pending: BTreeMap<u64, (u64, Effect)>,
    results: BTreeMap<String, ExecuteReply>,
}

impl GridWorld {
    /// The world at the instance's start; nothing discovered before the
    /// first sense.
    pub fn new(instance: Instance) -> GridWorld {
        let layout = instance.layout();
        GridWorld {
            instance,
            layout,
            known: 0,
            held: None,
            origin: None,
            out_of_view: false,
            retrieved: None,
            violations: vec![],
            executed: vec![],
            exec_time_s: 1.0,
            library: Kind::library(),
            grid: Self::map_grid(),
            version: 0,
            token: 0,
            last_states: vec![],
            pending: BTreeMap::new(),
            results: BTreeMap::new(),
        }
    }

    /// The voxel grid of the map: the workspace at 1 cm up to [`MAP_TOP_Z`].
    pub fn map_grid() -> GridSpec {
        GridSpec::covering(
            [X_RANGE[0], Y_RANGE[0], TABLE_Z],
            [X_RANGE[1], Y_RANGE[1], MAP_TOP_Z],
            0.01,
        )
        .expect("valid workspace grid")
    }

    /// The rules on the current layout.
    pub fn view(&self) -> View<'_> {
        View::new(&self.instance, self.layout)
    }

    fn n(&self) -> usize {
        self.instance.len()
    }

    fn index(&self, id: ObjectId) -> Option<usize> {
        object_index(id, self.n())
    }

    fn pose(&self, layout: &Layout, k: usize) -> Option<Pose> {
        layout.get(k).map(|p| self.instance.pose_at(layout, k, p))
    }

    fn aabb_of(&self, k: usize, pose: &Pose) -> ([f64; 3], [f64; 3]) {
        let shape = Shape::Box {
            size: self.instance.objects[k].kind.size(),
        };
        aabb(&shape, pose)
    }

    /// The voxel states the camera would report for `layout` with
    /// `known` discovered (see the module doc).
    pub fn map_states(&self, layout: &Layout, known: u16) -> (Vec<VoxelState>, Vec<Vec<ObjectId>>) {
        let g = self.grid;
        let v = View::new(&self.instance, *layout);
        let mut states = vec![VoxelState::Free; g.len()];
        let fill = |min: [f64; 3], max: [f64; 3], s: VoxelState, states: &mut Vec<VoxelState>| {
            fill_box(&g, states, min, max, s)
        };
        let mut sets: Vec<Vec<ObjectId>> = Vec::new();
        let mut set_of = [u32::MAX; SPOTS];
        // Shadow prisms, back rows first so nearer occluders win.
        for spot in Spot::all().collect::<Vec<_>>().into_iter().rev() {
            let st = &v.stacks[spot.0 as usize];
            if st.top <= 0.0 {
                continue;
            }
            let members: Vec<usize> = v.stack(spot).collect();
            let set = sets.len() as u32;
            sets.push(members.iter().map(|&m| object_id(m)).collect());
            set_of[spot.0 as usize] = set;
            let direct = object_id(*members.last().unwrap_or(&0));
            let [x, y] = spot.centre();
            let last = spot.row() + st.shadow_rows as usize;
            let x_end = Spot::new(last, spot.col()).centre()[0]
                + if st.shadow_rows > 0 {
                    SHADOW_TAIL
                } else {
                    st.half_depth + SHADOW_TAIL
                };
            let w = st.half_width + BAND_MARGIN;
            fill(
                [x + st.half_depth, y - w, TABLE_Z],
                [x_end.min(X_RANGE[1]), y + w, TABLE_Z + st.top],
                VoxelState::Occluded { direct, set },
                &mut states,
            );
        }
        // Blind spots: never observed.
        for s in Spot::all().filter(|&s| v.blind(s)) {
            let [x, y] = s.centre();
            let (hx, hy) = (0.5 * spot_dx() - BLIND_INSET, 0.5 * spot_dy() - BLIND_INSET);
            fill(
                [x - hx, y - hy, TABLE_Z],
                [x + hx, y + hy, MAP_TOP_Z],
                VoxelState::Unknown,
                &mut states,
            );
        }
        // Objects: undiscovered ones are unseen space, discovered ones occupied.
        let e = 1e-4;
        for k in 0..self.n() {
            let Some(pose) = self.pose(layout, k) else {
                continue;
            };
            let (min, max) = self.aabb_of(k, &pose);
            let lo = [min[0] + e, min[1] + e, min[2] + e];
            let hi = [max[0] - e, max[1] - e, max[2] - e];
            if known & (1 << k) != 0 {
                fill(lo, hi, VoxelState::Occupied(object_id(k)), &mut states);
            } else if let Some(h) = v.hider(k) {
                let direct = object_id(v.stack(h).last().unwrap_or(k));
                let set = set_of[h.0 as usize];
                fill(lo, hi, VoxelState::Occluded { direct, set }, &mut states);
            } else {
                // Undiscovered but not hidden (only between senses): unseen.
                fill(lo, hi, VoxelState::Unknown, &mut states);
            }
        }
        (states, sets)
    }

    fn stacks(&self, states: &[VoxelState], sets: &[Vec<ObjectId>]) -> Vec<StackVolume> {
        let v = self.view();
        let mut direct = vec![0u32; sets.len()];
        for s in states {
            if let VoxelState::Occluded { set, .. } = s {
                if let Some(d) = direct.get_mut(*set as usize) {
                    *d += 1;
                }
            }
        }
        let mut out = vec![];
        for spot in Spot::all() {
            let members: Vec<ObjectId> = v
                .stack(spot)
                .filter(|&m| self.known & (1 << m) != 0)
                .map(object_id)
                .collect();
            let Some(&base) = members.first() else {
                continue;
            };
            let all: Vec<ObjectId> = v.stack(spot).map(object_id).collect();
            let d = sets.iter().position(|s| *s == all).map_or(0, |i| direct[i]);
            out.push(StackVolume {
                base,
                members,
                direct: d,
            });
        }
        out
    }

    fn joints(&self) -> JointState {
        scripted_joints(self.version, self.held.map(object_id))
    }

    fn traj(
        &mut self,
        start: &[f64],
        effect: Effect,
        attach: Option<usize>,
        detach: Option<usize>,
    ) -> JointTrajectory {
        self.token += 1;
        self.pending.insert(self.token, (self.version, effect));
        let mut first = start.to_vec();
        first.resize(6, 0.0);
        token_trajectory(
            first,
            self.token,
            attach.map(object_id),
            detach.map(object_id),
        )
    }

    /// Where a place candidate for `k` would land, or `None` when the world
    /// refuses it. `lifted` is the layout with `k` out of the scene;
    /// `origin` its put-back place.
    fn landing(
        &self,
        k: usize,
        lifted: &Layout,
        origin: Option<Placed>,
        p: &Pose,
    ) -> Option<Placed> {
        if let Some(o) = origin {
            let back = self.instance.pose_at(lifted, k, o);
            let d: f64 = (0..3)
                .map(|a| (back.position[a] - p.position[a]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d < 1e-3 {
                return Some(o);
            }
        }
        let h = self.instance.objects[k].kind.height();
        if (p.position[2] - (TABLE_Z + 0.5 * h)).abs() > 2e-3 || !p.is_valid() {
            return None;
        }
        let spot = Spot::containing(p.position[0], p.position[1])?;
        if !View::new(&self.instance, *lifted).destination_ok(spot) {
            return None;
        }
        let (min, max) = self.aabb_of(k, p);
        if min[0] < X_RANGE[0] - 1e-9
            || min[1] < Y_RANGE[0] - 1e-9
            || max[0] > X_RANGE[1] + 1e-9
            || max[1] > Y_RANGE[1] + 1e-9
        {
            return None;
        }
        if self.footprint_unseen(k, p) || self.collides(k, lifted, p) {
            return None;
        }
        Some(Placed { spot, level: 0 })
    }

    /// True when `k` at `p` overlaps a voxel of the last sensed map that is
    /// not free (other than `k`'s own).
    fn footprint_unseen(&self, k: usize, p: &Pose) -> bool {
        if self.last_states.len() != self.grid.len() {
            return true;
        }
        let (min, max) = self.aabb_of(k, p);
        let e = 1e-4;
        let Some((lo, hi)) = self.grid.index_range(
            [min[0] + e, min[1] + e, min[2] + e],
            [max[0] - e, max[1] - e, max[2] - e],
        ) else {
            return true;
        };
        let own = VoxelState::Occupied(object_id(k));
        for kk in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    let s = self.last_states[self.grid.linear([i, j, kk])];
                    if s != VoxelState::Free && s != own {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// True when `k` at `p` overlaps another object of `layout`.
    fn collides(&self, k: usize, layout: &Layout, p: &Pose) -> bool {
        let (amin, amax) = self.aabb_of(k, p);
        (0..self.n()).filter(|&m| m != k).any(|m| {
            self.pose(layout, m).is_some_and(|q| {
                let (bmin, bmax) = self.aabb_of(m, &q);
                (0..3).all(|a| amin[a] < bmax[a] - 1e-6 && bmin[a] < amax[a] - 1e-6)
            })
        })
    }

    fn plan_one(&mut self, r: &PlanRequest) -> PlanOutcome {
        if r.map_version != self.version {
            return PlanOutcome::Failed(PlanFailure::StaleMap {
                requested: r.map_version,
                latest: self.version,
            });
        }
        let n = self.n();
        match &r.goal {
            PlanGoal::GraspCheck { object } => {
                let Some(k) = self
                    .index(*object)
                    .filter(|&k| self.layout.get(k).is_some())
                else {
                    return PlanOutcome::Failed(PlanFailure::UnknownObject { object: *object });
                };
                let g = self.view().grasp(k);
                if !g.graspable {
                    return PlanOutcome::Failed(PlanFailure::NoIk {
                        detail: format!("{object} is too wide for the gripper"),
                    });
                }
                let rep = g.report(*object, n);
                if g.pickable() {
                    planned(JointTrajectory::default(), None, None, Some(rep))
                } else {
                    PlanOutcome::Failed(PlanFailure::AllGraspsInCollision { report: rep })
                }
            }
            PlanGoal::Pick { object } | PlanGoal::Retrieve { object } => {
                let Some(k) = self
                    .index(*object)
                    .filter(|&k| self.layout.get(k).is_some() && self.known & (1 << k) != 0)
                else {
                    return PlanOutcome::Failed(PlanFailure::UnknownObject { object: *object });
                };
                let g = self.view().grasp(k);
                if !g.graspable {
                    return PlanOutcome::Failed(PlanFailure::NoIk {
                        detail: format!("{object} is too wide for the gripper"),
                    });
                }
                if !g.pickable() {
                    return PlanOutcome::Failed(PlanFailure::AllGraspsInCollision {
                        report: g.report(*object, n),
                    });
                }
                let effect = if matches!(r.goal, PlanGoal::Retrieve { .. }) {
                    Effect::Retrieve(k)
                } else {
                    Effect::Pick(k)
                };
                let t = self.traj(&r.start, effect, Some(k), None);
                planned(t, Some(scripted_grasp()), None, Some(g.report(*object, n)))
            }
            PlanGoal::Place {
                object, candidates, ..
            } => {
                let Some(k) = self.index(*object) else {
                    return PlanOutcome::Failed(PlanFailure::UnknownObject { object: *object });
                };
                if r.held.map(|h| h.object) != Some(*object) {
                    return PlanOutcome::Failed(PlanFailure::BadRequest {
                        reason: "place without holding the object".into(),
                    });
                }
                // Planned before the pick (TryMoveOne) or while holding it.
                let (origin, lifted) = match (self.held, self.layout.get(k)) {
                    (Some(h), _) if h == k => (self.origin, self.layout),
                    (None, Some(p)) => {
                        let mut l = self.layout;
                        l.set(k, None);
                        (Some(p), l)
                    }
                    _ => {
                        return PlanOutcome::Failed(PlanFailure::BadRequest {
                            reason: "the object is neither held nor on the table".into(),
                        })
                    }
                };
                for (i, c) in candidates.iter().enumerate() {
                    if let Some(to) = self.landing(k, &lifted, origin, c) {
                        let t = self.traj(
                            &r.start,
                            Effect::Place {
                                object: k,
                                requested: *c,
                                to,
                            },
                            None,
                            Some(k),
                        );
                        return planned(t, None, Some(i as u32), None);
                    }
                }
                PlanOutcome::Failed(PlanFailure::PlacementInfeasible {
                    tried: candidates.len() as u32,
                })
            }
            PlanGoal::MoveOutOfView { object } => match self.index(*object) {
                Some(k) => {
                    let t = self.traj(&r.start, Effect::MoveOut(k), None, None);
                    planned(t, None, None, None)
                }
                None => PlanOutcome::Failed(PlanFailure::UnknownObject { object: *object }),
            },
            PlanGoal::Home => PlanOutcome::Failed(PlanFailure::BadRequest {
                reason: "home is not modelled".into(),
            }),
        }
    }

    fn apply(&mut self, id: &str, effect: Effect) {
        match effect {
            Effect::Pick(k) | Effect::Retrieve(k) => {
                let pickable = self.layout.get(k).is_some() && self.view().pickable(k);
                if self.held.is_some() {
                    self.violations.push(format!("{id}: pick while holding"));
                }
                if self.known & (1 << k) == 0 {
                    self.violations
                        .push(format!("{id}: picked undiscovered {}", object_id(k)));
                }
                if !pickable {
                    self.violations.push(format!(
                        "{id}: picked {} which is not pickable (under a stack or blocked)",
                        object_id(k)
                    ));
                }
                let from = self.layout.get(k);
                self.layout.set(k, None);
                if matches!(effect, Effect::Retrieve(_)) {
                    if k != self.instance.target {
                        self.violations.push(format!(
                            "{id}: retrieved {} which is not the target",
                            object_id(k)
                        ));
                    }
                    self.retrieved = Some(k);
                } else {
                    self.held = Some(k);
                    self.origin = from;
                }
            }
            Effect::Place {
                object,
                requested,
                to,
            } => {
                if self.held != Some(object) {
                    self.violations.push(format!(
                        "{id}: placed {} without holding it",
                        object_id(object)
                    ));
                }
                let back = Some(to) == self.origin;
                if !back && self.footprint_unseen(object, &requested) {
                    self.violations.push(format!(
                        "{id}: placed {} into unseen or occupied space",
                        object_id(object)
                    ));
                }
                let mut lifted = self.layout;
                lifted.set(object, None);
                if !back && !View::new(&self.instance, lifted).destination_ok(to.spot) {
                    self.violations.push(format!(
                        "{id}: placed {} on an illegal spot",
                        object_id(object)
                    ));
                }
                self.layout.set(object, Some(to));
                self.held = None;
                self.origin = None;
                self.out_of_view = false;
            }
            Effect::MoveOut(k) => {
                if self.held != Some(k) {
                    self.violations
                        .push(format!("{id}: moved {} without holding it", object_id(k)));
                }
                self.out_of_view = true;
            }
        }
    }
}

impl Cell for GridWorld {
    fn sense(&mut self) -> Result<Observation, CellError> {
        self.version += 1;
        let visible = self.view().visible_mask();
        let fresh = visible & !self.known;
        self.known |= visible;
        let discovered: Vec<ObjectId> = (0..self.n())
            .filter(|&k| fresh & (1 << k) != 0)
            .map(object_id)
            .collect();
        let mut objects = vec![];
        for k in 0..self.n() {
            if self.known & (1 << k) == 0 || self.retrieved == Some(k) {
                continue;
            }
            let pose = if self.held == Some(k) {
                let mut p = self
                    .origin
                    .map(|o| self.instance.pose_at(&self.layout, k, o))
                    .unwrap_or_default();
                p.position[2] += 0.5;
                p
            } else if let Some(p) = self.pose(&self.layout, k) {
                p
            } else {
                continue;
            };
            objects.push(PerceivedObject {
                id: object_id(k),
                model: Some(self.instance.objects[k].kind.model()),
                pose,
                confidence: 1.0,
                visible_fraction: if visible & (1 << k) != 0 { 1.0 } else { 0.0 },
                status: ObjectStatus::Recognised,
                points: vec![],
                last_seen_seq: self.version,
            });
        }
        let (states, sets) = self.map_states(&self.layout, self.known);
        let stacks = self.stacks(&states, &sets);
        let runs = VoxelMap::encode_runs(&states);
        self.last_states = states;
        Ok(Observation {
            library: self.library.clone(),
            objects: PerceivedObjects {
                version: self.version,
                frame_seq: self.version,
                objects,
                discovered,
            },
            map: VoxelMap {
                version: self.version,
                frame_seq: self.version,
                objects_version: self.version,
                grid: self.grid,
                runs,
                occluder_sets: sets,
                volumes: vec![],
                stacks,
                camera_eye: None,
            },
            joints: self.joints(),
            camera: CameraModel {
                intrinsics: CameraIntrinsics::from_fov(320, 320, 100f64.to_radians()),
                pose: Pose::look_at_optical(CAMERA, [0.87, 0.0, TABLE_Z]),
            },
        })
    }

    fn plan(&mut self, requests: Vec<PlanRequest>) -> Vec<Result<PlanReply, CellError>> {
        requests
            .iter()
            .map(|r| {
                Ok(PlanReply {
                    request_id: r.request_id,
                    worker: "gridworld".into(),
                    outcome: self.plan_one(r),
                    planning_ms: 1.0,
                })
            })
            .collect()
    }

    fn execute(&mut self, request: ExecuteRequest) -> Result<ExecuteReply, CellError> {
        if let Some(r) = self.results.get(&request.action_id) {
            return Ok(r.clone());
        }
        let token = request
            .trajectory
            .points
            .last()
            .and_then(|p| p.positions.first())
            .map_or(0, |&t| t as u64);
        let outcome = match self.pending.get(&token).copied() {
            None => ExecuteOutcome::Refused {
                reason: "unknown trajectory".into(),
            },
            Some((version, _)) if version != self.version => {
                self.violations
                    .push(format!("{}: planned on a stale map", request.action_id));
                ExecuteOutcome::Refused {
                    reason: "stale".into(),
                }
            }
            Some((_, effect)) => {
                self.pending.remove(&token);
                self.apply(&request.action_id, effect);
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
        1
    }
}
