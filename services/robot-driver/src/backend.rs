//! The backend trait: what a robot (simulated or real) must provide.
//!
//! To add hardware, implement [`RobotBackend`] in a new module or crate and
//! hand it to [`crate::Driver::new`]; nothing else changes. The driver
//! validates every trajectory ([`crate::validate`]) before calling
//! [`RobotBackend::preflight`] and then [`RobotBackend::execute`].

use rummage_msgs::robot::{JointState, JointTrajectory};
use rummage_msgs::sensor::RgbdFrame;

/// Joint limits of the active joints, in the backend's joint order.
#[derive(Clone, Debug, PartialEq)]
pub struct JointLimits {
    /// Joint names.
    pub names: Vec<String>,
    /// Lower position limits.
    pub lower: Vec<f64>,
    /// Upper position limits.
    pub upper: Vec<f64>,
    /// Velocity limits (absolute).
    pub velocity: Vec<f64>,
    /// Acceleration limits (absolute).
    pub acceleration: Vec<f64>,
    /// Jerk limits (absolute).
    pub jerk: Vec<f64>,
}

impl JointLimits {
    /// The limits of `model`'s active joints: positions and velocities
    /// from its description, acceleration and jerk from its dynamic limits.
    pub fn of(model: &rummage_robot::RobotModel) -> Self {
        JointLimits {
            names: model
                .active_joint_names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            lower: model.lower_limits().to_vec(),
            upper: model.upper_limits().to_vec(),
            velocity: model.velocity_limits().to_vec(),
            acceleration: model.dynamic_limits().acceleration.clone(),
            jerk: model.dynamic_limits().jerk.clone(),
        }
    }
}

/// Why a backend refused or failed a trajectory.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BackendError {
    /// Refused before moving: the trajectory would collide with what the
    /// backend knows (for the simulator: the true world).
    #[error("would collide: {0}")]
    Collision(String),
    /// Refused before moving for another reason.
    #[error("refused: {0}")]
    Refused(String),
    /// Started but could not finish.
    #[error("failed: {0}")]
    Failed(String),
}

/// A robot that can execute joint trajectories.
pub trait RobotBackend: Send {
    /// Limits of the active joints.
    fn limits(&self) -> JointLimits;

    /// Current joint state.
    fn joint_state(&self) -> JointState;

    /// Checks a (validated) trajectory before anything moves. Default: accept.
    fn preflight(&self, _trajectory: &JointTrajectory) -> Result<(), BackendError> {
        Ok(())
    }

    /// Executes the trajectory, applying gripper events at their waypoints;
    /// returns the execution time in seconds (simulated or measured).
    fn execute(&mut self, trajectory: &JointTrajectory) -> Result<f64, BackendError>;

    /// A fresh camera frame, if this backend owns a camera.
    fn capture(&mut self, _with_segmentation: bool) -> Option<RgbdFrame> {
        None
    }

    /// Whether the target has been carried out of the workspace (simulator only).
    fn target_retrieved(&self) -> bool {
        false
    }
}
