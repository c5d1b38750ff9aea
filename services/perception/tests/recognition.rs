//! Recognition and pose accuracy on generated paper-protocol scenes.

use rummage_msgs::sensor::LABEL_OBJECT_BASE;
use rummage_perception::bench::{aggregate, evaluate_frame, ObjectError, TruthObject};
use rummage_perception::{Perception, PerceptionConfig};
use rummage_sim::{generate, GenerateOptions, World};

fn run(with_mask: bool, seeds: u64) -> Vec<ObjectError> {
    let mut errors = Vec::new();
    for n in [6usize, 8, 10, 12, 14] {
        for seed in 0..seeds {
            let s = generate(&GenerateOptions {
                objects: n,
                seed,
                ..Default::default()
            })
            .unwrap();
            let world = World::new(s.clone());
            let view = world.render(320, 320, &[]);
            let frame = view.to_frame(&s.camera, 1, 0, true, with_mask);
            let mut p = Perception::new(PerceptionConfig::default(), s.library()).unwrap();
            let out = p.process(&frame, None).unwrap();
            let truth: Vec<TruthObject> = s
                .objects
                .iter()
                .map(|o| TruthObject {
                    model: o.model,
                    pose: o.pose,
                    visible_pixels: view.count_label(LABEL_OBJECT_BASE + o.id.0),
                })
                .collect();
            errors.extend(evaluate_frame(
                &out.objects,
                &truth,
                &s.library(),
                &frame.intrinsics,
                &frame.camera_pose,
                0.3,
            ));
        }
    }
    errors
}

#[test]
fn mask_based_recognition_is_accurate_on_well_seen_objects() {
    let errors = run(true, 3);
    let f = aggregate(&errors);
    eprintln!("with mask: {f:?}");
    assert!(f.well_seen > 50);
    assert!(f.recognition_rate >= 0.95, "{f:?}");
    assert!(f.position_error_mm_mean <= 5.0, "{f:?}");
    assert!(f.yaw_error_deg_mean <= 5.0, "{f:?}");
}

#[test]
fn depth_only_segmentation_finds_the_objects() {
    let errors = run(false, 3);
    let f = aggregate(&errors);
    eprintln!("depth only: {f:?}");
    assert!(f.well_seen > 50);
    assert!(f.recognition_rate >= 0.8, "{f:?}");
}
