//! The worker pool over real `rummage serve motion-planner` processes: a
//! worker killed in the middle of a batch loses no request, a malformed
//! query is answered with an error, and a service hosting the router
//! (`--host-router`) serves the clients that connect to it.

use rummage_bus::{Bus, BusConfig, Router, WorkerPool};
use rummage_msgs::motion::{PlanGoal, PlanOutcome, PlanReply, PlanRequest, PlanResolution};
use std::time::Duration;

/// A sensed 10-object problem, its model library served on `bus` as the
/// robot driver serves it (workers fetch it when they start).
async fn serve_a_sensed_problem(bus: &Bus) -> rummage_motion_planner::bench::MotionProblem {
    let problem = rummage::cli::bench_motion::sensed_problems(10, 1)
        .unwrap()
        .remove(0);
    let lib = problem.library.clone();
    let q = bus.queryable(&bus.keys().models()).await.unwrap();
    tokio::spawn(async move {
        while let Some(i) = q.recv().await {
            let _ = i.reply(&lib).await;
        }
    });
    problem
}

/// Pick (even `i`) or grasp check (odd) `i` of `problem`'s objects, in turn.
fn request(problem: &rummage_motion_planner::bench::MotionProblem, i: usize) -> PlanRequest {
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
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killed_worker_loses_no_request() {
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), &format!("pool{}", std::process::id()));
    // The pool on the router's own session, as the task planner of
    // `rummage up` and `bench parallel` send (the shared/bus tests cover
    // a pool on a client session).
    let bus = router.bus(&cfg.cell).unwrap();
    let keys = bus.keys().clone();
    let problem = serve_a_sensed_problem(&bus).await;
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

    let reqs: Vec<PlanRequest> = (0..40).map(|i| request(&problem, i)).collect();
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_service_hosting_the_router_serves_the_clients_that_connect_to_it() {
    let ep = rummage_bus::free_local_endpoint().unwrap();
    let cell = format!("host{}", std::process::id());
    let mut host = tokio::process::Command::new(env!("CARGO_BIN_EXE_rummage"))
        .args(["serve", "motion-planner", "--host-router", "--listen", &ep])
        .args(["--cell", &cell, "--worker-id", "host"])
        .env("RUST_LOG", "warn")
        .kill_on_drop(true)
        .spawn()
        .unwrap();
    // A client of the worker's process, once its router listens.
    let cfg = BusConfig::client_of(&ep, &cell);
    let mut bus = None;
    for _ in 0..60 {
        if let Ok(b) = Bus::open(&cfg).await {
            bus = Some(b);
            break;
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    let bus = bus.expect("the hosted router never listened");
    let keys = bus.keys().clone();
    let problem = serve_a_sensed_problem(&bus).await;
    let pool = WorkerPool::new(&bus, Duration::from_secs(30))
        .await
        .unwrap();
    assert_eq!(pool.wait_for(1, Duration::from_secs(30)).await, 1);
    assert_eq!(pool.live(), vec!["host".to_string()]);
    bus.put(&keys.objects(), &problem.objects).await.unwrap();
    bus.put(&keys.map_voxels(), &problem.map).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    let reqs: Vec<PlanRequest> = (0..6).map(|i| request(&problem, i)).collect();
    let replies = pool.request_all::<PlanRequest, PlanReply>(reqs).await;
    let mut planned = 0;
    for (i, r) in replies.iter().enumerate() {
        let r = r
            .as_ref()
            .unwrap_or_else(|e| panic!("request {i} lost: {e}"));
        assert_eq!((r.request_id, r.worker.as_str()), (i as u64, "host"));
        planned += matches!(r.outcome, PlanOutcome::Planned(_)) as usize;
    }
    // The worker had the map and objects it was sent: some pick planned.
    assert!(planned > 0, "nothing planned: {replies:?}");
    host.kill().await.unwrap();
}
