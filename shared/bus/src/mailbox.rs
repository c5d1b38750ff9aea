//! A subscriber's queue that never blocks Zenoh's receive path.
//!
//! Zenoh's default subscriber handler is a bounded FIFO whose sender
//! blocks when full: a subscriber its owner stops reading then blocks the
//! session's transport, and the router closes that transport ("Unable to
//! push non droppable network message … Closing transport!"), so the whole
//! process goes deaf. A [`Mailbox`] instead drops the *oldest* queued
//! sample when full and counts it: a slow reader loses history, never the
//! newest value and never its connection (latest-value semantics).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::Notify;

/// The receiving end: a bounded queue that drops its oldest entry when full.
pub(crate) struct Mailbox<T> {
    shared: Arc<Shared<T>>,
}

/// The sending end, moved into Zenoh's callback; dropping it (Zenoh drops
/// the callback when the subscriber or its session goes) closes the box.
pub(crate) struct Sender<T> {
    shared: Arc<Shared<T>>,
    /// Called with the running total each time an entry is dropped.
    on_drop: Box<dyn Fn(u64) + Send + Sync>,
}

struct Shared<T> {
    queue: Mutex<VecDeque<T>>,
    capacity: usize,
    dropped: AtomicU64,
    closed: AtomicBool,
    notify: Notify,
}

/// A mailbox of `capacity` entries (at least one) and its sender.
pub(crate) fn mailbox<T>(
    capacity: usize,
    on_drop: impl Fn(u64) + Send + Sync + 'static,
) -> (Sender<T>, Mailbox<T>) {
    let shared = Arc::new(Shared {
        queue: Mutex::new(VecDeque::new()),
        capacity: capacity.max(1),
        dropped: AtomicU64::new(0),
        closed: AtomicBool::new(false),
        notify: Notify::new(),
    });
    (
        Sender {
            shared: shared.clone(),
            on_drop: Box::new(on_drop),
        },
        Mailbox { shared },
    )
}

impl<T> Sender<T> {
    /// Queues `item`, dropping the oldest entry when the box is full.
    pub(crate) fn push(&self, item: T) {
        let overflowed = {
            let mut q = self.shared.queue.lock().unwrap_or_else(|p| p.into_inner());
            let full = q.len() >= self.shared.capacity;
            if full {
                q.pop_front();
            }
            q.push_back(item);
            full
        };
        if overflowed {
            let n = self.shared.dropped.fetch_add(1, Ordering::Relaxed) + 1;
            (self.on_drop)(n);
        }
        self.shared.notify.notify_one();
    }
}

impl<T> Drop for Sender<T> {
    fn drop(&mut self) {
        self.shared.closed.store(true, Ordering::Release);
        self.shared.notify.notify_waiters();
        self.shared.notify.notify_one();
    }
}

impl<T> Mailbox<T> {
    /// The oldest queued entry, waiting for one; `None` once the sender is
    /// gone and the box is empty.
    pub(crate) async fn recv(&self) -> Option<T> {
        loop {
            let notified = self.shared.notify.notified();
            if let Some(item) = self.try_recv() {
                return Some(item);
            }
            if self.shared.closed.load(Ordering::Acquire) {
                return self.try_recv();
            }
            notified.await;
        }
    }

    /// The oldest queued entry, if any, without waiting.
    pub(crate) fn try_recv(&self) -> Option<T> {
        self.shared
            .queue
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .pop_front()
    }

    /// Entries dropped so far because the box was full.
    pub(crate) fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    #[tokio::test]
    async fn a_full_box_drops_its_oldest_and_counts() {
        let seen = Arc::new(AtomicU64::new(0));
        let s = seen.clone();
        let (tx, rx) = mailbox::<u32>(3, move |n| s.store(n, Ordering::Relaxed));
        for i in 0..10 {
            tx.push(i);
        }
        assert_eq!(rx.dropped(), 7);
        assert_eq!(seen.load(Ordering::Relaxed), 7);
        assert_eq!(rx.recv().await, Some(7));
        assert_eq!(rx.recv().await, Some(8));
        assert_eq!(rx.recv().await, Some(9));
        drop(tx);
        assert_eq!(rx.recv().await, None);
    }

    #[tokio::test]
    async fn a_waiting_reader_wakes_on_push_and_on_close() {
        let (tx, rx) = mailbox::<u32>(2, |_| {});
        let rx = Arc::new(rx);
        let r = rx.clone();
        let waiter = tokio::spawn(async move { (r.recv().await, r.recv().await) });
        tokio::task::yield_now().await;
        tx.push(5);
        tokio::task::yield_now().await;
        drop(tx);
        assert_eq!(waiter.await.unwrap(), (Some(5), None));
    }
}
