//! Generated scenes, scene files, the camera and the world's rules.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::query::Ray;
use rummage_geom::{Pose, Shape};
use rummage_msgs::objects::TARGET_MODEL_NAME;
use rummage_msgs::sensor::{LABEL_NONE, LABEL_OBJECT_BASE, LABEL_WORKSPACE};
use rummage_msgs::{ModelId, ObjectId};
use rummage_sim::generate::{paper_camera, paper_workspace};
use rummage_sim::scene::{ObjectInstance, Scene, SceneError};
use rummage_sim::{generate, GenerateOptions, Renderer, World, WorldError};

fn scene(n: usize, seed: u64) -> Scene {
    generate(&GenerateOptions {
        objects: n,
        seed,
        ..Default::default()
    })
    .expect("scene generates")
}

#[test]
fn camera_sees_the_whole_workspace() {
    let cam = paper_camera();
    let ws = paper_workspace(false);
    let iso = cam.pose.to_isometry();
    for &x in &[ws.min[0], ws.max[0]] {
        for &y in &[ws.min[1], ws.max[1]] {
            for &z in &[ws.min[2], ws.max[2]] {
                let p = iso.inverse_transform_point(&Point3::new(x, y, z));
                let (u, v) = cam.intrinsics.project(&p).expect("in front");
                assert!(
                    u >= 0.0 && v >= 0.0 && u < 320.0 && v < 320.0,
                    "corner ({x},{y},{z}) at ({u},{v})"
                );
                assert!(p.z < cam.far);
            }
        }
    }
}

#[test]
fn generated_scenes_follow_the_protocol() {
    for n in 6..=14 {
        for seed in 0..20u64 {
            let s = scene(n, seed);
            s.validate().unwrap();
            assert_eq!(s.objects.len(), n);
            let target = s.object(s.target).unwrap();
            let model = s.model_of(target).unwrap();
            assert_eq!(model.name, TARGET_MODEL_NAME);
            assert!(matches!(model.shape, Shape::Box { .. }));
            assert!(target.pose.position[0] >= 0.87, "target in the back half");
            let world = World::new(s.clone());
            world
                .check_resting()
                .unwrap_or_else(|e| panic!("n={n} seed={seed}: {e}"));
            let view = world.render(320, 320, &[]);
            assert_eq!(
                view.count_label(LABEL_OBJECT_BASE + s.target.0),
                0,
                "n={n} seed={seed}: target visible"
            );
            // The target is the hidden box with the most objects above it.
            let above = world.count_above(s.target);
            for o in &s.objects {
                let hidden = view.count_label(LABEL_OBJECT_BASE + o.id.0) == 0;
                let boxy =
                    matches!(s.model_of(o).unwrap().shape, Shape::Box { size } if size[1] < 0.05);
                if hidden && boxy && o.pose.position[0] >= 0.87 {
                    assert!(world.count_above(o.id) <= above);
                }
            }
            for o in &s.objects {
                let p = o.pose.position;
                assert!(s.workspace.contains_xy(p[0], p[1]));
                assert!(o.pose.is_upright(1e-9));
            }
        }
    }
}

#[test]
fn generation_is_deterministic_and_seeds_differ() {
    assert_eq!(scene(10, 42), scene(10, 42));
    assert_ne!(scene(10, 42), scene(10, 43));
}

#[test]
fn scenes_stack_objects() {
    let stacked = (0..10u64)
        .map(|seed| {
            let w = World::new(scene(12, seed));
            w.scene()
                .objects
                .iter()
                .filter(|o| !w.rests_on_table(o.id))
                .count()
        })
        .sum::<usize>();
    assert!(
        stacked > 5,
        "the protocol stacks objects on top of others, got {stacked}"
    );
}

