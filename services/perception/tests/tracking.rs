//! Tracking across frames: stable ids, discovery when a hiding object is
//! removed, ids kept for an object held out of view and put back.

use nalgebra::Isometry3;
use rummage_msgs::objects::{ObjectStatus, TARGET_MODEL_NAME};
use rummage_msgs::ObjectId;
use rummage_perception::{Perception, PerceptionConfig};
use rummage_sim::{generate, GenerateOptions, World};

fn frame(world: &World, seq: u64, mask: bool) -> rummage_msgs::sensor::RgbdFrame {
    let s = world.scene();
    world
        .render(320, 320, &[])
        .to_frame(&s.camera, seq, seq, true, mask)
}

/// An 8-object scene whose hiding wall (object 2) supports nothing.
fn free_wall_scene() -> (rummage_sim::Scene, World) {
    (0..40u64)
        .map(|seed| {
            let s = generate(&GenerateOptions {
                objects: 8,
                seed,
                ..Default::default()
            })
            .unwrap();
            let w = World::new(s.clone());
            (s, w)
        })
        .find(|(_, w)| w.supported_by(ObjectId(2)).is_empty())
        .expect("some scene has a free wall")
}

#[test]
fn ids_are_stable_and_removal_reveals_the_target() {
    for mask in [true, false] {
        let (s, mut world) = free_wall_scene();
        let lib = s.library();
        let target_model = lib.by_name(TARGET_MODEL_NAME).unwrap().id;
        let mut p = Perception::new(PerceptionConfig::default(), lib.clone()).unwrap();
        let a = p.process(&frame(&world, 1, mask), None).unwrap().objects;
        assert_eq!(a.discovered.len(), a.objects.len());
        assert!(a.objects.iter().all(|o| o.model != Some(target_model)));
        let b = p.process(&frame(&world, 2, mask), None).unwrap().objects;
        assert!(b.discovered.is_empty(), "mask={mask}: {:?}", b.discovered);
        assert_eq!(b.version, a.version + 1);
        let ids = |o: &rummage_msgs::objects::PerceivedObjects| {
            o.objects
                .iter()
                .map(|x| (x.id, x.model))
                .collect::<Vec<_>>()
        };
        assert_eq!(ids(&a), ids(&b), "mask={mask}");

        // Remove the wall hiding the target.
        let wall_model = s.object(ObjectId(2)).unwrap().model;
        let wall_id = b
            .objects
            .iter()
            .find(|o| o.model == Some(wall_model))
            .map(|o| o.id)
            .expect("the wall is recognised");
        world.attach(ObjectId(2), Isometry3::identity()).unwrap();
        world.remove_held();
        let c = p.process(&frame(&world, 3, mask), None).unwrap().objects;
        let target = c
            .objects
            .iter()
            .find(|o| o.model == Some(target_model))
            .unwrap_or_else(|| panic!("mask={mask}: target not found: {c:?}"));
        assert!(c.discovered.contains(&target.id), "mask={mask}");
        assert!(
            c.objects.iter().all(|o| o.id != wall_id),
            "mask={mask}: the removed wall's place is visibly empty"
        );
        // Survivors keep their ids.
        for (id, model) in ids(&b) {
            if id != wall_id && model.is_some() {
                assert!(
                    c.objects.iter().any(|o| o.id == id),
                    "mask={mask}: lost {id}"
                );
            }
        }

        // Hold a recognised free-standing object out of view, then put it back.
        let (held, pose) = world
            .objects()
            .find(|(id, _, _)| *id != s.target && world.supported_by(*id).is_empty())
            .map(|(id, _, pose)| (id, pose))
            .unwrap();
        let held_model = s.object(held).unwrap().model;
        let Some(before) = c.objects.iter().find(|o| o.model == Some(held_model)) else {
            continue;
        };
        if before.status != ObjectStatus::Recognised {
            continue;
        }
        let before = before.id;
        world.attach(held, Isometry3::identity()).unwrap();
        world.move_held(&Isometry3::translation(0.5, 0.0, 2.5));
        let d = p.process(&frame(&world, 4, mask), None).unwrap().objects;
        assert!(
            d.objects.iter().all(|o| o.id != before),
            "mask={mask}: held object dropped"
        );
        world.place(held, &pose).unwrap();
        let e = p.process(&frame(&world, 5, mask), None).unwrap().objects;
        let back = e
            .objects
            .iter()
            .find(|o| o.model == Some(held_model))
            .unwrap();
        assert_eq!(back.id, before, "mask={mask}: the object keeps its id");
        assert!(!e.discovered.contains(&before));
    }
}

