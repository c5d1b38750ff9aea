//! Perception errors.

use rummage_msgs::sensor::FrameError;

/// Why a frame cannot be processed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    /// The frame is inconsistent.
    #[error("bad frame: {0}")]
    Frame(#[from] FrameError),
    /// The robot mask does not have one value per pixel.
    #[error("robot mask has {got} values for {expected} pixels")]
    RobotMask {
        /// Values present.
        got: usize,
        /// Pixels in the frame.
        expected: usize,
    },
    /// The model library is unusable.
    #[error("model library: model {model} has an invalid shape: {reason}")]
    Library {
        /// The model id.
        model: u32,
        /// Why.
        reason: String,
    },
    /// A ROS 2 message could not be decoded or converted.
    #[error("ros2: {0}")]
    Ros2(#[from] crate::ros2::Ros2Error),
}
