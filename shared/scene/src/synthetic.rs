//! Synthetic perception and mapping messages from known object poses, for
//! tests and benchmarks (the simulator's ground truth never enters the
//! library proper: callers convert their scene into [`TruthObject`]s).
//!
//! Perceived objects: every object recognised with confidence 1. Voxel
//! map: a voxel whose centre lies inside an object is `Occupied` by it;
//! a voxel whose segment to the camera passes through objects is
//! `Occluded` (direct occluder: the object nearest the camera); every other
//! voxel is `Free`.

use parry3d_f64::query::{Ray, RayCast};
use rummage_geom::{GridSpec, Pose, Shape};
use rummage_msgs::map::{VoxelMap, VoxelState};
use rummage_msgs::objects::{ObjectStatus, PerceivedObject, PerceivedObjects};
use rummage_msgs::{ModelId, ObjectId};
use std::collections::HashMap;

/// The paper's camera position (m).
pub const PAPER_CAMERA: [f64; 3] = [0.33, -0.04, 1.25];

/// An object whose model and pose are known exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthObject {
    /// Id used in the messages.
    pub id: ObjectId,
    /// Its model.
    pub model: ModelId,
    /// The model's shape.
    pub shape: Shape,
    /// Its pose.
    pub pose: Pose,
}

/// The paper's workspace grid: x ∈ [0.67, 1.07], y ∈ [−0.35, 0.35],
/// z ∈ [0.90, 1.20], 1 cm voxels.
pub fn paper_grid() -> GridSpec {
    GridSpec::covering([0.67, -0.35, 0.90], [1.07, 0.35, 1.20], 0.01)
        .expect("the paper grid is valid")
}

/// Every object recognised at its true pose.
pub fn perceived_objects(objects: &[TruthObject], version: u64) -> PerceivedObjects {
    PerceivedObjects {
        version,
        frame_seq: version,
        objects: objects
            .iter()
            .map(|o| PerceivedObject {
                id: o.id,
                model: Some(o.model),
                pose: o.pose,
                confidence: 1.0,
                visible_fraction: 1.0,
                status: ObjectStatus::Recognised,
                points: Vec::new(),
                last_seen_seq: version,
            })
            .collect(),
        discovered: Vec::new(),
    }
}

/// The voxel map seen from `camera` (see the module docs).
pub fn voxel_map(
    objects: &[TruthObject],
    grid: GridSpec,
    camera: [f64; 3],
    version: u64,
    objects_version: u64,
) -> VoxelMap {
    let parts: Vec<_> = objects
        .iter()
        .map(|o| {
            let iso = o.pose.to_isometry();
            let (s, local) = o.shape.to_parry();
            (o.id, o.shape, iso, s, iso * local, o.shape.world_aabb(&iso))
        })
        .collect();
    let cam = nalgebra::Point3::from(camera);
    let mut sets: Vec<Vec<ObjectId>> = Vec::new();
    let mut index: HashMap<Vec<ObjectId>, u32> = HashMap::new();
    let mut states = Vec::with_capacity(grid.len());
    for idx in 0..grid.len() {
        let c = grid.center(grid.ijk(idx));
        if let Some(p) = parts.iter().find(|p| p.1.contains_world(&p.2, &c)) {
            states.push(VoxelState::Occupied(p.0));
            continue;
        }
        let ray = Ray::new(c, cam - c);
        let mut hits: Vec<(f64, ObjectId)> = Vec::new();
        for p in &parts {
            if p.5.cast_local_ray(&ray, 1.0, true).is_none() {
                continue;
            }
            if let Some(t) = p.3.cast_ray(&p.4, &ray, 1.0, true) {
                hits.push((t, p.0));
            }
        }
        if hits.is_empty() {
            states.push(VoxelState::Free);
            continue;
        }
        let direct = hits
            .iter()
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|h| h.1)
            .unwrap_or(hits[0].1);
        let mut ids: Vec<ObjectId> = hits.iter().map(|h| h.1).collect();
        ids.sort();
        ids.dedup();
        let set = *index.entry(ids.clone()).or_insert_with(|| {
            sets.push(ids);
            sets.len() as u32 - 1
        });
        states.push(VoxelState::Occluded { direct, set });
    }
    VoxelMap {
        version,
        frame_seq: version,
        objects_version,
        grid,
        runs: VoxelMap::encode_runs(&states),
        occluder_sets: sets,
        volumes: Vec::new(),
        stacks: Vec::new(),
        camera_eye: Some(camera),
    }
}
