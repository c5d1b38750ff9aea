//! Tests of where put-downs keep clear of and what they keep reachable.

use super::*;
use crate::mock::{MockCell, TABLE_Z};
use rummage_msgs::graph::GraphEdge;
use rummage_msgs::task::TargetSpec;

/// An rc-heuristic request for the target, seed 1.
fn rc_request() -> TaskRequest {
    TaskRequest {
        target: TargetSpec::Name("target".into()),
        algorithm: Some(Algorithm::RcHeuristic),
        seed: Some(1),
        time_limit_s: None,
        prior: None,
    }
}

#[test]
fn a_moved_blocker_keeps_clear_of_what_it_blocked_its_corridor_and_its_old_spots() {
    let mut cell = MockCell::new();
    cell.add(1, 1, 0.95, 0.10, TABLE_Z)
        .add(2, 1, 0.80, 0.20, TABLE_Z);
    let (request, cfg) = (rc_request(), PlannerConfig::default());
    let mut noop = |_: &rummage_msgs::task::PlannerState, _: &str| {};
    let mut r = Runner::new(&mut cell, &request, &cfg, Algorithm::RcHeuristic, &mut noop);
    let scene = r.sense().unwrap();
    // o1's grasps are blocked by o2.
    let graph = DependencyGraph {
        edges: vec![GraphEdge {
            from: ObjectId(1),
            to: ObjectId(2),
            relation: Relation::GraspBlockedBy,
            weight: 0.5,
        }],
        ..Default::default()
    };
    r.note_graph(&scene, &graph, None);
    let reach = 0.02;
    let zones = r.keep_clear_of(&scene, ObjectId(2), reach);
    let inside = |x: f64, y: f64| zones.iter().any(|k| k.contains(x, y));
    let (kc, corridor) = (cfg.keep_clear_m, cfg.keep_clear_corridor_m);
    // Around o1, and along the way from o1 towards the arm.
    assert!(inside(0.95, 0.10 + kc + reach - 0.005));
    let toward = [cfg.reach_origin_xy[0] - 0.95, cfg.reach_origin_xy[1] - 0.10];
    let d = toward[0].hypot(toward[1]);
    let along = |t: f64| (0.95 + toward[0] / d * t, 0.10 + toward[1] / d * t);
    let (x, y) = along(corridor - 0.01);
    assert!(inside(x, y), "the corridor");
    let (x, y) = along(corridor + 0.5 * kc + reach + 0.05);
    assert!(!inside(x, y), "past the corridor");
    // Around o2's own spot, where it blocked.
    assert!(inside(0.80 + kc - 0.005, 0.20));
    // Far from all of it: free.
    assert!(!inside(0.70, -0.30));
    // o1 itself keeps clear of nothing it blocked (it blocked nothing).
    let zones = r.keep_clear_of(&scene, ObjectId(1), reach);
    assert!(zones.iter().all(|k| !k.contains(0.80, 0.20)));
    // The random baseline keeps clear of nothing.
    r.algorithm = Algorithm::Random;
    assert!(r.keep_clear_of(&scene, ObjectId(2), reach).is_empty());
}

#[test]
fn a_put_down_keeps_the_targets_needs_nearest_first_then_what_it_blocked() {
    let mut cell = MockCell::new();
    cell.add(1, 1, 0.95, 0.10, TABLE_Z)
        .add(2, 1, 0.80, 0.20, TABLE_Z)
        .add(3, 1, 0.85, -0.10, TABLE_Z)
        .add(4, 1, 0.75, -0.20, TABLE_Z);
    let (request, cfg) = (rc_request(), PlannerConfig::default());
    let mut noop = |_: &rummage_msgs::task::PlannerState, _: &str| {};
    let mut r = Runner::new(&mut cell, &request, &cfg, Algorithm::RcHeuristic, &mut noop);
    let scene = r.sense().unwrap();
    let edge = |from: u32, to: u32| GraphEdge {
        from: ObjectId(from),
        to: ObjectId(to),
        relation: Relation::GraspBlockedBy,
        weight: 0.5,
    };
    // Target o1 ← o2 ← o3; o4 blocks o2 too, and o3 blocked o4's grasps.
    let graph = DependencyGraph {
        edges: vec![edge(2, 3), edge(1, 2), edge(2, 4), edge(4, 3)],
        ..Default::default()
    };
    let ids = |v: &[u32]| v.iter().map(|&i| ObjectId(i)).collect::<Vec<_>>();
    assert_eq!(reached_from(&graph, ObjectId(1)), ids(&[1, 2, 3, 4]));
    r.note_graph(&scene, &graph, Some(ObjectId(1)));
    assert_eq!(r.keep_reachable_for(ObjectId(3)), ids(&[1, 2, 4]));
    // Before the target is found: only what the moved object blocked.
    r.note_graph(&scene, &graph, None);
    assert_eq!(r.keep_reachable_for(ObjectId(3)), ids(&[2, 4]));
    r.cfg.keep_reachable_max = 1;
    assert_eq!(r.keep_reachable_for(ObjectId(3)), ids(&[2]));
    r.cfg.keep_reachable_max = 0;
    assert!(r.keep_reachable_for(ObjectId(3)).is_empty());
    r.cfg.keep_reachable_max = 8;
    r.algorithm = Algorithm::Random;
    assert!(r.keep_reachable_for(ObjectId(3)).is_empty());
}
