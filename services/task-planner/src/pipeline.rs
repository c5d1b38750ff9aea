//! The RC pipeline: Algorithm 1 of the seed paper, with failure detection
//! and resolution escalation.
//!
//! ```text
//! loop {
//!   sense → graph → rank
//!   if target ∈ sinks: Retrieve(target); done
//!   if !TryMoveOne(sinks, ranks):
//!     failure = true
//!     for sink in sinks:
//!       if !MoveOrPlaceback(sink): continue      // pick, lift out of view, re-sense
//!       if discovered something: failure = false; break   (after putting it down)
//!       put it down (new spot, or back where it was); re-sense
//!       if TryMoveOne(sinks, uniform): failure = false; break
//!   if failure: escalate the resolution, or report
//!     "infeasible up to resolution …: no object can be grasped / placed"
//! }
//! ```
//!
//! Beyond the paper, a **stall** (see [`crate::progress`]: the graph has
//! not changed for `stall_iterations` iterations while every sink the
//! target depends on was moved) counts as a detected failure too, so a
//! deadlock among the objects the target depends on ends in a refined
//! resolution instead of moving unrelated objects until the time limit.
//! A stall is evidence, not proof, so it never ends the task: at the
//! finest resolution it switches the sink order to uniform sampling over
//! every sink (DEP-ACT) until the graph changes, and the pipeline goes on
//! (until the time limit, as the paper's loop would).
//!
//! Also beyond the paper (rc-heuristic, `look_before_moving_others`): a
//! sink TryMoveOne cannot move for want of a spot is lifted out of view
//! (MoveOrPlaceback) before any sink later in the order moves, and
//! TryMoveOne goes on in the map after the put-back (`try_move_or_look`).
//!
//! TryMoveOne plans the top-k sinks at once (k = live workers): a batch
//! of picks, then a batch of places for the picks that succeeded, and
//! executes the best-ranked candidate whose pick and place both planned.
//! Every request's seed and every placement list derive from (task seed,
//! iteration, object, attempt) and results are consumed in ranked order,
//! so the executed sequence (and the action log) does not depend on k.

use crate::cell::Cell;
use crate::graph::{self, ContactParams, GraphInput};
use crate::log::{pose_text, ActionKind};
use crate::placement::PlacementParams;
use crate::progress::{Explore, Progress, Signature};
use crate::rank::{has_value, sample_order, RankMode};
use crate::runner::{demote, Exec, Halt, Held, PickPlan, RetrieveResult, Runner, Scene};
use crate::seeds::{self, Purpose};
use rummage_msgs::motion::{HeldObject, PlanGoal};
use rummage_msgs::task::{ActionOutcome, Algorithm, Phase};
use rummage_msgs::ObjectId;
use std::collections::BTreeMap;
use std::time::Instant;

/// What TryMoveOne did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum MoveResult {
    /// An object was picked and placed at a new spot.
    Moved(ObjectId),
    /// An execution broke off (or a place was refused while holding):
    /// re-sense before anything else.
    Disturbed,
    /// Nothing moved; `picked` tells whether any pick planned.
    NotMoved {
        /// Some sink had a pick plan.
        picked: bool,
    },
    /// This sink, earlier in the order than any that could move, has no
    /// spot to go to (or no place plan): lift it out of view first
    /// (only with a `look` list; nothing was executed).
    LookFirst(ObjectId),
}

/// What MoveOrPlaceback did.
enum MopResult {
    /// Nothing moved (pick or move-out not possible).
    Failed { picked: bool },
    /// Something unexpected: re-sense.
    Disturbed,
    /// A new object (or the target) was discovered; the object is down.
    Discovered,
    /// Nothing new; the object is down again; the fresh scene, and
    /// whether it went down at a new spot (not back where it was).
    PutDown(Box<Scene>, bool),
}

/// One TryMoveOne candidate in flight.
struct Candidate {
    object: ObjectId,
    pick: Result<PickPlan, String>,
    pick_planning_s: f64,
    candidates: Vec<rummage_msgs::Pose>,
    /// Index into the place batch: set exactly when the pick planned.
    place: Option<usize>,
}

