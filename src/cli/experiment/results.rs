//! `results.csv`: one row per finished trial, appended and flushed as each
//! trial ends, read back to resume an interrupted experiment.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

/// The columns of `results.csv`, in order.
pub const COLUMNS: [&str; 17] = [
    "scene",
    "objects",
    "seed",
    "algorithm",
    "success",
    "failure",
    "timed_out",
    "actions",
    "planning_s",
    "execution_s",
    "wall_s",
    "collisions",
    "refusals",
    "moves",
    "objects_moved",
    "max_moves_one_object",
    "map_refusals",
];

/// The columns of a `results.csv` written before the move counts: the
/// first 13 of [`COLUMNS`]. Such a file is still read (its rows have no
/// move counts) and is rewritten with every column when a run appends to it.
pub const OLD_COLUMNS: usize = 13;
/// The columns of one written before the map pre-flight's count: the
/// first 16, read and rewritten likewise.
pub const PRE_MAP_COLUMNS: usize = 16;

/// Whether `headers` are an older prefix of [`COLUMNS`].
fn old_header<'a>(headers: impl Iterator<Item = &'a str> + Clone) -> bool {
    [OLD_COLUMNS, PRE_MAP_COLUMNS]
        .iter()
        .any(|&n| headers.clone().eq(COLUMNS[..n].iter().copied()))
}

/// Prefix of the failure reason of a trial whose `rummage up` ended without
/// a report (it crashed, or failed to start the system).
pub const CRASHED: &str = "crashed:";
/// Prefix of the failure reason of a trial killed at the hard wall-clock limit.
pub const KILLED: &str = "killed:";

/// One trial: one algorithm on one scene.
///
/// Numeric fields are empty (`None`) when the trial produced no report.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
pub struct TrialRow {
    /// Scene name, `n{objects}_s{seed}` (its file is `scenes/{scene}.json`).
    pub scene: String,
    /// Objects in the scene, the target included.
    pub objects: usize,
    /// The scene's generator seed (also the planner's seed).
    pub seed: u64,
    /// Algorithm name (`rc-heuristic`, `rc-uniform`, `random`).
    pub algorithm: String,
    /// Target retrieved.
    pub success: bool,
    /// Why not (empty on success).
    pub failure: Option<String>,
    /// The planner stopped at the time limit, or the trial was killed at the
    /// hard wall-clock limit.
    pub timed_out: bool,
    /// Actions executed.
    pub actions: Option<u64>,
    /// Planning time (s).
    pub planning_s: Option<f64>,
    /// Simulated execution time (s).
    pub execution_s: Option<f64>,
    /// Wall-clock time (s): the retrieval's, or the whole process's when it
    /// produced no report.
    pub wall_s: Option<f64>,
    /// Ground-truth collisions the driver detected.
    pub collisions: Option<u64>,
    /// Trajectories the driver refused.
    pub refusals: Option<u64>,
    /// Executed relocations (places and put-backs; the retrieve not counted).
    #[serde(default)]
    pub moves: Option<u64>,
    /// Distinct objects relocated.
    #[serde(default)]
    pub objects_moved: Option<u64>,
    /// The most relocations of any one object.
    #[serde(default)]
    pub max_moves_one_object: Option<u64>,
    /// Of the refusals, the driver's map pre-flight's.
    #[serde(default)]
    pub map_refusals: Option<u64>,
}

impl TrialRow {
    /// The resume key: (scene, algorithm).
    pub fn key(&self) -> (String, String) {
        (self.scene.clone(), self.algorithm.clone())
    }

    /// The trial produced no report: it crashed or was killed (as opposed to
    /// a retrieval that ran and failed).
    pub fn is_error(&self) -> bool {
        self.failure
            .as_deref()
            .is_some_and(|f| f.starts_with(CRASHED) || f.starts_with(KILLED))
    }
}

/// Reads `results.csv`; a missing file is an empty result set.
///
/// Rows that do not parse (e.g. a line cut short when the process was killed
/// mid-write) are skipped with a warning, so their trials run again. When a
/// trial appears more than once (it was rerun with `--retry-errors`), the
/// last row wins. A file with the older 13 or 16 columns ([`OLD_COLUMNS`],
/// [`PRE_MAP_COLUMNS`]) reads with the later counts empty.
pub fn read(path: &Path) -> Result<Vec<TrialRow>> {
    Ok(dedup_last(read_all(path)?))
}

/// Whether a header is the current one or the one before the move counts.
fn known_header(headers: &csv::StringRecord) -> bool {
    headers.iter().eq(COLUMNS.iter().copied()) || old_header(headers.iter())
}

