//! The planner state, its clock, and the observer it is reported to.

use crate::log::ActionKind;
use rummage_msgs::graph::DependencyGraph;
use rummage_msgs::task::{
    ActionOutcome, ActionRecord, Algorithm, MoveCounts, Phase, PlannerState, TargetPrior,
    TargetStatus, Timings,
};
use rummage_msgs::ObjectId;
use std::time::{Duration, Instant};

/// The observer: called with the state and an event message at every phase
/// change and every action-log change.
pub type Observer<'a> = &'a mut dyn FnMut(&PlannerState, &str);

/// Keeps the [`PlannerState`] and the task clock, and notifies the observer.
pub struct Tracker<'a> {
    state: PlannerState,
    observer: Observer<'a>,
    start: Instant,
    exec_wall: Duration,
    exec_reported: f64,
}

impl<'a> Tracker<'a> {
    /// A tracker for a new task.
    pub fn new(task_id: &str, algorithm: Algorithm, observer: Observer<'a>) -> Self {
        Tracker {
            state: PlannerState {
                task_id: Some(task_id.to_string()),
                phase: Phase::Idle,
                iteration: 0,
                algorithm,
                target: TargetStatus::Undiscovered,
                actions: vec![],
                graph: None,
                timings: Timings::default(),
                failure: None,
                prior: None,
                moves: MoveCounts::default(),
            },
            observer,
            start: Instant::now(),
            exec_wall: Duration::ZERO,
            exec_reported: 0.0,
        }
    }

    /// The current state.
    pub fn state(&self) -> &PlannerState {
        &self.state
    }

    /// Consumes the tracker, returning the final state.
    pub fn into_state(mut self) -> PlannerState {
        self.refresh();
        self.state
    }

    fn refresh(&mut self) {
        self.state.timings.wall_s = self.start.elapsed().as_secs_f64();
    }

    fn notify(&mut self, message: &str) {
        self.refresh();
        (self.observer)(&self.state, message);
    }

    /// Time charged against the time limit (s): wall-clock time outside
    /// execute calls plus the execution time the robot reported.
    pub fn charged_s(&self) -> f64 {
        (self.start.elapsed().saturating_sub(self.exec_wall)).as_secs_f64() + self.exec_reported
    }

    /// Sets the phase (notifying the observer when it changes).
    pub fn phase(&mut self, phase: Phase, message: &str) {
        if self.state.phase != phase {
            self.state.phase = phase;
            self.notify(message);
        }
    }

    /// Reports an event without a phase change.
    pub fn event(&mut self, message: &str) {
        self.notify(message);
    }

    /// Sets the task's target prior (shown in the state).
    pub fn set_prior(&mut self, prior: Option<TargetPrior>) {
        self.state.prior = prior;
    }

    /// Sets the iteration.
    pub fn set_iteration(&mut self, iteration: u64) {
        self.state.iteration = iteration;
    }

    /// Sets the target status (notifying the observer when it changes).
    pub fn set_target(&mut self, target: TargetStatus) {
        if self.state.target != target {
            let msg = match &target {
                TargetStatus::Undiscovered => "target lost".to_string(),
                TargetStatus::Discovered { object } => format!("target discovered as {object}"),
                TargetStatus::Retrieved => "target retrieved".to_string(),
            };
            self.state.target = target;
            self.notify(&msg);
        }
    }

    /// Sets the current graph.
    pub fn set_graph(&mut self, graph: DependencyGraph) {
        let msg = format!(
            "graph: {} nodes, {} edges, {} sinks",
            graph.nodes.len(),
            graph.edges.len(),
            graph.nodes.iter().filter(|n| n.sink).count()
        );
        self.state.graph = Some(graph);
        self.notify(&msg);
    }

    /// Adds planning time (s).
    pub fn add_planning(&mut self, seconds: f64) {
        self.state.timings.planning_s += seconds;
    }

    /// Accounts one execute call: its wall time and the reported execution time.
    pub fn add_execution(&mut self, wall: Duration, reported_s: f64) {
        self.exec_wall += wall;
        let r = if reported_s.is_finite() {
            reported_s.max(0.0)
        } else {
            0.0
        };
        self.exec_reported += r;
        self.state.timings.execution_s += r;
    }

    /// Appends an action record; returns its index.
    pub fn record(
        &mut self,
        kind: ActionKind,
        object: Option<ObjectId>,
        outcome: ActionOutcome,
        planning_s: f64,
        description: String,
    ) -> u32 {
        let index = self.state.actions.len() as u32;
        let msg = format!(
            "{} {}: {}",
            kind.as_str(),
            outcome_word(&outcome),
            description
        );
        self.state.actions.push(ActionRecord {
            index,
            iteration: self.state.iteration,
            kind: kind.as_str().to_string(),
            object,
            outcome,
            planning_s,
            execution_s: 0.0,
            description,
        });
        self.notify(&msg);
        index
    }

    /// Updates the outcome (and execution time) of record `index`.
    pub fn update(&mut self, index: u32, outcome: ActionOutcome, execution_s: f64) {
        let Some(r) = self.state.actions.get_mut(index as usize) else {
            return;
        };
        r.outcome = outcome;
        r.execution_s = execution_s;
        let msg = format!("{} {}: {}", r.kind, outcome_word(&r.outcome), r.description);
        self.state.moves = MoveCounts::of(&self.state.actions);
        self.notify(&msg);
    }

    /// Finishes the task.
    pub fn finish(&mut self, failure: Option<String>) {
        self.state.failure = failure.clone();
        let (phase, msg) = match failure {
            None => (Phase::Succeeded, "task succeeded".to_string()),
            Some(f) => (Phase::Failed, format!("task failed: {f}")),
        };
        self.state.phase = phase;
        self.notify(&msg);
    }
}

/// One word for an outcome, for event messages.
fn outcome_word(o: &ActionOutcome) -> String {
    match o {
        ActionOutcome::Planned => "planned".into(),
        ActionOutcome::Executed => "executed".into(),
        ActionOutcome::Refused { reason } => format!("refused ({reason})"),
        ActionOutcome::Failed { reason } => format!("failed ({reason})"),
    }
}
