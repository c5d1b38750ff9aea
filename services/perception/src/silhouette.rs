//! Rendering one model alone: its silhouette and depth in the image.
//!
//! Used for the visible fraction (seen pixels ÷ the pixels the model would
//! cover unoccluded at its estimated pose) and to test whether an object's
//! old place is now visibly empty.

use nalgebra::{Point3, Vector3};
use rummage_geom::{CameraIntrinsics, Pose, Shape};

/// Entry distance of the ray `o + t·d` into `shape` (local frame), if hit.
pub fn ray_shape(shape: &Shape, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    let h = shape.half_extents();
    // Slab test on the local box (for cylinders: their bounding box, z slab only).
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    let axes = if matches!(shape, Shape::Box { .. }) {
        3
    } else {
        2
    };
    for a in (0..3).filter(|&a| axes == 3 || a == 2) {
        if d[a].abs() < 1e-15 {
            if o[a].abs() > h[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[a];
        let (mut ta, mut tb) = ((-h[a] - o[a]) * inv, (h[a] - o[a]) * inv);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    if let Shape::Cylinder { radius, .. } = *shape {
        let a = d.x * d.x + d.y * d.y;
        let b = 2.0 * (o.x * d.x + o.y * d.y);
        let c = o.x * o.x + o.y * o.y - radius * radius;
        if a < 1e-15 {
            if c > 0.0 {
                return None;
            }
        } else {
            let disc = b * b - 4.0 * a * c;
            if disc < 0.0 {
                return None;
            }
            let s = disc.sqrt();
            t0 = t0.max((-b - s) / (2.0 * a));
            t1 = t1.min((-b + s) / (2.0 * a));
        }
    }
    (t0 <= t1).then_some(t0)
}

/// Pixels covered by `shape` at `pose`, with the model's depth along the
/// optical axis at each, as seen by a camera at `camera_pose`.
pub fn render_model(
    shape: &Shape,
    pose: &Pose,
    intrinsics: &CameraIntrinsics,
    camera_pose: &Pose,
) -> Vec<(usize, f32)> {
    let cam = camera_pose.to_isometry();
    let obj = pose.to_isometry();
    let cam_in_obj = obj.inverse() * cam;
    let aabb = shape.world_aabb(&obj);
    let w2c = cam.inverse();
    let (mut u0, mut v0, mut u1, mut v1) = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for n in 0..8 {
        let p = Point3::new(
            if n & 1 == 0 { aabb.mins.x } else { aabb.maxs.x },
            if n & 2 == 0 { aabb.mins.y } else { aabb.maxs.y },
            if n & 4 == 0 { aabb.mins.z } else { aabb.maxs.z },
        );
        match intrinsics.project(&(w2c * p)) {
            Some((u, v)) => {
                u0 = u0.min(u);
                v0 = v0.min(v);
                u1 = u1.max(u);
                v1 = v1.max(v);
            }
            None => return Vec::new(),
        }
    }
    let (w, h) = (intrinsics.width as f64, intrinsics.height as f64);
    let ua = u0.floor().clamp(0.0, w) as u32;
    let ub = u1.ceil().clamp(0.0, w) as u32;
    let va = v0.floor().clamp(0.0, h) as u32;
    let vb = v1.ceil().clamp(0.0, h) as u32;
    let o = Point3::from(cam_in_obj.translation.vector);
    let mut out = Vec::new();
    for v in va..vb {
        for u in ua..ub {
            let d = cam_in_obj.rotation * intrinsics.ray_dir(u, v);
            if let Some(t) = ray_shape(shape, &o, &d) {
                out.push((
                    u as usize + intrinsics.width as usize * v as usize,
                    t as f32,
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_hit_box_and_cylinder() {
        let b = Shape::Box {
            size: [0.2, 0.2, 0.2],
        };
        let o = Point3::new(-1.0, 0.0, 0.0);
        assert!((ray_shape(&b, &o, &Vector3::x()).unwrap() - 0.9).abs() < 1e-12);
        assert!(ray_shape(&b, &o, &Vector3::y()).is_none());
        let c = Shape::Cylinder {
            radius: 0.1,
            height: 0.2,
        };
        assert!((ray_shape(&c, &o, &Vector3::x()).unwrap() - 0.9).abs() < 1e-12);
        let top = Point3::new(0.0, 0.0, 1.0);
        assert!((ray_shape(&c, &top, &-Vector3::z()).unwrap() - 0.9).abs() < 1e-12);
        assert!(ray_shape(&c, &Point3::new(-1.0, 0.11, 0.0), &Vector3::x()).is_none());
    }
}
