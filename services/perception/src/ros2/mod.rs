//! ROS 2 input: `sensor_msgs/msg/Image` and `sensor_msgs/msg/CameraInfo`
//! in CDR (XCDR1, as on the wire and in rosbag2), and their conversion into
//! [`rummage_msgs::sensor::RgbdFrame`]s.
//!
//! - [`cdr`]: bounds-checked reader and a writer (for tests and bridges).
//! - [`msgs`]: the message types with their CDR layouts.
//! - [`convert`]: depth (`16UC1` mm / `32FC1` m) + optional colour (`rgb8`
//!   / `bgr8`) + camera info + a configured camera pose → frame.

pub mod cdr;
pub mod convert;
pub mod msgs;

pub use convert::{to_rgbd_frame, Ros2CameraConfig};
pub use msgs::{CameraInfo, Header, Image, RegionOfInterest, Time};

/// Why ROS 2 bytes could not be decoded or converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Ros2Error {
    /// Fewer than 4 bytes, or an encapsulation other than plain CDR.
    #[error("bad CDR encapsulation header {0:02x?} (expected 00 00 or 00 01)")]
    BadEncapsulation(Vec<u8>),
    /// The message ends before a field.
    #[error("CDR message truncated reading {field} at byte {at}: need {need}, {left} left")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Offset (after the header).
        at: usize,
        /// Bytes needed.
        need: u64,
        /// Bytes left.
        left: usize,
    },
    /// A string lacks its terminating NUL or is not UTF-8.
    #[error("CDR string {field} is malformed: {reason}")]
    BadString {
        /// The field.
        field: &'static str,
        /// Why.
        reason: &'static str,
    },
    /// Bytes remain after the message.
    #[error("{0} trailing bytes after the CDR message")]
    Trailing(usize),
    /// The image encoding is not supported here.
    #[error("unsupported {role} image encoding `{encoding}`")]
    Encoding {
        /// Depth or colour.
        role: &'static str,
        /// The encoding.
        encoding: String,
    },
    /// The image's sizes are inconsistent.
    #[error("{role} image {width}×{height}, step {step}, {len} data bytes: {reason}")]
    Layout {
        /// Depth or colour.
        role: &'static str,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Row stride.
        step: u32,
        /// Data length.
        len: usize,
        /// Why.
        reason: &'static str,
    },
    /// Camera info and images disagree, or its intrinsics are unusable.
    #[error("camera info: {0}")]
    CameraInfo(String),
}
