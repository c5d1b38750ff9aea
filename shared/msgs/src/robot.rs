//! Task planner ↔ robot driver: joint state, trajectories and their execution.

use crate::ids::ObjectId;
use rummage_geom::Pose;
use serde::{Deserialize, Serialize};

/// Joint positions (and optionally velocities) of the robot's active joints.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct JointState {
    /// Time of the reading, nanoseconds.
    pub stamp_ns: u64,
    /// Joint names, in the robot model's active-joint order.
    pub names: Vec<String>,
    /// Positions (rad or m).
    pub positions: Vec<f64>,
    /// Velocities (rad/s or m/s); empty when unknown.
    pub velocities: Vec<f64>,
    /// Object currently held by the gripper, if any.
    pub held: Option<ObjectId>,
    /// The last object the gripper let go of, and where (see [`Release`]).
    #[serde(default)]
    pub last_release: Option<Release>,
}

/// An object the gripper let go of, where the executed trajectory put it:
/// the tool pose at the release waypoint times the grasp the trajectory's
/// attach event named (the planner's estimate, not a measurement). The
/// camera may not see where the object went (behind another one), so
/// perception keeps the object there until a frame shows otherwise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct Release {
    /// The released object.
    pub object: ObjectId,
    /// Its pose at the release.
    pub pose: Pose,
    /// Releases so far (1 for the first): a new release has a new number.
    pub count: u64,
}

/// One waypoint of a timed joint trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct TrajectoryPoint {
    /// Joint positions.
    pub positions: Vec<f64>,
    /// Joint velocities at the waypoint.
    pub velocities: Vec<f64>,
    /// Time from the trajectory's start, seconds (non-decreasing).
    pub time_from_start_s: f64,
}

/// What the gripper does at a waypoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub enum GripperAction {
    /// Close on `object`; it then moves with the tool at `tool_to_object`.
    Attach {
        /// The grasped object (perception's id).
        object: ObjectId,
        /// Pose of the object in the tool frame while held.
        tool_to_object: Pose,
    },
    /// Open and release the held object where it is.
    Detach {
        /// The released object.
        object: ObjectId,
    },
}

/// A gripper event, applied when the robot reaches waypoint `at_point`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct GripperEvent {
    /// Index of the waypoint.
    pub at_point: u32,
    /// What happens.
    pub action: GripperAction,
}

/// A timed joint trajectory with gripper events.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct JointTrajectory {
    /// Joint names, in the order of every point's vectors.
    pub joint_names: Vec<String>,
    /// Waypoints; the first must match the robot's current state.
    pub points: Vec<TrajectoryPoint>,
    /// Gripper events in waypoint order.
    pub events: Vec<GripperEvent>,
}

impl JointTrajectory {
    /// Duration in seconds (time of the last point).
    pub fn duration_s(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.time_from_start_s)
    }
}

/// A request to execute one action (answered on `robot/execute`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct ExecuteRequest {
    /// Unique id (at most 256 bytes): a repeated request with the same id
    /// returns the first result and never moves twice (the driver
    /// remembers its most recent 4096 ids).
    pub action_id: String,
    /// Human-readable description ("pick o4", "place o4 at …").
    pub description: String,
    /// The motion.
    pub trajectory: JointTrajectory,
    /// Version of the voxel map the motion was planned against; the
    /// driver's map pre-flight checks it against that map (0: the latest
    /// the driver has).
    #[serde(default)]
    pub map_version: u64,
}

/// Result of an execute request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub enum ExecuteOutcome {
    /// Executed to the end.
    Executed,
    /// Refused before moving (unsafe or malformed); nothing moved.
    Refused {
        /// Why.
        reason: String,
    },
    /// Started but did not finish (hardware fault, world rule broken).
    Failed {
        /// Why.
        reason: String,
    },
}

/// Reply to an [`ExecuteRequest`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct ExecuteReply {
    /// The request's id.
    pub action_id: String,
    /// Outcome.
    pub outcome: ExecuteOutcome,
    /// (Simulated) execution time in seconds.
    pub execution_s: f64,
    /// Joint state after the action.
    pub joint_state: JointState,
    /// Sequence number of the first camera frame published after the action.
    pub frame_seq: Option<u64>,
}

/// Counters of the driver, for reports.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct DriverStats {
    /// Actions executed.
    pub executed: u64,
    /// Actions refused before moving (any reason, the map pre-flight's
    /// refusals included).
    pub refusals: u64,
    /// Of the refusals, those of the map pre-flight (the motion meets space
    /// the driver's latest map does not show free, or there is no map).
    #[serde(default)]
    pub map_refusals: u64,
    /// Executed trajectories that the map pre-flight cleared only by the
    /// own-shadow allowance (a picking finger in unseen space behind the
    /// picked object, which the map does not certify).
    #[serde(default)]
    pub own_shadow_trajectories: u64,
    /// Ground-truth collisions detected (simulator backend).
    pub collisions: u64,
    /// Total (simulated) execution time, seconds.
    pub execution_s: f64,
    /// Whether the target has left the workspace in the gripper.
    pub target_retrieved: bool,
}
