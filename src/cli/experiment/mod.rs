//! `rummage experiment`: the paper's protocol, every algorithm on every
//! scene through the real services, with resume, a CSV, a summary and plots.
//!
//! Layout of the output directory:
//!
//! | path | what |
//! |---|---|
//! | `scenes/n{N}_s{S}.json` | the scenes (generated once, reused) |
//! | `results.csv` | one row per finished trial, appended as it finishes |
//! | `summary.md` | the tables, regenerated from `results.csv` |
//! | `*.png` | the plots ([`plot::PLOTS`]) |
//! | `logs/{scene}_{algorithm}.log` | each trial's stderr |
//! | `experiment.json` | time limit, workers and configuration of the run |
//! | `commands.txt` | every command line that ran trials here |

pub mod plot;
pub mod results;
pub mod run;
pub mod summary;

use crate::cli::algorithm::EvalAlgorithm;
use anyhow::{Context, Result};
use clap::Args;
use results::TrialRow;
use rummage_task_planner::PlaceRegion;
use run::{Trial, TrialSettings};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Arguments of `rummage experiment`.
#[derive(Args, Debug, Clone)]
#[command(after_long_help = "\
Scenes: the i-th scene (i = 0, 1, …) of N objects is the paper-protocol scene \
of `rummage scene generate --objects N --seed S` with S = SEED + i, written \
once as DIR/scenes/nN_sS.json and reused; every algorithm's planner on it \
uses seed S too.

Each trial runs `rummage up --scene FILE --algorithm A --time-limit T \
--workers K --planner-seed S --json` as a child process and becomes one row \
of DIR/results.csv as soon as it ends (a crash or a kill at the hard limit is \
recorded as a failure with its reason). Interrupt with Ctrl-C and run the same \
command again to continue: trials already in results.csv are skipped.

At the end (and after an interruption) DIR/summary.md and the PNG plots are \
rebuilt from results.csv; --summarize-only does only that.")]
pub struct ExperimentArgs {
    /// Object counts (the target included), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "6,8,10,12,14")]
    pub objects: Vec<usize>,
    /// Scenes per object count.
    #[arg(long, default_value_t = 20)]
    pub scenes: usize,
    /// Algorithms, comma-separated: rc-heuristic, rc-uniform, random, and
    /// the evaluation-only clairvoyant (rc-heuristic given the target's true
    /// position as a point prior; the yardstick of summary.md's move ratio).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "rc-heuristic,rc-uniform,random"
    )]
    pub algorithms: Vec<EvalAlgorithm>,
    /// Time limit of each retrieval (s): planning wall time plus simulated
    /// execution time, as in `rummage up`.
    #[arg(long, default_value_t = 900.0, value_name = "SECS")]
    pub time_limit: f64,
    /// Trials run at once, each its own `rummage up` process.
    #[arg(long, default_value_t = 1, value_name = "J")]
    pub jobs: usize,
    /// Base seed: the i-th scene of every object count has seed SEED + i.
    #[arg(long, default_value_t = 0, value_name = "S")]
    pub seed: u64,
    /// Output directory (scenes, results.csv, summary.md, plots, logs);
    /// an existing one is resumed.
    #[arg(long, default_value = "experiment", value_name = "DIR")]
    pub out: PathBuf,
    /// Motion-planner workers per trial.
    #[arg(long, default_value_t = 2, value_name = "K")]
    pub workers: usize,
    /// Service configuration (TOML) passed to every trial.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// `rummage up --place-region` of every trial: `workspace`, `table` or
    /// `X0,Y0,X1,Y1` [default: the configuration's, `workspace`].
    #[arg(long, value_name = "REGION")]
    pub place_region: Option<PlaceRegion>,
    /// Kill a trial still running after this long (s) and record it as a
    /// time-out [default: 3 × time limit + 60].
    #[arg(long, value_name = "SECS")]
    pub hard_limit: Option<f64>,
    /// Run again the trials recorded as crashed or killed (their new row
    /// replaces the old one).
    #[arg(long)]
    pub retry_errors: bool,
    /// Keep each trial's `rummage up --report` directory (camera frames,
    /// graphs, action log) in DIR/reports/.
    #[arg(long)]
    pub reports: bool,
    /// Run no trial: rebuild summary.md and the plots from DIR/results.csv.
    #[arg(long)]
    pub summarize_only: bool,
}