/// An object seen high above the table, with nothing behind it within the
/// camera's range, then taken away: its pixels now return no depth. With
/// the simulator's range (the default) its place counts as seen through and
/// the track goes; when invalid depth says nothing, the track stays.
#[test]
fn a_track_whose_pixels_return_nothing_is_gone() {
    let s = generate(&GenerateOptions {
        objects: 6,
        seed: 0,
        ..Default::default()
    })
    .unwrap();
    let lib = s.library();
    let near = |o: &rummage_msgs::objects::PerceivedObject| {
        let p = o.pose.position;
        (p[0] - 0.9).abs() < 0.05 && (p[1] - 0.15).abs() < 0.05 && p[2] > 1.12
    };
    for (range, gone) in [(Some(1.2), true), (None, false)] {
        let mut world = World::new(s.clone());
        let cfg = PerceptionConfig {
            invalid_depth_range: range,
            ..Default::default()
        };
        let mut p = Perception::new(cfg, lib.clone()).unwrap();
        let cube = world
            .objects()
            .find(|(id, _, _)| *id != s.target && world.supported_by(*id).is_empty())
            .map(|(id, _, _)| id)
            .unwrap();
        world.attach(cube, Isometry3::identity()).unwrap();
        world.move_held(&Isometry3::translation(0.9, 0.15, 1.17));
        let a = p.process(&frame(&world, 1, true), None).unwrap().objects;
        assert!(
            a.objects.iter().any(near),
            "range {range:?}: the raised object is seen: {:?}",
            a.objects
                .iter()
                .map(|o| o.pose.position)
                .collect::<Vec<_>>()
        );
        world.move_held(&Isometry3::translation(0.5, 0.0, 2.5));
        let b = p.process(&frame(&world, 2, true), None).unwrap().objects;
        assert_eq!(!b.objects.iter().any(near), gone, "range {range:?}");
    }
}

/// An object seen only in part (its top behind the object standing on the
/// wall in front of it), then whole once that object is taken away: it
/// keeps the partial track's id, is listed as discovered, and no stale
/// partial track is left on it (generated scene: 10 objects, seed 0, where
/// object 3 stands on the wall and hides most of object 8).
#[test]
fn a_partly_seen_object_seen_whole_keeps_its_track_and_leaves_no_ghost() {
    let s = generate(&GenerateOptions {
        objects: 10,
        seed: 0,
        ..Default::default()
    })
    .unwrap();
    let mut world = World::new(s.clone());
    let lib = s.library();
    let hidden = s.object(ObjectId(8)).unwrap();
    let top = hidden.pose.to_isometry() * nalgebra::Point3::origin();
    let mut p = Perception::new(PerceptionConfig::default(), lib.clone()).unwrap();
    let a = p.process(&frame(&world, 1, true), None).unwrap().objects;
    let centre = |o: &rummage_msgs::objects::PerceivedObject| match o.status {
        ObjectStatus::Recognised => o.pose.position,
        _ => {
            let n = o.points.len() as f64;
            let mut c = [0.0; 3];
            for q in &o.points {
                for k in 0..3 {
                    c[k] += q[k] as f64 / n;
                }
            }
            c
        }
    };
    let near = |o: &rummage_msgs::objects::PerceivedObject| {
        let c = centre(o);
        ((c[0] - top.x).powi(2) + (c[1] - top.y).powi(2)).sqrt() < 0.03
    };
    let partial: Vec<_> = a
        .objects
        .iter()
        .filter(|o| o.status == ObjectStatus::PartiallySeen && near(o))
        .collect();
    assert_eq!(partial.len(), 1, "one partial view of object 8: {a:?}");
    let partial_id = partial[0].id;
    world.attach(ObjectId(3), Isometry3::identity()).unwrap();
    world.remove_held();
    let b = p.process(&frame(&world, 2, true), None).unwrap().objects;
    let on_it: Vec<_> = b.objects.iter().filter(|o| near(o)).collect();
    assert!(
        on_it.iter().any(|o| o.status == ObjectStatus::Recognised
            && o.model == Some(hidden.model)
            && o.id == partial_id),
        "object 8 recognised under the partial track's id {partial_id}: {on_it:?}"
    );
    // (The object under it, partly seen, stays: its points lie below.)
    let bottom = top.z - lib.get(hidden.model).unwrap().shape.height() * 0.5;
    assert!(
        on_it
            .iter()
            .all(|o| o.status == ObjectStatus::Recognised || centre(o)[2] < bottom),
        "no stale partial view on it: {on_it:?}"
    );
    assert!(b.discovered.contains(&partial_id), "{:?}", b.discovered);
}

