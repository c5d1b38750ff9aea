//! Collision geometry of robot links.
//!
//! All shapes are expressed in their own local frame, centred on the
//! origin. Cylinders and capsules follow the URDF convention (axis = local
//! z); parry's cylinders and capsules are y-up, which [`LinkShape::to_parry`]
//! corrects for.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Cylinder, SharedShape};
use std::sync::Arc;

/// A collision primitive in its local frame.
#[derive(Clone, Debug)]
pub enum LinkShape {
    /// A box with the given half extents.
    Box {
        /// Half side lengths (m).
        half_extents: Vector3<f64>,
    },
    /// A cylinder along the local z axis.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Half of the full length along z (m).
        half_length: f64,
    },
    /// A sphere.
    Sphere {
        /// Radius (m).
        radius: f64,
    },
    /// A capsule along the local z axis: the segment from `−half_length` to
    /// `+half_length` swept by a ball of `radius` (URDF `<capsule length>`
    /// is the segment length, so the total height is `length + 2·radius`).
    Capsule {
        /// Radius (m).
        radius: f64,
        /// Half of the segment length (m).
        half_length: f64,
    },
    /// The convex hull of a mesh (already scaled).
    Convex {
        /// The hull.
        hull: Arc<ConvexPolyhedron>,
    },
}

/// One `<collision>` element: a shape at an origin in its link's frame.
#[derive(Clone, Debug)]
pub struct CollisionGeom {
    /// Pose of the shape's local frame in the link frame.
    pub origin: Isometry3<f64>,
    /// The shape.
    pub shape: LinkShape,
}

/// Rotation that turns parry's y-up axis into our z-up axis.
fn y_up_to_z_up() -> Isometry3<f64> {
    Isometry3::from_parts(
        Default::default(),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
    )
}

impl LinkShape {
    /// The parry shape and the local correction to append to the shape's
    /// pose (`pose * local`).
    pub fn to_parry(&self) -> (SharedShape, Isometry3<f64>) {
        match self {
            LinkShape::Box { half_extents } => (
                SharedShape::new(Cuboid::new(*half_extents)),
                Isometry3::identity(),
            ),
            LinkShape::Cylinder {
                radius,
                half_length,
            } => (
                SharedShape::new(Cylinder::new(*half_length, *radius)),
                y_up_to_z_up(),
            ),
            LinkShape::Sphere { radius } => {
                (SharedShape::new(Ball::new(*radius)), Isometry3::identity())
            }
            LinkShape::Capsule {
                radius,
                half_length,
            } => (
                SharedShape::new(Capsule::new_z(*half_length, *radius)),
                Isometry3::identity(),
            ),
            LinkShape::Convex { hull } => {
                (SharedShape::new((**hull).clone()), Isometry3::identity())
            }
        }
    }

    /// True when the local point lies inside (or on) the shape.
    pub fn contains_local(&self, p: &Point3<f64>) -> bool {
        match self {
            LinkShape::Box { half_extents: h } => {
                p.x.abs() <= h.x && p.y.abs() <= h.y && p.z.abs() <= h.z
            }
            LinkShape::Cylinder {
                radius,
                half_length,
            } => p.z.abs() <= *half_length && p.x * p.x + p.y * p.y <= radius * radius,
            LinkShape::Sphere { radius } => p.coords.norm() <= *radius,
            LinkShape::Capsule {
                radius,
                half_length,
            } => {
                let z = p.z.clamp(-half_length, *half_length);
                (p.coords - Vector3::new(0.0, 0.0, z)).norm() <= *radius
            }
            LinkShape::Convex { hull } => hull.contains_local_point(p),
        }
    }

    /// The local axis-aligned bounding box.
    pub fn local_aabb(&self) -> Aabb {
        let h = match self {
            LinkShape::Box { half_extents } => *half_extents,
            LinkShape::Cylinder {
                radius,
                half_length,
            } => Vector3::new(*radius, *radius, *half_length),
            LinkShape::Sphere { radius } => Vector3::repeat(*radius),
            LinkShape::Capsule {
                radius,
                half_length,
            } => Vector3::new(*radius, *radius, half_length + radius),
            LinkShape::Convex { hull } => return hull.local_aabb(),
        };
        Aabb::new(Point3::from(-h), Point3::from(h))
    }

    /// Short name of the shape kind (`box`, `cylinder`, `sphere`, `capsule`, `mesh`).
    pub fn kind(&self) -> &'static str {
        match self {
            LinkShape::Box { .. } => "box",
            LinkShape::Cylinder { .. } => "cylinder",
            LinkShape::Sphere { .. } => "sphere",
            LinkShape::Capsule { .. } => "capsule",
            LinkShape::Convex { .. } => "mesh",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parry_cylinder_and_capsule_are_z_up() {
        let cyl = LinkShape::Cylinder {
            radius: 0.02,
            half_length: 0.1,
        };
        let cap = LinkShape::Capsule {
            radius: 0.02,
            half_length: 0.1,
        };
        for s in [cyl, cap] {
            let (p, local) = s.to_parry();
            assert!(
                p.contains_point(&local, &Point3::new(0.0, 0.0, 0.099)),
                "{}",
                s.kind()
            );
            assert!(
                !p.contains_point(&local, &Point3::new(0.0, 0.099, 0.0)),
                "{}",
                s.kind()
            );
            assert!(s.contains_local(&Point3::new(0.0, 0.0, 0.099)));
            assert!(!s.contains_local(&Point3::new(0.0, 0.099, 0.0)));
        }
        // The capsule's cap reaches beyond the segment; the cylinder's does not.
        let p = Point3::new(0.0, 0.0, 0.115);
        assert!(LinkShape::Capsule {
            radius: 0.02,
            half_length: 0.1
        }
        .contains_local(&p));
        assert!(!LinkShape::Cylinder {
            radius: 0.02,
            half_length: 0.1
        }
        .contains_local(&p));
    }
}
