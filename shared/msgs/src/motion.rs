//! Task planner ↔ motion-planner workers: plan requests and replies.

use crate::ids::ObjectId;
use crate::robot::JointTrajectory;
use rummage_geom::Pose;
use serde::{Deserialize, Serialize};

/// Discretisation of the planner's choices (the "resolution" of resolution
/// completeness: refining it enumerates more alternatives).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct PlanResolution {
    /// Top-down grasp yaw steps over π (parallel jaws are symmetric).
    pub top_grasp_steps: u32,
    /// Side grasp approach directions over 2π.
    pub side_grasp_steps: u32,
    /// Grasp heights tried along the object's z axis.
    pub grasp_heights: u32,
    /// Top-down grasp positions along the horizontal axis across the
    /// fingers (the centre, then pairs towards both ends; only where the
    /// object is long enough that the fingers stay on it).
    #[serde(default = "default_grasp_positions")]
    pub grasp_positions: u32,
    /// Largest joint step between collision checks of a motion (rad).
    pub max_joint_step_rad: f64,
}

impl Default for PlanResolution {
    fn default() -> Self {
        PlanResolution {
            top_grasp_steps: 8,
            side_grasp_steps: 16,
            grasp_heights: 3,
            grasp_positions: default_grasp_positions(),
            max_joint_step_rad: 0.02,
        }
    }
}

fn default_grasp_positions() -> u32 {
    3
}

/// An object held by the gripper.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct HeldObject {
    /// The object.
    pub object: ObjectId,
    /// Its pose in the tool frame.
    pub tool_to_object: Pose,
    /// Its shape: the planner uses it when the perceived objects no longer
    /// list the object (perception drops an object held out of view).
    pub shape: Option<rummage_geom::Shape>,
}

/// What to plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub enum PlanGoal {
    /// Enumerate grasps of `object` and report which are feasible and which
    /// objects block the others; plans no path.
    GraspCheck {
        /// The object.
        object: ObjectId,
    },
    /// Pick `object`: approach, grasp, attach, lift.
    Pick {
        /// The object.
        object: ObjectId,
    },
    /// Place the held object at the first feasible candidate (tried in order).
    Place {
        /// The held object.
        object: ObjectId,
        /// Candidate poses of the object, best first.
        candidates: Vec<Pose>,
        /// Objects whose grasps the put-down should leave reachable (beyond
        /// the paper): a candidate where the placed object would stand in
        /// an arm posture of one of their grasps (at the grasp or on its
        /// approach) is tried after every candidate that stands in none,
        /// each group in the given order. A preference, never a filter:
        /// every candidate is still tried. Empty: the given order.
        #[serde(default)]
        keep_reachable: Vec<ObjectId>,
    },
    /// Carry the held object out of the camera's view (MoveOrPlaceback).
    MoveOutOfView {
        /// The held object.
        object: ObjectId,
    },
    /// Return to the home configuration.
    Home,
    /// Pick the target and carry it out of the workspace.
    Retrieve {
        /// The target object.
        object: ObjectId,
    },
}

/// A request to one motion-planner worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct PlanRequest {
    /// Caller's id, echoed in the reply.
    pub request_id: u64,
    /// Map version to plan against (the worker keeps the latest maps).
    pub map_version: u64,
    /// Perceived-objects version to plan against.
    pub objects_version: u64,
    /// Start configuration of the active joints.
    pub start: Vec<f64>,
    /// The held object, if any.
    pub held: Option<HeldObject>,
    /// What to plan.
    pub goal: PlanGoal,
    /// Discretisation.
    pub resolution: PlanResolution,
    /// Seed of the randomised planner (same seed, same plan).
    pub seed: u64,
    /// Planning budget in milliseconds.
    pub budget_ms: u32,
    /// Plan a pick without the own-shadow allowance: the fingers may not
    /// enter the unseen space next to the picked object either (the task
    /// planner asks for it after the robot refused a pick of the object).
    #[serde(default)]
    pub strict_unseen: bool,
}

/// Count of grasps of an object blocked by another object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct BlockCount {
    /// The blocking object.
    pub object: ObjectId,
    /// Grasps (with IK solutions) in which the arm collides with it.
    pub grasps: u32,
}

/// What grasp enumeration found for one object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct GraspReport {
    /// The object.
    pub object: ObjectId,
    /// Grasps enumerated.
    pub total: u32,
    /// Grasps with an IK solution.
    pub with_ik: u32,
    /// Grasps with a collision-free IK solution.
    pub feasible: u32,
    /// Per other object: grasps whose arm collides with it.
    pub blocked_by: Vec<BlockCount>,
    /// Grasps blocked by the workspace or unseen space only.
    pub blocked_by_environment: u32,
}

/// A successful plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct PlanSuccess {
    /// The checked, timed trajectory.
    pub trajectory: JointTrajectory,
    /// Object pose in the tool frame at the grasp (picks).
    pub grasp: Option<Pose>,
    /// Index of the chosen candidate (places).
    pub placement_index: Option<u32>,
    /// Grasp enumeration results (grasp checks and picks).
    pub grasp_report: Option<GraspReport>,
}

/// Why planning failed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub enum PlanFailure {
    /// No grasp or goal pose has an inverse-kinematics solution.
    NoIk {
        /// Details.
        detail: String,
    },
    /// Every grasp with IK is in collision.
    AllGraspsInCollision {
        /// What blocked them.
        report: GraspReport,
    },
    /// No collision-free path within the budget.
    NoPath {
        /// Details.
        detail: String,
    },
    /// No candidate placement is reachable without collision.
    PlacementInfeasible {
        /// Candidates tried.
        tried: u32,
    },
    /// The request names a map or objects version the worker does not have.
    StaleMap {
        /// Version requested.
        requested: u64,
        /// Latest version the worker has.
        latest: u64,
    },
    /// The request names an object the worker does not know.
    UnknownObject {
        /// The object.
        object: ObjectId,
    },
    /// The request is malformed.
    BadRequest {
        /// Why.
        reason: String,
    },
}

/// Outcome of a plan request.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub enum PlanOutcome {
    /// Planned.
    Planned(PlanSuccess),
    /// Failed, with the reason.
    Failed(PlanFailure),
}

/// A worker's reply.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct PlanReply {
    /// The request's id.
    pub request_id: u64,
    /// The worker that answered.
    pub worker: String,
    /// Outcome.
    pub outcome: PlanOutcome,
    /// Planning time in milliseconds (request received → reply ready).
    pub planning_ms: f64,
}
