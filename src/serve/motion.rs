//! The motion-planner worker shell.
//!
//! One worker per process (or task): it answers plan queries on its own key
//! `motion/worker/<id>` and holds the liveliness token `motion/alive/<id>`,
//! so the task planner's pool can find it. It keeps the latest perceived
//! objects and voxel maps (by version) from their publications, so requests
//! name versions instead of carrying the map; a request naming a version it
//! does not have (after a short wait for it to arrive) gets `StaleMap`.

use super::{fetch_library, Shutdown};
use anyhow::Result;
use rummage_bus::Bus;
use rummage_motion_planner::{Planner, PlannerConfig, PlanningScene};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{PlanFailure, PlanOutcome, PlanReply, PlanRequest};
use rummage_msgs::objects::PerceivedObjects;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Motion-planner service settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionService {
    /// Worker id (a key segment); empty = `w<process id>-<n>`, unique per process.
    pub worker_id: String,
    /// Read the model library from this JSON file instead of querying `models`.
    pub library_file: Option<PathBuf>,
    /// How long a request waits for the map or objects version it names (ms).
    pub version_wait_ms: u64,
    /// Planner settings.
    pub planner: PlannerConfig,
}

impl Default for MotionService {
    fn default() -> Self {
        MotionService {
            worker_id: String::new(),
            library_file: None,
            version_wait_ms: 2000,
            planner: crate::inprocess::default_motion_config(),
        }
    }
}

/// Versions kept of each input.
const HISTORY: usize = 8;

#[derive(Default)]
struct Inputs {
    objects: BTreeMap<u64, PerceivedObjects>,
    maps: BTreeMap<u64, VoxelMap>,
    scene: Option<((u64, u64), Arc<PlanningScene>)>,
}

fn trim<T>(m: &mut BTreeMap<u64, T>) {
    while m.len() > HISTORY {
        let first = *m.keys().next().unwrap_or(&0);
        m.remove(&first);
    }
}

static NEXT_WORKER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

/// A worker id unique to this process and call.
pub fn unique_worker_id() -> String {
    let n = NEXT_WORKER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    format!("w{}-{n}", std::process::id())
}

/// Runs one motion-planner worker.
pub async fn run(bus: Bus, cfg: MotionService, mut shutdown: Shutdown) -> Result<()> {
    let id = if cfg.worker_id.is_empty() {
        unique_worker_id()
    } else {
        cfg.worker_id.clone()
    };
    let keys = bus.keys().clone();
    let Some(library) = fetch_library(&bus, cfg.library_file.as_deref(), &mut shutdown).await?
    else {
        return Ok(());
    };
    let planner = Arc::new(Planner::new(cfg.planner.clone()));
    let inputs: Arc<Mutex<Inputs>> = Arc::default();

    let objs = bus.subscribe::<PerceivedObjects>(&keys.objects()).await?;
    let maps = bus.subscribe::<VoxelMap>(&keys.map_voxels()).await?;
    let i1 = inputs.clone();
    tokio::spawn(async move {
        while let Some((o, _)) = objs.recv().await {
            let mut g = i1.lock().unwrap_or_else(|e| e.into_inner());
            g.objects.insert(o.version, o);
            trim(&mut g.objects);
        }
    });
    let i2 = inputs.clone();
    tokio::spawn(async move {
        while let Some((m, _)) = maps.recv().await {
            let mut g = i2.lock().unwrap_or_else(|e| e.into_inner());
            g.maps.insert(m.version, m);
            trim(&mut g.maps);
        }
    });
    // Late joiners fetch the current inputs once.
    if let Ok(m) = bus
        .query_empty::<VoxelMap>(&keys.map_latest(), Duration::from_secs(2))
        .await
    {
        inputs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .maps
            .insert(m.version, m);
    }
    if let Ok(o) = bus
        .query_empty::<PerceivedObjects>(&keys.objects(), Duration::from_secs(2))
        .await
    {
        inputs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .objects
            .insert(o.version, o);
    }

    let q = bus.queryable(&keys.motion_worker(&id)?).await?;
    let _token = bus
        .session()
        .liveliness()
        .declare_token(keys.motion_alive(&id)?)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    tracing::info!(worker = %id, "motion-planner worker ready");
    loop {
        let incoming = tokio::select! {
            q = q.recv() => match q { Some(q) => q, None => break },
            _ = shutdown.changed() => break,
        };
        let req: PlanRequest = match incoming.decode() {
            Ok(r) => r,
            Err(e) => {
                let _ = incoming
                    .reply_err(&format!("malformed plan request: {e}"))
                    .await;
                continue;
            }
        };
        let t0 = Instant::now();
        let deadline = t0 + Duration::from_millis(cfg.version_wait_ms);
        let scene = loop {
            let found = scene_for(
                &inputs,
                &library,
                &cfg.planner,
                req.map_version,
                req.objects_version,
            );
            match found {
                Ok(s) => break Ok(s),
                Err(f) if Instant::now() >= deadline => break Err(f),
                Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
            }
        };
        let outcome = match scene {
            Ok(scene) => {
                let planner = planner.clone();
                tokio::task::block_in_place(|| planner.plan(&scene, &req))
            }
            Err(f) => PlanOutcome::Failed(f),
        };
        let reply = PlanReply {
            request_id: req.request_id,
            worker: id.clone(),
            outcome,
            planning_ms: t0.elapsed().as_secs_f64() * 1e3,
        };
        if let Err(e) = incoming.reply(&reply).await {
            tracing::warn!(error = %e, "plan reply failed");
        }
    }
    Ok(())
}

fn scene_for(
    inputs: &Mutex<Inputs>,
    library: &rummage_msgs::objects::ModelLibrary,
    cfg: &PlannerConfig,
    map_version: u64,
    objects_version: u64,
) -> Result<Arc<PlanningScene>, PlanFailure> {
    let mut g = inputs.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((k, s)) = &g.scene {
        if *k == (map_version, objects_version) {
            return Ok(s.clone());
        }
    }
    let latest = g.maps.keys().next_back().copied().unwrap_or(0);
    let (Some(map), Some(objs)) = (g.maps.get(&map_version), g.objects.get(&objects_version))
    else {
        return Err(PlanFailure::StaleMap {
            requested: map_version,
            latest,
        });
    };
    let scene = PlanningScene::build(library, objs, Some(map), cfg).map_err(|e| {
        PlanFailure::BadRequest {
            reason: format!("cannot build the planning scene: {e}"),
        }
    })?;
    let scene = Arc::new(scene);
    g.scene = Some(((map_version, objects_version), scene.clone()));
    Ok(scene)
}
