//! The robot-driver service shell (simulator backend).
//!
//! Answers `robot/execute` (validated, checked against the latest map
//! and perceived objects it subscribes to, idempotent by action id): an
//! execute request waits up to `map_wait_ms` for the map version it
//! names, and is refused without it. Publishes
//! `robot/joint_state` at 10 Hz, and joint state and a camera frame after
//! every action and on `sensor/<camera>/capture`, answers `models` with the scene's model
//! library (the robot's prior knowledge) and `robot/stats` with its
//! counters. Only this shell and the launcher read the simulated world.

use super::Shutdown;
use anyhow::{Context, Result};
use rummage_bus::Bus;
use rummage_msgs::map::VoxelMap;
use rummage_msgs::objects::PerceivedObjects;
use rummage_msgs::robot::{ExecuteOutcome, ExecuteReply, ExecuteRequest};
use rummage_msgs::sensor::CaptureRequest;
use rummage_robot::collision::{CollisionConfig, CollisionModel};
use rummage_robot::RobotModel;
use rummage_robot_driver::{Driver, MapCheck, RobotBackend, SimBackend};
use rummage_scene::SceneRules;
use rummage_sim::{generate, GenerateOptions, Scene};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::Mutex;
use std::time::Duration;

/// Robot-driver service settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverService {
    /// Scene file to simulate; when absent a scene is generated.
    pub scene: Option<PathBuf>,
    /// Objects of the generated scene.
    pub objects: usize,
    /// Seed of the generated scene.
    pub seed: u64,
    /// Execution time scale: 0 = instant, 1 = real time from the trajectory's timing.
    pub time_scale: f64,
    /// Include the instance segmentation in published frames (the paper's assumption).
    pub segmentation: bool,
    /// Obstacle rules of the map pre-flight; absent: the motion planner's
    /// (`[motion_planner.planner]`), so the cell has one statement of what
    /// the arm may enter.
    pub map_rules: Option<SceneRules>,
    /// How long an execute request waits for the map version it names
    /// (ms) before it is refused.
    pub map_wait_ms: u64,
}

impl Default for DriverService {
    fn default() -> Self {
        DriverService {
            scene: None,
            objects: 10,
            seed: 0,
            time_scale: 0.0,
            segmentation: true,
            map_rules: None,
            map_wait_ms: 5000,
        }
    }
}

impl DriverService {
    /// The scene this driver simulates.
    pub fn load_scene(&self) -> Result<Scene> {
        match &self.scene {
            Some(p) => Ok(Scene::load(p)?),
            None => Ok(generate(&GenerateOptions {
                objects: self.objects,
                seed: self.seed,
                ..Default::default()
            })?),
        }
    }
}

