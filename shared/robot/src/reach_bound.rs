//! A necessary condition for inverse kinematics: how far the chain can
//! carry its wrist centre from its shoulder.
//!
//! The wrist centre `C` is the common point of the chain's last joint axes
//! (for a spherical wrist, the point where its three axes meet; else a point
//! on the last axis). Rotations about axes through `C` leave it in place, so
//! `C` is fixed in the tool frame: a tool pose fixes where `C` is. The
//! shoulder `A` is the first moving joint's origin, fixed in the world. The
//! links between them add up to at most the sum of their joint offsets, so
//! a target whose `C` lies farther than that sum from `A` has no IK
//! solution, and [`RobotModel::solve_ik`](crate::RobotModel::solve_ik)
//! refuses it at once instead of running every seed to its iteration limit.
//!
//! Chains with a moving prismatic joint get no bound.

use crate::model::{Motion, RobotModel, Source};
use nalgebra::{Isometry3, Point3, Vector3};

/// Lines closer than this (m) meet; points closer than this to a line lie on it.
const ON_AXIS: f64 = 1e-7;

/// Shoulder-to-wrist reach of a chain (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReachBound {
    /// The shoulder `A` in the tree's root frame.
    pub shoulder_in_root: Point3<f64>,
    /// The wrist centre `C` in the tip link's frame.
    pub wrist_in_tip: Point3<f64>,
    /// Upper bound of `|C − A|` over all configurations (m).
    pub reach: f64,
    /// Number of trailing moving joints whose axes pass through `C`.
    pub wrist_joints: usize,
}

/// A moving joint of the chain at the zero configuration (root frame).
struct Axis {
    /// Index into the chain's steps.
    step: usize,
    point: Point3<f64>,
    dir: Vector3<f64>,
}

fn distance_to_line(p: &Point3<f64>, a: &Axis) -> f64 {
    let v = p - a.point;
    (v - a.dir * v.dot(&a.dir)).norm()
}

/// The point where two axes meet, if they meet at one point.
fn meeting_point(a: &Axis, b: &Axis) -> Option<Point3<f64>> {
    let n = a.dir.cross(&b.dir);
    let nn = n.norm_squared();
    if nn < 1e-12 {
        return None;
    }
    let w = b.point - a.point;
    if w.dot(&n).abs() / nn.sqrt() > ON_AXIS {
        return None;
    }
    // a.point + s·a.dir is on b: solve in the plane of both lines.
    let s = w.cross(&b.dir).dot(&n) / nn;
    Some(a.point + a.dir * s)
}

impl RobotModel {
    /// The chain's shoulder-to-wrist reach, or `None` when a moving joint of
    /// the chain is prismatic (or nothing moves).
    pub fn reach_bound(&self) -> Option<ReachBound> {
        // Joint frames at the zero configuration, in the root frame.
        let zero = vec![0.0; self.dof()];
        let mut t = Isometry3::identity();
        let mut frames = Vec::with_capacity(self.chain_steps.len());
        let mut axes = Vec::new();
        for (i, &k) in self.chain_steps.iter().enumerate() {
            let s = &self.steps[k];
            t *= s.origin;
            frames.push(t);
            let moving = matches!(s.source, Source::Active { .. });
            match s.motion {
                Motion::Prismatic(_) if moving => return None,
                Motion::Revolute(axis) if moving => axes.push(Axis {
                    step: i,
                    point: Point3::from(t.translation.vector),
                    dir: t.rotation * axis.into_inner(),
                }),
                _ => {}
            }
            if let Some(m) = crate::kinematics::motion_transform(&s.motion, s.source.value(&zero)) {
                t *= m;
            }
        }
        let tip = t;
        let (first, last) = (axes.first()?, axes.last()?);
        // The wrist centre: back from the last axis while the axes share a point.
        let mut centre = last.point;
        let mut m = axes.len() - 1;
        while m > 0 {
            let prev = &axes[m - 1];
            if distance_to_line(&centre, prev) <= ON_AXIS {
                m -= 1;
            } else if m + 1 == axes.len() {
                match meeting_point(prev, last) {
                    Some(p) => {
                        centre = p;
                        m -= 1;
                    }
                    None => break,
                }
            } else {
                break;
            }
        }
        // Offsets from the shoulder to the first wrist joint, then to C.
        let wrist = &axes[m];
        let links: f64 = ((first.step + 1)..=wrist.step)
            .map(|i| {
                self.steps[self.chain_steps[i]]
                    .origin
                    .translation
                    .vector
                    .norm()
            })
            .sum();
        let reach = links + (centre - wrist.point).norm();
        Some(ReachBound {
            shoulder_in_root: first.point,
            wrist_in_tip: tip.inverse_transform_point(&centre),
            reach,
            wrist_joints: axes.len() - m,
        })
    }
}

impl ReachBound {
    /// By how much (m) a tool pose `target` puts the wrist centre beyond the
    /// reach, for a model with `base_pose` and `tool_offset`, allowing the
    /// IK tolerances (`position_tolerance` m, `orientation_tolerance` rad):
    /// positive means no configuration within the tolerances exists. With
    /// `free_z`, only a wrist centre on the tool z axis is fixed by the
    /// target; otherwise `None`.
    pub fn excess(
        &self,
        base_pose: &Isometry3<f64>,
        tool_offset: &Isometry3<f64>,
        target: &Isometry3<f64>,
        free_z: bool,
        position_tolerance: f64,
        orientation_tolerance: f64,
    ) -> Option<f64> {
        let c_tool = tool_offset.inverse_transform_point(&self.wrist_in_tip);
        if free_z && c_tool.coords.xy().norm() > ON_AXIS {
            return None;
        }
        let c = target * c_tool;
        let a = base_pose * self.shoulder_in_root;
        // A pose within the tolerances moves C by at most the position
        // tolerance plus the rotation angle times C's distance from the
        // tool origin.
        let slack = position_tolerance + orientation_tolerance * c_tool.coords.norm() + ON_AXIS;
        Some((c - a).norm() - self.reach - slack)
    }
}
