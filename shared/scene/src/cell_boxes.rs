//! Sets of voxels as few boxes: runs along x, grown along y, then z.
//!
//! An own-shadow shell of a few hundred voxels becomes a few dozen boxes
//! covering exactly the same space, so that exact checks against it meet
//! a few dozen shapes instead of hundreds (the union is unchanged: every
//! voxel lies in exactly one box, and every box is made of voxels of the
//! set).

use rummage_geom::GridSpec;
use std::collections::HashSet;

/// One box of whole voxels: the voxel index range `lo..=hi` per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellBox {
    /// Lowest voxel index per axis.
    pub lo: [u32; 3],
    /// Highest voxel index per axis (inclusive).
    pub hi: [u32; 3],
}

impl CellBox {
    /// Voxels in the box.
    pub fn voxels(&self) -> usize {
        (0..3)
            .map(|a| (self.hi[a] - self.lo[a] + 1) as usize)
            .product()
    }

    /// World centre and full size of the box in `grid`.
    pub fn center_and_size(&self, grid: &GridSpec) -> ([f64; 3], [f64; 3]) {
        let r = grid.resolution;
        let mut c = [0.0; 3];
        let mut s = [0.0; 3];
        for a in 0..3 {
            let n = (self.hi[a] - self.lo[a] + 1) as f64;
            s[a] = n * r;
            c[a] = grid.origin[a] + (self.lo[a] as f64 + 0.5 * n) * r;
        }
        (c, s)
    }
}

/// Disjoint boxes whose union is exactly the voxels `cells` (linear
/// indices of `grid`): from the lowest voxel left, a run along x, grown
/// along y while every voxel of the next row is in the set and not yet
/// taken, then along z while the next layer is.
pub fn merge_cells(grid: &GridSpec, cells: &[usize]) -> Vec<CellBox> {
    let mut left: HashSet<[u32; 3]> = cells.iter().map(|&i| grid.ijk(i)).collect();
    let mut order: Vec<[u32; 3]> = left.iter().copied().collect();
    // Lowest z, then y, then x first: the linear order of the grid.
    order.sort_unstable_by_key(|c| [c[2], c[1], c[0]]);
    let mut out = Vec::new();
    for start in order {
        if !left.contains(&start) {
            continue;
        }
        let [i0, j0, k0] = start;
        let mut i1 = i0;
        while left.contains(&[i1 + 1, j0, k0]) {
            i1 += 1;
        }
        let row_free =
            |j: u32, k: u32, left: &HashSet<[u32; 3]>| (i0..=i1).all(|i| left.contains(&[i, j, k]));
        let mut j1 = j0;
        while row_free(j1 + 1, k0, &left) {
            j1 += 1;
        }
        let mut k1 = k0;
        while (j0..=j1).all(|j| row_free(j, k1 + 1, &left)) {
            k1 += 1;
        }
        for k in k0..=k1 {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    left.remove(&[i, j, k]);
                }
            }
        }
        out.push(CellBox {
            lo: [i0, j0, k0],
            hi: [i1, j1, k1],
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> GridSpec {
        GridSpec {
            origin: [0.5, -0.2, 0.9],
            resolution: 0.01,
            dims: [12, 10, 8],
        }
    }

    fn inside(b: &CellBox, c: [u32; 3]) -> bool {
        (0..3).all(|a| (b.lo[a]..=b.hi[a]).contains(&c[a]))
    }

    #[test]
    fn the_boxes_cover_exactly_the_cells_once_each() {
        let g = grid();
        // A slab, a column standing on it and a lone voxel, plus a
        // ragged pseudo-random set.
        let mut cells = Vec::new();
        for j in 2..6 {
            for i in 1..9 {
                cells.push(g.linear([i, j, 0]));
                cells.push(g.linear([i, j, 1]));
            }
        }
        for k in 2..6 {
            cells.push(g.linear([3, 3, k]));
        }
        cells.push(g.linear([11, 9, 7]));
        // The ragged part in the top two layers, clear of the rest.
        let mut x = 12345u64;
        let mut next = |n: u32| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 33) as u32 % n
        };
        for _ in 0..150 {
            let c = [next(12), next(10), 6 + next(2)];
            cells.push(g.linear(c));
        }
        cells.sort_unstable();
        cells.dedup();
        let boxes = merge_cells(&g, &cells);
        assert_eq!(
            boxes.iter().map(CellBox::voxels).sum::<usize>(),
            cells.len()
        );
        for &idx in &cells {
            let c = g.ijk(idx);
            assert_eq!(boxes.iter().filter(|b| inside(b, c)).count(), 1, "{c:?}");
        }
        // Every box is made of voxels of the set.
        let set: HashSet<usize> = cells.iter().copied().collect();
        for b in &boxes {
            for k in b.lo[2]..=b.hi[2] {
                for j in b.lo[1]..=b.hi[1] {
                    for i in b.lo[0]..=b.hi[0] {
                        assert!(set.contains(&g.linear([i, j, k])), "{b:?}");
                    }
                }
            }
        }
        // The slab is one box (8 × 4 × 2), far fewer boxes than voxels.
        assert!(boxes.contains(&CellBox {
            lo: [1, 2, 0],
            hi: [8, 5, 1]
        }));
        assert!(boxes.len() * 2 < cells.len(), "{} boxes", boxes.len());
    }

    #[test]
    fn a_box_centre_and_size_are_its_voxels_extent() {
        let g = grid();
        let b = CellBox {
            lo: [1, 2, 3],
            hi: [2, 2, 5],
        };
        let (c, s) = b.center_and_size(&g);
        let lo = g.center([1, 2, 3]);
        let hi = g.center([2, 2, 5]);
        for a in 0..3 {
            assert!((c[a] - 0.5 * (lo[a] + hi[a])).abs() < 1e-12);
        }
        assert!((s[0] - 0.02).abs() < 1e-12 && (s[1] - 0.01).abs() < 1e-12);
        assert!((s[2] - 0.03).abs() < 1e-12);
        assert!(merge_cells(&g, &[]).is_empty());
    }
}
