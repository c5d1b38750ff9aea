//! The project's default robot: the right arm of a Yaskawa Motoman SDA10F
//! with a Robotiq-2F-85-like gripper (`urdf/sda10f_right.urdf`, embedded).

use crate::error::RobotError;
use crate::model::{ModelSpec, RobotModel};
use crate::urdf_load::{load_urdf_str, LoadOptions};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rummage_geom::Shape;

/// The embedded URDF text.
pub const SDA10F_RIGHT_URDF: &str = include_str!("../urdf/sda10f_right.urdf");

/// The experiments' start configuration of the arm (rad).
pub const START_CONFIG: [f64; 7] = [1.75, 0.8, 0.0, -0.66, 0.0, 0.0, 0.0];

/// Distance from the flange to the grasp centre along the tool z axis (m).
pub const GRASP_DEPTH: f64 = 0.135;

/// How far the finger pads reach past the grasp centre along the tool z
/// axis (m): the URDF's finger boxes end at z 0.150 beyond the flange, the
/// grasp centre is at [`GRASP_DEPTH`].
pub const FINGER_REACH: f64 = 0.015;

/// Least length of finger pad (m, along the approach) that must overlap an
/// object for a grasp to hold it: a grasp whose grasp centre lies outside
/// the object (a fingertip grasp) holds it when the pads overlap it by
/// this much.
pub const MIN_PAD_OVERLAP: f64 = 0.008;

/// Maximum finger opening of the gripper (m): the opening of the URDF's
/// finger geometry ([`crate::collision::CollisionModel::with_opening`]
/// checks narrower ones).
pub const GRIPPER_MAX_OPENING: f64 = 0.085;

/// Clearance per side between an object and the open fingers before a
/// grasp and after a release (m).
pub const FINGER_CLEARANCE: f64 = 0.008;

/// The finger opening used around a grasp of an object `width` wide
/// between the fingers: `width` + 2 [`FINGER_CLEARANCE`], at most
/// [`GRIPPER_MAX_OPENING`].
pub fn finger_opening_for_width(width: f64) -> f64 {
    (width + 2.0 * FINGER_CLEARANCE).clamp(0.0, GRIPPER_MAX_OPENING)
}

/// Width of `shape` (pose `tool_from_object` in the tool frame) along the
/// tool's y axis (the finger closing direction).
pub fn width_between_fingers(shape: &Shape, tool_from_object: &Isometry3<f64>) -> f64 {
    let d = tool_from_object
        .rotation
        .inverse_transform_vector(&Vector3::y());
    match *shape {
        Shape::Box { size } => d.x.abs() * size[0] + d.y.abs() * size[1] + d.z.abs() * size[2],
        Shape::Cylinder { radius, height } => {
            2.0 * radius * (1.0 - d.z * d.z).max(0.0).sqrt() + height * d.z.abs()
        }
    }
}

/// The finger opening for holding (and approaching, and releasing) `shape`
/// at `tool_from_object`: [`finger_opening_for_width`] of
/// [`width_between_fingers`]. Planner and executors use it to agree on the
/// gripper's pre-grasp opening.
pub fn finger_opening_for(shape: &Shape, tool_from_object: &Isometry3<f64>) -> f64 {
    finger_opening_for_width(width_between_fingers(shape, tool_from_object))
}

/// Widest object the paper's fixed-finger grasps accept (m).
pub const GRIPPER_USABLE_WIDTH: f64 = 0.044;

/// Chain base link.
pub const BASE_LINK: &str = "torso_link";

/// Chain tip link (the flange).
pub const TIP_LINK: &str = "arm_right_link_7_t";

/// Default world pose of `base_link` (the floor under the robot).
///
/// The table workspace (x ∈ [0.67, 1.07], y ∈ [−0.35, 0.35], top at
/// z = 0.90) is given in the robot base frame of the paper's setup. With the
/// SDA10F's published offsets, the right shoulder sits at (0.10, −0.265,
/// 1.20) from `base_link`, which leaves the far half of that region out of
/// reach of an arm with 0.72 m shoulder-to-wrist reach. This default moves
/// `base_link` 0.40 m forward, 0.265 m to the left (the right shoulder
/// then sits at y = 0, the workspace's centre line) and 0.25 m up (a
/// pedestal), chosen by scanning base positions for the reachability test
/// (top-down grasps reach about 95 % of the region, side grasps all of
/// it; the nearest top-down points right in front of the shoulder need a
/// tighter elbow fold than the arm allows). It is an assumption of this
/// project, not a measured pose.
pub fn default_base_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(
            DEFAULT_BASE_XYZ[0],
            DEFAULT_BASE_XYZ[1],
            DEFAULT_BASE_XYZ[2],
        ),
        UnitQuaternion::identity(),
    )
}

