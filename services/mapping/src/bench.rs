//! Mapping benchmark figures, from plain inputs (labelled frames), so the
//! caller (which may depend on the simulator) does the rendering.

use crate::config::MappingConfig;
use crate::error::MappingError;
use crate::occlusion_map::OcclusionMap;
use rummage_msgs::objects::{LabelledFrame, ModelLibrary};
use serde::{Deserialize, Serialize};

/// Figures of the map update.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MappingFigures {
    /// Frames measured.
    pub frames: usize,
    /// Median wall time of an update with cached projections (ms).
    pub map_update_ms_median: f64,
    /// 95th percentile of the same (ms).
    pub map_update_ms_p95: f64,
    /// Time of the first update of a map, projections included (ms, median over scenes).
    pub map_first_update_ms_median: f64,
    /// Median size of the encoded `VoxelMap` message (bytes).
    pub map_bytes: u64,
    /// Grid voxel count.
    pub voxels: usize,
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Builds one map per scene from `scenes` (each: its library and one
/// labelled frame), updates it `repeats + 1` times and measures.
pub fn measure(
    config: &MappingConfig,
    scenes: &[(ModelLibrary, LabelledFrame)],
    repeats: usize,
) -> Result<MappingFigures, MappingError> {
    let mut times = Vec::new();
    let mut first = Vec::new();
    let mut bytes = Vec::new();
    let mut voxels = 0;
    for (lib, lf) in scenes {
        let mut map = OcclusionMap::new(config.clone(), lib.clone())?;
        voxels = map.grid().len();
        first.push(map.update(lf)?.total_ms);
        for _ in 0..repeats {
            times.push(map.update(lf)?.total_ms);
        }
        let msg = map.to_message();
        bytes.push(OcclusionMap::summary(&msg).encoded_bytes as f64);
    }
    Ok(MappingFigures {
        frames: times.len(),
        map_update_ms_median: percentile(&mut times.clone(), 0.5),
        map_update_ms_p95: percentile(&mut times, 0.95),
        map_first_update_ms_median: percentile(&mut first, 0.5),
        map_bytes: percentile(&mut bytes, 0.5) as u64,
        voxels,
    })
}
