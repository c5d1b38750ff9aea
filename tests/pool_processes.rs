//! The worker pool over real `rummage serve motion-planner` processes: a
//! worker killed in the middle of a batch loses no request, and a
//! malformed query is answered with an error.

use rummage_bus::{Bus, BusConfig, Router, WorkerPool};
use rummage_msgs::motion::{PlanGoal, PlanReply, PlanRequest, PlanResolution};
use std::time::Duration;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_worker_loses_no_request() {
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), &format!("pool{}", std::process::id()));
    let bus = Bus::open(&cfg).await.unwrap();
    let keys = bus.keys().clone();
    let problem = rummage::cli::bench_motion::sensed_problems(10, 1)
        .unwrap()
        .remove(0);
    let lib = problem.library.clone();
    let q = bus.queryable(&keys.models()).await.unwrap();
    tokio::spawn(async move {
        while let Some(i) = q.recv().await {
            let _ = i.reply(&lib).await;
        }
    });
    let spawn = |id: &str| {
        rummage::cli::bench_motion::spawn_motion_worker(
            std::path::Path::new(env!("CARGO_BIN_EXE_rummage")),
            router.endpoint(),
            &cfg.cell,
            id,
        )
        .unwrap()
    };
    let mut victim = spawn("victim");
    let _survivor = spawn("survivor");
    let pool = WorkerPool::new(&bus, Duration::from_secs(30))
        .await
        .unwrap();
    assert_eq!(pool.wait_for(2, Duration::from_secs(30)).await, 2);
    bus.put(&keys.objects(), &problem.objects).await.unwrap();
    bus.put(&keys.map_voxels(), &problem.map).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;

    let reqs: Vec<PlanRequest> = (0..40)
        .map(|i| {
            let o = &problem.objects.objects[i % problem.objects.objects.len()];
            PlanRequest {
                request_id: i as u64,
                map_version: problem.map.version,
                objects_version: problem.objects.version,
                start: problem.start.clone(),
                held: None,
                goal: if i % 2 == 0 {
                    PlanGoal::Pick { object: o.id }
                } else {
                    PlanGoal::GraspCheck { object: o.id }
                },
                resolution: PlanResolution::default(),
                seed: i as u64,
                budget_ms: 2000,
                strict_unseen: false,
            }
        })
        .collect();
    // Freeze the victim so the requests the pool gives it are certainly in
    // flight, then kill it mid-batch.
    let pid = victim.id().unwrap().to_string();
    assert!(std::process::Command::new("kill")
        .args(["-STOP", &pid])
        .status()
        .unwrap()
        .success());
    let reqs_again = reqs.clone();
    let p = pool.clone();
    let batch = tokio::spawn(async move { p.request_all::<PlanRequest, PlanReply>(reqs).await });
    tokio::time::sleep(Duration::from_millis(300)).await;
    victim.kill().await.unwrap();
    let replies = tokio::time::timeout(Duration::from_secs(120), batch)
        .await
        .unwrap()
        .unwrap();
    assert_eq!(replies.len(), 40);
    for (i, r) in replies.iter().enumerate() {
        let r = r
            .as_ref()
            .unwrap_or_else(|e| panic!("request {i} lost: {e}"));
        assert_eq!(r.request_id, i as u64);
        // The frozen victim answered nothing: its share was re-sent.
        assert_eq!(r.worker, "survivor");
    }
    // After the kill the pool only knows the survivor.
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(pool.live(), vec!["survivor".to_string()]);

    // A malformed query gets an error reply naming it, and the worker
    // goes on answering: a plain query of one request reads the first of
    // its (position-stamped) replies.
    let key = keys.motion_worker("survivor").unwrap();
    let bad = bus
        .query_bytes(
            &key,
            Some((
                b"not a plan request".to_vec(),
                zenoh::bytes::Encoding::default(),
            )),
            Duration::from_secs(10),
        )
        .await;
    match bad {
        Err(rummage_bus::BusError::Remote { message, .. }) => {
            assert!(message.contains("malformed plan request"), "{message}")
        }
        other => panic!("expected an error reply, got {other:?}"),
    }
    let one: PlanReply = bus
        .query(&key, &reqs_again[0], Duration::from_secs(30))
        .await
        .unwrap();
    assert_eq!((one.request_id, one.worker.as_str()), (0, "survivor"));
}