/// An object the robot puts down where the camera cannot see it (behind a
/// wall) would vanish from the belief: its old place is seen empty and its
/// new one is hidden, so the planner would plan another object into it.
/// The driver's release record (the pose the trajectory put it at) keeps
/// it, at that pose, for as long as its place stays hidden.
#[test]
fn an_object_put_down_out_of_sight_stays_where_the_robot_put_it() {
    use rummage_msgs::sensor::LABEL_OBJECT_BASE;
    let mut tried = 0;
    for seed in 0..40u64 {
        let s = generate(&GenerateOptions {
            objects: 8,
            seed,
            ..Default::default()
        })
        .unwrap();
        let world = World::new(s.clone());
        let lib = s.library();
        let cam = s.camera.pose.position;
        // A free-standing, well seen object other than the target.
        let view = world.render(320, 320, &[]);
        let Some(mover) = world
            .objects()
            .filter(|(id, _, _)| *id != s.target && world.supported_by(*id).is_empty())
            .filter(|(id, _, _)| view.count_label(LABEL_OBJECT_BASE + id.0) > 200)
            .map(|(id, _, _)| id)
            .next()
        else {
            continue;
        };
        // A spot on the table right behind a tall object, as seen from
        // the camera, clear of every other object.
        let h = s
            .library()
            .get(s.object(mover).unwrap().model)
            .unwrap()
            .shape
            .height();
        let table = s.workspace.min[2];
        let spots: Vec<Isometry3<f64>> = world
            .objects()
            .filter(|(id, _, _)| *id != mover)
            .flat_map(|(_, _, w)| {
                let away = (w.translation.vector.xy() - nalgebra::Vector2::new(cam[0], cam[1]))
                    .normalize();
                [0.05, 0.06, 0.07].map(|k| {
                    let p = w.translation.vector.xy() + away * k;
                    Isometry3::translation(p.x, p.y, table + 0.5 * h)
                })
            })
            .filter(|spot| {
                world.objects().all(|(id, _, o)| {
                    id == mover
                        || (o.translation.vector.xy() - spot.translation.vector.xy()).norm() > 0.045
                })
            })
            .collect();
        let perceive = |p: &mut Perception, w: &World, seq| {
            p.process(&frame(w, seq, true), None).unwrap().objects
        };
        for spot in spots {
            let mut w = world.clone();
            w.attach(mover, Isometry3::identity()).unwrap();
            if w.place(mover, &spot).is_err() {
                continue; // meets another object
            }
            if w.render(320, 320, &[])
                .count_label(LABEL_OBJECT_BASE + mover.0)
                > 0
            {
                continue; // visible there
            }
            tried += 1;
            let mut with = Perception::new(PerceptionConfig::default(), lib.clone()).unwrap();
            let mut without = Perception::new(PerceptionConfig::default(), lib.clone()).unwrap();
            let model = s.object(mover).unwrap().model;
            let a = perceive(&mut with, &world, 1);
            perceive(&mut without, &world, 1);
            let Some(id) = a
                .objects
                .iter()
                .find(|o| o.model == Some(model) && o.status == ObjectStatus::Recognised)
                .map(|o| o.id)
            else {
                break;
            };
            // Picked (its old place is seen empty while it is held away),
            // then put behind the wall.
            let mut held = world.clone();
            held.attach(mover, Isometry3::identity()).unwrap();
            held.move_held(&Isometry3::translation(0.5, 0.0, 2.5));
            perceive(&mut with, &held, 2);
            perceive(&mut without, &held, 2);
            let placed = rummage_geom::Pose::from_isometry(&spot);
            assert!(with.released(id, placed));
            for seq in 3..5 {
                let b = perceive(&mut with, &w, seq);
                let kept = b.objects.iter().find(|o| o.id == id);
                let kept = kept.unwrap_or_else(|| panic!("scene {seed}: {id} lost: {b:?}"));
                let d =
                    (kept.pose.to_isometry().translation.vector - spot.translation.vector).norm();
                assert!(d < 1e-9, "scene {seed}: at {:?}", kept.pose);
                let c = perceive(&mut without, &w, seq);
                assert!(
                    c.objects.iter().all(|o| o.id != id),
                    "scene {seed}: seen without the release"
                );
            }
            break;
        }
        if tried >= 3 {
            break;
        }
    }
    assert!(tried >= 3, "only {tried} hidden spots found");
}

