//! Mapping errors.

use rummage_msgs::sensor::FrameError;

/// Why a map cannot be built or updated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MappingError {
    /// The configured grid is unusable.
    #[error("mapping grid: {0}")]
    Grid(#[from] rummage_geom::GridError),
    /// The labelled frame's image is inconsistent.
    #[error("labelled frame: {0}")]
    Frame(#[from] FrameError),
    /// The label image does not have one label per pixel.
    #[error("labelled frame has {got} labels for {expected} pixels")]
    LabelCount {
        /// Labels present.
        got: usize,
        /// Pixels in the frame.
        expected: usize,
    },
    /// More objects at once than the map can track.
    #[error("the map tracks at most {max} objects at once, the belief has {got}")]
    TooManyObjects {
        /// Objects in the belief.
        got: usize,
        /// Limit.
        max: usize,
    },
    /// A configuration value is out of range.
    #[error("mapping config `{field}`: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}
