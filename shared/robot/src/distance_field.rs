//! Euclidean distance field of a voxel obstacle grid (Felzenszwalb &
//! Huttenlocher's separable exact EDT).

use rummage_geom::GridSpec;

/// For every voxel, the distance (m) from its centre to the centre of the
/// nearest blocked voxel (0 for blocked voxels, `f32::INFINITY` when the
/// grid has no blocked voxel).
#[derive(Clone, Debug)]
pub struct DistanceField {
    grid: GridSpec,
    dist: Vec<f32>,
}

const BIG: f64 = 1e20;

/// 1-D squared-distance transform of `f` (in place via `out`), sample
/// spacing 1. `v`, `z` are scratch buffers of length ≥ n, n + 1.
fn edt_1d(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        if f[q] >= BIG {
            continue;
        }
        loop {
            let p = v[k];
            if f[p] >= BIG {
                // Replace an "infinite" parabola outright.
                v[k] = q;
                z[k + 1] = f64::INFINITY;
                break;
            }
            let s =
                ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k] {
                if k == 0 {
                    v[0] = q;
                    z[1] = f64::INFINITY;
                    break;
                }
                k -= 1;
                continue;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let d = q as f64 - p as f64;
        *o = if f[p] >= BIG { BIG } else { d * d + f[p] };
    }
}

impl DistanceField {
    /// Computes the field of `blocked` (one flag per voxel, the grid's
    /// linear order). Panics if `blocked.len() != grid.len()`.
    pub fn compute(grid: &GridSpec, blocked: &[bool]) -> Self {
        assert_eq!(
            blocked.len(),
            grid.len(),
            "blocked flags must match the grid"
        );
        let [nx, ny, nz] = grid.dims.map(|d| d as usize);
        let mut d2: Vec<f64> = blocked.iter().map(|&b| if b { 0.0 } else { BIG }).collect();
        let m = nx.max(ny).max(nz);
        let (mut f, mut out, mut v, mut z) = (
            vec![0.0; m],
            vec![0.0; m],
            vec![0usize; m],
            vec![0.0; m + 1],
        );
        let idx = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
        // Pass along x, then y, then z.
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    f[i] = d2[idx(i, j, k)];
                }
                edt_1d(&f[..nx], &mut out[..nx], &mut v, &mut z);
                for i in 0..nx {
                    d2[idx(i, j, k)] = out[i];
                }
            }
        }
        for k in 0..nz {
            for i in 0..nx {
                for j in 0..ny {
                    f[j] = d2[idx(i, j, k)];
                }
                edt_1d(&f[..ny], &mut out[..ny], &mut v, &mut z);
                for j in 0..ny {
                    d2[idx(i, j, k)] = out[j];
                }
            }
        }
        for j in 0..ny {
            for i in 0..nx {
                for k in 0..nz {
                    f[k] = d2[idx(i, j, k)];
                }
                edt_1d(&f[..nz], &mut out[..nz], &mut v, &mut z);
                for k in 0..nz {
                    d2[idx(i, j, k)] = out[k];
                }
            }
        }
        let res = grid.resolution;
        let dist = d2
            .iter()
            .map(|&s| {
                if s >= BIG * 0.5 {
                    f32::INFINITY
                } else {
                    (s.sqrt() * res) as f32
                }
            })
            .collect();
        DistanceField { grid: *grid, dist }
    }

    /// The grid.
    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// Distance (m) from voxel `ijk`'s centre to the nearest blocked voxel centre.
    #[inline]
    pub fn at(&self, ijk: [u32; 3]) -> f32 {
        self.dist[self.grid.linear(ijk)]
    }

    /// A lower bound (m) on the distance from world point `p` to the centre
    /// of any blocked voxel: the field at the nearest voxel minus the
    /// distance from `p` to that voxel's centre (triangle inequality), or
    /// the distance to the box of all voxel centres when that is larger.
    #[inline]
    pub fn lower_bound(&self, p: &nalgebra::Point3<f64>) -> f64 {
        let g = &self.grid;
        let mut ijk = [0u32; 3];
        for a in 0..3 {
            // Truncation equals the floor wherever the clamp keeps the
            // value; the cast saturates and sends NaN to 0.
            let t = ((p[a] - g.origin[a]) / g.resolution) as i64;
            ijk[a] = t.clamp(0, g.dims[a] as i64 - 1) as u32;
        }
        let c = g.center(ijk);
        let through_field = self.at(ijk) as f64 - (p - c).norm();
        // Outside the grid, the box of voxel centres bounds better.
        let half = g.resolution * 0.5;
        let mut out = 0.0;
        for a in 0..3 {
            let lo = g.origin[a] + half;
            let hi = g.origin[a] + g.dims[a] as f64 * g.resolution - half;
            let d = (lo - p[a]).max(p[a] - hi).max(0.0);
            out += d * d;
        }
        through_field.max(out.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn matches_brute_force() {
        let grid = GridSpec {
            origin: [0.0, 0.0, 0.0],
            resolution: 0.01,
            dims: [13, 9, 7],
        };
        let mut rng = SplitMix64::new(3);
        for density in [0.0, 0.002, 0.05, 0.5] {
            let blocked: Vec<bool> = (0..grid.len()).map(|_| rng.next_f64() < density).collect();
            let df = DistanceField::compute(&grid, &blocked);
            let centres: Vec<_> = (0..grid.len())
                .filter(|&i| blocked[i])
                .map(|i| grid.center(grid.ijk(i)))
                .collect();
            for i in 0..grid.len() {
                let c = grid.center(grid.ijk(i));
                let want = centres
                    .iter()
                    .map(|b| (b - c).norm())
                    .fold(f64::INFINITY, f64::min);
                let got = df.at(grid.ijk(i)) as f64;
                if want.is_infinite() {
                    assert!(got.is_infinite());
                } else {
                    assert!((got - want).abs() < 1e-6, "voxel {i}: {got} vs {want}");
                }
            }
        }
    }

    #[test]
    fn lower_bound_holds_inside_and_outside_the_grid() {
        let grid = GridSpec {
            origin: [0.1, -0.2, 0.0],
            resolution: 0.01,
            dims: [15, 11, 8],
        };
        let mut rng = SplitMix64::new(8);
        let blocked: Vec<bool> = (0..grid.len()).map(|_| rng.next_f64() < 0.01).collect();
        let df = DistanceField::compute(&grid, &blocked);
        let centres: Vec<_> = (0..grid.len())
            .filter(|&i| blocked[i])
            .map(|i| grid.center(grid.ijk(i)))
            .collect();
        let mut far_outside = 0;
        for _ in 0..2000 {
            let p = nalgebra::Point3::new(
                rng.uniform(-0.3, 0.6),
                rng.uniform(-0.6, 0.3),
                rng.uniform(-0.4, 0.5),
            );
            let truth = centres
                .iter()
                .map(|b| (b - p).norm())
                .fold(f64::INFINITY, f64::min);
            let lb = df.lower_bound(&p);
            assert!(lb <= truth + 1e-9, "{p}: {lb} > {truth}");
            if grid.locate(&p).is_none() && lb > 0.1 {
                far_outside += 1;
            }
        }
        // Far from the grid the bound is the distance to it, not negative.
        assert!(far_outside > 200, "{far_outside}");
    }
}
