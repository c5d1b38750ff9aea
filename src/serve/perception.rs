//! The perception service shell.
//!
//! Subscribes to native frames on `sensor/*/rgbd` (and, if configured, to
//! ROS 2 `Image`/`CameraInfo` CDR samples), runs the perception library on
//! the newest frame, and publishes `perception/objects` and
//! `perception/labels`; answers `perception/objects` queries with the
//! latest belief.

use super::config::PerceptionService;
use super::{fetch_library, Shutdown};
use anyhow::Result;
use rummage_bus::Bus;
use rummage_msgs::objects::PerceivedObjects;
use rummage_msgs::robot::JointState;
use rummage_msgs::sensor::{RgbdFrame, LABEL_ROBOT};
use rummage_perception::ros2::{self, CameraInfo, Image};
use rummage_perception::Perception;
use rummage_robot::RobotModel;
use std::sync::{Arc, Mutex};

/// Runs the perception service.
pub async fn run(bus: Bus, cfg: PerceptionService, mut shutdown: Shutdown) -> Result<()> {
    let Some(library) = fetch_library(&bus, cfg.library_file.as_deref(), &mut shutdown).await?
    else {
        return Ok(());
    };
    let mut perception = Perception::new(cfg.pipeline.clone(), library)?;
    let keys = bus.keys().clone();
    let latest: Arc<Mutex<Option<PerceivedObjects>>> = Arc::default();

    // Latest-belief queries.
    let q = bus.queryable(&keys.objects()).await?;
    let l2 = latest.clone();
    tokio::spawn(async move {
        while let Some(incoming) = q.recv().await {
            let current = l2.lock().unwrap_or_else(|e| e.into_inner()).clone();
            let r = match current {
                Some(objs) => incoming.reply(&objs).await,
                None => incoming.reply_err("no frame processed yet").await,
            };
            if let Err(e) = r {
                tracing::warn!(error = %e, "perception/objects reply failed");
            }
        }
    });

    // ROS 2 frames are converted and fed into the same channel as native ones.
    let (tx, mut rx) = tokio::sync::mpsc::channel::<RgbdFrame>(4);
    // Frames are big and perception wants the newest: a short queue.
    let native = bus.subscribe_with::<RgbdFrame>(&keys.rgbd_any(), 2).await?;
    let tx_native = tx.clone();
    tokio::spawn(async move {
        while let Some((frame, _)) = native.recv_latest().await {
            if tx_native.send(frame).await.is_err() {
                break;
            }
        }
    });
    if let Some(r) = cfg.ros2.clone() {
        spawn_ros2_input(&bus, r, tx.clone()).await?;
    }
    drop(tx);

    // Robot self-filtering for frames without an instance mask.
    let robot = RobotModel::default_sda10f();
    let joints: Arc<Mutex<Option<JointState>>> = Arc::default();
    let js = bus.subscribe::<JointState>(&keys.joint_state()).await?;
    let j2 = joints.clone();
    tokio::spawn(async move {
        while let Some((j, _)) = js.recv().await {
            *j2.lock().unwrap_or_else(|e| e.into_inner()) = Some(j);
        }
    });

    // Declared last: whoever sees it can rely on the inputs above.
    let _alive = bus
        .announce(rummage_bus::presence::names::PERCEPTION)
        .await?;
    tracing::info!("perception ready");
    let mut last_release: Option<rummage_msgs::robot::Release> = None;
    loop {
        let frame = tokio::select! {
            f = rx.recv() => match f { Some(f) => f, None => break },
            _ = shutdown.changed() => break,
        };
        // Keep only the newest queued frame.
        let mut frame = frame;
        while let Ok(newer) = rx.try_recv() {
            frame = newer;
        }
        let t = std::time::Instant::now();
        let (q, release, held) = joints
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_ref()
            .map(|j| (Some(j.positions.clone()), j.last_release, j.held))
            .unwrap_or_default();
        // The driver publishes the joint state before the frame of an
        // action, so a release is known before the frame that follows it.
        if let Some(r) = release.filter(|r| Some(*r) != last_release) {
            last_release = Some(r);
            let known = perception.released(r.object, r.pose);
            tracing::debug!(object = %r.object, known, "object released by the robot");
        }
        let out = tokio::task::block_in_place(|| {
            let mask = match (&frame.segmentation, &q, cfg.self_filter) {
                (None, Some(q), true) if q.len() == robot.dof() => {
                    Some(robot_mask(&robot, q, &frame))
                }
                _ => None,
            };
            // What the gripper holds is masked like the robot.
            let holding = held
                .zip(q.as_ref().filter(|q| q.len() == robot.dof()))
                .map(|(h, q)| {
                    let t = robot.tool_pose(q).translation.vector;
                    (h, [t.x, t.y, t.z])
                });
            perception.process_holding(&frame, mask.as_deref(), holding)
        });
        match out {
            Ok(out) => {
                tracing::debug!(
                    seq = frame.seq,
                    objects = out.objects.objects.len(),
                    ms = t.elapsed().as_secs_f64() * 1e3,
                    "frame processed"
                );
                if !out.objects.discovered.is_empty() {
                    tracing::info!(discovered = ?out.objects.discovered, "new objects discovered");
                }
                bus.put(&keys.labels(), &out.labelled).await?;
                bus.put(&keys.objects(), &out.objects).await?;
                *latest.lock().unwrap_or_else(|e| e.into_inner()) = Some(out.objects);
            }
            Err(e) => tracing::warn!(seq = frame.seq, error = %e, "frame rejected"),
        }
    }
    Ok(())
}

