//! End-to-end tests of the pipelines against the scripted [`MockCell`].

use crate::cell::{Cell, CellError, Observation};
use crate::config::PlannerConfig;
use crate::mock::{MockCell, Region, TABLE_Z};
use crate::runner::{run, TaskOutcome};
use rummage_msgs::graph::Relation;
use rummage_msgs::motion::{PlanReply, PlanRequest};
use rummage_msgs::robot::{ExecuteReply, ExecuteRequest};
use rummage_msgs::task::{
    ActionOutcome, Algorithm, Phase, PlannerState, TargetSpec, TargetStatus, TaskRequest,
};
use rummage_msgs::ObjectId;

fn request(algorithm: Algorithm, seed: u64) -> TaskRequest {
    TaskRequest {
        target: TargetSpec::Name("target".into()),
        algorithm: Some(algorithm),
        seed: Some(seed),
        time_limit_s: None,
        prior: None,
    }
}

/// A wall (1) hides the target (9); a free cube (2); a slab (4) on a cube (3).
fn hidden_scene() -> MockCell {
    let mut m = MockCell::new();
    m.add(1, 2, 0.82, 0.0, TABLE_Z)
        .add(9, 0, 0.92, 0.0, TABLE_Z)
        .add(2, 1, 0.75, 0.25, TABLE_Z)
        .add(3, 1, 0.95, -0.25, TABLE_Z);
    let top = m.top(3);
    m.add(4, 3, 0.95, -0.25, top);
    m.regions.push(Region {
        by: Some(ObjectId(1)),
        min: [0.84, -0.09, 0.90],
        max: [1.07, 0.09, 1.06],
    });
    m
}

/// The target is hidden forever in a corner region nothing uncovers.
fn hide_forever(m: &mut MockCell) {
    m.add(9, 0, 1.02, 0.3, TABLE_Z);
    m.regions.push(Region {
        by: None,
        min: [0.98, 0.26, 0.90],
        max: [1.07, 0.35, 1.0],
    });
}

fn go(cell: &mut MockCell, req: &TaskRequest, cfg: &PlannerConfig) -> TaskOutcome {
    let mut noop = |_: &PlannerState, _: &str| {};
    let out = run(cell, req, cfg, &mut noop);
    assert!(
        cell.violations.is_empty(),
        "safety violations: {:?}",
        cell.violations
    );
    out
}

#[test]
fn rc_variants_retrieve_the_hidden_target() {
    for alg in [Algorithm::RcHeuristic, Algorithm::RcUniform] {
        for seed in 0..4 {
            let mut cell = hidden_scene();
            let out = go(&mut cell, &request(alg, seed), &PlannerConfig::default());
            assert!(out.success, "{alg} seed {seed}: {:?}", out.failure);
            assert_eq!(cell.retrieved, Some(ObjectId(9)));
            assert_eq!(out.state.phase, Phase::Succeeded);
            assert_eq!(out.state.target, TargetStatus::Retrieved);
            let last = out.state.actions.last().unwrap();
            assert_eq!(last.kind, "retrieve");
            assert_eq!(last.outcome, ActionOutcome::Executed);
            // Every executed pick is followed by a place of the same object.
            let exec: Vec<_> = out
                .state
                .actions
                .iter()
                .filter(|a| a.outcome == ActionOutcome::Executed)
                .collect();
            for w in exec.windows(2) {
                if w[0].kind == "pick" {
                    assert!(w[1].kind.starts_with("place") || w[1].kind == "move_out_of_view");
                    assert_eq!(w[0].object, w[1].object);
                }
            }
        }
    }
}

#[test]
fn a_refused_pick_is_planned_strictly_next_time() {
    for alg in [
        Algorithm::RcHeuristic,
        Algorithm::RcUniform,
        Algorithm::Random,
    ] {
        let mut cell = hidden_scene();
        cell.refuse_loose_picks.insert(ObjectId(1));
        let out = go(&mut cell, &request(alg, 1), &PlannerConfig::default());
        assert!(out.success, "{alg}: {:?}", out.failure);
        let refused: Vec<_> = out
            .state
            .actions
            .iter()
            .filter(|a| matches!(a.outcome, ActionOutcome::Refused { .. }))
            .collect();
        assert!(refused.len() <= 1, "{alg}: refused again: {refused:?}");
        assert!(refused.iter().all(|a| a.object == Some(ObjectId(1))));
    }
}

#[test]
fn heuristic_moves_the_big_occluder_first() {
    let mut cell = hidden_scene();
    let out = go(
        &mut cell,
        &request(Algorithm::RcHeuristic, 1),
        &PlannerConfig::default(),
    );
    assert!(out.success);
    // The wall's stack hides almost everything: it is moved first, then the target comes out.
    assert!(
        cell.executed[0].0.ends_with("pick-o1"),
        "{:?}",
        cell.executed
    );
    assert_eq!(out.actions_executed, 3);
}