/// The settings a directory's trials were run with; resuming with other
/// settings would mix incomparable rows.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct RunSettings {
    time_limit: f64,
    workers: usize,
    config: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    place_region: Option<String>,
}

impl RunSettings {
    /// The settings as command-line flags.
    fn flags(&self) -> String {
        let mut s = format!(
            "--time-limit {} --workers {}",
            self.time_limit, self.workers
        );
        if let Some(c) = &self.config {
            s += &format!(" --config {}", c.display());
        }
        if let Some(r) = &self.place_region {
            s += &format!(" --place-region {r}");
        }
        s
    }
}

/// Runs `rummage experiment`.
pub fn experiment(a: ExperimentArgs) -> Result<ExitCode> {
    let results_path = a.out.join("results.csv");
    if a.summarize_only {
        let rows = results::read(&results_path)?;
        anyhow::ensure!(!rows.is_empty(), "no trials in {}", results_path.display());
        write_outputs(&a.out, &rows, true)?;
        return Ok(ExitCode::SUCCESS);
    }
    validate(&a)?;
    std::fs::create_dir_all(a.out.join("logs"))
        .with_context(|| format!("creating {}", a.out.display()))?;
    let _lock = DirLock::take(&a.out)?;
    check_settings(&a)?;
    record_command(&a.out)?;

    let specs = run::scene_specs(&a.out, &a.objects, a.scenes, a.seed);
    let t = Instant::now();
    let generated = run::ensure_scenes(&specs)?;
    eprintln!(
        "experiment: {} scenes in {} ({generated} generated in {:.1} s, {} reused)",
        specs.len(),
        a.out.join("scenes").display(),
        t.elapsed().as_secs_f64(),
        specs.len() - generated
    );

    let existing = results::read(&results_path)?;
    let done = results::done_keys(&existing, a.retry_errors);
    let all = trial_order(&specs, &a.objects, a.scenes, &a.algorithms);
    let total = all.len();
    let pending: Vec<Trial> = all
        .into_iter()
        .filter(|t| !done.contains(&t.key()))
        .collect();
    let hard_limit = a.hard_limit.unwrap_or(a.time_limit * 3.0 + 60.0);
    eprintln!(
        "experiment: {total} trials ({} object counts × {} scenes × {} algorithms), {} already in {}; \
         running {}, {} at a time (time limit {} s, hard limit {:.0} s)",
        a.objects.len(),
        a.scenes,
        a.algorithms.len(),
        total - pending.len(),
        results_path.display(),
        pending.len(),
        a.jobs,
        a.time_limit,
        hard_limit
    );
    let settings = TrialSettings {
        exe: std::env::current_exe().context("finding the rummage executable")?,
        time_limit: a.time_limit,
        workers: a.workers,
        config: a.config.clone(),
        place_region: a.place_region,
        hard_limit: Duration::from_secs_f64(hard_limit),
        logs: a.out.join("logs"),
        reports: a.reports.then(|| a.out.join("reports")),
    };
    let interrupted = crate::serve::runtime()?.block_on(run_trials(
        pending,
        Arc::new(settings),
        a.jobs,
        &results_path,
    ))?;

    let rows = results::read(&results_path)?;
    if !rows.is_empty() {
        write_outputs(&a.out, &rows, !interrupted)?;
    }
    if interrupted {
        eprintln!(
            "experiment: interrupted; the trials that finished are in {}. \
             Run the same command again to continue.",
            results_path.display()
        );
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}

fn validate(a: &ExperimentArgs) -> Result<()> {
    anyhow::ensure!(!a.objects.is_empty(), "--objects needs at least one count");
    anyhow::ensure!(
        a.objects.iter().all(|&n| n >= 2),
        "every object count must be at least 2 (the target and the object hiding it)"
    );
    anyhow::ensure!(a.scenes >= 1, "--scenes must be at least 1");
    anyhow::ensure!(!a.algorithms.is_empty(), "--algorithms needs at least one");
    anyhow::ensure!(a.jobs >= 1, "--jobs must be at least 1");
    anyhow::ensure!(a.workers >= 1, "--workers must be at least 1");
    anyhow::ensure!(
        a.time_limit.is_finite() && a.time_limit > 0.0,
        "--time-limit must be positive"
    );
    if let Some(h) = a.hard_limit {
        anyhow::ensure!(h.is_finite() && h > 0.0, "--hard-limit must be positive");
    }
    if let Some(c) = &a.config {
        anyhow::ensure!(c.exists(), "--config {} does not exist", c.display());
    }
    Ok(())
}

/// Refuses to resume a directory whose trials ran with another time limit,
/// worker count or configuration; records the settings of a new one.
fn check_settings(a: &ExperimentArgs) -> Result<()> {
    let path = a.out.join("experiment.json");
    let mine = RunSettings {
        time_limit: a.time_limit,
        workers: a.workers,
        config: a.config.clone(),
        place_region: a.place_region.map(|r| r.to_string()),
    };
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let theirs: RunSettings = serde_json::from_str(&text)
                .with_context(|| format!("reading {}", path.display()))?;
            anyhow::ensure!(
                theirs == mine,
                "{} was run with {}; this command has {}. \
                 Use the same settings to resume, another --out, or remove {} to mix them.",
                a.out.display(),
                theirs.flags(),
                mine.flags(),
                path.display()
            );
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::write(&path, serde_json::to_string_pretty(&mine)? + "\n")?;
            Ok(())
        }
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// `DIR/lock`, holding the pid of the experiment running there: two
/// experiments appending to one `results.csv` would run every trial twice.
/// Removed when dropped; a lock whose process is gone is taken over.
struct DirLock(PathBuf);

impl DirLock {
    fn take(dir: &Path) -> Result<DirLock> {
        let path = dir.join("lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    use std::io::Write;
                    writeln!(f, "{}", std::process::id())?;
                    return Ok(DirLock(path));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let pid = std::fs::read_to_string(&path).unwrap_or_default();
                    let pid = pid.trim();
                    anyhow::ensure!(
                        !process_alive(pid),
                        "another `rummage experiment` (pid {pid}) is running in {}; \
                         wait for it or stop it (if it is gone, remove {})",
                        dir.display(),
                        path.display()
                    );
                    tracing::warn!(pid, "taking over the lock of a process that is gone");
                    std::fs::remove_file(&path)?;
                }
                Err(e) => return Err(e).with_context(|| format!("creating {}", path.display())),
            }
        }
        anyhow::bail!("could not take {}", path.display())
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Whether the process `pid` (as text) is running: on Linux through
/// `/proc`; elsewhere a lock is assumed stale only when it holds no pid.
fn process_alive(pid: &str) -> bool {
    let Ok(pid) = pid.parse::<u32>() else {
        return false;
    };
    if cfg!(target_os = "linux") {
        pid != std::process::id() && Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// Quotes a word for a POSIX shell when it needs it.
fn shell_word(w: &str) -> String {
    if !w.is_empty()
        && w.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./,=:+@%".contains(c))
    {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', r"'\''"))
    }
}

/// This process's command line, as `rummage …`.
fn command_line() -> String {
    std::iter::once("rummage".to_string())
        .chain(std::env::args().skip(1).map(|w| shell_word(&w)))
        .collect::<Vec<_>>()
        .join(" ")
}

fn record_command(dir: &Path) -> Result<()> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("commands.txt"))?;
    writeln!(f, "{}", command_line())?;
    Ok(())
}

/// The recorded command lines, consecutive repeats (resumed runs) folded
/// into one line with a count.
fn commands(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("commands.txt")).unwrap_or_default();
    let mut out: Vec<(String, usize)> = Vec::new();
    for l in text.lines().filter(|l| !l.trim().is_empty()) {
        match out.last_mut() {
            Some((last, k)) if last == l => *k += 1,
            _ => out.push((l.to_string(), 1)),
        }
    }
    out.into_iter()
        .map(|(l, k)| {
            if k > 1 {
                format!("{l}  # run {k} times (resumed)")
            } else {
                l
            }
        })
        .collect()
}

