//! `rummage bench motion` and `rummage bench parallel`.

use super::bench::median_p95;
use super::cpu_time::ThreadTimes;
use anyhow::{Context, Result};
use clap::Args;
use rummage_bus::{Bus, BusConfig, Router, WorkerPool};
use rummage_mapping::{MappingConfig, OcclusionMap};
use rummage_motion_planner::bench::{MotionFigures, MotionProblem};
use rummage_motion_planner::{Planner, PlannerConfig, PlanningScene};
use rummage_msgs::motion::{PlanGoal, PlanOutcome, PlanReply, PlanRequest, PlanResolution};
use rummage_msgs::objects::{ModelLibrary, ObjectModel, PerceivedObjects};
use rummage_msgs::ModelId;
use rummage_perception::{Perception, PerceptionConfig};
use rummage_robot::RobotModel;
use rummage_sim::{generate, GenerateOptions, World};
use serde::Serialize;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Arguments of `bench motion`.
#[derive(Args, Debug)]
pub struct MotionBenchArgs {
    /// Objects per scene (paper protocol).
    #[arg(long, default_value_t = 14)]
    pub objects: usize,
    /// Scenes.
    #[arg(long, default_value_t = 6)]
    pub scenes: u64,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
    /// Plan with the `[motion_planner.planner]` settings of this
    /// configuration file (the services' file; other sections are read
    /// and checked but not used) instead of the defaults.
    #[arg(long, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
}

/// Arguments of `bench parallel`.
#[derive(Args, Debug)]
pub struct ParallelBenchArgs {
    /// Objects per scene.
    #[arg(long, default_value_t = 14)]
    pub objects: usize,
    /// Scenes (each contributes one grasp check and one pick per object).
    #[arg(long, default_value_t = 3)]
    pub scenes: u64,
    /// Rounds of (1 worker, 2 workers) over every scene, the order
    /// alternating; the figures are the rounds' medians (this machine's
    /// timings vary from round to round, and bursts of load from
    /// elsewhere last seconds: 15 rounds gave medians of 1.62-1.85x over
    /// 13 runs, 40 rounds 1.70-1.81x over 7). A round takes about 2 s.
    #[arg(long, default_value_t = 40)]
    pub rounds: usize,
    /// The most requests the pool sends in one query (1: one query per
    /// request); the task planner's `plan_chunk_max`.
    #[arg(long, default_value_t = 8)]
    pub chunk_max: usize,
    /// Which session the pool sends through: `router`, the router's own
    /// (the pool in the router's process, as with `rummage serve
    /// task-planner --host-router` and in `rummage up`), or `client`, a
    /// client session of its own (the pool in a process apart from the
    /// router, as with a stand-alone `rummage router`).
    #[arg(long, value_enum, default_value_t = PoolSession::Router)]
    pub pool_session: PoolSession,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
}

/// Where the pool of `bench parallel` sends from.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PoolSession {
    /// The router's own session.
    Router,
    /// A client session of the router, in the router's process.
    Client,
}

/// Renders each scene, runs perception and mapping on the frame, and
/// returns the planner inputs (never the ground truth).
pub fn sensed_problems(objects: usize, scenes: u64) -> Result<Vec<MotionProblem>> {
    let home = RobotModel::default_sda10f().home().to_vec();
    let mut out = Vec::new();
    for seed in 0..scenes {
        let s = generate(&GenerateOptions {
            objects,
            seed,
            ..Default::default()
        })?;
        let world = World::new(s.clone());
        let cam = &s.camera;
        let frame = world
            .render(cam.intrinsics.width, cam.intrinsics.height, &[])
            .to_frame(cam, 1, 0, true, true);
        let mut p = Perception::new(PerceptionConfig::default(), s.library())?;
        let sensed = p.process(&frame, None)?;
        let mut m = OcclusionMap::new(MappingConfig::default(), s.library())?;
        m.update(&sensed.labelled)?;
        out.push(MotionProblem {
            library: s.library(),
            objects: sensed.objects,
            map: m.to_message(),
            start: home.clone(),
        });
    }
    Ok(out)
}

