//! CDR decoding never panics on hostile bytes, and round-trips.

use proptest::prelude::*;
use rummage_msgs::sensor::Depth;
use rummage_perception::ros2::convert::{from_rgbd_frame, to_rgbd_frame};
use rummage_perception::ros2::{CameraInfo, Image, Ros2CameraConfig};
use rummage_sim::{generate, GenerateOptions, World};

fn sample_frame(mm: bool) -> rummage_msgs::sensor::RgbdFrame {
    let s = generate(&GenerateOptions {
        objects: 6,
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    World::new(s.clone())
        .render(40, 30, &[])
        .to_frame(&s.camera, 3, 1_500_000_123, mm, false)
}

/// Bitwise equality (NaN marks invalid metres).
fn same_depth(a: &Depth, b: &Depth) -> bool {
    match (a, b) {
        (Depth::Metres(x), Depth::Metres(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits())
        }
        _ => a == b,
    }
}

#[test]
fn round_trip_both_endiannesses_and_padding() {
    for mm in [true, false] {
        let f = sample_frame(mm);
        for (pad, be) in [(0, false), (6, true), (2, false)] {
            let (d, c, i) = from_rgbd_frame(&f, pad, be);
            for little in [true, false] {
                let d2 = Image::from_cdr(&d.to_cdr(little)).unwrap();
                let c2 = Image::from_cdr(&c.as_ref().unwrap().to_cdr(little)).unwrap();
                let i2 = CameraInfo::from_cdr(&i.to_cdr(little)).unwrap();
                assert_eq!((&d2, &c2, &i2), (&d, c.as_ref().unwrap(), &i));
                let cfg = Ros2CameraConfig {
                    camera: f.camera.clone(),
                    pose: f.camera_pose,
                };
                let g = to_rgbd_frame(&d2, Some(&c2), &i2, &cfg, f.seq).unwrap();
                assert!(same_depth(&g.depth, &f.depth));
                assert_eq!(g.color, f.color);
                assert_eq!(g.stamp_ns, f.stamp_ns);
                assert!((g.intrinsics.cx - f.intrinsics.cx).abs() < 1e-12);
                assert_eq!(g.intrinsics, f.intrinsics);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = Image::from_cdr(&bytes);
        let _ = CameraInfo::from_cdr(&bytes);
    }

    #[test]
    fn mutated_messages_never_panic(idx in 0usize..4000, val in any::<u8>(), cut in 0usize..4000) {
        let f = sample_frame(true);
        let (d, _, i) = from_rgbd_frame(&f, 2, false);
        for mut b in [d.to_cdr(true), i.to_cdr(false)] {
            let n = b.len();
            b[idx % n] = val;
            b.truncate(cut % (n + 1));
            if let (Ok(img), Ok(info)) = (Image::from_cdr(&b), CameraInfo::from_cdr(&i.to_cdr(true))) {
                let _ = to_rgbd_frame(&img, None, &info, &Ros2CameraConfig::default(), 0);
            }
            let _ = CameraInfo::from_cdr(&b);
        }
    }

    #[test]
    fn hostile_image_fields_never_panic(w in 0u32..50, h in 0u32..50, step in 0u32..300, len in 0usize..3000, be in 0u8..3, enc in 0usize..5) {
        let encs = ["16UC1", "32FC1", "rgb8", "bgr8", "weird"];
        let img = Image { header: Default::default(), height: h, width: w, encoding: encs[enc].into(), is_bigendian: be, step, data: vec![7; len] };
        let mut info = CameraInfo { height: h, width: w, ..Default::default() };
        info.k = [100.0, 0.0, 10.0, 0.0, 100.0, 10.0, 0.0, 0.0, 1.0];
        let back = Image::from_cdr(&img.to_cdr(true)).unwrap();
        let r = to_rgbd_frame(&back, Some(&back), &info, &Ros2CameraConfig::default(), 0);
        if let Ok(f) = r { prop_assert!(f.validate().is_ok() || enc >= 2); }
    }
}