#[test]
fn first_graph_has_hidden_by_edges_and_below() {
    let mut cell = hidden_scene();
    let mut graphs = vec![];
    let mut obs = |s: &PlannerState, _: &str| {
        if let Some(g) = &s.graph {
            if graphs.last() != Some(g) {
                graphs.push(g.clone());
            }
        }
    };
    let out = run(
        &mut cell,
        &request(Algorithm::RcHeuristic, 0),
        &PlannerConfig::default(),
        &mut obs,
    );
    assert!(out.success);
    let g = &graphs[0];
    assert!(g.nodes.iter().any(|n| n.virtual_node && n.target));
    assert!(g
        .edges
        .iter()
        .any(|e| e.relation == Relation::Below && e.from == ObjectId(3) && e.to == ObjectId(4)));
    let hidden: f64 = g
        .edges
        .iter()
        .filter(|e| e.relation == Relation::HiddenBy)
        .map(|e| e.weight)
        .sum();
    assert!((hidden - 1.0).abs() < 1e-9);
    let sinks: Vec<_> = g.nodes.iter().filter(|n| n.sink).map(|n| n.id).collect();
    assert_eq!(sinks, vec![ObjectId(1), ObjectId(2), ObjectId(4)]);
    let wall = g.nodes.iter().find(|n| n.id == ObjectId(1)).unwrap();
    assert!(wall.rank.unwrap() > 0.9);
    // After the wall moved, the target is a real node.
    assert!(graphs[1]
        .nodes
        .iter()
        .any(|n| n.id == ObjectId(9) && n.target && n.sink));
}

#[test]
fn mutual_grasp_blocking_fails_with_no_object_can_be_grasped() {
    let mut cell = MockCell::new();
    cell.add(1, 1, 0.8, 0.0, TABLE_Z)
        .add(2, 1, 0.8, 0.1, TABLE_Z);
    cell.blocks = vec![(ObjectId(1), ObjectId(2)), (ObjectId(2), ObjectId(1))];
    hide_forever(&mut cell);
    for alg in [Algorithm::RcHeuristic, Algorithm::RcUniform] {
        let mut c = MockCell::new();
        c.add(1, 1, 0.8, 0.0, TABLE_Z).add(2, 1, 0.8, 0.1, TABLE_Z);
        c.blocks = cell.blocks.clone();
        hide_forever(&mut c);
        let out = go(&mut c, &request(alg, 3), &PlannerConfig::default());
        assert!(!out.success);
        let f = out.failure.unwrap();
        assert!(f.starts_with("infeasible up to resolution level 2"), "{f}");
        assert!(f.ends_with("no object can be grasped"), "{f}");
        assert_eq!(out.resolution_level, 2);
        assert_eq!(out.iterations, 3);
        assert!(c.executed.is_empty());
        // The graph shows the two blocking edges and no sink.
        let g = out.state.graph.unwrap();
        assert_eq!(
            g.edges
                .iter()
                .filter(|e| e.relation == Relation::GraspBlockedBy)
                .count(),
            2
        );
        assert!(g.nodes.iter().all(|n| !n.sink));
    }
    // The random baseline stops too (nothing can ever change).
    let out = go(
        &mut cell,
        &request(Algorithm::Random, 0),
        &PlannerConfig::default(),
    );
    assert_eq!(out.failure.as_deref(), Some("no object can be grasped"));
}

#[test]
fn a_deadlock_beside_a_movable_object_escalates_then_explores_without_giving_up() {
    // The wall (1) hides the target; it and the cube behind it (2) block
    // each other's grasps; a free cube (3), hiding a little, can always be
    // moved.
    let scene = || stuck_wall_scene(false);
    let cfg = PlannerConfig {
        max_iterations: 40,
        ..PlannerConfig::default()
    };
    for alg in [Algorithm::RcHeuristic, Algorithm::RcUniform] {
        let mut c = scene();
        let mut events = Vec::new();
        let mut observe = |_: &PlannerState, msg: &str| events.push(msg.to_string());
        let out = run(&mut c, &request(alg, 5), &cfg, &mut observe);
        assert!(c.violations.is_empty(), "{:?}", c.violations);
        assert!(!out.success);
        // A stall is no proof: the task goes on to its iteration cap.
        let f = out.failure.unwrap();
        assert!(f.starts_with("iteration limit"), "{f}");
        assert_eq!(out.resolution_level, 2);
        // Each level ends with a stall after stall_iterations moves of the
        // free cube; the finest level then samples every sink uniformly.
        let per_level = cfg.stall_iterations as usize;
        let stalls: Vec<usize> = events
            .iter()
            .enumerate()
            .filter(|(_, e)| e.contains("no progress"))
            .map(|(i, _)| i)
            .collect();
        assert_eq!(stalls.len(), 3, "{events:?}");
        assert!(events[stalls[2]].contains("sampling every pickable object uniformly"));
        assert!(
            c.executed.iter().all(|(_, what)| what.contains("o3")),
            "{:?}",
            c.executed
        );
        let moves = c.executed.len() / 2;
        assert!(moves > 3 * per_level, "{moves} moves");
    }
    // Without stall detection (the paper's loop) the task also runs into
    // its iteration cap, at the first resolution.
    let mut c = scene();
    let paper = PlannerConfig {
        stall_iterations: 0,
        max_iterations: 25,
        ..PlannerConfig::default()
    };
    let out = go(&mut c, &request(Algorithm::RcHeuristic, 5), &paper);
    assert!(!out.success);
    assert!(out.failure.unwrap().starts_with("iteration limit"));
    assert_eq!(out.resolution_level, 0);
}

