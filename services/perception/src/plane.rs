//! RANSAC plane fit (deterministic seed) for the support surface.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A plane `n·p + d = 0` with unit normal `n` pointing up (`n.z ≥ 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Offset.
    pub d: f64,
}

impl Plane {
    /// Signed distance of `p` (positive above).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) + self.d
    }
}

/// Fits the dominant near-horizontal plane (normal within 25° of vertical)
/// to `points` with `iterations` RANSAC trials at inlier distance
/// `threshold`; `None` with fewer than 3 points or no such plane.
pub fn ransac_plane(
    points: &[Point3<f64>],
    iterations: usize,
    threshold: f64,
    seed: u64,
) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Score on a subsample for speed; the winner is counted on all points.
    let step = (points.len() / 4000).max(1);
    let sub: Vec<&Point3<f64>> = points.iter().step_by(step).collect();
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..iterations {
        let a = points[rng.random_range(0..points.len())];
        let b = points[rng.random_range(0..points.len())];
        let c = points[rng.random_range(0..points.len())];
        let n = (b - a).cross(&(c - a));
        let norm = n.norm();
        if norm < 1e-9 {
            continue;
        }
        let mut n = n / norm;
        if n.z < 0.0 {
            n = -n;
        }
        if n.z < 25f64.to_radians().cos() {
            continue;
        }
        let plane = Plane {
            normal: n,
            d: -n.dot(&a.coords),
        };
        let score = sub
            .iter()
            .filter(|p| plane.distance(p).abs() < threshold)
            .count();
        if best.is_none_or(|(s, _)| score > s) {
            best = Some((score, plane));
        }
    }
    let (_, plane) = best?;
    // Least-squares refinement of z = ax + by + c on the inliers.
    let inl: Vec<&Point3<f64>> = points
        .iter()
        .filter(|p| plane.distance(p).abs() < threshold)
        .collect();
    if inl.len() < 3 {
        return Some(plane);
    }
    let mut ata = nalgebra::Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in &inl {
        let r = Vector3::new(p.x, p.y, 1.0);
        ata += r * r.transpose();
        atb += r * p.z;
    }
    match ata.try_inverse() {
        Some(inv) => {
            let s = inv * atb;
            let n = Vector3::new(-s.x, -s.y, 1.0);
            let k = n.norm();
            Some(Plane {
                normal: n / k,
                d: -s.z / k,
            })
        }
        None => Some(plane),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_table_among_clutter() {
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                pts.push(Point3::new(i as f64 * 0.01, j as f64 * 0.01, 0.9));
            }
        }
        for i in 0..500 {
            pts.push(Point3::new(0.3, i as f64 * 0.001, 0.9 + i as f64 * 0.0002));
        }
        let p = ransac_plane(&pts, 100, 0.003, 1).unwrap();
        assert!(
            (p.normal.z - 1.0).abs() < 1e-6 && (p.d + 0.9).abs() < 1e-4,
            "{p:?}"
        );
    }
}
