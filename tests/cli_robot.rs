//! `rummage robot inspect`, run as a user would, on a third-party URDF.

use std::path::PathBuf;
use std::process::Command;

/// The Franka Panda description of `../shared/robots` (not in this tree).
fn panda() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/robots/panda/panda_collision.urdf");
    p.exists().then_some(p)
}

#[test]
fn inspect_json_is_the_last_line_alone() {
    let Some(urdf) = panda() else {
        eprintln!("skipped: ../shared/robots/panda is absent");
        return;
    };
    let out = Command::new(env!("CARGO_BIN_EXE_rummage"))
        .args(["robot", "inspect", "--json"])
        .arg(&urdf)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last)
        .unwrap_or_else(|e| panic!("last line is not JSON ({e}): {last}"));
    assert!(v.is_object(), "{v}");
    // The text report comes first, on lines of its own.
    assert!(stdout.lines().count() > 1, "{stdout}");
}
