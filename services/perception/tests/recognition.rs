//! Recognition and pose accuracy on generated paper-protocol scenes.

use rummage_msgs::sensor::LABEL_OBJECT_BASE;
use rummage_perception::bench::{aggregate, evaluate_frame, ObjectError, TruthObject};
use rummage_perception::{Perception, PerceptionConfig};
use rummage_sim::{generate, GenerateOptions, Scene, World};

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
            errors.extend(errors_in(&s, with_mask, 0.3));
        }
    }
    errors
}

/// Perceives one rendered frame of `s` and evaluates every object with at
/// least `min_visible` of its silhouette seen.
fn errors_in(s: &Scene, with_mask: bool, min_visible: f64) -> Vec<ObjectError> {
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
    evaluate_frame(
        &out.objects,
        &truth,
        &s.library(),
        &frame.intrinsics,
        &frame.camera_pose,
        min_visible,
    )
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

/// Objects resting on supports the camera cannot see are common once the
/// robot has taken objects away: the scenes here are generated ones with
/// one object removed (every choice of it). A recognised object's height
/// must follow the top seen on it, not the nearest support height found
/// elsewhere (which once put a box 14 mm too low, so the planner's shape
/// missed the top the camera saw and a lifted object grazed it), and such
/// objects must still be recognised (not merely demoted to partially seen
/// because their pose misses their points).
#[test]
fn recognised_objects_keep_the_height_their_top_shows() {
    let mut worst: (f64, String) = (0.0, String::new());
    let mut errors = Vec::new();
    for (n, seed) in [(10usize, 4u64), (8, 1), (12, 2), (14, 0)] {
        let s = generate(&GenerateOptions {
            objects: n,
            seed,
            ..Default::default()
        })
        .unwrap();
        for removed in 0..s.objects.len() {
            let mut t = s.clone();
            t.objects.remove(removed);
            for e in errors_in(&t, true, 0.1) {
                if e.height_mm.unwrap_or(0.0) > worst.0 {
                    worst = (
                        e.height_mm.unwrap_or(0.0),
                        format!("{n} objects, seed {seed}, object {removed} removed"),
                    );
                }
                errors.push(e);
            }
        }
    }
    let f = aggregate(&errors);
    eprintln!(
        "{} objects ≥ 10 % visible, {:.4} recognised; largest height error {:.2} mm ({})",
        f.well_seen, f.recognition_rate, worst.0, worst.1
    );
    assert!(f.well_seen > 300, "{f:?}");
    assert!(
        worst.0 <= 1.0,
        "height error {:.2} mm in {}",
        worst.0,
        worst.1
    );
    // 362 of 396 here; 353 when the sunk poses are demoted instead.
    assert!(f.recognition_rate >= 0.9, "{f:?}");
}

/// The truth of object `id` of generated scene `seed` (20 objects) and the
/// perceived object nearest it in the first frame.
fn perceived_at(
    seed: u64,
    id: u32,
) -> (
    rummage_sim::ObjectInstance,
    rummage_msgs::objects::PerceivedObject,
    rummage_msgs::objects::ModelLibrary,
) {
    let s = generate(&GenerateOptions {
        objects: 20,
        seed,
        ..Default::default()
    })
    .unwrap();
    let truth = s.object(rummage_msgs::ObjectId(id)).unwrap().clone();
    let world = World::new(s.clone());
    let frame = world
        .render(320, 320, &[])
        .to_frame(&s.camera, 1, 0, true, true);
    let mut p = Perception::new(PerceptionConfig::default(), s.library()).unwrap();
    let out = p.process(&frame, None).unwrap();
    let at = truth.pose.position;
    let d = |o: &rummage_msgs::objects::PerceivedObject| {
        (0..3)
            .map(|k| (o.pose.position[k] - at[k]).powi(2))
            .sum::<f64>()
    };
    let seen = out
        .objects
        .objects
        .into_iter()
        .min_by(|a, b| d(a).total_cmp(&d(b)))
        .unwrap();
    (truth, seen, s.library())
}

#[test]
fn an_object_on_a_recognised_support_is_told_from_a_shorter_look_alike() {
    // Scene 5005: object 18 stands on a wall; a model of its colour is
    // 6 mm shorter and would float above the wall at the top the camera
    // sees, its bottom level with a neighbouring wall's top. The points
    // seen on the object's side tell them apart.
    let (truth, seen, lib) = perceived_at(5005, 18);
    let colour = lib.get(truth.model).unwrap().color;
    assert!(
        lib.models.iter().filter(|m| m.color == colour).count() > 1,
        "the scene no longer has the look-alike"
    );
    assert_eq!(seen.model, Some(truth.model), "{seen:?}");
    assert!(
        (seen.pose.position[2] - truth.pose.position[2]).abs() < 0.001,
        "{seen:?}"
    );
}

#[test]
fn a_support_of_doubtful_height_does_not_lift_what_stands_on_it() {
    // Scene 5018: object 12 (light grey) stands on object 7 (dark grey),
    // which shading cannot tell from 12's 6.6 mm taller model. Taking
    // that model's top as 12's support would lift 12 by 6.6 mm.
    let (truth, seen, _) = perceived_at(5018, 12);
    assert_eq!(seen.model, Some(truth.model), "{seen:?}");
    assert!(
        (seen.pose.position[2] - truth.pose.position[2]).abs() < 0.001,
        "{seen:?}"
    );
}
