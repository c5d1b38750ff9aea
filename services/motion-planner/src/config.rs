//! Planner configuration (serde, every field defaulted).

use serde::{Deserialize, Serialize};

use rummage_scene::SceneRules;
pub use rummage_scene::StaticBox;

/// RRT-Connect settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RrtConfig {
    /// Largest extension step in joint space (Euclidean norm, rad). Default 1.5.
    pub step: f64,
    /// Tree extensions before giving up (each attempt). Default 3000.
    pub max_iterations: u32,
    /// Attempts with fresh random streams (the paper uses 5). Default 3.
    pub attempts: u32,
    /// Random shortcut trials on the found path. Default 40.
    pub shortcut_iterations: u32,
    /// A pick first tries the transit of every arm posture of every grasp
    /// with one attempt of this many extensions, and only then, for the
    /// postures that ran out of it, the full budget (`attempts` ×
    /// `max_iterations`). 0: the full budget at once. Default 300.
    pub quick_iterations: u32,
}

impl Default for RrtConfig {
    fn default() -> Self {
        RrtConfig {
            step: 1.5,
            max_iterations: 3000,
            attempts: 3,
            shortcut_iterations: 40,
            quick_iterations: 300,
        }
    }
}

/// Everything the planner is configured with (besides the robot model).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Static workspace boxes. Default: the simulated cell's table, centre
    /// (0.895, 0.075, 0.875), size (0.55, 0.95, 0.05) (it holds the paper's
    /// workspace with room around it to put objects down). [`PlannerConfig::with_shelf`]
    /// adds the shelf walls and ceiling of the simulator's shelf scenes.
    pub static_boxes: Vec<StaticBox>,
    /// Clearance (m) the robot and the held object keep from every face of
    /// a static box but its top: each box grows by this much to the sides
    /// and downwards (the top stays, objects stand on it). Default 0.005:
    /// the arm of a plan with none grazed the table's front edge at 0.02 mm
    /// and the driver's continuous audit refused it.
    pub static_box_margin: f64,
    /// Clearance (m) a put-down keeps from the arm postures of the grasps
    /// of [`rummage_msgs::motion::PlanGoal::Place`]'s `keep_reachable`
    /// objects: a candidate whose object, grown by this, meets one of them
    /// is tried after the others. Default 0.01.
    pub keep_reach_margin: f64,
    /// Pre-grasp offset back along the approach direction (m). Default 0.02 (paper).
    pub pre_grasp_offset: f64,
    /// Extra straight-line approach before the pre-grasp (m): the transit
    /// ends this much farther back along the approach, clear of the
    /// clutter's conservative margins, and a straight tool line runs from
    /// there through the pre-grasp to the grasp.
    pub approach_standoff: f64,
    /// A place ends with a transit back to the robot's home configuration
    /// (out of the camera's way) when one is found.
    pub home_after_place: bool,
    /// Further IK solutions (from random seeds) tried for a feasible grasp
    /// whose lift or transit failed with the first one.
    pub ik_alternatives: u32,
    /// Further IK solutions (random seeds) tried for a grasp whose first
    /// arm posture collides (with itself, the table or the clutter).
    /// Default 3.
    pub ik_retries: u32,
    /// Place postures: further closed-form IK solutions (other arm angles
    /// and branches, nearest the start first) offered when the nearest one
    /// collides with the arm itself, the held object or the scene. 0: only
    /// the nearest. Default 16.
    pub place_ik_alternatives: u32,
    /// Approach pitches between side and top-down grasps, aimed at the top
    /// edge of a face (see `grasps`); 2 gives 30° and 60°. Default 0: with
    /// 2, runs on 10- and 14-object scenes had picks refused by the
    /// driver's pre-flight check (a fingertip at the table), not yet
    /// explained.
    pub pitched_grasp_steps: u32,
    /// Blocked voxels within this distance of the robot's body (and the
    /// held object) at a request's start are cleared for that request:
    /// the robot occupies that space, so nothing else is there. Default
    /// 0.01 m.
    pub robot_space_margin: f64,
    /// Pre-place offset above the placement (m). Default 0.08 (paper).
    pub pre_place_offset: f64,
    /// Straight-up lift after the grasp (m). Default 0.12.
    pub lift_height: f64,
    /// How far the grasp centre lies inside the object from the face the
    /// gripper approaches (m); capped at the object's half extent. Default 0.02.
    pub grasp_depth: f64,
    /// Fingertip top-down grasps, tried after every grasp at
    /// `grasp_depth`: the finger pads overlap only this much (m) of the
    /// object's sides, so the fingers stay above what stands close beside
    /// the object's lower part (a wall in front of an object that rises a
    /// little above it, the shadow that wall casts). `0` turns them off;
    /// the simulator holds an object whose overlap is at least
    /// `rummage_robot::sda10f::MIN_PAD_OVERLAP`. Default 0.01.
    pub shallow_grasp_overlap: f64,
    /// Widest object side the fingers close on (m). Default
    /// `sda10f::GRIPPER_USABLE_WIDTH` (0.044).
    pub gripper_width: f64,
    /// Pose margin (m) of the exact shadow test that replaces the map's
    /// conservative outline of a recognised object (see
    /// [`crate::scene::PlanningScene`]); negative turns the replacement off.
    pub shadow_margin: f64,
    /// Width (m) of the own-shadow shell next to a recognised object that
    /// the fingers of a grasp of that object may enter (see
    /// [`crate::scene::PlanningScene`]); negative turns the shell off.
    pub own_shadow_reach: f64,
    /// Let the whole gripper (palm included), not only the fingers, enter
    /// the own-shadow shell of the object being grasped. Default false.
    pub own_shadow_gripper: bool,
    /// Bottom slab of a held object ignored while it leaves or reaches its
    /// support (lift and place descent; the slab only sweeps the object's own
    /// space or the checked placement volume). Default 0.02 m.
    pub support_clearance: f64,
    /// Height above the candidate pose at which the placed object's volume
    /// is checked (m). Default 0.002.
    pub place_clearance: f64,
    /// Height above a put-down pose at which the held object is released
    /// (m): the object may sit that much lower in the gripper than
    /// perception measured, and the driver counts a release that needs
    /// more than 2 mm to settle as a collision. Default 0.001.
    pub release_height: f64,
    /// Height of the hover waypoints tried before RRT-Connect (the tool
    /// raised above the goal and above the start, m). Default 0.15.
    pub hover_height: f64,
    /// Tool step of straight-line Cartesian segments (m). Default 0.01.
    pub cartesian_step: f64,
    /// Largest joint change between consecutive Cartesian waypoints (rad).
    /// Default 0.2.
    pub cartesian_max_joint_jump: f64,
    /// Tool position for MoveOutOfView: behind and above the default scene
    /// camera (at about (0.33, −0.04, 1.25) looking at the table), 96° off
    /// its axis, reachable with a top-down tool at any yaw. Default
    /// (0.30, −0.50, 1.50), the documented default the services and the
    /// launcher use (a configuration file's `[motion_planner.planner]`
    /// section starts from this default too).
    pub out_of_view_position: [f64; 3],
    /// Tool position where Retrieve carries the target (outside the
    /// workspace region x ∈ [0.67, 1.07], y ∈ [−0.35, 0.35]). Default
    /// (0.55, −0.55, 1.25).
    pub retrieve_position: [f64; 3],
    /// IK seeds per grasp pose (given start, home, then random; on an
    /// S-R-S arm the closed form replaces all but the first, see
    /// `ik_arm_angle_samples`). Default 6.
    pub ik_attempts: usize,
    /// IK iterations per seed. Default 150.
    pub ik_iterations: usize,
    /// Arm angles the closed-form IK samples on an S-R-S arm (the SDA10F)
    /// once the descent from the request's seed has failed or run
    /// `ik_arm_angle_after` iterations; its solution replaces the other
    /// seeds. 0 turns it off (see `rummage_robot::srs_ik` and
    /// `rummage_robot::IkConfig`). Default 180.
    pub ik_arm_angle_samples: usize,
    /// Iterations of the seeded descent before the closed form takes over
    /// (0: only once the descent has ended). Default 30.
    pub ik_arm_angle_after: usize,
    /// RRT-Connect settings.
    pub rrt: RrtConfig,
    /// Fraction of the joint velocity limits used by the time
    /// parameterisation. Default 0.5.
    pub velocity_scale: f64,
    /// Velocity used for joints whose URDF gives no limit (rad/s). Default 1.0.
    pub fallback_velocity: f64,
    /// Fraction of the joint acceleration limits used by the time
    /// parameterisation. Default 0.5.
    pub acceleration_scale: f64,
    /// Fraction of the joint jerk limits used by the time
    /// parameterisation. Default 0.5.
    pub jerk_scale: f64,
    /// Largest time between trajectory samples while the arm moves (s;
    /// at most the driver's 0.05). Default 0.04.
    pub sample_period_s: f64,
    /// Time the arm stands still at each gripper event while the gripper
    /// opens or closes (s). Default 0.5.
    pub gripper_seconds: f64,
    /// Waypoints where a path turns by more than this are full stops
    /// (rad, between joint-space directions). Default 0.3.
    pub max_turn_rad: f64,
    /// Attach the full grasp report to successful picks (costs an IK per
    /// grasp). Default false (failed picks always carry it).
    pub report_on_pick: bool,
    /// Grasp reports check the lift of the grasps with a free approach
    /// (until one is free): an object whose every such grasp has a blocked
    /// lift is not pickable, and what blocks the lifts becomes its "grasp
    /// blocked by" blockers. Default true.
    pub lift_in_grasp_check: bool,
    /// Picks try the grasps that could put the object down on the table
    /// (the arm clears the table with the object on it) before those that
    /// could only put it back where it stands (side grasps of an object
    /// resting high). Default true.
    pub prefer_table_placeable: bool,
    /// Run the dense exact verification of every trajectory. Default true;
    /// only benchmarks that isolate planning time switch it off.
    pub verify: bool,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        // The obstacle rules' settings default as the shared rules do.
        let rules = SceneRules::default();
        PlannerConfig {
            static_boxes: rules.static_boxes,
            static_box_margin: rules.static_box_margin,
            keep_reach_margin: 0.01,
            pre_grasp_offset: 0.02,
            approach_standoff: 0.05,
            home_after_place: true,
            ik_alternatives: 2,
            ik_retries: 3,
            place_ik_alternatives: 16,
            pitched_grasp_steps: 0,
            robot_space_margin: rules.robot_space_margin,
            pre_place_offset: 0.08,
            lift_height: 0.12,
            grasp_depth: 0.02,
            shallow_grasp_overlap: 0.01,
            shadow_margin: rules.shadow_margin,
            own_shadow_reach: rules.own_shadow_reach,
            own_shadow_gripper: rules.own_shadow_gripper,
            gripper_width: rummage_robot::sda10f::GRIPPER_USABLE_WIDTH,
            support_clearance: rules.support_clearance,
            place_clearance: 0.002,
            release_height: 0.001,
            hover_height: 0.15,
            cartesian_step: 0.01,
            cartesian_max_joint_jump: 0.2,
            out_of_view_position: [0.30, -0.50, 1.50],
            retrieve_position: [0.55, -0.55, 1.25],
            ik_attempts: 6,
            ik_iterations: 150,
            ik_arm_angle_samples: 180,
            ik_arm_angle_after: 30,
            rrt: RrtConfig::default(),
            velocity_scale: 0.5,
            fallback_velocity: 1.0,
            acceleration_scale: 0.5,
            jerk_scale: 0.5,
            sample_period_s: 0.04,
            gripper_seconds: 0.5,
            max_turn_rad: 0.3,
            report_on_pick: false,
            lift_in_grasp_check: true,
            prefer_table_placeable: true,
            verify: true,
        }
    }
}

impl PlannerConfig {
    /// The default configuration plus the simulator's shelf walls (left,
    /// right, back, 0.02 m thick, 0.30 m tall) and ceiling.
    pub fn with_shelf() -> Self {
        let mut c = PlannerConfig::default();
        c.static_boxes.extend(SceneRules::shelf_boxes());
        c
    }

    /// The obstacle rules of this configuration's planning scenes and
    /// final check ([`rummage_scene`]).
    pub fn scene_rules(&self) -> SceneRules {
        SceneRules {
            static_boxes: self.static_boxes.clone(),
            static_box_margin: self.static_box_margin,
            shadow_margin: self.shadow_margin,
            own_shadow_reach: self.own_shadow_reach,
            own_shadow_gripper: self.own_shadow_gripper,
            robot_space_margin: self.robot_space_margin,
            support_clearance: self.support_clearance,
        }
    }
}
