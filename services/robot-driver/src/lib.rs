//! The robot driver: the only service that moves the robot.
//!
//! - [`RobotBackend`] is the seam a user extends: execute a trajectory,
//!   gripper attach/detach, current joint state, optional camera. The
//!   [`sim::SimBackend`] owns the simulated world (ground truth) and its
//!   camera; a hardware backend implements the same trait.
//! - [`Driver`] wraps a backend with the checks every backend gets:
//!   trajectory validation ([`validate`]: joint names, limits, velocity
//!   limits, continuity with the current state, timing, no NaN, gripper
//!   events), the map pre-flight ([`map_check`]: the motion against the
//!   latest map and perceived objects by the planner's obstacle rules, for
//!   every backend) and the backend's own pre-flight check (the
//!   simulator's: no collision with the true world, hidden objects
//!   included). An unsafe
//!   trajectory is refused with a reason and nothing moves. Requests are
//!   idempotent by action id.

pub mod backend;
pub mod driver;
pub mod map_check;
pub mod sim;
pub mod validate;

pub use backend::{BackendError, JointLimits, RobotBackend};
pub use driver::Driver;
pub use map_check::{ClearedBy, MapCheck, MapClearance, MapRefusal};
pub use sim::SimBackend;
