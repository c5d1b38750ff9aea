//! Geometry shared by every rummage crate.
//!
//! Everything here is pure and unit-tested: no I/O, no transport.
//!
//! Conventions (used throughout the project):
//! - World frame: the robot base frame, metres, z up, x forward.
//! - Orientations are unit quaternions stored `[x, y, z, w]`.
//! - Objects are modelled in a local frame whose origin is the shape's
//!   centre and whose z axis is the shape's up axis (cylinders are z-up
//!   here even though parry's are y-up: [`Shape::to_parry`] handles that).
//! - Cameras use the optical convention: z forward, x right, y down.

pub mod camera;
pub mod footprint;
pub mod grid;
pub mod pose;
pub mod shape;

pub use camera::CameraIntrinsics;
pub use footprint::Mask2;
pub use grid::{GridError, GridSpec, VoxelCounts, VoxelIndex};
pub use pose::Pose;
pub use shape::{Shape, ShapeError};

/// Re-export of the nalgebra version the whole project uses.
pub use nalgebra;
/// Re-export of the parry version the whole project uses (f64 precision).
pub use parry3d_f64 as parry;