/// Every trial, round by round: scene i of every object count (in the
/// order given), every algorithm on it, then scene i + 1 — so an
/// interrupted run has covered every object count evenly.
fn trial_order(
    specs: &[run::SceneSpec],
    objects: &[usize],
    scenes: usize,
    algorithms: &[EvalAlgorithm],
) -> Vec<Trial> {
    let mut algs: Vec<EvalAlgorithm> = Vec::new();
    for &a in algorithms {
        if !algs.contains(&a) {
            algs.push(a);
        }
    }
    let mut out = Vec::new();
    for i in 0..scenes {
        for j in 0..objects.len() {
            let scene = &specs[j * scenes + i];
            for &algorithm in &algs {
                out.push(Trial {
                    scene: scene.clone(),
                    algorithm,
                });
            }
        }
    }
    out
}

/// `[12/300] n10_s3 rc-heuristic: success, 7 actions, 3 moves, 3.1 s`.
fn progress_line(done: usize, total: usize, row: &TrialRow, eta: Option<Duration>) -> String {
    let what = if row.success {
        "success".to_string()
    } else if row.is_error() {
        row.failure.clone().unwrap_or_default()
    } else {
        format!(
            "failed ({})",
            row.failure.as_deref().unwrap_or("target not retrieved")
        )
    };
    let mut s = format!("[{done}/{total}] {} {}: {what}", row.scene, row.algorithm);
    if let Some(k) = row.actions {
        s += &format!(", {k} actions");
    }
    if let Some(m) = row.moves {
        s += &format!(", {m} moves");
    }
    if let Some(w) = row.wall_s {
        s += &format!(", {w:.1} s");
    }
    if let Some(eta) = eta {
        let m = eta.as_secs().div_ceil(60);
        s += &format!("  (ETA {}h{:02}m)", m / 60, m % 60);
    }
    s
}

