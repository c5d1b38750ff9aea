//! Perception and mapping as services: a simulated camera feeds frames over
//! Zenoh, perception recognises objects, mapping publishes the occlusion map.

use rummage::serve::{config::Config, run_service, Service};
use rummage_bus::{Bus, BusConfig, Router};
use rummage_msgs::map::{MapSummary, VoxelMap};
use rummage_msgs::objects::PerceivedObjects;
use rummage_sim::{generate, GenerateOptions, World};
use std::time::Duration;
use tokio::sync::watch;

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn frames_become_objects_and_maps_over_zenoh() {
    let router = Router::start_local().await.unwrap();
    let bus_cfg = BusConfig::client_of(router.endpoint(), "sense");
    let scene = generate(&GenerateOptions {
        objects: 8,
        seed: 2,
        ..Default::default()
    })
    .unwrap();
    let world = World::new(scene.clone());

    // The model library owner (the robot driver in a full system).
    let owner = Bus::open(&bus_cfg).await.unwrap();
    let models = owner.queryable(&owner.keys().models()).await.unwrap();
    let library = scene.library();
    tokio::spawn(async move {
        while let Some(q) = models.recv().await {
            q.reply(&library).await.unwrap();
        }
    });

    let (stop_tx, stop) = watch::channel(false);
    let cfg = Config {
        bus: bus_cfg.clone(),
        ..Default::default()
    };
    let mut handles = Vec::new();
    for s in [Service::Perception, Service::Mapping] {
        let bus = Bus::open(&bus_cfg).await.unwrap();
        let (cfg, stop) = (cfg.clone(), stop.clone());
        handles.push(tokio::spawn(
            async move { run_service(s, bus, cfg, stop).await },
        ));
    }

    let client = Bus::open(&bus_cfg).await.unwrap();
    let keys = client.keys().clone();
    let maps = client
        .subscribe::<VoxelMap>(&keys.map_voxels())
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;

    // A malformed frame first: counted and dropped, the service keeps going.
    let cam_key = keys.rgbd(&scene.camera.name).unwrap();
    client
        .put_raw(&cam_key, b"not a frame".to_vec())
        .await
        .unwrap();
    let view = world.render(320, 320, &[]);
    let frame = view.to_frame(&scene.camera, 1, 0, true, true);
    client.put(&cam_key, &frame).await.unwrap();

    let (map, _) = tokio::time::timeout(Duration::from_secs(20), maps.recv())
        .await
        .expect("a map arrives")
        .unwrap();
    assert_eq!(map.frame_seq, 1);
    let states = map.expand().unwrap();
    assert!(states
        .iter()
        .any(|s| matches!(s, rummage_msgs::map::VoxelState::Occluded { .. })));
    assert!(states
        .iter()
        .any(|s| matches!(s, rummage_msgs::map::VoxelState::Free)));

    let summary: MapSummary = client
        .query_json(&keys.map_summary(), Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(summary.version, map.version);
    assert!(summary.occluded > 0 && summary.free > 0 && summary.encoded_bytes > 0);
    assert!(!summary.stacks.is_empty());

    let objs: PerceivedObjects = client
        .query_empty(&keys.objects(), Duration::from_secs(5))
        .await
        .unwrap();
    let visible = scene
        .objects
        .iter()
        .filter(|o| view.count_label(rummage_msgs::sensor::LABEL_OBJECT_BASE + o.id.0) > 40)
        .count();
    assert!(
        objs.objects.len() >= visible.saturating_sub(1),
        "{} perceived, {visible} well visible",
        objs.objects.len()
    );
    let target_model = scene
        .model_of(scene.object(scene.target).unwrap())
        .unwrap()
        .id;
    assert!(
        objs.objects.iter().all(|o| o.model != Some(target_model)),
        "the hidden target is not perceived"
    );

    stop_tx.send(true).unwrap();
    for h in handles {
        tokio::time::timeout(Duration::from_secs(10), h)
            .await
            .unwrap()
            .unwrap()
            .unwrap();
    }
}
