//! Back-projection of a depth image to world points.

use nalgebra::Point3;
use rummage_msgs::sensor::RgbdFrame;

/// The frame's pixels as world points (`None` where the depth is invalid).
#[derive(Clone, Debug)]
pub struct Cloud {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Per-pixel world point.
    pub points: Vec<Option<Point3<f64>>>,
    /// Per-pixel depth along the optical axis (m), NaN when invalid.
    pub depth: Vec<f32>,
}

impl Cloud {
    /// Back-projects a validated frame.
    pub fn new(frame: &RgbdFrame) -> Self {
        let k = &frame.intrinsics;
        let cam = frame.camera_pose.to_isometry();
        let (w, h) = (k.width as usize, k.height as usize);
        let mut points = Vec::with_capacity(w * h);
        let mut depth = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let i = u + w * v;
                match frame.depth.metres(i) {
                    Some(d) => {
                        points.push(Some(cam * k.unproject(u as u32, v as u32, d as f64)));
                        depth.push(d);
                    }
                    None => {
                        points.push(None);
                        depth.push(f32::NAN);
                    }
                }
            }
        }
        Cloud {
            width: w,
            height: h,
            points,
            depth,
        }
    }
}
