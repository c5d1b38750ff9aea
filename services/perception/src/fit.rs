//! Geometric fits: convex hulls, minimum-area rectangles (rotating
//! calipers), circle fits and a point-to-surface pose refinement.

use nalgebra::{Point3, Vector2, Vector3};
use rummage_geom::{Pose, Shape};

/// Convex hull (counter-clockwise, monotone chain) of 2-D points.
pub fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    hull
}

/// A rectangle of orientation `angle` (its first axis, radians): the
/// extents of the points along the axes `(cos, sin)` and `(−sin, cos)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Orientation of the first axis (rad).
    pub angle: f64,
    /// Minimum and maximum along the first axis.
    pub a: [f64; 2],
    /// Minimum and maximum along the second axis.
    pub b: [f64; 2],
}

impl Rect {
    /// Area.
    pub fn area(&self) -> f64 {
        (self.a[1] - self.a[0]) * (self.b[1] - self.b[0])
    }

    /// The four corners in world coordinates.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let (s, c) = self.angle.sin_cos();
        let w = |a: f64, b: f64| Vector2::new(c * a - s * b, s * a + c * b);
        [
            w(self.a[0], self.b[0]),
            w(self.a[1], self.b[0]),
            w(self.a[1], self.b[1]),
            w(self.a[0], self.b[1]),
        ]
    }

    /// Whether the two rectangles, each grown by `margin` on every side,
    /// intersect (separating-axis test over both rectangles' axes).
    pub fn overlaps(&self, other: &Rect, margin: f64) -> bool {
        let separated = |r: &Rect, q: &Rect| {
            let cq = extents(&q.corners(), r.angle);
            cq.a[1] < r.a[0] - 2.0 * margin
                || cq.a[0] > r.a[1] + 2.0 * margin
                || cq.b[1] < r.b[0] - 2.0 * margin
                || cq.b[0] > r.b[1] + 2.0 * margin
        };
        !separated(self, other) && !separated(other, self)
    }
}

/// Extents of the points along the axes of `angle`.
pub fn extents(points: &[Vector2<f64>], angle: f64) -> Rect {
    let (s, c) = angle.sin_cos();
    let mut r = Rect {
        angle,
        a: [f64::INFINITY, f64::NEG_INFINITY],
        b: [f64::INFINITY, f64::NEG_INFINITY],
    };
    for p in points {
        let (x, y) = (c * p.x + s * p.y, -s * p.x + c * p.y);
        r.a = [r.a[0].min(x), r.a[1].max(x)];
        r.b = [r.b[0].min(y), r.b[1].max(y)];
    }
    r
}

/// The minimum-area enclosing rectangle (rotating calipers over the hull
/// edges); `None` with fewer than 3 hull points.
pub fn min_area_rect(points: &[Vector2<f64>]) -> Option<Rect> {
    let hull = convex_hull(points);
    if hull.len() < 3 {
        return None;
    }
    let mut best: Option<Rect> = None;
    for i in 0..hull.len() {
        let e = hull[(i + 1) % hull.len()] - hull[i];
        if e.norm() < 1e-9 {
            continue;
        }
        let r = extents(&hull, e.y.atan2(e.x));
        if best.is_none_or(|b| r.area() < b.area()) {
            best = Some(r);
        }
    }
    best
}

/// Algebraic (Kåsa) circle fit: centre and radius.
pub fn kasa_circle(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    if points.len() < 3 {
        return None;
    }
    // Solve x² + y² + D x + E y + F = 0 in least squares, about the
    // centroid for conditioning.
    let m = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let mut ata = nalgebra::Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in points {
        let q = p - m;
        let r = Vector3::new(q.x, q.y, 1.0);
        ata += r * r.transpose();
        atb += r * -(q.x * q.x + q.y * q.y);
    }
    let s = ata.try_inverse()? * atb;
    let c = Vector2::new(-s.x / 2.0, -s.y / 2.0);
    let r2 = c.norm_squared() - s.z;
    (r2 > 0.0).then(|| (c + m, r2.sqrt()))
}

