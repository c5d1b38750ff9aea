//! The mapping service shell.
//!
//! Subscribes to `perception/labels`, updates the occlusion voxel map, and
//! publishes each new version on `map/voxels`; answers `map/latest`
//! (binary `VoxelMap`) and `map/summary` (JSON `MapSummary`).

use super::config::MappingService;
use super::{fetch_library, Shutdown};
use anyhow::Result;
use rummage_bus::Bus;
use rummage_mapping::OcclusionMap;
use rummage_msgs::map::VoxelMap;
use rummage_msgs::objects::LabelledFrame;
use std::sync::{Arc, Mutex};

/// Runs the mapping service.
pub async fn run(bus: Bus, cfg: MappingService, mut shutdown: Shutdown) -> Result<()> {
    let Some(library) = fetch_library(&bus, cfg.library_file.as_deref(), &mut shutdown).await?
    else {
        return Ok(());
    };
    let mut map = OcclusionMap::new(cfg.map.clone(), library)?;
    let keys = bus.keys().clone();
    let latest: Arc<Mutex<Option<VoxelMap>>> = Arc::default();

    let q_latest = bus.queryable(&keys.map_latest()).await?;
    let q_summary = bus.queryable(&keys.map_summary()).await?;
    let l1 = latest.clone();
    tokio::spawn(async move {
        while let Some(incoming) = q_latest.recv().await {
            let m = l1.lock().unwrap_or_else(|e| e.into_inner()).clone();
            let _ = match m {
                Some(m) => incoming.reply(&m).await,
                None => incoming.reply_err("no map yet").await,
            };
        }
    });
    let l2 = latest.clone();
    tokio::spawn(async move {
        while let Some(incoming) = q_summary.recv().await {
            let m = l2.lock().unwrap_or_else(|e| e.into_inner()).clone();
            let _ = match m {
                Some(m) => incoming.reply_json(&OcclusionMap::summary(&m)).await,
                None => incoming.reply_err("no map yet").await,
            };
        }
    });

    let labels = bus.subscribe::<LabelledFrame>(&keys.labels()).await?;
    // Declared last: whoever sees it can rely on the inputs above.
    let _alive = bus.announce(rummage_bus::presence::names::MAPPING).await?;
    tracing::info!("mapping ready");
    loop {
        let lf = tokio::select! {
            m = labels.recv_latest() => match m { Some((m, _)) => m, None => break },
            _ = shutdown.changed() => break,
        };
        let res =
            tokio::task::block_in_place(|| map.update(&lf).map(|stats| (stats, map.to_message())));
        match res {
            Ok((stats, msg)) => {
                tracing::debug!(version = msg.version, ms = stats.total_ms, "map updated");
                bus.put(&keys.map_voxels(), &msg).await?;
                *latest.lock().unwrap_or_else(|e| e.into_inner()) = Some(msg);
            }
            Err(e) => tracing::warn!(seq = lf.frame.seq, error = %e, "labelled frame rejected"),
        }
    }
    Ok(())
}