/// Attempt numbers: TryMoveOne calls and MoveOrPlaceback calls of one
/// iteration never share one.
fn try_attempt(call: u64) -> u64 {
    2 * call
}

fn mop_attempt(n: u64) -> u64 {
    2 * n + 1
}

impl<C: Cell + ?Sized> Runner<'_, C> {
    /// TryMoveOne: tries the sinks in `order` that have a spot to go to,
    /// k at a time (a sink with none is not picked). With `look` (the
    /// sinks lifted already), the first sink that cannot move for want of
    /// a spot or a place plan, is not in `look` and was not lifted before
    /// while the space behind it stayed the same, ends the call with
    /// [`MoveResult::LookFirst`] before any later sink moves. Also returns
    /// the sinks it tried and could not move (no pick plan, no valid
    /// placement, no place plan), for the stall check.
    pub(crate) fn try_move_one(
        &mut self,
        scene: &Scene,
        order: &[ObjectId],
        call: u64,
        uniform_places: bool,
        look: Option<&[ObjectId]>,
    ) -> Result<(MoveResult, Vec<ObjectId>), Halt> {
        self.tracker
            .phase(Phase::TryMoveOne, "trying to move one object");
        let k = self.top_k().max(1);
        let attempt = try_attempt(call);
        let mut picked = false;
        let mut unmovable = Vec::new();
        let order = self.place_blockers_first(scene, order, uniform_places);
        let may_look = |r: &Self, o: ObjectId| {
            look.is_some_and(|l| !l.contains(&o) && !r.looked_unchanged(scene, o))
        };
        let mut rest = order.iter().copied();
        loop {
            // The next k sinks with a spot to go to. A sink with none is
            // not picked (the pick plan would be thrown away): it is
            // recorded as unplaceable at once, in its place in the order.
            let mut chunk: Vec<(ObjectId, Vec<rummage_msgs::Pose>)> = Vec::with_capacity(k);
            for o in rest.by_ref() {
                let t0 = Instant::now();
                let spots = self.placements(scene, o, attempt, uniform_places);
                self.tracker.add_planning(t0.elapsed().as_secs_f64());
                if spots.is_empty() {
                    unmovable.push(o);
                    self.note_why(o, "no free spot off its current one");
                    self.tracker.record(
                        ActionKind::Place,
                        Some(o),
                        ActionOutcome::Failed {
                            reason: "no valid placement".into(),
                        },
                        0.0,
                        format!("place {o}"),
                    );
                    if may_look(self, o) {
                        return Ok((MoveResult::LookFirst(o), unmovable));
                    }
                    continue;
                }
                chunk.push((o, spots));
                if chunk.len() == k {
                    break;
                }
            }
            if chunk.is_empty() {
                break;
            }
            self.check_limits()?;
            let start = scene.obs.joints.positions.clone();
            let picks: Vec<_> = chunk
                .iter()
                .map(|&(o, _)| {
                    let seed = self.seed_for(Purpose::Pick, o, attempt);
                    self.request(
                        &scene.obs,
                        start.clone(),
                        None,
                        PlanGoal::Pick { object: o },
                        seed,
                    )
                })
                .collect();
            let replies = self.plan_batch(picks);
            let mut cands: Vec<Candidate> = Vec::with_capacity(chunk.len());
            let mut places = Vec::new();
            for ((o, spots), reply) in chunk.into_iter().zip(&replies) {
                let pick = Self::pick_plan(reply);
                let mut c = Candidate {
                    object: o,
                    pick_planning_s: Self::planning_s(reply),
                    pick,
                    candidates: spots,
                    place: None,
                };
                if let Ok(p) = &c.pick {
                    let seed = self.seed_for(Purpose::Place, o, attempt);
                    let held = HeldObject {
                        object: o,
                        tool_to_object: p.grasp,
                        shape: scene.shape_and_pose(o).0,
                    };
                    let goal = PlanGoal::Place {
                        object: o,
                        candidates: c.candidates.clone(),
                        keep_reachable: self.keep_reachable_for(o),
                    };
                    c.place = Some(places.len());
                    places.push(self.request(&scene.obs, p.end(), Some(held), goal, seed));
                }
                cands.push(c);
            }
            let place_replies = self.plan_batch(places);
            // Consume in ranked order; results past the chosen candidate are discarded.
            for c in cands {
                let o = c.object;
                let pick = match c.pick {
                    Ok(p) => p,
                    Err(reason) => {
                        unmovable.push(o);
                        self.note_why(o, format!("no pick ({reason})"));
                        self.tracker.record(
                            ActionKind::Pick,
                            Some(o),
                            ActionOutcome::Failed { reason },
                            c.pick_planning_s,
                            format!("pick {o}"),
                        );
                        continue;
                    }
                };
                picked = true;
                let pick_rec = self.tracker.record(
                    ActionKind::Pick,
                    Some(o),
                    ActionOutcome::Planned,
                    pick.planning_s,
                    format!("pick {o}"),
                );
                let pi = c.place.expect("every planned pick has a place request");
                let reply = &place_replies[pi];
                let (traj, idx) = match Self::motion_plan(reply) {
                    Ok((t, i, _)) => (t, i),
                    Err(reason) => {
                        unmovable.push(o);
                        self.note_why(
                            o,
                            format!("no place ({reason}, {} spots)", c.candidates.len()),
                        );
                        self.place_failed_at.insert(o, self.iteration);
                        self.tracker.record(
                            ActionKind::Place,
                            Some(o),
                            ActionOutcome::Failed { reason },
                            Self::planning_s(reply),
                            format!("place {o}"),
                        );
                        if may_look(self, o) {
                            return Ok((MoveResult::LookFirst(o), unmovable));
                        }
                        continue;
                    }
                };
                let i = idx.map_or(0, |i| i as usize).min(c.candidates.len() - 1);
                let place_rec = self.tracker.record(
                    ActionKind::Place,
                    Some(o),
                    ActionOutcome::Planned,
                    Self::planning_s(reply),
                    format!("place {o} at {}", pose_text(&c.candidates[i])),
                );
                let (shape, origin) = scene.shape_and_pose(o);
                match self.execute(pick_rec, ActionKind::Pick, Some(o), pick.trajectory.clone())? {
                    Exec::Done => {
                        self.held = Some(Held {
                            object: o,
                            tool_to_object: pick.grasp,
                            origin,
                            shape,
                            way_back: None,
                        });
                    }
                    Exec::Refused => {
                        self.note_why(o, "pick refused by the robot");
                        self.tracker.update(
                            place_rec,
                            ActionOutcome::Failed {
                                reason: "pick refused".into(),
                            },
                            0.0,
                        );
                        continue;
                    }
                    Exec::Broken => return Ok((MoveResult::Disturbed, unmovable)),
                }
                let result = match self.execute(place_rec, ActionKind::Place, Some(o), traj)? {
                    Exec::Done => {
                        self.held = None;
                        self.note_opening_moves(o);
                        MoveResult::Moved(o)
                    }
                    Exec::Refused | Exec::Broken => MoveResult::Disturbed,
                };
                return Ok((result, unmovable));
            }
        }
        Ok((MoveResult::NotMoved { picked }, unmovable))
    }

    /// The order TryMoveOne tries the sinks in. With `place_blockers_first`
    /// (RC variants), every sink in `order` that a path from the target
    /// reaches ([`Runner::relevant`]) and that has no free table placement
    /// off its current spot (re-stacking spots do not count: they come last)
    /// is followed by the later sinks whose leaving would open one for it
    /// ([`crate::place_blockers`], most opened first), and their new spots
    /// keep clear of the opened places ([`Runner::opened_by`]); a sink
    /// already moved once for the same object to no avail
    /// ([`Runner::opening_tried`]) keeps its place in the order. The order
    /// depends only on the scene and the moves so far, never on how many
    /// sinks are planned at once. Otherwise `order` as it is.
    fn place_blockers_first(
        &mut self,
        scene: &Scene,
        order: &[ObjectId],
        uniform_places: bool,
    ) -> Vec<ObjectId> {
        self.opened_by.clear();
        self.opening_now.clear();
        let mut out = order.to_vec();
        if !self.cfg.place_blockers_first || self.algorithm == Algorithm::Random {
            return out;
        }
        let t0 = Instant::now();
        let grid = &scene.obs.map.grid;
        let mut i = 0;
        while i < out.len() {
            let s = out[i];
            i += 1;
            if !self.relevant.contains(&s) {
                continue;
            }
            let Some((shape, params, reach)) = self.placement_setup(scene, s, uniform_places)
            else {
                continue;
            };
            // A tight table spot is a spot: the sink fits nowhere only
            // when it has none of those either.
            let params = PlacementParams {
                padding: params.tight_padding.unwrap_or(params.padding),
                ..params
            };
            // Re-stacking comes after every table spot (a last resort),
            // so only table spots count here.
            let own = self
                .cfg
                .avoid_current_spot
                .then(|| crate::placement::own_columns(grid, &scene.states, s));
            let later: Vec<ObjectId> = out[i..]
                .iter()
                .copied()
                .filter(|&x| !self.opening_tried.contains(&(s, x)))
                .collect();
            let found = crate::place_blockers::placement_blockers(
                grid,
                &scene.states,
                s,
                &shape,
                &params,
                own.as_ref(),
                &later,
            );
            if found.is_empty() {
                continue;
            }
            let ids: Vec<ObjectId> = found.iter().map(|f| f.object).collect();
            self.tracker.event(&format!(
                "{s} fits nowhere; moving {} would open a place for it: tried next",
                ids.iter()
                    .map(|o| o.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            let rest: Vec<ObjectId> = out[i..]
                .iter()
                .copied()
                .filter(|o| !ids.contains(o))
                .collect();
            out.truncate(i);
            out.extend(&ids);
            out.extend(rest);
            for f in &found {
                self.opened_by
                    .entry(f.object)
                    .or_default()
                    .push((f.at, reach));
                self.opening_now.push((s, f.object));
            }
        }
        self.tracker.add_planning(t0.elapsed().as_secs_f64());
        out
    }

    /// Bookkeeping of [`Runner::opening_tried`] after TryMoveOne moved
    /// `moved`: the pairs it was tried early for are used up, and an object
    /// that was itself waiting for a place has one now.
    fn note_opening_moves(&mut self, moved: ObjectId) {
        let used: Vec<(ObjectId, ObjectId)> = self
            .opening_now
            .iter()
            .copied()
            .filter(|&(_, x)| x == moved)
            .collect();
        self.opening_tried.extend(used);
        self.opening_tried.retain(|&(s, _)| s != moved);
    }

    /// True when `o` was lifted before with nothing new behind it and the
    /// space it hides is the same as after that look.
    fn looked_unchanged(&self, scene: &Scene, o: ObjectId) -> bool {
        self.looked
            .get(&o)
            .is_some_and(|&sig| sig == crate::runner::behind_signature(&scene.states, o))
    }

    /// MoveOrPlaceback(sink): pick it, lift it out of the camera's view,
    /// re-sense, and put it down at a new spot or back where it was.
    fn move_or_placeback(
        &mut self,
        scene: &Scene,
        sink: ObjectId,
        n: u64,
    ) -> Result<MopResult, Halt> {
        self.tracker.phase(
            Phase::MoveOrPlaceback,
            &format!("moving {sink} out of view"),
        );
        let attempt = mop_attempt(n);
        let start = scene.obs.joints.positions.clone();
        let seed = self.seed_for(Purpose::Pick, sink, attempt);
        let req = self.request(
            &scene.obs,
            start,
            None,
            PlanGoal::Pick { object: sink },
            seed,
        );
        let reply = self
            .plan_batch(vec![req])
            .pop()
            .unwrap_or(Err(crate::cell::CellError::Plan("no reply".into())));
        let pick = match Self::pick_plan(&reply) {
            Ok(p) => p,
            Err(reason) => {
                self.note_why(sink, format!("no pick to look behind it ({reason})"));
                self.tracker.record(
                    ActionKind::Pick,
                    Some(sink),
                    ActionOutcome::Failed { reason },
                    Self::planning_s(&reply),
                    format!("pick {sink} to look behind it"),
                );
                return Ok(MopResult::Failed { picked: false });
            }
        };
        let pick_rec = self.tracker.record(
            ActionKind::Pick,
            Some(sink),
            ActionOutcome::Planned,
            pick.planning_s,
            format!("pick {sink} to look behind it"),
        );
        let held = HeldObject {
            object: sink,
            tool_to_object: pick.grasp,
            shape: scene.shape_and_pose(sink).0,
        };
        let seed = self.seed_for(Purpose::MoveOut, sink, attempt);
        let req = self.request(
            &scene.obs,
            pick.end(),
            Some(held),
            PlanGoal::MoveOutOfView { object: sink },
            seed,
        );
        let reply = self
            .plan_batch(vec![req])
            .pop()
            .unwrap_or(Err(crate::cell::CellError::Plan("no reply".into())));
        let (out_traj, _, out_s) = match Self::motion_plan(&reply) {
            Ok(v) => v,
            Err(reason) => {
                self.note_why(sink, format!("cannot be lifted out of view ({reason})"));
                self.tracker.record(
                    ActionKind::MoveOutOfView,
                    Some(sink),
                    ActionOutcome::Failed { reason },
                    Self::planning_s(&reply),
                    format!("lift {sink} out of view"),
                );
                return Ok(MopResult::Failed { picked: true });
            }
        };
        let out_rec = self.tracker.record(
            ActionKind::MoveOutOfView,
            Some(sink),
            ActionOutcome::Planned,
            out_s,
            format!("lift {sink} out of view"),
        );
        let (shape, origin) = scene.shape_and_pose(sink);
        match self.execute(
            pick_rec,
            ActionKind::Pick,
            Some(sink),
            pick.trajectory.clone(),
        )? {
            Exec::Done => {
                self.held = Some(Held {
                    object: sink,
                    tool_to_object: pick.grasp,
                    origin,
                    shape,
                    way_back: None,
                })
            }
            Exec::Refused => {
                self.tracker.update(
                    out_rec,
                    ActionOutcome::Failed {
                        reason: "pick refused".into(),
                    },
                    0.0,
                );
                return Ok(MopResult::Failed { picked: true });
            }
            Exec::Broken => return Ok(MopResult::Disturbed),
        }
        // Run backwards, the pick and the lift cross only space the robot
        // and this object just swept: a way back when no put-down plans.
        let way_back = crate::way_back::joined(&pick.trajectory, &out_traj)
            .and_then(|t| crate::way_back::reversed(&t));
        if !matches!(
            self.execute(out_rec, ActionKind::MoveOutOfView, Some(sink), out_traj)?,
            Exec::Done
        ) {
            // Still holding it near the table: the next iteration puts it down.
            return Ok(MopResult::Disturbed);
        }
        match (way_back, self.held.as_mut()) {
            (Ok(t), Some(h)) => h.way_back = Some(t),
            (Err(e), _) => tracing::warn!("no way back for {sink}: {e}"),
            _ => {}
        }
        let lifted = self.sense()?;
        let discovered = !lifted.obs.objects.discovered.is_empty()
            || (lifted.target.is_some() && scene.target.is_none());
        if discovered {
            self.tracker.event(&format!(
                "discovered {:?} while {sink} was out of view",
                lifted.obs.objects.discovered
            ));
        }
        if lifted.obs.joints.held != Some(sink) {
            // Dropped or swapped: re-sense and start over.
            self.tracker.event(&format!(
                "{sink} is no longer in the gripper after lifting it"
            ));
            return Ok(MopResult::Disturbed);
        }
        // Put it down: a new spot, or back where it was (last candidate).
        self.release_held(&lifted)?;
        if discovered {
            return Ok(MopResult::Discovered);
        }
        let fresh = self.sense()?;
        // What it still hides now was hidden from the lifted view too:
        // lifting it again shows nothing new while that stays the same.
        self.looked
            .insert(sink, crate::runner::behind_signature(&fresh.states, sink));
        let back = match (fresh.xy_of(sink), scene.xy_of(sink)) {
            (Some(a), Some(b)) => (a[0] - b[0]).hypot(a[1] - b[1]) < 0.005,
            _ => false,
        };
        self.note_why(
            sink,
            if back {
                "lifted: nothing new behind it; put back"
            } else {
                "lifted: nothing new behind it; put down elsewhere"
            },
        );
        Ok(MopResult::PutDown(Box::new(fresh), !back))
    }
}

/// Runs Algorithm 1 until the target is retrieved (`Ok`) or the task stops.
pub(crate) fn run_rc<C: Cell + ?Sized>(r: &mut Runner<'_, C>) -> Result<(), Halt> {
    let mode = if r.algorithm == Algorithm::RcUniform {
        RankMode::Uniform
    } else {
        RankMode::Heuristic
    };
    let mut progress = Progress::default();
    // After a stall at the finest resolution, sinks are sampled uniformly
    // while the graph stays among the signatures seen up to it.
    let mut explore = Explore::default();
    loop {
        r.next_iteration()?;
        let scene = r.sense()?;
        if scene.obs.joints.held.is_some() {
            r.release_held(&scene)?;
            continue;
        }
        r.tracker
            .phase(Phase::Ranking, "building the dependency graph");
        let t0 = Instant::now();
        let grasps = r.grasp_checks(&scene);
        let prior_masses = match (&r.prior, scene.target) {
            (Some(p), None) => Some(crate::prior::stack_masses(
                p,
                &scene.obs.map.grid,
                &scene.states,
                &scene.obs.map.occluder_sets,
                &scene.obs.map.stacks,
            )),
            _ => None,
        };
        let built = graph::build(&GraphInput {
            iteration: r.iteration,
            objects: &scene.obs.objects,
            library: &scene.obs.library,
            map: &scene.obs.map,
            target_model: scene.target_model,
            grasps: &grasps,
            contact: ContactParams {
                gap: r.cfg.contact_gap_m,
                slack: r.cfg.contact_slack_m,
                max_tilt_rad: r.cfg.contact_max_tilt_deg.to_radians(),
            },
            max_rank_expansions: r.cfg.max_rank_expansions,
            prior_masses: prior_masses.as_ref(),
            prior_floor: r.cfg.prior_floor,
        });
        r.tracker.add_planning(t0.elapsed().as_secs_f64());
        if built.ranks.truncated {
            r.tracker
                .event("ranking hit its work cap: ranks are partial sums");
        }
        r.tracker.set_graph(built.graph.clone());
        let sig = Signature::of(&built.graph, built.target_object.is_some());
        explore.observe(&sig);
        progress.observe(sig);
        r.note_graph(&scene, &built.graph, built.target_object);
        let mut sinks = built.sinks.clone();
        if let Some(t) = built.target_object.filter(|t| sinks.contains(t)) {
            match r.retrieve(&scene, t)? {
                RetrieveResult::Retrieved => return Ok(()),
                RetrieveResult::Disturbed => continue,
                RetrieveResult::NotPossible => sinks.retain(|&s| s != t),
            }
        }
        let ranks: BTreeMap<ObjectId, f64> = sinks
            .iter()
            .map(|s| (*s, built.ranks.ranks.get(s).copied().unwrap_or(0.0)))
            .collect();
        // The sinks worth moving for the target (all, when none is): a
        // path from it reaches them through real weights
        // ([`rank::has_value`]); moving the others reveals and frees
        // nothing the graph knows of.
        let worth = |x: f64| {
            if r.cfg.value_first {
                has_value(x)
            } else {
                x > 0.0
            }
        };
        let valuable: Vec<ObjectId> = sinks
            .iter()
            .copied()
            .filter(|s| ranks.get(s).is_some_and(|&x| worth(x)))
            .collect();
        let relevant = if valuable.is_empty() {
            sinks.clone()
        } else {
            valuable.clone()
        };
        r.relevant = relevant.iter().copied().collect();
        if progress.stalled(&relevant, r.cfg.stall_iterations) {
            if r.level < r.cfg.max_escalations {
                let reason = format!(
                    "no progress: the dependency graph stayed the same for {} iterations \
                     while every pickable object it depends on was moved or could not be moved",
                    r.cfg.stall_iterations,
                );
                fail_or_escalate(r, reason)?;
            } else if !explore.active() {
                // A stall is no proof of infeasibility: at the finest
                // resolution, try every pickable object alike and go on.
                r.tracker.event(
                    "no progress at the finest resolution: sampling every pickable \
                     object uniformly until the dependency graph differs from every \
                     graph seen so far",
                );
                explore.start(&progress);
            }
            progress.reset();
            continue;
        }
        // Nothing pickable is worth moving: what the target depends on is
        // stuck at this resolution. Refine first (finer grasps may free it);
        // objects that reveal and free nothing move only at the finest.
        if mode == RankMode::Heuristic
            && !explore.active()
            && r.cfg.value_first
            && valuable.is_empty()
            && !sinks.is_empty()
            && r.level < r.cfg.max_escalations
        {
            r.tracker.event(
                "no pickable object is worth moving for the target: refining the \
                 resolution before moving objects that reveal and free nothing",
            );
            escalate(r);
            progress.reset();
            continue;
        }
        let mut rng = seeds::rng(r.seed, Purpose::SinkOrder, r.iteration, 0, 0);
        let mode_now = if explore.active() {
            RankMode::Uniform
        } else {
            mode
        };
        let order = r.after_recent_place_failures(sample_order(&ranks, mode_now, &mut rng));
        let juggled = progress.juggled(r.cfg.juggle_moves);
        if order.first().is_some_and(|o| juggled.contains(o))
            && order.iter().any(|o| !juggled.contains(o))
        {
            let names: Vec<String> = juggled.iter().map(|o| o.to_string()).collect();
            r.tracker.event(&format!(
                "{} moved {}+ times while the dependency graph stayed the same: \
                 tried after the other pickable objects",
                names.join(", "),
                r.cfg.juggle_moves
            ));
        }
        // Valuable sinks first (heuristic ranks only), juggled ones last.
        let value_applies =
            mode_now == RankMode::Heuristic && r.cfg.value_first && !valuable.is_empty();
        let order = crate::progress::value_then_juggled(
            order,
            value_applies.then_some(&valuable[..]),
            &juggled,
        );
        r.why_not.clear();
        let look_first = value_applies && r.cfg.look_before_moving_others;
        let Tried::Nothing {
            mut any_pick,
            lifted,
            mut now,
        } = try_move_or_look(r, &scene, &order, look_first, &mut progress)?
        else {
            continue;
        };
        let mut failure = true;
        // A sink lifted before with nothing new behind it, while that
        // space is unchanged, is lifted after every other (nothing dropped);
        // one lifted above, in this iteration, is not lifted again.
        let mop_order = demote(order.clone(), |o| r.looked_unchanged(&scene, *o));
        let mop_order = mop_order.into_iter().filter(|o| !lifted.contains(o));
        for (j, sink) in mop_order.enumerate() {
            let n = (lifted.len() + j) as u64;
            let current = now.as_deref().unwrap_or(&scene);
            match r.move_or_placeback(current, sink, n)? {
                MopResult::Failed { picked } => {
                    any_pick |= picked;
                }
                MopResult::Disturbed | MopResult::Discovered => {
                    failure = false;
                    break;
                }
                MopResult::PutDown(fresh, _) => {
                    any_pick = true;
                    let present: BTreeMap<ObjectId, f64> = present_in(&order, &fresh)
                        .into_iter()
                        .map(|s| (s, 1.0))
                        .collect();
                    let mut rng = seeds::rng(r.seed, Purpose::SinkOrder, r.iteration, 0, 1 + n);
                    let uniform = sample_order(&present, RankMode::Uniform, &mut rng);
                    let (moved, unmovable) =
                        r.try_move_one(&fresh, &uniform, 1 + n, false, None)?;
                    progress.could_not_move(unmovable);
                    match moved {
                        MoveResult::Moved(o) => {
                            progress.moved(o);
                            failure = false;
                            break;
                        }
                        MoveResult::Disturbed => {
                            failure = false;
                            break;
                        }
                        MoveResult::NotMoved { .. } | MoveResult::LookFirst(_) => now = Some(fresh),
                    }
                }
            }
        }
        if failure {
            let mut reason = if sinks.is_empty() || !any_pick {
                "no object can be grasped".to_string()
            } else {
                "no object can be placed".to_string()
            };
            if built.target_object.is_some() {
                reason.push_str("; the target is discovered but cannot be picked");
            }
            if !r.why_not.is_empty() {
                let tried: Vec<String> = r
                    .why_not
                    .iter()
                    .map(|(o, why)| format!("{o}: {why}"))
                    .collect();
                reason.push_str(&format!(" (tried {})", tried.join("; ")));
            }
            fail_or_escalate(r, reason)?;
            progress.reset();
        }
    }
}

/// What [`try_move_or_look`] did.
enum Tried {
    /// Something moved, was discovered or broke off: next iteration.
    Progress,
    /// Nothing moved: whether any pick planned, the sinks lifted, and the
    /// scene after the last put-back (each lift and put-down changes the
    /// map, and plans must name the latest one).
    Nothing {
        any_pick: bool,
        lifted: Vec<ObjectId>,
        now: Option<Box<Scene>>,
    },
}

/// TryMoveOne over `order`; with `look_first` (rc-heuristic,
/// `look_before_moving_others`), a sink that cannot move for want of a
/// spot is lifted out of view (MoveOrPlaceback) before a later one moves,
/// and TryMoveOne goes on in the map after the put-back. Attempt numbers:
/// TryMoveOne `0..=L`, MoveOrPlaceback `0..L` for `L` lifts.
fn try_move_or_look<C: Cell + ?Sized>(
    r: &mut Runner<'_, C>,
    scene: &Scene,
    order: &[ObjectId],
    look_first: bool,
    progress: &mut Progress,
) -> Result<Tried, Halt> {
    let mut lifted: Vec<ObjectId> = Vec::new();
    let mut now: Option<Box<Scene>> = None;
    let mut any_pick = false;
    loop {
        let current = now.as_deref().unwrap_or(scene);
        let sinks_now = present_in(order, current);
        let call = lifted.len() as u64;
        let look = look_first.then_some(&lifted[..]);
        let (moved, unmovable) = r.try_move_one(current, &sinks_now, call, false, look)?;
        progress.could_not_move(unmovable);
        let sink = match moved {
            MoveResult::Moved(o) => {
                progress.moved(o);
                return Ok(Tried::Progress);
            }
            MoveResult::Disturbed => return Ok(Tried::Progress),
            MoveResult::NotMoved { picked } => {
                return Ok(Tried::Nothing {
                    any_pick: any_pick || picked,
                    lifted,
                    now,
                })
            }
            MoveResult::LookFirst(o) => o,
        };
        r.tracker.event(&format!(
            "{sink} cannot be moved for want of a place: looking behind it \
             before moving objects ranked after it"
        ));
        lifted.push(sink);
        match r.move_or_placeback(current, sink, call)? {
            MopResult::Failed { picked } => any_pick |= picked,
            MopResult::Disturbed | MopResult::Discovered => return Ok(Tried::Progress),
            MopResult::PutDown(_, true) => {
                progress.moved(sink);
                return Ok(Tried::Progress);
            }
            MopResult::PutDown(fresh, false) => {
                any_pick = true;
                now = Some(fresh);
            }
        }
    }
}

/// The objects of `order` that `scene` still has, in order.
fn present_in(order: &[ObjectId], scene: &Scene) -> Vec<ObjectId> {
    order
        .iter()
        .copied()
        .filter(|s| scene.obs.objects.objects.iter().any(|o| o.id == *s))
        .collect()
}

/// Moves to the next resolution level (the caller checks there is one).
fn escalate<C: Cell + ?Sized>(r: &mut Runner<'_, C>) {
    r.level += 1;
    let next = r.level();
    r.tracker
        .event(&format!("escalating to resolution {}", next.describe()));
}

/// A failure detected at the current resolution: refine it (`Ok`) or, at
/// the last level, stop with "infeasible up to resolution …".
fn fail_or_escalate<C: Cell + ?Sized>(r: &mut Runner<'_, C>, reason: String) -> Result<(), Halt> {
    let level = r.level();
    r.tracker.event(&format!(
        "failure at resolution {}: {reason}",
        level.describe()
    ));
    if r.level < r.cfg.max_escalations {
        escalate(r);
        return Ok(());
    }
    Err(Halt(format!(
        "infeasible up to resolution {}: {reason}",
        level.describe()
    )))
}
