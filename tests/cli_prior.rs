//! The target prior and the move counts from the command line: `rummage up
//! --near/--region/--behind`, `--algorithm clairvoyant`, and the flags'
//! errors, run as a user would.

use rummage_msgs::task::{MoveCounts, PlannerState, PriorRegion, TargetPrior};
use std::path::PathBuf;
use std::process::{Command, Output};

const OBJECTS: usize = 6;
const SEED: u64 = 4;

fn rummage(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rummage"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap()
}

/// `rummage up` on the fixed six-object scene with a report; returns the
/// JSON line, report.json and stderr.
fn up(name: &str, extra: &[&str]) -> (serde_json::Value, serde_json::Value, String) {
    let dir: PathBuf =
        std::env::temp_dir().join(format!("rummage-prior-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (objects, seed) = (OBJECTS.to_string(), SEED.to_string());
    let mut args = vec![
        "up",
        "--objects",
        &objects,
        "--seed",
        &seed,
        "--time-limit",
        "240",
        "--json",
        "--report",
    ];
    let d = dir.to_string_lossy().into_owned();
    args.push(&d);
    args.extend_from_slice(extra);
    let out = rummage(&args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let last = stdout.lines().last().unwrap_or_default();
    let line: serde_json::Value =
        serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {last}\n{stderr}"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (line, report, stderr)
}

/// The final planner state of a report, and the checks every report passes:
/// the move counts of the JSON line and of report.json are those of the
/// state's action log.
fn checked_state(line: &serde_json::Value, report: &serde_json::Value) -> PlannerState {
    let state: PlannerState = serde_json::from_value(report["state"].clone()).unwrap();
    let counts = MoveCounts::of(&state.actions);
    for v in [line, report] {
        assert_eq!(v["moves"], counts.moves, "{v}");
        assert_eq!(v["objects_moved"], counts.objects_moved, "{v}");
        assert_eq!(
            v["max_moves_one_object"], counts.max_moves_one_object,
            "{v}"
        );
    }
    // The hidden target takes relocations before the retrieve.
    assert!(counts.moves >= 1, "{line}");
    assert_eq!(line["collisions"], 0, "{line}");
    state
}

#[test]
fn up_sends_the_flags_prior_and_reports_the_moves() {
    let (line, report, err) = up(
        "flags",
        &[
            "--near",
            "0.8,0.05",
            "--region=-0.1,0.2,0.3,0.4",
            "--behind",
            "2",
        ],
    );
    let state = checked_state(&line, &report);
    assert_eq!(line["success"], true, "{line}\n{err}");
    assert_eq!(line["algorithm"], "rc-heuristic");
    assert_eq!(
        state.prior,
        Some(TargetPrior {
            regions: vec![
                PriorRegion::Disc {
                    centre: [0.8, 0.05],
                    radius: 0.05,
                    weight: 1.0
                },
                PriorRegion::Box {
                    min: [-0.1, 0.2],
                    max: [0.3, 0.4],
                    weight: 1.0
                },
                PriorRegion::Behind {
                    object: rummage_msgs::ObjectId(2),
                    weight: 1.0
                },
            ]
        })
    );
}

#[test]
fn clairvoyant_is_rc_heuristic_with_the_true_position_as_its_prior() {
    let scene = rummage_sim::generate(&rummage_sim::GenerateOptions {
        objects: OBJECTS,
        seed: SEED,
        ..Default::default()
    })
    .unwrap();
    let [x, y, _] = scene.object(scene.target).unwrap().pose.position;
    let (line, report, err) = up("clairvoyant", &["--algorithm", "clairvoyant"]);
    let state = checked_state(&line, &report);
    assert_eq!(line["success"], true, "{line}\n{err}");
    assert_eq!(line["algorithm"], "clairvoyant");
    assert_eq!(report["algorithm"], "clairvoyant");
    assert_eq!(state.algorithm.name(), "rc-heuristic");
    assert_eq!(state.prior, Some(TargetPrior::near(x, y, 0.03)));
}

#[test]
fn malformed_prior_flags_are_errors_naming_the_flag() {
    for (flag, value) in [
        ("--near", "0.8"),
        ("--near", "0.8,0.1,-0.05"),
        ("--region", "0.3,0.2,0.1,0.4"),
        ("--behind", "o2"),
    ] {
        for cmd in ["up", "retrieve"] {
            let arg = format!("{flag}={value}");
            let args: Vec<&str> = if cmd == "up" {
                vec!["up", &arg]
            } else {
                vec!["retrieve", "target", &arg]
            };
            let out = rummage(&args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd} {arg}: {stderr}");
            assert!(stderr.contains(flag), "{cmd} {arg}: {stderr}");
        }
    }
    // The yardstick's prior does not combine with the user's.
    let out = rummage(&["up", "--algorithm", "clairvoyant", "--near", "0.8,0.05"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("clairvoyant") && stderr.contains("--near"),
        "{stderr}"
    );
}
