//! A conservative sphere model of the robot: spheres that cover every
//! collision shape of every link (never smaller than the shape).

use crate::geometry::LinkShape;
use crate::model::RobotModel;
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::query::intersection_test;
use parry3d_f64::shape::Ball;

/// A sphere fixed to a link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkSphere {
    /// Link index.
    pub link: usize,
    /// Centre in the link frame.
    pub center: Point3<f64>,
    /// Radius (padding included).
    pub radius: f64,
}

/// Sphere-model settings.
#[derive(Clone, Debug, Default)]
pub struct SphereConfig {
    /// Padding added to every sphere (m).
    pub padding: f64,
    /// Extra per-link padding (link name, m), added to `padding`.
    pub link_padding: Vec<(String, f64)>,
}

/// The spheres of every link, grouped by link.
#[derive(Clone, Debug)]
pub struct SphereModel {
    /// All spheres, grouped by link (see [`SphereModel::link_range`]).
    pub spheres: Vec<LinkSphere>,
    ranges: Vec<(usize, usize)>,
    /// Per-link bounding sphere (centre in link frame, radius) of its spheres.
    bounds: Vec<(Point3<f64>, f64)>,
}

/// Spheres `(centre, radius)` in the shape's parent frame that cover
/// `shape` placed at `origin`.
pub fn cover_shape(shape: &LinkShape, origin: &Isometry3<f64>) -> Vec<(Point3<f64>, f64)> {
    let local = cover_local(shape);
    local.into_iter().map(|(c, r)| (origin * c, r)).collect()
}

/// Covering spheres along the z axis of a cylinder of `radius` between
/// `z0` and `z1` (flat ends): `n` equal slices, each covered by the sphere
/// through its rim circles.
fn cover_cylinder(radius: f64, z0: f64, z1: f64) -> Vec<(Point3<f64>, f64)> {
    let len = (z1 - z0).max(0.0);
    let n = ((len / radius).ceil() as usize).max(1);
    let a = len / (2 * n) as f64; // half slice length (≤ radius/2)
    let r = (radius * radius + a * a).sqrt() * (1.0 + 1e-9);
    (0..n)
        .map(|i| (Point3::new(0.0, 0.0, z0 + a * (2 * i + 1) as f64), r))
        .collect()
}

fn cover_box(
    h: &Vector3<f64>,
    keep: impl Fn(&Point3<f64>, f64) -> bool,
    origin: Vector3<f64>,
) -> Vec<(Point3<f64>, f64)> {
    let full = h * 2.0;
    let min = full.min().max(1e-6);
    let max = full.max();
    // Cells no longer than the shortest side (at most 6 per axis), and
    // never longer than 0.15 m so big boxes stay tight.
    let cell = min.max(max / 6.0).min(0.15);
    let n = full.map(|v| ((v / cell - 1e-9).ceil() as usize).max(1));
    let step = Vector3::new(
        full.x / n.x as f64,
        full.y / n.y as f64,
        full.z / n.z as f64,
    );
    let r = step.norm() * 0.5 * (1.0 + 1e-9);
    let mut out = Vec::new();
    for i in 0..n.x {
        for j in 0..n.y {
            for k in 0..n.z {
                let c = Point3::from(
                    origin - h
                        + Vector3::new(
                            step.x * (i as f64 + 0.5),
                            step.y * (j as f64 + 0.5),
                            step.z * (k as f64 + 0.5),
                        ),
                );
                if keep(&c, r) {
                    out.push((c, r));
                }
            }
        }
    }
    out
}

