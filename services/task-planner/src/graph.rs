//! The dependency graph (§ Voxel Map and Dependency Graph).
//!
//! Nodes are every discovered object plus the target (a virtual node with
//! the reserved id [`VIRTUAL_TARGET`] while it is undiscovered). An edge
//! `a → b` means `b` must move before `a` can be picked:
//!
//! - **below** (`p = 1`): `a` and `b` touch (gap ≤ `contact_gap + slack`)
//!   with a near-vertical contact normal, or are stacked (footprints
//!   overlapping by more than 5 mm all round, one's bottom within three such
//!   tolerances of the other's top: perceived poses of stacked objects are
//!   a few millimetres off), and `a`'s centre of mass is lower; computed
//!   from perceived poses and models only;
//! - **grasp blocked by**: `a` has no collision-free grasp and the arm
//!   collides with `b` in some grasps; `p` = fraction of `a`'s grasps with
//!   IK that collide with `b` (from GraspCheck replies);
//! - **hidden by** (target undiscovered): virtual target → the base of every
//!   stack (object resting on the table); `p` = the stack's direct
//!   occlusion volume normalised over all stacks.
//!
//! Sinks are nodes without outgoing edges that have a feasible grasp.

use crate::rank::{rank_sinks, Ranks};
use nalgebra::Isometry3;
use parry3d_f64::query;
use rummage_msgs::graph::{DependencyGraph, GraphEdge, GraphNode, Relation};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{GraspReport, PlanFailure, PlanOutcome};
use rummage_msgs::objects::{ModelLibrary, PerceivedObject, PerceivedObjects};
use rummage_msgs::{ModelId, ObjectId, Shape};
use std::collections::{BTreeMap, BTreeSet};

/// Reserved id of the virtual target node.
pub const VIRTUAL_TARGET: ObjectId = ObjectId(u32::MAX);

/// Smallest weight given to a "hidden by" edge (a stack with no direct
/// occlusion keeps a positive probability).
pub const MIN_HIDDEN_WEIGHT: f64 = 1e-6;

/// Geometric tolerances of the "below" relation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactParams {
    /// Largest gap (m).
    pub gap: f64,
    /// Extra tolerance for pose-estimation error (m).
    pub slack: f64,
    /// Largest tilt of the contact normal from vertical (rad).
    pub max_tilt_rad: f64,
}

/// Inputs of one graph construction.
#[derive(Clone, Copy, Debug)]
pub struct GraphInput<'a> {
    /// Outer-loop iteration.
    pub iteration: u64,
    /// Perceived objects.
    pub objects: &'a PerceivedObjects,
    /// Model library.
    pub library: &'a ModelLibrary,
    /// Voxel map (for stacks and the version).
    pub map: &'a VoxelMap,
    /// The target's model.
    pub target_model: ModelId,
    /// Grasp reports by object (objects without one are not pickable).
    pub grasps: &'a BTreeMap<ObjectId, GraspReport>,
    /// "Below" tolerances.
    pub contact: ContactParams,
    /// Cap on ranking DFS expansions.
    pub max_rank_expansions: usize,
    /// Per stack base, the target prior's mass in the space the stack
    /// hides ([`crate::prior::stack_masses`]); `None` = no prior.
    pub prior_masses: Option<&'a BTreeMap<ObjectId, f64>>,
    /// Share of each "hidden by" weight kept from the volumes when a prior
    /// is given ([`crate::prior::mix`]).
    pub prior_floor: f64,
}

/// A built and ranked graph.
#[derive(Clone, Debug, PartialEq)]
pub struct BuiltGraph {
    /// The message (sinks flagged, ranks filled in for sinks).
    pub graph: DependencyGraph,
    /// The node the ranks are computed from (the target or [`VIRTUAL_TARGET`]).
    pub target_node: ObjectId,
    /// The discovered target object, if any.
    pub target_object: Option<ObjectId>,
    /// Sinks in id order.
    pub sinks: Vec<ObjectId>,
    /// Their ranks.
    pub ranks: Ranks,
}

