//! Camera → perception: RGB-D frames.

use rummage_geom::{CameraIntrinsics, Pose};
use serde::{Deserialize, Serialize};

/// Segmentation label of a pixel that saw nothing (beyond the far plane).
pub const LABEL_NONE: u32 = 0;
/// Segmentation label of the static workspace (table, shelf walls).
pub const LABEL_WORKSPACE: u32 = 1;
/// Segmentation label of the robot's own links and gripper.
pub const LABEL_ROBOT: u32 = 2;
/// Labels from this value up are object instances: `LABEL_OBJECT_BASE + n`.
pub const LABEL_OBJECT_BASE: u32 = 16;

/// A depth image, row-major, `width × height` values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub enum Depth {
    /// `16UC1`: depth along the optical axis in millimetres; 0 = invalid.
    Millimetres(Vec<u16>),
    /// `32FC1`: depth along the optical axis in metres; non-finite or
    /// ≤ 0 = invalid.
    Metres(Vec<f32>),
}

impl Depth {
    /// Number of pixels.
    pub fn len(&self) -> usize {
        match self {
            Depth::Millimetres(v) => v.len(),
            Depth::Metres(v) => v.len(),
        }
    }

    /// True when the image has no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Depth of pixel `idx` in metres, `None` when invalid.
    #[inline]
    pub fn metres(&self, idx: usize) -> Option<f32> {
        match self {
            Depth::Millimetres(v) => v
                .get(idx)
                .copied()
                .filter(|&d| d != 0)
                .map(|d| d as f32 * 1e-3),
            Depth::Metres(v) => v.get(idx).copied().filter(|d| d.is_finite() && *d > 0.0),
        }
    }
}

/// One RGB-D frame from a calibrated camera.
///
/// Images are row-major with `intrinsics.width` columns; pixel `(u, v)` is
/// at index `u + width·v`. Depth is measured along the optical axis
/// (z of the optical frame: z forward, x right, y down).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct RgbdFrame {
    /// Camera name (the `<camera>` segment of its key).
    pub camera: String,
    /// Frame sequence number, increasing per camera.
    pub seq: u64,
    /// Capture time, nanoseconds since the Unix epoch (or since start, for the simulator).
    pub stamp_ns: u64,
    /// Pinhole intrinsics.
    pub intrinsics: CameraIntrinsics,
    /// Pose of the optical frame in the world (robot base) frame.
    pub camera_pose: Pose,
    /// Depth image.
    pub depth: Depth,
    /// Optional `rgb8` colour image (3 bytes per pixel).
    pub color: Option<Vec<u8>>,
    /// Optional instance segmentation, one label per pixel (see `LABEL_*`).
    pub segmentation: Option<Vec<u32>>,
}

/// Why a frame is inconsistent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// Intrinsics unusable.
    #[error("frame intrinsics are invalid: {0:?}")]
    BadIntrinsics(CameraIntrinsics),
    /// An image does not have `width × height` elements.
    #[error("{image} image has {got} values, expected {expected}")]
    SizeMismatch {
        /// Which image.
        image: &'static str,
        /// Values present.
        got: usize,
        /// Values expected.
        expected: usize,
    },
    /// The camera pose is not finite or not a rotation.
    #[error("frame camera pose is invalid")]
    BadPose,
}

impl RgbdFrame {
    /// Checks that image sizes agree with the intrinsics and the pose is valid.
    pub fn validate(&self) -> Result<(), FrameError> {
        if !self.intrinsics.is_valid() {
            return Err(FrameError::BadIntrinsics(self.intrinsics));
        }
        let n = self.intrinsics.pixel_count();
        let check = |image, got: usize, expected: usize| {
            if got == expected {
                Ok(())
            } else {
                Err(FrameError::SizeMismatch {
                    image,
                    got,
                    expected,
                })
            }
        };
        check("depth", self.depth.len(), n)?;
        if let Some(c) = &self.color {
            check("color", c.len(), 3 * n)?;
        }
        if let Some(s) = &self.segmentation {
            check("segmentation", s.len(), n)?;
        }
        if !self.camera_pose.is_valid() {
            return Err(FrameError::BadPose);
        }
        Ok(())
    }
}

/// A request for a fresh frame (answered by the camera's owner with the frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct CaptureRequest {
    /// Camera name.
    pub camera: String,
    /// Whether to include the instance segmentation (simulator only).
    pub with_segmentation: bool,
}
