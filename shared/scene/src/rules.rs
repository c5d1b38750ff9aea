//! [`SceneRules`]: the settings of the obstacle rules (see
//! [`crate::scene`]), one struct for the motion planner and the driver's
//! map pre-flight.

use serde::{Deserialize, Serialize};

/// A static axis-aligned workspace box (table top, shelf wall).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaticBox {
    /// Name, for messages.
    pub name: String,
    /// Centre in the world (m).
    pub center: [f64; 3],
    /// Full side lengths (m).
    pub size: [f64; 3],
}

/// The settings of the obstacle rules of [`crate::PlanningScene`] and of
/// [`crate::verify_motion`]. Defaults: the simulated cell's table and the
/// margins the motion planner uses by default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneRules {
    /// Static workspace boxes. Default: the simulated cell's table, centre
    /// (0.895, 0.075, 0.875), size (0.55, 0.95, 0.05).
    pub static_boxes: Vec<StaticBox>,
    /// Each static box grows by this much (m) to the sides and downwards
    /// (the top stays: objects stand on it). Default 0.005.
    pub static_box_margin: f64,
    /// Pose margin (m) of the exact shadow test that replaces the map's
    /// conservative outline of a recognised object; negative turns the
    /// replacement off. Default 0.003.
    pub shadow_margin: f64,
    /// Width (m) of the own-shadow shell next to a recognised object that
    /// the fingers of a grasp of that object may enter; negative turns the
    /// shell off. Default 0.04.
    pub own_shadow_reach: f64,
    /// Let the whole gripper, not only the fingers, enter the own-shadow
    /// shell of the object being grasped. Default false.
    pub own_shadow_gripper: bool,
    /// Blocked voxels the robot (and the held object) occupies at a
    /// motion's start, grown by this much (m), are cleared: the space the
    /// robot fills holds nothing else. Default 0.01.
    pub robot_space_margin: f64,
    /// Bottom slab (m) of a held object not checked while it leaves or
    /// reaches its support (the straight lift and the place descent).
    /// Default 0.02.
    pub support_clearance: f64,
}

impl Default for SceneRules {
    fn default() -> Self {
        SceneRules {
            static_boxes: vec![StaticBox {
                name: "table".into(),
                center: [0.895, 0.075, 0.875],
                size: [0.55, 0.95, 0.05],
            }],
            static_box_margin: 0.005,
            shadow_margin: 0.003,
            own_shadow_reach: 0.04,
            own_shadow_gripper: false,
            robot_space_margin: 0.01,
            support_clearance: 0.02,
        }
    }
}

impl SceneRules {
    /// The simulator's shelf walls (left, right, back, 0.02 m thick,
    /// 0.30 m tall) and ceiling.
    pub fn shelf_boxes() -> Vec<StaticBox> {
        let (t, z0, h) = (0.02, 0.90, 0.30);
        let wall = |name: &str, center: [f64; 3], size: [f64; 3]| StaticBox {
            name: name.into(),
            center,
            size,
        };
        vec![
            wall(
                "left_wall",
                [0.87, 0.35 + t / 2.0, z0 + h / 2.0],
                [0.44, t, h],
            ),
            wall(
                "right_wall",
                [0.87, -0.35 - t / 2.0, z0 + h / 2.0],
                [0.44, t, h],
            ),
            wall(
                "back_wall",
                [1.07 + t / 2.0, 0.0, z0 + h / 2.0],
                [t, 0.74, h],
            ),
            wall(
                "ceiling",
                [0.87, 0.0, z0 + h + 0.1 + t / 2.0],
                [0.44, 0.74, t],
            ),
        ]
    }
}