/// The shape of a recognised object.
pub fn shape_of(o: &PerceivedObject, library: &ModelLibrary) -> Option<Shape> {
    o.model.and_then(|m| library.get(m)).map(|m| m.shape)
}

/// The discovered target: the lowest-id perceived object of the target model.
pub fn find_target(objects: &PerceivedObjects, target_model: ModelId) -> Option<ObjectId> {
    objects
        .objects
        .iter()
        .filter(|o| o.model == Some(target_model))
        .map(|o| o.id)
        .min()
}

/// What a GraspCheck (or Pick) outcome says about an object's grasps;
/// `None` when the outcome says nothing (stale map, unknown object, …).
pub fn grasp_report(outcome: &PlanOutcome, object: ObjectId) -> Option<GraspReport> {
    match outcome {
        PlanOutcome::Planned(s) => Some(s.grasp_report.clone().unwrap_or(GraspReport {
            object,
            total: 1,
            with_ik: 1,
            feasible: 1,
            blocked_by: vec![],
            blocked_by_environment: 0,
        })),
        PlanOutcome::Failed(PlanFailure::AllGraspsInCollision { report }) => Some(report.clone()),
        PlanOutcome::Failed(PlanFailure::NoIk { .. }) => Some(GraspReport {
            object,
            total: 0,
            with_ik: 0,
            feasible: 0,
            blocked_by: vec![],
            blocked_by_environment: 0,
        }),
        PlanOutcome::Failed(_) => None,
    }
}

/// `shape` narrowed by `margin` on every side in x and y; `None` when
/// nothing is left.
fn shrink_xy(shape: &Shape, margin: f64) -> Option<Shape> {
    match *shape {
        Shape::Box { size } => {
            let (x, y) = (size[0] - 2.0 * margin, size[1] - 2.0 * margin);
            (x > 0.0 && y > 0.0).then_some(Shape::Box {
                size: [x, y, size[2]],
            })
        }
        Shape::Cylinder { radius, height } => (radius > margin).then_some(Shape::Cylinder {
            radius: radius - margin,
            height,
        }),
    }
}

/// "Below" edges between every pair of recognised objects.
pub fn below_edges(
    objects: &PerceivedObjects,
    library: &ModelLibrary,
    c: ContactParams,
) -> Vec<GraphEdge> {
    let solids: Vec<_> = objects
        .objects
        .iter()
        .filter_map(|o| {
            let shape = shape_of(o, library)?;
            let (parry, local) = shape.to_parry();
            let iso = o.pose.to_isometry() * local;
            let aabb = parry.compute_aabb(&iso);
            Some((
                o.id,
                o.pose.position[2],
                parry,
                iso,
                aabb,
                shape,
                o.pose.to_isometry(),
            ))
        })
        .collect();
    let tol = c.gap + c.slack;
    let min_nz = c.max_tilt_rad.cos();
    let mut out = Vec::new();
    for (ai, a) in solids.iter().enumerate() {
        for b in &solids[ai + 1..] {
            let (amin, amax, bmin, bmax) = (a.4.mins, a.4.maxs, b.4.mins, b.4.maxs);
            if (0..3).any(|k| amin[k] > bmax[k] + 3.0 * tol || bmin[k] > amax[k] + 3.0 * tol) {
                continue;
            }
            // Stacked: the footprints overlap by a centimetre or more and
            // one's bottom is within three tolerances of the other's top
            // (perceived poses of stacked objects are a few millimetres
            // off, more for a partly hidden one). Otherwise a contact
            // within the tolerance with a near-vertical normal.
            let vgap = (bmin[2] - amax[2]).max(amin[2] - bmax[2]);
            let stacked = vgap.abs() <= 3.0 * tol && {
                // Footprints overlap: the upper one lowered onto the lower
                // one's top (plus a millimetre) meets it, also when shrunk
                // sideways by 5 mm on each side.
                let (lower, upper) = if a.1 <= b.1 { (a, b) } else { (b, a) };
                let drop = (upper.4.mins[2] - lower.4.maxs[2]).max(0.0) + 0.001;
                shrink_xy(&upper.5, 0.005).is_some_and(|sh| {
                    let (ps, local) = sh.to_parry();
                    let moved = Isometry3::translation(0.0, 0.0, -drop) * upper.6 * local;
                    query::intersection_test(&lower.3, &*lower.2, &moved, &*ps).unwrap_or(false)
                })
            };
            if !stacked {
                let Ok(Some(contact)) = query::contact(&a.3, &*a.2, &b.3, &*b.2, tol) else {
                    continue;
                };
                if contact.dist > tol || contact.normal1.z.abs() < min_nz {
                    continue;
                }
            }
            let (lower, upper) = if a.1 < b.1 - 1e-6 {
                (a.0, b.0)
            } else if b.1 < a.1 - 1e-6 {
                (b.0, a.0)
            } else {
                continue;
            };
            out.push(GraphEdge {
                from: lower,
                to: upper,
                relation: Relation::Below,
                weight: 1.0,
            });
        }
    }
    out
}

