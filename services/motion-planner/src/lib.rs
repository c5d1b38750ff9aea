//! rummage motion planner: the pure library behind the motion-planner
//! service (no transport).
//!
//! - [`scene::PlanningScene`] (from [`rummage_scene`], shared with the
//!   robot driver's map pre-flight) builds the planner's world from
//!   messages only (model library, perceived objects, voxel map) plus the
//!   static boxes of [`config::PlannerConfig`]; see its module docs for
//!   the obstacle rules.
//! - [`grasps`] enumerates top-down and side parallel-jaw grasps.
//! - [`plan::Planner`] answers `PlanRequest`s: grasp checks with per-object
//!   blocking reports, picks, places, move-out-of-view, home and retrieve,
//!   using IK, RRT-Connect ([`rrt`]), shortcutting ([`shortcut`]),
//!   straight Cartesian segments ([`cartesian`]) and time
//!   parameterisation ([`timing`]); every trajectory is re-checked densely
//!   by the exact checker ([`verify`]) before it is returned.
//! - [`bench::bench_motion`] measures planning time and success rates;
//!   [`synthetic`] turns known object poses into perception and mapping
//!   messages for tests and benchmarks.

pub mod bench;
pub mod cartesian;
pub mod config;
pub mod grasps;
pub mod plan;
pub mod rrt;
pub mod shortcut;
pub mod timing;

pub use bench::{bench_motion, MotionFigures, MotionProblem, PhaseTimes};
pub use config::{PlannerConfig, RrtConfig, StaticBox};
pub use grasps::{enumerate_grasps, Grasp, GraspGeometry, GraspKind};
pub use plan::{default_collision_model, PlanStats, Planner};
/// The planning scene and the final check live in the shared crate the
/// driver's map pre-flight uses too.
pub use rummage_scene::{scene, synthetic, verify};
pub use rummage_scene::{
    verify_motion, Blocker, HeldSpec, PlannedMotion, PlanningScene, SceneError, SceneObject,
    SceneRules, SegmentMode,
};
