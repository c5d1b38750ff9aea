//! Which of a cell's services are up: each service declares a liveliness
//! token (`alive/<service>`) once it is ready to take its inputs, and
//! [`Presence`] follows the tokens, so a client can wait for the services
//! it depends on instead of sending into the void (a camera frame published
//! before perception subscribed is lost).

use crate::{Bus, BusError};
use std::collections::BTreeSet;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;
use zenoh::liveliness::LivelinessToken;
use zenoh::sample::SampleKind;

/// Service names as they appear in `alive/<service>` keys.
pub mod names {
    /// The perception service.
    pub const PERCEPTION: &str = "perception";
    /// The mapping service.
    pub const MAPPING: &str = "mapping";
    /// The robot driver.
    pub const ROBOT_DRIVER: &str = "robot-driver";
    /// The task planner.
    pub const TASK_PLANNER: &str = "task-planner";
}

impl Bus {
    /// Declares `service` alive in this cell until the returned token is
    /// dropped (or the session closes). Call it once the service has
    /// declared its subscribers and queryables: a client that sees the
    /// token can rely on them.
    pub async fn announce(&self, service: &str) -> Result<LivelinessToken, BusError> {
        let key = self.keys().service_alive(service)?;
        Ok(self.session().liveliness().declare_token(key).await?)
    }
}

/// The cell's live services, followed by their liveliness tokens.
#[derive(Clone)]
pub struct Presence {
    alive: Arc<Mutex<BTreeSet<String>>>,
    /// Services a [`Presence::wait_once_for`] waited for in vain, and that
    /// have not come up since.
    given_up: Arc<Mutex<BTreeSet<String>>>,
    changed: watch::Sender<u64>,
}

impl Presence {
    /// Starts following the cell's service tokens (those already declared
    /// included).
    pub async fn watch(bus: &Bus) -> Result<Presence, BusError> {
        let p = Presence {
            alive: Arc::default(),
            given_up: Arc::default(),
            changed: watch::channel(0).0,
        };
        let sub = bus
            .session()
            .liveliness()
            .declare_subscriber(bus.keys().service_alive_any())
            .history(true)
            .await?;
        let (q, keys) = (p.clone(), bus.keys().clone());
        tokio::spawn(async move {
            while let Ok(sample) = sub.recv_async().await {
                let key = sample.key_expr().as_str();
                let Some(name) = keys.service_of_alive_key(key) else {
                    continue;
                };
                let mut a = q.alive.lock().unwrap_or_else(|e| e.into_inner());
                match sample.kind() {
                    SampleKind::Put => {
                        tracing::debug!(service = name, "service up");
                        a.insert(name.to_string());
                        q.given_up
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .remove(name);
                    }
                    SampleKind::Delete => {
                        tracing::debug!(service = name, "service gone");
                        a.remove(name);
                    }
                }
                drop(a);
                q.changed.send_modify(|n| *n += 1);
            }
        });
        Ok(p)
    }

    /// A receiver that wakes whenever a service comes or goes.
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// The services up now, by name.
    pub fn alive(&self) -> BTreeSet<String> {
        self.alive.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// Those of `services` that are not up now.
    pub fn missing(&self, services: &[&str]) -> Vec<String> {
        missing_in(
            &self.alive.lock().unwrap_or_else(|e| e.into_inner()),
            services,
        )
    }

    /// Waits until every one of `services` is up or `deadline` has passed;
    /// returns those still missing (empty: all up).
    pub async fn wait_for(&self, services: &[&str], deadline: Duration) -> Vec<String> {
        let mut rx = self.changed.subscribe();
        let wait = async {
            loop {
                rx.borrow_and_update();
                if self.missing(services).is_empty() {
                    return;
                }
                if rx.changed().await.is_err() {
                    return;
                }
            }
        };
        let _ = tokio::time::timeout(deadline, wait).await;
        self.missing(services)
    }

    /// Like [`Presence::wait_for`], but waits only once for a service that
    /// does not come up: when a wait ends with some of `services` missing,
    /// later calls return at once while only those are missing, until they
    /// have come up (a service that goes again is then waited for again).
    /// A client calls it before each input it sends, and a service that
    /// never announces itself (a bridge of the user's own) costs one wait.
    pub async fn wait_once_for(&self, services: &[&str], deadline: Duration) -> Vec<String> {
        let missing = self.missing(services);
        let waited = {
            let g = self.given_up.lock().unwrap_or_else(|e| e.into_inner());
            missing.iter().all(|s| g.contains(s))
        };
        if waited {
            return missing;
        }
        self.wait_for(services, deadline).await;
        // Read and recorded under the `alive` lock, which the watch task
        // holds when it clears a service that has come up: one that comes
        // up right after the wait is not recorded as given up.
        let alive = self.alive.lock().unwrap_or_else(|e| e.into_inner());
        let still = missing_in(&alive, services);
        self.given_up
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .extend(still.iter().cloned());
        still
    }
}

/// Those of `services` not in `alive`.
fn missing_in(alive: &BTreeSet<String>, services: &[&str]) -> Vec<String> {
    services
        .iter()
        .filter(|s| !alive.contains(**s))
        .map(|s| s.to_string())
        .collect()
}
