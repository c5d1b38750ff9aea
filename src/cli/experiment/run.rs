//! Scenes and trials: each trial is one `rummage up` child process, whose
//! JSON report (or whose crash) becomes one [`TrialRow`].

use super::results::{TrialRow, CRASHED, KILLED};
use crate::cli::algorithm::EvalAlgorithm;
use anyhow::{Context, Result};
use rayon::prelude::*;
use rummage_sim::{generate, GenerateOptions, Scene};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};
use tokio::io::AsyncReadExt;

/// One scene of the experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// `n{objects}_s{seed}`.
    pub name: String,
    /// Objects, the target included.
    pub objects: usize,
    /// Generator seed (also the planner's seed in every trial on it).
    pub seed: u64,
    /// The scene file, `DIR/scenes/{name}.json`.
    pub path: PathBuf,
}

impl SceneSpec {
    /// The scene of `objects` objects and generator seed `seed` under `dir`.
    pub fn new(dir: &Path, objects: usize, seed: u64) -> SceneSpec {
        let name = format!("n{objects}_s{seed}");
        SceneSpec {
            path: dir.join("scenes").join(format!("{name}.json")),
            name,
            objects,
            seed,
        }
    }
}

/// The experiment's scenes: for each object count `n` and each
/// `i in 0..scenes`, the scene of `n` objects with generator seed
/// `base_seed + i`.
pub fn scene_specs(dir: &Path, objects: &[usize], scenes: usize, base_seed: u64) -> Vec<SceneSpec> {
    let mut out = Vec::new();
    for &n in objects {
        for i in 0..scenes as u64 {
            out.push(SceneSpec::new(dir, n, base_seed + i));
        }
    }
    out
}

/// Makes sure every scene file exists: an existing file is reused (after
/// checking it loads and has the right object count), a missing one is
/// generated with the paper-protocol generator (`rummage scene generate`),
/// several at once. Returns how many were generated.
pub fn ensure_scenes(specs: &[SceneSpec]) -> Result<usize> {
    let missing: Vec<&SceneSpec> = specs.iter().filter(|s| !s.path.exists()).collect();
    for s in specs.iter().filter(|s| s.path.exists()) {
        let scene =
            Scene::load(&s.path).with_context(|| format!("reading {}", s.path.display()))?;
        anyhow::ensure!(
            scene.objects.len() == s.objects,
            "{} has {} objects, expected {}",
            s.path.display(),
            scene.objects.len(),
            s.objects
        );
    }
    if let Some(parent) = specs.first().and_then(|s| s.path.parent()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    missing.par_iter().try_for_each(|s| -> Result<()> {
        let scene = generate(&GenerateOptions {
            objects: s.objects,
            seed: s.seed,
            ..Default::default()
        })
        .with_context(|| format!("generating scene {}", s.name))?;
        // Write then rename, so an interrupted run never leaves half a file.
        let tmp = s.path.with_extension("json.tmp");
        scene.save(&tmp)?;
        std::fs::rename(&tmp, &s.path)?;
        Ok(())
    })?;
    Ok(missing.len())
}

/// One trial: an algorithm on a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// The scene.
    pub scene: SceneSpec,
    /// The algorithm (`clairvoyant` included).
    pub algorithm: EvalAlgorithm,
}

impl Trial {
    /// The resume key, as in [`TrialRow::key`].
    pub fn key(&self) -> (String, String) {
        (self.scene.name.clone(), self.algorithm.name().to_string())
    }

    /// `n10_s3_rc-heuristic`: the name of its log file and report directory.
    pub fn file_stem(&self) -> String {
        format!("{}_{}", self.scene.name, self.algorithm.name())
    }
}

/// How every trial's `rummage up` runs.
#[derive(Debug, Clone)]
pub struct TrialSettings {
    /// The `rummage` executable.
    pub exe: PathBuf,
    /// `--time-limit` of each retrieval (s).
    pub time_limit: f64,
    /// `--workers`: motion-planner workers per trial.
    pub workers: usize,
    /// `--config` passed through.
    pub config: Option<PathBuf>,
    /// `--place-region` passed through.
    pub place_region: Option<rummage_task_planner::PlaceRegion>,
    /// A trial still running after this long is killed and recorded as such.
    pub hard_limit: Duration,
    /// Each trial's stderr goes to `{logs}/{trial}.log`.
    pub logs: PathBuf,
    /// When set, each trial writes `rummage up --report {reports}/{trial}`.
    pub reports: Option<PathBuf>,
}

