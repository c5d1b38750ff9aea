//! `rummage serve SERVICE` and `rummage router`: the service shells.
//!
//! Each shell is thin: Zenoh I/O through `rummage-bus`, configuration,
//! tracing; the algorithms live in the service libraries. Every shell is an
//! `async fn run(bus, config, shutdown)` so `rummage up` can run them all in
//! one process and `rummage serve` one per process.

pub mod config;
pub mod driver;
pub mod mapping;
pub mod motion;
pub mod perception;
pub mod task;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use rummage_bus::{Bus, BusConfig, Router};
use rummage_msgs::objects::ModelLibrary;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;
use tokio::sync::watch;

/// A shutdown signal shared by the services of one process.
pub type Shutdown = watch::Receiver<bool>;

/// The services.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Service {
    /// RGB-D frames → recognised objects and per-pixel labels.
    Perception,
    /// Labelled frames → the occlusion voxel map.
    Mapping,
    /// One motion-planner worker (start several for a pool).
    MotionPlanner,
    /// The task planner (Algorithm 1 and its baselines).
    TaskPlanner,
    /// The robot driver (simulator backend: owns the simulated world and camera).
    RobotDriver,
}

/// Arguments of `rummage serve`.
#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Which service to run.
    pub service: Service,
    /// Configuration file (TOML, a section per service).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Router endpoint to connect to (overrides `bus.connect`).
    #[arg(long)]
    pub connect: Vec<String>,
    /// Work-cell name (overrides `bus.cell`).
    #[arg(long)]
    pub cell: Option<String>,
    /// Robot driver: simulate this scene file.
    #[arg(long, conflicts_with_all = ["objects", "seed"])]
    pub scene: Option<PathBuf>,
    /// Robot driver: generate a scene with this many objects (default 10).
    #[arg(long)]
    pub objects: Option<usize>,
    /// Robot driver: seed of the generated scene.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Motion-planner worker id (default: unique per process).
    #[arg(long)]
    pub worker_id: Option<String>,
    /// Host the cell's Zenoh router in this process, listening on
    /// `--listen` (else `bus.listen`, else `tcp/127.0.0.1:7447`), and run
    /// the service on the router's own session instead of a client
    /// session of a router elsewhere. Meant for the task planner, whose
    /// worker pool sends every plan request: each request then crosses
    /// one socket less each way. The other services and clients connect
    /// to this process as they would to `rummage router`.
    #[arg(long, conflicts_with = "connect")]
    pub host_router: bool,
    /// With `--host-router`: endpoint to listen on (repeatable; overrides
    /// `bus.listen`).
    #[arg(long, requires = "host_router")]
    pub listen: Vec<String>,
    /// Print the default configuration (TOML) and exit.
    #[arg(long)]
    pub print_default_config: bool,
}

/// Arguments of `rummage router`.
#[derive(Args, Debug)]
pub struct RouterArgs {
    /// Endpoint to listen on (repeatable; default `tcp/127.0.0.1:7447`, or
    /// the listen endpoints of `--zenoh-config` when that file names some).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh json5 configuration file applied first.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
}

/// Loads the configuration and applies command-line overrides.
pub fn load_config(
    path: Option<&Path>,
    connect: &[String],
    cell: Option<&str>,
) -> Result<config::Config> {
    let mut cfg = match path {
        Some(p) => config::Config::load(p)?,
        None => config::Config::default(),
    };
    if !connect.is_empty() {
        cfg.bus.connect = connect.to_vec();
    }
    if let Some(c) = cell {
        cfg.bus.cell = c.to_string();
    }
    Ok(cfg)
}

/// A multi-thread tokio runtime (Zenoh needs one).
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")
}

