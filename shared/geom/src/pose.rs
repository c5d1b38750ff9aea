//! Rigid poses in the world frame.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid transform: position in metres and orientation as a unit
/// quaternion `[x, y, z, w]`.
///
/// This is the wire and file form; convert with [`Pose::to_isometry`] for
/// maths. A pose decoded from untrusted input may carry a non-unit
/// quaternion: [`Pose::to_isometry`] renormalises it and
/// [`Pose::is_valid`] tells whether it was usable at all.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "arbitrary", derive(proptest_derive::Arbitrary))]
pub struct Pose {
    /// Position `[x, y, z]` in metres.
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Pose = Pose {
        position: [0.0; 3],
        orientation: [0.0, 0.0, 0.0, 1.0],
    };

    /// A pose at `position` rotated by `yaw` radians about the world z axis.
    pub fn from_xyz_yaw(position: [f64; 3], yaw: f64) -> Self {
        let (s, c) = (yaw * 0.5).sin_cos();
        Pose {
            position,
            orientation: [0.0, 0.0, s, c],
        }
    }

    /// A pose from position and roll, pitch, yaw (radians, fixed axes x, y, z).
    pub fn from_xyz_rpy(position: [f64; 3], rpy: [f64; 3]) -> Self {
        let q = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Pose::from_isometry(&Isometry3::from_parts(
            Translation3::from(Vector3::from(position)),
            q,
        ))
    }

    /// Converts a nalgebra isometry into a pose.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let q = iso.rotation.quaternion();
        let t = iso.translation.vector;
        Pose {
            position: [t.x, t.y, t.z],
            orientation: [q.i, q.j, q.k, q.w],
        }
    }

    /// The pose as a nalgebra isometry (the quaternion is renormalised;
    /// a zero or non-finite quaternion becomes the identity rotation).
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.orientation;
        let q = Quaternion::new(w, x, y, z);
        let rot = if q.norm().is_finite() && q.norm() > 1e-12 {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        };
        Isometry3::from_parts(Translation3::from(Vector3::from(self.position)), rot)
    }

    /// True when every component is finite and the quaternion is within
    /// 1e-3 of unit length.
    pub fn is_valid(&self) -> bool {
        let finite = self
            .position
            .iter()
            .chain(self.orientation.iter())
            .all(|v| v.is_finite());
        let n: f64 = self.orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
        finite && (n - 1.0).abs() < 1e-3
    }

    /// The position as a point.
    pub fn point(&self) -> Point3<f64> {
        Point3::from(self.position)
    }

    /// Rotation about the world z axis (radians, in (−π, π]).
    pub fn yaw(&self) -> f64 {
        self.to_isometry().rotation.euler_angles().2
    }

    /// True when the local z axis is within `tol_rad` of the world z axis.
    pub fn is_upright(&self, tol_rad: f64) -> bool {
        let z = self.to_isometry().rotation * Vector3::z();
        z.z >= tol_rad.cos()
    }

    /// Composition `self ∘ other` (apply `other` first, then `self`).
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose::from_isometry(&(self.to_isometry() * other.to_isometry()))
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        Pose::from_isometry(&self.to_isometry().inverse())
    }

    /// A pose looking from `eye` towards `target` in the optical camera
    /// convention (z forward, x right, y down), with world z as "up".
    pub fn look_at_optical(eye: [f64; 3], target: [f64; 3]) -> Pose {
        let eye_p = Vector3::from(eye);
        let fwd = (Vector3::from(target) - eye_p).normalize();
        let mut right = fwd.cross(&Vector3::z());
        if right.norm() < 1e-9 {
            right = Vector3::x();
        }
        let right = right.normalize();
        let down = fwd.cross(&right);
        let m = nalgebra::Matrix3::from_columns(&[right, down, fwd]);
        let rot = UnitQuaternion::from_matrix(&m);
        Pose::from_isometry(&Isometry3::from_parts(Translation3::from(eye_p), rot))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let p = Pose::from_xyz_yaw([1.0, 2.0, 3.0], yaw);
            assert!((p.yaw() - yaw).abs() < 1e-12);
            assert!(p.is_upright(1e-9));
            assert!(p.is_valid());
        }
    }

    #[test]
    fn compose_with_inverse_is_identity() {
        let p = Pose::from_xyz_rpy([0.3, -0.2, 1.0], [0.1, 0.2, 0.3]);
        let i = p.compose(&p.inverse()).to_isometry();
        assert!(i.translation.vector.norm() < 1e-12);
        assert!(i.rotation.angle() < 1e-12);
    }

    #[test]
    fn look_at_points_optical_z_at_target() {
        let p = Pose::look_at_optical([0.33, -0.04, 1.25], [0.87, 0.0, 0.9]);
        let iso = p.to_isometry();
        let fwd = iso.rotation * Vector3::z();
        let want = (Vector3::new(0.87, 0.0, 0.9) - Vector3::new(0.33, -0.04, 1.25)).normalize();
        assert!((fwd - want).norm() < 1e-9);
        // Image "down" (y) points downward in the world.
        assert!((iso.rotation * Vector3::y()).z < 0.0);
    }

    #[test]
    fn bad_quaternion_is_invalid_but_usable() {
        let p = Pose {
            position: [0.0; 3],
            orientation: [0.0; 4],
        };
        assert!(!p.is_valid());
        assert_eq!(p.to_isometry().rotation, UnitQuaternion::identity());
    }
}
