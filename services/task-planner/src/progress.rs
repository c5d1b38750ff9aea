//! Stall detection: the RC pipeline going round in circles.
//!
//! Algorithm 1 only detects failure when no sink can be moved. When the
//! objects the target depends on are stuck (say a wall and the object
//! behind it block each other's grasps) while other sinks stay movable,
//! TryMoveOne keeps moving those other sinks and the pipeline never
//! notices that nothing changes. [`Progress`] watches the dependency graph
//! between iterations: its **signature** is the set of nodes, whether the
//! target is discovered, the **stuck** objects (those with a below or
//! grasp-blocked-by edge: not pickable now), the below edges, and the
//! grasp-blocked-by edges between stuck objects (without weights). Which
//! sink blocks a stuck object is left out: moving sinks around changes it
//! without freeing anything; hidden-by edges only say which objects stand
//! on the table.
//! A signature seen before (since the last resolution change) is no
//! change either: an object shuttled between two spots makes the graph
//! alternate between two signatures, and that is a cycle, not progress.
//! The pipeline is **stalled** when the signature has not changed for
//! `window` iterations and every current sink that a path from the target
//! reaches (every sink, when none does) was moved at least once in that
//! time, or was tried and could not be moved (no pick plan, no placement,
//! no place plan: a sink that can be lifted but put down nowhere would
//! otherwise let TryMoveOne move an unrelated sink forever). The pipeline
//! then refines the resolution (finer grasps and placements may break the
//! deadlock). A stall is no proof of infeasibility, so it never ends the
//! task: at the finest resolution the pipeline samples every sink
//! uniformly until the graph reaches a signature not seen up to the stall
//! ([`Explore`]), and goes on.
//!
//! A **juggle** is the one loop the stall check cannot see: the paper's
//! own caveat, an object moved back and forth between spots where it
//! blocks the same grasps. Its moves keep the signature unchanged, but as
//! the best-ranked sink it is chosen every time, so the other sinks never
//! move and the stall never comes. [`Progress::juggled`] names the sinks
//! moved at least `limit` times since the signature last changed; the
//! pipeline tries them after every other sink, also after those whose
//! move reveals and frees nothing (nothing is dropped).

use rummage_msgs::graph::{DependencyGraph, Relation};
use rummage_msgs::ObjectId;
use std::collections::{BTreeMap, BTreeSet, HashSet};

/// What the progress check compares between iterations.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Signature {
    nodes: BTreeSet<ObjectId>,
    target_discovered: bool,
    stuck: BTreeSet<ObjectId>,
    edges: BTreeSet<(ObjectId, ObjectId, bool)>,
}

impl Signature {
    /// The signature of `graph` (module docs).
    pub fn of(graph: &DependencyGraph, target_discovered: bool) -> Self {
        let deps = || {
            graph
                .edges
                .iter()
                .filter(|e| e.relation != Relation::HiddenBy)
        };
        let stuck: BTreeSet<ObjectId> = deps().map(|e| e.from).collect();
        Signature {
            nodes: graph.nodes.iter().map(|n| n.id).collect(),
            target_discovered,
            edges: deps()
                .filter(|e| e.relation == Relation::Below || stuck.contains(&e.to))
                .map(|e| (e.from, e.to, e.relation == Relation::Below))
                .collect(),
            stuck,
        }
    }
}

/// Tracks the signature and the sinks moved since it last changed.
#[derive(Clone, Debug, Default)]
pub struct Progress {
    last: Option<Signature>,
    /// Every signature observed since the last [`Progress::reset`].
    seen: HashSet<Signature>,
    unchanged: u32,
    moved: BTreeSet<ObjectId>,
    /// Moves to a new spot per object since the signature last changed.
    moves: BTreeMap<ObjectId, u32>,
}

impl Progress {
    /// Records the graph of a new iteration; returns true when it is new:
    /// different from every signature seen since the last
    /// [`Progress::reset`] (which restarts the count). A signature seen
    /// before counts as unchanged (a cycle).
    pub fn observe(&mut self, sig: Signature) -> bool {
        let changed = !self.seen.contains(&sig);
        if changed {
            self.unchanged = 0;
            self.moved.clear();
            self.moves.clear();
            self.seen.insert(sig.clone());
        } else {
            self.unchanged += 1;
        }
        self.last = Some(sig);
        changed
    }