/// The moved objects of `cell`'s executed picks, in order.
fn moved_objects(cell: &MockCell) -> Vec<String> {
    cell.executed
        .iter()
        .filter(|(_, what)| what.starts_with("pick "))
        .map(|(_, what)| what.trim_start_matches("pick ").to_string())
        .collect()
}

#[test]
fn an_object_juggled_between_blocking_spots_is_tried_after_the_others() {
    // The wall (2) hides the target; a cube (1) blocks the wall's grasps
    // wherever it is put down, so moving it changes nothing (the paper's
    // "juggling"); it is the only sink a path from the target reaches,
    // so TryMoveOne picks it first every time. A free cube (3) stands aside.
    let scene = || {
        let mut m = MockCell::new();
        m.add(2, 2, 0.82, 0.0, TABLE_Z)
            .add(9, 0, 0.92, 0.0, TABLE_Z)
            .add(1, 1, 0.75, 0.12, TABLE_Z)
            .add(3, 1, 0.75, -0.25, TABLE_Z);
        m.blocks_anywhere = vec![(ObjectId(2), ObjectId(1))];
        m.regions.push(Region {
            by: Some(ObjectId(2)),
            min: [0.84, -0.09, 0.90],
            max: [1.07, 0.09, 1.06],
        });
        m
    };
    let run_with = |juggle_moves: u32| {
        let cfg = PlannerConfig {
            juggle_moves,
            max_iterations: 8,
            ..PlannerConfig::default()
        };
        let mut c = scene();
        let mut events = Vec::new();
        let mut observe = |_: &PlannerState, msg: &str| events.push(msg.to_string());
        let out = run(
            &mut c,
            &request(Algorithm::RcHeuristic, 5),
            &cfg,
            &mut observe,
        );
        assert!(c.violations.is_empty(), "{:?}", c.violations);
        assert!(!out.success);
        (moved_objects(&c), events)
    };
    let (off, _) = run_with(0);
    assert_eq!(off[..3], ["o1", "o1", "o1"], "{off:?}");
    let (on, events) = run_with(2);
    assert_eq!(on[..3], ["o1", "o1", "o3"], "{on:?}");
    assert!(
        events
            .iter()
            .any(|e| e.starts_with("o1 moved 2+ times while the dependency graph stayed the same")),
        "{events:?}"
    );
}

#[test]
fn no_free_placement_fails_with_no_object_can_be_placed() {
    let mut cell = MockCell::new();
    cell.unknown_space = true;
    cell.add(1, 1, 0.8, 0.0, TABLE_Z);
    hide_forever(&mut cell);
    let out = go(
        &mut cell,
        &request(Algorithm::RcHeuristic, 0),
        &PlannerConfig::default(),
    );
    assert!(!out.success);
    let f = out.failure.clone().unwrap();
    assert!(f.starts_with("infeasible up to resolution level 2"), "{f}");
    // The verdict names every object tried and why it failed.
    assert!(
        f.ends_with(
            "no object can be placed (tried o1: no free spot off its current one, \
             then lifted: nothing new behind it; put back)"
        ),
        "{f}"
    );
    // Each level tried MoveOrPlaceback: pick, lift out of view, put back.
    let kinds = executed_kinds(&out);
    assert_eq!(kinds, ["pick", "move_out_of_view", "place_back"].repeat(3));
    // TryMoveOne planned no pick of an object with nowhere to go: the
    // only pick plans are MoveOrPlaceback's, one per level.
    let picks = cell
        .plan_log
        .iter()
        .filter(|(_, goal)| goal.starts_with("Pick"))
        .count();
    assert_eq!(picks, 3, "{:?}", cell.plan_log);
    // The object ends where it started.
    assert_eq!(cell.objects[0].pose, cell.objects[0].initial);
}

