//! `rummage bench transport` and `rummage bench all`.

use super::bench::median_p95;
use anyhow::Result;
use clap::Args;
use rummage_bus::{Bus, BusConfig, Router};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{PlanFailure, PlanOutcome, PlanReply, PlanRequest};
use serde::Serialize;
use std::time::{Duration, Instant};

/// Arguments of `bench transport`.
#[derive(Args, Debug)]
pub struct TransportBenchArgs {
    /// Round trips per measurement.
    #[arg(long, default_value_t = 300)]
    pub iterations: usize,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
}

/// Figures of `bench transport` (round trips through a local router, µs).
#[derive(Serialize, Debug)]
pub struct TransportFigures {
    /// Bytes of the encoded plan request.
    pub plan_request_bytes: usize,
    /// Plan query round trip through the codec and the bus (median µs).
    pub plan_query_us_median: f64,
    /// Bare Zenoh get of the same payload size (median µs).
    pub bare_query_us_median: f64,
    /// Bytes of the encoded voxel map.
    pub map_bytes: usize,
    /// Voxel-map publication echoed back through the codec and the bus (median µs).
    pub map_pubsub_us_median: f64,
    /// Bare Zenoh put/subscribe echo of the same payload size (median µs).
    pub bare_pubsub_us_median: f64,
}

/// Runs `bench transport`.
pub fn transport_bench(a: &TransportBenchArgs) -> Result<TransportFigures> {
    let problem = super::bench_motion::sensed_problems(14, 1)?.remove(0);
    crate::serve::runtime()?.block_on(async move {
        let router = Router::start_local().await?;
        let cfg = BusConfig::client_of(router.endpoint(), "transport");
        let (client, server) = (Bus::open(&cfg).await?, Bus::open(&cfg).await?);
        let req = PlanRequest {
            request_id: 1,
            map_version: problem.map.version,
            objects_version: problem.objects.version,
            start: problem.start.clone(),
            held: None,
            goal: rummage_msgs::motion::PlanGoal::Home,
            resolution: Default::default(),
            seed: 0,
            budget_ms: 100,
            strict_unseen: false,
        };
        let plan_request_bytes = rummage_msgs::encode(&req)?.len();
        // Typed queryable answering immediately.
        let q = server.queryable("bench/plan").await?;
        tokio::spawn(async move {
            while let Some(i) = q.recv().await {
                if let Ok(r) = i.decode::<PlanRequest>() {
                    let reply = PlanReply {
                        request_id: r.request_id,
                        worker: "bench".into(),
                        outcome: PlanOutcome::Failed(PlanFailure::NoPath {
                            detail: String::new(),
                        }),
                        planning_ms: 0.0,
                    };
                    let _ = i.reply(&reply).await;
                }
            }
        });
        // Bare queryable: same payload size back.
        let bare = server
            .session()
            .declare_queryable("bench/bare")
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        tokio::spawn(async move {
            while let Ok(q) = bare.recv_async().await {
                let n = q.payload().map(|p| p.len()).unwrap_or(0);
                let _ = q.reply(q.key_expr().clone(), vec![0u8; n]).await;
            }
        });
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut typed = Vec::new();
        let mut raw = Vec::new();
        for _ in 0..a.iterations {
            let t = Instant::now();
            let _: PlanReply = client
                .query("bench/plan", &req, Duration::from_secs(5))
                .await?;
            typed.push(t.elapsed().as_secs_f64() * 1e6);
            let t = Instant::now();
            client
                .query_bytes(
                    "bench/bare",
                    Some((vec![7u8; plan_request_bytes], Default::default())),
                    Duration::from_secs(5),
                )
                .await?;
            raw.push(t.elapsed().as_secs_f64() * 1e6);
        }
        // Map publication echoed back.
        let map: VoxelMap = problem.map.clone();
        let map_bytes = rummage_msgs::encode(&map)?.len();
        let sub = server.subscribe::<VoxelMap>("bench/map").await?;
        let echo = server.clone();
        tokio::spawn(async move {
            while let Some((m, _)) = sub.recv().await {
                let _ = echo.put("bench/map_back", &m).await;
            }
        });
        let back = client.subscribe::<VoxelMap>("bench/map_back").await?;
        let bsub = server
            .session()
            .declare_subscriber("bench/raw")
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let s2 = server.session().clone();
        tokio::spawn(async move {
            while let Ok(sm) = bsub.recv_async().await {
                let _ = s2.put("bench/raw_back", sm.payload().clone()).await;
            }
        });
        let rback = client
            .session()
            .declare_subscriber("bench/raw_back")
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        tokio::time::sleep(Duration::from_millis(300)).await;
        let (mut typed_ps, mut raw_ps) = (Vec::new(), Vec::new());
        for _ in 0..a.iterations {
            let t = Instant::now();
            client.put("bench/map", &map).await?;
            tokio::time::timeout(Duration::from_secs(5), back.recv()).await?;
            typed_ps.push(t.elapsed().as_secs_f64() * 1e6);
            let t = Instant::now();
            client
                .session()
                .put("bench/raw", vec![1u8; map_bytes])
                .await
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            tokio::time::timeout(Duration::from_secs(5), rback.recv_async())
                .await?
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            raw_ps.push(t.elapsed().as_secs_f64() * 1e6);
        }
        client.close().await.ok();
        server.close().await.ok();
        router.close().await.ok();
        Ok(TransportFigures {
            plan_request_bytes,
            plan_query_us_median: median_p95(typed).0,
            bare_query_us_median: median_p95(raw).0,
            map_bytes,
            map_pubsub_us_median: median_p95(typed_ps).0,
            bare_pubsub_us_median: median_p95(raw_ps).0,
        })
    })
}

