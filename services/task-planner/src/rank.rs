//! Ranking sinks (§ Target Object Prediction) and sampling their order.
//!
//! The rank of a sink is the sum, over every simple path from the target
//! node to it, of the product of the edge weights. The heuristic variant
//! samples sinks without replacement with probability proportional to
//! `rank³ + 0.001`; the uniform variant (DEP-ACT) with equal weights.

use rand::Rng;
use rummage_msgs::graph::DependencyGraph;
use rummage_msgs::ObjectId;
use std::collections::BTreeMap;

/// How sinks are ordered for TryMoveOne.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RankMode {
    /// Proportional to the reshaped rank `rank³ + 0.001`.
    Heuristic,
    /// Equal weights.
    Uniform,
}

/// Ranks of the sinks of a graph.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ranks {
    /// Rank of every sink (0 for sinks no path from the target reaches).
    pub ranks: BTreeMap<ObjectId, f64>,
    /// True when the DFS hit its expansion cap (ranks are partial sums).
    pub truncated: bool,
}

/// Largest rank that carries no information: a sink whose every path from
/// the target starts with a "hidden by" edge at the floor weight
/// ([`crate::graph::MIN_HIDDEN_WEIGHT`], a stack that hides nothing; ten
/// such paths at most) — moving it reveals nothing and frees nothing the
/// graph knows of. A real stack's weight is its share of all occluded
/// voxels, at least one voxel in tens of thousands (above 1e-5).
pub const NO_VALUE_RANK: f64 = 10.0 * crate::graph::MIN_HIDDEN_WEIGHT;

/// True when a sink of this rank is worth moving for the target: it hides
/// some unseen volume, or a path through a real dependency reaches it.
pub fn has_value(rank: f64) -> bool {
    rank > NO_VALUE_RANK
}

/// The heuristic's reshaping of a rank: `x³ + 0.001` (every sink keeps a
/// positive probability, which completeness needs).
pub fn reshape(rank: f64) -> f64 {
    rank.max(0.0).powi(3) + 0.001
}

/// Ranks every sink of `graph` (nodes flagged `sink`) by summing, over all
/// simple paths from `target` to the sink, the product of edge weights.
/// Parallel edges between the same pair count once, with the largest
/// weight. The DFS stops after `max_expansions` node expansions.
/// A target that is itself a sink gets rank 1 (the empty path).
pub fn rank_sinks(graph: &DependencyGraph, target: ObjectId, max_expansions: usize) -> Ranks {
    let index: BTreeMap<ObjectId, usize> = graph
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| (n.id, i))
        .collect();
    let n = graph.nodes.len();
    // Adjacency with parallel edges merged (max weight), in a fixed order.
    let mut adj: Vec<BTreeMap<usize, f64>> = vec![BTreeMap::new(); n];
    for e in &graph.edges {
        if let (Some(&a), Some(&b)) = (index.get(&e.from), index.get(&e.to)) {
            if a != b {
                let w = adj[a].entry(b).or_insert(0.0);
                *w = w.max(e.weight);
            }
        }
    }
    let adj: Vec<Vec<(usize, f64)>> = adj.into_iter().map(|m| m.into_iter().collect()).collect();
    let sink: Vec<bool> = graph.nodes.iter().map(|n| n.sink).collect();
    let mut sums = vec![0.0f64; n];
    let mut truncated = false;
    if let Some(&start) = index.get(&target) {
        let mut on_path = vec![false; n];
        // Stack of (node, next edge index, product of weights so far).
        let mut stack: Vec<(usize, usize, f64)> = vec![(start, 0, 1.0)];
        on_path[start] = true;
        if sink[start] {
            sums[start] += 1.0;
        }
        let mut expansions = 1usize;
        while let Some(top) = stack.last_mut() {
            let (node, next, prod) = *top;
            if next >= adj[node].len() {
                on_path[node] = false;
                stack.pop();
                continue;
            }
            top.1 += 1;
            let (to, w) = adj[node][next];
            if on_path[to] {
                continue;
            }
            if expansions >= max_expansions {
                truncated = true;
                break;
            }
            expansions += 1;
            let p = prod * w;
            if sink[to] {
                sums[to] += p;
            }
            on_path[to] = true;
            stack.push((to, 0, p));
        }
    }
    let ranks = graph
        .nodes
        .iter()
        .enumerate()
        .filter(|(_, nd)| nd.sink)
        .map(|(i, nd)| (nd.id, sums[i]))
        .collect();
    Ranks { ranks, truncated }
}