/// "Grasp blocked by" edges: for every object with grasps with IK but none
/// collision-free, an edge to each known object its arm collides with.
pub fn blocked_edges(
    grasps: &BTreeMap<ObjectId, GraspReport>,
    known: &BTreeSet<ObjectId>,
) -> Vec<GraphEdge> {
    let mut out = Vec::new();
    for (&id, r) in grasps {
        if r.feasible > 0 || r.with_ik == 0 {
            continue;
        }
        let mut seen = BTreeSet::new();
        for b in &r.blocked_by {
            if b.object == id
                || b.grasps == 0
                || !known.contains(&b.object)
                || !seen.insert(b.object)
            {
                continue;
            }
            out.push(GraphEdge {
                from: id,
                to: b.object,
                relation: Relation::GraspBlockedBy,
                weight: (b.grasps as f64 / r.with_ik as f64).min(1.0),
            });
        }
    }
    out
}

/// "Hidden by" edges from the virtual target to every stack base, weighted
/// by the stack's direct occlusion normalised over the stacks, or, with a
/// target prior (`prior`: masses per base and the volume floor), by the
/// prior's mass in that occlusion ([`crate::prior::mix`]). Without stacks
/// in the map, every known object nothing is below of gets an equal weight.
pub fn hidden_edges(
    map: &VoxelMap,
    known: &BTreeSet<ObjectId>,
    below: &[GraphEdge],
    prior: Option<(&BTreeMap<ObjectId, f64>, f64)>,
) -> Vec<GraphEdge> {
    let stacks: Vec<(ObjectId, f64)> = map
        .stacks
        .iter()
        .filter(|s| known.contains(&s.base))
        .map(|s| (s.base, s.direct as f64))
        .collect();
    let bases: Vec<(ObjectId, f64)> = if stacks.is_empty() {
        let supported: BTreeSet<ObjectId> = below.iter().map(|e| e.to).collect();
        known
            .iter()
            .filter(|id| !supported.contains(id))
            .map(|&id| (id, 1.0))
            .collect()
    } else {
        stacks
    };
    let mut seen = BTreeSet::new();
    let bases: Vec<_> = bases.into_iter().filter(|b| seen.insert(b.0)).collect();
    let bases = match prior {
        Some((masses, floor)) => crate::prior::mix(&bases, masses, floor).unwrap_or(bases),
        None => bases,
    };
    let total: f64 = bases.iter().map(|b| b.1).sum();
    let n = bases.len() as f64;
    bases
        .into_iter()
        .map(|(base, v)| GraphEdge {
            from: VIRTUAL_TARGET,
            to: base,
            relation: Relation::HiddenBy,
            weight: if total > 0.0 { v / total } else { 1.0 / n }.clamp(MIN_HIDDEN_WEIGHT, 1.0),
        })
        .collect()
}