/// The planner settings `bench motion` plans with: the
/// `[motion_planner.planner]` section of the configuration file `path`
/// (the service's settings), or the service's defaults.
pub fn bench_planner_config(path: Option<&std::path::Path>) -> Result<PlannerConfig> {
    Ok(match path {
        Some(path) => {
            crate::serve::config::Config::load(path)?
                .motion_planner
                .planner
        }
        None => crate::inprocess::default_motion_config(),
    })
}

/// Runs `bench motion`.
pub fn motion_bench(a: &MotionBenchArgs) -> Result<MotionFigures> {
    let cfg = bench_planner_config(a.config.as_deref())?;
    let problems = sensed_problems(a.objects, a.scenes)?;
    let planner = Planner::new(cfg);
    Ok(rummage_motion_planner::bench_motion(
        &planner,
        &problems,
        PlanResolution::default(),
        1,
    ))
}

/// Figures of `bench parallel`.
#[derive(Serialize, Debug)]
pub struct ParallelFigures {
    /// Requests in the batch.
    pub requests: usize,
    /// The session the pool sent through (`--pool-session`).
    pub pool_session: PoolSession,
    /// Rounds measured.
    pub rounds: usize,
    /// Batch wall time with one worker process (s), median of the rounds.
    pub one_worker_s: f64,
    /// Batch wall time with two worker processes (s), median of the rounds.
    pub two_workers_s: f64,
    /// Throughput ratio (one-worker time ÷ two-worker time), median of the
    /// rounds' ratios.
    pub speedup_2_workers: f64,
    /// Each round's throughput ratio.
    pub speedup_rounds: Vec<f64>,
    /// The same batches planned in this process, without messaging, by one
    /// thread (s), median of the rounds.
    pub in_process_1_thread_s: f64,
    /// The same by two threads, each with its own copy of the scene as
    /// each worker process has, taking the next request as they finish
    /// (s), median of the rounds.
    pub in_process_2_threads_s: f64,
    /// `in_process_1_thread_s` over `in_process_2_threads_s`, median of the
    /// rounds' ratios: how far planning alone scales on this machine, the
    /// bound of `speedup_2_workers` that messaging costs eat into.
    pub in_process_speedup_2_threads: f64,
    /// Each round's in-process ratio.
    pub in_process_speedup_rounds: Vec<f64>,
    /// The speedup two ideal workers (cores of their own, no messaging)
    /// would reach on the batches, each taking the next request in order,
    /// with the one-thread in-process planning times, median of the
    /// rounds: below 2 by the batch's tail alone.
    pub schedule_bound_2_workers: f64,
    /// Median request latency with one worker (ms).
    pub latency_ms_median_1: f64,
    /// Median request latency with two workers (ms).
    pub latency_ms_median_2: f64,
    /// The workers' summed planning time per batch with one worker (s),
    /// median of the rounds: the batch's work.
    pub planning_s_1: f64,
    /// The same with two workers: above `planning_s_1` when the planning
    /// waits for a core (compare `worker_main_cpu_s_2`).
    pub planning_s_2: f64,
    /// CPU time of this process (the pool's client and the router; the
    /// other set-up's router and session idle meanwhile) per request
    /// during the batches with one worker (ms), median of the rounds;
    /// absent where the OS does not report threads' CPU time.
    pub client_cpu_ms_per_request_1: Option<f64>,
    /// The same with two workers.
    pub client_cpu_ms_per_request_2: Option<f64>,
    /// CPU time of the workers' main threads (where they decode, plan and
    /// answer) during the batches with one worker (s), median of the
    /// rounds: below `planning_s_1` by the time planning waited for a core.
    pub worker_main_cpu_s_1: Option<f64>,
    /// The same with two workers.
    pub worker_main_cpu_s_2: Option<f64>,
    /// CPU time of the workers' other threads (Zenoh's) per request during
    /// the batches with one worker (ms), median of the rounds.
    pub worker_other_cpu_ms_per_request_1: Option<f64>,
    /// The same with two workers.
    pub worker_other_cpu_ms_per_request_2: Option<f64>,
    /// Context switches of this process's threads (the pool's client and
    /// the router) per request during the batches with one worker, median
    /// of the rounds: how often the messaging puts a thread to sleep and
    /// wakes it, steadier from run to run than its CPU time.
    pub client_switches_per_request_1: Option<f64>,
    /// The same with two workers.
    pub client_switches_per_request_2: Option<f64>,
    /// Context switches of all the workers' threads per request during
    /// the batches with one worker, median of the rounds.
    pub worker_switches_per_request_1: Option<f64>,
    /// The same with two workers.
    pub worker_switches_per_request_2: Option<f64>,
}

