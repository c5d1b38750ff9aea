//! Put-downs that leave other objects' grasps reachable (beyond the paper).
//!
//! On a crowded table the paper's loop can park a wall where the elbow of
//! the grasps of the target's blocker passes: the blocker's grasps then
//! fail on the wall, the wall becomes the next sink, and it is parked
//! again a few centimetres away, in the same arm's way (the task planner
//! cannot see that: it knows footprints, not arm postures). A
//! [`PlanGoal::Place`](rummage_msgs::motion::PlanGoal::Place) may name
//! objects to keep reachable; the planner then computes the arm postures
//! of their grasps (the grasp and the pre-grasp, IK from the home
//! configuration, at each grasp's finger opening) and scores each
//! candidate by the fraction of each kept object's grasps whose postures
//! its placed object, grown by
//! [`crate::config::PlannerConfig::keep_reach_margin`], meets, summed over
//! the objects. Candidates are tried by that score (in steps of 0.1), ties
//! in the given order.
//!
//! A grasp whose arm meets a static box or the robot itself is left out:
//! it is impossible wherever the object goes. The order is a preference
//! only: every candidate is still tried, so nothing becomes unreachable.

use super::Ctx;
use crate::scene::Blocker;
use nalgebra::Isometry3;
use parry3d_f64::bounding_volume::{Aabb, BoundingVolume};
use parry3d_f64::query::intersection_test;
use parry3d_f64::shape::SharedShape;
use rummage_geom::{Pose, Shape};
use rummage_msgs::ObjectId;
use rummage_robot::collision::{CheckOptions, ExemptScope, Exemption};
use rummage_robot::sda10f::finger_opening_for_width;
use rummage_robot::IkTarget;

/// The arm's exact shapes at the postures of one grasp, with their
/// bounding boxes, and the grasp's weight.
#[derive(Clone, Debug)]
struct GraspPostures {
    shapes: Vec<(SharedShape, Isometry3<f64>, Aabb)>,
    all: Aabb,
    /// `1 / n` for one of the `n` kept grasps of its object.
    weight: f64,
}

/// The arm postures of the kept objects' grasps.
#[derive(Clone, Debug, Default)]
pub(super) struct ArmPostures {
    grasps: Vec<GraspPostures>,
}

impl ArmPostures {
    /// Adds one object's grasps, each given as its postures' link shapes.
    fn push_object(&mut self, grasps: Vec<Vec<(SharedShape, Isometry3<f64>)>>) {
        let n = grasps.iter().filter(|g| !g.is_empty()).count();
        for shapes in grasps.into_iter().filter(|g| !g.is_empty()) {
            let shapes: Vec<_> = shapes
                .into_iter()
                .map(|(s, p)| {
                    let bb = s.compute_aabb(&p);
                    (s, p, bb)
                })
                .collect();
            let all = shapes
                .iter()
                .skip(1)
                .fold(shapes[0].2, |a, (_, _, bb)| a.merged(bb));
            self.grasps.push(GraspPostures {
                shapes,
                all,
                weight: 1.0 / n as f64,
            });
        }
    }

    /// Grasps kept.
    pub(super) fn grasps(&self) -> usize {
        self.grasps.len()
    }

    /// How much of the kept grasps `shape` at `pose`, grown by `margin`,
    /// blocks: per kept object the fraction of its grasps it meets, summed.
    pub(super) fn cost(&self, shape: &Shape, pose: &Isometry3<f64>, margin: f64) -> f64 {
        if self.grasps.is_empty() {
            return 0.0;
        }
        let grown = shape.grown(margin.max(0.0));
        let (s, local) = grown.to_parry();
        let at = pose * local;
        let bb = s.compute_aabb(&at);
        self.grasps
            .iter()
            .filter(|g| {
                bb.intersects(&g.all)
                    && g.shapes.iter().any(|(ls, lp, lbb)| {
                        bb.intersects(lbb)
                            && intersection_test(&at, s.as_ref(), lp, ls.as_ref()).unwrap_or(true)
                    })
            })
            .map(|g| g.weight)
            .sum()
    }
}

/// Steps of [`reach_order`]'s cost: costs this close count as equal.
const COST_STEP: f64 = 0.1;

/// `0..costs.len()` ordered by cost (in steps of [`COST_STEP`]), ties in
/// the given order.
pub(super) fn reach_order(costs: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..costs.len()).collect();
    order.sort_by_key(|&i| (costs[i] / COST_STEP).round() as i64);
    order
}