#[test]
fn move_or_placeback_plans_each_sink_in_the_map_left_by_the_one_before() {
    // No free placement anywhere: every level lifts each cube out of view
    // and puts it back. Each lift and put-down makes a new map, and the
    // second cube's pick must name it, not the iteration's first map.
    let mut cell = MockCell::new();
    cell.unknown_space = true;
    cell.add(1, 1, 0.8, 0.0, TABLE_Z)
        .add(2, 1, 0.8, 0.2, TABLE_Z);
    hide_forever(&mut cell);
    let out = go(
        &mut cell,
        &request(Algorithm::RcHeuristic, 0),
        &PlannerConfig::default(),
    );
    let f = out.failure.unwrap();
    assert!(f.contains("no object can be placed (tried o1: "), "{f}");
    assert!(f.contains("; o2: "), "{f}");
    let stale: Vec<&str> = out
        .state
        .actions
        .iter()
        .filter_map(|a| match &a.outcome {
            ActionOutcome::Failed { reason } if reason.contains("stale map") => {
                Some(a.description.as_str())
            }
            _ => None,
        })
        .collect();
    assert!(stale.is_empty(), "planned in an old map: {stale:?}");
    let lifted: Vec<Option<ObjectId>> = out
        .state
        .actions
        .iter()
        .filter(|a| a.outcome == ActionOutcome::Executed && a.kind == "move_out_of_view")
        .map(|a| a.object)
        .collect();
    assert_eq!(
        lifted.len(),
        6,
        "both cubes at each of the 3 levels: {lifted:?}"
    );
    assert!(lifted.contains(&Some(ObjectId(1))) && lifted.contains(&Some(ObjectId(2))));
}

/// The kinds of the executed actions, in order.
fn executed_kinds(out: &TaskOutcome) -> Vec<&str> {
    out.state
        .actions
        .iter()
        .filter(|a| a.outcome == ActionOutcome::Executed)
        .map(|a| a.kind.as_str())
        .collect()
}

/// A wall hides the target, and no space is free to put anything down:
/// only MoveOrPlaceback's lift and look can find it.
fn lift_and_look_scene() -> MockCell {
    let mut cell = MockCell::new();
    cell.unknown_space = true;
    cell.add(1, 2, 0.82, 0.0, TABLE_Z)
        .add(9, 0, 0.92, 0.0, TABLE_Z);
    cell.regions.push(Region {
        by: Some(ObjectId(1)),
        min: [0.84, -0.09, 0.90],
        max: [1.07, 0.09, 1.06],
    });
    cell
}

#[test]
fn move_or_placeback_discovers_the_target_then_retrieves_it() {
    let mut cell = lift_and_look_scene();
    let out = go(
        &mut cell,
        &request(Algorithm::RcHeuristic, 0),
        &PlannerConfig::default(),
    );
    assert!(out.success, "{:?}", out.failure);
    let kinds = executed_kinds(&out);
    assert_eq!(
        kinds,
        ["pick", "move_out_of_view", "place_back", "retrieve"]
    );
    assert_eq!(out.resolution_level, 0);
}

#[test]
fn stacked_target_is_uncovered_top_first() {
    let mut cell = MockCell::new();
    cell.add(9, 0, 0.9, 0.0, TABLE_Z);
    let top = cell.top(9);
    cell.add(4, 3, 0.9, 0.0, top);
    cell.add(2, 1, 0.75, 0.2, TABLE_Z);
    let out = go(
        &mut cell,
        &request(Algorithm::RcUniform, 5),
        &PlannerConfig::default(),
    );
    assert!(out.success);
    // The target was discovered from the start but only retrieved once the slab moved.
    let slab_moved = cell
        .executed
        .iter()
        .position(|e| e.0.ends_with("place-o4"))
        .unwrap();
    let retrieved = cell
        .executed
        .iter()
        .position(|e| e.0.ends_with("retrieve-o9"))
        .unwrap();
    assert!(slab_moved < retrieved);
}

#[test]
fn random_baseline_retrieves_the_hidden_target() {
    for seed in 0..4 {
        let mut cell = hidden_scene();
        let out = go(
            &mut cell,
            &request(Algorithm::Random, seed),
            &PlannerConfig::default(),
        );
        let log = action_log(&out);
        assert!(out.success, "seed {seed}: {:?} {log:#?}", out.failure);
        assert_eq!(out.state.algorithm, Algorithm::Random);
        assert_eq!(cell.retrieved, Some(ObjectId(9)));
    }
}

/// A cancel that arrives while an object is lifted out of view stops the
/// task only after that object is down again: the robot is left safe.
#[test]
fn a_cancel_while_holding_puts_the_object_down_first() {
    let mut cell = lift_and_look_scene();
    // Cancelled after the pick and the lift out of view.
    cell.cancel_after = Some(2);
    let out = go(
        &mut cell,
        &request(Algorithm::RcHeuristic, 0),
        &PlannerConfig::default(),
    );
    assert_eq!(out.failure.as_deref(), Some("cancelled"));
    assert_eq!(cell.held, None, "the robot still holds an object");
    assert_eq!(cell.retrieved, None);
    let kinds = executed_kinds(&out);
    assert_eq!(kinds, ["pick", "move_out_of_view", "place_back"]);
}

