//! Top-down (bird's-eye) masks: obstacle masks of a workspace and
//! footprint kernels of objects, and their correlation.

use crate::shape::Shape;
use nalgebra::{Point3, Vector2};
use serde::{Deserialize, Serialize};

/// A 2-D boolean mask of `width` (x) × `height` (y) cells, row-major with
/// x fastest: cell `(i, j)` is `cells[i + width·j]`.
///
/// As a workspace mask, `true` means blocked. As a footprint kernel, `true`
/// means covered by the object, and the kernel's centre cell
/// `(width / 2, height / 2)` sits under the object's origin (kernels always
/// have odd sizes).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "arbitrary", derive(proptest_derive::Arbitrary))]
pub struct Mask2 {
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// Cell values, x fastest.
    pub cells: Vec<bool>,
}

impl Mask2 {
    /// A mask with every cell set to `value`.
    pub fn filled(width: u32, height: u32, value: bool) -> Self {
        Mask2 {
            width,
            height,
            cells: vec![value; width as usize * height as usize],
        }
    }

    /// The value of cell `(i, j)`; cells outside the mask read as `outside`.
    #[inline]
    pub fn get_or(&self, i: i64, j: i64, outside: bool) -> bool {
        if i < 0 || j < 0 || i >= self.width as i64 || j >= self.height as i64 {
            outside
        } else {
            self.cells[i as usize + self.width as usize * j as usize]
        }
    }

    /// Sets cell `(i, j)` (which must be inside the mask).
    #[inline]
    pub fn set(&mut self, i: u32, j: u32, value: bool) {
        let w = self.width as usize;
        self.cells[i as usize + w * j as usize] = value;
    }

    /// Number of set cells.
    pub fn count(&self) -> usize {
        self.cells.iter().filter(|&&c| c).count()
    }

    /// The footprint kernel of `shape` rotated by `yaw`, on cells of side
    /// `resolution`, grown by `pad_cells` cells on every side.
    ///
    /// Conservative: a cell is set when any part of it may overlap the
    /// footprint (its centre lies within half a cell diagonal of it).
    pub fn footprint(shape: &Shape, yaw: f64, resolution: f64, pad_cells: u32) -> Self {
        let margin = resolution * std::f64::consts::FRAC_1_SQRT_2 + pad_cells as f64 * resolution;
        let reach = shape.footprint_radius() + margin;
        let half = (reach / resolution).ceil() as u32;
        let size = 2 * half + 1;
        let mut m = Mask2::filled(size, size, false);
        let (s, c) = yaw.sin_cos();
        for j in 0..size {
            for i in 0..size {
                let x = (i as f64 - half as f64) * resolution;
                let y = (j as f64 - half as f64) * resolution;
                // Into the object's frame.
                let local = Vector2::new(c * x + s * y, -s * x + c * y);
                if footprint_distance(shape, local) <= margin {
                    m.set(i, j, true);
                }
            }
        }
        m
    }

    /// Every cell `(i, j)` at which `kernel`, centred there, covers no set
    /// cell of `self` and stays inside it (a workspace obstacle mask
    /// correlated with a footprint).
    pub fn free_placements(&self, kernel: &Mask2) -> Vec<(u32, u32)> {
        let hx = (kernel.width / 2) as i64;
        let hy = (kernel.height / 2) as i64;
        let offsets: Vec<(i64, i64)> = (0..kernel.height)
            .flat_map(|j| (0..kernel.width).map(move |i| (i, j)))
            .filter(|&(i, j)| kernel.cells[(i + kernel.width * j) as usize])
            .map(|(i, j)| (i as i64 - hx, j as i64 - hy))
            .collect();
        let mut out = Vec::new();
        for j in 0..self.height as i64 {
            for i in 0..self.width as i64 {
                if offsets
                    .iter()
                    .all(|&(di, dj)| !self.get_or(i + di, j + dj, true))
                {
                    out.push((i as u32, j as u32));
                }
            }
        }
        out
    }
}

/// Distance from a local 2-D point to the shape's footprint (0 inside).
fn footprint_distance(shape: &Shape, p: Vector2<f64>) -> f64 {
    match *shape {
        Shape::Box { size } => {
            let dx = (p.x.abs() - size[0] * 0.5).max(0.0);
            let dy = (p.y.abs() - size[1] * 0.5).max(0.0);
            (dx * dx + dy * dy).sqrt()
        }
        Shape::Cylinder { radius, .. } => (p.norm() - radius).max(0.0),
    }
}

/// True when the world point's (x, y) lies within `shape`'s footprint at
/// `pose` (ignoring z).
pub fn footprint_contains(shape: &Shape, pose: &nalgebra::Isometry3<f64>, x: f64, y: f64) -> bool {
    let local = pose.inverse_transform_point(&Point3::new(x, y, pose.translation.z));
    footprint_distance(shape, Vector2::new(local.x, local.y)) <= 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_kernel_is_odd_centred_and_conservative() {
        let s = Shape::Box {
            size: [0.04, 0.02, 0.1],
        };
        let k = Mask2::footprint(&s, 0.0, 0.01, 0);
        assert_eq!(k.width % 2, 1);
        let c = (k.width / 2) as i64;
        assert!(k.get_or(c, c, false));
        // Covers at least the true footprint: 4 × 2 cells.
        assert!(k.count() >= 8);
        // Rotating by 90° swaps extents.
        let k90 = Mask2::footprint(&s, std::f64::consts::FRAC_PI_2, 0.01, 0);
        assert!(k90.get_or(c, c + 2, false) && !k90.get_or(c + 3, c, false));
    }

    #[test]
    fn padding_grows_kernel() {
        let s = Shape::Cylinder {
            radius: 0.015,
            height: 0.1,
        };
        let a = Mask2::footprint(&s, 0.0, 0.01, 0).count();
        let b = Mask2::footprint(&s, 0.0, 0.01, 2).count();
        assert!(b > a);
    }

    #[test]
    fn free_placements_respect_obstacles_and_borders() {
        let mut ws = Mask2::filled(10, 10, false);
        let kernel = Mask2::filled(3, 3, true);
        // Free grid: centres 1..=8 on both axes.
        assert_eq!(ws.free_placements(&kernel).len(), 64);
        ws.set(5, 5, true);
        let free = ws.free_placements(&kernel);
        assert!(free
            .iter()
            .all(|&(i, j)| (i as i64 - 5).abs() > 1 || (j as i64 - 5).abs() > 1));
        assert_eq!(free.len(), 64 - 9);
        let blocked = Mask2::filled(10, 10, true);
        assert!(blocked.free_placements(&kernel).is_empty());
    }

    #[test]
    fn footprint_contains_rotated_box() {
        let s = Shape::Box {
            size: [0.1, 0.02, 0.05],
        };
        let pose =
            crate::Pose::from_xyz_yaw([1.0, 0.0, 0.9], std::f64::consts::FRAC_PI_2).to_isometry();
        assert!(footprint_contains(&s, &pose, 1.0, 0.04));
        assert!(!footprint_contains(&s, &pose, 1.04, 0.0));
    }
}