/// The subset of `rummage up --json`'s report that a row needs.
#[derive(Deserialize, Debug)]
struct UpReport {
    success: bool,
    actions: u64,
    planning_s: f64,
    execution_s: f64,
    wall_s: f64,
    collisions: u64,
    refusals: u64,
    failure: Option<String>,
    timed_out: bool,
    /// Absent from the reports of a `rummage up` older than the move counts.
    #[serde(default)]
    moves: Option<u64>,
    #[serde(default)]
    objects_moved: Option<u64>,
    #[serde(default)]
    max_moves_one_object: Option<u64>,
    /// Absent from the reports of a `rummage up` without a map pre-flight.
    #[serde(default)]
    map_refusals: Option<u64>,
}

/// How a trial's process ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ended {
    /// It exited (status as printed, e.g. `exit status: 1`, `signal: 9 (SIGKILL)`).
    Exited {
        /// The exit status, as text.
        status: String,
        /// Exited with status 0.
        success: bool,
    },
    /// Killed at the hard wall-clock limit.
    Killed {
        /// The limit (s).
        after_s: f64,
    },
    /// Could not be started or waited for.
    NotStarted(String),
}

/// The failure reason `rummage up` gives when the planner stopped at its
/// time limit.
const PLANNER_TIME_LIMIT: &str = "time limit";

/// Turns a finished trial into its row: from the JSON report on the last
/// non-empty stdout line when there is one (whatever the exit status:
/// `rummage up` exits 1 whenever the target is not retrieved), otherwise a
/// failure that says how the process ended and what its stderr said last.
pub fn row_from_outcome(
    trial: &Trial,
    ended: &Ended,
    stdout: &str,
    stderr_tail: &str,
    wall_s: f64,
) -> TrialRow {
    let mut row = TrialRow {
        scene: trial.scene.name.clone(),
        objects: trial.scene.objects,
        seed: trial.scene.seed,
        algorithm: trial.algorithm.name().to_string(),
        success: false,
        failure: None,
        timed_out: false,
        actions: None,
        planning_s: None,
        execution_s: None,
        wall_s: Some(round3(wall_s)),
        collisions: None,
        refusals: None,
        moves: None,
        objects_moved: None,
        max_moves_one_object: None,
        map_refusals: None,
    };
    let report = stdout
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .and_then(|l| serde_json::from_str::<UpReport>(l).ok());
    let tail = if stderr_tail.is_empty() {
        String::new()
    } else {
        format!("; stderr: {stderr_tail}")
    };
    match (ended, report) {
        (Ended::Killed { after_s }, _) => {
            row.timed_out = true;
            row.failure = Some(format!(
                "{KILLED} no report after {after_s:.0} s (hard wall-clock limit){tail}"
            ));
        }
        (_, Some(r)) => {
            row.success = r.success;
            row.timed_out = r.timed_out || r.failure.as_deref() == Some(PLANNER_TIME_LIMIT);
            row.failure = if r.success {
                None
            } else {
                Some(one_line(
                    r.failure.as_deref().unwrap_or("target not retrieved"),
                ))
            };
            row.actions = Some(r.actions);
            row.planning_s = Some(round3(r.planning_s));
            row.execution_s = Some(round3(r.execution_s));
            row.wall_s = Some(round3(r.wall_s));
            row.collisions = Some(r.collisions);
            row.refusals = Some(r.refusals);
            row.moves = r.moves;
            row.objects_moved = r.objects_moved;
            row.max_moves_one_object = r.max_moves_one_object;
            row.map_refusals = r.map_refusals;
        }
        (Ended::Exited { status, .. }, None) => {
            row.failure = Some(format!("{CRASHED} {status}, no report{tail}"));
        }
        (Ended::NotStarted(e), None) => {
            row.failure = Some(format!("{CRASHED} not started: {}", one_line(e)));
        }
    }
    row
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

/// Newlines become ` | ` (a CSV cell stays one line).
fn one_line(s: &str) -> String {
    s.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" | ")
}

