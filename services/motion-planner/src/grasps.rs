//! Geometric parallel-jaw grasps of boxes and upright cylinders.
//!
//! Tool frame convention (robot crate): z = approach direction, y = finger
//! closing direction, origin = grasp centre.
//!
//! - **Top-down** grasps: approach along the object's −z; the closing
//!   direction turns in `top_grasp_steps` yaw steps over π (parallel jaws
//!   are symmetric) measured from the object's x axis; a step is kept when
//!   the object's width along the closing direction fits the usable gripper
//!   width. The grasp centre lies `grasp_depth` below the top face (at most
//!   half the height), at `grasp_positions` positions along the axis across
//!   the fingers: the centre, then pairs towards both ends (a long wall can
//!   be taken near an end, where its far finger does not meet what stands
//!   behind the wall's middle). Then the same grasps again as **fingertip
//!   grasps** (when `shallow_grasp_overlap` is set): the finger pads
//!   overlap only the top `shallow_grasp_overlap` of the object's sides
//!   (the grasp centre may then lie above the top face), so the fingers
//!   clear what stands close beside the object's lower part: a wall in
//!   front of an object that rises a little above it, the shadow that
//!   wall casts.
//! - **Side** grasps: horizontal approach directions in `side_grasp_steps`
//!   steps over 2π (direction φ points from the gripper towards the object,
//!   in the object's frame); kept when the width along the closing direction
//!   (ẑ × approach) fits; at `grasp_heights` heights spread evenly over the
//!   object's height (highest first). The grasp centre lies `grasp_depth`
//!   past the approached face (at most the half extent).
//! - **Pitched** grasps: for every side-grasp direction whose closing
//!   width fits, `pitched_steps` approach pitches between horizontal and
//!   vertical (at `90° · i / (pitched_steps + 1)` below the horizontal),
//!   aimed at the top edge of the approached face: the grasp centre lies
//!   `grasp_depth` inside that edge along the approach. They give the arm
//!   postures between a top-down grasp (the palm over the object, where
//!   neighbours often are) and a side grasp (the forearm down at the
//!   table).
//! - Each grasp has a pre-grasp `pre_grasp_offset` back along the approach
//!   and a lift `lift_height` straight up (world z).
//!
//! Order: top-down grasps by yaw step and position, then pitched grasps by pitch
//! (steepest first) and direction step, then side grasps by height
//! (highest first) and direction step. It depends only on the shape, pose and
//! resolution.

use crate::config::PlannerConfig;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rummage_geom::Shape;
use rummage_msgs::motion::PlanResolution;
use std::f64::consts::PI;

/// Kind of grasp.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GraspKind {
    /// Approach from above.
    TopDown,
    /// Horizontal approach.
    Side,
    /// Approach tilted down between horizontal and vertical, at the top
    /// edge of a face.
    Pitched,
}

/// One candidate grasp, in world poses of the tool frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Grasp {
    /// Position in the enumeration.
    pub index: u32,
    /// Top-down or side.
    pub kind: GraspKind,
    /// Tool pose at the grasp.
    pub grasp: Isometry3<f64>,
    /// Tool pose at the pre-grasp (back along the approach).
    pub pre_grasp: Isometry3<f64>,
    /// Tool pose after the lift (straight up).
    pub lift: Isometry3<f64>,
    /// Pose of the object in the tool frame while held.
    pub tool_to_object: Isometry3<f64>,
    /// Object width between the fingers (m).
    pub width: f64,
}

/// Geometry settings of grasp enumeration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspGeometry {
    /// Usable finger opening (m).
    pub gripper_width: f64,
    /// Depth of the grasp centre past the approached face (m).
    pub grasp_depth: f64,
    /// How far the finger pads of the fingertip top-down grasps, tried
    /// after the others, reach down the object's sides (m); `0` = none.
    /// Their grasp centre lies this much less
    /// [`rummage_robot::sda10f::FINGER_REACH`] below the top.
    pub shallow_grasp_overlap: f64,
    /// Pre-grasp offset (m).
    pub pre_grasp_offset: f64,
    /// Lift height (m).
    pub lift_height: f64,
    /// Pitched approach angles between horizontal and vertical.
    pub pitched_steps: u32,
}

