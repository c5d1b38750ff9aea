//! The driver core: validation, the map pre-flight, the backend's
//! pre-flight, idempotent execution, counters.

use crate::backend::{BackendError, RobotBackend};
use crate::map_check::{ClearedBy, MapCheck, MapClearance};
use crate::validate::validate;
use rummage_msgs::robot::{DriverStats, ExecuteOutcome, ExecuteReply, ExecuteRequest};
use std::collections::{HashMap, VecDeque};

/// Longest action id (bytes) a request may carry.
pub const MAX_ACTION_ID: usize = 256;
/// Replies remembered for repeated action ids (the most recent ones): a
/// task's retries come within a few actions, and the table stays bounded
/// whatever arrives.
pub const REMEMBERED_ACTIONS: usize = 4096;

/// Wraps a backend with the checks and bookkeeping every backend gets.
pub struct Driver<B: RobotBackend> {
    backend: B,
    map: MapCheck,
    done: HashMap<String, ExecuteReply>,
    /// `done`'s ids, oldest first.
    order: VecDeque<String>,
    stats: DriverStats,
}

impl<B: RobotBackend> Driver<B> {
    /// A driver over `backend` whose trajectories must pass `map`, the map
    /// pre-flight ([`crate::map_check`]), before the backend sees them.
    pub fn new(backend: B, map: MapCheck) -> Self {
        Driver {
            backend,
            map,
            done: HashMap::new(),
            order: VecDeque::new(),
            stats: DriverStats::default(),
        }
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The backend, mutably (captures).
    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// The map pre-flight, to feed it maps and perceived objects.
    pub fn map_check_mut(&mut self) -> &mut MapCheck {
        &mut self.map
    }

    /// The map pre-flight.
    pub fn map_check(&self) -> &MapCheck {
        &self.map
    }

    /// Action ids whose replies are remembered (at most
    /// [`REMEMBERED_ACTIONS`]).
    pub fn remembered_actions(&self) -> usize {
        self.done.len()
    }

    /// Counters so far.
    pub fn stats(&self) -> DriverStats {
        let mut s = self.stats.clone();
        s.target_retrieved = self.backend.target_retrieved();
        s
    }

    /// Validation, then the map pre-flight, then the backend's own.
    fn preflight(&mut self, req: &ExecuteRequest) -> Result<MapClearance, BackendError> {
        let current = self.backend.joint_state();
        validate(&req.trajectory, &self.backend.limits(), &current)
            .map_err(BackendError::Refused)?;
        let clearance = self
            .map
            .check(&req.trajectory, req.map_version)
            .map_err(|e| {
                self.stats.map_refusals += 1;
                BackendError::Refused(e.to_string())
            })?;
        self.backend.preflight(&req.trajectory)?;
        Ok(clearance)
    }

    /// Executes a request. A request whose action id was seen before gets
    /// the first reply again and nothing moves.
    pub fn execute(&mut self, req: &ExecuteRequest) -> ExecuteReply {
        if let Some(prev) = self.done.get(&req.action_id) {
            tracing::info!(action = %req.action_id, "repeated action id: returning the first result");
            return prev.clone();
        }
        if req.action_id.len() > MAX_ACTION_ID {
            self.stats.refusals += 1;
            tracing::warn!(
                bytes = req.action_id.len(),
                "action id too long; nothing moved"
            );
            return ExecuteReply {
                action_id: req.action_id.chars().take(64).collect(),
                outcome: ExecuteOutcome::Refused {
                    reason: format!(
                        "action id of {} bytes: at most {MAX_ACTION_ID}",
                        req.action_id.len()
                    ),
                },
                execution_s: 0.0,
                joint_state: self.backend.joint_state(),
                frame_seq: None,
            };
        }
        let (outcome, execution_s) = match self.preflight(req) {
            Err(e) => {
                self.stats.refusals += 1;
                if matches!(e, BackendError::Collision(_)) {
                    self.stats.collisions += 1;
                }
                tracing::warn!(action = %req.action_id, what = %req.description, reason = %e, "trajectory refused; nothing moved");
                (
                    ExecuteOutcome::Refused {
                        reason: e.to_string(),
                    },
                    0.0,
                )
            }
            Ok(clearance) => match self.backend.execute(&req.trajectory) {
                Ok(dt) => {
                    self.map.executed(&clearance, &req.trajectory);
                    self.stats.executed += 1;
                    if clearance.own_shadow_segments > 0 {
                        self.stats.own_shadow_trajectories += 1;
                    }
                    self.stats.execution_s += dt;
                    let retraced = clearance.cleared_by == ClearedBy::Retrace;
                    tracing::info!(action = %req.action_id, what = %req.description, seconds = dt, retraced, own_shadow_segments = clearance.own_shadow_segments, "executed");
                    (ExecuteOutcome::Executed, dt)
                }
                Err(e) => {
                    // Whatever the gripper holds now, the backend says.
                    let holding = self.backend.joint_state().held.is_some();
                    self.map.disturbed(holding);
                    tracing::warn!(action = %req.action_id, reason = %e, "execution failed");
                    (
                        ExecuteOutcome::Failed {
                            reason: e.to_string(),
                        },
                        0.0,
                    )
                }
            },
        };
        let reply = ExecuteReply {
            action_id: req.action_id.clone(),
            outcome,
            execution_s,
            joint_state: self.backend.joint_state(),
            frame_seq: None,
        };
        self.done.insert(req.action_id.clone(), reply.clone());
        self.order.push_back(req.action_id.clone());
        while self.order.len() > REMEMBERED_ACTIONS {
            if let Some(old) = self.order.pop_front() {
                self.done.remove(&old);
            }
        }
        reply
    }
}