/// Resolves when the process is asked to stop (Ctrl-C or SIGTERM).
pub async fn stop_signal() {
    #[cfg(unix)]
    {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(s) => s,
                Err(_) => return std::future::pending().await,
            };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Runs one service until it stops or a stop signal arrives.
pub async fn run_service(
    service: Service,
    bus: Bus,
    cfg: config::Config,
    shutdown: Shutdown,
) -> Result<()> {
    match service {
        Service::Perception => perception::run(bus, cfg.perception, shutdown).await,
        Service::Mapping => mapping::run(bus, cfg.mapping, shutdown).await,
        Service::MotionPlanner => motion::run(bus, cfg.motion_planner, shutdown).await,
        Service::TaskPlanner => task::run(bus, cfg.task_planner, shutdown).await,
        Service::RobotDriver => {
            let scene = cfg.robot_driver.load_scene()?;
            let rules = cfg
                .robot_driver
                .map_rules
                .clone()
                .unwrap_or_else(|| cfg.motion_planner.planner.scene_rules());
            driver::run(bus, cfg.robot_driver, scene, rules, shutdown).await
        }
    }
}

/// `rummage serve`.
pub fn serve(a: ServeArgs) -> Result<ExitCode> {
    if a.print_default_config {
        print!("{}", config::Config::default_toml());
        return Ok(ExitCode::SUCCESS);
    }
    let mut cfg = load_config(a.config.as_deref(), &a.connect, a.cell.as_deref())?;
    if let Some(id) = &a.worker_id {
        rummage_msgs::keys::segment(id).map_err(|e| anyhow::anyhow!("--worker-id: {e}"))?;
        cfg.motion_planner.worker_id = id.clone();
    }
    if let Some(p) = &a.scene {
        cfg.robot_driver.scene = Some(p.clone());
    }
    if let Some(n) = a.objects {
        cfg.robot_driver.objects = n;
        cfg.robot_driver.scene = None;
    }
    if let Some(s) = a.seed {
        cfg.robot_driver.seed = s;
        cfg.robot_driver.scene = None;
    }
    if !a.listen.is_empty() {
        cfg.bus.listen = a.listen.clone();
    }
    runtime()?.block_on(async move {
        // With `--host-router`, the router lives (and stops) with the service.
        let router = if a.host_router {
            // The hosted router listens; it links to no other router.
            let rcfg = BusConfig {
                connect: Vec::new(),
                ..cfg.bus.clone()
            };
            let router = Router::start(&rcfg)
                .await
                .context("starting the Zenoh router")?;
            tracing::info!(endpoints = ?router.endpoints(), "hosting the cell's zenoh router");
            Some(router)
        } else {
            None
        };
        let bus = match &router {
            Some(r) => r.bus(&cfg.bus.cell)?,
            None => Bus::open(&cfg.bus)
                .await
                .context("connecting to the Zenoh router")?,
        };
        let (tx, rx) = watch::channel(false);
        tokio::spawn(async move {
            stop_signal().await;
            let _ = tx.send(true);
        });
        tracing::info!(service = ?a.service, cell = %cfg.bus.cell, "service starting");
        run_service(a.service, bus.clone(), cfg, rx).await?;
        tracing::info!(service = ?a.service, malformed = bus.malformed(), "service stopped");
        match router {
            Some(r) => r.close().await.ok(),
            None => bus.close().await.ok(),
        };
        Ok(ExitCode::SUCCESS)
    })
}

/// `rummage router`.
pub fn router(a: RouterArgs) -> Result<ExitCode> {
    runtime()?.block_on(async move {
        let cfg = BusConfig {
            listen: a.listen.clone(),
            zenoh_config: a.zenoh_config.clone(),
            ..Default::default()
        };
        let router = Router::start(&cfg)
            .await
            .context("starting the Zenoh router")?;
        println!(
            "zenoh router listening on {}",
            router.endpoints().join(", ")
        );
        stop_signal().await;
        router.close().await.ok();
        Ok(ExitCode::SUCCESS)
    })
}

/// Gets the model library: from a JSON file if given, else by querying
/// `models` until someone answers or `shutdown` fires.
pub async fn fetch_library(
    bus: &Bus,
    file: Option<&Path>,
    shutdown: &mut Shutdown,
) -> Result<Option<ModelLibrary>> {
    if let Some(f) = file {
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let lib: ModelLibrary = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a model library", f.display()))?;
        return Ok(Some(lib));
    }
    let key = bus.keys().models();
    loop {
        match bus
            .query_empty::<ModelLibrary>(&key, Duration::from_secs(2))
            .await
        {
            Ok(lib) => return Ok(Some(lib)),
            Err(e) => tracing::info!(error = %e, "waiting for the model library on `{key}`"),
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(500)) => {}
            _ = shutdown.changed() => return Ok(None),
        }
        if *shutdown.borrow() {
            return Ok(None);
        }
    }
}

/// True once `shutdown` has fired.
pub fn stopped(shutdown: &Shutdown) -> bool {
    *shutdown.borrow()
}
