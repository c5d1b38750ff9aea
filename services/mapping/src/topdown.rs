//! Top-down (bird's-eye) blocked-column masks for placement sampling.

use crate::occlusion_map::OcclusionMap;
use rummage_geom::Mask2;
use rummage_msgs::map::VoxelState;
use rummage_msgs::ObjectId;

impl OcclusionMap {
    /// The top-down mask of the grid's `nx × ny` columns: a column is
    /// blocked (`true`) when any of its voxels is occupied, occluded or
    /// unknown. Voxels occupied by the objects in `ignore` (for example the
    /// object being placed) do not block.
    pub fn topdown_mask(&self, ignore: &[ObjectId]) -> Mask2 {
        let g = *self.grid();
        let [nx, ny, nz] = g.dims;
        let mut m = Mask2::filled(nx, ny, false);
        let cols = g.columns();
        for col in 0..cols {
            let blocked = (0..nz as usize).any(|k| {
                match self.state_at(col + cols * k).unwrap_or(VoxelState::Unknown) {
                    VoxelState::Free => false,
                    VoxelState::Occupied(o) => !ignore.contains(&o),
                    _ => true,
                }
            });
            if blocked {
                m.set((col % nx as usize) as u32, (col / nx as usize) as u32, true);
            }
        }
        m
    }
}