    /// Records that `object` was moved to a new spot.
    pub fn moved(&mut self, object: ObjectId) {
        self.moved.insert(object);
        *self.moves.entry(object).or_default() += 1;
    }

    /// The objects moved to a new spot at least `limit` times since the
    /// signature last changed (0 disables the check): juggled (module docs).
    pub fn juggled(&self, limit: u32) -> BTreeSet<ObjectId> {
        if limit == 0 {
            return BTreeSet::new();
        }
        self.moves
            .iter()
            .filter(|(_, &n)| n >= limit)
            .map(|(&o, _)| o)
            .collect()
    }

    /// Records that TryMoveOne tried `objects` and could not move them:
    /// they count like moved ones.
    pub fn could_not_move(&mut self, objects: impl IntoIterator<Item = ObjectId>) {
        self.moved.extend(objects);
    }

    /// True when the signature stayed the same for `window` iterations
    /// (0 disables the check) and every one of `sinks` was moved (or could
    /// not be moved) meanwhile.
    pub fn stalled(&self, sinks: &[ObjectId], window: u32) -> bool {
        window > 0 && self.unchanged >= window && sinks.iter().all(|s| self.moved.contains(s))
    }

    /// The signature last observed.
    pub fn last(&self) -> Option<&Signature> {
        self.last.as_ref()
    }

    /// Forgets everything (after a resolution change).
    pub fn reset(&mut self) {
        self.last = None;
        self.seen.clear();
        self.unchanged = 0;
        self.moved.clear();
        self.moves.clear();
    }
}

/// The order TryMoveOne tries the sinks in, from the sampled `order`:
/// with `valuable`, an object whose move reveals and frees nothing goes
/// after every one that does (beyond the paper: its `rank³ + 0.001` gives
/// such a sink more weight than one of rank 0.05, which does hide
/// something); a `juggled` object goes after both, its moves having shown
/// that they change nothing. Each part keeps its order; nothing is dropped.
pub fn value_then_juggled(
    order: Vec<ObjectId>,
    valuable: Option<&[ObjectId]>,
    juggled: &BTreeSet<ObjectId>,
) -> Vec<ObjectId> {
    let order = match valuable {
        Some(v) => crate::runner::demote(order, |o| !v.contains(o)),
        None => order,
    };
    crate::runner::demote(order, |o| juggled.contains(o))
}

/// Uniform exploration after a stall at the finest resolution: it lasts
/// while the graph stays among the signatures seen up to the stall (an
/// object shuttled between spots makes it alternate between them) and
/// ends at the first signature not among them.
#[derive(Clone, Debug, Default)]
pub struct Explore {
    seen: Option<HashSet<Signature>>,
}

impl Explore {
    /// Starts exploring from the signatures `progress` has seen.
    pub fn start(&mut self, progress: &Progress) {
        self.seen = Some(progress.seen.clone());
    }

    /// Records the graph of a new iteration: a signature not seen up to
    /// the stall ends the exploration.
    pub fn observe(&mut self, sig: &Signature) {
        if self.seen.as_ref().is_some_and(|seen| !seen.contains(sig)) {
            self.seen = None;
        }
    }