/// A cancel between actions, with nothing held, stops at once.
#[test]
fn a_cancel_with_an_empty_gripper_stops_at_the_next_step() {
    let mut cell = hidden_scene();
    cell.cancel_after = Some(2);
    let out = go(
        &mut cell,
        &request(Algorithm::RcHeuristic, 1),
        &PlannerConfig::default(),
    );
    assert_eq!(out.failure.as_deref(), Some("cancelled"));
    assert_eq!(cell.held, None);
    assert_eq!(cell.executed.len(), 2, "{:?}", cell.executed);
}

#[test]
fn time_limit_stops_the_task() {
    let mut cell = hidden_scene();
    cell.exec_time_s = 100.0;
    let mut req = request(Algorithm::RcHeuristic, 1);
    req.time_limit_s = Some(150.0);
    let out = go(&mut cell, &req, &PlannerConfig::default());
    assert_eq!(out.failure.as_deref(), Some("time limit"));
    assert_eq!(out.state.phase, Phase::Failed);
    assert!(out.state.timings.execution_s >= 150.0);
}

/// A scene with many sinks and a flaky planner, so TryMoveOne walks through
/// several candidates and the k-sized batches differ.
fn busy_scene() -> MockCell {
    let mut m = hidden_scene();
    for (n, (x, y)) in [
        (0.72, -0.3),
        (0.72, -0.1),
        (0.72, 0.1),
        (1.02, 0.3),
        (0.95, 0.2),
        (0.72, 0.32),
    ]
    .into_iter()
    .enumerate()
    {
        m.add(20 + n as u32, 1, x, y, TABLE_Z);
    }
    m.pick_fail_mod = Some(3);
    m.place_fail_mod = Some(4);
    m
}

fn fingerprint(out: &TaskOutcome) -> Vec<(String, Option<ObjectId>, String, String)> {
    out.state
        .actions
        .iter()
        .map(|a| {
            (
                a.kind.clone(),
                a.object,
                format!("{:?}", a.outcome),
                a.description.clone(),
            )
        })
        .collect()
}

#[test]
fn results_do_not_depend_on_worker_count() {
    let mut walked_past_failures = false;
    for alg in [Algorithm::RcUniform, Algorithm::RcHeuristic] {
        for seed in 0..3 {
            let mut runs = vec![];
            for workers in [1usize, 2, 8] {
                let mut cell = busy_scene();
                cell.workers = workers;
                let out = go(&mut cell, &request(alg, seed), &PlannerConfig::default());
                runs.push((
                    workers,
                    out.success,
                    cell.executed.clone(),
                    fingerprint(&out),
                ));
            }
            for r in &runs[1..] {
                assert_eq!(r.1, runs[0].1, "{alg} seed {seed} k={}", r.0);
                assert_eq!(
                    r.2, runs[0].2,
                    "{alg} seed {seed}: executed differs at k={}",
                    r.0
                );
                assert_eq!(
                    r.3, runs[0].3,
                    "{alg} seed {seed}: log differs at k={}",
                    r.0
                );
            }
            assert!(runs[0].1, "{alg} seed {seed} should succeed");
            walked_past_failures |= runs[0].3.iter().any(|a| a.2.contains("Failed"));
        }
    }
    // The flaky planner made TryMoveOne walk past failed candidates.
    assert!(walked_past_failures);
    // And the configured top_k overrides the worker count the same way.
    let mut a = busy_scene();
    let cfg = PlannerConfig {
        top_k: 3,
        ..PlannerConfig::default()
    };
    let oa = go(&mut a, &request(Algorithm::RcUniform, 7), &cfg);
    let mut b = busy_scene();
    let ob = go(
        &mut b,
        &request(Algorithm::RcUniform, 7),
        &PlannerConfig::default(),
    );
    assert_eq!(a.executed, b.executed);
    assert_eq!(fingerprint(&oa), fingerprint(&ob));
}

#[test]
fn seeds_change_choices() {
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..6 {
        let mut cell = busy_scene();
        go(
            &mut cell,
            &request(Algorithm::RcUniform, seed),
            &PlannerConfig::default(),
        );
        seen.insert(cell.executed.first().cloned().unwrap().1);
    }
    assert!(seen.len() > 1, "{seen:?}");
}

#[test]
fn observer_sees_phases_and_actions() {
    let mut cell = hidden_scene();
    let mut phases = vec![];
    let mut messages = 0;
    let mut obs = |s: &PlannerState, m: &str| {
        messages += 1;
        assert!(!m.is_empty());
        if phases.last() != Some(&s.phase) {
            phases.push(s.phase);
        }
    };
    let out = run(
        &mut cell,
        &request(Algorithm::RcHeuristic, 0),
        &PlannerConfig::default(),
        &mut obs,
    );
    assert!(out.success);
    for p in [
        Phase::Sensing,
        Phase::Ranking,
        Phase::TryMoveOne,
        Phase::Retrieving,
        Phase::Succeeded,
    ] {
        assert!(phases.contains(&p), "{p:?} missing from {phases:?}");
    }
    assert!(messages > 10);
    assert!(out.state.task_id.as_deref() == Some("task-0"));
    assert!(out.state.timings.execution_s > 0.0 && out.state.timings.planning_s >= 0.0);
    // Executed actions carry execution times and planning times.
    for a in out
        .state
        .actions
        .iter()
        .filter(|a| a.outcome == ActionOutcome::Executed)
    {
        assert!(a.execution_s > 0.0 && a.planning_s > 0.0, "{a:?}");
    }
}

