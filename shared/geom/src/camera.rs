//! Pinhole camera intrinsics and pixel/ray maths.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics of an image of `width` × `height` pixels.
///
/// Pixel `(u, v)` has its centre at `(u + 0.5, v + 0.5)` in the continuous
/// image plane (column `u` from the left, row `v` from the top). A point
/// `(x, y, z)` in the optical frame projects to
/// `(fx·x/z + cx, fy·y/z + cy)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "arbitrary", derive(proptest_derive::Arbitrary))]
pub struct CameraIntrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, in pixels.
    pub fx: f64,
    /// Focal length along y, in pixels.
    pub fy: f64,
    /// Principal point x, in pixels.
    pub cx: f64,
    /// Principal point y, in pixels.
    pub cy: f64,
}

impl CameraIntrinsics {
    /// Intrinsics with the principal point at the image centre and the
    /// given horizontal field of view (radians); square pixels.
    pub fn from_fov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let fx = width as f64 * 0.5 / (hfov_rad * 0.5).tan();
        CameraIntrinsics {
            width,
            height,
            fx,
            fy: fx,
            cx: width as f64 * 0.5,
            cy: height as f64 * 0.5,
        }
    }

    /// The same camera at another resolution, keeping the fields of view.
    pub fn resized(&self, width: u32, height: u32) -> Self {
        let sx = width as f64 / self.width.max(1) as f64;
        let sy = height as f64 / self.height.max(1) as f64;
        CameraIntrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
        }
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// True when the sizes and focal lengths are usable.
    pub fn is_valid(&self) -> bool {
        self.width > 0
            && self.height > 0
            && [self.fx, self.fy, self.cx, self.cy]
                .iter()
                .all(|v| v.is_finite())
            && self.fx > 0.0
            && self.fy > 0.0
    }

    /// Direction (not normalised, z = 1) of the ray through the centre of
    /// pixel `(u, v)`, in the optical frame.
    pub fn ray_dir(&self, u: u32, v: u32) -> Vector3<f64> {
        Vector3::new(
            (u as f64 + 0.5 - self.cx) / self.fx,
            (v as f64 + 0.5 - self.cy) / self.fy,
            1.0,
        )
    }

    /// Back-projects pixel `(u, v)` at depth `z` (along the optical axis).
    pub fn unproject(&self, u: u32, v: u32, z: f64) -> Point3<f64> {
        Point3::from(self.ray_dir(u, v) * z)
    }

    /// Projects an optical-frame point to continuous pixel coordinates;
    /// `None` when the point is not in front of the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if p.z <= 1e-9 {
            return None;
        }
        Some((self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_unproject_round_trip() {
        let k = CameraIntrinsics::from_fov(320, 320, 100f64.to_radians());
        let p = k.unproject(17, 200, 0.8);
        let (u, v) = k.project(&p).unwrap();
        assert!((u - 17.5).abs() < 1e-9 && (v - 200.5).abs() < 1e-9);
    }

    #[test]
    fn resize_keeps_fov() {
        let k = CameraIntrinsics::from_fov(320, 320, 1.5);
        let r = k.resized(640, 480);
        assert!((r.fx - 2.0 * k.fx).abs() < 1e-9);
        assert!((r.cy - 240.0).abs() < 1e-9);
        assert!(k.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }
}