/// Every readable row of `results.csv`, in file order, repeats kept.
fn read_all(path: &Path) -> Result<Vec<TrialRow>> {
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("opening {}", path.display())),
    };
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(file);
    let headers = reader
        .headers()
        .with_context(|| format!("reading {}", path.display()))?
        .clone();
    if headers.is_empty() {
        return Ok(Vec::new());
    }
    anyhow::ensure!(
        known_header(&headers),
        "{} has the columns {:?}, expected {:?}",
        path.display(),
        headers.iter().collect::<Vec<_>>(),
        COLUMNS
    );
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let parsed = rec.map_err(anyhow::Error::from).and_then(|r| {
            anyhow::ensure!(
                r.len() == headers.len(),
                "{} fields, expected {}",
                r.len(),
                headers.len()
            );
            r.deserialize::<TrialRow>(Some(&headers))
                .map_err(Into::into)
        });
        match parsed {
            Ok(row) => rows.push(row),
            Err(e) => tracing::warn!(
                file = %path.display(),
                row = i + 1,
                error = %e,
                "skipping an unreadable row (its trial will run again)"
            ),
        }
    }
    Ok(rows)
}

/// Rewrites a `results.csv` with the older columns with every column
/// (the move counts empty), through a temporary file and a rename.
/// Returns whether it did.
fn upgrade_old_file(path: &Path) -> Result<bool> {
    let first = {
        let file =
            std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(file), &mut line)?;
        line
    };
    if !old_header(first.trim_end().split(',')) {
        return Ok(false);
    }
    let rows = read_all(path)?;
    let tmp = path.with_extension("csv.tmp");
    {
        let mut w =
            csv::Writer::from_path(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        w.write_record(COLUMNS)?;
        for r in &rows {
            w.serialize(r)?;
        }
        w.flush()?;
    }
    std::fs::rename(&tmp, path)?;
    tracing::info!(
        file = %path.display(),
        rows = rows.len(),
        "added the move-count columns to an older results.csv"
    );
    Ok(true)
}

/// Keeps the last row of each (scene, algorithm), in first-appearance order.
pub fn dedup_last(rows: Vec<TrialRow>) -> Vec<TrialRow> {
    let mut index: HashMap<(String, String), usize> = HashMap::new();
    let mut out: Vec<TrialRow> = Vec::new();
    for row in rows {
        match index.get(&row.key()) {
            Some(&i) => out[i] = row,
            None => {
                index.insert(row.key(), out.len());
                out.push(row);
            }
        }
    }
    out
}

/// The keys of trials that need not run again: every recorded trial, except
/// crashed and killed ones when `retry_errors` is set.
pub fn done_keys(rows: &[TrialRow], retry_errors: bool) -> HashSet<(String, String)> {
    rows.iter()
        .filter(|r| !(retry_errors && r.is_error()))
        .map(TrialRow::key)
        .collect()
}

/// Appends rows to `results.csv`, one flushed line per trial.
pub struct Appender {
    writer: csv::Writer<std::fs::File>,
}