async fn spawn_ros2_input(
    bus: &Bus,
    r: super::config::Ros2Input,
    tx: tokio::sync::mpsc::Sender<RgbdFrame>,
) -> Result<()> {
    // A camera streams faster than perception reads: each queue keeps
    // only the newest images (never blocking the session).
    let depth = bus.subscribe_raw(&r.depth_key, 1).await?;
    let info = bus.subscribe_raw(&r.info_key, 1).await?;
    let color = match &r.color_key {
        Some(k) => Some(bus.subscribe_raw(k, 1).await?),
        None => None,
    };
    let last_info: Arc<Mutex<Option<CameraInfo>>> = Arc::default();
    let last_color: Arc<Mutex<Option<Image>>> = Arc::default();
    let li = last_info.clone();
    tokio::spawn(async move {
        while let Some((payload, _)) = info.recv().await {
            match CameraInfo::from_cdr(&payload) {
                Ok(ci) => *li.lock().unwrap_or_else(|e| e.into_inner()) = Some(ci),
                Err(e) => tracing::warn!(error = %e, "dropping malformed CameraInfo"),
            }
        }
    });
    if let Some(color) = color {
        let lc = last_color.clone();
        tokio::spawn(async move {
            while let Some((payload, _)) = color.recv().await {
                match Image::from_cdr(&payload) {
                    Ok(img) => *lc.lock().unwrap_or_else(|e| e.into_inner()) = Some(img),
                    Err(e) => tracing::warn!(error = %e, "dropping malformed colour Image"),
                }
            }
        });
    }
    tokio::spawn(async move {
        let mut seq = 0u64;
        while let Some((payload, _)) = depth.recv().await {
            let img = match Image::from_cdr(&payload) {
                Ok(i) => i,
                Err(e) => {
                    tracing::warn!(error = %e, "dropping malformed depth Image");
                    continue;
                }
            };
            let Some(ci) = last_info.lock().unwrap_or_else(|e| e.into_inner()).clone() else {
                tracing::info!("depth image before any CameraInfo: skipped");
                continue;
            };
            let colour = last_color.lock().unwrap_or_else(|e| e.into_inner()).clone();
            seq += 1;
            match ros2::to_rgbd_frame(&img, colour.as_ref(), &ci, &r.camera, seq) {
                Ok(frame) => {
                    if tx.send(frame).await.is_err() {
                        break;
                    }
                }
                Err(e) => tracing::warn!(error = %e, "ROS 2 frame rejected"),
            }
        }
    });
    Ok(())
}

/// Pixels where the robot itself is the visible surface: the robot model
/// at joint positions `q`, ray-cast from the frame's camera, where its
/// depth matches the measured depth (within 2 cm) or the measurement is
/// invalid.
pub fn robot_mask(robot: &RobotModel, q: &[f64], frame: &RgbdFrame) -> Vec<bool> {
    let items = rummage_sim::robot_renderables(robot, q, [0; 3]);
    let cam = rummage_sim::CameraSpec {
        name: frame.camera.clone(),
        intrinsics: frame.intrinsics,
        pose: frame.camera_pose,
        near: 0.01,
        far: 20.0,
    };
    let view = rummage_sim::Renderer::new(items).render(
        &cam,
        frame.intrinsics.width,
        frame.intrinsics.height,
    );
    (0..view.labels.len())
        .map(|i| {
            view.labels[i] == LABEL_ROBOT
                && match frame.depth.metres(i) {
                    Some(d) => (d - view.depth[i]).abs() < 0.02 || d > view.depth[i],
                    None => true,
                }
        })
        .collect()
}
