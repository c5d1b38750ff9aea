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
        prior: None,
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
            // A query carries one request or a chunk of a batch.
            let batch: Vec<JointState> = incoming.decode_batch().unwrap();
            for (k, js) in batch.iter().enumerate() {
                tokio::time::sleep(delay(js)).await;
                let mut reply = js.clone();
                reply.names = vec![id.clone()];
                reply.velocities = vec![now_s()];
                let _ = incoming.reply_item(k, &reply).await;
            }
        }
    });
    token
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pool_spreads_requests_and_survives_a_vanishing_worker() {
    spreads_and_survives_a_vanishing_worker(false).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pool_on_the_routers_own_session_spreads_requests_and_survives_a_vanishing_worker() {
    spreads_and_survives_a_vanishing_worker(true).await;
}

/// Two workers share a batch and a vanishing third one's request is
/// re-sent, with the pool on a client session or on the router's own
/// (`on_router`), whose liveliness and replies reach it without a socket.
async fn spreads_and_survives_a_vanishing_worker(on_router: bool) {
    let router = Router::start_local().await.unwrap();
    let cell = if on_router { "t3r" } else { "t3" };
    let cfg = BusConfig::client_of(router.endpoint(), cell);
    let client = if on_router {
        router.bus(cell).unwrap()
    } else {
        Bus::open(&cfg).await.unwrap()
    };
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

/// What a [`spawn_counting_worker`] saw: the most requests it held at
/// once (the one it answers and those waiting behind it) and the number
/// of requests each query carried.
#[derive(Default)]
struct Seen {
    held: usize,
    most: usize,
    chunks: Vec<usize>,
}

/// A worker like [`spawn_worker`] that records what it was sent ([`Seen`]).
async fn spawn_counting_worker(
    bus: Bus,
    id: &str,
    delay: Duration,
) -> (
    zenoh::liveliness::LivelinessToken,
    std::sync::Arc<std::sync::Mutex<Seen>>,
) {
    use std::sync::{Arc, Mutex};
    let (q, token) = declare_worker(&bus, id).await;
    let seen = Arc::new(Mutex::new(Seen::default()));
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let s = seen.clone();
    tokio::spawn(async move {
        while let Some(incoming) = q.recv().await {
            let batch: Vec<JointState> = incoming.decode_batch().unwrap();
            {
                let mut g = s.lock().unwrap();
                g.held += batch.len();
                g.most = g.most.max(g.held);
                g.chunks.push(batch.len());
            }
            if tx.send((incoming, batch)).is_err() {
                break;
            }
        }
    });
    let s = seen.clone();
    tokio::spawn(async move {
        while let Some((incoming, batch)) = rx.recv().await {
            for (k, js) in batch.iter().enumerate() {
                tokio::time::sleep(delay).await;
                let _ = incoming.reply_item(k, js).await;
                s.lock().unwrap().held -= 1;
            }
        }
    });
    (token, seen)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_batch_goes_in_shrinking_chunks_and_keeps_the_next_waiting_at_a_busy_worker() {
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), "t5");
    let client = Bus::open(&cfg).await.unwrap();
    // (chunk_max, prefetch) → the most requests held at once and each
    // query's size, for 5 requests to one worker. Chunks are half the
    // waiting requests (3 of 5, then 1 of 2 and 1 of 1); the next is sent
    // while the worker still plans the last of the previous one.
    for (chunk_max, prefetch, most, chunks) in [
        (8, 1, 3, vec![3, 1, 1]),
        (1, 1, 2, vec![1; 5]),
        (1, 0, 1, vec![1; 5]),
    ] {
        let bus = Bus::open(&cfg).await.unwrap();
        let id = format!("c{chunk_max}p{prefetch}");
        let (token, seen) =
            spawn_counting_worker(bus.clone(), &id, Duration::from_millis(150)).await;
        let pool = rummage_bus::WorkerPool::new(&client, Duration::from_secs(5))
            .await
            .unwrap()
            .with_chunk_max(chunk_max)
            .with_prefetch(prefetch);
        assert_eq!(pool.wait_for(1, Duration::from_secs(5)).await, 1);
        let replies: Vec<Result<JointState, _>> = pool.request_all((0..5).map(js).collect()).await;
        for (i, r) in replies.into_iter().enumerate() {
            assert_eq!(r.unwrap().stamp_ns, i as u64);
        }
        {
            let g = seen.lock().unwrap();
            assert_eq!(
                (g.most, &g.chunks),
                (most, &chunks),
                "requests held at once and per query with chunk_max {chunk_max}, prefetch {prefetch}"
            );
        }
        drop(token);
        bus.close().await.unwrap();
        // The next round's pool must not see this worker.
        while pool.live().contains(&id) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }
}

/// A worker that answers only the first request of each query, then
/// ends the query (`vanish`: and leaves, closing its session).
async fn spawn_cutting_worker(
    bus: Bus,
    id: &str,
    vanish: bool,
) -> std::sync::Arc<std::sync::Mutex<Vec<usize>>> {
    let (q, token) = declare_worker(&bus, id).await;
    let chunks = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let (c, id) = (chunks.clone(), id.to_string());
    tokio::spawn(async move {
        while let Some(incoming) = q.recv().await {
            let batch: Vec<JointState> = incoming.decode_batch().unwrap();
            c.lock().unwrap().push(batch.len());
            tokio::time::sleep(Duration::from_millis(30)).await;
            let mut reply = batch[0].clone();
            reply.names = vec![id.clone()];
            let _ = incoming.reply_item(0, &reply).await;
            if vanish && batch.len() > 1 {
                // Let the answer leave before the session closes.
                tokio::time::sleep(Duration::from_millis(200)).await;
                drop(incoming);
                drop(token);
                bus.close().await.unwrap();
                return;
            }
        }
    });
    chunks
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_chunk_cut_short_is_sent_again() {
    let router = Router::start_local().await.unwrap();
    let cfg = BusConfig::client_of(router.endpoint(), "t6");
    let client = Bus::open(&cfg).await.unwrap();
    // A worker that ends each query after its first answer: the rest of
    // every chunk comes back to the pool and is sent again, until each
    // request has been the first of a query.
    let chunks = spawn_cutting_worker(Bus::open(&cfg).await.unwrap(), "cut", false).await;
    let pool = rummage_bus::WorkerPool::new(&client, Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(pool.wait_for(1, Duration::from_secs(5)).await, 1);
    let replies: Vec<Result<JointState, _>> = pool.request_all((0..6).map(js).collect()).await;
    for (i, r) in replies.into_iter().enumerate() {
        assert_eq!(r.unwrap().stamp_ns, i as u64);
    }
    let seen = chunks.lock().unwrap().clone();
    assert!(seen.iter().any(|&n| n > 1), "chunks were sent: {seen:?}");
    assert_eq!(seen.len(), 6, "one query answered per request: {seen:?}");

    // A worker that leaves after the first answer of a chunk: the
    // unanswered rest go to the other worker.
    let cfg = BusConfig::client_of(router.endpoint(), "t7");
    let client = Bus::open(&cfg).await.unwrap();
    spawn_cutting_worker(Bus::open(&cfg).await.unwrap(), "a-leaves", true).await;
    let _stays = spawn_worker(
        Bus::open(&cfg).await.unwrap(),
        "b-stays",
        Duration::from_millis(30),
    )
    .await;
    let pool = rummage_bus::WorkerPool::new(&client, Duration::from_secs(5))
        .await
        .unwrap();
    assert_eq!(pool.wait_for(2, Duration::from_secs(5)).await, 2);
    let replies: Vec<Result<JointState, _>> = pool.request_all((0..8).map(js).collect()).await;
    let by: Vec<String> = replies
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            let r = r.unwrap();
            assert_eq!(r.stamp_ns, i as u64);
            r.names[0].clone()
        })
        .collect();
    assert_eq!(by[0], "a-leaves", "{by:?}");
    assert!(by[1..].iter().all(|w| w == "b-stays"), "{by:?}");
    assert_eq!(pool.live(), vec!["b-stays".to_string()]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn presence_follows_announced_services_and_waits_for_them() {
    use rummage_bus::presence::names::{MAPPING, PERCEPTION};
    use rummage_bus::Presence;
    let (_router, a, b) = pair("t-presence").await;
    let other_cell = Bus::open(&BusConfig::client_of(_router.endpoint(), "t-other"))
        .await
        .unwrap();
    let _elsewhere = other_cell.announce(MAPPING).await.unwrap();
    let early = a.announce(PERCEPTION).await.unwrap();
    // Declared before the watch: seen through the history.
    let p = Presence::watch(&b).await.unwrap();
    let missing = p
        .wait_for(&[PERCEPTION, MAPPING], Duration::from_millis(500))
        .await;
    assert_eq!(
        missing,
        vec![MAPPING.to_string()],
        "another cell's mapping does not count"
    );
    // Announced while waiting: the wait ends with it.
    let a2 = a.clone();
    let late = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(200)).await;
        a2.announce(MAPPING).await.unwrap()
    });
    let missing = p
        .wait_for(&[PERCEPTION, MAPPING], Duration::from_secs(10))
        .await;
    assert!(missing.is_empty(), "{missing:?}");
    let late = late.await.unwrap();
    assert_eq!(
        p.alive().into_iter().collect::<Vec<_>>(),
        vec![MAPPING.to_string(), PERCEPTION.to_string()]
    );
    // A dropped token is gone.
    drop(early);
    let t = std::time::Instant::now();
    while p.missing(&[PERCEPTION]).is_empty() && t.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(
        p.missing(&[PERCEPTION, MAPPING]),
        vec![PERCEPTION.to_string()]
    );
    drop(late);
}

