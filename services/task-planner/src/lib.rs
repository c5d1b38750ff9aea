//! rummage task planner: the pure library of the task-planner service.
//!
//! It retrieves a target hidden among stacked, occluding objects with pick
//! and in-workspace place actions only, implementing the seed paper's
//! resolution-complete pipeline (Algorithm 1) and the RAND-ACT baseline.
//! It talks to the world only through [`Cell`] — wire messages in, wire
//! messages out — so the same code runs over Zenoh (the service shell) and
//! in process (tests over the simulator and the service libraries).
//!
//! | module | what |
//! |---|---|
//! | [`cell`] | the [`Cell`] trait and the [`Observation`] it senses |
//! | [`config`] | [`PlannerConfig`] and resolution levels |
//! | [`graph`] | the dependency graph: below / grasp-blocked-by / hidden-by edges, sinks |
//! | [`rank`] | sink ranks (sums of path products) and biased sampling |
//! | [`placement`] | placement sampling with the shadow cost |
//! | [`prior`] | a target-location prior turned into "hidden by" weights |
//! | [`pipeline`] | Algorithm 1: TryMoveOne, MoveOrPlaceback, failure detection |
//! | [`progress`] | stall detection (the graph unchanged while every sink was moved) |
//! | [`random`] | RAND-ACT |
//! | [`runner`] | shared machinery and the [`run`] entry point |
//! | [`state`] | the planner state and its observer |
//! | [`way_back`] | an executed pick and lift replayed in reverse (putting back an object lifted out of view) |
//! | [`log`] | action kinds and ids |
//! | [`seeds`] | deterministic seed derivation |
//! | [`gridworld`] | a discrete grid world with full knowledge (a [`Cell`] for the completeness oracle) |
//! | [`gridgen`] | seeded grid-world instances, some unsolvable by construction |
//! | [`oracle`] | exhaustive BFS deciding solvability and the minimum action count |
//!
//! Determinism: every randomised choice derives its seed from (task seed,
//! iteration, object, attempt, purpose), and parallel plan replies are
//! consumed in ranked order, so the action sequence does not depend on the
//! number of motion-planner workers or on reply timing.

pub mod cell;
pub mod config;
pub mod graph;
pub mod gridgen;
pub mod gridworld;
pub mod log;
pub mod oracle;
pub mod pipeline;
pub mod place_blockers;
pub mod placement;
pub mod prior;
pub mod progress;
pub mod random;
pub mod rank;
pub mod runner;
pub mod seeds;
pub mod state;
pub mod way_back;

#[cfg(test)]
mod mock;
#[cfg(test)]
mod tests;

pub use cell::{CameraModel, Cell, CellError, Observation};
pub use config::{Level, PlaceRegion, PlaceRegionError, PlannerConfig, Refinement};
pub use graph::{BuiltGraph, VIRTUAL_TARGET};
pub use rank::RankMode;
pub use runner::{run, TaskOutcome};
