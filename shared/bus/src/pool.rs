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
//! waits for a free worker. A batch ([`WorkerPool::request_all`]) sends
//! its requests in chunks: one query carries several requests, which the
//! worker plans in order and answers one reply each, as each is done
//! ([`Bus::query_batch`]). A chunk is a share of what still waits
//! (guided self-scheduling: half of the waiting requests' even share per
//! worker, at most `chunk_max`), so chunks are large while the batch is
//! long and one request each at its end; a query, its routing and its
//! final message are then paid once per chunk instead of once per
//! request, which matters when every core is planning.
//!
//! While enough requests wait, a busy worker that holds only the request
//! it is planning is sent its next chunk (`prefetch`), so it starts the
//! next request the moment it replies instead of waiting for a round trip
//! through the router. A worker that falls idle while requests still wait
//! in another worker's queue is sent a copy of the last of them; the first
//! answer is kept. A batch of unequal requests is thus spread by
//! duration, not by count: a worker busy with one long pick does not make
//! the requests queued behind it wait while the other worker sits idle.

use crate::{BatchItem, BatchReplies, Bus, BusError};
use futures_util::stream::{FuturesUnordered, StreamExt};
use rummage_msgs::codec::Message;
use std::collections::{BTreeMap, VecDeque};
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;
use zenoh::sample::SampleKind;

/// The next event of a chunk in flight, with the chunk.
type ChunkFuture<Req, Rep> = Pin<Box<dyn Future<Output = (Chunk<Req, Rep>, Step<Rep>)> + Send>>;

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
    chunk_max: usize,
    changed: Arc<tokio::sync::Notify>,
}

/// How one attempt of a batch request ended.
enum Attempt<Rep> {
    /// The worker answered.
    Answer(Result<Rep, BusError>),
    /// The worker left before answering.
    Vanished,
}

/// A worker's slots held by one chunk: one is given back per answered
/// request, the rest when the chunk ends (or is dropped).
struct ChunkSlots {
    pool: WorkerPool,
    id: String,
    held: usize,
}

impl ChunkSlots {
    fn release_one(&mut self) {
        if self.held > 0 {
            self.held -= 1;
            self.pool.release(&self.id, 1);
        }
    }
}

impl Drop for ChunkSlots {
    fn drop(&mut self) {
        if self.held > 0 {
            self.pool.release(&self.id, self.held);
        }
    }
}

/// One chunk of a batch at one worker: one query carrying its requests.
struct Chunk<Req, Rep> {
    /// The worker.
    id: String,
    /// The batch indices of its requests, by position in the chunk.
    indices: Vec<usize>,
    /// The requests, until they are sent.
    reqs: Vec<Arc<Req>>,
    /// Positions not answered yet.
    open: Vec<bool>,
    /// The replies, once sent.
    replies: Option<BatchReplies<Rep>>,
    /// Turns false when the worker leaves.
    alive: watch::Receiver<bool>,
    slots: ChunkSlots,
}

impl<Req, Rep> Chunk<Req, Rep> {
    /// The batch indices not answered yet (all taken: the chunk is over).
    fn take_open(&mut self) -> Vec<usize> {
        self.indices
            .iter()
            .zip(&mut self.open)
            .filter(|(_, o)| **o)
            .map(|(&i, o)| {
                *o = false;
                i
            })
            .collect()
    }

    fn has_open(&self) -> bool {
        self.open.iter().any(|&o| o)
    }
}

/// What a chunk in flight did next.
enum Step<Rep> {
    /// The request at this batch index was answered.
    Answer(usize, Result<Rep, BusError>),
    /// The chunk ended with these requests unanswered: the worker left
    /// (`None`) or the error says why.
    Lost(Vec<usize>, Option<BusError>),
}

