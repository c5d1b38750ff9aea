//! CPU time and context switches of a process's threads, for the
//! benchmarks' breakdowns (Linux `/proc`; `None` where that is not
//! available).

use std::collections::BTreeMap;
use std::path::Path;

/// CPU time (ns) each thread of a process has run so far and the context
/// switches it has made (voluntary and not), by thread id.
#[derive(Clone, Debug, Default)]
pub struct ThreadTimes {
    pid: u32,
    threads: BTreeMap<u32, (u64, u64)>,
}

impl ThreadTimes {
    /// The threads of process `pid` (`None` when `/proc` cannot tell:
    /// another OS, or the process has exited).
    pub fn of(pid: u32) -> Option<ThreadTimes> {
        let tasks = Path::new("/proc").join(pid.to_string()).join("task");
        let mut threads = BTreeMap::new();
        for entry in std::fs::read_dir(tasks).ok()? {
            let entry = entry.ok()?;
            let Some(tid) = entry.file_name().to_str().and_then(|s| s.parse().ok()) else {
                continue;
            };
            // A thread that ends between the listing and the reads is skipped.
            if let (Some(ns), Some(n)) =
                (schedstat_ns(&entry.path()), context_switches(&entry.path()))
            {
                threads.insert(tid, (ns, n));
            }
        }
        Some(ThreadTimes { pid, threads })
    }

    /// This process's threads.
    pub fn own() -> Option<ThreadTimes> {
        ThreadTimes::of(std::process::id())
    }

    /// CPU time (ns) run since `earlier` by all threads and by the main
    /// thread: a thread present at both counts the difference, a new one
    /// all of its time, one that ended in between nothing of the interval.
    pub fn since(&self, earlier: &ThreadTimes) -> (u64, u64) {
        let mut all = 0;
        let mut main = 0;
        for (tid, d) in self.deltas(earlier, |t| t.0) {
            all += d;
            if tid == self.pid {
                main = d;
            }
        }
        (all, main)
    }

    /// Context switches made since `earlier` by all threads (counted as
    /// [`ThreadTimes::since`] counts time): each is a thread going to sleep
    /// or being preempted, and on a virtual machine waking one is costly.
    pub fn switches_since(&self, earlier: &ThreadTimes) -> u64 {
        self.deltas(earlier, |t| t.1).map(|(_, d)| d).sum()
    }

    /// Each thread's growth of `field` since `earlier` (all of it for a
    /// thread `earlier` did not have), by thread id.
    fn deltas<'a>(
        &'a self,
        earlier: &'a ThreadTimes,
        field: fn(&(u64, u64)) -> u64,
    ) -> impl Iterator<Item = (u32, u64)> + 'a {
        self.threads.iter().map(move |(tid, now)| {
            let before = earlier.threads.get(tid).map_or(0, field);
            (*tid, field(now).saturating_sub(before))
        })
    }
}

/// A thread's voluntary plus involuntary context switches, from `status`.
fn context_switches(task: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(task.join("status")).ok()?;
    let count = |field: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(field))
            .and_then(|v| v.trim().parse::<u64>().ok())
    };
    Some(count("voluntary_ctxt_switches:")? + count("nonvoluntary_ctxt_switches:")?)
}

/// The first field of a thread's `schedstat`: its time on the CPU (ns).
fn schedstat_ns(task: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(task.join("schedstat")).ok()?;
    text.split_whitespace().next()?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_and_switches_grow_and_count_a_new_thread() {
        let Some(before) = ThreadTimes::own() else {
            return; // no /proc here
        };
        // Runs until the calling thread has had `ms` of CPU time (by wall
        // time, a loaded machine would give it less).
        let spin = |ms: u64| {
            let own = || schedstat_ns(Path::new("/proc/thread-self")).expect("schedstat");
            let start = own();
            let mut x = 0u64;
            while own() - start < ms * 1_000_000 {
                for _ in 0..10_000 {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            }
        };
        spin(30);
        // A thread that starts after `before` and is still there at `after`.
        let (go, wait) = std::sync::mpsc::channel::<()>();
        let (done, finished) = std::sync::mpsc::channel::<()>();
        let worker = std::thread::spawn(move || {
            spin(30);
            done.send(()).unwrap();
            wait.recv().unwrap();
        });
        finished.recv().unwrap();
        // Sleeping is a voluntary switch of this thread.
        std::thread::sleep(std::time::Duration::from_millis(5));
        let after = ThreadTimes::own().expect("readable a moment ago");
        go.send(()).unwrap();
        worker.join().unwrap();
        let (all, main) = after.since(&before);
        // 30 ms of CPU on this thread and 30 ms on the new one.
        assert!(all >= 50_000_000, "all threads ran {all} ns");
        assert!(main <= all, "all {all} ns, main thread {main} ns");
        // The sleep, and the new thread blocking on its channel.
        let switches = after.switches_since(&before);
        assert!(switches >= 2, "{switches} context switches");
    }
}
