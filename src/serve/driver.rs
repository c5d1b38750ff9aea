//! The robot-driver service shell (simulator backend).
//!
//! Answers `robot/execute` (validated, idempotent by action id), publishes
//! `robot/joint_state` at 10 Hz, and joint state and a camera frame after
//! every action and on `sensor/<camera>/capture`, answers `models` with the scene's model
//! library (the robot's prior knowledge) and `robot/stats` with its
//! counters. Only this shell and the launcher read the simulated world.

use super::Shutdown;
use anyhow::{Context, Result};
use rummage_bus::Bus;
use rummage_msgs::robot::{ExecuteOutcome, ExecuteReply, ExecuteRequest};
use rummage_msgs::sensor::CaptureRequest;
use rummage_robot::RobotModel;
use rummage_robot_driver::{Driver, RobotBackend, SimBackend};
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
}

impl Default for DriverService {
    fn default() -> Self {
        DriverService {
            scene: None,
            objects: 10,
            seed: 0,
            time_scale: 0.0,
            segmentation: true,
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
pub async fn run(bus: Bus, cfg: DriverService, scene: Scene, mut shutdown: Shutdown) -> Result<()> {
    let keys = bus.keys().clone();
    let library = scene.library();
    let camera = scene.camera.name.clone();
    let driver = Arc::new(Mutex::new(Driver::new(SimBackend::new(
        scene,
        RobotModel::default_sda10f(),
    ))));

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
        let mut reply: ExecuteReply = tokio::task::block_in_place(|| {
            driver
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .execute(&req)
        });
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

/// Captures a frame from the backend (blocking on the driver lock).
fn capture(
    d: &Arc<Mutex<Driver<SimBackend>>>,
    seg: bool,
) -> Option<rummage_msgs::sensor::RgbdFrame> {
    let mut g = d.lock().unwrap_or_else(|e| e.into_inner());
    g.backend_mut().capture(seg)
}