#[tokio::test(flavor = "multi_thread")]
async fn a_service_that_does_not_come_up_is_waited_for_once() {
    use rummage_bus::presence::names::PERCEPTION;
    use rummage_bus::Presence;
    use std::time::Instant;
    let (_router, a, b) = pair("t-wait-once").await;
    let p = Presence::watch(&b).await.unwrap();
    let short = Duration::from_millis(300);
    let t = Instant::now();
    assert_eq!(
        p.wait_once_for(&[PERCEPTION], short).await,
        vec![PERCEPTION]
    );
    assert!(t.elapsed() >= short, "the first call waits");
    // Given up: a later call returns at once, even with a long deadline.
    let t = Instant::now();
    let missing = p
        .wait_once_for(&[PERCEPTION], Duration::from_secs(20))
        .await;
    assert_eq!(missing, vec![PERCEPTION]);
    assert!(t.elapsed() < Duration::from_secs(10), "{:?}", t.elapsed());
    // It comes up and goes again: it is waited for again.
    let token = a.announce(PERCEPTION).await.unwrap();
    let t = Instant::now();
    while !p.missing(&[PERCEPTION]).is_empty() && t.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(p.wait_once_for(&[PERCEPTION], short).await.is_empty());
    drop(token);
    let t = Instant::now();
    while p.missing(&[PERCEPTION]).is_empty() && t.elapsed() < Duration::from_secs(10) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let a2 = a.clone();
    let back = tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(300)).await;
        a2.announce(PERCEPTION).await.unwrap()
    });
    let t = Instant::now();
    let missing = p
        .wait_once_for(&[PERCEPTION], Duration::from_secs(20))
        .await;
    assert!(missing.is_empty(), "{missing:?}");
    assert!(
        t.elapsed() >= Duration::from_millis(250),
        "it waited for it"
    );
    drop(back.await.unwrap());
}

