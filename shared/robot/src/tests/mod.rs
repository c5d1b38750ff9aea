//! Crate tests on real inputs.

mod collision;
mod kinematics;
mod panda;
mod reach;
mod reach_bound;
mod srs_ik;
mod urdf;

use std::path::PathBuf;

/// The third-party Panda URDF, or `None` (with a message) when absent.
pub(crate) fn panda_path() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/robots/panda/panda_collision.urdf");
    if p.is_file() {
        Some(p)
    } else {
        eprintln!("SKIPPED: third-party robot folder not found at {} (tests that read the real Panda URDF are skipped)", p.display());
        None
    }
}

/// A fresh temporary directory for one test.
pub(crate) fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rummage-robot-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
