//! Support relations between resting objects: who rests on whom.
//!
//! Objects rest upright (yaw only). Object `a` rests on `b` when `a`'s
//! bottom face is at `b`'s top face height (within a tolerance) and their
//! footprints overlap; `a` rests on the table when its bottom is at the
//! table height.

use nalgebra::Isometry3;
use rummage_geom::footprint::footprint_contains;
use rummage_geom::Shape;

/// Height tolerance for "resting on" (m).
pub const CONTACT_TOL: f64 = 2e-3;

/// A resting object, for support queries.
#[derive(Clone, Copy, Debug)]
pub struct Resting {
    /// Its shape.
    pub shape: Shape,
    /// Its pose.
    pub pose: Isometry3<f64>,
}

impl Resting {
    /// Height of the bottom face.
    pub fn bottom(&self) -> f64 {
        self.pose.translation.z - self.shape.height() * 0.5
    }

    /// Height of the top face.
    pub fn top(&self) -> f64 {
        self.pose.translation.z + self.shape.height() * 0.5
    }
}

/// Whether the footprints of `a` and `b` overlap (sampled on a 2 mm grid over `a`).
fn footprints_overlap(a: &Resting, b: &Resting) -> bool {
    let ra = a.shape.footprint_radius();
    let (cx, cy) = (a.pose.translation.x, a.pose.translation.y);
    let dx = cx - b.pose.translation.x;
    let dy = cy - b.pose.translation.y;
    if (dx * dx + dy * dy).sqrt() > ra + b.shape.footprint_radius() {
        return false;
    }
    let step = 0.002;
    let n = (ra / step).ceil() as i64;
    for j in -n..=n {
        for i in -n..=n {
            let (x, y) = (cx + i as f64 * step, cy + j as f64 * step);
            if footprint_contains(&a.shape, &a.pose, x, y)
                && footprint_contains(&b.shape, &b.pose, x, y)
            {
                return true;
            }
        }
    }
    false
}

/// True when `upper` rests on `lower`.
pub fn rests_on(upper: &Resting, lower: &Resting) -> bool {
    (upper.bottom() - lower.top()).abs() <= CONTACT_TOL && footprints_overlap(upper, lower)
}

/// True when `upper`'s centre of mass projects inside `lower`'s top face
/// shrunk by `margin` (a stable single support).
pub fn stably_supported_by(upper: &Resting, lower: &Resting, margin: f64) -> bool {
    if (upper.bottom() - lower.top()).abs() > CONTACT_TOL {
        return false;
    }
    let (x, y) = (upper.pose.translation.x, upper.pose.translation.y);
    let local =
        lower
            .pose
            .inverse_transform_point(&nalgebra::Point3::new(x, y, lower.pose.translation.z));
    match lower.shape {
        Shape::Box { size } => {
            local.x.abs() <= size[0] * 0.5 - margin && local.y.abs() <= size[1] * 0.5 - margin
        }
        Shape::Cylinder { radius, .. } => {
            (local.x * local.x + local.y * local.y).sqrt() <= radius - margin
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_geom::Pose;

    fn cube(x: f64, y: f64, bottom: f64, h: f64) -> Resting {
        Resting {
            shape: Shape::Box {
                size: [0.04, 0.04, h],
            },
            pose: Pose::from_xyz_yaw([x, y, bottom + h / 2.0], 0.3).to_isometry(),
        }
    }

    #[test]
    fn stacked_cubes() {
        let a = cube(1.0, 0.0, 0.9, 0.08);
        let b = cube(1.005, 0.0, 0.98, 0.06);
        assert!(rests_on(&b, &a));
        assert!(!rests_on(&a, &b));
        assert!(stably_supported_by(&b, &a, 0.005));
        let far = cube(1.2, 0.0, 0.98, 0.06);
        assert!(!rests_on(&far, &a));
    }
}