/// A subscriber whose owner stops reading must not block its session:
/// its queue drops the oldest messages (counted) and the session keeps
/// receiving on its other subscriptions. With Zenoh's blocking FIFO the
/// reader's transport stalled and the router closed it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_nobody_reads_does_not_block_its_session() {
    let (_router, a, b) = pair("t-unread").await;
    let flood = b.subscribe::<JointState>("t-unread/flood").await.unwrap();
    let ping = b.subscribe::<JointState>("t-unread/ping").await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut big = js(0);
    big.names = vec!["x".repeat(64 * 1024)];
    for n in 0..1500 {
        big.stamp_ns = n;
        tokio::time::timeout(Duration::from_secs(10), a.put("t-unread/flood", &big))
            .await
            .expect("a put blocked: the unread subscriber stalled the cell")
            .unwrap();
    }
    a.put("t-unread/ping", &js(7)).await.unwrap();
    let (m, _) = tokio::time::timeout(Duration::from_secs(10), ping.recv())
        .await
        .expect("the reader's session stopped receiving")
        .unwrap();
    assert_eq!(m, js(7));
    // Everything beyond the queue was dropped oldest-first: the newest
    // message is still there.
    let (last, _) = flood.recv_latest().await.unwrap();
    assert_eq!(last.stamp_ns, 1499);
    assert!(flood.dropped() >= 1500 - rummage_bus::DEFAULT_QUEUE as u64);
    assert_eq!(b.overflowed(), flood.dropped());
}
