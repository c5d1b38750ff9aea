//! A client-side pool of workers discovered by liveliness.
//!
//! Zenoh does not load-balance queryables on one key, so each worker
//! answers its own key (`motion/worker/<id>`) and holds a liveliness token
//! (`motion/alive/<id>`). The pool watches the tokens, hands each request
//! to a live worker that is free (ties broken by id), applies a timeout,
//! and re-sends a request to another worker when its worker disappears
//! before answering.
//!
//! A worker plans one request at a time. A single [`WorkerPool::request`]
//! waits for a free worker. A batch ([`WorkerPool::request_all`]) also
//! keeps up to `prefetch` more requests queued at each busy worker while
//! enough requests are waiting, so a worker starts its next request the
//! moment it replies instead of waiting for the reply to reach the client
//! and the next request to come back (a round trip through the router,
//! slow when every core is planning). A worker that falls idle while a
//! request still waits in another worker's queue is sent a copy of it; the
//! first answer is kept. A batch of unequal requests is thus spread by
//! duration, not by count: a worker busy with one long pick does not make
//! the requests queued behind it wait while the other worker sits idle.

use crate::{Bus, BusError};
use futures_util::stream::{FuturesUnordered, StreamExt};
use rummage_msgs::codec::Message;
use std::collections::{BTreeMap, VecDeque};
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;
use zenoh::sample::SampleKind;

/// One attempt of a batch: the worker, the request's index, how it ended.
type AttemptFuture<Rep> = Pin<Box<dyn Future<Output = (String, usize, Attempt<Rep>)> + Send>>;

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
    prefetch: usize,
    changed: Arc<tokio::sync::Notify>,
}

/// How one attempt of a batch request ended.
enum Attempt<Rep> {
    /// The worker answered.
    Answer(Result<Rep, BusError>),
    /// The worker left before answering.
    Vanished,
}

/// Releases a worker's slot when an attempt ends (or is dropped).
struct SlotGuard {
    pool: WorkerPool,
    id: String,
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        self.pool.release(&self.id);
    }
}

/// A batch's bookkeeping: what waits, what each worker holds, what is done.
struct Batch<Rep> {
    /// Requests not sent (or to be sent again), in order.
    pending: VecDeque<usize>,
    /// This batch's requests at each worker, in the order they were sent
    /// (the first is being planned, the others wait in its queue; requests
    /// sent at once may reach the worker in the other order, so a copy
    /// may go to the one being planned: the first answer still wins).
    at: BTreeMap<String, Vec<usize>>,
    /// Attempts in flight per request.
    copies: Vec<usize>,
    /// Failed attempts per request, the workers they failed on, the last error.
    failed: Vec<(u32, Vec<String>, Option<BusError>)>,
    /// Answers.
    out: Vec<Option<Result<Rep, PoolError>>>,
    /// Requests without an answer.
    left: usize,
}

