//! `rummage up`, run as a user would: the whole system, one retrieval, a
//! report; the target prior flags (`--near/--region/--behind`),
//! `--algorithm clairvoyant` and the move counts.

use rummage_msgs::task::{MoveCounts, PlannerState, PriorRegion, TargetPrior};
use std::process::{Command, Output};

/// A finished `rummage up`.
struct Up {
    /// Exit status 0.
    ok: bool,
    /// Its JSON line.
    line: serde_json::Value,
    /// Its report.json.
    report: serde_json::Value,
    /// Its stderr.
    stderr: String,
}

fn rummage(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rummage"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap()
}

fn up(extra: &[&str]) -> (bool, serde_json::Value, String) {
    let u = up_scene(6, 4, extra);
    (u.ok, u.line, u.stderr)
}

/// `rummage up` on the generated scene (`objects`, `seed`) with a report,
/// which holds camera frames.
fn up_scene(objects: u32, seed: u32, extra: &[&str]) -> Up {
    let dir = std::env::temp_dir().join(format!(
        "rummage-up-test-{}-{objects}-{seed}-{}",
        std::process::id(),
        extra.join("_").replace(['/', ','], "_")
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let (objects, seed) = (objects.to_string(), seed.to_string());
    let d = dir.to_string_lossy().into_owned();
    let mut args = vec![
        "up",
        "--objects",
        &objects,
        "--seed",
        &seed,
        "--time-limit",
        "900",
        "--json",
        "--report",
        &d,
    ];
    args.extend_from_slice(extra);
    let out = rummage(&args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let stdout = String::from_utf8(out.stdout).unwrap();
    let last = stdout.lines().last().unwrap_or_default().to_string();
    let line: serde_json::Value =
        serde_json::from_str(&last).unwrap_or_else(|e| panic!("{e}: {last}\n{stderr}"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert!(std::fs::read_dir(&dir).unwrap().any(|e| e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with("frame_")));
    let _ = std::fs::remove_dir_all(&dir);
    Up {
        ok: out.status.success(),
        line,
        report,
        stderr,
    }
}

fn check(ok: bool, v: &serde_json::Value, stderr: &str) {
    for k in [
        "success",
        "algorithm",
        "objects",
        "actions",
        "planning_s",
        "execution_s",
        "wall_s",
        "collisions",
        "refusals",
        "map_refusals",
        "failure",
    ] {
        assert!(v.get(k).is_some(), "report lacks `{k}`: {v}");
    }
    assert_eq!(v["objects"], 6);
    assert_eq!(v["algorithm"], "rc-heuristic");
    assert_eq!(v["collisions"], 0, "{stderr}");
    assert_eq!(v["refusals"], 0, "{stderr}");
    assert_eq!(v["map_refusals"], 0, "{stderr}");
    // This scene's target is hidden: it takes several picks and places
    // before the retrieval (the time limit counts simulated execution).
    assert_eq!(v["success"], true, "not retrieved: {v}\n{stderr}");
    assert!(v["actions"].as_u64().unwrap_or(0) >= 2, "{v}");
    assert!(v["failure"].is_null(), "{v}");
    // Exit status 0 exactly when the target was retrieved.
    assert!(ok);
}

#[test]
fn up_in_one_process() {
    let (ok, v, err) = up(&[]);
    check(ok, &v, &err);
}

#[test]
fn up_with_every_service_its_own_process() {
    let (ok, v, err) = up(&["--processes"]);
    check(ok, &v, &err);
}

/// Every algorithm retrieves the target of a fixed six-object and a fixed
/// ten-object scene (scenes every algorithm solved with a margin in the
/// measured runs: at 10 objects seed 10, in 4, 11 and 7 moves), with no
/// collision and no refusal.
#[test]
fn every_algorithm_retrieves_on_fixed_6_and_10_object_scenes() {
    for (objects, seed) in [(6, 4), (10, 10)] {
        for alg in ["rc-heuristic", "rc-uniform", "random"] {
            let Up {
                ok,
                line: v,
                stderr: err,
                ..
            } = up_scene(objects, seed, &["--algorithm", alg]);
            let what = format!("{objects} objects, seed {seed}, {alg}");
            assert_eq!(v["algorithm"], alg, "{what}");
            assert_eq!(v["objects"], objects, "{what}");
            assert_eq!(v["collisions"], 0, "{what}: {err}");
            assert_eq!(v["refusals"], 0, "{what}: {err}");
            assert_eq!(v["success"], true, "{what}: not retrieved: {v}");
            assert!(ok, "{what}: exit status");
        }
    }
}

/// The scene of the prior tests.
const OBJECTS: usize = 6;
const SEED: u64 = 4;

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
    let Up {
        line,
        report,
        stderr: err,
        ..
    } = up_scene(
        OBJECTS as u32,
        SEED as u32,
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
    let Up {
        line,
        report,
        stderr: err,
        ..
    } = up_scene(OBJECTS as u32, SEED as u32, &["--algorithm", "clairvoyant"]);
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