fn cover_local(shape: &LinkShape) -> Vec<(Point3<f64>, f64)> {
    match shape {
        LinkShape::Sphere { radius } => vec![(Point3::origin(), *radius)],
        LinkShape::Cylinder {
            radius,
            half_length,
        } => cover_cylinder(*radius, -half_length, *half_length),
        LinkShape::Capsule {
            radius,
            half_length,
        } => {
            // Exact end spheres cover the caps; slices of the cylinder
            // part between them.
            let mut v = vec![
                (Point3::new(0.0, 0.0, -half_length), *radius),
                (Point3::new(0.0, 0.0, *half_length), *radius),
            ];
            if *half_length > 0.0 {
                v.extend(cover_cylinder(*radius, -half_length, *half_length));
            }
            v
        }
        LinkShape::Box { half_extents } => cover_box(half_extents, |_, _| true, Vector3::zeros()),
        LinkShape::Convex { hull } => {
            // Cover the hull's bounding box; drop the cells whose sphere
            // misses the hull (such a cell holds no point of the hull).
            let aabb = hull.local_aabb();
            let h = aabb.half_extents();
            let c = aabb.center().coords;
            cover_box(
                &h,
                |p, r| {
                    intersection_test(
                        &Isometry3::translation(p.x, p.y, p.z),
                        &Ball::new(r),
                        &Isometry3::identity(),
                        &**hull,
                    )
                    .unwrap_or(true)
                },
                c,
            )
        }
    }
}

impl SphereModel {
    /// Builds the sphere model of every link's collision shapes.
    pub fn build(model: &RobotModel, cfg: &SphereConfig) -> Self {
        let mut spheres = Vec::new();
        let mut ranges = Vec::new();
        let mut bounds = Vec::new();
        for (li, link) in model.tree.links.iter().enumerate() {
            let pad = cfg.padding
                + cfg
                    .link_padding
                    .iter()
                    .filter(|(n, _)| *n == link.name)
                    .map(|p| p.1)
                    .sum::<f64>();
            let start = spheres.len();
            for g in &link.collisions {
                for (c, r) in cover_shape(&g.shape, &g.origin) {
                    spheres.push(LinkSphere {
                        link: li,
                        center: c,
                        radius: r + pad,
                    });
                }
            }
            ranges.push((start, spheres.len()));
            bounds.push(bounding(&spheres[start..]));
        }
        SphereModel {
            spheres,
            ranges,
            bounds,
        }
    }

    /// The spheres of link `i`.
    pub fn link_spheres(&self, i: usize) -> &[LinkSphere] {
        let (a, b) = self.ranges[i];
        &self.spheres[a..b]
    }

    /// Index range of link `i`'s spheres in [`SphereModel::spheres`].
    pub fn link_range(&self, i: usize) -> std::ops::Range<usize> {
        self.ranges[i].0..self.ranges[i].1
    }

    /// Bounding sphere (centre in the link frame, radius) of link `i`'s
    /// spheres; radius 0 for links without geometry.
    pub fn link_bound(&self, i: usize) -> (Point3<f64>, f64) {
        self.bounds[i]
    }

    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.spheres.len()
    }

    /// True when the model has no spheres.
    pub fn is_empty(&self) -> bool {
        self.spheres.is_empty()
    }
}