impl Ctx<'_> {
    /// The arm postures of the grasps of `keep` (recognised objects other
    /// than `held`): per grasp with IK from the home configuration, its
    /// grasp and stand-off postures at its finger opening; a grasp whose
    /// arm meets a static box or the robot itself at the grasp is left
    /// out. Stops at the deadline; the finger opening is restored.
    pub(super) fn reach_postures(&mut self, keep: &[ObjectId], held: ObjectId) -> ArmPostures {
        let open = self.open;
        let mut out = ArmPostures::default();
        let home = self.model().home().to_vec();
        for &id in keep.iter().filter(|&&id| id != held) {
            let Some(obj) = self.scene.object(id).cloned() else {
                continue;
            };
            let mut per_grasp = Vec::new();
            for g in self.grasps(&obj) {
                if std::time::Instant::now() >= self.deadline {
                    break;
                }
                self.open = Some(finger_opening_for_width(g.width));
                let Some(qg) = self.solve(IkTarget::pose(g.grasp), &home) else {
                    continue;
                };
                let at_grasp = CheckOptions {
                    exemptions: vec![Exemption {
                        object: id.0,
                        scope: ExemptScope::Fingers,
                    }],
                    all_contacts: true,
                    ..Default::default()
                };
                self.stats.exact_checks += 1;
                let r = self.exact_config(self.env, &qg, &at_grasp);
                if r.contacts
                    .iter()
                    .any(|c| self.scene.attribute(c) == Blocker::Static)
                {
                    continue;
                }
                let view = self.view();
                let mut shapes = view.world_shapes(&qg);
                if let Some(q) = self.standoff_posture(&qg, &g.pre_grasp) {
                    shapes.extend(view.world_shapes(&q));
                }
                per_grasp.push(shapes);
            }
            out.push_object(per_grasp);
        }
        self.open = open;
        out
    }

    /// The order in which to try `candidates` for the held object of
    /// `shape` (see [`reach_order`]) and how many of them block a kept
    /// grasp.
    pub(super) fn reach_ordered(
        &self,
        candidates: &[Pose],
        shape: &Shape,
        postures: &ArmPostures,
    ) -> (Vec<usize>, usize) {
        let margin = self.p.cfg.keep_reach_margin;
        let costs: Vec<f64> = candidates
            .iter()
            .map(|c| {
                if c.is_valid() {
                    postures.cost(shape, &c.to_isometry(), margin)
                } else {
                    0.0
                }
            })
            .collect();
        let blocking = costs.iter().filter(|&&c| c > 0.0).count();
        (reach_order(&costs), blocking)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_order_is_by_cost_in_steps_and_keeps_ties_in_order() {
        assert_eq!(
            reach_order(&[0.0, 0.5, 0.0, 1.0, 0.02]),
            vec![0, 2, 4, 1, 3]
        );
        assert_eq!(reach_order(&[0.3, 0.3, 0.3]), vec![0, 1, 2]);
        assert_eq!(reach_order(&[]), Vec::<usize>::new());
    }

    fn link(x: f64) -> Vec<(SharedShape, Isometry3<f64>)> {
        let (s, local) = Shape::Box {
            size: [0.1, 0.1, 0.1],
        }
        .to_parry();
        vec![(s, Isometry3::translation(x, 0.0, 0.0) * local)]
    }

    #[test]
    fn the_cost_is_the_fraction_of_each_objects_grasps_met_within_the_margin() {
        let mut p = ArmPostures::default();
        // One object with two grasps (links at x = 0 and x = 1), one with
        // one grasp (at x = 0).
        p.push_object(vec![link(0.0), link(1.0)]);
        p.push_object(vec![link(0.0)]);
        assert_eq!(p.grasps(), 3);
        let cube = Shape::Box {
            size: [0.04, 0.04, 0.04],
        };
        // Centre 0.08 from the link at 0: the faces are 0.01 apart.
        let near = Isometry3::translation(0.08, 0.0, 0.0);
        assert_eq!(p.cost(&cube, &near, 0.005), 0.0);
        assert!((p.cost(&cube, &near, 0.015) - 1.5).abs() < 1e-12);
        let far = Isometry3::translation(1.0, 0.0, 0.0);
        assert!((p.cost(&cube, &far, 0.0) - 0.5).abs() < 1e-12);
        assert_eq!(ArmPostures::default().cost(&cube, &near, 1.0), 0.0);
    }
}