/// A copy of `e` for each of several requests it ended, of the same
/// retry class (a worker's own error is not retried, anything else is).
fn duplicate(e: &BusError) -> BusError {
    match e {
        BusError::Remote { key, message } => BusError::Remote {
            key: key.clone(),
            message: message.clone(),
        },
        BusError::Timeout { key, timeout_ms } => BusError::Timeout {
            key: key.clone(),
            timeout_ms: *timeout_ms,
        },
        other => BusError::Zenoh(other.to_string()),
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
            chunk_max: 8,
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

    /// Sets when a busy worker is sent its next chunk of a batch: while it
    /// holds at most this many requests (0: a batch sends only to free
    /// workers). Default 1, the one it is planning.
    pub fn with_prefetch(mut self, prefetch: usize) -> Self {
        self.prefetch = prefetch;
        self
    }

    /// Sets the most requests one query of a batch carries (1: one query
    /// per request). Default 8.
    pub fn with_chunk_max(mut self, chunk_max: usize) -> Self {
        self.chunk_max = chunk_max.max(1);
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

    /// Gives back `n` of worker `id`'s slots.
    fn release(&self, id: &str, n: usize) {
        if let Some(wk) = self
            .workers
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get_mut(id)
        {
            wk.inflight = wk.inflight.saturating_sub(n);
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
            self.release(&id, 1);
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

    /// Sends every request (in order, in chunks to free workers, or queued
    /// at busy ones as described in the module docs) and returns the
    /// replies in request order. A request whose worker disappears or does
    /// not answer within the timeout (counted from the chunk's send for its
    /// first request, from the previous answer for the others, so including
    /// the wait in the worker's queue) is sent again, to another worker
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
        // The chunks run on this task (no hand-off to a runtime thread
        // and back per request: each costs a thread wake-up).
        let mut set: FuturesUnordered<ChunkFuture<Req, Rep>> = FuturesUnordered::new();
        while b.left > 0 {
            let changed = self.changed.notified();
            while let Some((id, indices, alive)) = self.next_send(&mut b) {
                for &i in &indices {
                    b.copies[i] += 1;
                }
                b.at.entry(id.clone()).or_default().extend(&indices);
                let chunk = Chunk {
                    slots: ChunkSlots {
                        pool: self.clone(),
                        id: id.clone(),
                        held: indices.len(),
                    },
                    reqs: indices.iter().map(|&i| reqs[i].clone()).collect(),
                    open: vec![true; indices.len()],
                    indices,
                    id,
                    replies: None,
                    alive,
                };
                set.push(Box::pin(self.clone().step(chunk)));
            }
            if set.is_empty() {
                // Nothing in flight and nothing could be sent: no worker,
                // or none that may take what waits now (busy with other
                // batches, or failed it while another is live).
                if self.wait_for(1, self.timeout).await == 0 {
                    for i in b.pending.drain(..) {
                        b.out[i] = Some(Err(PoolError::NoWorkers));
                        b.left -= 1;
                    }
                } else {
                    // Until a worker frees a slot, comes or goes.
                    let _ = tokio::time::timeout(self.timeout, changed).await;
                }
                continue;
            }
            tokio::select! {
                Some((chunk, step)) = set.next() => match step {
                    Step::Answer(i, rep) => {
                        self.settle(&mut b, &chunk.id, i, Attempt::Answer(rep));
                        if chunk.has_open() {
                            set.push(Box::pin(self.clone().step(chunk)));
                        }
                    }
                    Step::Lost(lost, why) => {
                        for i in lost {
                            let outcome = match &why {
                                Some(e) => Attempt::Answer(Err(duplicate(e))),
                                None => Attempt::Vanished,
                            };
                            self.settle(&mut b, &chunk.id, i, outcome);
                        }
                    }
                },
                _ = changed => {}
            }
        }
        // Chunks still planning (copies) finish on their own and free
        // their slots.
        if !set.is_empty() {
            let pool = self.clone();
            tokio::spawn(async move {
                while let Some((chunk, step)) = set.next().await {
                    if matches!(step, Step::Answer(..)) && chunk.has_open() {
                        set.push(Box::pin(pool.clone().step(chunk)));
                    }
                }
            });
        }
        b.out
            .into_iter()
            .map(|r| r.unwrap_or(Err(PoolError::NoWorkers)))
            .collect()
    }

    /// How many waiting requests a chunk takes: half an even share of
    /// them per worker, at least 1, at most `chunk_max`.
    fn chunk_len(&self, waiting: usize, live: usize) -> usize {
        waiting
            .div_ceil(2 * live.max(1))
            .clamp(1, self.chunk_max.max(1))
    }

    /// Takes the next chunk of batch `b`'s waiting requests for worker
    /// `id`: up to `len` that have not failed on it, in order, or (when
    /// every waiting request has) the first of them if it has failed on
    /// every `live` worker too, else none: a request that failed on a
    /// worker waits for another while there is one. (A worker that has
    /// just died looks free until its liveliness token's deletion
    /// arrives, and a query to it fails at once: without this, a request
    /// could use up its attempts on it in that moment.)
    fn take_chunk<Rep>(b: &mut Batch<Rep>, id: &str, len: usize, live: &[String]) -> Vec<usize> {
        let mut chunk = Vec::new();
        let mut k = 0;
        while k < b.pending.len() && chunk.len() < len {
            let i = b.pending[k];
            if b.failed[i].1.iter().any(|f| f == id) {
                k += 1;
            } else {
                chunk.push(i);
                b.pending.remove(k);
            }
        }
        let failed_everywhere =
            |i: usize| live.iter().all(|w| b.failed[i].1.iter().any(|f| f == w));
        if chunk.is_empty() && b.pending.front().is_some_and(|&i| failed_everywhere(i)) {
            chunk.extend(b.pending.pop_front());
        }
        chunk
    }

    /// The next (worker, requests, liveness watch) of batch `b` to send:
    /// a chunk of waiting requests to a free worker; else a copy of the
    /// last request waiting in a busy worker's queue to a free worker;
    /// else, while at least as many requests wait as there are workers, a
    /// chunk to the least loaded worker that holds at most `prefetch`.
    /// Takes the worker's slots.
    fn next_send<Rep>(
        &self,
        b: &mut Batch<Rep>,
    ) -> Option<(String, Vec<usize>, watch::Receiver<bool>)> {
        let mut w = self.workers.lock().unwrap_or_else(|e| e.into_inner());
        let live = w.len();
        let live_ids: Vec<String> = w.keys().cloned().collect();
        let free: Vec<String> = w
            .iter()
            .filter(|(_, wk)| wk.inflight == 0)
            .map(|(id, _)| id.clone())
            .collect();
        let mut pick = None;
        for id in &free {
            if !b.pending.is_empty() {
                let len = self.chunk_len(b.pending.len(), live);
                let chunk = Self::take_chunk(b, id, len, &live_ids);
                if !chunk.is_empty() {
                    pick = Some((id.clone(), chunk));
                    break;
                }
            }
            let queued =
                b.at.iter()
                    .filter(|(other, _)| *other != id)
                    .flat_map(|(_, q)| q.iter().skip(1).rev())
                    .find(|&&i| b.out[i].is_none() && b.copies[i] == 1);
            if let Some(&i) = queued {
                tracing::debug!(worker = %id, request = i, "idle worker takes a copy of a queued request");
                pick = Some((id.clone(), vec![i]));
                break;
            }
        }
        if pick.is_none() && self.prefetch > 0 && live > 0 && b.pending.len() >= live {
            let len = self.chunk_len(b.pending.len(), live);
            pick = w
                .iter()
                .filter(|(_, wk)| wk.inflight <= self.prefetch)
                .min_by_key(|(_, wk)| wk.inflight)
                .map(|(id, _)| id.clone())
                .map(|id| {
                    let chunk = Self::take_chunk(b, &id, len, &live_ids);
                    (id, chunk)
                })
                .filter(|(_, chunk)| !chunk.is_empty());
        }
        let (id, chunk) = pick?;
        let wk = w.get_mut(&id)?;
        wk.inflight += chunk.len();
        Some((id, chunk, wk.alive.subscribe()))
    }

    /// Waits for chunk `c`'s next event, sending its query first if it
    /// has not been sent. Each request's answer must come within the
    /// timeout of the send or of the previous answer.
    async fn step<Req: Message, Rep: Message>(
        self,
        mut c: Chunk<Req, Rep>,
    ) -> (Chunk<Req, Rep>, Step<Rep>) {
        if c.replies.is_none() {
            let refs: Vec<&Req> = c.reqs.iter().map(|r| r.as_ref()).collect();
            // The query's own limit only backs up the per-answer one below.
            let whole = self.timeout.saturating_mul(refs.len() as u32 + 1);
            let sent = match self.bus.keys().motion_worker(&c.id) {
                Ok(key) => self.bus.query_batch::<Req, Rep>(&key, &refs, whole).await,
                Err(e) => Err(e.into()),
            };
            match sent {
                Ok(r) => {
                    c.replies = Some(r);
                    c.reqs.clear();
                }
                Err(e) => {
                    let lost = c.take_open();
                    return (c, Step::Lost(lost, Some(e)));
                }
            }
        }
        loop {
            let Chunk {
                replies: Some(replies),
                alive,
                ..
            } = &mut c
            else {
                unreachable!("a chunk's query is sent before its replies are awaited");
            };
            let next = tokio::select! {
                r = tokio::time::timeout(self.timeout, replies.next()) => Some(r),
                _ = alive.wait_for(|a| !*a) => None,
            };
            let why = match next {
                None => {
                    let lost = c.take_open();
                    return (c, Step::Lost(lost, None));
                }
                Some(Ok(Some(BatchItem::Answer(pos, rep)))) => {
                    if c.open.get(pos).copied().unwrap_or(false) {
                        c.open[pos] = false;
                        c.slots.release_one();
                        let i = c.indices[pos];
                        return (c, Step::Answer(i, rep));
                    }
                    tracing::warn!(worker = %c.id, position = pos, "a batch reply for no open request; ignored");
                    continue;
                }
                Some(Ok(Some(BatchItem::Failed(e)))) => e,
                Some(Ok(None)) => BusError::Zenoh(format!(
                    "worker {} ended the query before answering every request",
                    c.id
                )),
                Some(Err(_)) => BusError::Timeout {
                    key: replies.key().to_string(),
                    timeout_ms: self.timeout.as_millis() as u64,
                },
            };
            let lost = c.take_open();
            return (c, Step::Lost(lost, Some(why)));
        }
    }

    /// Records how attempt `i` on worker `id` ended in batch `b`.
    fn settle<Rep>(&self, b: &mut Batch<Rep>, id: &str, i: usize, outcome: Attempt<Rep>) {
        if let Some(q) = b.at.get_mut(id) {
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
                    key: id.to_string(),
                    message: format!("worker {id} disappeared"),
                }
            }
        };
        let f = &mut b.failed[i];
        f.0 += 1;
        f.1.push(id.to_string());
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A batch of `n` waiting requests, `failed[i]` the workers request
    /// `i` failed on.
    fn batch(failed: &[&[&str]]) -> Batch<()> {
        let n = failed.len();
        Batch {
            pending: (0..n).collect(),
            at: BTreeMap::new(),
            copies: vec![0; n],
            failed: failed
                .iter()
                .map(|f| {
                    (
                        f.len() as u32,
                        f.iter().map(|s| s.to_string()).collect(),
                        None,
                    )
                })
                .collect(),
            out: (0..n).map(|_| None).collect(),
            left: n,
        }
    }

    #[test]
    fn a_request_that_failed_on_a_worker_waits_for_another_while_there_is_one() {
        let live = |ids: &[&str]| ids.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        // Request 0 failed on a; request 1 did not: a takes request 1 only.
        let mut b = batch(&[&["a"], &[]]);
        assert_eq!(
            WorkerPool::take_chunk(&mut b, "a", 2, &live(&["a", "b"])),
            vec![1]
        );
        // Only request 0 waits: not for a while b is live, b takes it.
        assert!(WorkerPool::take_chunk(&mut b, "a", 2, &live(&["a", "b"])).is_empty());
        assert_eq!(
            WorkerPool::take_chunk(&mut b, "b", 2, &live(&["a", "b"])),
            vec![0]
        );
        // With a the only worker left, a tries it again.
        let mut b = batch(&[&["a"]]);
        assert_eq!(
            WorkerPool::take_chunk(&mut b, "a", 2, &live(&["a"])),
            vec![0]
        );
        // Failed on both live workers: either tries it again.
        let mut b = batch(&[&["a", "b"]]);
        assert_eq!(
            WorkerPool::take_chunk(&mut b, "a", 2, &live(&["a", "b"])),
            vec![0]
        );
    }
}
