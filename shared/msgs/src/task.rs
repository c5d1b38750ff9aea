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
    /// Where the target is likely to be; `None` = no prior (the paper's
    /// occlusion-volume weights exactly).
    #[serde(default)]
    pub prior: Option<TargetPrior>,
}

/// One weighted region of a [`TargetPrior`], in table (world) coordinates.
///
/// A region's weight is spread uniformly over the unseen voxels it covers
/// (for a box or disc: the occluded or unknown voxels in its columns; for
/// `behind`: the voxels the object occludes), so two regions of equal
/// weight carry equal mass however large they are.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PriorRegion {
    /// An axis-aligned box of the table top, `min` and `max` corners (m).
    Box {
        /// Lower corner (x, y).
        min: [f64; 2],
        /// Upper corner (x, y).
        max: [f64; 2],
        /// Mass of the region (≥ 0).
        weight: f64,
    },
    /// A disc of the table top.
    Disc {
        /// Centre (x, y, m).
        centre: [f64; 2],
        /// Radius (m, > 0).
        radius: f64,
        /// Mass of the region (≥ 0).
        weight: f64,
    },
    /// The space an object hides from the camera.
    Behind {
        /// Perception's id of the object.
        object: ObjectId,
        /// Mass of the region (≥ 0).
        weight: f64,
    },
}

/// Why a [`TargetPrior`] is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PriorError {
    /// No region at all.
    #[error("the target prior has no region")]
    Empty,
    /// A weight is negative, not finite, or every weight is zero.
    #[error("target prior region {index}: weight {weight} is not a finite number ≥ 0")]
    BadWeight {
        /// Region index.
        index: usize,
        /// The weight given.
        weight: f64,
    },
    /// Every region weighs zero.
    #[error("the target prior's weights sum to zero")]
    ZeroMass,
    /// A box with `min` not below `max`, a disc radius ≤ 0, or a
    /// coordinate that is not finite.
    #[error("target prior region {index}: {reason}")]
    BadShape {
        /// Region index.
        index: usize,
        /// What is wrong.
        reason: String,
    },
}

impl PriorRegion {
    /// The region's mass.
    pub fn weight(&self) -> f64 {
        match self {
            PriorRegion::Box { weight, .. }
            | PriorRegion::Disc { weight, .. }
            | PriorRegion::Behind { weight, .. } => *weight,
        }
    }

    /// True when the table point `(x, y)` is inside a box or disc region
    /// (never for `behind`, which is a set of voxels, not of columns).
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        match self {
            PriorRegion::Box { min, max, .. } => {
                x >= min[0] && x <= max[0] && y >= min[1] && y <= max[1]
            }
            PriorRegion::Disc { centre, radius, .. } => {
                (x - centre[0]).hypot(y - centre[1]) <= *radius
            }
            PriorRegion::Behind { .. } => false,
        }
    }
}

/// A prior over where the target is: weighted regions of the table (the
/// hook for language or semantic hints). The task planner weights each
/// stack's "hidden by" edge by the prior's mass in the space the stack
/// hides instead of by the raw volume.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(deny_unknown_fields)]
pub struct TargetPrior {
    /// The regions; their weights need not sum to 1.
    pub regions: Vec<PriorRegion>,
}

impl TargetPrior {
    /// A disc of `radius` around `(x, y)` with all the mass.
    pub fn near(x: f64, y: f64, radius: f64) -> Self {
        TargetPrior {
            regions: vec![PriorRegion::Disc {
                centre: [x, y],
                radius,
                weight: 1.0,
            }],
        }
    }

    /// Checks every region: finite coordinates, `min < max`, radius > 0,
    /// weights finite and ≥ 0, not all zero.
    pub fn validate(&self) -> Result<(), PriorError> {
        if self.regions.is_empty() {
            return Err(PriorError::Empty);
        }
        let bad = |index: usize, reason: &str| PriorError::BadShape {
            index,
            reason: reason.to_string(),
        };
        for (index, r) in self.regions.iter().enumerate() {
            let w = r.weight();
            if !w.is_finite() || w < 0.0 {
                return Err(PriorError::BadWeight { index, weight: w });
            }
            match r {
                PriorRegion::Box { min, max, .. } => {
                    if !min.iter().chain(max).all(|v| v.is_finite()) {
                        return Err(bad(index, "a corner is not finite"));
                    }
                    if min[0] >= max[0] || min[1] >= max[1] {
                        return Err(bad(
                            index,
                            "the box's min corner is not below its max corner",
                        ));
                    }
                }
                PriorRegion::Disc { centre, radius, .. } => {
                    if !centre.iter().all(|v| v.is_finite()) {
                        return Err(bad(index, "the centre is not finite"));
                    }
                    if !(radius.is_finite() && *radius > 0.0) {
                        return Err(bad(index, "the radius is not a finite number > 0"));
                    }
                }
                PriorRegion::Behind { .. } => {}
            }
        }
        if self.regions.iter().map(PriorRegion::weight).sum::<f64>() <= 0.0 {
            return Err(PriorError::ZeroMass);
        }
        Ok(())
    }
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

/// A `task/cancel` query's payload (JSON; an empty payload cancels
/// whatever task is running).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CancelRequest {
    /// Cancel only this task (refused when another one runs).
    #[serde(default)]
    pub task_id: Option<String>,
}

