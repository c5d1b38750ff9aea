//! The x86-64-v3 build's start-up check, run on emulated older CPUs.
//!
//! `qemu-x86_64` (Debian's qemu-user, which `.ci/run` installs) runs the
//! binary as a CPU without AVX2 would: it must exit with status 2 and name
//! what is missing instead of dying of an illegal instruction, and run
//! normally on an emulated CPU that has the features.

#![cfg(all(target_arch = "x86_64", target_os = "linux", target_feature = "avx2"))]

use std::process::Command;

/// `qemu-x86_64` runs; required under CI, else the test says it skipped.
fn qemu() -> Option<&'static str> {
    let found = Command::new("qemu-x86_64")
        .arg("-version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            std::env::var_os("CI").is_none(),
            "qemu-x86_64 (Debian package qemu-user) is needed under CI"
        );
        eprintln!("qemu-x86_64 not installed: cpu_guard skipped");
        return None;
    }
    Some("qemu-x86_64")
}

/// `rummage --version` run by `qemu` as CPU model `cpu`.
fn run_as(qemu: &str, cpu: &str) -> std::process::Output {
    Command::new(qemu)
        .args(["-cpu", cpu, env!("CARGO_BIN_EXE_rummage"), "--version"])
        .output()
        .unwrap()
}

#[test]
fn a_cpu_without_avx2_gets_a_message_and_status_2() {
    let Some(qemu) = qemu() else { return };
    // Westmere (2010): SSE4.2 and POPCNT, no AVX, FMA or BMI.
    let out = run_as(qemu, "Westmere");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("built for x86-64-v3"), "{err}");
    // The features named after "missing:" (whole words: "avx" is not
    // found inside "avx2").
    let named: Vec<&str> = err
        .lines()
        .next()
        .and_then(|l| l.split_once("missing:"))
        .map(|(_, rest)| rest.split_whitespace().collect())
        .unwrap_or_default();
    for f in ["avx2", "fma", "bmi2", "avx"] {
        assert!(named.contains(&f), "{f} not named: {err}");
    }
    assert!(!named.contains(&"sse4.2"), "{err}");
    assert!(err.contains("RUSTFLAGS= cargo build --release"), "{err}");
}

#[test]
fn a_cpu_with_them_runs_the_command() {
    let Some(qemu) = qemu() else { return };
    let out = run_as(qemu, "Haswell");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("rummage "));
}
