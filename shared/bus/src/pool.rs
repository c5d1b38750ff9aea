//! A client-side pool of workers discovered by liveliness.
//!
//! Zenoh does not load-balance queryables on one key, so each worker
//! answers its own key (`motion/worker/<id>`) and holds a liveliness token
//! (`motion/alive/<id>`). The pool watches the tokens, hands each request
//! to a live worker that is free (ties broken by id), applies a timeout, and re-sends a request to another worker when
//! its worker disappears before answering.
//!
//! A worker plans one request at a time, so the pool keeps at most one
//! request of its own in flight per worker and holds the rest until a
//! worker is free. A batch of unequal requests is then spread by duration, not by
//! count: a worker busy with one long pick does not also queue the next
//! ones while the other worker sits idle.

use crate::{Bus, BusError};
use rummage_msgs::codec::Message;
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;
use zenoh::sample::SampleKind;

/// A taken slot: the worker's id and a watch that turns false when it leaves.
type Slot = (String, watch::Receiver<bool>);

struct Worker {
    inflight: usize,
    alive: watch::Sender<bool>,
}

/// Why a pooled request failed.
#[derive(Debug, thiserror::Error)]
pub enum PoolError {
    /// No live worker.
    #[error("no live motion-planner worker")]
    NoWorkers,
    /// Every attempt failed.
    #[error("request failed after {attempts} attempts: {last}")]
    Exhausted {
        /// Attempts made.
        attempts: u32,
        /// The last error.
        last: BusError,
    },
    /// The worker answered with an error (not retried).
    #[error(transparent)]
    Remote(BusError),
}

/// A pool of workers of one cell.
#[derive(Clone)]
pub struct WorkerPool {
    bus: Bus,
    workers: Arc<Mutex<BTreeMap<String, Worker>>>,
    timeout: Duration,
    max_attempts: u32,
    changed: Arc<tokio::sync::Notify>,
}

impl WorkerPool {
    /// Starts watching the cell's worker liveliness tokens.
    pub async fn new(bus: &Bus, timeout: Duration) -> Result<WorkerPool, BusError> {
        let pool = WorkerPool {
            bus: bus.clone(),
            workers: Arc::new(Mutex::new(BTreeMap::new())),
            timeout,
            max_attempts: 4,
            changed: Arc::new(tokio::sync::Notify::new()),
        };
        let sub = bus
            .session()
            .liveliness()
            .declare_subscriber(bus.keys().motion_alive_any())
            .history(true)
            .await?;
        let p = pool.clone();
        tokio::spawn(async move {
            while let Ok(sample) = sub.recv_async().await {
                let key = sample.key_expr().as_str().to_string();
                let Some(id) = p.bus.keys().worker_of_alive_key(&key).map(str::to_string) else {
                    continue;
                };
                let mut w = p.workers.lock().unwrap_or_else(|e| e.into_inner());
                match sample.kind() {
                    SampleKind::Put => {
                        tracing::debug!(worker = %id, "motion-planner worker joined");
                        w.entry(id).or_insert_with(|| Worker {
                            inflight: 0,
                            alive: watch::channel(true).0,
                        });
                    }
                    SampleKind::Delete => {
                        tracing::debug!(worker = %id, "motion-planner worker left");
                        if let Some(gone) = w.remove(&id) {
                            let _ = gone.alive.send(false);
                        }
                    }
                }
                drop(w);
                p.changed.notify_waiters();
            }
        });
        Ok(pool)
    }

    /// Ids of the live workers, sorted.
    pub fn live(&self) -> Vec<String> {
        self.workers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .keys()
            .cloned()
            .collect()
    }

    /// Waits until at least `n` workers are live, or `deadline` passes; returns the count.
    pub async fn wait_for(&self, n: usize, deadline: Duration) -> usize {
        let end = tokio::time::Instant::now() + deadline;
        loop {
            let notified = self.changed.notified();
            let count = self.live().len();
            if count >= n {
                return count;
            }
            if tokio::time::timeout_at(end, notified).await.is_err() {
                return self.live().len();
            }
        }
    }