#[test]
fn unknown_target_model_fails_cleanly() {
    let mut cell = hidden_scene();
    let mut req = request(Algorithm::RcHeuristic, 0);
    req.target = TargetSpec::Name("unicorn".into());
    let out = go(&mut cell, &req, &PlannerConfig::default());
    assert!(out.failure.unwrap().contains("unicorn"));
}

/// Loses the first reply of every execute request (after executing it).
struct LossyCell {
    inner: MockCell,
    lost: Vec<String>,
}

impl Cell for LossyCell {
    fn sense(&mut self) -> Result<Observation, CellError> {
        self.inner.sense()
    }
    fn plan(&mut self, requests: Vec<PlanRequest>) -> Vec<Result<PlanReply, CellError>> {
        self.inner.plan(requests)
    }
    fn execute(&mut self, request: ExecuteRequest) -> Result<ExecuteReply, CellError> {
        let id = request.action_id.clone();
        let r = self.inner.execute(request);
        if !self.lost.contains(&id) {
            self.lost.push(id);
            return Err(CellError::Execute("reply lost".into()));
        }
        r
    }
    fn workers(&self) -> usize {
        1
    }
}

#[test]
fn lost_execute_replies_are_retried_without_moving_twice() {
    let mut cell = LossyCell {
        inner: hidden_scene(),
        lost: vec![],
    };
    let mut noop = |_: &PlannerState, _: &str| {};
    let out = run(
        &mut cell,
        &request(Algorithm::RcHeuristic, 1),
        &PlannerConfig::default(),
        &mut noop,
    );
    assert!(out.success, "{:?}", out.failure);
    assert!(
        cell.inner.violations.is_empty(),
        "{:?}",
        cell.inner.violations
    );
    // Each action id moved the robot once.
    let mut ids: Vec<_> = cell.inner.executed.iter().map(|e| e.0.clone()).collect();
    let n = ids.len();
    ids.dedup();
    assert_eq!(ids.len(), n);
    assert_eq!(cell.lost.len(), n);
}

#[test]
fn an_object_that_cannot_be_put_down_stops_the_task() {
    let mut cell = MockCell::new();
    cell.add(1, 1, 0.8, 0.0, TABLE_Z)
        .add(2, 1, 0.8, 0.15, TABLE_Z);
    hide_forever(&mut cell);
    cell.place_fails = true;
    let out = go(
        &mut cell,
        &request(Algorithm::RcUniform, 0),
        &PlannerConfig::default(),
    );
    let f = out.failure.unwrap();
    // TryMoveOne found no place plan, MoveOrPlaceback lifted a sink out of
    // view and then could not even put it back: nothing else is safe.
    assert!(f.starts_with("cannot put down the held object"), "{f}");
    assert!(out
        .state
        .actions
        .iter()
        .any(|a| a.kind == "place" && matches!(a.outcome, ActionOutcome::Failed { .. })));
    assert_eq!(out.state.phase, Phase::Failed);
}

/// The wall (1) hides the target (9) and fits nowhere: the back of the
/// table and the front around the wall are unseen forever (thin slabs at
/// table level), a 16 × 16 cm square (front left) holds one cube but not
/// the wall, and the 16 × 29 cm strip front right is in cube 2's shadow.
/// Cubes 3 and 4 cast none.
fn wall_fits_behind_cube_2() -> MockCell {
    let mut m = MockCell::new();
    m.add(1, 2, 0.80, 0.02, TABLE_Z)
        .add(9, 0, 0.92, 0.0, TABLE_Z)
        .add(2, 1, 1.00, -0.25, TABLE_Z)
        .add(3, 1, 1.00, 0.25, TABLE_Z)
        .add(4, 1, 0.95, -0.15, TABLE_Z);
    let slab = |by: Option<u32>, x: [f64; 2], y: [f64; 2]| Region {
        by: by.map(ObjectId),
        min: [x[0], y[0], 0.90],
        max: [x[1], y[1], 0.905],
    };
    m.regions.push(Region {
        by: Some(ObjectId(1)),
        min: [0.84, -0.09, 0.90],
        max: [1.07, 0.09, 1.06],
    });
    m.regions.push(slab(None, [0.83, 1.07], [-0.35, 0.35]));
    // Around the wall's own spot (a gap too small for anything).
    m.regions.push(slab(None, [0.67, 0.78], [-0.06, 0.19]));
    m.regions.push(slab(None, [0.78, 0.83], [0.10, 0.19]));
    m.regions.push(slab(Some(2), [0.67, 0.83], [-0.35, -0.06]));
    m
}