/// Orders `ranks`' sinks by sampling without replacement: with weight
/// [`reshape`]`(rank)` in [`RankMode::Heuristic`], equal weights in
/// [`RankMode::Uniform`].
pub fn sample_order<R: Rng + ?Sized>(
    ranks: &BTreeMap<ObjectId, f64>,
    mode: RankMode,
    rng: &mut R,
) -> Vec<ObjectId> {
    let mut pool: Vec<(ObjectId, f64)> = ranks
        .iter()
        .map(|(&id, &r)| {
            let w = match mode {
                RankMode::Heuristic => reshape(r),
                RankMode::Uniform => 1.0,
            };
            (id, if w.is_finite() && w > 0.0 { w } else { 0.001 })
        })
        .collect();
    let mut out = Vec::with_capacity(pool.len());
    while !pool.is_empty() {
        let total: f64 = pool.iter().map(|p| p.1).sum();
        let mut u = rng.random::<f64>() * total;
        let mut pick = pool.len() - 1;
        for (i, p) in pool.iter().enumerate() {
            if u < p.1 {
                pick = i;
                break;
            }
            u -= p.1;
        }
        out.push(pool.remove(pick).0);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rummage_msgs::graph::{GraphEdge, GraphNode, Relation};

    fn node(id: u32, sink: bool) -> GraphNode {
        GraphNode {
            id: ObjectId(id),
            label: format!("o{id}"),
            target: id == 0,
            virtual_node: id == 0,
            sink,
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

    /// target→A (0.6), target→B (0.4), A→C (1.0, below), B→C (0.5, blocked):
    /// rank(C) = 0.6·1.0 + 0.4·0.5 = 0.8.
    #[test]
    fn rank_sums_path_products() {
        let g = DependencyGraph {
            iteration: 0,
            map_version: 0,
            nodes: vec![
                node(0, false),
                node(1, false),
                node(2, false),
                node(3, true),
            ],
            edges: vec![
                edge(0, 1, Relation::HiddenBy, 0.6),
                edge(0, 2, Relation::HiddenBy, 0.4),
                edge(1, 3, Relation::Below, 1.0),
                edge(2, 3, Relation::GraspBlockedBy, 0.5),
            ],
        };
        let r = rank_sinks(&g, ObjectId(0), 1000);
        assert!(!r.truncated);
        assert!((r.ranks[&ObjectId(3)] - 0.8).abs() < 1e-12);
        assert_eq!(r.ranks.len(), 1);
    }

    /// Cycles are walked once per simple path; unreachable sinks rank 0.
    #[test]
    fn rank_handles_cycles_and_unreachable_sinks() {
        // 0→1 (0.5), 1→2 (0.5), 2→1 (0.5, a cycle), 1→3 (1), 2→3 (0.2); 4 isolated sink.
        let g = DependencyGraph {
            iteration: 0,
            map_version: 0,
            nodes: vec![
                node(0, false),
                node(1, false),
                node(2, false),
                node(3, true),
                node(4, true),
            ],
            edges: vec![
                edge(0, 1, Relation::HiddenBy, 0.5),
                edge(1, 2, Relation::GraspBlockedBy, 0.5),
                edge(2, 1, Relation::GraspBlockedBy, 0.5),
                edge(1, 3, Relation::Below, 1.0),
                edge(2, 3, Relation::GraspBlockedBy, 0.2),
            ],
        };
        let r = rank_sinks(&g, ObjectId(0), 1000);
        // Paths: 0-1-3 = 0.5; 0-1-2-3 = 0.5·0.5·0.2 = 0.05.
        assert!((r.ranks[&ObjectId(3)] - 0.55).abs() < 1e-12);
        assert_eq!(r.ranks[&ObjectId(4)], 0.0);
    }

    #[test]
    fn rank_caps_work() {
        // A complete DAG layer graph explodes in paths; the cap stops it.
        let n = 14u32;
        let mut nodes: Vec<GraphNode> = (0..n).map(|i| node(i, false)).collect();
        nodes.push(node(n, true));
        let mut edges = Vec::new();
        for a in 0..=n {
            for b in 0..=n {
                if a != b && a != n {
                    edges.push(edge(a, b, Relation::GraspBlockedBy, 0.5));
                }
            }
        }
        let g = DependencyGraph {
            iteration: 0,
            map_version: 0,
            nodes,
            edges,
        };
        let r = rank_sinks(&g, ObjectId(0), 10_000);
        assert!(r.truncated);
        assert!(r.ranks[&ObjectId(n)] > 0.0);
    }

    #[test]
    fn target_sink_ranks_one() {
        let g = DependencyGraph {
            iteration: 0,
            map_version: 0,
            nodes: vec![GraphNode {
                virtual_node: false,
                ..node(0, true)
            }],
            edges: vec![],
        };
        assert_eq!(rank_sinks(&g, ObjectId(0), 10).ranks[&ObjectId(0)], 1.0);
    }

    #[test]
    fn heuristic_sampling_prefers_high_ranks_and_is_a_permutation() {
        let ranks: BTreeMap<ObjectId, f64> =
            [(ObjectId(1), 1.0), (ObjectId(2), 0.1), (ObjectId(3), 0.0)]
                .into_iter()
                .collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut first = BTreeMap::<ObjectId, u32>::new();
        for _ in 0..500 {
            let o = sample_order(&ranks, RankMode::Heuristic, &mut rng);
            let mut sorted = o.clone();
            sorted.sort();
            assert_eq!(sorted, vec![ObjectId(1), ObjectId(2), ObjectId(3)]);
            *first.entry(o[0]).or_default() += 1;
        }
        // weights 1.001, 0.002, 0.001: object 1 comes first almost always.
        assert!(first[&ObjectId(1)] > 490);
        let mut uni = BTreeMap::<ObjectId, u32>::new();
        for _ in 0..600 {
            *uni.entry(sample_order(&ranks, RankMode::Uniform, &mut rng)[0])
                .or_default() += 1;
        }
        assert!(uni.values().all(|&c| c > 130), "{uni:?}");
    }

    #[test]
    fn reshape_is_cubic_plus_floor() {
        assert!((reshape(0.5) - 0.126).abs() < 1e-12);
        assert!((reshape(0.0) - 0.001).abs() < 1e-12);
    }
}
