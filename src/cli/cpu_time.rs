//! CPU time of a process's threads, for the benchmarks' breakdowns (Linux
//! `/proc`; `None` where that is not available).

use std::collections::BTreeMap;
use std::path::Path;

/// CPU time (ns) each thread of a process has run so far, by thread id.
#[derive(Clone, Debug, Default)]
pub struct ThreadTimes {
    pid: u32,
    threads: BTreeMap<u32, u64>,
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
            // A thread that ends between the listing and the read is skipped.
            if let Some(ns) = schedstat_ns(&entry.path()) {
                threads.insert(tid, ns);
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
        for (tid, ns) in &self.threads {
            let d = ns.saturating_sub(earlier.threads.get(tid).copied().unwrap_or(0));
            all += d;
            if *tid == self.pid {
                main = d;
            }
        }
        (all, main)
    }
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
    fn cpu_time_grows_while_computing_and_counts_a_new_thread() {
        let Some(before) = ThreadTimes::own() else {
            return; // no /proc here
        };
        let spin = |ms: u128| {
            let mut x = 0u64;
            let t = std::time::Instant::now();
            while t.elapsed().as_millis() < ms {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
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
        let after = ThreadTimes::own().expect("readable a moment ago");
        go.send(()).unwrap();
        worker.join().unwrap();
        let (all, main) = after.since(&before);
        // 30 ms on this thread and 30 ms on the new one.
        assert!(all >= 50_000_000, "all threads ran {all} ns");
        assert!(main <= all, "all {all} ns, main thread {main} ns");
    }
}
