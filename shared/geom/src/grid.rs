//! Voxel-grid index maths.
//!
//! A grid is an axis-aligned box of `dims[0] × dims[1] × dims[2]` cubic
//! voxels of side `resolution`, whose minimum corner is `origin`. Linear
//! indices run x fastest, then y, then z: `i + nx·(j + ny·k)`.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// Upper bound on the voxel count of any grid (about 268 M voxels):
/// guards allocations driven by untrusted grid specs.
pub const MAX_VOXELS: u64 = 1 << 28;

/// Integer voxel coordinates `(i, j, k)`.
pub type VoxelIndex = [u32; 3];

/// Why a grid spec is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The resolution is not a finite positive length.
    #[error("grid resolution must be a finite positive length, got {0}")]
    BadResolution(f64),
    /// The origin has a non-finite coordinate.
    #[error("grid origin must be finite, got {0:?}")]
    BadOrigin([f64; 3]),
    /// A dimension is zero or the grid is too large.
    #[error("grid dimensions {dims:?} must be non-zero with at most {max} voxels")]
    BadDims {
        /// The dimensions given.
        dims: [u32; 3],
        /// The largest voxel count allowed.
        max: u64,
    },
}

/// Geometry of a voxel grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "arbitrary", derive(proptest_derive::Arbitrary))]
pub struct GridSpec {
    /// World coordinates of the grid's minimum corner (m).
    pub origin: [f64; 3],
    /// Voxel side length (m).
    pub resolution: f64,
    /// Number of voxels along x, y and z.
    pub dims: [u32; 3],
}

impl GridSpec {
    /// The smallest grid of voxels of side `resolution` that covers the box
    /// `[min, max]`, anchored at `min`.
    pub fn covering(min: [f64; 3], max: [f64; 3], resolution: f64) -> Result<Self, GridError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(GridError::BadResolution(resolution));
        }
        let mut dims = [0u32; 3];
        for a in 0..3 {
            let n = ((max[a] - min[a]) / resolution - 1e-9).ceil();
            dims[a] = if n.is_finite() && n >= 1.0 && n < u32::MAX as f64 {
                n as u32
            } else {
                0
            };
        }
        let g = GridSpec {
            origin: min,
            resolution,
            dims,
        };
        g.validate()?;
        Ok(g)
    }

    /// Checks resolution, origin and size limits.
    pub fn validate(&self) -> Result<(), GridError> {
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(GridError::BadResolution(self.resolution));
        }
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(GridError::BadOrigin(self.origin));
        }
        let n = self.dims.iter().map(|&d| d as u64).product::<u64>();
        if self.dims.contains(&0) || n > MAX_VOXELS {
            return Err(GridError::BadDims {
                dims: self.dims,
                max: MAX_VOXELS,
            });
        }
        Ok(())
    }

    /// Total number of voxels.
    pub fn len(&self) -> usize {
        self.dims.iter().map(|&d| d as usize).product()
    }

    /// True when the grid has no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of columns in a top-down view (`nx · ny`).
    pub fn columns(&self) -> usize {
        self.dims[0] as usize * self.dims[1] as usize
    }

    /// Linear index of voxel `ijk` (which must be inside the grid).
    #[inline]
    pub fn linear(&self, ijk: VoxelIndex) -> usize {
        let [nx, ny, _] = self.dims;
        ijk[0] as usize + nx as usize * (ijk[1] as usize + ny as usize * ijk[2] as usize)
    }

    /// Voxel coordinates of linear index `idx`.
    #[inline]
    pub fn ijk(&self, idx: usize) -> VoxelIndex {
        let nx = self.dims[0] as usize;
        let ny = self.dims[1] as usize;
        [
            (idx % nx) as u32,
            ((idx / nx) % ny) as u32,
            (idx / (nx * ny)) as u32,
        ]
    }

    /// World position of the centre of voxel `ijk`.
    #[inline]
    pub fn center(&self, ijk: VoxelIndex) -> Point3<f64> {
        Point3::new(
            self.origin[0] + (ijk[0] as f64 + 0.5) * self.resolution,
            self.origin[1] + (ijk[1] as f64 + 0.5) * self.resolution,
            self.origin[2] + (ijk[2] as f64 + 0.5) * self.resolution,
        )
    }

    /// World position of the minimum corner of voxel `ijk`.
    #[inline]
    pub fn corner(&self, ijk: VoxelIndex) -> Point3<f64> {
        Point3::new(
            self.origin[0] + ijk[0] as f64 * self.resolution,
            self.origin[1] + ijk[1] as f64 * self.resolution,
            self.origin[2] + ijk[2] as f64 * self.resolution,
        )
    }

    /// The world point's voxel, or `None` outside the grid.
    pub fn locate(&self, p: &Point3<f64>) -> Option<VoxelIndex> {
        let mut out = [0u32; 3];
        for a in 0..3 {
            let f = ((p[a] - self.origin[a]) / self.resolution).floor();
            if !(f >= 0.0 && f < self.dims[a] as f64) {
                return None;
            }
            out[a] = f as u32;
        }
        Some(out)
    }

    /// World coordinates of the grid's maximum corner.
    pub fn max_corner(&self) -> [f64; 3] {
        [0, 1, 2].map(|a| self.origin[a] + self.dims[a] as f64 * self.resolution)
    }

    /// Voxel index range (inclusive min, exclusive max) overlapped by the
    /// world box `[min, max]`, clamped to the grid; `None` when disjoint.
    pub fn index_range(&self, min: [f64; 3], max: [f64; 3]) -> Option<([u32; 3], [u32; 3])> {
        let mut lo = [0u32; 3];
        let mut hi = [0u32; 3];
        for a in 0..3 {
            let l = ((min[a] - self.origin[a]) / self.resolution)
                .floor()
                .max(0.0);
            let h = ((max[a] - self.origin[a]) / self.resolution)
                .ceil()
                .min(self.dims[a] as f64);
            // Also rejects NaN bounds.
            if l.partial_cmp(&h) != Some(std::cmp::Ordering::Less) {
                return None;
            }
            lo[a] = l as u32;
            hi[a] = h as u32;
        }
        Some((lo, hi))
    }
}