/// One line per action (kind, object, outcome), for failure messages.
fn action_log(out: &TaskOutcome) -> Vec<String> {
    out.state
        .actions
        .iter()
        .map(|a| format!("{} {:?} {:?}", a.kind, a.object, a.outcome))
        .collect()
}

/// The objects in the order they were first moved (picked and placed).
fn first_moves(out: &TaskOutcome) -> Vec<ObjectId> {
    let mut seen = Vec::new();
    for a in &out.state.actions {
        if a.kind == "place" && a.outcome == ActionOutcome::Executed {
            if let Some(o) = a.object.filter(|o| !seen.contains(o)) {
                seen.push(o);
            }
        }
    }
    seen
}

#[test]
fn the_object_whose_shadow_holds_the_only_place_of_an_unplaceable_wall_moves_next() {
    let (wall, cube2) = (ObjectId(1), ObjectId(2));
    // Without the look behind the wall first (which finds the target
    // there and ends the task before anything is placed).
    let base = PlannerConfig {
        look_before_moving_others: false,
        ..PlannerConfig::default()
    };
    for seed in 0..8 {
        let mut cell = wall_fits_behind_cube_2();
        let out = go(&mut cell, &request(Algorithm::RcHeuristic, seed), &base);
        let log = action_log(&out);
        assert!(out.success, "seed {seed}: {:?} {log:#?}", out.failure);
        // The wall was tried first and fitted nowhere; cube 2 moved next,
        // then the wall, into the strip cube 2 no longer shadows.
        let place_failed = |a: &&rummage_msgs::task::ActionRecord| {
            a.kind == "place"
                && a.object == Some(wall)
                && matches!(&a.outcome, ActionOutcome::Failed { reason } if reason == "no valid placement")
        };
        assert!(
            out.state.actions.iter().any(|a| place_failed(&a)),
            "seed {seed}"
        );
        assert_eq!(first_moves(&out)[..2], [cube2, wall], "seed {seed}");
        let w = cell.objects.iter().find(|o| o.id == wall).unwrap();
        assert!(w.pose.position[1] < -0.05, "seed {seed}: {:?}", w.pose);
    }
    // The paper's order tries the cubes alike: on some seed a cube that
    // opens nothing takes the one free square first.
    let distractor_first = (0..8).any(|seed| {
        let mut cell = wall_fits_behind_cube_2();
        let cfg = PlannerConfig {
            place_blockers_first: false,
            time_limit_s: 60.0,
            ..base.clone()
        };
        let out = go(&mut cell, &request(Algorithm::RcHeuristic, seed), &cfg);
        first_moves(&out).first().is_some_and(|&o| o != cube2)
    });
    assert!(distractor_first);
}

/// Events and outcome of a heuristic run of `cell` under `cfg`.
fn run_events(cell: &mut MockCell, seed: u64, cfg: &PlannerConfig) -> (TaskOutcome, Vec<String>) {
    let mut events = Vec::new();
    let mut observe = |_: &PlannerState, msg: &str| events.push(msg.to_string());
    let out = run(
        cell,
        &request(Algorithm::RcHeuristic, seed),
        cfg,
        &mut observe,
    );
    assert!(cell.violations.is_empty(), "{:?}", cell.violations);
    (out, events)
}

/// The wall (1) hides the target; it and the cube behind it (2) block
/// each other's grasps; a free cube (3), and with `with_4` a cube (4) that
/// hides a little. Each object hides the mock's `self_volume` (10 voxels)
/// besides its regions.
fn stuck_wall_scene(with_4: bool) -> MockCell {
    let mut m = MockCell::new();
    m.add(1, 2, 0.82, 0.0, TABLE_Z)
        .add(9, 0, 0.92, 0.0, TABLE_Z)
        .add(2, 1, 0.92, 0.12, TABLE_Z)
        .add(3, 1, 0.75, -0.25, TABLE_Z);
    m.blocks = vec![(ObjectId(1), ObjectId(2)), (ObjectId(2), ObjectId(1))];
    m.regions.push(Region {
        by: Some(ObjectId(1)),
        min: [0.84, -0.09, 0.90],
        max: [1.07, 0.09, 1.06],
    });
    if with_4 {
        m.add(4, 1, 0.75, 0.25, TABLE_Z);
        m.regions.push(Region {
            by: Some(ObjectId(4)),
            min: [0.78, 0.23, 0.90],
            max: [0.81, 0.27, 0.93],
        });
    }
    m
}

/// `m` where objects hide only their regions (cube 3 hides nothing).
fn nothing_hidden_by(mut m: MockCell) -> MockCell {
    m.self_volume = 0;
    m
}