/// A sphere enclosing all given spheres (centroid-based, not minimal).
pub(crate) fn bounding(sph: &[LinkSphere]) -> (Point3<f64>, f64) {
    if sph.is_empty() {
        return (Point3::origin(), 0.0);
    }
    let c = sph
        .iter()
        .fold(Vector3::zeros(), |a, s| a + s.center.coords)
        / sph.len() as f64;
    let r = sph
        .iter()
        .map(|s| (s.center.coords - c).norm() + s.radius)
        .fold(0.0, f64::max);
    (Point3::from(c), r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;
    use parry3d_f64::shape::ConvexPolyhedron;
    use std::sync::Arc;

    fn covered(spheres: &[(Point3<f64>, f64)], p: &Point3<f64>) -> bool {
        spheres.iter().any(|(c, r)| (p - c).norm() <= *r)
    }

    fn check_cover(shape: &LinkShape) {
        let origin = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.3, -0.5, 1.1));
        let sph = cover_shape(shape, &origin);
        let aabb = shape.local_aabb();
        let mut rng = SplitMix64::new(7);
        let mut inside = 0;
        for k in 0..20000 {
            // Random points in the bounding box, plus points on its faces.
            let mut p = Point3::new(
                rng.uniform(aabb.mins.x, aabb.maxs.x),
                rng.uniform(aabb.mins.y, aabb.maxs.y),
                rng.uniform(aabb.mins.z, aabb.maxs.z),
            );
            if k % 3 == 0 {
                let a = (k / 3) % 3;
                p[a] = if k % 2 == 0 {
                    aabb.mins[a]
                } else {
                    aabb.maxs[a]
                };
            }
            if shape.contains_local(&p) {
                inside += 1;
                let w = origin * p;
                assert!(
                    covered(&sph, &w),
                    "{} point {p:?} not covered",
                    shape.kind()
                );
            }
        }
        assert!(
            inside > 1000,
            "{}: too few samples inside ({inside})",
            shape.kind()
        );
    }

    #[test]
    fn spheres_cover_every_primitive() {
        check_cover(&LinkShape::Sphere { radius: 0.05 });
        check_cover(&LinkShape::Cylinder {
            radius: 0.09,
            half_length: 0.1415,
        });
        check_cover(&LinkShape::Cylinder {
            radius: 0.045,
            half_length: 0.005,
        });
        check_cover(&LinkShape::Cylinder {
            radius: 0.01,
            half_length: 0.3,
        });
        check_cover(&LinkShape::Capsule {
            radius: 0.075,
            half_length: 0.135,
        });
        check_cover(&LinkShape::Capsule {
            radius: 0.05,
            half_length: 0.0,
        });
        check_cover(&LinkShape::Box {
            half_extents: Vector3::new(0.03, 0.075, 0.015),
        });
        check_cover(&LinkShape::Box {
            half_extents: Vector3::new(0.5, 0.02, 0.3),
        });
        // A tetrahedron-like hull and an octahedron.
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.0, 0.08, 0.0),
            Point3::new(0.0, 0.0, 0.12),
        ];
        check_cover(&LinkShape::Convex {
            hull: Arc::new(ConvexPolyhedron::from_convex_hull(&pts).unwrap()),
        });
        let oct = [
            Point3::new(0.05, 0.0, 0.0),
            Point3::new(-0.05, 0.0, 0.0),
            Point3::new(0.0, 0.04, 0.0),
            Point3::new(0.0, -0.04, 0.0),
            Point3::new(0.0, 0.0, 0.1),
            Point3::new(0.0, 0.0, -0.1),
        ];
        check_cover(&LinkShape::Convex {
            hull: Arc::new(ConvexPolyhedron::from_convex_hull(&oct).unwrap()),
        });
    }

    #[test]
    fn default_robot_sphere_model_covers_links_with_padding() {
        let m = RobotModel::default_sda10f();
        let plain = SphereModel::build(&m, &SphereConfig::default());
        let cfg = SphereConfig {
            padding: 0.01,
            link_padding: vec![("gripper_base".into(), 0.02)],
        };
        let padded = SphereModel::build(&m, &cfg);
        assert_eq!(plain.len(), padded.len());
        let gb = m.link_index("gripper_base").unwrap();
        for (a, b) in plain.spheres.iter().zip(&padded.spheres) {
            let want = if a.link == gb { 0.03 } else { 0.01 };
            assert!((b.radius - a.radius - want).abs() < 1e-12);
        }
        // Every link with geometry has spheres; a few dozen in total.
        for (i, l) in m.tree().links.iter().enumerate() {
            assert_eq!(
                l.collisions.is_empty(),
                plain.link_spheres(i).is_empty(),
                "{}",
                l.name
            );
        }
        assert!(plain.len() < 250, "{} spheres", plain.len());
    }
}
