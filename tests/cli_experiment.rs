//! `rummage experiment`, run as a user would: a tiny protocol through the
//! real services (two trials at once), its CSV, summary and plots, then the
//! same command again, which must resume and run nothing.

use std::path::Path;
use std::process::{Command, Output};

const COLUMNS: &str = "scene,objects,seed,algorithm,success,failure,timed_out,actions,planning_s,execution_s,wall_s,collisions,refusals,moves,objects_moved,max_moves_one_object,map_refusals";

fn experiment(dir: &Path, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rummage"))
        .args([
            "experiment",
            "--objects",
            "3",
            "--scenes",
            "1",
            "--algorithms",
            "rc-heuristic,random,clairvoyant",
            "--time-limit",
            "60",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(dir)
        .args(extra)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap()
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path)
        .map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n") && b.len() > 1000)
        .unwrap_or(false)
}

#[test]
fn experiment_writes_results_summary_and_plots_and_resumes() {
    let dir = std::env::temp_dir().join(format!("rummage-experiment-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);

    let out = experiment(&dir, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    assert!(dir.join("scenes/n3_s0.json").exists(), "{stderr}");

    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(COLUMNS));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    let mut algorithms: Vec<&str> = rows.iter().map(|r| r[3]).collect();
    algorithms.sort();
    assert_eq!(
        algorithms,
        ["clairvoyant", "random", "rc-heuristic"],
        "{csv}"
    );
    for r in &rows {
        // No commas in these failure reasons, so a plain split is exact.
        assert_eq!(r.len(), 17, "{csv}");
        assert_eq!(&r[..3], ["n3_s0", "3", "0"], "{csv}");
        assert!(["true", "false"].contains(&r[4]), "{csv}");
        // Every trial ran to a report (no crash, no kill): numbers present.
        assert!(
            !r[5].starts_with("crashed") && !r[5].starts_with("killed"),
            "{csv}\n{stderr}"
        );
        assert!(r[7].parse::<u64>().is_ok(), "actions: {csv}");
        assert!(r[10].parse::<f64>().is_ok(), "wall_s: {csv}");
        assert_eq!(r[11], "0", "collisions: {csv}");
        let moves: u64 = r[13].parse().expect("moves");
        let objects_moved: u64 = r[14].parse().expect("objects_moved");
        let max_one: u64 = r[15].parse().expect("max_moves_one_object");
        assert!(objects_moved <= moves && max_one <= moves, "{csv}");
        // The map pre-flight refused nothing the planner planned.
        assert_eq!(r[16], "0", "map_refusals: {csv}\n{stderr}");
        assert!(
            moves <= r[7].parse::<u64>().unwrap(),
            "moves ≤ actions: {csv}"
        );
    }
    // One progress line per trial.
    assert_eq!(stderr.matches("] n3_s0 ").count(), 3, "{stderr}");

    let summary = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(
        summary.contains("| objects | rc-heuristic | random | clairvoyant |"),
        "{summary}"
    );
    assert!(summary.contains("## Moves per success"), "{summary}");
    // The ratio needs rc-heuristic and clairvoyant both to succeed.
    let both = ["rc-heuristic", "clairvoyant"]
        .iter()
        .all(|a| rows.iter().any(|r| r[3] == *a && r[4] == "true"));
    assert_eq!(
        summary.contains("rc-heuristic moves ÷ clairvoyant moves"),
        both,
        "{summary}"
    );
    assert!(summary.contains("## Time-outs"), "{summary}");
    assert!(
        summary.contains("rummage experiment --objects 3"),
        "{summary}"
    );
    for png in [
        "success_rate.png",
        "timeouts.png",
        "actions.png",
        "planning_time.png",
        "moves.png",
    ] {
        assert!(is_png(&dir.join(png)), "{png} is not a PNG");
    }
    assert!(dir.join("logs/n3_s0_random.log").exists());

    // Again: both trials are in results.csv, so nothing runs.
    let again = experiment(&dir, &[]);
    let stderr2 = String::from_utf8_lossy(&again.stderr).into_owned();
    assert!(again.status.success(), "{stderr2}");
    assert!(stderr2.contains("3 already in"), "{stderr2}");
    assert!(
        !stderr2.contains("] n3_s0 "),
        "a trial ran again: {stderr2}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("results.csv")).unwrap(),
        csv
    );
    let summary2 = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(summary2.contains("# run 2 times (resumed)"), "{summary2}");

    // Other settings on the same directory are refused, not mixed.
    let other = experiment(&dir, &["--workers", "1"]);
    assert!(!other.status.success());
    assert!(String::from_utf8_lossy(&other.stderr).contains("--workers 2"));

    // Only the summary and plots, from the CSV.
    std::fs::remove_file(dir.join("summary.md")).unwrap();
    let only = Command::new(env!("CARGO_BIN_EXE_rummage"))
        .args(["experiment", "--summarize-only", "--out"])
        .arg(&dir)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(
        only.status.success(),
        "{}",
        String::from_utf8_lossy(&only.stderr)
    );
    assert!(dir.join("summary.md").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
