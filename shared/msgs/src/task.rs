//! Clients ↔ task planner: retrieval tasks, progress and planner state.

use crate::graph::DependencyGraph;
use crate::ids::{ModelId, ObjectId};
use serde::{Deserialize, Serialize};

/// Retrieval algorithm, selectable by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    /// The RC pipeline with the occlusion-volume ranking heuristic.
    RcHeuristic,
    /// The RC pipeline with uniform ranks (DEP-ACT).
    RcUniform,
    /// The random baseline (RAND-ACT).
    Random,
}

impl Algorithm {
    /// Every algorithm, in the paper's order of presentation.
    pub const ALL: [Algorithm; 3] = [
        Algorithm::Random,
        Algorithm::RcUniform,
        Algorithm::RcHeuristic,
    ];

    /// The algorithm's name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::RcHeuristic => "rc-heuristic",
            Algorithm::RcUniform => "rc-uniform",
            Algorithm::Random => "random",
        }
    }
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Unknown algorithm name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown algorithm `{0}`: expected rc-heuristic, rc-uniform or random")]
pub struct UnknownAlgorithm(pub String);

impl std::str::FromStr for Algorithm {
    type Err = UnknownAlgorithm;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "rc-heuristic" => Ok(Algorithm::RcHeuristic),
            "rc-uniform" | "dep-act" => Ok(Algorithm::RcUniform),
            "random" | "rand-act" => Ok(Algorithm::Random),
            other => Err(UnknownAlgorithm(other.to_string())),
        }
    }
}

/// Which object to retrieve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum TargetSpec {
    /// By model id.
    Model(ModelId),
    /// By model name (e.g. `target`).
    Name(String),
}

/// Start retrieving a target (answered on `task/retrieve`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct TaskRequest {
    /// The target.
    pub target: TargetSpec,
    /// Algorithm; the planner's configured default when `None`.
    pub algorithm: Option<Algorithm>,
    /// Seed for the randomised choices; the configured default when `None`.
    pub seed: Option<u64>,
    /// Wall-clock limit in seconds; the configured default when `None`.
    pub time_limit_s: Option<f64>,
}

/// Reply to a [`TaskRequest`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum TaskReply {
    /// Started; follow `task/events` and `planner/state`.
    Accepted {
        /// The task's id.
        task_id: String,
    },
    /// Not started.
    Refused {
        /// Why (e.g. another task is running).
        reason: String,
    },
}

/// Where the planner is in Algorithm 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// No task.
    Idle,
    /// Waiting for a frame and the map built from it.
    Sensing,
    /// Building and ranking the dependency graph.
    Ranking,
    /// TryMoveOne: planning a pick and place of a ranked sink.
    TryMoveOne,
    /// MoveOrPlaceback: lifting a sink out of view and re-sensing.
    MoveOrPlaceback,
    /// Retrieving the target.
    Retrieving,
    /// Finished: target retrieved.
    Succeeded,
    /// Finished: failure detected, time-out, or error.
    Failed,
}

/// How an action ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum ActionOutcome {
    /// Planned but not (yet) executed.
    Planned,
    /// Executed.
    Executed,
    /// Refused by the robot driver.
    Refused {
        /// Why.
        reason: String,
    },
    /// Planning or execution failed.
    Failed {
        /// Why.
        reason: String,
    },
}

/// One entry of the action log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct ActionRecord {
    /// Position in the log.
    pub index: u32,
    /// Planning iteration.
    pub iteration: u64,
    /// `pick`, `place`, `move_out_of_view`, `place_back`, `retrieve`, `home`.
    pub kind: String,
    /// The object acted on.
    pub object: Option<ObjectId>,
    /// Outcome.
    pub outcome: ActionOutcome,
    /// Planning time (s).
    pub planning_s: f64,
    /// Execution time (s).
    pub execution_s: f64,
    /// Human-readable description.
    pub description: String,
}

/// What the planner knows about the target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum TargetStatus {
    /// Not yet seen.
    Undiscovered,
    /// Seen, as this object.
    Discovered {
        /// Perception's id of the target.
        object: ObjectId,
    },
    /// Carried out of the workspace.
    Retrieved,
}

/// Accumulated times (seconds).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct Timings {
    /// Time spent planning (motion and task).
    pub planning_s: f64,
    /// Time spent executing (simulated or real).
    pub execution_s: f64,
    /// Wall-clock time since the task started.
    pub wall_s: f64,
}

/// The planner's state (answered on `planner/state`, as JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct PlannerState {
    /// Current or last task.
    pub task_id: Option<String>,
    /// Phase.
    pub phase: Phase,
    /// Iteration of Algorithm 1's outer loop.
    pub iteration: u64,
    /// Algorithm in use.
    pub algorithm: Algorithm,
    /// Target status.
    pub target: TargetStatus,
    /// Action log.
    pub actions: Vec<ActionRecord>,
    /// The current dependency graph.
    pub graph: Option<DependencyGraph>,
    /// Timings.
    pub timings: Timings,
    /// Failure reason when the phase is `failed`.
    pub failure: Option<String>,
}

/// A progress event (published on `task/events`, as JSON).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct TaskEvent {
    /// The task.
    pub task_id: String,
    /// Event number within the task.
    pub seq: u64,
    /// Phase after the event.
    pub phase: Phase,
    /// Iteration.
    pub iteration: u64,
    /// Human-readable message.
    pub message: String,
}
