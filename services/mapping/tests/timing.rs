//! Map update time and message size on paper-protocol scenes.

mod common;

use common::{scene, truth_frame};
use rummage_mapping::bench::measure;
use rummage_mapping::MappingConfig;
use rummage_sim::World;

#[test]
fn update_is_fast_and_the_map_is_small() {
    let scenes: Vec<_> = [6usize, 10, 14]
        .iter()
        .map(|&n| {
            let s = scene(n, 2);
            let lf = truth_frame(&World::new(s.clone()), 1, 0.0, 0.0, &[]);
            (s.library(), lf)
        })
        .collect();
    let f = measure(&MappingConfig::default(), &scenes, 10).unwrap();
    eprintln!("mapping figures: {}", serde_json::to_string(&f).unwrap());
    assert_eq!(f.voxels, 40 * 70 * 30);
    // Generous bound for unoptimised test builds; the release figure is reported separately.
    assert!(f.map_update_ms_median < 50.0, "{f:?}");
    assert!(f.map_bytes > 0 && f.map_bytes < 200_000, "{f:?}");
}