/// Runs the trials, `jobs` at once, appending each row as it finishes.
/// Returns whether it was interrupted (Ctrl-C or SIGTERM): then the
/// running trials are killed and not recorded, so a rerun runs them again.
async fn run_trials(
    pending: Vec<Trial>,
    settings: Arc<TrialSettings>,
    jobs: usize,
    results_path: &Path,
) -> Result<bool> {
    let total = pending.len();
    if total == 0 {
        return Ok(false);
    }
    let mut appender = results::Appender::open(results_path)?;
    let mut queue = pending.into_iter();
    let mut running = tokio::task::JoinSet::new();
    let spawn_next = |running: &mut tokio::task::JoinSet<TrialRow>,
                      queue: &mut std::vec::IntoIter<Trial>| {
        if let Some(t) = queue.next() {
            let s = settings.clone();
            running.spawn(async move { run::run_trial(&t, &s).await });
        }
    };
    for _ in 0..jobs {
        spawn_next(&mut running, &mut queue);
    }
    let stop = crate::serve::stop_signal();
    tokio::pin!(stop);
    let start = Instant::now();
    let mut done = 0usize;
    let mut errors = 0usize;
    loop {
        tokio::select! {
            biased;
            _ = &mut stop => {
                eprintln!("experiment: stopping; killing {} running trial(s) (not recorded)", running.len());
                running.abort_all();
                while running.join_next().await.is_some() {}
                return Ok(true);
            }
            next = running.join_next() => {
                let Some(res) = next else { break };
                let row = res.context("a trial task failed")?;
                appender.append(&row)?;
                done += 1;
                errors += usize::from(row.is_error());
                let left = total - done;
                let eta = (left > 0).then(|| start.elapsed().mul_f64(left as f64 / done as f64));
                eprintln!("{}", progress_line(done, total, &row, eta));
                spawn_next(&mut running, &mut queue);
            }
        }
    }
    if errors > 0 {
        eprintln!(
            "experiment: {errors} trial(s) ended without a report (see logs/ and summary.md; --retry-errors reruns them)"
        );
    }
    Ok(false)
}