/// Builds the graph, flags the sinks and ranks them.
pub fn build(input: &GraphInput<'_>) -> BuiltGraph {
    let objects = input.objects;
    let known: BTreeSet<ObjectId> = objects
        .objects
        .iter()
        .map(|o| o.id)
        .filter(|&id| id != VIRTUAL_TARGET)
        .collect();
    let target_object = find_target(objects, input.target_model);
    let below = below_edges(objects, input.library, input.contact);
    let mut edges = below.clone();
    edges.extend(blocked_edges(input.grasps, &known));
    let target_node = match target_object {
        Some(t) => t,
        None => {
            edges.extend(hidden_edges(
                input.map,
                &known,
                &below,
                input.prior_masses.map(|m| (m, input.prior_floor)),
            ));
            VIRTUAL_TARGET
        }
    };
    let has_out: BTreeSet<ObjectId> = edges.iter().map(|e| e.from).collect();
    let mut nodes: Vec<GraphNode> = Vec::new();
    if target_object.is_none() {
        nodes.push(GraphNode {
            id: VIRTUAL_TARGET,
            label: "target (hidden)".into(),
            target: true,
            virtual_node: true,
            sink: false,
            rank: None,
        });
    }
    let mut sorted: Vec<&PerceivedObject> = objects
        .objects
        .iter()
        .filter(|o| o.id != VIRTUAL_TARGET)
        .collect();
    sorted.sort_by_key(|o| o.id);
    sorted.dedup_by_key(|o| o.id);
    for o in sorted {
        let name = o
            .model
            .and_then(|m| input.library.get(m))
            .map_or("unknown", |m| m.name.as_str());
        let pickable = input.grasps.get(&o.id).is_some_and(|r| r.feasible > 0);
        nodes.push(GraphNode {
            id: o.id,
            label: format!("{name} {}", o.id),
            target: Some(o.id) == target_object,
            virtual_node: false,
            sink: pickable && !has_out.contains(&o.id),
            rank: None,
        });
    }
    let mut graph = DependencyGraph {
        iteration: input.iteration,
        map_version: input.map.version,
        nodes,
        edges,
    };
    let ranks = rank_sinks(&graph, target_node, input.max_rank_expansions);
    for n in &mut graph.nodes {
        n.rank = ranks.ranks.get(&n.id).copied();
    }
    let sinks = ranks.ranks.keys().copied().collect();
    BuiltGraph {
        graph,
        target_node,
        target_object,
        sinks,
        ranks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_msgs::map::StackVolume;
    use rummage_msgs::motion::BlockCount;
    use rummage_msgs::objects::{ObjectModel, ObjectStatus};
    use rummage_msgs::{GridSpec, Pose};

    fn library() -> ModelLibrary {
        ModelLibrary {
            models: vec![
                ObjectModel {
                    id: ModelId(0),
                    name: "target".into(),
                    shape: Shape::Box {
                        size: [0.03, 0.03, 0.06],
                    },
                    color: [255, 0, 0],
                },
                ObjectModel {
                    id: ModelId(1),
                    name: "cube".into(),
                    shape: Shape::Box {
                        size: [0.04, 0.04, 0.06],
                    },
                    color: [0, 255, 0],
                },
                ObjectModel {
                    id: ModelId(2),
                    name: "can".into(),
                    shape: Shape::Cylinder {
                        radius: 0.02,
                        height: 0.1,
                    },
                    color: [0, 0, 255],
                },
            ],
        }
    }

    fn obj(id: u32, model: u32, xyz: [f64; 3]) -> PerceivedObject {
        PerceivedObject {
            id: ObjectId(id),
            model: Some(ModelId(model)),
            pose: Pose::from_xyz_yaw(xyz, 0.3 * id as f64),
            confidence: 1.0,
            visible_fraction: 1.0,
            status: ObjectStatus::Recognised,
            points: vec![],
            last_seen_seq: 1,
        }
    }

    fn map(stacks: Vec<StackVolume>) -> VoxelMap {
        VoxelMap {
            version: 3,
            frame_seq: 1,
            objects_version: 1,
            grid: GridSpec {
                origin: [0.0; 3],
                resolution: 0.1,
                dims: [1, 1, 1],
            },
            runs: vec![],
            occluder_sets: vec![],
            volumes: vec![],
            stacks,
            camera_eye: None,
        }
    }

    fn contact() -> ContactParams {
        ContactParams {
            gap: 0.002,
            slack: 0.001,
            max_tilt_rad: 30f64.to_radians(),
        }
    }

    fn feasible(id: u32) -> (ObjectId, GraspReport) {
        (
            ObjectId(id),
            GraspReport {
                object: ObjectId(id),
                total: 10,
                with_ik: 8,
                feasible: 3,
                blocked_by: vec![],
                blocked_by_environment: 0,
            },
        )
    }

    #[test]
    fn below_needs_vertical_contact_within_gap() {
        let lib = library();
        // 1 on the table; 2 (can) on top of 1 with a 1 mm gap; 3 beside 1 and 2,
        // 0.5 mm away sideways (and 5 mm higher than 1); 5 floating 1 cm above 4
        // (beyond three tolerances: not resting on it).
        let objects = PerceivedObjects {
            version: 1,
            frame_seq: 1,
            objects: vec![
                obj(1, 1, [0.8, 0.0, 0.93]),
                obj(2, 2, [0.8, 0.0, 0.96 + 0.001 + 0.05]),
                obj(3, 1, [0.8, 0.0405, 0.93]),
                obj(4, 1, [0.9, 0.2, 0.93]),
                obj(5, 1, [0.9, 0.2, 0.93 + 0.06 + 0.01]),
            ],
            discovered: vec![],
        };
        let mut objects = objects;
        // Axis-aligned 1 and 3 so they touch face to face sideways.
        objects.objects[0].pose = Pose::from_xyz_yaw([0.8, 0.0, 0.93], 0.0);
        objects.objects[2].pose = Pose::from_xyz_yaw([0.8, 0.0405, 0.935], 0.0);
        let e = below_edges(&objects, &lib, contact());
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!((e[0].from, e[0].to), (ObjectId(1), ObjectId(2)));
        assert_eq!(e[0].relation, Relation::Below);
        // A perceived gap of 5 mm between stacked objects (pose error) is
        // still "below"; side by side never is.
        objects.objects[4].pose = Pose::from_xyz_yaw([0.9, 0.2, 0.93 + 0.06 + 0.005], 0.3);
        let e = below_edges(&objects, &lib, contact());
        assert_eq!(e.len(), 2, "{e:?}");
        assert!(e
            .iter()
            .any(|e| (e.from, e.to) == (ObjectId(4), ObjectId(5))));
    }

    #[test]
    fn blocked_weights_are_fractions_of_ik_grasps() {
        let mut grasps = BTreeMap::new();
        grasps.insert(
            ObjectId(1),
            GraspReport {
                object: ObjectId(1),
                total: 20,
                with_ik: 10,
                feasible: 0,
                blocked_by: vec![
                    BlockCount {
                        object: ObjectId(2),
                        grasps: 4,
                    },
                    BlockCount {
                        object: ObjectId(3),
                        grasps: 10,
                    },
                    BlockCount {
                        object: ObjectId(9),
                        grasps: 1,
                    },
                ],
                blocked_by_environment: 0,
            },
        );
        grasps.insert(ObjectId(2), feasible(2).1);
        let known: BTreeSet<ObjectId> = [1, 2, 3].into_iter().map(ObjectId).collect();
        let e = blocked_edges(&grasps, &known);
        assert_eq!(e.len(), 2);
        assert!((e[0].weight - 0.4).abs() < 1e-12 && e[0].to == ObjectId(2));
        assert!((e[1].weight - 1.0).abs() < 1e-12 && e[1].to == ObjectId(3));
    }

    #[test]
    fn build_hidden_target_graph_and_ranks() {
        let lib = library();
        let objects = PerceivedObjects {
            version: 1,
            frame_seq: 1,
            objects: vec![
                obj(1, 1, [0.8, 0.0, 0.93]),
                obj(2, 2, [0.8, 0.0, 0.96 + 0.0005 + 0.05]),
                obj(3, 1, [0.9, 0.2, 0.93]),
            ],
            discovered: vec![],
        };
        let m = map(vec![
            StackVolume {
                base: ObjectId(1),
                members: vec![ObjectId(1), ObjectId(2)],
                direct: 300,
            },
            StackVolume {
                base: ObjectId(3),
                members: vec![ObjectId(3)],
                direct: 100,
            },
        ]);
        let grasps: BTreeMap<_, _> = [feasible(1), feasible(2), feasible(3)]
            .into_iter()
            .collect();
        let input = GraphInput {
            iteration: 4,
            objects: &objects,
            library: &lib,
            map: &m,
            target_model: ModelId(0),
            grasps: &grasps,
            contact: contact(),
            max_rank_expansions: 1000,
            prior_masses: None,
            prior_floor: 0.05,
        };
        let g = build(&input);
        assert_eq!(g.target_node, VIRTUAL_TARGET);
        assert_eq!(g.target_object, None);
        // 1 is below 2, so 1 is no sink even though it has grasps.
        assert_eq!(g.sinks, vec![ObjectId(2), ObjectId(3)]);
        assert!((g.ranks.ranks[&ObjectId(2)] - 0.75).abs() < 1e-12);
        assert!((g.ranks.ranks[&ObjectId(3)] - 0.25).abs() < 1e-12);
        assert_eq!(g.graph.iteration, 4);
        assert_eq!(g.graph.map_version, 3);
        assert!(g.graph.nodes[0].virtual_node && !g.graph.nodes[0].sink);
        assert!(g.graph.to_dot().contains("hidden 0.75"));
        // A prior whose mass lies behind 3 turns the order round; the
        // volumes keep a floor of 10 %.
        let masses: BTreeMap<ObjectId, f64> = [(ObjectId(1), 0.0), (ObjectId(3), 1.0)]
            .into_iter()
            .collect();
        let p = build(&GraphInput {
            prior_masses: Some(&masses),
            prior_floor: 0.1,
            ..input
        });
        assert!((p.ranks.ranks[&ObjectId(2)] - 0.075).abs() < 1e-12);
        assert!((p.ranks.ranks[&ObjectId(3)] - 0.925).abs() < 1e-12);
    }

    #[test]
    fn discovered_target_is_a_node_and_can_be_a_sink() {
        let lib = library();
        let objects = PerceivedObjects {
            version: 1,
            frame_seq: 1,
            objects: vec![obj(5, 0, [0.8, 0.0, 0.93]), obj(6, 1, [0.9, 0.0, 0.93])],
            discovered: vec![ObjectId(5)],
        };
        let grasps: BTreeMap<_, _> = [feasible(5), feasible(6)].into_iter().collect();
        let g = build(&GraphInput {
            iteration: 0,
            objects: &objects,
            library: &lib,
            map: &map(vec![]),
            target_model: ModelId(0),
            grasps: &grasps,
            contact: contact(),
            max_rank_expansions: 1000,
            prior_masses: None,
            prior_floor: 0.05,
        });
        assert_eq!(g.target_object, Some(ObjectId(5)));
        assert!(g.sinks.contains(&ObjectId(5)));
        assert!(g.graph.nodes.iter().all(|n| !n.virtual_node));
        assert_eq!(g.ranks.ranks[&ObjectId(5)], 1.0);
    }

    #[test]
    fn outcome_to_report() {
        let r = grasp_report(
            &PlanOutcome::Failed(PlanFailure::NoIk { detail: "x".into() }),
            ObjectId(1),
        )
        .unwrap();
        assert_eq!(r.feasible, 0);
        assert!(grasp_report(
            &PlanOutcome::Failed(PlanFailure::StaleMap {
                requested: 1,
                latest: 0
            }),
            ObjectId(1)
        )
        .is_none());
    }
}
