//! The CDR decoder against an independent encoder: rosbags (Python).
//!
//! Skipped, loudly, when `python3 -c "import rosbags"` fails; fails instead
//! when the `CI` environment variable is set (CI installs rosbags).

use rummage_msgs::sensor::Depth;
use rummage_perception::ros2::{to_rgbd_frame, CameraInfo, Image, Ros2CameraConfig};
use rummage_sim::{generate, GenerateOptions, World};
use std::process::Command;

fn rosbags_available() -> bool {
    Command::new("python3")
        .args(["-c", "import rosbags"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn rosbags_encoded_messages_decode_to_the_native_frame() {
    if !rosbags_available() {
        if std::env::var_os("CI").is_some() {
            panic!("CI is set but python3 cannot import rosbags (pip install rosbags)");
        }
        eprintln!(
            "\n!!! SKIPPING ros2_cdr: python3 cannot import rosbags (pip install rosbags) !!!\n"
        );
        return;
    }
    let s = generate(&GenerateOptions {
        objects: 8,
        seed: 4,
        ..Default::default()
    })
    .unwrap();
    let view = World::new(s.clone()).render(64, 48, &[]);
    let dir = std::env::temp_dir().join(format!("rummage-ros2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ros2_encode.py");
    for mm in [true, false] {
        let native = view.to_frame(&s.camera, 9, 12_000_000_345, mm, false);
        let (raw, enc): (Vec<u8>, &str) = match &native.depth {
            Depth::Millimetres(d) => (d.iter().flat_map(|v| v.to_le_bytes()).collect(), "16UC1"),
            Depth::Metres(d) => (d.iter().flat_map(|v| v.to_le_bytes()).collect(), "32FC1"),
        };
        let raw_path = dir.join("depth.raw");
        std::fs::write(&raw_path, &raw).unwrap();
        let k = native.intrinsics;
        let out = Command::new("python3")
            .arg(script)
            .arg(&raw_path)
            .args([
                k.width.to_string(),
                k.height.to_string(),
                enc.to_string(),
                "6".to_string(),
                format!("{:.17}", k.fx),
                format!("{:.17}", k.fy),
                format!("{:.17}", k.cx - 0.5),
                format!("{:.17}", k.cy - 0.5),
                "12".to_string(),
                "345".to_string(),
            ])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let img = Image::from_cdr(&std::fs::read(dir.join("image.cdr")).unwrap()).unwrap();
        let info = CameraInfo::from_cdr(&std::fs::read(dir.join("info.cdr")).unwrap()).unwrap();
        assert_eq!(img.step, k.width * if mm { 2 } else { 4 } + 6);
        assert_eq!(info.d.len(), 5);
        let cfg = Ros2CameraConfig {
            camera: native.camera.clone(),
            pose: native.camera_pose,
        };
        let f = to_rgbd_frame(&img, None, &info, &cfg, native.seq).unwrap();
        assert_eq!(f.stamp_ns, native.stamp_ns);
        assert_eq!(f.intrinsics.width, k.width);
        for (a, b) in [
            (f.intrinsics.fx, k.fx),
            (f.intrinsics.fy, k.fy),
            (f.intrinsics.cx, k.cx),
            (f.intrinsics.cy, k.cy),
        ] {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        match (&f.depth, &native.depth) {
            (Depth::Millimetres(a), Depth::Millimetres(b)) => assert_eq!(a, b),
            (Depth::Metres(a), Depth::Metres(b)) => {
                assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()))
            }
            other => panic!("encodings differ: {other:?}"),
        }
        f.validate().unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}
