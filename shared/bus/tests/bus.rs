//! Two client sessions through an embedded router on loopback.

use rummage_bus::{Bus, BusConfig, BusError, Router};
use rummage_msgs::robot::JointState;
use rummage_msgs::task::{TargetSpec, TaskReply, TaskRequest};
use std::time::Duration;

async fn pair(cell: &str) -> (Router, Bus, Bus) {
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), cell);
    let a = Bus::open(&cfg).await.unwrap();
    let b = Bus::open(&cfg).await.unwrap();
    (router, a, b)
}

fn js(n: u64) -> JointState {
    JointState {
        stamp_ns: n,
        names: vec!["j1".into()],
        positions: vec![n as f64],
        velocities: vec![],
        held: None,
        last_release: None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn typed_pub_sub_survives_malformed_messages() {
    let (_router, a, b) = pair("t1").await;
    let key = a.keys().joint_state();
    let sub = b.subscribe::<JointState>(&key).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    a.put(&key, &js(1)).await.unwrap();
    a.put_raw(&key, b"garbage".to_vec()).await.unwrap();
    a.put(&key, &js(2)).await.unwrap();
    let (m1, k1) = tokio::time::timeout(Duration::from_secs(5), sub.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(m1, js(1));
    assert_eq!(k1, key);
    let (m2, _) = tokio::time::timeout(Duration::from_secs(5), sub.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(m2, js(2));
    assert_eq!(b.malformed(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn typed_query_and_errors() {
    let (_router, a, b) = pair("t2").await;
    let key = a.keys().task_retrieve();
    let q = a.queryable(&key).await.unwrap();
    tokio::spawn(async move {
        while let Some(incoming) = q.recv().await {
            match incoming.decode::<TaskRequest>() {
                Ok(req) => {
                    let reply = match req.target {
                        TargetSpec::Name(n) => TaskReply::Accepted { task_id: n },
                        TargetSpec::Model(_) => TaskReply::Refused {
                            reason: "by name only".into(),
                        },
                    };
                    incoming.reply(&reply).await.unwrap();
                }
                Err(e) => incoming.reply_err(&e.to_string()).await.unwrap(),
            }
        }
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let req = TaskRequest {
        target: TargetSpec::Name("target".into()),
        algorithm: None,
        seed: None,
        time_limit_s: None,
    };
    let rep: TaskReply = b.query(&key, &req, Duration::from_secs(5)).await.unwrap();
    assert_eq!(
        rep,
        TaskReply::Accepted {
            task_id: "target".into()
        }
    );
    // A malformed request gets an error reply, and the queryable keeps serving.
    let err = b
        .query_bytes(
            &key,
            Some((b"nope".to_vec(), zenoh::bytes::Encoding::default())),
            Duration::from_secs(5),
        )
        .await;
    assert!(matches!(err, Err(BusError::Remote { .. })), "{err:?}");
    let rep: TaskReply = b.query(&key, &req, Duration::from_secs(5)).await.unwrap();
    assert!(matches!(rep, TaskReply::Accepted { .. }));
    assert_eq!(a.malformed(), 1);
    // Nobody answers here: a timeout, not a hang.
    let t = b
        .query::<TaskRequest, TaskReply>(
            &b.keys().planner_state(),
            &req,
            Duration::from_millis(300),
        )
        .await;
    assert!(matches!(t, Err(BusError::Timeout { .. })), "{t:?}");
}

/// A worker answering on its own key with a liveliness token, declared
/// after the queryable as the real worker does (a token seen before the
/// queryable reaches the router would draw a request nobody answers).
async fn spawn_worker(bus: Bus, id: &str, delay: Duration) -> zenoh::liveliness::LivelinessToken {
    spawn_worker_with(bus, id, move |_| delay).await
}

/// Worker `id`'s queryable on its own key, then its liveliness token.
async fn declare_worker(
    bus: &Bus,
    id: &str,
) -> (rummage_bus::Queryable, zenoh::liveliness::LivelinessToken) {
    let q = bus
        .queryable(&bus.keys().motion_worker(id).unwrap())
        .await
        .unwrap();
    let token = bus
        .session()
        .liveliness()
        .declare_token(bus.keys().motion_alive(id).unwrap())
        .await
        .unwrap();
    (q, token)
}

/// Seconds since the Unix epoch (the test workers stamp their answers).
fn now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// [`spawn_worker`] whose answer delay depends on the request. A reply
/// names the worker (`names`) and when it answered (`velocities`, [`now_s`]).
async fn spawn_worker_with(
    bus: Bus,
    id: &str,
    delay: impl Fn(&JointState) -> Duration + Send + 'static,
) -> zenoh::liveliness::LivelinessToken {
    let (q, token) = declare_worker(&bus, id).await;
    let id = id.to_string();
    tokio::spawn(async move {
        while let Some(incoming) = q.recv().await {
            let js: JointState = incoming.decode().unwrap();
            tokio::time::sleep(delay(&js)).await;
            let mut reply = js.clone();
            reply.names = vec![id.clone()];
            reply.velocities = vec![now_s()];
            let _ = incoming.reply(&reply).await;
        }
    });
    token
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pool_spreads_requests_and_survives_a_vanishing_worker() {
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), "t3");
    let client = Bus::open(&cfg).await.unwrap();
    let w1 = Bus::open(&cfg).await.unwrap();
    let w2 = Bus::open(&cfg).await.unwrap();
    let _t1 = spawn_worker(w1.clone(), "w1", Duration::from_millis(200)).await;
    let _t2 = spawn_worker(w2.clone(), "w2", Duration::from_millis(200)).await;
    let pool = rummage_bus::WorkerPool::new(&client, Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(pool.wait_for(2, Duration::from_secs(5)).await, 2);
    assert_eq!(pool.live(), vec!["w1".to_string(), "w2".to_string()]);
    let reqs: Vec<JointState> = (0..6).map(js).collect();
    let replies: Vec<Result<JointState, _>> = pool.request_all(reqs).await;
    let mut by = std::collections::BTreeMap::<String, usize>::new();
    for (i, r) in replies.into_iter().enumerate() {
        let r = r.unwrap();
        assert_eq!(r.stamp_ns, i as u64, "replies come back in request order");
        *by.entry(r.names[0].clone()).or_default() += 1;
    }
    assert_eq!(by.len(), 2, "both workers served: {by:?}");

    // A worker that vanishes mid-request: its requests are re-sent to the other.
    let slow = Bus::open(&cfg).await.unwrap();
    let token = spawn_worker(slow.clone(), "w0", Duration::from_secs(30)).await;
    assert_eq!(pool.wait_for(3, Duration::from_secs(5)).await, 3);
    let p2 = pool.clone();
    let pending = tokio::spawn(async move { p2.request::<JointState, JointState>(&js(99)).await });
    tokio::time::sleep(Duration::from_millis(400)).await;
    drop(token);
    slow.close().await.unwrap();
    let r = tokio::time::timeout(Duration::from_secs(8), pending)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert_eq!(r.stamp_ns, 99);
    assert_ne!(r.names[0], "w0");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pool_hands_the_next_request_to_the_worker_that_is_free() {
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), "t4");
    let client = Bus::open(&cfg).await.unwrap();
    // Request 0 takes 1.5 s, the others 20 ms each.
    let delay = |js: &JointState| Duration::from_millis(if js.stamp_ns == 0 { 1500 } else { 20 });
    let mut tokens = Vec::new();
    for id in ["w1", "w2"] {
        let bus = Bus::open(&cfg).await.unwrap();
        tokens.push(spawn_worker_with(bus, id, delay).await);
    }
    let pool = rummage_bus::WorkerPool::new(&client, Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(pool.wait_for(2, Duration::from_secs(5)).await, 2);
    let start = now_s();
    let replies: Vec<Result<JointState, _>> = pool.request_all((0..9).map(js).collect()).await;
    let replies: Vec<JointState> = replies.into_iter().map(|r| r.unwrap()).collect();
    // Handing requests out by count would leave every other one waiting
    // behind the long request, and so would a request queued at that
    // worker that the idle one did not take over. (Which of its first two
    // requests the busy worker receives first is up to the network.)
    for r in &replies[1..] {
        let waited = r.velocities[0] - start;
        assert!(
            waited < 1.0,
            "request {} was answered by {} after {waited:.2} s, behind the long one",
            r.stamp_ns,
            r.names[0]
        );
    }
    assert!(replies[0].velocities[0] - start >= 1.5);
}

/// A worker like [`spawn_worker`] that also records the most requests it
/// held at once (the one it answers and those waiting behind it).
async fn spawn_counting_worker(
    bus: Bus,
    id: &str,
    delay: Duration,
) -> (
    zenoh::liveliness::LivelinessToken,
    std::sync::Arc<std::sync::atomic::AtomicUsize>,
) {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;
    let (q, token) = declare_worker(&bus, id).await;
    let (held, most) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let (h, m) = (held.clone(), most.clone());
    tokio::spawn(async move {
        while let Some(incoming) = q.recv().await {
            let now = h.fetch_add(1, Ordering::SeqCst) + 1;
            m.fetch_max(now, Ordering::SeqCst);
            if tx.send(incoming).is_err() {
                break;
            }
        }
    });
    tokio::spawn(async move {
        while let Some(incoming) = rx.recv().await {
            let js: JointState = incoming.decode().unwrap();
            tokio::time::sleep(delay).await;
            let _ = incoming.reply(&js).await;
            held.fetch_sub(1, Ordering::SeqCst);
        }
    });
    (token, most)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_batch_keeps_the_next_request_waiting_at_a_busy_worker() {
    use std::sync::atomic::Ordering;
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), "t5");
    let client = Bus::open(&cfg).await.unwrap();
    for (prefetch, expected) in [(1, 2), (0, 1)] {
        let bus = Bus::open(&cfg).await.unwrap();
        let id = format!("p{prefetch}");
        let (token, most) =
            spawn_counting_worker(bus.clone(), &id, Duration::from_millis(150)).await;
        let pool = rummage_bus::WorkerPool::new(&client, Duration::from_secs(5))
            .await
            .unwrap()
            .with_prefetch(prefetch);
        assert_eq!(pool.wait_for(1, Duration::from_secs(5)).await, 1);
        let replies: Vec<Result<JointState, _>> = pool.request_all((0..5).map(js).collect()).await;
        for (i, r) in replies.into_iter().enumerate() {
            assert_eq!(r.unwrap().stamp_ns, i as u64);
        }
        assert_eq!(
            most.load(Ordering::SeqCst),
            expected,
            "requests held at once by the worker with prefetch {prefetch}"
        );
        drop(token);
        bus.close().await.unwrap();
        // The next round's pool must not see this worker.
        while pool.live().contains(&id) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}
