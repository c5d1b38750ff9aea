//! Task planner → clients: the dependency graph.

use crate::ids::ObjectId;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// Why `from` depends on `to` (an edge `from → to` means `to` must be
/// moved before `from` can be picked).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum Relation {
    /// `from` is below `to` (they touch and `from`'s centre of mass is lower).
    Below,
    /// Every grasp of `from` is blocked, some by `to`.
    GraspBlockedBy,
    /// The undiscovered target may be hidden by the stack resting on `to`.
    HiddenBy,
}

/// A node: a discovered object, or the (possibly virtual) target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct GraphNode {
    /// The object (the virtual target uses the id the planner reserved for it).
    pub id: ObjectId,
    /// Display label (model name or id).
    pub label: String,
    /// True for the target.
    pub target: bool,
    /// True for the virtual target node while the target is undiscovered.
    pub virtual_node: bool,
    /// True when the node is a sink (currently pickable).
    pub sink: bool,
    /// Rank (sum over simple target→node paths of edge-weight products), for sinks.
    pub rank: Option<f64>,
}

/// A labelled weighted edge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct GraphEdge {
    /// Source node.
    pub from: ObjectId,
    /// Destination node.
    pub to: ObjectId,
    /// Relation.
    pub relation: Relation,
    /// Weight p ∈ (0, 1].
    pub weight: f64,
}

/// The dependency graph of one planning iteration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct DependencyGraph {
    /// Planning iteration that produced it.
    pub iteration: u64,
    /// Map version it was built from.
    pub map_version: u64,
    /// Nodes.
    pub nodes: Vec<GraphNode>,
    /// Edges.
    pub edges: Vec<GraphEdge>,
}

impl DependencyGraph {
    /// Graphviz DOT text: sinks are doubled circles, the target red,
    /// a virtual target dashed; edges carry relation and weight.
    pub fn to_dot(&self) -> String {
        let mut s = String::from("digraph dependencies {\n  rankdir=LR;\n  node [shape=circle, fontname=\"Helvetica\"];\n");
        for n in &self.nodes {
            let mut attrs = vec![format!("label=\"{}\"", escape(&n.label))];
            if n.sink {
                attrs.push("shape=doublecircle".into());
            }
            if n.target {
                attrs.push("color=red, fontcolor=red".into());
            }
            if n.virtual_node {
                attrs.push("style=dashed".into());
            }
            if let Some(r) = n.rank {
                attrs.push(format!("xlabel=\"rank {r:.3}\""));
            }
            let _ = writeln!(s, "  n{} [{}];", n.id.0, attrs.join(", "));
        }
        for e in &self.edges {
            let name = match e.relation {
                Relation::Below => "below",
                Relation::GraspBlockedBy => "blocked",
                Relation::HiddenBy => "hidden",
            };
            let _ = writeln!(
                s,
                "  n{} -> n{} [label=\"{} {:.2}\"];",
                e.from.0, e.to.0, name, e.weight
            );
        }
        s.push_str("}\n");
        s
    }
}

fn escape(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_has_nodes_and_edges() {
        let g = DependencyGraph {
            iteration: 1,
            map_version: 2,
            nodes: vec![
                GraphNode {
                    id: ObjectId(0),
                    label: "target".into(),
                    target: true,
                    virtual_node: true,
                    sink: false,
                    rank: None,
                },
                GraphNode {
                    id: ObjectId(4),
                    label: "box \"4\"".into(),
                    target: false,
                    virtual_node: false,
                    sink: true,
                    rank: Some(0.5),
                },
            ],
            edges: vec![GraphEdge {
                from: ObjectId(0),
                to: ObjectId(4),
                relation: Relation::HiddenBy,
                weight: 0.5,
            }],
        };
        let dot = g.to_dot();
        assert!(dot.contains("n0 -> n4 [label=\"hidden 0.50\"]"));
        assert!(dot.contains("box \\\"4\\\""));
        assert!(dot.contains("doublecircle"));
    }
}