impl Appender {
    /// Opens `path` for appending, writing the header if the file is new or
    /// empty, upgrading a file with the older columns, and ending a line cut
    /// short by an earlier kill so the next row starts on its own line.
    pub fn open(path: &Path) -> Result<Appender> {
        if path.exists() {
            upgrade_old_file(path)?;
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        let len = file.metadata()?.len();
        if len == 0 {
            let mut w = csv::Writer::from_writer(&mut file);
            w.write_record(COLUMNS)?;
            w.flush()?;
        } else {
            let mut last = [0u8];
            file.seek(SeekFrom::Start(len - 1))?;
            file.read_exact(&mut last)?;
            if last[0] != b'\n' {
                file.write_all(b"\n")?;
            }
        }
        let writer = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(file);
        Ok(Appender { writer })
    }

    /// Appends one row and flushes it to the file.
    pub fn append(&mut self, row: &TrialRow) -> Result<()> {
        self.writer.serialize(row)?;
        self.writer.flush()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn row(scene: &str, alg: &str, success: bool) -> TrialRow {
        TrialRow {
            scene: scene.into(),
            objects: 6,
            seed: 3,
            algorithm: alg.into(),
            success,
            failure: (!success).then(|| "no placement, for \"wall\", anywhere".into()),
            timed_out: false,
            actions: Some(7),
            planning_s: Some(1.25),
            execution_s: Some(30.5),
            wall_s: Some(3.125),
            collisions: Some(0),
            refusals: Some(1),
            moves: Some(4),
            objects_moved: Some(3),
            max_moves_one_object: Some(2),
            map_refusals: Some(0),
        }
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("rummage-results-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d.join("results.csv")
    }

    #[test]
    fn csv_round_trip_with_commas_quotes_newlines_and_empty_fields() {
        let path = tmp("roundtrip");
        let mut crashed = row("n6_s4", "random", false);
        crashed.failure = Some("crashed: exit status 1; stderr: a, \"b\"\nc".into());
        crashed.actions = None;
        crashed.planning_s = None;
        crashed.wall_s = Some(0.5);
        crashed.moves = None;
        crashed.objects_moved = None;
        crashed.max_moves_one_object = None;
        let rows = vec![
            row("n6_s3", "rc-heuristic", true),
            row("n6_s3", "random", false),
            crashed,
        ];
        {
            let mut a = Appender::open(&path).unwrap();
            for r in &rows {
                a.append(r).unwrap();
            }
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(
            "scene,objects,seed,algorithm,success,failure,timed_out,actions,planning_s,execution_s,wall_s,collisions,refusals,moves,objects_moved,max_moves_one_object,map_refusals\n"
        ));
        assert!(text.contains(",true,,false,7,"), "{text}");
        assert!(text.contains(",0,1,4,3,2,0\n"), "{text}");
        assert!(text.contains(",0.5,0,1,,,,0\n"), "{text}");
        assert_eq!(read(&path).unwrap(), rows);
        // Appending again adds no second header.
        Appender::open(&path).unwrap().append(&rows[0]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.matches("scene,objects").count(), 1);
        // …and the repeated trial keeps one (the last) row.
        assert_eq!(read(&path).unwrap().len(), 3);
    }

    #[test]
    fn a_line_cut_short_is_skipped_and_the_next_row_starts_afresh() {
        let path = tmp("cut");
        {
            let mut a = Appender::open(&path).unwrap();
            a.append(&row("n6_s3", "rc-heuristic", true)).unwrap();
        }
        // A kill in the middle of writing a row.
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(b"n6_s3,6,3,rand").unwrap();
        drop(f);
        let got = read(&path).unwrap();
        assert_eq!(got.len(), 1);
        Appender::open(&path)
            .unwrap()
            .append(&row("n6_s4", "random", true))
            .unwrap();
        let got = read(&path).unwrap();
        assert_eq!(
            got.iter().map(TrialRow::key).collect::<Vec<_>>(),
            vec![
                ("n6_s3".to_string(), "rc-heuristic".to_string()),
                ("n6_s4".to_string(), "random".to_string())
            ]
        );
    }

    #[test]
    fn an_old_file_without_move_counts_is_read_and_upgraded_on_append() {
        let path = tmp("old");
        let old_header = COLUMNS[..OLD_COLUMNS].join(",");
        std::fs::write(
            &path,
            format!(
                "{old_header}\n\
                 n6_s3,6,3,rc-heuristic,true,,false,7,1.25,30.5,3.125,0,1\n\
                 n6_s3,6,3,random,false,time limit,true,9,1,2,3,0,0\n"
            ),
        )
        .unwrap();
        let old = read(&path).unwrap();
        assert_eq!(old.len(), 2);
        let mut first = row("n6_s3", "rc-heuristic", true);
        first.moves = None;
        first.objects_moved = None;
        first.max_moves_one_object = None;
        first.map_refusals = None;
        assert_eq!(old[0], first);
        assert!(old[1].timed_out && old[1].moves.is_none());

        // Resuming appends a row with move counts: the file gains the columns.
        Appender::open(&path)
            .unwrap()
            .append(&row("n6_s4", "random", true))
            .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(&(COLUMNS.join(",") + "\n")), "{text}");
        let got = read(&path).unwrap();
        assert_eq!(got.len(), 3);
        assert_eq!(&got[..2], &old[..]);
        assert_eq!(got[2], row("n6_s4", "random", true));
    }

    #[test]
    fn missing_file_is_empty_and_a_foreign_header_is_refused() {
        let path = tmp("missing");
        assert!(read(&path).unwrap().is_empty());
        std::fs::write(&path, "a,b\n1,2\n").unwrap();
        assert!(read(&path).is_err());
    }

    #[test]
    fn resume_skips_recorded_trials_and_optionally_retries_errors() {
        let ok = row("n6_s3", "rc-heuristic", true);
        let failed = row("n6_s3", "random", false);
        let mut crashed = row("n6_s4", "random", false);
        crashed.failure = Some(format!("{CRASHED} killed by signal 9"));
        let mut killed = row("n6_s5", "random", false);
        killed.failure = Some(format!("{KILLED} no report after 120 s"));
        let rows = vec![ok.clone(), failed.clone(), crashed.clone(), killed.clone()];
        let all = done_keys(&rows, false);
        assert_eq!(all.len(), 4);
        let retry = done_keys(&rows, true);
        assert!(retry.contains(&ok.key()) && retry.contains(&failed.key()));
        assert!(!retry.contains(&crashed.key()) && !retry.contains(&killed.key()));
        assert!(!failed.is_error() && crashed.is_error() && killed.is_error());
    }

    #[test]
    fn dedup_keeps_the_last_row_in_first_order() {
        let a = row("n6_s3", "random", false);
        let b = row("n6_s4", "random", true);
        let a2 = row("n6_s3", "random", true);
        assert_eq!(dedup_last(vec![a, b.clone(), a2.clone()]), vec![a2, b]);
    }
}
