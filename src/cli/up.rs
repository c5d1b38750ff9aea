//! `rummage up`: the whole system on one machine, one retrieval, a report.

use super::algorithm::EvalAlgorithm;
use super::prior::PriorArgs;
use crate::images::write_rgb_png;
use crate::serve::{self, config::Config, run_service, Service};
use anyhow::{Context, Result};
use clap::Args;
use rummage_bus::{Bus, BusConfig, Router, WorkerPool};
use rummage_msgs::objects::PerceivedObjects;
use rummage_msgs::robot::DriverStats;
use rummage_msgs::sensor::RgbdFrame;
use rummage_msgs::task::{
    ActionOutcome, MoveCounts, Phase, PlannerState, TargetPrior, TargetSpec, TaskEvent, TaskReply,
    TaskRequest,
};
use rummage_task_planner::PlaceRegion;
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Arguments of `rummage up`.
#[derive(Args, Debug, Clone)]
pub struct UpArgs {
    /// Scene file to simulate.
    #[arg(long, conflicts_with_all = ["objects", "seed"])]
    pub scene: Option<PathBuf>,
    /// Generate a paper-protocol scene with this many objects.
    #[arg(long, default_value_t = 10)]
    pub objects: usize,
    /// Seed of the generated scene (and of the planner).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seed of the planner's randomised choices, when it should differ from
    /// `--seed` (or with `--scene`, where `--seed` is not allowed).
    #[arg(long)]
    pub planner_seed: Option<u64>,
    /// Retrieval algorithm: rc-heuristic, rc-uniform, random, or the
    /// evaluation-only clairvoyant (rc-heuristic given the target's true
    /// position, read from the simulated world, as a point prior).
    #[arg(long, default_value = "rc-heuristic")]
    pub algorithm: EvalAlgorithm,
    /// Motion-planner workers.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Time limit of the retrieval (s): planning wall time plus simulated
    /// execution time (about 9.5 s per action with the default timing).
    #[arg(long, default_value_t = 900.0)]
    pub time_limit: f64,
    /// Write report.json, camera images, dependency graphs (with the perceived
    /// objects at each) and the action log here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Print the report as one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
    /// Run every service as its own OS process (`rummage serve …`) instead of in this process.
    #[arg(long)]
    pub processes: bool,
    /// Configuration file (TOML) for the services.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Execution time scale: 0 = instant, 1 = real time.
    #[arg(long, default_value_t = 0.0)]
    pub time_scale: f64,
    /// Where objects may be put down: `workspace` (the paper's rule),
    /// `table` (the simulated table top beside the workspace too) or
    /// `X0,Y0,X1,Y1` (m) [default: the configuration's, `workspace`].
    #[arg(long, value_name = "REGION")]
    pub place_region: Option<PlaceRegion>,
    /// Where the target probably is (`--near`, `--region`, `--behind`).
    #[command(flatten)]
    pub prior: PriorArgs,
}

/// The report of one retrieval.
#[derive(Serialize, Debug, Clone)]
pub struct Report {
    /// Target retrieved.
    pub success: bool,
    /// Algorithm.
    pub algorithm: String,
    /// Objects in the scene.
    pub objects: usize,
    /// Actions executed.
    pub actions: usize,
    /// Executed relocations of objects that are not the target (places and
    /// put-backs; see [`MoveCounts`]).
    pub moves: u64,
    /// Distinct objects relocated.
    pub objects_moved: u64,
    /// The most relocations of any one object.
    pub max_moves_one_object: u64,
    /// Planning time (s).
    pub planning_s: f64,
    /// (Simulated) execution time (s).
    pub execution_s: f64,
    /// Wall-clock time of the retrieval (s).
    pub wall_s: f64,
    /// Trajectories the driver refused because they would have collided
    /// with the true world (its pre-flight check; nothing moved).
    pub collisions: u64,
    /// Trajectories the driver refused.
    pub refusals: u64,
    /// Of those, the ones its map pre-flight refused (the motion meets
    /// space the map does not show free).
    pub map_refusals: u64,
    /// Executed trajectories cleared only by the own-shadow allowance.
    pub own_shadow_trajectories: u64,
    /// Failure reason, if any.
    pub failure: Option<String>,
    /// Timed out.
    pub timed_out: bool,
    /// Scene seed.
    pub seed: u64,
    /// Motion-planner workers.
    pub workers: usize,
    /// Malformed messages seen by the launcher's client.
    pub malformed: u64,
    /// The final planner state (action log, last graph).
    pub state: Option<PlannerState>,
}