/// Runs the robot driver over the simulator.
/// `rules` are the map pre-flight's obstacle rules.
pub async fn run(
    bus: Bus,
    cfg: DriverService,
    scene: Scene,
    rules: SceneRules,
    mut shutdown: Shutdown,
) -> Result<()> {
    let keys = bus.keys().clone();
    let library = scene.library();
    let camera = scene.camera.name.clone();
    let robot = RobotModel::default_sda10f();
    let map_check = MapCheck::new(
        rules,
        CollisionModel::new(robot.clone(), CollisionConfig::default()),
        library.clone(),
    );
    let driver = Arc::new(Mutex::new(Driver::new(
        SimBackend::new(scene, robot),
        map_check,
    )));
    // The map pre-flight's inputs.
    let objs = bus.subscribe::<PerceivedObjects>(&keys.objects()).await?;
    let maps = bus.subscribe::<VoxelMap>(&keys.map_voxels()).await?;
    let d = driver.clone();
    tokio::spawn(async move {
        while let Some((o, _)) = objs.recv().await {
            lock(&d).map_check_mut().observe_objects(o);
        }
    });
    let (map_seen, map_rx) = tokio::sync::watch::channel(0u64);
    let d = driver.clone();
    tokio::spawn(async move {
        while let Some((m, _)) = maps.recv().await {
            let version = m.version;
            lock(&d).map_check_mut().observe_map(m);
            map_seen.send_modify(|s| *s = (*s).max(version));
        }
    });

    let q_models = bus.queryable(&keys.models()).await?;
    tokio::spawn(async move {
        while let Some(i) = q_models.recv().await {
            let _ = i.reply(&library).await;
        }
    });
    let d = driver.clone();
    let q_stats = bus.queryable(&keys.robot_stats()).await?;
    tokio::spawn(async move {
        while let Some(i) = q_stats.recv().await {
            let s = d.lock().unwrap_or_else(|e| e.into_inner()).stats();
            let _ = i.reply_json(&s).await;
        }
    });
    // Joint state at 10 Hz, as a hardware driver publishes it.
    let (d, b, jk) = (driver.clone(), bus.clone(), keys.joint_state());
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        loop {
            tick.tick().await;
            let js = d
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .backend()
                .joint_state();
            if b.put(&jk, &js).await.is_err() {
                break;
            }
        }
    });
    let (d, b, seg) = (driver.clone(), bus.clone(), cfg.segmentation);
    let jk = keys.joint_state();
    let cam_key = keys.rgbd(&camera)?;
    let q_capture = bus.queryable(&keys.capture(&camera)?).await?;
    let ck = cam_key.clone();
    tokio::spawn(async move {
        while let Some(i) = q_capture.recv().await {
            let with_seg = i
                .decode::<CaptureRequest>()
                .map(|c| c.with_segmentation)
                .unwrap_or(seg);
            let js = d
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .backend()
                .joint_state();
            let _ = b.put(&jk, &js).await;
            let frame = tokio::task::block_in_place(|| capture(&d, with_seg));
            if let Some(frame) = frame {
                let _ = b.put(&ck, &frame).await;
                let _ = i.reply(&frame).await;
            } else {
                let _ = i.reply_err("no camera").await;
            }
        }
    });

    let q_exec = bus
        .queryable(&keys.robot_execute())
        .await
        .context("declaring robot/execute")?;
    // A first frame so perception and mapping have something to start from.
    if let Some(f) = tokio::task::block_in_place(|| capture(&driver, cfg.segmentation)) {
        bus.put(&cam_key, &f).await?;
    }
    // Declared last: whoever sees it can rely on the inputs above.
    let _alive = bus
        .announce(rummage_bus::presence::names::ROBOT_DRIVER)
        .await?;
    tracing::info!(camera = %camera, "robot driver ready (simulator)");
    loop {
        let incoming = tokio::select! {
            q = q_exec.recv() => match q { Some(q) => q, None => break },
            _ = shutdown.changed() => break,
        };
        let req: ExecuteRequest = match incoming.decode() {
            Ok(r) => r,
            Err(e) => {
                let _ = incoming
                    .reply_err(&format!("malformed execute request: {e}"))
                    .await;
                continue;
            }
        };
        // The map pre-flight checks against the map the motion was
        // planned against: wait for it (mapping published it to both).
        let mut rx = map_rx.clone();
        let wait = Duration::from_millis(cfg.map_wait_ms);
        let wanted = req.map_version;
        if tokio::time::timeout(wait, rx.wait_for(|v| *v >= wanted))
            .await
            .is_err()
        {
            tracing::warn!(
                map = wanted,
                "the map the motion was planned against has not arrived"
            );
        }
        let mut reply: ExecuteReply = tokio::task::block_in_place(|| lock(&driver).execute(&req));
        if reply.outcome == ExecuteOutcome::Executed && cfg.time_scale > 0.0 {
            tokio::time::sleep(Duration::from_secs_f64(reply.execution_s * cfg.time_scale)).await;
        }
        bus.put(&keys.joint_state(), &reply.joint_state).await?;
        if reply.frame_seq.is_none() {
            if let Some(f) = tokio::task::block_in_place(|| capture(&driver, cfg.segmentation)) {
                reply.frame_seq = Some(f.seq);
                bus.put(&cam_key, &f).await?;
            }
        }
        if let Err(e) = incoming.reply(&reply).await {
            tracing::warn!(error = %e, "execute reply failed");
        }
    }
    Ok(())
}

/// The driver, whatever a panicking holder left.
fn lock(d: &Mutex<Driver<SimBackend>>) -> std::sync::MutexGuard<'_, Driver<SimBackend>> {
    d.lock().unwrap_or_else(|e| e.into_inner())
}

/// Captures a frame from the backend (blocking on the driver lock).
fn capture(
    d: &Arc<Mutex<Driver<SimBackend>>>,
    seg: bool,
) -> Option<rummage_msgs::sensor::RgbdFrame> {
    let mut g = d.lock().unwrap_or_else(|e| e.into_inner());
    g.backend_mut().capture(seg)
}
