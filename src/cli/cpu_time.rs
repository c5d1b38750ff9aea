//! CPU time of a process, summed over its threads, for the benchmarks'
//! breakdowns (Linux `/proc`; `None` where that is not available).

use std::path::Path;

/// CPU time (ns) the threads of process `pid` have run so far (`None`
/// when `/proc` cannot tell: another OS, or the process has exited).
pub fn process_cpu_ns(pid: u32) -> Option<u64> {
    threads_cpu_ns(&Path::new("/proc").join(pid.to_string()).join("task"))
}

/// CPU time (ns) the main thread of process `pid` has run so far.
pub fn main_thread_cpu_ns(pid: u32) -> Option<u64> {
    let task = Path::new("/proc")
        .join(pid.to_string())
        .join("task")
        .join(pid.to_string());
    schedstat_ns(&task)
}

/// The first field of a thread's `schedstat`: its time on the CPU (ns).
fn schedstat_ns(task: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(task.join("schedstat")).ok()?;
    text.split_whitespace().next()?.parse().ok()
}

/// CPU time (ns) this process's threads have run so far.
pub fn own_cpu_ns() -> Option<u64> {
    threads_cpu_ns(Path::new("/proc/self/task"))
}

/// Sums the time on the CPU of each thread in `tasks` (a thread that ends
/// between the listing and the read counts nothing).
fn threads_cpu_ns(tasks: &Path) -> Option<u64> {
    let mut total = 0;
    for entry in std::fs::read_dir(tasks).ok()? {
        total += schedstat_ns(&entry.ok()?.path()).unwrap_or(0);
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_cpu_time_grows_while_computing() {
        let Some(before) = own_cpu_ns() else {
            return; // no /proc here
        };
        let mut x = 0u64;
        let t = std::time::Instant::now();
        while t.elapsed().as_millis() < 30 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let after = own_cpu_ns().expect("readable a moment ago");
        assert!(after >= before + 10_000_000, "{before} -> {after} ns");
        let pid = std::process::id();
        let (all, main) = (
            process_cpu_ns(pid).unwrap(),
            main_thread_cpu_ns(pid).unwrap(),
        );
        assert!(main <= all, "main thread {main} ns, all threads {all} ns");
    }
}