/// Runs `rummage up`.
pub fn up(a: UpArgs) -> Result<ExitCode> {
    let report = serve::runtime()?.block_on(run_up(a.clone(), true))?;
    if a.json {
        let mut slim = report.clone();
        slim.state = None;
        println!("{}", serde_json::to_string(&slim)?);
    }
    Ok(if report.success {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Starts everything, runs one retrieval, stops everything; returns the report.
pub async fn run_up(a: UpArgs, verbose: bool) -> Result<Report> {
    let mut cfg = match &a.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    if let Some(r) = a.place_region {
        cfg.task_planner.planner.place_region = r;
        cfg.cover_place_region();
    }
    cfg.robot_driver.scene = a.scene.clone();
    cfg.robot_driver.objects = a.objects;
    cfg.robot_driver.seed = a.seed;
    cfg.robot_driver.time_scale = a.time_scale;
    let scene = cfg.robot_driver.load_scene()?;
    let n_objects = scene.objects.len();
    let prior = task_prior(&a, &scene)?;
    let router = Router::start_local().await?;
    cfg.bus = BusConfig {
        cell: format!("up{}", std::process::id()),
        ..BusConfig::client_of(router.endpoint(), "x")
    };
    let (stop_tx, stop) = watch::channel(false);

    let mut tasks = Vec::new();
    let mut children = Vec::new();
    let mut services = vec![
        Service::RobotDriver,
        Service::Perception,
        Service::Mapping,
        Service::TaskPlanner,
    ];
    services.extend(std::iter::repeat_n(
        Service::MotionPlanner,
        a.workers.max(1),
    ));
    if a.processes {
        let exe = std::env::current_exe()?;
        let dir = std::env::temp_dir().join(format!("rummage-up-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        let cfg_path = dir.join("rummage.toml");
        std::fs::write(&cfg_path, toml::to_string_pretty(&cfg)?)?;
        for (i, s) in services.iter().enumerate() {
            let name = clap::ValueEnum::to_possible_value(s)
                .map(|v| v.get_name().to_string())
                .unwrap_or_default();
            let mut cmd = tokio::process::Command::new(&exe);
            cmd.arg("serve")
                .arg(&name)
                .arg("--config")
                .arg(&cfg_path)
                .kill_on_drop(true);
            if *s == Service::MotionPlanner {
                cmd.args(["--worker-id", &format!("p{i}")]);
            }
            children.push(
                cmd.spawn()
                    .with_context(|| format!("starting `rummage serve {name}`"))?,
            );
        }
    } else {
        for s in services.iter().copied() {
            // The task planner's pool sends every plan request: it runs on
            // the router's own session, as `serve task-planner
            // --host-router` does, one hop shorter each way.
            let bus = if s == Service::TaskPlanner {
                router.bus(&cfg.bus.cell)?
            } else {
                Bus::open(&cfg.bus).await?
            };
            let (cfg, stop) = (cfg.clone(), stop.clone());
            tasks.push(tokio::spawn(
                async move { run_service(s, bus, cfg, stop).await },
            ));
        }
    }

    let client = Bus::open(&cfg.bus).await?;
    let result = drive(&a, &client, n_objects, prior, verbose).await;

    // Stop everything cleanly.
    let _ = stop_tx.send(true);
    for t in tasks {
        match tokio::time::timeout(Duration::from_secs(10), t).await {
            Ok(Ok(Err(e))) => tracing::warn!(error = %e, "a service ended with an error"),
            Err(_) => tracing::warn!("a service did not stop in time"),
            _ => {}
        }
    }
    for mut c in children {
        if let Some(pid) = c.id() {
            let _ = tokio::process::Command::new("kill")
                .arg("-TERM")
                .arg(pid.to_string())
                .status()
                .await;
        }
        if tokio::time::timeout(Duration::from_secs(5), c.wait())
            .await
            .is_err()
        {
            let _ = c.kill().await;
        }
    }
    client.close().await.ok();
    router.close().await.ok();
    result
}

/// The prior of the task request: the flags' (`--near`, `--region`,
/// `--behind`), or for `clairvoyant` a point prior at the target's true
/// position in the simulated scene (the two do not combine).
fn task_prior(a: &UpArgs, scene: &rummage_sim::Scene) -> Result<Option<TargetPrior>> {
    if a.algorithm != EvalAlgorithm::Clairvoyant {
        return Ok(a.prior.prior());
    }
    anyhow::ensure!(
        a.prior.is_empty(),
        "--algorithm clairvoyant sets its own prior (the target's true position): \
         drop --near, --region and --behind"
    );
    let target = scene
        .object(scene.target)
        .with_context(|| format!("the scene has no target object {:?}", scene.target))?;
    let [x, y, _] = target.pose.position;
    tracing::info!(
        x,
        y,
        "clairvoyant: point prior at the target's true position"
    );
    Ok(a.algorithm.prior([x, y]))
}

async fn drive(
    a: &UpArgs,
    client: &Bus,
    n_objects: usize,
    prior: Option<TargetPrior>,
    verbose: bool,
) -> Result<Report> {
    let keys = client.keys().clone();
    let events = client
        .session()
        .declare_subscriber(keys.task_events())
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let pool = WorkerPool::new(client, Duration::from_secs(30)).await?;
    let live = pool
        .wait_for(a.workers.max(1), Duration::from_secs(60))
        .await;
    anyhow::ensure!(
        live >= a.workers.max(1),
        "only {live} of {} motion-planner workers came up",
        a.workers
    );

    // The latest perceived objects, written next to each graph of the report.
    let latest_objects = std::sync::Arc::new(std::sync::Mutex::new(None::<PerceivedObjects>));
    if a.report.is_some() {
        let objects = client
            .subscribe::<PerceivedObjects>(&keys.objects())
            .await?;
        let latest = latest_objects.clone();
        tokio::spawn(async move {
            while let Some((o, _)) = objects.recv().await {
                if let Ok(mut l) = latest.lock() {
                    *l = Some(o);
                }
            }
        });
    }
    if let Some(dir) = &a.report {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let dir = dir.clone();
        // Subscribed only when read: a subscriber nobody reads fills its
        // queue, then blocks its session's transport, and the router
        // closes it (the launcher then heard no more events and waited
        // for its deadline; random-baseline runs, which sense often,
        // reached that after about 250 frames).
        let frames = client.subscribe::<RgbdFrame>(&keys.rgbd_any()).await?;
        tokio::spawn(async move {
            while let Some((f, _)) = frames.recv().await {
                if let Some(rgb) = &f.color {
                    let _ = write_rgb_png(
                        &dir.join(format!("frame_{:04}.png", f.seq)),
                        f.intrinsics.width,
                        f.intrinsics.height,
                        rgb,
                    );
                }
            }
        });
    }

    let req = TaskRequest {
        target: TargetSpec::Name(rummage_msgs::objects::TARGET_MODEL_NAME.into()),
        algorithm: Some(a.algorithm.planner()),
        seed: Some(a.planner_seed.unwrap_or(a.seed)),
        time_limit_s: Some(a.time_limit),
        prior,
    };
    let start = Instant::now();
    let task_id = loop {
        match client
            .query::<TaskRequest, TaskReply>(&keys.task_retrieve(), &req, Duration::from_secs(5))
            .await
        {
            Ok(TaskReply::Accepted { task_id }) => break task_id,
            Ok(TaskReply::Refused { reason }) => {
                anyhow::bail!("the task planner refused: {reason}")
            }
            Err(e) if start.elapsed() < Duration::from_secs(60) => {
                tracing::debug!(error = %e, "task planner not ready yet");
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => return Err(e).context("starting the retrieval"),
        }
    };
    if verbose {
        eprintln!(
            "rummage up: {} objects, {} with {} worker(s), task {task_id}",
            n_objects, a.algorithm, a.workers
        );
    }
    let deadline = start + Duration::from_secs_f64(a.time_limit + 60.0);
    let mut graphs = 0u32;
    let mut timed_out = false;
    loop {
        let remaining = deadline.saturating_duration_since(Instant::now());
        let sample = match tokio::time::timeout(remaining, events.recv_async()).await {
            Ok(Ok(s)) => s,
            Ok(Err(_)) => break,
            Err(_) => {
                timed_out = true;
                break;
            }
        };
        let Ok(ev) = serde_json::from_slice::<TaskEvent>(&sample.payload().to_bytes()) else {
            continue;
        };
        if ev.task_id != task_id {
            continue;
        }
        if verbose {
            eprintln!(
                "[{:7.2} s] {:<16} {}",
                start.elapsed().as_secs_f64(),
                format!("{:?}", ev.phase),
                ev.message
            );
        }
        if let Some(dir) = &a.report {
            // The graph of each iteration, before its action.
            if ev.message.starts_with("graph:") {
                graphs += 1;
                if let Ok(dot) = client
                    .query_bytes(
                        &format!("{}?format=dot", keys.planner_graph()),
                        None,
                        Duration::from_secs(5),
                    )
                    .await
                {
                    let objects = latest_objects.lock().ok().and_then(|l| l.clone());
                    if let Some(o) = objects.and_then(|o| serde_json::to_string(&o).ok()) {
                        let _ = std::fs::write(dir.join(format!("objects_{graphs:03}.json")), o);
                    }
                    let path = dir.join(format!("graph_{graphs:03}.dot"));
                    let _ = std::fs::write(&path, &dot);
                    let _ = std::process::Command::new("dot")
                        .arg("-Tpng")
                        .arg("-O")
                        .arg(&path)
                        .status();
                }
            }
        }
        if matches!(ev.phase, Phase::Succeeded | Phase::Failed) {
            break;
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let state: Option<PlannerState> = client
        .query_json(&keys.planner_state(), Duration::from_secs(5))
        .await
        .ok();
    let stats: DriverStats = client
        .query_json(&keys.robot_stats(), Duration::from_secs(5))
        .await
        .unwrap_or_default();
    let actions = state.as_ref().map_or(0, |s| {
        s.actions
            .iter()
            .filter(|r| r.outcome == ActionOutcome::Executed)
            .count()
    });
    let failure = if timed_out {
        // The planner ends a task at its time limit itself; this is the
        // launcher's own deadline, a minute later: no end was heard.
        Some(format!(
            "no end from the task planner within the time limit + 60 s ({:.0} s)",
            a.time_limit + 60.0
        ))
    } else {
        state.as_ref().and_then(|s| s.failure.clone())
    };
    let moves = state
        .as_ref()
        .map_or_else(MoveCounts::default, |s| MoveCounts::of(&s.actions));
    let success = !timed_out
        && stats.target_retrieved
        && state.as_ref().is_some_and(|s| s.phase == Phase::Succeeded);
    let report = Report {
        success,
        algorithm: a.algorithm.name().into(),
        objects: n_objects,
        actions,
        moves: moves.moves,
        objects_moved: moves.objects_moved,
        max_moves_one_object: moves.max_moves_one_object,
        planning_s: state.as_ref().map_or(0.0, |s| s.timings.planning_s),
        execution_s: stats.execution_s,
        wall_s,
        collisions: stats.collisions,
        refusals: stats.refusals,
        map_refusals: stats.map_refusals,
        own_shadow_trajectories: stats.own_shadow_trajectories,
        failure: if success {
            None
        } else {
            failure.or_else(|| Some("target not retrieved".into()))
        },
        timed_out,
        seed: a.seed,
        workers: a.workers,
        malformed: client.malformed(),
        state,
    };
    if let Some(dir) = &a.report {
        std::fs::write(
            dir.join("report.json"),
            serde_json::to_string_pretty(&report)?,
        )?;
        if let Some(s) = &report.state {
            let log: String = s
                .actions
                .iter()
                .map(|r| {
                    format!(
                        "{:>3} it{:<3} {:<18} {:?} plan {:.3}s exec {:.3}s  {}\n",
                        r.index,
                        r.iteration,
                        r.kind,
                        r.outcome,
                        r.planning_s,
                        r.execution_s,
                        r.description
                    )
                })
                .collect();
            std::fs::write(dir.join("actions.log"), log)?;
        }
    }
    if verbose {
        eprintln!(
            "rummage up: {} after {} actions ({} relocations of {} objects), {:.2} s wall ({:.2} s planning, {:.2} s execution), {} trajectories refused before moving ({} by the map pre-flight, {} as colliding with the true world), {} executed on the uncertified own-shadow allowance{}",
            if report.success { "target retrieved" } else { "target NOT retrieved" },
            report.actions,
            report.moves,
            report.objects_moved,
            report.wall_s,
            report.planning_s,
            report.execution_s,
            report.refusals,
            report.map_refusals,
            report.collisions,
            report.own_shadow_trajectories,
            report.failure.as_ref().map(|f| format!(": {f}")).unwrap_or_default()
        );
    }
    Ok(report)
}