#[test]
fn with_nothing_worth_moving_the_resolution_is_refined_before_anything_moves() {
    let cfg = PlannerConfig {
        max_iterations: 12,
        ..PlannerConfig::default()
    };
    let first_move = |events: &[String]| {
        events
            .iter()
            .position(|e| e.starts_with("pick executed"))
            .unwrap_or(usize::MAX)
    };
    let (_, events) = run_events(&mut nothing_hidden_by(stuck_wall_scene(false)), 5, &cfg);
    let refined: Vec<usize> = events
        .iter()
        .enumerate()
        .filter(|(_, e)| e.starts_with("no pickable object is worth moving"))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(refined.len(), 2, "{events:?}");
    assert!(refined[1] < first_move(&events), "{events:?}");
    // Without the rule, cube 3 is moved at the first resolution.
    let off = PlannerConfig {
        value_first: false,
        ..cfg
    };
    let (_, events) = run_events(&mut nothing_hidden_by(stuck_wall_scene(false)), 5, &off);
    assert!(events
        .iter()
        .all(|e| !e.starts_with("no pickable object is worth")));
    let first_escalation = events
        .iter()
        .position(|e| e.starts_with("escalating"))
        .unwrap_or(usize::MAX);
    assert!(first_move(&events) < first_escalation, "{events:?}");
}

#[test]
fn a_sink_that_hides_something_is_moved_before_one_that_hides_nothing() {
    // Sinks: 4 (hides a little: rank ≈ 0.004, reshaped 0.001 + 6e-8) and
    // 3 (hides nothing: the floor weight, reshaped 0.001). The paper's
    // sampling takes either first about as often.
    let cfg = PlannerConfig {
        max_iterations: 2,
        ..PlannerConfig::default()
    };
    let first = |cfg: &PlannerConfig, seed: u64| {
        let mut c = nothing_hidden_by(stuck_wall_scene(true));
        run_events(&mut c, seed, cfg);
        moved_objects(&c).first().cloned()
    };
    let seeds = 0..8;
    assert!(seeds
        .clone()
        .all(|s| first(&cfg, s).as_deref() == Some("o4")));
    let off = PlannerConfig {
        value_first: false,
        ..cfg
    };
    assert!(seeds
        .clone()
        .any(|s| first(&off, s).as_deref() == Some("o3")));
}

/// The wall (1) hides the target and fits nowhere: the only free places
/// are two squares in the front row, cube 2's own and one more, too short
/// for the wall.
fn only_cubes_fit() -> MockCell {
    let mut m = MockCell::new();
    m.add(1, 2, 0.82, 0.0, TABLE_Z)
        .add(9, 0, 0.92, 0.0, TABLE_Z)
        .add(2, 1, 0.75, -0.29, TABLE_Z);
    let slab = |x: [f64; 2], y: [f64; 2]| Region {
        by: None,
        min: [x[0], y[0], 0.90],
        max: [x[1], y[1], 0.905],
    };
    m.regions.push(slab([0.67, 0.80], [-0.22, 0.35]));
    m.regions.push(slab([0.84, 1.07], [-0.22, 0.35]));
    // Around the wall's own spot (a gap too small for anything).
    m.regions.push(slab([0.80, 0.84], [-0.22, -0.08]));
    m.regions.push(slab([0.80, 0.84], [0.08, 0.35]));
    m.regions.push(slab([0.67, 0.69], [-0.35, -0.22]));
    m.regions.push(slab([0.81, 0.95], [-0.35, -0.22]));
    m.regions.push(Region {
        by: Some(ObjectId(1)),
        min: [0.84, -0.09, 0.90],
        max: [1.07, 0.09, 1.06],
    });
    m
}

#[test]
fn a_sink_with_nowhere_to_go_is_looked_behind_before_others_move() {
    let (wall, cube) = (ObjectId(1), ObjectId(2));
    let cfg = PlannerConfig {
        time_limit_s: 60.0,
        ..PlannerConfig::default()
    };
    for seed in 0..8 {
        let mut cell = only_cubes_fit();
        let out = go(&mut cell, &request(Algorithm::RcHeuristic, seed), &cfg);
        let log = action_log(&out);
        assert!(out.success, "seed {seed}: {:?} {log:#?}", out.failure);
        // The wall is lifted, the target seen behind it, the wall put
        // down, the target retrieved: cube 2 never moves.
        let kinds = executed_kinds(&out);
        assert_eq!(kinds[1], "move_out_of_view", "seed {seed}: {log:#?}");
        assert_eq!(kinds.len(), 4, "seed {seed}: {log:#?}");
        let lifted = out
            .state
            .actions
            .iter()
            .find(|a| a.kind == "move_out_of_view")
            .and_then(|a| a.object);
        assert_eq!(lifted, Some(wall), "seed {seed}");
        assert!(!first_moves(&out).contains(&cube), "seed {seed}: {log:#?}");
    }
    // Without the rule, TryMoveOne moves the cube (the only sink with a
    // spot) first.
    let off = PlannerConfig {
        look_before_moving_others: false,
        ..cfg
    };
    let mut cell = only_cubes_fit();
    let out = go(&mut cell, &request(Algorithm::RcHeuristic, 0), &off);
    assert_eq!(
        first_moves(&out).first(),
        Some(&cube),
        "{:#?}",
        action_log(&out)
    );
}