/// One figure's values per worker count (index: workers − 1).
type PerCount = [Vec<f64>; 2];

/// What one batch run measured.
struct BatchRun {
    /// Summed batch wall time (s).
    wall_s: f64,
    /// Requests sent.
    requests: usize,
    /// The workers' planning time of each answered request (ms).
    planning_ms: Vec<f64>,
    /// This process's CPU time during the batches (s).
    client_cpu_s: Option<f64>,
    /// The workers' main threads' CPU time during the batches (s).
    worker_main_cpu_s: Option<f64>,
    /// The workers' CPU time during the batches (s).
    worker_cpu_s: Option<f64>,
    /// This process's context switches during the batches.
    client_switches: Option<u64>,
    /// The workers' context switches during the batches.
    worker_switches: Option<u64>,
}

/// Runs `bench parallel`: the same batches through the pool (on the
/// session `--pool-session` names) with 1 and 2 worker processes
/// (`rummage serve motion-planner`) over Zenoh, `rounds` times. Both set-ups (each its own router and workers) stand through
/// every round and take turns scene by scene, the order alternating, so
/// the two batches of a scene run a moment apart; a round's speedup is
/// its one-worker time over its two-worker time, and the figures are the
/// rounds' medians. After a scene's two pool batches, the same requests
/// are planned in this process without messaging, on one thread and on
/// two ([`local_batch`]), which bounds what the pool can reach here.
pub fn parallel_bench(a: &ParallelBenchArgs) -> Result<ParallelFigures> {
    let problems = sensed_problems(a.objects, a.scenes)?;
    let exe = std::env::current_exe().context("locating the rummage binary")?;
    let rounds = a.rounds.max(1);
    crate::serve::runtime()?.block_on(async move {
        let (mut one, mut two, mut speedups) = (vec![], vec![], vec![]);
        let (mut lat1, mut lat2) = (vec![], vec![]);
        let (mut busy1, mut busy2) = (vec![], vec![]);
        // Per worker count: client CPU per request (ms), the workers' main
        // threads' CPU (s), their other threads' CPU per request (ms).
        let (mut client, mut main, mut other) = (
            PerCount::default(),
            PerCount::default(),
            PerCount::default(),
        );
        // Per worker count: this process's and the workers' context
        // switches per request.
        let (mut client_sw, mut worker_sw) = (PerCount::default(), PerCount::default());
        let mut requests = 0;
        // Both set-ups stand through every round (the idle one's workers
        // wait without planning), so the two batches of a pair run a
        // moment apart and a burst of load from elsewhere on the machine
        // is less likely to fall on only one of them.
        let mut setups = Vec::new();
        for workers in [1, 2] {
            setups.push(Setup::start(&exe, &problems, workers, a.chunk_max, a.pool_session).await?);
        }
        // The same batches planned in this process without messaging.
        let planner = Planner::new(crate::inprocess::default_motion_config());
        let local = problems
            .iter()
            .map(|p| {
                PlanningScene::build(
                    &p.library,
                    &p.objects,
                    Some(&p.map),
                    &planner.config().scene_rules(),
                )
            })
            .collect::<Result<Vec<_>, _>>()
            .context("building the benchmark scenes")?;
        let (mut local1, mut local2, mut local_speedups) = (vec![], vec![], vec![]);
        let mut bounds = vec![];
        let mut version = 0;
        for round in 0..rounds {
            let mut runs = [BatchRun::zero(), BatchRun::zero()];
            let mut lt = [0.0f64; 2];
            // One thread's planning times, and how long two ideal workers
            // would take for them in order.
            let (mut work, mut scheduled) = (0.0, 0.0);
            for (pi, p) in problems.iter().enumerate() {
                version += 1;
                for s in &setups {
                    s.publish(p, pi, version).await?;
                }
                // Let the workers build the scene before the batch.
                tokio::time::sleep(Duration::from_millis(300)).await;
                let order = if (round + pi) % 2 == 0 {
                    [1, 2]
                } else {
                    [2, 1]
                };
                for workers in order {
                    let run = setups[workers - 1].batch(p, pi, version).await?;
                    runs[workers - 1].absorb(run);
                }
                let scene = &local[pi];
                let reqs = batch_requests(p, pi, scene.map_version(), scene.objects_version());
                for threads in order {
                    let (wall, answers) = tokio::task::block_in_place(|| {
                        local_batch(&planner, scene, &reqs, threads)
                    });
                    lt[threads - 1] += wall;
                    if threads == 1 {
                        let d: Vec<f64> = answers.iter().map(|a| a.1).collect();
                        work += d.iter().sum::<f64>();
                        scheduled += list_schedule(&d, 2);
                    }
                }
            }
            local1.push(lt[0]);
            local2.push(lt[1]);
            local_speedups.push(lt[0] / lt[1].max(1e-9));
            bounds.push(work / scheduled.max(1e-9));
            let mut t = [0.0; 2];
            for (w, run) in runs.into_iter().enumerate() {
                let workers = w + 1;
                let (s, n, lat) = (run.wall_s, run.requests, run.planning_ms);
                requests = n;
                t[workers - 1] = s;
                let busy = lat.iter().sum::<f64>() / 1e3;
                let per_request = |cpu_s: f64| cpu_s * 1e3 / n.max(1) as f64;
                if let Some(c) = run.client_cpu_s {
                    client[workers - 1].push(per_request(c));
                }
                if let (Some(all), Some(m)) = (run.worker_cpu_s, run.worker_main_cpu_s) {
                    main[workers - 1].push(m);
                    other[workers - 1].push(per_request(all - m));
                }
                let switches = |n_sw: u64| n_sw as f64 / n.max(1) as f64;
                if let Some(c) = run.client_switches {
                    client_sw[workers - 1].push(switches(c));
                }
                if let Some(w) = run.worker_switches {
                    worker_sw[workers - 1].push(switches(w));
                }
                if workers == 1 {
                    lat1.extend(lat);
                    busy1.push(busy);
                } else {
                    lat2.extend(lat);
                    busy2.push(busy);
                }
            }
            tracing::info!(
                round,
                one_worker_s = t[0],
                two_workers_s = t[1],
                speedup = t[0] / t[1].max(1e-9),
                in_process_speedup = lt[0] / lt[1].max(1e-9),
                "bench parallel round"
            );
            one.push(t[0]);
            two.push(t[1]);
            speedups.push(t[0] / t[1].max(1e-9));
        }
        for s in setups {
            s.stop().await;
        }
        let med = |v: &[f64]| median_p95(v.to_vec()).0;
        let med_some = |v: &[f64]| (!v.is_empty()).then(|| med(v));
        Ok(ParallelFigures {
            requests,
            pool_session: a.pool_session,
            rounds,
            one_worker_s: med(&one),
            two_workers_s: med(&two),
            speedup_2_workers: med(&speedups),
            speedup_rounds: speedups,
            in_process_1_thread_s: med(&local1),
            in_process_2_threads_s: med(&local2),
            in_process_speedup_2_threads: med(&local_speedups),
            in_process_speedup_rounds: local_speedups,
            schedule_bound_2_workers: med(&bounds),
            latency_ms_median_1: med(&lat1),
            latency_ms_median_2: med(&lat2),
            planning_s_1: med(&busy1),
            planning_s_2: med(&busy2),
            client_cpu_ms_per_request_1: med_some(&client[0]),
            client_cpu_ms_per_request_2: med_some(&client[1]),
            worker_main_cpu_s_1: med_some(&main[0]),
            worker_main_cpu_s_2: med_some(&main[1]),
            worker_other_cpu_ms_per_request_1: med_some(&other[0]),
            worker_other_cpu_ms_per_request_2: med_some(&other[1]),
            client_switches_per_request_1: med_some(&client_sw[0]),
            client_switches_per_request_2: med_some(&client_sw[1]),
            worker_switches_per_request_1: med_some(&worker_sw[0]),
            worker_switches_per_request_2: med_some(&worker_sw[1]),
        })
    })
}