impl WorkerPool {
    /// Starts watching the cell's worker liveliness tokens.
    pub async fn new(bus: &Bus, timeout: Duration) -> Result<WorkerPool, BusError> {
        let pool = WorkerPool {
            bus: bus.clone(),
            workers: Arc::new(Mutex::new(BTreeMap::new())),
            timeout,
            max_attempts: 4,
            prefetch: 1,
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

    /// Sets how many requests of a batch may wait in a busy worker's queue
    /// (0: a batch sends only to free workers). Default 1.
    pub fn with_prefetch(mut self, prefetch: usize) -> Self {
        self.prefetch = prefetch;
        self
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
    /// reply, re-sending to another worker when the first disappears or
    /// times out. The timeout counts from the send.
    pub async fn request<Req: Message, Rep: Message>(&self, req: &Req) -> Result<Rep, PoolError> {
        let mut tried: Vec<String> = Vec::new();
        let mut last = None;
        for _ in 0..self.max_attempts {
            if self.live().is_empty() && self.wait_for(1, self.timeout).await == 0 {
                return Err(PoolError::NoWorkers);
            }
            let slot = self.acquire(&tried).await;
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

    /// Sends every request (in order, each to a free worker, or queued
    /// at a busy one as described in the module docs) and returns the
    /// replies in request order. A request whose worker disappears or does
    /// not answer within the timeout (counted from the send, so including
    /// its wait in the worker's queue) is sent again, to another worker
    /// when there is one, up to the pool's attempt limit.
    pub async fn request_all<Req, Rep>(&self, reqs: Vec<Req>) -> Vec<Result<Rep, PoolError>>
    where
        Req: Message + Send + Sync + 'static,
        Rep: Message + Send + 'static,
    {
        let n = reqs.len();
        let reqs: Vec<Arc<Req>> = reqs.into_iter().map(Arc::new).collect();
        let mut b = Batch {
            pending: (0..n).collect(),
            at: BTreeMap::new(),
            copies: vec![0; n],
            failed: (0..n).map(|_| (0, Vec::new(), None)).collect(),
            out: (0..n).map(|_| None).collect(),
            left: n,
        };
        // The attempts run on this task (no hand-off to a runtime thread
        // and back per request: each costs a thread wake-up).
        let mut set: FuturesUnordered<AttemptFuture<Rep>> = FuturesUnordered::new();
        while b.left > 0 {
            let changed = self.changed.notified();
            while let Some((id, i, alive)) = self.next_send(&mut b) {
                b.copies[i] += 1;
                b.at.entry(id.clone()).or_default().push(i);
                let (pool, req) = (self.clone(), reqs[i].clone());
                set.push(Box::pin(async move {
                    let outcome = pool.attempt::<Req, Rep>(&id, &req, alive).await;
                    (id, i, outcome)
                }));
            }
            if set.is_empty() {
                // Nothing in flight and nothing could be sent: no worker.
                if self.wait_for(1, self.timeout).await == 0 {
                    for i in b.pending.drain(..) {
                        b.out[i] = Some(Err(PoolError::NoWorkers));
                        b.left -= 1;
                    }
                }
                continue;
            }
            tokio::select! {
                Some((id, i, outcome)) = set.next() => {
                    self.settle(&mut b, id, i, outcome);
                }
                _ = changed => {}
            }
        }
        // Copies still planning finish on their own and free their slots.
        if !set.is_empty() {
            tokio::spawn(async move { while set.next().await.is_some() {} });
        }
        b.out
            .into_iter()
            .map(|r| r.unwrap_or(Err(PoolError::NoWorkers)))
            .collect()
    }

    /// The next (worker, request, liveness watch) of batch `b` to send:
    /// a waiting request to a free worker (one it has not failed on, when
    /// there is one); else a copy of a request waiting in a busy worker's
    /// queue to a free worker; else, while at least as many requests wait
    /// as there are workers, a waiting request to the least loaded worker
    /// with room in its queue. Takes the worker's slot.
    fn next_send<Rep>(&self, b: &mut Batch<Rep>) -> Option<(String, usize, watch::Receiver<bool>)> {
        let mut w = self.workers.lock().unwrap_or_else(|e| e.into_inner());
        let live = w.len();
        let free: Vec<String> = w
            .iter()
            .filter(|(_, wk)| wk.inflight == 0)
            .map(|(id, _)| id.clone())
            .collect();
        let mut pick = None;
        for id in &free {
            let fresh = b.pending.iter().position(|&i| !b.failed[i].1.contains(id));
            if let Some(pos) = fresh.or(if b.pending.is_empty() { None } else { Some(0) }) {
                pick = b.pending.remove(pos).map(|i| (id.clone(), i));
                break;
            }
            let queued =
                b.at.iter()
                    .filter(|(other, _)| *other != id)
                    .flat_map(|(_, q)| q.iter().skip(1))
                    .find(|&&i| b.out[i].is_none() && b.copies[i] == 1);
            if let Some(&i) = queued {
                tracing::debug!(worker = %id, request = i, "idle worker takes a copy of a queued request");
                pick = Some((id.clone(), i));
                break;
            }
        }
        if pick.is_none() && self.prefetch > 0 && live > 0 && b.pending.len() >= live {
            pick = w
                .iter()
                .filter(|(_, wk)| wk.inflight <= self.prefetch)
                .min_by_key(|(_, wk)| wk.inflight)
                .map(|(id, _)| id.clone())
                .and_then(|id| b.pending.pop_front().map(|i| (id, i)));
        }
        let (id, i) = pick?;
        let wk = w.get_mut(&id)?;
        wk.inflight += 1;
        Some((id, i, wk.alive.subscribe()))
    }

    /// One attempt of a batch request on worker `id` (its slot taken).
    async fn attempt<Req: Message, Rep: Message>(
        &self,
        id: &str,
        req: &Req,
        mut alive: watch::Receiver<bool>,
    ) -> Attempt<Rep> {
        let _slot = SlotGuard {
            pool: self.clone(),
            id: id.to_string(),
        };
        let key = match self.bus.keys().motion_worker(id) {
            Ok(k) => k,
            Err(e) => return Attempt::Answer(Err(e.into())),
        };
        tokio::select! {
            r = self.bus.query::<Req, Rep>(&key, req, self.timeout) => Attempt::Answer(r),
            _ = alive.wait_for(|a| !*a) => Attempt::Vanished,
        }
    }

    /// Records how attempt `i` on worker `id` ended in batch `b`.
    fn settle<Rep>(&self, b: &mut Batch<Rep>, id: String, i: usize, outcome: Attempt<Rep>) {
        if let Some(q) = b.at.get_mut(&id) {
            if let Some(pos) = q.iter().position(|&k| k == i) {
                q.remove(pos);
            }
        }
        b.copies[i] -= 1;
        if b.out[i].is_some() {
            return;
        }
        let err = match outcome {
            Attempt::Answer(Ok(rep)) => {
                b.out[i] = Some(Ok(rep));
                b.left -= 1;
                return;
            }
            Attempt::Answer(Err(e @ BusError::Remote { .. })) => {
                b.out[i] = Some(Err(PoolError::Remote(e)));
                b.left -= 1;
                return;
            }
            Attempt::Answer(Err(e)) => {
                tracing::warn!(worker = %id, error = %e, "worker did not answer; re-sending");
                e
            }
            Attempt::Vanished => {
                tracing::warn!(worker = %id, "worker left mid-request; re-sending");
                BusError::Remote {
                    key: id.clone(),
                    message: format!("worker {id} disappeared"),
                }
            }
        };
        let f = &mut b.failed[i];
        f.0 += 1;
        f.1.push(id);
        f.2 = Some(err);
        if b.copies[i] > 0 {
            // Another copy is still on its way.
        } else if f.0 < self.max_attempts {
            b.pending.push_front(i);
        } else {
            b.out[i] = Some(Err(PoolError::Exhausted {
                attempts: f.0,
                last: f
                    .2
                    .take()
                    .unwrap_or(BusError::Zenoh("no attempt made".into())),
            }));
            b.left -= 1;
        }
    }
}