impl GraspGeometry {
    /// The geometry of a planner configuration.
    pub fn from_config(c: &PlannerConfig) -> Self {
        GraspGeometry {
            gripper_width: c.gripper_width,
            grasp_depth: c.grasp_depth,
            shallow_grasp_overlap: c.shallow_grasp_overlap,
            pre_grasp_offset: c.pre_grasp_offset,
            lift_height: c.lift_height,
            pitched_steps: c.pitched_grasp_steps,
        }
    }
}

/// Tool orientation with z = `approach` and y = `closing` (orthonormalised).
pub fn tool_frame(approach: Vector3<f64>, closing: Vector3<f64>) -> UnitQuaternion<f64> {
    let z = approach.normalize();
    let y = (closing - z * z.dot(&closing)).normalize();
    let x = y.cross(&z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// Width of the shape along the horizontal local unit direction `d`.
fn width_along(shape: &Shape, d: &Vector3<f64>) -> f64 {
    match *shape {
        Shape::Box { size } => d.x.abs() * size[0] + d.y.abs() * size[1],
        Shape::Cylinder { radius, .. } => 2.0 * radius,
    }
}

/// How far (m) the centre of a top-down grasp stays from the end of the
/// object along the axis across the fingers (so the finger pads stay on it).
pub const TOP_POSITION_END_MARGIN: f64 = 0.015;

/// Smallest offset (m) of an off-centre top-down grasp position.
const TOP_POSITION_MIN_OFFSET: f64 = 0.01;

/// Offsets along the horizontal local direction `across` (perpendicular to
/// the closing direction) of `positions` top-down grasp positions: `0`,
/// then `±a·i/m` for `i = 1..=m` (`m = (positions − 1) / 2`), where `a` is
/// the half extent minus [`TOP_POSITION_END_MARGIN`]; only the centre for
/// cylinders and for boxes with `a` below 1 cm.
fn top_positions(shape: &Shape, across: &Vector3<f64>, positions: u32) -> Vec<f64> {
    let mut out = vec![0.0];
    let pairs = positions.saturating_sub(1) / 2;
    let a = match shape {
        Shape::Box { .. } => 0.5 * width_along(shape, across) - TOP_POSITION_END_MARGIN,
        Shape::Cylinder { .. } => 0.0,
    };
    if pairs == 0 || a < TOP_POSITION_MIN_OFFSET {
        return out;
    }
    for i in 1..=pairs.min(32) {
        let s = a * i as f64 / pairs as f64;
        out.extend([s, -s]);
    }
    out
}

/// Enumerates the grasps of `shape` at `pose` (see the module docs).
pub fn enumerate_grasps(
    shape: &Shape,
    pose: &Isometry3<f64>,
    res: &PlanResolution,
    geo: &GraspGeometry,
) -> Vec<Grasp> {
    let mut out = Vec::new();
    let h = shape.height();
    let up_world = Vector3::z();
    let mut push =
        |kind, local_pos: Vector3<f64>, approach: Vector3<f64>, closing: Vector3<f64>, width| {
            let rot = pose.rotation * tool_frame(approach, closing);
            let pos = pose * nalgebra::Point3::from(local_pos);
            let grasp = Isometry3::from_parts(Translation3::from(pos.coords), rot);
            let a_world = rot * Vector3::z();
            let pre_grasp = Isometry3::from_parts(
                Translation3::from(pos.coords - a_world * geo.pre_grasp_offset),
                rot,
            );
            let lift = Isometry3::from_parts(
                Translation3::from(pos.coords + up_world * geo.lift_height),
                rot,
            );
            out.push(Grasp {
                index: out.len() as u32,
                kind,
                grasp,
                pre_grasp,
                lift,
                tool_to_object: grasp.inverse() * pose,
                width,
            });
        };
    let top_steps = res.top_grasp_steps.min(3600);
    let deep = geo.grasp_depth.min(h * 0.5);
    let mut depths = vec![deep];
    let fingertip = geo.shallow_grasp_overlap - rummage_robot::sda10f::FINGER_REACH;
    if geo.shallow_grasp_overlap > 0.0 && fingertip < deep {
        depths.push(fingertip);
    }
    for depth in depths {
        for k in 0..top_steps {
            let yaw = PI * k as f64 / top_steps as f64;
            let c = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
            let w = width_along(shape, &c);
            if w > geo.gripper_width {
                continue;
            }
            let across = Vector3::z().cross(&c);
            for s in top_positions(shape, &across, res.grasp_positions) {
                push(
                    GraspKind::TopDown,
                    across * s + Vector3::new(0.0, 0.0, h * 0.5 - depth),
                    -Vector3::z(),
                    c,
                    w,
                );
            }
        }
    }
    // Horizontal directions (towards the object) whose closing width fits:
    // (direction, closing direction, width).
    let side_steps = res.side_grasp_steps.min(3600);
    let directions: Vec<(Vector3<f64>, Vector3<f64>, f64)> = (0..side_steps)
        .filter_map(|k| {
            let phi = 2.0 * PI * k as f64 / side_steps as f64;
            let d = Vector3::new(phi.cos(), phi.sin(), 0.0);
            let c = Vector3::z().cross(&d);
            let w = width_along(shape, &c);
            (w <= geo.gripper_width).then_some((d, c, w))
        })
        .collect();
    let pitches = geo.pitched_steps.min(16);
    for i in (1..=pitches).rev() {
        let theta = 0.5 * PI * i as f64 / (pitches + 1) as f64;
        for &(d, c, w) in &directions {
            let a = d * theta.cos() - Vector3::z() * theta.sin();
            let e = 0.5 * width_along(shape, &d);
            // Inside the top edge by `grasp_depth` along the approach (at
            // most to the face's centre line and half the height).
            let depth = geo
                .grasp_depth
                .min(e / theta.cos().max(1e-9))
                .min(h * 0.5 / theta.sin().max(1e-9));
            let centre = -d * e + Vector3::new(0.0, 0.0, h * 0.5) + a * depth;
            push(GraspKind::Pitched, centre, a, c, w);
        }
    }
    let heights = res.grasp_heights.clamp(1, 64);
    for j in (0..heights).rev() {
        let z = -h * 0.5 + h * (j + 1) as f64 / (heights + 1) as f64;
        for &(d, c, w) in &directions {
            let e = 0.5 * width_along(shape, &d);
            let back = e - geo.grasp_depth.min(e);
            push(
                GraspKind::Side,
                d * -back + Vector3::new(0.0, 0.0, z),
                d,
                c,
                w,
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default geometry without pitched and shallow grasps (counted
    /// separately).
    fn geo() -> GraspGeometry {
        GraspGeometry {
            pitched_steps: 0,
            shallow_grasp_overlap: 0.0,
            ..GraspGeometry::from_config(&PlannerConfig::default())
        }
    }

    #[test]
    fn fingertip_top_grasps_repeat_the_top_grasps_higher_after_them() {
        let b = Shape::Box {
            size: [0.03, 0.03, 0.09],
        };
        let pose = Isometry3::translation(0.9, 0.0, 0.945);
        let plain = enumerate_grasps(&b, &pose, &res(4, 0, 1), &geo());
        let both = enumerate_grasps(
            &b,
            &pose,
            &res(4, 0, 1),
            &GraspGeometry {
                shallow_grasp_overlap: 0.01,
                ..geo()
            },
        );
        assert_eq!(both.len(), 2 * plain.len());
        let top = 0.945 + 0.045;
        for (i, g) in both.iter().enumerate() {
            // Fingertip grasps: the centre 5 mm above the top, the pads
            // 10 mm down the sides.
            let want = if i < plain.len() { 0.02 } else { -0.005 };
            assert!(
                (top - g.grasp.translation.z - want).abs() < 1e-9,
                "grasp {i}"
            );
        }
    }

    fn res(top: u32, side: u32, heights: u32) -> PlanResolution {
        PlanResolution {
            top_grasp_steps: top,
            side_grasp_steps: side,
            grasp_heights: heights,
            grasp_positions: 1,
            ..Default::default()
        }
    }

    #[test]
    fn top_down_positions_run_along_a_wall_but_not_a_cube() {
        let p = Isometry3::translation(0.9, 0.0, 0.94);
        let positions = |shape: &Shape, n: u32| {
            let r = PlanResolution {
                grasp_positions: n,
                ..res(4, 8, 2)
            };
            enumerate_grasps(shape, &p, &r, &geo())
                .into_iter()
                .filter(|g| g.kind == GraspKind::TopDown)
                .map(|g| g.grasp.translation.vector)
                .collect::<Vec<_>>()
        };
        let wall = Shape::Box {
            size: [0.03, 0.15, 0.15],
        };
        let w = positions(&wall, 3);
        // Closing across the thin side (x), positions along y: 0, ±(7.5 − 1.5) cm.
        assert_eq!(w.len(), 3);
        let ys: Vec<f64> = w.iter().map(|v| v.y).collect();
        assert!(ys[0].abs() < 1e-9 && (ys[1] - 0.06).abs() < 1e-9 && (ys[2] + 0.06).abs() < 1e-9);
        assert!(w.iter().all(|v| (v.x - 0.9).abs() < 1e-9));
        assert_eq!(positions(&wall, 5).len(), 5);
        assert_eq!(positions(&wall, 1).len(), 1);
        // A 3 cm cube is too short for off-centre positions; a cylinder never has them.
        let cube = Shape::Box {
            size: [0.03, 0.03, 0.08],
        };
        assert_eq!(positions(&cube, 3).len(), 4);
        let cyl = Shape::Cylinder {
            radius: 0.015,
            height: 0.1,
        };
        assert_eq!(positions(&cyl, 3).len(), 4);
    }

    #[test]
    fn counts_per_resolution() {
        let cube = Shape::Box {
            size: [0.03, 0.03, 0.08],
        };
        let p = Isometry3::translation(0.9, 0.0, 0.94);
        // A 3 cm cube fits at every yaw (diagonal 4.24 cm < 4.4 cm).
        assert_eq!(
            enumerate_grasps(&cube, &p, &res(4, 8, 2), &geo()).len(),
            4 + 16
        );
        assert_eq!(
            enumerate_grasps(&cube, &p, &res(8, 16, 3), &geo()).len(),
            8 + 48
        );
        // A wall 3 × 15 cm: closing only across the thin side.
        let wall = Shape::Box {
            size: [0.03, 0.15, 0.15],
        };
        let g = enumerate_grasps(&wall, &p, &res(4, 8, 2), &geo());
        let top = g.iter().filter(|g| g.kind == GraspKind::TopDown).count();
        assert_eq!(top, 1);
        // Side: approach along ±y (closing along x): 2 directions × 2 heights.
        assert_eq!(g.len() - top, 4);
        // Too wide: nothing.
        let big = Shape::Box {
            size: [0.06, 0.06, 0.1],
        };
        assert!(enumerate_grasps(&big, &p, &res(4, 8, 2), &geo()).is_empty());
        let cyl = Shape::Cylinder {
            radius: 0.015,
            height: 0.12,
        };
        assert_eq!(enumerate_grasps(&cyl, &p, &res(4, 8, 2), &geo()).len(), 20);
    }

    #[test]
    fn geometry_of_grasps() {
        let cube = Shape::Box {
            size: [0.03, 0.04, 0.08],
        };
        let pose = Isometry3::from_parts(
            Translation3::new(0.9, 0.1, 0.94),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
        );
        let geo = geo();
        let gs = enumerate_grasps(&cube, &pose, &res(4, 8, 2), &geo);
        for (i, g) in gs.iter().enumerate() {
            assert_eq!(g.index as usize, i);
            let a = g.grasp.rotation * Vector3::z();
            // Pre-grasp 2 cm back along the approach, same orientation.
            let d = g.grasp.translation.vector - g.pre_grasp.translation.vector;
            assert!((d - a * 0.02).norm() < 1e-12);
            // Lift straight up.
            let l = g.lift.translation.vector - g.grasp.translation.vector;
            assert!((l - Vector3::z() * geo.lift_height).norm() < 1e-12);
            // Width along the closing axis fits and matches the shape.
            assert!(g.width <= geo.gripper_width + 1e-12);
            // The object pose is recovered from the grasp.
            let back = g.grasp * g.tool_to_object;
            assert!((back.translation.vector - pose.translation.vector).norm() < 1e-12);
            // The grasp centre is inside the object.
            assert!(cube.contains_world(&pose, &g.grasp.translation.vector.into()));
            match g.kind {
                GraspKind::TopDown => {
                    assert!((a + Vector3::z()).norm() < 1e-9);
                    let top = pose.translation.z + 0.04;
                    assert!((g.grasp.translation.z - (top - 0.02)).abs() < 1e-9);
                }
                GraspKind::Side => assert!(a.z.abs() < 1e-12),
                GraspKind::Pitched => unreachable!("no pitched grasps in this geometry"),
            }
        }
        // Side grasps: 8 directions, closing along x (3 cm) for approaches along
        // ±y, along y (4 cm) for approaches along ±x; diagonals are too wide.
        let side: Vec<_> = gs.iter().filter(|g| g.kind == GraspKind::Side).collect();
        assert_eq!(side.len(), 8);
    }

    #[test]
    fn pitched_grasps_aim_at_the_top_edge() {
        let wall = Shape::Box {
            size: [0.03, 0.15, 0.15],
        };
        let pose = Isometry3::translation(0.9, 0.0, 0.975);
        let geo = GraspGeometry {
            pitched_steps: 2,
            ..geo()
        };
        let gs = enumerate_grasps(&wall, &pose, &res(4, 8, 2), &geo);
        let pitched: Vec<_> = gs.iter().filter(|g| g.kind == GraspKind::Pitched).collect();
        // Two pitches × the two directions along the wall's long side.
        assert_eq!(pitched.len(), 4);
        // Ordered after the top-down and before the side grasps.
        let first = gs
            .iter()
            .position(|g| g.kind == GraspKind::Pitched)
            .unwrap();
        assert!(gs[..first].iter().all(|g| g.kind == GraspKind::TopDown));
        assert!(gs[first + 4..].iter().all(|g| g.kind == GraspKind::Side));
        for (g, deg) in pitched.iter().zip([60.0f64, 60.0, 30.0, 30.0]) {
            let a = g.grasp.rotation * Vector3::z();
            // Tilted down by the pitch, closing horizontally across the thin side.
            assert!((a.z + deg.to_radians().sin()).abs() < 1e-9, "{a:?}");
            let c = g.grasp.rotation * Vector3::y();
            assert!(c.z.abs() < 1e-9 && c.y.abs() < 1e-9);
            assert!((g.width - 0.03).abs() < 1e-9);
            // The centre is inside the wall, 2 cm along the approach from
            // the top edge of the approached end face.
            let p = g.grasp.translation.vector;
            assert!(wall.contains_world(&pose, &p.into()));
            let edge = p - a * 0.02;
            assert!((edge.z - 1.05).abs() < 1e-9);
            assert!((edge.y.abs() - 0.075).abs() < 1e-9);
        }
    }
}