    /// Takes a free live worker: one not in `avoid` if there is one, else
    /// any (the first by id); waits while every worker is busy.
    /// `None` when no worker is live.
    async fn acquire(&self, avoid: &[String]) -> Option<Slot> {
        loop {
            let freed = self.changed.notified();
            {
                let mut w = self.workers.lock().unwrap_or_else(|e| e.into_inner());
                if w.is_empty() {
                    return None;
                }
                let free = |fresh: bool| {
                    w.iter()
                        .find(|(id, wk)| wk.inflight == 0 && (!fresh || !avoid.contains(id)))
                        .map(|(id, _)| id.clone())
                };
                if let Some(pick) = free(true).or_else(|| free(false)) {
                    let wk = w.get_mut(&pick)?;
                    wk.inflight += 1;
                    return Some((pick, wk.alive.subscribe()));
                }
            }
            freed.await;
        }
    }

    fn release(&self, id: &str) {
        if let Some(wk) = self
            .workers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get_mut(id)
        {
            wk.inflight = wk.inflight.saturating_sub(1);
        }
        self.changed.notify_waiters();
    }

    /// Sends `req` to a live worker as soon as one is free and returns its
    /// reply, re-sending to another worker when the
    /// first disappears or times out. The timeout counts from the send.
    pub async fn request<Req: Message, Rep: Message>(&self, req: &Req) -> Result<Rep, PoolError> {
        self.request_on(req, None).await
    }

    /// [`WorkerPool::request`], with the first attempt on an already
    /// acquired slot when `first` is given.
    async fn request_on<Req: Message, Rep: Message>(
        &self,
        req: &Req,
        mut first: Option<Slot>,
    ) -> Result<Rep, PoolError> {
        let mut tried: Vec<String> = Vec::new();
        let mut last = None;
        for _ in 0..self.max_attempts {
            let slot = match first.take() {
                Some(slot) => Some(slot),
                None => {
                    if self.live().is_empty() && self.wait_for(1, self.timeout).await == 0 {
                        return Err(PoolError::NoWorkers);
                    }
                    self.acquire(&tried).await
                }
            };
            let Some((id, mut alive)) = slot else {
                continue;
            };
            let key = self
                .bus
                .keys()
                .motion_worker(&id)
                .map_err(|e| PoolError::Remote(e.into()))?;
            let outcome = tokio::select! {
                r = self.bus.query::<Req, Rep>(&key, req, self.timeout) => Some(r),
                _ = alive.wait_for(|a| !*a) => None,
            };
            self.release(&id);
            match outcome {
                Some(Ok(rep)) => return Ok(rep),
                Some(Err(e @ BusError::Remote { .. })) => return Err(PoolError::Remote(e)),
                Some(Err(e)) => {
                    tracing::warn!(worker = %id, error = %e, "worker did not answer; re-sending");
                    last = Some(e);
                }
                None => {
                    tracing::warn!(worker = %id, "worker left mid-request; re-sending");
                    last = Some(BusError::Remote {
                        key,
                        message: format!("worker {id} disappeared"),
                    });
                }
            }
            tried.push(id);
        }
        Err(PoolError::Exhausted {
            attempts: self.max_attempts,
            last: last.unwrap_or(BusError::Zenoh("no attempt made".into())),
        })
    }

    /// Sends every request, each to the next worker that is free (in
    /// request order), and returns the replies in request order.
    pub async fn request_all<Req, Rep>(&self, reqs: Vec<Req>) -> Vec<Result<Rep, PoolError>>
    where
        Req: Message + Send + Sync + 'static,
        Rep: Message + Send + 'static,
    {
        let mut set = tokio::task::JoinSet::new();
        for (i, r) in reqs.into_iter().enumerate() {
            // Wait for a free worker here, so requests leave in order.
            if self.live().is_empty() {
                self.wait_for(1, self.timeout).await;
            }
            let slot = self.acquire(&[]).await;
            let pool = self.clone();
            set.spawn(async move { (i, pool.request_on::<Req, Rep>(&r, slot).await) });
        }
        let mut out: Vec<Option<Result<Rep, PoolError>>> = Vec::new();
        while let Some(joined) = set.join_next().await {
            if let Ok((i, r)) = joined {
                if out.len() <= i {
                    out.resize_with(i + 1, || None);
                }
                out[i] = Some(r);
            }
        }
        out.into_iter()
            .map(|r| r.unwrap_or(Err(PoolError::NoWorkers)))
            .collect()
    }
}
