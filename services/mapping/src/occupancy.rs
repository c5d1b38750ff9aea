//! Voxels occupied by an object: from its model and pose, or from its points.

use nalgebra::{Point3, Vector2};
use rummage_geom::{GridSpec, Pose, Shape};

/// Overlap below this (m) does not count, so faces that merely touch a
/// voxel boundary (an object's bottom on the table) do not fill it.
const EPS: f64 = 1e-6;

/// Linear indices of the voxels whose volume intersects `shape` at `pose`.
///
/// Exact for upright poses (yaw only): the voxel's z range must overlap the
/// shape's, and its square footprint must meet the shape's footprint
/// (separating axes for boxes, closest point for cylinders). Tilted poses
/// fall back to the shape's world bounding box (conservative).
pub fn shape_voxels(grid: &GridSpec, shape: &Shape, pose: &Pose) -> Vec<usize> {
    let iso = pose.to_isometry();
    let aabb = shape.world_aabb(&iso);
    let Some((lo, hi)) = grid.index_range(
        [aabb.mins.x + EPS, aabb.mins.y + EPS, aabb.mins.z + EPS],
        [aabb.maxs.x - EPS, aabb.maxs.y - EPS, aabb.maxs.z - EPS],
    ) else {
        return Vec::new();
    };
    let upright = pose.is_upright(1e-3);
    let yaw = pose.yaw();
    let (s, c) = yaw.sin_cos();
    let centre = Vector2::new(iso.translation.x, iso.translation.y);
    let r = grid.resolution;
    let mut out = Vec::new();
    for k in lo[2]..hi[2] {
        for j in lo[1]..hi[1] {
            for i in lo[0]..hi[0] {
                let min = grid.corner([i, j, k]);
                if !upright || footprint_meets_square(shape, centre, c, s, &min, r) {
                    out.push(grid.linear([i, j, k]));
                }
            }
        }
    }
    out
}

/// Whether the shape's footprint (centre, yaw cos/sin) meets the square
/// `[min.x, min.x + r] × [min.y, min.y + r]` with positive area.
fn footprint_meets_square(
    shape: &Shape,
    centre: Vector2<f64>,
    c: f64,
    s: f64,
    min: &Point3<f64>,
    r: f64,
) -> bool {
    let sq_c = Vector2::new(min.x + 0.5 * r, min.y + 0.5 * r);
    let h = 0.5 * r;
    match *shape {
        Shape::Box { size } => {
            let (ax, ay) = (Vector2::new(c, s), Vector2::new(-s, c));
            let (hx, hy) = (0.5 * size[0], 0.5 * size[1]);
            let d = sq_c - centre;
            // Axes of the square (world x, y).
            let ext_x = hx * ax.x.abs() + hy * ay.x.abs();
            let ext_y = hx * ax.y.abs() + hy * ay.y.abs();
            if d.x.abs() >= ext_x + h - EPS || d.y.abs() >= ext_y + h - EPS {
                return false;
            }
            // Axes of the box.
            let sq_on = |a: Vector2<f64>| h * (a.x.abs() + a.y.abs());
            d.dot(&ax).abs() < hx + sq_on(ax) - EPS && d.dot(&ay).abs() < hy + sq_on(ay) - EPS
        }
        Shape::Cylinder { radius, .. } => {
            let q = Vector2::new(
                centre.x.clamp(min.x, min.x + r),
                centre.y.clamp(min.y, min.y + r),
            );
            (q - centre).norm() < radius - EPS
        }
    }
}

/// Linear indices of the voxels containing the given world points (deduplicated).
pub fn point_voxels(grid: &GridSpec, points: &[[f32; 3]]) -> Vec<usize> {
    let mut out: Vec<usize> = points
        .iter()
        .filter_map(|p| {
            grid.locate(&Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                .map(|ijk| grid.linear(ijk))
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> GridSpec {
        GridSpec::covering([0.0, 0.0, 0.0], [0.1, 0.1, 0.1], 0.01).unwrap()
    }

    #[test]
    fn aligned_box_fills_exactly_its_voxels() {
        let g = grid();
        let s = Shape::Box {
            size: [0.02, 0.04, 0.03],
        };
        let v = shape_voxels(&g, &s, &Pose::from_xyz_yaw([0.05, 0.05, 0.015], 0.0));
        assert_eq!(v.len(), 2 * 4 * 3);
    }

    #[test]
    fn rotated_box_and_cylinder_are_covered() {
        let g = grid();
        let s = Shape::Box {
            size: [0.03, 0.02, 0.03],
        };
        let pose = Pose::from_xyz_yaw([0.051, 0.047, 0.015], 0.7);
        let v = shape_voxels(&g, &s, &pose);
        // Every voxel containing a point of the shape is filled.
        let iso = pose.to_isometry();
        for a in 0..40 {
            for b in 0..40 {
                let p =
                    iso * Point3::new(-0.015 + a as f64 * 0.00075, -0.01 + b as f64 * 0.0005, 0.0);
                let idx = g.linear(g.locate(&p).unwrap());
                assert!(v.contains(&idx));
            }
        }
        let cyl = Shape::Cylinder {
            radius: 0.015,
            height: 0.02,
        };
        let v = shape_voxels(&g, &cyl, &Pose::from_xyz_yaw([0.05, 0.05, 0.01], 0.0));
        // A 3 cm disc centred on a lattice point meets a 4 × 4 block of columns.
        assert_eq!(v.len(), 16 * 2);
    }
}