#[test]
fn scene_file_round_trip() {
    let s = scene(8, 3);
    let dir = std::env::temp_dir().join(format!("rummage-scene-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("s.json");
    s.save(&path).unwrap();
    assert_eq!(Scene::load(&path).unwrap(), s);
}

fn load_err(text: &str) -> SceneError {
    let dir = std::env::temp_dir().join(format!("rummage-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.json");
    std::fs::write(&path, text).unwrap();
    Scene::load(&path).unwrap_err()
}

#[test]
fn bad_scene_files_name_file_field_and_reason() {
    let good = serde_json::to_value(scene(6, 1)).unwrap();

    let mut v = good.clone();
    v["objects"][2]["model"] = serde_json::json!(999);
    let e = load_err(&v.to_string());
    let msg = e.to_string();
    assert!(
        msg.contains("bad.json") && msg.contains("objects[2].model") && msg.contains("999"),
        "{msg}"
    );

    let mut v = good.clone();
    v["camera"]["near"] = serde_json::json!("close");
    let msg = load_err(&v.to_string()).to_string();
    assert!(
        msg.contains("camera.near") && msg.contains("bad.json"),
        "{msg}"
    );

    let mut v = good.clone();
    v["models"][0]["shape"] = serde_json::json!({"box": {"size": [0.1, -0.2, 0.1]}});
    let msg = load_err(&v.to_string()).to_string();
    assert!(
        msg.contains("models[0].shape") && msg.contains("size[1]"),
        "{msg}"
    );

    let mut v = good.clone();
    v["objects"][1]["id"] = v["objects"][0]["id"].clone();
    assert!(load_err(&v.to_string())
        .to_string()
        .contains("duplicate object id"));

    let mut v = good;
    v["target"] = serde_json::json!(77);
    assert!(load_err(&v.to_string()).to_string().contains("target"));

    assert!(matches!(
        load_err("{\"workspace\": 3"),
        SceneError::Parse { .. }
    ));
    let missing = Scene::load(std::path::Path::new("/nonexistent/scene.json")).unwrap_err();
    assert!(missing.to_string().contains("/nonexistent/scene.json"));
}

/// A scene with one box right in front of the camera.
fn single_box_scene() -> Scene {
    let mut s = scene(6, 0);
    s.objects.truncate(1);
    s.target = s.objects[0].id;
    s.models.retain(|m| m.id == s.objects[0].model);
    s.models[0].shape = Shape::Box {
        size: [0.04, 0.04, 0.08],
    };
    s.objects[0] = ObjectInstance {
        id: ObjectId(1),
        model: s.models[0].id,
        pose: Pose::from_xyz_yaw([0.87, 0.0, 0.94], 0.0),
        color: [255, 0, 0],
    };
    s
}

#[test]
fn depth_and_labels_match_geometry() {
    let s = single_box_scene();
    let world = World::new(s.clone());
    let view = world.render(320, 320, &[]);
    // The box's front face centre, as the camera sees it.
    let cam = s.camera.pose.to_isometry();
    let face = Point3::new(0.85, 0.0, 0.95);
    let pc = cam.inverse_transform_point(&face);
    let (u, v) = s.camera.intrinsics.project(&pc).unwrap();
    let idx = v as usize * 320 + u as usize;
    assert_eq!(view.labels[idx], LABEL_OBJECT_BASE + 1);
    // Depth at that pixel's centre: intersect its ray with the plane x = 0.85.
    let d = cam.rotation * s.camera.intrinsics.ray_dir(u as u32, v as u32);
    let t = (0.85 - cam.translation.x) / d.x;
    assert!(
        (view.depth[idx] as f64 - t).abs() < 1e-4,
        "{} vs {t}",
        view.depth[idx]
    );
    // Table fills most of the view; something is out of range or background.
    let table = view.count_label(LABEL_WORKSPACE);
    assert!(table > 320 * 320 / 10, "table pixels {table}");
    assert!(view
        .labels
        .iter()
        .all(|&l| l == LABEL_NONE || l == LABEL_WORKSPACE || l == LABEL_OBJECT_BASE + 1));
    assert!(view
        .depth
        .iter()
        .zip(&view.labels)
        .all(|(d, l)| d.is_finite() == (*l != LABEL_NONE)));
}

#[test]
fn tiled_rendering_agrees_with_plain_bvh_ray_casts() {
    let s = scene(14, 5);
    let world = World::new(s.clone());
    let items = world.renderables(&[]);
    let r = Renderer::new(items);
    let (w, h) = (200u32, 150u32);
    let view = r.render(&s.camera, w, h);
    let k = s.camera.intrinsics.resized(w, h);
    let cam = s.camera.pose.to_isometry();
    for v in (0..h).step_by(7) {
        for u in (0..w).step_by(5) {
            let d = cam.rotation * k.ray_dir(u, v);
            let ray = Ray::new(Point3::from(cam.translation.vector), d);
            let idx = (v * w + u) as usize;
            match r.cast_ray(&ray, s.camera.far) {
                Some((item, toi, _)) if toi >= s.camera.near => {
                    assert!((view.depth[idx] as f64 - toi).abs() < 1e-6);
                    assert_eq!(view.labels[idx], r.items()[item].label);
                }
                _ => assert_eq!(view.labels[idx], LABEL_NONE),
            }
        }
    }
}

#[test]
fn frames_carry_depth_in_both_encodings() {
    let s = single_box_scene();
    let view = World::new(s.clone()).render(64, 48, &[]);
    let f = view.to_frame(&s.camera, 7, 0, true, true);
    f.validate().unwrap();
    let g = view.to_frame(&s.camera, 7, 0, false, false);
    g.validate().unwrap();
    for i in 0..f.depth.len() {
        match (f.depth.metres(i), g.depth.metres(i)) {
            (Some(a), Some(b)) => assert!((a - b).abs() <= 0.0006),
            (None, None) => {}
            other => panic!("pixel {i}: {other:?}"),
        }
    }
    assert!(g.segmentation.is_none() && f.segmentation.is_some());
}

#[test]
fn world_refuses_bad_picks_and_places() {
    // Find a scene with a stack.
    let s = (0..20u64).map(|seed| scene(10, seed)).find(|s| {
        let w = World::new(s.clone());
        s.objects.iter().any(|o| !w.supported_by(o.id).is_empty())
    });
    let s = s.expect("some scene stacks");
    let mut w = World::new(s.clone());
    // Walk up a stack to an object that supports exactly one free object.
    let mut base = s
        .objects
        .iter()
        .find(|o| !w.supported_by(o.id).is_empty())
        .unwrap()
        .id;
    let mut top = w.supported_by(base)[0];
    while !w.supported_by(top).is_empty() {
        base = top;
        top = w.supported_by(top)[0];
    }
    assert!(matches!(
        w.attach(base, Isometry3::identity()),
        Err(WorldError::SupportsOthers { .. })
    ));
    w.attach(top, Isometry3::identity()).unwrap();
    assert!(matches!(
        w.attach(base, Isometry3::identity()),
        Err(WorldError::AlreadyHolding { .. })
    ));
    let shape = w.shape(top).unwrap();
    let h = shape.height() / 2.0;
    let z = s.workspace.table_z() + h;
    // Outside the workspace.
    let out = Pose::from_xyz_yaw([0.3, 0.0, z], 0.0).to_isometry();
    assert!(matches!(
        w.place(top, &out),
        Err(WorldError::OutsideWorkspace(_))
    ));
    // Floating in the air.
    let float = Pose::from_xyz_yaw([0.70, -0.33, z + 0.05], 0.0).to_isometry();
    assert!(matches!(
        w.place(top, &float),
        Err(WorldError::Unsupported(_)) | Err(WorldError::IntersectsObject { .. })
    ));
    // Into another object.
    let other = s
        .objects
        .iter()
        .find(|o| o.id != top && o.id != base)
        .unwrap();
    let into =
        Pose::from_xyz_yaw([other.pose.position[0], other.pose.position[1], z], 0.0).to_isometry();
    assert!(matches!(
        w.place(top, &into),
        Err(WorldError::IntersectsObject { .. })
    ));
    // Tilted.
    let tilted = Pose::from_xyz_rpy([0.70, -0.33, z], [0.3, 0.0, 0.0]).to_isometry();
    assert!(matches!(
        w.place(top, &tilted),
        Err(WorldError::NotUpright(_))
    ));
    // Somewhere free on the table: scan for one.
    let mut placed = false;
    'scan: for i in 0..40 {
        for j in 0..70 {
            let p = Pose::from_xyz_yaw([0.675 + i as f64 * 0.01, -0.345 + j as f64 * 0.01, z], 0.0)
                .to_isometry();
            if w.place(top, &p).is_ok() {
                placed = true;
                break 'scan;
            }
        }
    }
    assert!(placed, "some free spot on the table accepts the object");
    assert!(w.held().is_none());
    assert!(w.supported_by(base).is_empty());
    w.attach(base, Isometry3::identity()).unwrap();
    assert_eq!(w.remove_held(), Some(base));
    assert!(w.is_removed(base));
    let _ = (ModelId(0), Vector3::<f64>::zeros());
}

#[test]
fn shelf_and_larger_scenes_generate() {
    for (n, shelf) in [(8, true), (12, true), (20, false), (24, false)] {
        let s = generate(&GenerateOptions {
            objects: n,
            seed: 9,
            shelf,
            ..Default::default()
        })
        .unwrap();
        let w = World::new(s.clone());
        w.check_resting().unwrap();
        assert_eq!(s.objects.len(), n);
        assert_eq!(
            w.render(320, 320, &[])
                .count_label(LABEL_OBJECT_BASE + s.target.0),
            0
        );
        assert_eq!(s.workspace.boxes.len(), if shelf { 5 } else { 1 });
    }
}