#[test]
fn a_look_alike_detection_where_a_track_stands_is_that_track() {
    use rummage_geom::Pose;
    use rummage_perception::recognise::Detection;
    use rummage_perception::Tracker;
    let s = generate(&GenerateOptions {
        objects: 6,
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    let world = World::new(s.clone());
    let lib = s.library();
    let f = frame(&world, 1, true);
    let cfg = PerceptionConfig::default();
    let (a, b, c) = (lib.models[1].id, lib.models[2].id, lib.models[3].id);
    let det = |model, x: f64, visible_fraction| Detection {
        model: Some(model),
        pose: Pose::from_xyz_yaw([x, 0.0, 0.95], 0.0),
        cost: 0.1,
        confidence: 0.9,
        visible_fraction,
        status: ObjectStatus::Recognised,
        pixels: vec![],
        points: vec![],
    };
    let mut t = Tracker::new();
    let (first, ids) = t.update(&[det(a, 0.8, 0.8)], &f, &lib, &cfg);
    assert_eq!(first.discovered, ids);
    // The same place, taken for another model, seen less: the same object.
    let (o, again) = t.update(&[det(b, 0.802, 0.7)], &f, &lib, &cfg);
    assert_eq!(again, ids);
    assert!(o.discovered.is_empty(), "{:?}", o.discovered);
    assert_eq!(o.objects.len(), 1);
    assert_eq!(o.objects[0].model, Some(a), "the better view's model stays");
    // Seen clearly more of it: the new view's model replaces the old one.
    let (o, again) = t.update(&[det(b, 0.802, 1.0)], &f, &lib, &cfg);
    assert_eq!(again, ids);
    assert_eq!(o.objects[0].model, Some(b));
    // Another model 30 cm away is another object.
    let (o, other) = t.update(&[det(b, 0.802, 1.0), det(c, 0.5, 1.0)], &f, &lib, &cfg);
    assert_eq!(other[0], ids[0]);
    assert_ne!(other[1], ids[0]);
    assert_eq!(o.discovered, vec![other[1]]);
}

/// The frame after a pick shows the held object in the air. Told what the
/// robot holds and where the tool is, perception masks it like the robot;
/// not told, it takes it for a new object floating above the table.
#[test]
fn an_object_held_in_the_air_is_not_a_new_object() {
    for mask in [true, false] {
        held_in_the_air(mask);
    }
}

fn held_in_the_air(mask: bool) {
    let (s, world) = free_wall_scene();
    let lib = s.library();
    let mut told = Perception::new(PerceptionConfig::default(), lib.clone()).unwrap();
    let first = told.process(&frame(&world, 1, mask), None).unwrap().objects;
    let mut untold = told.clone();
    let wall_model = s.object(ObjectId(2)).unwrap().model;
    let wall = first
        .objects
        .iter()
        .find(|o| o.model == Some(wall_model))
        .map(|o| o.id)
        .expect("the wall is recognised");
    // Grasped at its centre and lifted 25 cm, in the camera's view.
    let mut lifted = world.clone();
    let at = lifted.pose(ObjectId(2)).unwrap();
    lifted.attach(ObjectId(2), Isometry3::identity()).unwrap();
    let tool = Isometry3::translation(0.0, 0.0, 0.25) * at;
    lifted.move_held(&tool);
    let f = frame(&lifted, 2, mask);
    // Lifting the wall may reveal what it hid; only what floats is wrong.
    let floating = |o: &rummage_msgs::objects::PerceivedObjects| -> Vec<ObjectId> {
        o.objects
            .iter()
            .filter(|x| x.pose.position[2] > at.translation.z + 0.18)
            .map(|x| x.id)
            .collect()
    };
    let phantom = untold.process(&f, None).unwrap().objects;
    let ghosts = floating(&phantom);
    // With the instance mask the held wall's pixels form a segment of
    // their own (from depth alone they did not here: nothing to compare).
    if mask {
        assert!(
            ghosts.iter().any(|g| phantom.discovered.contains(g)),
            "without the robot's word the held wall looks new: {ghosts:?}"
        );
    }
    let t = tool.translation.vector;
    let out = told
        .process_holding(&f, None, Some((wall, [t.x, t.y, t.z])))
        .unwrap()
        .objects;
    assert!(
        floating(&out).is_empty(),
        "mask={mask}: wall {wall} at {:?}: {:?}",
        at.translation,
        out.objects
            .iter()
            .map(|o| (o.id, o.model, o.pose.position, o.status))
            .collect::<Vec<_>>()
    );
}
