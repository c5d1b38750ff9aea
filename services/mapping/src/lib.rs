//! rummage mapping: the occlusion voxel map of the seed paper.
//!
//! The map is a voxel grid over the workspace (1 cm by default). Every
//! [`rummage_msgs::objects::LabelledFrame`] from perception updates it:
//!
//! 1. [`projection`]: the 9 sample points of every voxel (8 corners and the
//!    centre) are projected into the depth image once per camera pose and
//!    grid (the camera is fixed, so this is cached).
//! 2. [`observe`]: every sample is classified against the measured depth of
//!    the pixel it projects to; a voxel is *occluded* when any sample lies
//!    at or behind the measured surface of an object pixel (labelled with
//!    that object), *seen free* when all nine lie in front, and gives no
//!    information otherwise.
//! 3. [`occlusion_map`]: observations are intersected with the previous
//!    estimate (seen-free stays free, occluded shrinks when seen), objects'
//!    voxels are filled from their models and poses ([`occupancy`]), and the
//!    voxels of objects that moved are forgotten conservatively.
//! 4. [`volumes`]: per-object occlusion volumes O_i and Õ_i, per-stack
//!    direct occlusion (the task planner's "hidden by" weights).
//! 5. [`topdown`]: blocked-column masks for placement sampling.
//!
//! Safety property (tested on generated scenes): a voxel is only ever
//! reported [`VoxelState::Free`](rummage_msgs::map::VoxelState::Free) when
//! all its sample points were seen in front of a measured surface since the
//! last time an object was placed there.

pub mod bench;
pub mod config;
pub mod error;
pub mod observe;
pub mod occlusion_map;
pub mod occupancy;
pub mod projection;
pub mod topdown;
pub mod volumes;

pub use config::MappingConfig;
pub use error::MappingError;
pub use occlusion_map::{OcclusionMap, UpdateStats};