    /// True while exploring.
    pub fn active(&self) -> bool {
        self.seen.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_msgs::graph::{GraphEdge, GraphNode};

    fn node(id: u32) -> GraphNode {
        GraphNode {
            id: ObjectId(id),
            label: format!("o{id}"),
            target: false,
            virtual_node: false,
            sink: false,
            rank: None,
        }
    }

    fn edge(from: u32, to: u32, relation: Relation, weight: f64) -> GraphEdge {
        GraphEdge {
            from: ObjectId(from),
            to: ObjectId(to),
            relation,
            weight,
        }
    }

    fn graph(edges: Vec<GraphEdge>) -> DependencyGraph {
        DependencyGraph {
            iteration: 0,
            map_version: 0,
            nodes: (1..=4).map(node).collect(),
            edges,
        }
    }

    #[test]
    fn weights_and_hidden_edges_do_not_count_as_progress() {
        let a = graph(vec![
            edge(1, 2, Relation::GraspBlockedBy, 0.5),
            edge(9, 3, Relation::HiddenBy, 0.2),
        ]);
        let b = graph(vec![
            edge(1, 2, Relation::GraspBlockedBy, 0.25),
            edge(9, 3, Relation::HiddenBy, 0.7),
            edge(9, 4, Relation::HiddenBy, 0.1),
        ]);
        assert_eq!(Signature::of(&a, false), Signature::of(&b, false));
        assert_ne!(Signature::of(&a, false), Signature::of(&a, true));
        // Another sink blocking the stuck object is no progress...
        let c = graph(vec![edge(1, 3, Relation::GraspBlockedBy, 0.5)]);
        assert_eq!(Signature::of(&a, false), Signature::of(&c, false));
        // ...another object getting stuck, or one getting free, is.
        let d = graph(vec![
            edge(1, 2, Relation::GraspBlockedBy, 0.5),
            edge(3, 4, Relation::GraspBlockedBy, 0.5),
        ]);
        assert_ne!(Signature::of(&a, false), Signature::of(&d, false));
        assert_ne!(
            Signature::of(&a, false),
            Signature::of(&graph(vec![]), false)
        );
        // Edges between stuck objects and below edges count.
        let mutual = |extra: Option<GraphEdge>| {
            let mut v = vec![
                edge(1, 2, Relation::GraspBlockedBy, 0.5),
                edge(2, 1, Relation::GraspBlockedBy, 0.5),
            ];
            v.extend(extra);
            graph(v)
        };
        let e = mutual(None);
        let f = mutual(Some(edge(1, 3, Relation::GraspBlockedBy, 0.5)));
        assert_eq!(Signature::of(&e, false), Signature::of(&f, false));
        let g = mutual(Some(edge(1, 3, Relation::Below, 1.0)));
        assert_ne!(Signature::of(&e, false), Signature::of(&g, false));
    }

    #[test]
    fn a_graph_alternating_between_two_signatures_is_a_cycle_not_progress() {
        let a = Signature::of(
            &graph(vec![edge(1, 2, Relation::GraspBlockedBy, 0.5)]),
            false,
        );
        let b = Signature::of(
            &graph(vec![
                edge(1, 2, Relation::GraspBlockedBy, 0.5),
                edge(3, 4, Relation::GraspBlockedBy, 0.5),
            ]),
            false,
        );
        let sinks = [ObjectId(4)];
        let mut p = Progress::default();
        assert!(p.observe(a.clone()));
        assert!(p.observe(b.clone()), "a first visit is progress");
        for i in 0..4 {
            p.moved(ObjectId(4));
            assert!(!p.observe(if i % 2 == 0 { a.clone() } else { b.clone() }));
        }
        assert!(
            p.stalled(&sinks, 4),
            "A, B, A, B: four iterations without progress"
        );
        assert_eq!(p.juggled(3), [ObjectId(4)].into());
        // A third signature is progress again; after a reset, so is A.
        let c = Signature::of(&graph(vec![]), false);
        assert!(p.observe(c));
        assert!(!p.stalled(&sinks, 1));
        p.reset();
        assert!(p.observe(a));
    }

    #[test]
    fn a_juggled_sink_goes_after_those_that_reveal_nothing() {
        let o = |i: u32| ObjectId(i);
        let order = vec![o(1), o(2), o(3), o(4)];
        let valuable = [o(3), o(4)];
        let juggled: BTreeSet<ObjectId> = [o(3)].into();
        assert_eq!(
            value_then_juggled(order.clone(), Some(&valuable), &juggled),
            [o(4), o(1), o(2), o(3)]
        );
        assert_eq!(
            value_then_juggled(order.clone(), None, &juggled),
            [o(1), o(2), o(4), o(3)]
        );
        assert_eq!(
            value_then_juggled(order.clone(), Some(&valuable), &BTreeSet::new()),
            [o(3), o(4), o(1), o(2)]
        );
    }

    #[test]
    fn exploration_lasts_through_the_signatures_seen_up_to_the_stall() {
        let sig = |edges| Signature::of(&graph(edges), false);
        let a = sig(vec![edge(1, 2, Relation::GraspBlockedBy, 0.5)]);
        let b = sig(vec![
            edge(1, 2, Relation::GraspBlockedBy, 0.5),
            edge(3, 4, Relation::GraspBlockedBy, 0.5),
        ]);
        let mut p = Progress::default();
        p.observe(a.clone());
        p.observe(b.clone());
        let mut e = Explore::default();
        assert!(!e.active());
        e.start(&p);
        p.reset();
        // Shuttling back and forth between A and B changes nothing...
        for s in [&a, &b, &a, &b] {
            e.observe(s);
            assert!(e.active());
        }
        // ...a graph not seen before the stall does.
        e.observe(&sig(vec![]));
        assert!(!e.active());
    }

    #[test]
    fn stalls_only_after_the_window_with_every_sink_moved() {
        let g = graph(vec![edge(1, 2, Relation::GraspBlockedBy, 0.5)]);
        let sinks = [ObjectId(3), ObjectId(4)];
        let mut p = Progress::default();
        assert!(p.observe(Signature::of(&g, false)));
        for _ in 0..3 {
            assert!(!p.observe(Signature::of(&g, false)));
            p.moved(ObjectId(3));
        }
        // Window reached, but sink 4 never moved.
        assert!(!p.stalled(&sinks, 3));
        p.moved(ObjectId(4));
        assert!(p.stalled(&sinks, 3));
        assert!(!p.stalled(&sinks, 4));
        assert!(!p.stalled(&sinks, 0), "0 disables the check");
        // A change restarts the count.
        let h = graph(vec![]);
        assert!(p.observe(Signature::of(&h, false)));
        assert!(!p.stalled(&sinks, 1));
        p.moved(ObjectId(3));
        p.moved(ObjectId(4));
        p.observe(Signature::of(&h, false));
        assert!(p.stalled(&sinks, 1));
        p.reset();
        assert!(!p.stalled(&sinks, 1));
    }

    /// A sink that TryMoveOne could lift but not put down counts like a
    /// moved one: the other sink moving round and round is no progress.
    #[test]
    fn a_sink_that_could_not_be_moved_counts_as_tried() {
        let g = graph(vec![edge(1, 2, Relation::GraspBlockedBy, 0.5)]);
        let sinks = [ObjectId(3), ObjectId(4)];
        let mut p = Progress::default();
        p.observe(Signature::of(&g, false));
        for _ in 0..3 {
            p.observe(Signature::of(&g, false));
            p.moved(ObjectId(4));
        }
        assert!(!p.stalled(&sinks, 3), "sink 3 was never tried");
        p.could_not_move([ObjectId(3)]);
        assert!(p.stalled(&sinks, 3));
    }

    /// An object moved again and again while the graph stays the same is
    /// juggled; a change of the graph, or a sink tried and not movable,
    /// is not a move.
    #[test]
    fn an_object_moved_repeatedly_without_a_change_is_juggled() {
        let g = graph(vec![edge(1, 2, Relation::GraspBlockedBy, 0.5)]);
        let mut p = Progress::default();
        p.observe(Signature::of(&g, false));
        p.moved(ObjectId(3));
        p.could_not_move([ObjectId(4)]);
        p.observe(Signature::of(&g, false));
        assert!(p.juggled(2).is_empty());
        p.moved(ObjectId(3));
        p.observe(Signature::of(&g, false));
        assert_eq!(p.juggled(2), BTreeSet::from([ObjectId(3)]));
        assert!(p.juggled(3).is_empty());
        assert!(p.juggled(0).is_empty(), "0 turns the check off");
        // The graph changes: the count starts again.
        p.observe(Signature::of(&graph(vec![]), false));
        assert!(p.juggled(1).is_empty());
    }
}
