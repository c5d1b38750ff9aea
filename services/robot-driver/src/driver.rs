//! The driver core: validation, pre-flight, idempotent execution, counters.

use crate::backend::{BackendError, RobotBackend};
use crate::validate::validate;
use rummage_msgs::robot::{DriverStats, ExecuteOutcome, ExecuteReply, ExecuteRequest};
use std::collections::HashMap;

/// Wraps a backend with the checks and bookkeeping every backend gets.
pub struct Driver<B: RobotBackend> {
    backend: B,
    done: HashMap<String, ExecuteReply>,
    stats: DriverStats,
}

impl<B: RobotBackend> Driver<B> {
    /// A driver over `backend`.
    pub fn new(backend: B) -> Self {
        Driver {
            backend,
            done: HashMap::new(),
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

    /// Counters so far.
    pub fn stats(&self) -> DriverStats {
        let mut s = self.stats.clone();
        s.target_retrieved = self.backend.target_retrieved();
        s
    }

    /// Executes a request. A request whose action id was seen before gets
    /// the first reply again and nothing moves.
    pub fn execute(&mut self, req: &ExecuteRequest) -> ExecuteReply {
        if let Some(prev) = self.done.get(&req.action_id) {
            tracing::info!(action = %req.action_id, "repeated action id: returning the first result");
            return prev.clone();
        }
        let current = self.backend.joint_state();
        let outcome = match validate(&req.trajectory, &self.backend.limits(), &current) {
            Err(reason) => Err(BackendError::Refused(reason)),
            Ok(()) => self.backend.preflight(&req.trajectory),
        };
        let (outcome, execution_s) = match outcome {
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
            Ok(()) => match self.backend.execute(&req.trajectory) {
                Ok(dt) => {
                    self.stats.executed += 1;
                    self.stats.execution_s += dt;
                    tracing::info!(action = %req.action_id, what = %req.description, seconds = dt, "executed");
                    (ExecuteOutcome::Executed, dt)
                }
                Err(e) => {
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
        reply
    }
}