/// Translation of [`default_base_pose`] (m).
pub const DEFAULT_BASE_XYZ: [f64; 3] = [0.40, 0.265, 0.25];

/// The tool (grasp) frame relative to the flange: `tool0` (flange rotated
/// π about z), then [`GRASP_DEPTH`] along z. Tool z is the approach
/// direction, tool y the finger closing direction.
pub fn grasp_offset() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
    ) * Isometry3::translation(0.0, 0.0, GRASP_DEPTH)
}

/// The model spec of the default robot with the given base pose.
pub fn spec(base_pose: Isometry3<f64>) -> ModelSpec {
    let mut s = ModelSpec::new(BASE_LINK, TIP_LINK);
    s.tool_offset = grasp_offset();
    s.base_pose = base_pose;
    s.finger_links = Some(vec![
        "gripper_left_finger".into(),
        "gripper_right_finger".into(),
    ]);
    s.home = Some(START_CONFIG.to_vec());
    s
}

impl RobotModel {
    /// The project's default robot at [`default_base_pose`] (needs no files).
    pub fn default_sda10f() -> RobotModel {
        // The embedded URDF is tested; failing here is a build defect.
        Self::sda10f_with_base(default_base_pose()).expect("embedded SDA10F URDF is valid")
    }

    /// The default robot with another base pose.
    pub fn sda10f_with_base(base_pose: Isometry3<f64>) -> Result<RobotModel, RobotError> {
        let tree = load_urdf_str(
            SDA10F_RIGHT_URDF,
            &LoadOptions {
                use_ros_package_path: false,
                ..Default::default()
            },
        )?;
        RobotModel::new(tree, &spec(base_pose))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_model_has_the_right_arm_chain() {
        let m = RobotModel::default_sda10f();
        assert_eq!(m.dof(), 7);
        assert_eq!(m.active_joint_names()[0], "arm_right_joint_1_s");
        assert_eq!(m.active_joint_names()[6], "arm_right_joint_7_t");
        // Zero configuration: the arm points straight out to the right.
        // Shoulder at base + (0.10, −0.265, 1.20); 0.36 + 0.36 + 0.155
        // along −y to the flange, then the grasp centre 0.135 further.
        let b = DEFAULT_BASE_XYZ;
        let t = m.tool_pose(&[0.0; 7]);
        let want = Vector3::new(b[0] + 0.1, b[1] - 0.265 - 0.875 - GRASP_DEPTH, b[2] + 1.2);
        assert!(
            (t.translation.vector - want).norm() < 1e-9,
            "{:?}",
            t.translation
        );
        assert!((t.rotation * Vector3::z() + Vector3::y()).norm() < 1e-9);
        assert!((m.velocity_limits()[6] - 400f64.to_radians()).abs() < 1e-3);
        assert!(m.is_finger_link(m.link_index("gripper_left_finger").unwrap()));
        assert!(!m.is_finger_link(m.link_index("gripper_base").unwrap()));
        assert!(m.is_gripper_link(m.link_index("gripper_base").unwrap()));
    }

    #[test]
    fn finger_reach_matches_the_urdf_fingers() {
        use crate::geometry::LinkShape;
        let m = RobotModel::default_sda10f();
        let tree = m.tree();
        for name in ["gripper_left_finger", "gripper_right_finger"] {
            let l = tree.links.iter().position(|l| l.name == name).unwrap();
            let j = tree.parent_joint[l].unwrap();
            let joint_z = tree.joints[j].origin.translation.z;
            let c = &tree.links[l].collisions[0];
            let LinkShape::Box { half_extents } = c.shape else {
                panic!("{name}: not a box");
            };
            let tip = joint_z + c.origin.translation.z + half_extents.z;
            assert!(
                (tip - GRASP_DEPTH - FINGER_REACH).abs() < 1e-9,
                "{name}: tip {tip}"
            );
        }
    }
}