/// Removes ANSI escape sequences (`ESC [ … letter`).
fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars().peekable();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            if chars.peek() == Some(&'[') {
                chars.next();
                for c in chars.by_ref() {
                    if c.is_ascii_alphabetic() {
                        break;
                    }
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The last `lines` non-empty lines of a log, on one line, at most
/// `max_chars` characters (the end kept).
pub fn tail_of(text: &str, lines: usize, max_chars: usize) -> String {
    let clean = strip_ansi(text);
    let mut last: Vec<&str> = clean
        .lines()
        .rev()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .take(lines)
        .collect();
    last.reverse();
    let joined = last.join(" | ");
    let n = joined.chars().count();
    if n > max_chars {
        let skip = n - max_chars;
        format!("…{}", joined.chars().skip(skip).collect::<String>())
    } else {
        joined
    }
}

/// Reads at most the last 16 kB of a file (lossily as UTF-8).
fn read_tail(path: &Path) -> String {
    let Ok(bytes) = std::fs::read(path) else {
        return String::new();
    };
    let start = bytes.len().saturating_sub(16 * 1024);
    String::from_utf8_lossy(&bytes[start..]).into_owned()
}

/// Runs one trial as `rummage up --scene … --algorithm … --json` in its own
/// process group (so a Ctrl-C meant for the experiment reaches only the
/// experiment, which then kills its trials rather than record them), its
/// stderr in the trial's log file, killed at the hard limit. Never fails:
/// whatever happens becomes the row.
pub async fn run_trial(trial: &Trial, s: &TrialSettings) -> TrialRow {
    let start = Instant::now();
    let log_path = s.logs.join(format!("{}.log", trial.file_stem()));
    let (ended, stdout) = match spawn_and_wait(trial, s, &log_path).await {
        Ok(x) => x,
        Err(e) => (Ended::NotStarted(format!("{e:#}")), String::new()),
    };
    // A killed trial's last lines are only its progress: keep fewer.
    let tail = match ended {
        Ended::Killed { .. } => tail_of(&read_tail(&log_path), 1, 200),
        _ => tail_of(&read_tail(&log_path), 4, 600),
    };
    row_from_outcome(trial, &ended, &stdout, &tail, start.elapsed().as_secs_f64())
}

async fn spawn_and_wait(
    trial: &Trial,
    s: &TrialSettings,
    log_path: &Path,
) -> Result<(Ended, String)> {
    let log = std::fs::File::create(log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    let mut cmd = tokio::process::Command::new(&s.exe);
    cmd.arg("up")
        .arg("--scene")
        .arg(&trial.scene.path)
        .args(["--algorithm", trial.algorithm.name()])
        .args(["--time-limit", &s.time_limit.to_string()])
        .args(["--workers", &s.workers.to_string()])
        .args(["--planner-seed", &trial.scene.seed.to_string()])
        .arg("--json");
    if let Some(c) = &s.config {
        cmd.arg("--config").arg(c);
    }
    if let Some(r) = &s.place_region {
        cmd.args(["--place-region", &r.to_string()]);
    }
    if let Some(r) = &s.reports {
        cmd.arg("--report").arg(r.join(trial.file_stem()));
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log))
        .env("NO_COLOR", "1")
        .kill_on_drop(true);
    #[cfg(unix)]
    cmd.process_group(0);
    let mut child = cmd
        .spawn()
        .with_context(|| format!("starting {}", s.exe.display()))?;
    let mut out = child.stdout.take().context("no stdout pipe")?;
    let reader = tokio::spawn(async move {
        let mut buf = Vec::new();
        let _ = out.read_to_end(&mut buf).await;
        String::from_utf8_lossy(&buf).into_owned()
    });
    let ended = match tokio::time::timeout(s.hard_limit, child.wait()).await {
        Ok(Ok(status)) => Ended::Exited {
            status: status.to_string(),
            success: status.success(),
        },
        Ok(Err(e)) => Ended::NotStarted(format!("waiting for the process: {e}")),
        Err(_) => {
            let _ = child.kill().await;
            Ended::Killed {
                after_s: s.hard_limit.as_secs_f64(),
            }
        }
    };
    let stdout = tokio::time::timeout(Duration::from_secs(10), reader)
        .await
        .ok()
        .and_then(Result::ok)
        .unwrap_or_default();
    Ok((ended, stdout))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial() -> Trial {
        Trial {
            scene: SceneSpec::new(Path::new("/x"), 10, 3),
            algorithm: rummage_msgs::task::Algorithm::RcUniform.into(),
        }
    }

    const REPORT_OK: &str = r#"{"success":true,"algorithm":"rc-uniform","objects":10,"actions":7,"moves":5,"objects_moved":3,"max_moves_one_object":2,"planning_s":1.23456,"execution_s":40.0,"wall_s":3.1,"collisions":0,"refusals":0,"failure":null,"timed_out":false,"seed":0,"workers":2,"malformed":0,"state":null}"#;

    #[test]
    fn scene_names_paths_and_seeds() {
        let t = trial();
        assert_eq!(t.scene.name, "n10_s3");
        assert_eq!(t.scene.path, Path::new("/x/scenes/n10_s3.json"));
        assert_eq!(t.file_stem(), "n10_s3_rc-uniform");
        let specs = scene_specs(Path::new("/d"), &[6, 8], 3, 100);
        let names: Vec<_> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            ["n6_s100", "n6_s101", "n6_s102", "n8_s100", "n8_s101", "n8_s102"]
        );
    }

    #[test]
    fn a_report_becomes_the_row_whatever_the_exit_status() {
        let stdout = format!("some line\n{REPORT_OK}\n\n");
        let ended = Ended::Exited {
            status: "exit status: 0".into(),
            success: true,
        };
        let r = row_from_outcome(&trial(), &ended, &stdout, "", 9.0);
        assert!(r.success && !r.timed_out && r.failure.is_none());
        assert_eq!(r.actions, Some(7));
        assert_eq!(
            (r.moves, r.objects_moved, r.max_moves_one_object),
            (Some(5), Some(3), Some(2))
        );
        assert_eq!(r.planning_s, Some(1.235));
        assert_eq!(r.wall_s, Some(3.1));
        assert_eq!(
            (r.scene.as_str(), r.algorithm.as_str(), r.objects, r.seed),
            ("n10_s3", "rc-uniform", 10, 3)
        );

        let failed = REPORT_OK
            .replace(r#""success":true"#, r#""success":false"#)
            .replace(r#""failure":null"#, r#""failure":"time limit""#);
        let ended = Ended::Exited {
            status: "exit status: 1".into(),
            success: false,
        };
        let r = row_from_outcome(&trial(), &ended, &failed, "tail", 9.0);
        assert!(!r.success && r.timed_out && !r.is_error());
        assert_eq!(r.failure.as_deref(), Some("time limit"));

        let other = failed.replace("time limit", "no placement\\nfor wall");
        let r = row_from_outcome(&trial(), &ended, &other, "", 9.0);
        assert!(!r.timed_out);
        assert_eq!(r.failure.as_deref(), Some("no placement | for wall"));
    }

    #[test]
    fn crashes_and_kills_are_recorded_with_their_reason() {
        let ended = Ended::Exited {
            status: "signal: 11 (SIGSEGV)".into(),
            success: false,
        };
        let r = row_from_outcome(&trial(), &ended, "garbage\n", "thread panicked | boom", 2.5);
        assert!(!r.success && !r.timed_out && r.is_error());
        let f = r.failure.unwrap();
        assert!(
            f.starts_with(CRASHED) && f.contains("SIGSEGV") && f.contains("boom"),
            "{f}"
        );
        assert_eq!((r.actions, r.wall_s), (None, Some(2.5)));

        let r = row_from_outcome(
            &trial(),
            &Ended::Killed { after_s: 120.0 },
            REPORT_OK,
            "",
            120.0,
        );
        assert!(!r.success && r.timed_out && r.is_error());
        assert!(r.failure.unwrap().contains("after 120 s"));

        let r = row_from_outcome(
            &trial(),
            &Ended::NotStarted("no such file".into()),
            "",
            "",
            0.0,
        );
        assert!(r.is_error() && r.failure.unwrap().contains("no such file"));
    }

    #[test]
    fn stderr_tail_is_short_clean_and_one_line() {
        let log = "\u{1b}[2mINFO\u{1b}[0m starting\n\nline a\nline b\nerror: only 1 of 2 workers\n";
        assert_eq!(tail_of(log, 2, 100), "line b | error: only 1 of 2 workers");
        assert_eq!(
            tail_of(log, 9, 100),
            "INFO starting | line a | line b | error: only 1 of 2 workers"
        );
        assert_eq!(tail_of("abcdef", 1, 3), "…def");
    }
}
