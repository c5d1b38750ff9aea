//! Primitive object shapes (boxes and upright cylinders).

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::shape::{Cuboid, Cylinder, Shape as ParryShape, SharedShape};
use serde::{Deserialize, Serialize};

/// A primitive shape in its local frame: centred on the origin, z up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "arbitrary", derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// A box with full side lengths `[x, y, z]` in metres.
    Box {
        /// Full side lengths `[x, y, z]` (m).
        size: [f64; 3],
    },
    /// A cylinder whose axis is the local z axis.
    Cylinder {
        /// Radius (m).
        radius: f64,
        /// Full height along z (m).
        height: f64,
    },
}

/// Why a shape is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A dimension is zero, negative or not finite.
    #[error("dimension `{field}` must be a finite positive length in metres, got {value}")]
    BadDimension {
        /// Which dimension.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
}

impl Shape {
    /// Checks that every dimension is finite and positive.
    pub fn validate(&self) -> Result<(), ShapeError> {
        let check = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ShapeError::BadDimension { field, value })
            }
        };
        match *self {
            Shape::Box { size } => {
                check("size[0]", size[0])?;
                check("size[1]", size[1])?;
                check("size[2]", size[2])
            }
            Shape::Cylinder { radius, height } => {
                check("radius", radius)?;
                check("height", height)
            }
        }
    }

    /// Full height along the local z axis.
    pub fn height(&self) -> f64 {
        match *self {
            Shape::Box { size } => size[2],
            Shape::Cylinder { height, .. } => height,
        }
    }

    /// Half extents of the local axis-aligned bounding box.
    pub fn half_extents(&self) -> Vector3<f64> {
        match *self {
            Shape::Box { size } => Vector3::new(size[0], size[1], size[2]) * 0.5,
            Shape::Cylinder { radius, height } => Vector3::new(radius, radius, height * 0.5),
        }
    }

    /// The shape grown by `margin` on every side (sizes clamped at zero).
    pub fn grown(&self, margin: f64) -> Shape {
        match *self {
            Shape::Box { size } => Shape::Box {
                size: size.map(|v| (v + 2.0 * margin).max(0.0)),
            },
            Shape::Cylinder { radius, height } => Shape::Cylinder {
                radius: (radius + margin).max(0.0),
                height: (height + 2.0 * margin).max(0.0),
            },
        }
    }

    /// Volume in cubic metres.
    pub fn volume(&self) -> f64 {
        match *self {
            Shape::Box { size } => size[0] * size[1] * size[2],
            Shape::Cylinder { radius, height } => std::f64::consts::PI * radius * radius * height,
        }
    }

    /// Radius of the smallest vertical cylinder around the z axis that
    /// contains the shape's footprint at any yaw.
    pub fn footprint_radius(&self) -> f64 {
        match *self {
            Shape::Box { size } => 0.5 * (size[0] * size[0] + size[1] * size[1]).sqrt(),
            Shape::Cylinder { radius, .. } => radius,
        }
    }

    /// True when the local point `p` lies inside (or on) the shape.
    pub fn contains_local(&self, p: &Point3<f64>) -> bool {
        let h = self.half_extents();
        match *self {
            Shape::Box { .. } => p.x.abs() <= h.x && p.y.abs() <= h.y && p.z.abs() <= h.z,
            Shape::Cylinder { radius, .. } => {
                p.z.abs() <= h.z && p.x * p.x + p.y * p.y <= radius * radius
            }
        }
    }

    /// True when the world point `p` lies inside the shape placed at `pose`.
    pub fn contains_world(&self, pose: &Isometry3<f64>, p: &Point3<f64>) -> bool {
        self.contains_local(&pose.inverse_transform_point(p))
    }

    /// The parry shape and the extra local transform it needs: parry's
    /// cylinders are y-up, ours are z-up, so the returned isometry must be
    /// appended to the object's pose (`pose * local`).
    pub fn to_parry(&self) -> (SharedShape, Isometry3<f64>) {
        let shape = match *self {
            Shape::Box { .. } => SharedShape::new(Cuboid::new(self.half_extents())),
            Shape::Cylinder { radius, height } => {
                SharedShape::new(Cylinder::new(height * 0.5, radius))
            }
        };
        (shape, self.parry_local())
    }

    /// The frame of the parry shape in the shape's frame: parry's
    /// cylinders stand on y, ours on z.
    fn parry_local(&self) -> Isometry3<f64> {
        match self {
            Shape::Box { .. } => Isometry3::identity(),
            Shape::Cylinder { .. } => Isometry3::from_parts(
                Default::default(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ),
        }
    }

    /// Calls `f` with the shape as a parry shape and its local frame (as
    /// [`Shape::to_parry`] gives them), built on the stack: for checks
    /// that would otherwise allocate a shared shape each time.
    pub fn with_parry<R>(&self, f: impl FnOnce(&dyn ParryShape, &Isometry3<f64>) -> R) -> R {
        let local = self.parry_local();
        match *self {
            Shape::Box { .. } => f(&Cuboid::new(self.half_extents()), &local),
            Shape::Cylinder { radius, height } => f(&Cylinder::new(height * 0.5, radius), &local),
        }
    }

    /// World-space axis-aligned bounding box of the shape at `pose`.
    pub fn world_aabb(&self, pose: &Isometry3<f64>) -> Aabb {
        self.with_parry(|s, local| s.compute_aabb(&(pose * local)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stack_parry_shape_is_the_shared_one() {
        let pose = Isometry3::from_parts(
            nalgebra::Translation3::new(0.3, -0.1, 0.9),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        for shape in [
            Shape::Box {
                size: [0.03, 0.05, 0.12],
            },
            Shape::Cylinder {
                radius: 0.02,
                height: 0.1,
            },
        ] {
            let (shared, local) = shape.to_parry();
            let want = shared.compute_aabb(&(pose * local));
            let got = shape.with_parry(|s, l| {
                assert_eq!(*l, local);
                s.compute_aabb(&(pose * l))
            });
            assert_eq!(got, want);
            assert_eq!(shape.world_aabb(&pose), want);
        }
    }

    #[test]
    fn cylinder_parry_axis_is_z() {
        let s = Shape::Cylinder {
            radius: 0.02,
            height: 0.1,
        };
        let (p, local) = s.to_parry();
        let iso = Isometry3::identity() * local;
        // A point near the top along z is inside; the same distance along y is not.
        assert!(p.contains_point(&iso, &Point3::new(0.0, 0.0, 0.049)));
        assert!(!p.contains_point(&iso, &Point3::new(0.0, 0.049, 0.0)));
        assert!(s.contains_local(&Point3::new(0.0, 0.0, 0.049)));
        assert!(!s.contains_local(&Point3::new(0.0, 0.049, 0.0)));
        let aabb = s.world_aabb(&Isometry3::identity());
        assert!(
            (aabb.maxs.z - 0.05).abs() < 1e-6 && (aabb.maxs.y - 0.02).abs() < 1e-6,
            "{aabb:?}"
        );
    }

    #[test]
    fn validate_rejects_bad_sizes() {
        assert!(Shape::Box {
            size: [0.1, 0.0, 0.1]
        }
        .validate()
        .is_err());
        assert!(Shape::Cylinder {
            radius: f64::NAN,
            height: 0.1
        }
        .validate()
        .is_err());
        assert!(Shape::Box {
            size: [0.1, 0.2, 0.3]
        }
        .validate()
        .is_ok());
    }

    #[test]
    fn volumes() {
        assert!(
            (Shape::Box {
                size: [0.1, 0.2, 0.3]
            }
            .volume()
                - 0.006)
                .abs()
                < 1e-12
        );
        let c = Shape::Cylinder {
            radius: 1.0,
            height: 2.0,
        }
        .volume();
        assert!((c - 2.0 * std::f64::consts::PI).abs() < 1e-12);
    }
}
