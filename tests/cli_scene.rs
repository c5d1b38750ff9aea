//! The `rummage scene` commands, run as a user would.

use std::path::PathBuf;
use std::process::Command;

fn rummage() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rummage"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rummage-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn generate_then_render_with_json() {
    let dir = tmp("render");
    let scene = dir.join("scene.json");
    let out = rummage()
        .args([
            "scene",
            "generate",
            "--objects",
            "8",
            "--seed",
            "3",
            "--out",
        ])
        .arg(&scene)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = rummage()
        .args(["scene", "render"])
        .arg(&scene)
        .arg("--out")
        .arg(dir.join("img"))
        .args(["--width", "160", "--height", "120", "--json", "--raw"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    let last = stdout.lines().last().unwrap();
    let v: serde_json::Value = serde_json::from_str(last).unwrap();
    let objects = v["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 8);
    let targets: Vec<_> = objects.iter().filter(|o| o["target"] == true).collect();
    assert_eq!(targets.len(), 1);
    assert_eq!(targets[0]["model"], "target");
    assert_eq!(targets[0]["visible_pixels"], 0);
    assert!(objects
        .iter()
        .any(|o| o["visible_pixels"].as_u64().unwrap() > 0));
    assert!(v["render_ms"].as_f64().unwrap() > 0.0);
    let cam: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("img/camera.json")).unwrap())
            .unwrap();
    assert_eq!(cam["intrinsics"]["width"], 160);
    let raw = std::fs::read(dir.join("img").join("depth_mm.png")).unwrap();
    assert_eq!(raw[24], 16, "16-bit depth");
    for f in ["color.png", "depth.png", "segmentation.png", "depth_mm.png"] {
        let bytes = std::fs::read(dir.join("img").join(f)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{f}");
        // Width and height in the IHDR chunk.
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 160);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 120);
    }
}

#[test]
fn bad_scene_file_fails_with_file_field_and_reason() {
    let dir = tmp("bad");
    let scene = dir.join("scene.json");
    assert!(rummage()
        .args(["scene", "generate", "--objects", "6", "--out"])
        .arg(&scene)
        .status()
        .unwrap()
        .success());
    let text =
        std::fs::read_to_string(&scene)
            .unwrap()
            .replacen("\"near\": 0.01", "\"near\": -1.0", 1);
    std::fs::write(&scene, text).unwrap();
    let out = rummage()
        .args(["scene", "render"])
        .arg(&scene)
        .arg("--out")
        .arg(dir.join("img"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("scene.json") && err.contains("camera") && err.contains("near"),
        "{err}"
    );
}

#[test]
fn help_lists_subcommands() {
    let out = rummage().arg("--help").output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("scene") && s.contains("bench"), "{s}");
}
