//! How the pipeline touches the world: the [`Cell`] trait.
//!
//! The service shell implements it over Zenoh (camera → perception →
//! mapping, motion-planner workers, robot driver); in-process tests
//! implement it over the simulator and the service libraries. The pipeline
//! only ever sees wire messages, so it cannot peek at ground truth.

use rummage_geom::{CameraIntrinsics, Pose};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{PlanReply, PlanRequest};
use rummage_msgs::objects::{ModelLibrary, PerceivedObjects};
use rummage_msgs::robot::{ExecuteReply, ExecuteRequest, JointState};

/// The camera that produced an observation.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraModel {
    /// Pinhole intrinsics.
    pub intrinsics: CameraIntrinsics,
    /// Pose of the optical frame in the world (used by the shadow kernel).
    pub pose: Pose,
}

/// A fresh view of the world after the last action.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// The known model library.
    pub library: ModelLibrary,
    /// Perception's belief (its `discovered` list refers to the frame taken
    /// after the last action).
    pub objects: PerceivedObjects,
    /// The occlusion voxel map built from the same frame.
    pub map: VoxelMap,
    /// The robot's joint state.
    pub joints: JointState,
    /// The camera.
    pub camera: CameraModel,
}

/// Why a cell operation failed (transport or service trouble, not a
/// planning or execution outcome: those travel inside the replies).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CellError {
    /// No fresh observation could be obtained.
    #[error("sensing failed: {0}")]
    Sense(String),
    /// A plan request got no reply.
    #[error("planning request failed: {0}")]
    Plan(String),
    /// An execute request got no reply.
    #[error("execution request failed: {0}")]
    Execute(String),
    /// The task was cancelled.
    #[error("cancelled")]
    Cancelled,
}

/// The world as the task planner sees it. Synchronous: the shell runs the
/// pipeline on a blocking thread.
pub trait Cell {
    /// A fresh observation taken after the last executed action (the map
    /// and objects must be the ones plan requests will be checked against).
    fn sense(&mut self) -> Result<Observation, CellError>;

    /// Plans a batch of requests concurrently across the motion-planner
    /// workers; the replies come back in request order, one per request.
    fn plan(&mut self, requests: Vec<PlanRequest>) -> Vec<Result<PlanReply, CellError>>;

    /// Executes one action on the robot. Executing the same `action_id`
    /// twice must not move twice (the pipeline retries on `Err`).
    fn execute(&mut self, request: ExecuteRequest) -> Result<ExecuteReply, CellError>;

    /// Number of live motion-planner workers (at least 1).
    fn workers(&self) -> usize;

    /// True when the task should stop as soon as possible (checked between
    /// steps); the default never cancels.
    fn cancelled(&self) -> bool {
        false
    }
}