/// Arguments of `bench all`.
#[derive(Args, Debug)]
pub struct AllBenchArgs {
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
}

/// Every benchmark's figures.
#[derive(Serialize, Debug)]
pub struct AllFigures {
    /// `bench render`.
    pub render: super::bench::RenderFigures,
    /// `bench perception`.
    pub perception: super::bench::PerceptionBenchFigures,
    /// `bench motion`.
    pub motion: rummage_motion_planner::bench::MotionFigures,
    /// `bench parallel`.
    pub parallel: super::bench_motion::ParallelFigures,
    /// `bench transport`.
    pub transport: TransportFigures,
}

/// Runs every benchmark (smaller batches than their defaults) and prints one table.
pub fn all_bench(a: &AllBenchArgs) -> Result<AllFigures> {
    use super::bench::{PerceptionBenchArgs, RenderBenchArgs};
    use super::bench_motion::{MotionBenchArgs, ParallelBenchArgs};
    let render = super::bench::render_bench(&RenderBenchArgs {
        width: 640,
        height: 480,
        objects: 14,
        scenes: 5,
        repeats: 10,
        json: false,
    })?;
    let perception = super::bench::perception_bench(&PerceptionBenchArgs {
        objects: vec![6, 8, 10, 12, 14],
        scenes: 2,
        seed: 0,
        repeats: 5,
        json: false,
    })?;
    let motion = super::bench_motion::motion_bench(&MotionBenchArgs {
        objects: 14,
        scenes: 3,
        json: false,
        config: None,
    })?;
    let parallel = super::bench_motion::parallel_bench(&ParallelBenchArgs {
        objects: 14,
        scenes: 2,
        rounds: 1,
        chunk_max: 8,
        pool_session: super::bench_motion::PoolSession::Router,
        json: false,
    })?;
    let transport = transport_bench(&TransportBenchArgs {
        iterations: 200,
        json: false,
    })?;
    let rows = [
        ("render 640x480 median (ms)", render.render_ms_median),
        (
            "perception position error mean (mm)",
            perception.position_error_mm_mean,
        ),
        (
            "perception yaw error mean (deg)",
            perception.yaw_error_deg_mean,
        ),
        ("perception recognition rate", perception.recognition_rate),
        ("map update median (ms)", perception.map_update_ms_median),
        ("map message (bytes)", perception.map_bytes as f64),
        ("pick plan median (ms)", motion.pick_plan_ms_median),
        ("pick plan p95 (ms)", motion.pick_plan_ms_p95),
        ("pick success rate", motion.success_rate),
        ("collision checks per s", motion.checks_per_s),
        ("speedup with 2 workers", parallel.speedup_2_workers),
        ("plan query round trip (us)", transport.plan_query_us_median),
        ("bare query round trip (us)", transport.bare_query_us_median),
        ("map pub/sub echo (us)", transport.map_pubsub_us_median),
        ("bare pub/sub echo (us)", transport.bare_pubsub_us_median),
    ];
    println!("{:<40} {:>14}", "figure", "value");
    for (k, v) in rows {
        println!("{k:<40} {v:>14.3}");
    }
    let _ = a;
    Ok(AllFigures {
        render,
        perception,
        motion,
        parallel,
        transport,
    })
}