/// Writes summary.md and the plots from the rows; prints the summary.
fn write_outputs(dir: &Path, rows: &[TrialRow], print: bool) -> Result<()> {
    let s = summary::summarize(rows);
    let md = summary::to_markdown(&s, &commands(dir));
    let path = dir.join("summary.md");
    std::fs::write(&path, &md).with_context(|| format!("writing {}", path.display()))?;
    let plots = plot::write_plots(&s, dir)?;
    if print {
        // Not println!: a closed pipe (`| head`) is no reason to panic.
        use std::io::Write;
        let _ = writeln!(std::io::stdout(), "{md}");
    }
    eprintln!(
        "experiment: wrote {} and {}",
        path.display(),
        plots
            .iter()
            .map(|p| p
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    use rummage_msgs::task::Algorithm;

    #[test]
    fn trials_go_round_by_round_and_algorithms_are_deduplicated() {
        let specs = run::scene_specs(Path::new("/d"), &[6, 8], 2, 5);
        let t = trial_order(
            &specs,
            &[6, 8],
            2,
            &[
                Algorithm::RcHeuristic.into(),
                EvalAlgorithm::Clairvoyant,
                Algorithm::RcHeuristic.into(),
            ],
        );
        let got: Vec<String> = t.iter().map(Trial::file_stem).collect();
        assert_eq!(
            got,
            [
                "n6_s5_rc-heuristic",
                "n6_s5_clairvoyant",
                "n8_s5_rc-heuristic",
                "n8_s5_clairvoyant",
                "n6_s6_rc-heuristic",
                "n6_s6_clairvoyant",
                "n8_s6_rc-heuristic",
                "n8_s6_clairvoyant"
            ]
        );
    }

    #[test]
    fn shell_words_and_folded_commands() {
        assert_eq!(shell_word("--objects"), "--objects");
        assert_eq!(shell_word("6,8"), "6,8");
        assert_eq!(shell_word("a b"), "'a b'");
        assert_eq!(shell_word("it's"), r"'it'\''s'");
        assert_eq!(shell_word(""), "''");
        let dir = std::env::temp_dir().join(format!("rummage-cmds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("commands.txt"), "a\na\nb\na\n").unwrap();
        assert_eq!(commands(&dir), ["a  # run 2 times (resumed)", "b", "a"]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn one_experiment_per_directory() {
        let dir = std::env::temp_dir().join(format!("rummage-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let lock = DirLock::take(&dir).unwrap();
        assert!(dir.join("lock").exists());
        drop(lock);
        assert!(!dir.join("lock").exists());
        // A stale lock (no such process) is taken over.
        std::fs::write(dir.join("lock"), "4000000000\n").unwrap();
        drop(DirLock::take(&dir).unwrap());
        // A live one is not (pid 1 is always running on Linux).
        if cfg!(target_os = "linux") {
            std::fs::write(dir.join("lock"), "1\n").unwrap();
            let e = DirLock::take(&dir).err().unwrap().to_string();
            assert!(e.contains("pid 1"), "{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn progress_lines() {
        let mut r = TrialRow {
            scene: "n10_s3".into(),
            objects: 10,
            seed: 3,
            algorithm: "rc-heuristic".into(),
            success: true,
            failure: None,
            timed_out: false,
            actions: Some(7),
            planning_s: Some(1.0),
            execution_s: Some(1.0),
            wall_s: Some(3.12),
            collisions: Some(0),
            refusals: Some(0),
            moves: Some(3),
            objects_moved: Some(2),
            max_moves_one_object: Some(2),
            map_refusals: Some(0),
        };
        assert_eq!(
            progress_line(12, 300, &r, None),
            "[12/300] n10_s3 rc-heuristic: success, 7 actions, 3 moves, 3.1 s"
        );
        r.success = false;
        r.failure = Some("time limit".into());
        assert_eq!(
            progress_line(12, 300, &r, Some(Duration::from_secs(3700))),
            "[12/300] n10_s3 rc-heuristic: failed (time limit), 7 actions, 3 moves, 3.1 s  (ETA 1h02m)"
        );
    }
}