/// Starts `exe serve motion-planner` as worker `id` of `cell`, a client of
/// the router at `endpoint`, logging warnings only; killed when dropped.
pub fn spawn_motion_worker(
    exe: &std::path::Path,
    endpoint: &str,
    cell: &str,
    id: &str,
) -> std::io::Result<tokio::process::Child> {
    tokio::process::Command::new(exe)
        .args([
            "serve",
            "motion-planner",
            "--connect",
            endpoint,
            "--cell",
            cell,
            "--worker-id",
            id,
        ])
        .env("RUST_LOG", "warn")
        .kill_on_drop(true)
        .spawn()
}

impl BatchRun {
    /// Nothing measured yet (every figure known, at zero).
    fn zero() -> BatchRun {
        BatchRun {
            wall_s: 0.0,
            requests: 0,
            planning_ms: Vec::new(),
            client_cpu_s: Some(0.0),
            worker_main_cpu_s: Some(0.0),
            worker_cpu_s: Some(0.0),
            client_switches: Some(0),
            worker_switches: Some(0),
        }
    }

    /// Adds `other`'s figures to these (a figure either lacks stays unknown).
    fn absorb(&mut self, other: BatchRun) {
        fn sum<T: std::ops::Add<Output = T>>(a: Option<T>, b: Option<T>) -> Option<T> {
            Some(a? + b?)
        }
        self.wall_s += other.wall_s;
        self.requests += other.requests;
        self.planning_ms.extend(other.planning_ms);
        self.client_cpu_s = sum(self.client_cpu_s, other.client_cpu_s);
        self.worker_main_cpu_s = sum(self.worker_main_cpu_s, other.worker_main_cpu_s);
        self.worker_cpu_s = sum(self.worker_cpu_s, other.worker_cpu_s);
        self.client_switches = sum(self.client_switches, other.client_switches);
        self.worker_switches = sum(self.worker_switches, other.worker_switches);
    }
}