/// A summed-volume table of a grid's flagged voxels: the number of flagged
/// voxels in any index box in constant time.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VoxelCounts {
    /// `(nx + 1) · (ny + 1) · (nz + 1)` prefix sums.
    sums: Vec<u32>,
    /// `nx + 1`, `ny + 1`.
    stride: [usize; 2],
}

impl VoxelCounts {
    /// The table of `flags` (one per voxel of `grid`, linear order).
    /// Panics when `flags.len() != grid.len()`.
    pub fn new(grid: &GridSpec, flags: &[bool]) -> Self {
        assert_eq!(flags.len(), grid.len(), "one flag per voxel");
        let [nx, ny, nz] = grid.dims.map(|d| d as usize);
        let (sx, sy) = (nx + 1, ny + 1);
        let mut s = vec![0u32; sx * sy * (nz + 1)];
        let at = |i: usize, j: usize, k: usize| i + sx * (j + sy * k);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let v = flags[i + nx * (j + ny * k)] as u32;
                    s[at(i + 1, j + 1, k + 1)] = v
                        .wrapping_add(s[at(i, j + 1, k + 1)])
                        .wrapping_add(s[at(i + 1, j, k + 1)])
                        .wrapping_add(s[at(i + 1, j + 1, k)])
                        .wrapping_sub(s[at(i, j, k + 1)])
                        .wrapping_sub(s[at(i, j + 1, k)])
                        .wrapping_sub(s[at(i + 1, j, k)])
                        .wrapping_add(s[at(i, j, k)]);
                }
            }
        }
        VoxelCounts {
            sums: s,
            stride: [sx, sy],
        }
    }

    /// Flagged voxels in the index box `[lo, hi)` (as returned by
    /// [`GridSpec::index_range`] for the same grid); 0 for an empty table.
    pub fn count(&self, lo: [u32; 3], hi: [u32; 3]) -> u32 {
        if self.sums.is_empty() {
            return 0;
        }
        let [sx, sy] = self.stride;
        let at = |i: u32, j: u32, k: u32| i as usize + sx * (j as usize + sy * k as usize);
        let [a, b, c] = lo;
        let [d, e, f] = hi;
        self.sums[at(d, e, f)]
            .wrapping_sub(self.sums[at(a, e, f)])
            .wrapping_sub(self.sums[at(d, b, f)])
            .wrapping_sub(self.sums[at(d, e, c)])
            .wrapping_add(self.sums[at(a, b, f)])
            .wrapping_add(self.sums[at(a, e, c)])
            .wrapping_add(self.sums[at(d, b, c)])
            .wrapping_sub(self.sums[at(a, b, c)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn voxel_counts_match_a_direct_count(
            bits in proptest::collection::vec(any::<bool>(), 60),
            lo in proptest::array::uniform3(0u32..5),
            hi in proptest::array::uniform3(0u32..5),
        ) {
            let g = GridSpec { origin: [0.0; 3], resolution: 0.1, dims: [3, 4, 5] };
            let c = VoxelCounts::new(&g, &bits);
            let hi = [hi[0].min(3).max(lo[0].min(3)), hi[1].min(4).max(lo[1].min(4)), hi[2].max(lo[2])];
            let lo = [lo[0].min(hi[0]), lo[1].min(hi[1]), lo[2].min(hi[2])];
            let mut n = 0;
            for k in lo[2]..hi[2] {
                for j in lo[1]..hi[1] {
                    for i in lo[0]..hi[0] {
                        n += bits[g.linear([i, j, k])] as u32;
                    }
                }
            }
            prop_assert_eq!(c.count(lo, hi), n);
        }
    }

    fn paper_grid() -> GridSpec {
        GridSpec::covering([0.67, -0.35, 0.90], [1.07, 0.35, 1.20], 0.01).unwrap()
    }

    #[test]
    fn covering_paper_workspace() {
        let g = paper_grid();
        assert_eq!(g.dims, [40, 70, 30]);
        assert_eq!(g.len(), 84_000);
        assert_eq!(g.columns(), 2800);
    }

    #[test]
    fn locate_centre_round_trip() {
        let g = paper_grid();
        let ijk = [3, 69, 29];
        assert_eq!(g.locate(&g.center(ijk)), Some(ijk));
        assert_eq!(g.locate(&Point3::new(0.5, 0.0, 1.0)), None);
        assert_eq!(g.locate(&Point3::new(f64::NAN, 0.0, 1.0)), None);
    }

    #[test]
    fn rejects_bad_specs() {
        assert!(GridSpec::covering([0.0; 3], [1.0; 3], 0.0).is_err());
        let huge = GridSpec {
            origin: [0.0; 3],
            resolution: 0.01,
            dims: [u32::MAX, 2, 2],
        };
        assert!(huge.validate().is_err());
        let nan = GridSpec {
            origin: [f64::NAN, 0.0, 0.0],
            resolution: 0.01,
            dims: [1, 1, 1],
        };
        assert!(nan.validate().is_err());
    }

    #[test]
    fn index_range_clamps() {
        let g = paper_grid();
        let (lo, hi) = g
            .index_range([0.0, -1.0, 0.0], [0.695, -0.34, 0.915])
            .unwrap();
        assert_eq!(lo, [0, 0, 0]);
        assert_eq!(hi, [3, 1, 2]);
        assert!(g.index_range([2.0, 0.0, 1.0], [3.0, 0.1, 1.1]).is_none());
    }

    proptest! {
        #[test]
        fn linear_ijk_inverse(i in 0u32..40, j in 0u32..70, k in 0u32..30) {
            let g = paper_grid();
            let idx = g.linear([i, j, k]);
            prop_assert!(idx < g.len());
            prop_assert_eq!(g.ijk(idx), [i, j, k]);
        }
    }
}