/// Refines a circle centre for a known radius (Gauss-Newton on
/// `|p − c| − r`).
pub fn circle_known_radius(points: &[Vector2<f64>], init: Vector2<f64>, r: f64) -> Vector2<f64> {
    let mut c = init;
    for _ in 0..20 {
        let mut jtj = nalgebra::Matrix2::zeros();
        let mut jtr = Vector2::zeros();
        for p in points {
            let d = p - c;
            let n = d.norm();
            if n < 1e-9 {
                continue;
            }
            let j = -d / n;
            jtj += j * j.transpose();
            jtr += j * (n - r);
        }
        let Some(inv) = jtj.try_inverse() else { break };
        let step = inv * jtr;
        c -= step;
        if step.norm() < 1e-7 {
            break;
        }
    }
    c
}

/// Distance from a local point to the surface of `shape` (0 on it).
pub fn surface_distance(shape: &Shape, q: &Point3<f64>) -> f64 {
    let outside = outside_distance(shape, q);
    if outside > 0.0 {
        return outside;
    }
    // Inside: the depth below the nearest face.
    let h = shape.half_extents();
    match *shape {
        Shape::Box { .. } => -(q.x.abs() - h.x).max(q.y.abs() - h.y).max(q.z.abs() - h.z),
        Shape::Cylinder { radius, .. } => {
            -((q.x * q.x + q.y * q.y).sqrt() - radius).max(q.z.abs() - h.z)
        }
    }
}

/// Distance (m) of a local point outside `shape` (0 inside or on it).
pub fn outside_distance(shape: &Shape, q: &Point3<f64>) -> f64 {
    let h = shape.half_extents();
    match *shape {
        Shape::Box { .. } => Vector3::new(
            (q.x.abs() - h.x).max(0.0),
            (q.y.abs() - h.y).max(0.0),
            (q.z.abs() - h.z).max(0.0),
        )
        .norm(),
        Shape::Cylinder { radius, .. } => {
            let dr = ((q.x * q.x + q.y * q.y).sqrt() - radius).max(0.0);
            Vector2::new(dr, (q.z.abs() - h.z).max(0.0)).norm()
        }
    }
}

/// Fraction of `points` (world) lying farther than `tolerance` outside
/// `shape` at `pose`: the points the pose does not explain.
pub fn outside_fraction(shape: &Shape, pose: &Pose, points: &[Point3<f64>], tolerance: f64) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let iso = pose.to_isometry();
    let out = points
        .iter()
        .filter(|p| outside_distance(shape, &iso.inverse_transform_point(p)) > tolerance)
        .count();
    out as f64 / points.len() as f64
}

