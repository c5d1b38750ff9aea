//! The safety property on generated scenes: no voxel marked free is inside
//! any true object, and the target's voxels are never free.

mod common;

use common::{samples, scene, truth_frame};
use nalgebra::Isometry3;
use rummage_mapping::{MappingConfig, OcclusionMap};
use rummage_msgs::map::VoxelState;
use rummage_msgs::ObjectId;
use rummage_sim::World;

fn check_safe(map: &OcclusionMap, world: &World, what: &str) -> usize {
    let (states, _) = map.states();
    let g = *map.grid();
    let target = world.scene().target;
    let mut free = 0;
    for (idx, st) in states.iter().enumerate() {
        if *st != VoxelState::Free {
            continue;
        }
        free += 1;
        for p in samples(&g, idx) {
            if let Some(o) = world.point_in_object(&p) {
                panic!(
                    "{what}: free voxel {:?} has sample {p:?} inside object {o}{}",
                    g.ijk(idx),
                    if o == target { " (the target)" } else { "" }
                );
            }
        }
    }
    free
}

/// A free-standing object (supports nothing), not the target.
fn removable(world: &World) -> Option<ObjectId> {
    let target = world.scene().target;
    world
        .objects()
        .map(|(id, _, _)| id)
        .find(|&id| id != target && world.supported_by(id).is_empty())
}

#[test]
fn free_voxels_are_never_inside_true_objects() {
    let mut scenes = 0;
    let mut min_free = usize::MAX;
    for n in 6..=14 {
        for seed in 0..3u64 {
            let s = scene(n, seed);
            let mut world = World::new(s.clone());
            let mut map = OcclusionMap::new(MappingConfig::default(), s.library()).unwrap();
            // Pose estimates off by 4 mm and 3°: safety must not rely on them.
            let lf = truth_frame(&world, 1, 0.004, 0.05, &[]);
            map.update(&lf).unwrap();
            let free = check_safe(&map, &world, &format!("n={n} seed={seed} frame 1"));
            min_free = min_free.min(free);
            // Remove an object (carried away): the belief drops it.
            let gone = removable(&world).expect("some object supports nothing");
            world.attach(gone, Isometry3::identity()).unwrap();
            world.remove_held();
            let known: Vec<ObjectId> = lf
                .objects
                .objects
                .iter()
                .map(|o| o.id)
                .filter(|&id| id != gone)
                .collect();
            let lf2 = truth_frame(&world, 2, 0.004, 0.05, &known);
            map.update(&lf2).unwrap();
            check_safe(&map, &world, &format!("n={n} seed={seed} frame 2"));
            scenes += 1;
        }
    }
    assert_eq!(scenes, 27);
    assert!(min_free > 10_000, "maps see free space: min {min_free}");
}
