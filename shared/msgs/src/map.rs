//! Mapping → planners and clients: the occlusion voxel map.

use crate::ids::ObjectId;
use rummage_geom::GridSpec;
use serde::{Deserialize, Serialize};

/// State of one voxel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub enum VoxelState {
    /// Never observed.
    Unknown,
    /// Observed empty.
    Free,
    /// Inside a perceived object.
    Occupied(ObjectId),
    /// Hidden behind objects: `direct` is the nearest occluder along the
    /// camera ray; `set` indexes [`VoxelMap::occluder_sets`] (every object
    /// that hides the voxel, across frames).
    Occluded {
        /// The object directly in front.
        direct: ObjectId,
        /// Index into `occluder_sets`.
        set: u32,
    },
}

/// A run of identical voxels in linear-index order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct VoxelRun {
    /// Number of voxels (≥ 1).
    pub len: u32,
    /// Their state.
    pub state: VoxelState,
}

/// Occlusion volumes of one object (voxel counts).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct ObjectVolumes {
    /// The object.
    pub object: ObjectId,
    /// Voxels it occupies.
    pub occupied: u32,
    /// Voxels it occludes, O_i (shared with others or not).
    pub occluded: u32,
    /// Voxels it occludes directly, Õ_i.
    pub direct: u32,
}

/// A stack: an object resting on the table and everything above it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct StackVolume {
    /// The bottom object (resting on the table).
    pub base: ObjectId,
    /// Every object in the stack, base first.
    pub members: Vec<ObjectId>,
    /// Direct occlusion voxels of the whole stack.
    pub direct: u32,
}

/// The occlusion voxel map, run-length encoded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct VoxelMap {
    /// Increases with every publication.
    pub version: u64,
    /// Frame sequence number incorporated last.
    pub frame_seq: u64,
    /// Version of the perceived objects used for occupied voxels.
    pub objects_version: u64,
    /// Grid geometry.
    pub grid: GridSpec,
    /// Runs covering every voxel exactly once, in linear-index order.
    pub runs: Vec<VoxelRun>,
    /// Sets of occluding objects referenced by [`VoxelState::Occluded`].
    pub occluder_sets: Vec<Vec<ObjectId>>,
    /// Per-object volumes.
    pub volumes: Vec<ObjectVolumes>,
    /// Per-stack direct occlusion volumes (the "hidden by" weights).
    pub stacks: Vec<StackVolume>,
    /// World position of the camera of the latest frame incorporated (none
    /// before the first frame): planners use it to replace the map's
    /// conservative outline of a recognised object by the exact shadow the
    /// object casts.
    pub camera_eye: Option<[f64; 3]>,
}

/// Why a voxel map cannot be expanded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// Grid spec unusable.
    #[error("voxel map grid: {0}")]
    Grid(#[from] rummage_geom::GridError),
    /// Runs do not cover the grid exactly.
    #[error("voxel map runs cover {covered} voxels but the grid has {expected}")]
    Coverage {
        /// Voxels covered by the runs.
        covered: u64,
        /// Voxels in the grid.
        expected: u64,
    },
    /// An occluded run names a missing occluder set.
    #[error("voxel run names occluder set {set} but the map has {available}")]
    BadOccluderSet {
        /// The set index.
        set: u32,
        /// Sets available.
        available: usize,
    },
}

impl VoxelMap {
    /// Run-length encodes a dense voxel array (`states.len()` must equal `grid.len()`).
    pub fn encode_runs(states: &[VoxelState]) -> Vec<VoxelRun> {
        let mut runs: Vec<VoxelRun> = Vec::new();
        for &s in states {
            match runs.last_mut() {
                Some(r) if r.state == s && r.len < u32::MAX => r.len += 1,
                _ => runs.push(VoxelRun { len: 1, state: s }),
            }
        }
        runs
    }

