//! What the arm may enter, in one place for the motion planner and the
//! robot driver's map pre-flight (the rules: "What the arm may enter" in
//! `docs/architecture.md`).
//!
//! - [`PlanningScene`] builds the world from messages only (model library,
//!   perceived objects, voxel map) and the static boxes of [`SceneRules`];
//!   its module docs state the obstacle rules.
//! - [`verify_motion`] checks a motion continuously and exactly against a
//!   scene, segment by segment, with the exemptions of each segment's mode.
//! - [`clear_robot_space`] takes the robot's own space at a motion's start
//!   out of the blocked voxels.
//! - [`synthetic`] turns known object poses into perception and mapping
//!   messages, for tests and benchmarks.

pub mod cell_boxes;
pub mod robot_space;
pub mod rules;
pub mod scene;
pub mod synthetic;
pub mod verify;

pub use robot_space::clear_robot_space;
pub use rules::{SceneRules, StaticBox};
pub use scene::{Blocker, PickEnvironment, PlanningScene, SceneError, SceneObject};
pub use verify::{verify_motion, HeldSpec, PlannedMotion, SegmentMode, VerifyStats};
