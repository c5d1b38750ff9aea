//! `rummage up`, run as a user would: the whole system, one retrieval, a report.

use std::process::Command;

fn up(extra: &[&str]) -> (bool, serde_json::Value, String) {
    up_scene(6, 4, extra)
}

/// `rummage up` on the generated scene (`objects`, `seed`) with a report.
fn up_scene(objects: u32, seed: u32, extra: &[&str]) -> (bool, serde_json::Value, String) {
    let dir = std::env::temp_dir().join(format!(
        "rummage-up-test-{}-{objects}-{seed}-{}",
        std::process::id(),
        extra.join("_")
    ));
    let (objects, seed) = (objects.to_string(), seed.to_string());
    let out = Command::new(env!("CARGO_BIN_EXE_rummage"))
        .args([
            "up",
            "--objects",
            &objects,
            "--seed",
            &seed,
            "--time-limit",
            "240",
            "--json",
            "--report",
        ])
        .arg(&dir)
        .args(extra)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    let last = stdout.lines().last().unwrap_or_default().to_string();
    let v: serde_json::Value = serde_json::from_str(&last)
        .unwrap_or_else(|e| panic!("{e}: {last}\n{}", String::from_utf8_lossy(&out.stderr)));
    assert!(dir.join("report.json").exists());
    assert!(std::fs::read_dir(&dir).unwrap().any(|e| e
        .unwrap()
        .file_name()
        .to_string_lossy()
        .starts_with("frame_")));
    (
        out.status.success(),
        v,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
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
        "failure",
    ] {
        assert!(v.get(k).is_some(), "report lacks `{k}`: {v}");
    }
    assert_eq!(v["objects"], 6);
    assert_eq!(v["algorithm"], "rc-heuristic");
    assert_eq!(v["collisions"], 0, "{stderr}");
    assert_eq!(v["refusals"], 0, "{stderr}");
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
/// ten-object scene (scenes every algorithm solved in the measured runs),
/// with no collision and no refusal.
#[test]
fn every_algorithm_retrieves_on_fixed_6_and_10_object_scenes() {
    for (objects, seed) in [(6, 4), (10, 6)] {
        for alg in ["rc-heuristic", "rc-uniform", "random"] {
            let (ok, v, err) = up_scene(objects, seed, &["--algorithm", alg]);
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