/// The batch of problem `pi` (`p`): a grasp check and a pick per object,
/// numbered from `pi` × 1000, against the given versions.
fn batch_requests(
    p: &MotionProblem,
    pi: usize,
    map_version: u64,
    objects_version: u64,
) -> Vec<PlanRequest> {
    p.objects
        .objects
        .iter()
        .flat_map(|o| {
            [
                PlanGoal::GraspCheck { object: o.id },
                PlanGoal::Pick { object: o.id },
            ]
        })
        .enumerate()
        .map(|(i, goal)| PlanRequest {
            request_id: (pi * 1000 + i) as u64,
            map_version,
            objects_version,
            start: p.start.clone(),
            held: None,
            goal,
            resolution: PlanResolution::default(),
            seed: i as u64,
            budget_ms: 2000,
            strict_unseen: false,
        })
        .collect()
}

/// Plans `reqs` against `scene` on `threads` threads of this process, each
/// with its own copy of the scene (its caches empty, as a worker's are for
/// a new scene) and taking the next request when it finishes one; returns
/// the wall time (s) and the outcomes with each one's planning time (s), in
/// request order.
fn local_batch(
    planner: &Planner,
    scene: &PlanningScene,
    reqs: &[PlanRequest],
    threads: usize,
) -> (f64, Vec<(PlanOutcome, f64)>) {
    let copies: Vec<PlanningScene> = (0..threads.max(1)).map(|_| scene.clone()).collect();
    let next = AtomicUsize::new(0);
    let t = Instant::now();
    let mut answered: Vec<(usize, (PlanOutcome, f64))> = std::thread::scope(|sc| {
        let handles: Vec<_> = copies
            .iter()
            .map(|copy| {
                let next = &next;
                sc.spawn(move || {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(r) = reqs.get(i) else { break out };
                        let t = Instant::now();
                        let outcome = planner.plan(copy, r);
                        out.push((i, (outcome, t.elapsed().as_secs_f64())));
                    }
                })
            })
            .collect();
        // A planning thread that panicked is a bug: the panic goes on
        // rather than a figure over fewer requests.
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    let wall = t.elapsed().as_secs_f64();
    answered.sort_by_key(|(i, _)| *i);
    (wall, answered.into_iter().map(|(_, o)| o).collect())
}

/// How long `workers` ideal workers take for jobs of the given durations,
/// each taking the next job in order when it finishes one (no messaging,
/// no sharing of the machine): the batch's own tail.
fn list_schedule(durations: &[f64], workers: usize) -> f64 {
    let mut free_at = vec![0.0f64; workers.max(1)];
    for d in durations {
        if let Some(w) = free_at.iter_mut().min_by(|a, b| a.total_cmp(b)) {
            *w += d;
        }
    }
    free_at.into_iter().fold(0.0, f64::max)
}

/// Model ids of one scene of [`scenes_library`] start at its index times this.
const SCENE_MODEL_STRIDE: u32 = 1000;

/// Scene `pi`'s model `m` in [`scenes_library`].
fn scene_model(pi: usize, m: ModelId) -> ModelId {
    ModelId(pi as u32 * SCENE_MODEL_STRIDE + m.0)
}

/// Every problem's models in one library, problem `pi`'s renumbered by
/// [`scene_model`].
fn scenes_library(problems: &[MotionProblem]) -> ModelLibrary {
    let models = problems
        .iter()
        .enumerate()
        .flat_map(|(pi, p)| {
            p.library.models.iter().map(move |m| ObjectModel {
                id: scene_model(pi, m.id),
                ..m.clone()
            })
        })
        .collect();
    ModelLibrary { models }
}

/// Problem `pi`'s perceived objects under `version`, naming their models
/// as [`scenes_library`] does.
fn scene_objects(p: &MotionProblem, pi: usize, version: u64) -> PerceivedObjects {
    let mut objects = p.objects.clone();
    objects.version = version;
    for o in &mut objects.objects {
        o.model = o.model.map(|m| scene_model(pi, m));
    }
    objects
}

/// One worker count's standing set-up: a fresh router, this process's
/// session and pool on it, the model library served, and the worker
/// processes.
struct Setup {
    router: Router,
    bus: Bus,
    pool: WorkerPool,
    children: Vec<tokio::process::Child>,
    pids: Vec<Option<u32>>,
    serve: tokio::task::JoinHandle<()>,
    /// The bus is the router's own session.
    shares_router: bool,
}

impl Setup {
    /// Starts `workers` worker processes of `exe` on a new router and
    /// the pool on `pool_session`, and waits until the pool sees them all.
    async fn start(
        exe: &std::path::Path,
        problems: &[MotionProblem],
        workers: usize,
        chunk_max: usize,
        pool_session: PoolSession,
    ) -> Result<Setup> {
        let router = Router::start_local().await?;
        let cfg = BusConfig::client_of(router.endpoint(), &format!("bench{workers}"));
        let bus = match pool_session {
            PoolSession::Router => router.bus(&cfg.cell)?,
            PoolSession::Client => Bus::open(&cfg).await?,
        };
        // A worker fetches the library once, and every generated scene
        // has its own models under the same ids: serve them all, each
        // scene's under its own ids (see `publish`).
        let lib = scenes_library(problems);
        let q = bus.queryable(&bus.keys().models()).await?;
        let serve = tokio::spawn(async move {
            while let Some(i) = q.recv().await {
                let _ = i.reply(&lib).await;
            }
        });
        let mut children = Vec::new();
        for w in 0..workers {
            children.push(
                spawn_motion_worker(exe, router.endpoint(), &cfg.cell, &format!("b{w}"))
                    .context("starting a worker process")?,
            );
        }
        let pids = children.iter().map(|c| c.id()).collect();
        let pool = WorkerPool::new(&bus, Duration::from_secs(60))
            .await?
            .with_chunk_max(chunk_max);
        anyhow::ensure!(
            pool.wait_for(workers, Duration::from_secs(30)).await >= workers,
            "workers did not come up"
        );
        Ok(Setup {
            router,
            bus,
            pool,
            children,
            pids,
            serve,
            shares_router: pool_session == PoolSession::Router,
        })
    }

    /// Publishes problem `p`'s inputs under `version`, as the mapping
    /// service would publish a new scene.
    /// Problem `pi`'s objects name their models by the ids of
    /// [`scenes_library`].
    async fn publish(&self, p: &MotionProblem, pi: usize, version: u64) -> Result<()> {
        let keys = self.bus.keys();
        let objects = scene_objects(p, pi, version);
        let mut map = p.map.clone();
        map.version = version;
        map.objects_version = version;
        self.bus.put(&keys.objects(), &objects).await?;
        self.bus.put(&keys.map_voxels(), &map).await?;
        Ok(())
    }

    /// One batch of problem `p`'s requests ([`batch_requests`]) against
    /// `version`, measured.
    async fn batch(&self, p: &MotionProblem, pi: usize, version: u64) -> Result<BatchRun> {
        let reqs = batch_requests(p, pi, version, version);
        let requests = reqs.len();
        // This process's threads and each worker's, before and after.
        let cpu_now = || {
            let workers: Vec<Option<ThreadTimes>> = self
                .pids
                .iter()
                .map(|p| p.and_then(ThreadTimes::of))
                .collect();
            (ThreadTimes::own(), workers)
        };
        let before = cpu_now();
        let t = Instant::now();
        let replies: Vec<Result<PlanReply, _>> = self.pool.request_all(reqs).await;
        let wall_s = t.elapsed().as_secs_f64();
        let after = cpu_now();
        let (own, own_switches) = match (&before.0, &after.0) {
            (Some(b), Some(a)) => (Some(a.since(b).0), Some(a.switches_since(b))),
            _ => (None, None),
        };
        // (all threads' CPU, main threads' CPU, switches), summed over workers.
        let mut workers = Some((0, 0, 0));
        for (b, a) in before.1.iter().zip(&after.1) {
            workers = match (workers, b, a) {
                (Some((all, main, sw)), Some(b), Some(a)) => {
                    let (da, dm) = a.since(b);
                    Some((all + da, main + dm, sw + a.switches_since(b)))
                }
                _ => None,
            };
        }
        let secs = |ns: u64| ns as f64 / 1e9;
        Ok(BatchRun {
            wall_s,
            requests,
            planning_ms: replies
                .into_iter()
                .filter_map(|r| r.ok())
                .map(|r| r.planning_ms)
                .filter(|v| v.is_finite())
                .collect(),
            client_cpu_s: own.map(secs),
            worker_main_cpu_s: workers.map(|w| secs(w.1)),
            worker_cpu_s: workers.map(|w| secs(w.0)),
            client_switches: own_switches,
            worker_switches: workers.map(|w| w.2),
        })
    }

    /// Stops the workers, the session and the router.
    async fn stop(mut self) {
        self.serve.abort();
        for c in &mut self.children {
            let _ = c.kill().await;
        }
        // A bus on the router's session closes with the router.
        if !self.shares_router {
            self.bus.close().await.ok();
        }
        self.router.close().await.ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn list_scheduling_gives_each_job_to_the_worker_free_first() {
        // 3 | 1 then 1 → worker 2 (free at 1), then 2 → worker 2 (free at 2).
        assert_eq!(list_schedule(&[3.0, 1.0, 1.0, 2.0], 2), 4.0);
        assert_eq!(list_schedule(&[3.0, 1.0, 1.0, 2.0], 1), 7.0);
        // A long job last leaves the other worker idle.
        assert_eq!(list_schedule(&[1.0, 1.0, 4.0], 2), 5.0);
        assert_eq!(list_schedule(&[], 2), 0.0);
    }

    #[test]
    fn bench_motion_plans_with_the_configuration_files_planner_settings() {
        let dir = std::env::temp_dir().join(format!("rummage-bench-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good.toml");
        std::fs::write(
            &good,
            "[motion_planner.planner]\nik_arm_angle_after = 7\n[mapping.map]\n",
        )
        .unwrap();
        let cfg = bench_planner_config(Some(&good)).unwrap();
        assert_eq!(cfg.ik_arm_angle_after, 7);
        // Everything else keeps the service's defaults.
        let defaults = bench_planner_config(None).unwrap();
        assert_ne!(defaults.ik_arm_angle_after, 7);
        assert_eq!(
            PlannerConfig {
                ik_arm_angle_after: defaults.ik_arm_angle_after,
                ..cfg
            },
            defaults
        );
        let bad = dir.join("bad.toml");
        std::fs::write(
            &bad,
            "[motion_planner.planner]\nik_arm_angle_after = \"x\"\n",
        )
        .unwrap();
        let e = format!("{:#}", bench_planner_config(Some(&bad)).unwrap_err());
        assert!(
            e.contains("bad.toml") && e.contains("motion_planner.planner.ik_arm_angle_after"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_scenes_library_gives_each_scene_its_own_models() {
        let ps = sensed_problems(5, 2).unwrap();
        let lib = scenes_library(&ps);
        assert_eq!(
            lib.models.len(),
            ps.iter().map(|p| p.library.models.len()).sum::<usize>()
        );
        let mut differ = false;
        for (pi, p) in ps.iter().enumerate() {
            for o in &scene_objects(p, pi, 7).objects {
                let Some(m) = o.model else { continue };
                let own = ps[pi]
                    .library
                    .get(ModelId(m.0 % SCENE_MODEL_STRIDE))
                    .unwrap();
                assert_eq!(lib.get(m).unwrap().shape, own.shape);
                differ |= ps[1 - pi].library.get(own.id).map(|x| x.shape) != Some(own.shape);
            }
        }
        assert!(
            differ,
            "the two scenes share every model: the test shows nothing"
        );
    }

    #[test]
    fn two_local_threads_answer_every_request_of_the_batch_as_one_does() {
        let p = &sensed_problems(5, 1).unwrap()[0];
        let planner = Planner::new(crate::inprocess::default_motion_config());
        let scene = PlanningScene::build(
            &p.library,
            &p.objects,
            Some(&p.map),
            &planner.config().scene_rules(),
        )
        .unwrap();
        let reqs = batch_requests(p, 0, scene.map_version(), scene.objects_version());
        assert_eq!(reqs.len(), 2 * p.objects.objects.len());
        let (_, one) = local_batch(&planner, &scene, &reqs, 1);
        let (_, two) = local_batch(&planner, &scene, &reqs, 2);
        assert_eq!(one.len(), reqs.len());
        assert_eq!(two.len(), reqs.len());
        let planned = |v: &[(PlanOutcome, f64)]| -> Vec<bool> {
            v.iter()
                .map(|o| matches!(o.0, PlanOutcome::Planned(_)))
                .collect()
        };
        assert!(one.iter().all(|o| o.1 > 0.0));
        assert_eq!(planned(&one), planned(&two));
        assert!(
            planned(&one).iter().any(|&b| b),
            "nothing planned: the test shows nothing"
        );
    }
}