/// Refines `(x, y, yaw)` of an upright shape at height `z` by minimising
/// the squared distances of `points` to its surface (Gauss-Newton with
/// numeric derivatives; residuals beyond 1.5 cm are ignored as outliers).
pub fn refine_pose(shape: &Shape, points: &[Point3<f64>], init: [f64; 3], z: f64) -> [f64; 3] {
    let cyl = matches!(shape, Shape::Cylinder { .. });
    let np = if cyl { 2 } else { 3 };
    let residuals = |x: &[f64; 3]| -> Vec<f64> {
        let (s, c) = x[2].sin_cos();
        points
            .iter()
            .map(|p| {
                let (dx, dy) = (p.x - x[0], p.y - x[1]);
                let q = Point3::new(c * dx + s * dy, -s * dx + c * dy, p.z - z);
                surface_distance(shape, &q)
            })
            .collect()
    };
    let mut x = init;
    for _ in 0..15 {
        let r0 = residuals(&x);
        let keep: Vec<bool> = r0.iter().map(|r| r.abs() < 0.015).collect();
        let eps = [1e-5, 1e-5, 1e-4];
        let mut jac = vec![[0.0; 3]; r0.len()];
        for k in 0..np {
            let mut xp = x;
            xp[k] += eps[k];
            let rp = residuals(&xp);
            for (i, row) in jac.iter_mut().enumerate() {
                row[k] = (rp[i] - r0[i]) / eps[k];
            }
        }
        let mut jtj = nalgebra::Matrix3::<f64>::zeros();
        let mut jtr = Vector3::<f64>::zeros();
        for i in 0..r0.len() {
            if !keep[i] {
                continue;
            }
            let j = Vector3::from(jac[i]);
            jtj += j * j.transpose();
            jtr += j * r0[i];
        }
        if cyl {
            jtj[(2, 2)] = 1.0;
        }
        for k in 0..3 {
            jtj[(k, k)] *= 1.0 + 1e-3;
            jtj[(k, k)] += 1e-9;
        }
        let Some(inv) = jtj.try_inverse() else { break };
        let step = inv * jtr;
        // Keep steps small: the cost is only piecewise smooth.
        let s = step.xy().norm();
        let scale = if s > 0.005 { 0.005 / s } else { 1.0 };
        let before: f64 = r0
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r * r)
            .sum();
        let cand = [
            x[0] - step.x * scale,
            x[1] - step.y * scale,
            x[2] - step.z.clamp(-0.2, 0.2),
        ];
        let after: f64 = residuals(&cand)
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r * r)
            .sum();
        if after >= before {
            break;
        }
        x = cand;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_area_rect_finds_rotation() {
        let ang: f64 = 0.4;
        let (s, c) = ang.sin_cos();
        let mut pts = Vec::new();
        for i in 0..=30 {
            for j in 0..=10 {
                let (x, y) = (i as f64 * 0.001, j as f64 * 0.001);
                pts.push(Vector2::new(c * x - s * y, s * x + c * y));
            }
        }
        let r = min_area_rect(&pts).unwrap();
        let d = (r.angle - ang).rem_euclid(std::f64::consts::FRAC_PI_2);
        assert!(
            d < 1e-6 || (std::f64::consts::FRAC_PI_2 - d) < 1e-6,
            "{r:?}"
        );
        assert!((r.area() - 0.0003).abs() < 1e-9);
    }

    #[test]
    fn rectangles_overlap_only_within_the_margin() {
        let r = |angle: f64, a: [f64; 2], b: [f64; 2]| Rect { angle, a, b };
        let unit = r(0.0, [0.0, 0.1], [0.0, 0.1]);
        // 8 mm apart along x: separate without a margin, touching with 5 mm.
        let right = r(0.0, [0.108, 0.2], [0.0, 0.1]);
        assert!(!unit.overlaps(&right, 0.0));
        assert!(unit.overlaps(&right, 0.005));
        // A diamond whose corner points at the square's corner: the
        // bounding boxes overlap, the shapes do not (the diamond's axes
        // separate them).
        let q = std::f64::consts::FRAC_PI_4;
        let d = 0.05 * std::f64::consts::SQRT_2;
        let a0 = 0.32 / std::f64::consts::SQRT_2;
        let diamond = r(q, [a0 - d, a0 + d], [-d, d]);
        let c = diamond.corners();
        assert!(c.iter().all(|p| p.x > 0.05 && p.y > 0.05), "{c:?}");
        assert!(!unit.overlaps(&diamond, 0.0));
        assert!(unit.overlaps(&diamond, 0.008));
        assert!(unit.overlaps(&r(0.3, [0.05, 0.15], [0.0, 0.1]), 0.0));
    }

    #[test]
    fn circle_fits() {
        let pts: Vec<Vector2<f64>> = (0..20)
            .map(|i| {
                let t = i as f64 * 0.1;
                Vector2::new(1.0 + 0.02 * t.cos(), -0.5 + 0.02 * t.sin())
            })
            .collect();
        let (c, r) = kasa_circle(&pts).unwrap();
        assert!((c - Vector2::new(1.0, -0.5)).norm() < 1e-6 && (r - 0.02).abs() < 1e-6);
        let c2 = circle_known_radius(&pts, c + Vector2::new(0.003, 0.0), 0.02);
        assert!((c2 - Vector2::new(1.0, -0.5)).norm() < 1e-7);
    }

    #[test]
    fn a_pose_that_sinks_a_box_below_its_seen_top_leaves_points_unexplained() {
        let shape = Shape::Box {
            size: [0.036, 0.036, 0.0916],
        };
        let truth = Pose::from_xyz_yaw([0.92, -0.04, 1.08], 0.3);
        let iso = truth.to_isometry();
        // Points on the top face and on one side face.
        let mut pts = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                let (u, v) = (-0.018 + 0.004 * i as f64, -0.018 + 0.004 * j as f64);
                pts.push(iso * Point3::new(u, v, 0.0458));
                pts.push(iso * Point3::new(-0.018, u, -0.0458 + 0.0091 * j as f64));
            }
        }
        assert_eq!(outside_fraction(&shape, &truth, &pts, 0.005), 0.0);
        let sunk = Pose::from_xyz_yaw([0.92, -0.04, 1.066], 0.3);
        let f = outside_fraction(&shape, &sunk, &pts, 0.005);
        assert!(f > 0.4, "{f}");
        let shifted = Pose::from_xyz_yaw([0.92, -0.043, 1.08], 0.3);
        assert_eq!(outside_fraction(&shape, &shifted, &pts, 0.005), 0.0);
    }
}