/// Reply to a [`CancelRequest`] (JSON). The task stops after its current
/// action, puts down an object it holds, and ends with the failure
/// `"cancelled"` on `task/events`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CancelReply {
    /// The running task will stop.
    Cancelling {
        /// The task's id.
        task_id: String,
    },
    /// Nothing to cancel.
    Refused {
        /// Why (no task running, another task's id).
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
    /// The task's target prior, if it has one.
    #[serde(default)]
    pub prior: Option<TargetPrior>,
    /// Relocations so far (see [`MoveCounts`]).
    #[serde(default)]
    pub moves: MoveCounts,
}

/// How much the robot moved objects that are not the target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct MoveCounts {
    /// Executed relocations: picks that ended in a place or a put-back
    /// (the retrieve not counted).
    pub moves: u64,
    /// Distinct objects relocated.
    pub objects_moved: u64,
    /// The most relocations of any one object.
    pub max_moves_one_object: u64,
}

impl MoveCounts {
    /// Counts the executed `place` and `place_back` actions of a log.
    pub fn of(actions: &[ActionRecord]) -> Self {
        let mut per: std::collections::BTreeMap<ObjectId, u64> = Default::default();
        let mut moves = 0;
        for a in actions {
            if a.outcome == ActionOutcome::Executed && (a.kind == "place" || a.kind == "place_back")
            {
                moves += 1;
                if let Some(o) = a.object {
                    *per.entry(o).or_default() += 1;
                }
            }
        }
        MoveCounts {
            moves,
            objects_moved: per.len() as u64,
            max_moves_one_object: per.values().copied().max().unwrap_or(0),
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(kind: &str, object: u32, outcome: ActionOutcome) -> ActionRecord {
        ActionRecord {
            index: 0,
            iteration: 1,
            kind: kind.into(),
            object: Some(ObjectId(object)),
            outcome,
            planning_s: 0.0,
            execution_s: 0.0,
            description: String::new(),
        }
    }

    #[test]
    fn move_counts_count_executed_places_and_put_backs_only() {
        let done = ActionOutcome::Executed;
        let failed = ActionOutcome::Failed { reason: "x".into() };
        let log = vec![
            rec("pick", 1, done.clone()),
            rec("place", 1, done.clone()),
            rec("pick", 2, done.clone()),
            rec("move_out_of_view", 2, done.clone()),
            rec("place_back", 2, done.clone()),
            rec("pick", 1, done.clone()),
            rec("place", 1, done.clone()),
            rec("place", 3, failed),
            rec("place", 4, ActionOutcome::Planned),
            rec("retrieve", 5, done),
        ];
        assert_eq!(
            MoveCounts::of(&log),
            MoveCounts {
                moves: 3,
                objects_moved: 2,
                max_moves_one_object: 2
            }
        );
        assert_eq!(MoveCounts::of(&[]), MoveCounts::default());
    }

    #[test]
    fn priors_are_validated_and_read_from_json() {
        let p: TargetPrior = serde_json::from_str(
            r#"{"regions": [{"disc": {"centre": [0.9, 0.1], "radius": 0.05, "weight": 1}},
                            {"box": {"min": [0.7, -0.3], "max": [0.8, 0.0], "weight": 0.5}},
                            {"behind": {"object": 3, "weight": 2}}]}"#,
        )
        .unwrap();
        assert_eq!(p.validate(), Ok(()));
        assert!(p.regions[0].contains_xy(0.92, 0.12));
        assert!(!p.regions[0].contains_xy(0.96, 0.1));
        assert!(p.regions[1].contains_xy(0.75, -0.1));
        assert!(!p.regions[2].contains_xy(0.75, -0.1));
        assert_eq!(
            TargetPrior { regions: vec![] }.validate(),
            Err(PriorError::Empty)
        );
        let neg = TargetPrior {
            regions: vec![PriorRegion::Disc {
                centre: [0.0, 0.0],
                radius: 0.1,
                weight: -1.0,
            }],
        };
        assert!(matches!(
            neg.validate(),
            Err(PriorError::BadWeight { index: 0, .. })
        ));
        let flat = TargetPrior {
            regions: vec![PriorRegion::Box {
                min: [0.5, 0.0],
                max: [0.4, 0.1],
                weight: 1.0,
            }],
        };
        assert!(matches!(
            flat.validate(),
            Err(PriorError::BadShape { index: 0, .. })
        ));
        let zero = TargetPrior {
            regions: vec![PriorRegion::Behind {
                object: ObjectId(1),
                weight: 0.0,
            }],
        };
        assert_eq!(zero.validate(), Err(PriorError::ZeroMass));
        assert!(serde_json::from_str::<TargetPrior>(r#"{"regions": [{"cone": {}}]}"#).is_err());
    }
}