    /// The top-down obstacle mask of expanded `states` (one cell per grid
    /// column, x fastest): a column is blocked when any of its voxels is
    /// occupied, occluded or unknown — except voxels occupied only by an
    /// object in `ignore` (e.g. the object about to be moved).
    pub fn top_down_mask(
        grid: &GridSpec,
        states: &[VoxelState],
        ignore: &[ObjectId],
    ) -> rummage_geom::Mask2 {
        let [nx, ny, nz] = grid.dims;
        let mut mask = rummage_geom::Mask2::filled(nx, ny, false);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let blocked = match states[grid.linear([i, j, k])] {
                        VoxelState::Free => false,
                        VoxelState::Occupied(o) => !ignore.contains(&o),
                        VoxelState::Occluded { .. } | VoxelState::Unknown => true,
                    };
                    if blocked {
                        mask.set(i, j, true);
                    }
                }
            }
        }
        mask
    }

    /// Checks the grid and that the runs cover it exactly, then expands the
    /// runs into one state per voxel. Never allocates more than the
    /// (validated, bounded) grid size.
    pub fn expand(&self) -> Result<Vec<VoxelState>, MapError> {
        self.grid.validate()?;
        let expected = self.grid.len() as u64;
        let mut covered = 0u64;
        for r in &self.runs {
            if let VoxelState::Occluded { set, .. } = r.state {
                if set as usize >= self.occluder_sets.len() {
                    return Err(MapError::BadOccluderSet {
                        set,
                        available: self.occluder_sets.len(),
                    });
                }
            }
            covered += r.len as u64;
            if covered > expected {
                break;
            }
        }
        if covered != expected {
            return Err(MapError::Coverage { covered, expected });
        }
        let mut out = Vec::with_capacity(expected as usize);
        for r in &self.runs {
            out.extend(std::iter::repeat_n(r.state, r.len as usize));
        }
        Ok(out)
    }
}

/// JSON summary of the latest map, for clients.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapSummary {
    /// Map version.
    pub version: u64,
    /// Frame incorporated last.
    pub frame_seq: u64,
    /// Grid geometry.
    pub grid: GridSpec,
    /// Voxel counts by state.
    pub free: u64,
    /// Occupied voxels.
    pub occupied: u64,
    /// Occluded voxels.
    pub occluded: u64,
    /// Unknown voxels.
    pub unknown: u64,
    /// Per-object volumes.
    pub volumes: Vec<ObjectVolumes>,
    /// Per-stack volumes.
    pub stacks: Vec<StackVolume>,
    /// Size of the binary map message in bytes.
    pub encoded_bytes: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> GridSpec {
        GridSpec {
            origin: [0.0; 3],
            resolution: 0.1,
            dims: [2, 2, 2],
        }
    }

    #[test]
    fn runs_round_trip() {
        let states = vec![
            VoxelState::Free,
            VoxelState::Free,
            VoxelState::Occupied(ObjectId(3)),
            VoxelState::Occluded {
                direct: ObjectId(3),
                set: 0,
            },
            VoxelState::Occluded {
                direct: ObjectId(3),
                set: 0,
            },
            VoxelState::Unknown,
            VoxelState::Unknown,
            VoxelState::Unknown,
        ];
        let map = VoxelMap {
            version: 1,
            frame_seq: 1,
            objects_version: 1,
            grid: grid(),
            runs: VoxelMap::encode_runs(&states),
            occluder_sets: vec![vec![ObjectId(3)]],
            volumes: vec![],
            stacks: vec![],
            camera_eye: None,
        };
        assert_eq!(map.runs.len(), 4);
        assert_eq!(map.expand().unwrap(), states);
    }

    #[test]
    fn top_down_mask_blocks_non_free_columns() {
        let g = grid();
        let mut states = vec![VoxelState::Free; 8];
        states[g.linear([0, 0, 1])] = VoxelState::Occupied(ObjectId(3));
        states[g.linear([1, 1, 0])] = VoxelState::Unknown;
        let m = VoxelMap::top_down_mask(&g, &states, &[]);
        assert!(
            m.get_or(0, 0, false)
                && m.get_or(1, 1, false)
                && !m.get_or(1, 0, true)
                && !m.get_or(0, 1, true)
        );
        let m = VoxelMap::top_down_mask(&g, &states, &[ObjectId(3)]);
        assert!(!m.get_or(0, 0, true));
    }

    #[test]
    fn hostile_runs_are_rejected_without_allocating() {
        let mut map = VoxelMap {
            version: 1,
            frame_seq: 1,
            objects_version: 0,
            grid: grid(),
            runs: vec![
                VoxelRun {
                    len: u32::MAX,
                    state: VoxelState::Free
                };
                4
            ],
            occluder_sets: vec![],
            volumes: vec![],
            stacks: vec![],
            camera_eye: None,
        };
        assert!(matches!(map.expand(), Err(MapError::Coverage { .. })));
        map.runs = vec![VoxelRun {
            len: 8,
            state: VoxelState::Occluded {
                direct: ObjectId(1),
                set: 7,
            },
        }];
        assert!(matches!(map.expand(), Err(MapError::BadOccluderSet { .. })));
        map.grid.dims = [u32::MAX, u32::MAX, 1];
        assert!(matches!(map.expand(), Err(MapError::Grid(_))));
    }
}
