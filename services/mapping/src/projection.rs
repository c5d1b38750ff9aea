//! Per-voxel sample projections, computed once per camera pose and grid.
//!
//! The nine sample points of a voxel are its eight corners and its centre.
//! Corners are shared by up to eight voxels, so they are stored once on the
//! `(nx+1) × (ny+1) × (nz+1)` corner lattice; centres once per voxel.

use nalgebra::Point3;
use rummage_geom::{CameraIntrinsics, GridSpec, Pose};

/// Pixel index meaning "projects outside the image or behind the camera".
pub const OUTSIDE: u32 = u32::MAX;

/// One projected sample point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedSample {
    /// Linear pixel index `u + width·v`, or [`OUTSIDE`].
    pub pixel: u32,
    /// Depth of the point along the optical axis (m).
    pub z: f32,
    /// The point lies on the support surface (the grid's bottom face, the
    /// table top).
    pub on_support: bool,
}

/// Projections of every sample point of a grid into one camera.
#[derive(Clone, Debug)]
pub struct SampleProjections {
    grid: GridSpec,
    intrinsics: CameraIntrinsics,
    camera_pose: Pose,
    /// Corner lattice samples, x fastest.
    pub corners: Vec<ProjectedSample>,
    /// Voxel centre samples, in voxel linear order.
    pub centres: Vec<ProjectedSample>,
}

fn project(
    k: &CameraIntrinsics,
    world_to_cam: &nalgebra::Isometry3<f64>,
    p: Point3<f64>,
    support_z: f64,
) -> ProjectedSample {
    let on_support = p.z <= support_z + 1e-9;
    let pc = world_to_cam.transform_point(&p);
    match k.project(&pc) {
        Some((x, y)) if x >= 0.0 && y >= 0.0 && x < k.width as f64 && y < k.height as f64 => {
            ProjectedSample {
                pixel: x as u32 + k.width * y as u32,
                z: pc.z as f32,
                on_support,
            }
        }
        _ => ProjectedSample {
            pixel: OUTSIDE,
            z: pc.z as f32,
            on_support,
        },
    }
}

impl SampleProjections {
    /// Projects every sample point of `grid` into the camera (points on the
    /// grid's bottom face are flagged as on the support surface).
    pub fn new(grid: &GridSpec, intrinsics: &CameraIntrinsics, camera_pose: &Pose) -> Self {
        let w2c = camera_pose.to_isometry().inverse();
        let sz = grid.origin[2];
        let [nx, ny, nz] = grid.dims;
        let mut corners = Vec::with_capacity(((nx + 1) * (ny + 1) * (nz + 1)) as usize);
        for k in 0..=nz {
            for j in 0..=ny {
                for i in 0..=nx {
                    corners.push(project(intrinsics, &w2c, grid.corner([i, j, k]), sz));
                }
            }
        }
        let centres = (0..grid.len())
            .map(|idx| project(intrinsics, &w2c, grid.center(grid.ijk(idx)), sz))
            .collect();
        SampleProjections {
            grid: *grid,
            intrinsics: *intrinsics,
            camera_pose: *camera_pose,
            corners,
            centres,
        }
    }

    /// True when these projections were computed for this grid and camera.
    pub fn matches(&self, grid: &GridSpec, intrinsics: &CameraIntrinsics, pose: &Pose) -> bool {
        self.grid == *grid && self.intrinsics == *intrinsics && self.camera_pose == *pose
    }

    /// Indices into [`Self::corners`] of the eight corners of voxel `ijk`.
    #[inline]
    pub fn corner_indices(&self, ijk: [u32; 3]) -> [usize; 8] {
        let cx = self.grid.dims[0] as usize + 1;
        let cy = self.grid.dims[1] as usize + 1;
        let base = ijk[0] as usize + cx * (ijk[1] as usize + cy * ijk[2] as usize);
        let (dx, dy, dz) = (1, cx, cx * cy);
        [
            base,
            base + dx,
            base + dy,
            base + dx + dy,
            base + dz,
            base + dx + dz,
            base + dy + dz,
            base + dx + dy + dz,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_of_voxel_are_its_corners() {
        let g = GridSpec::covering([0.0, 0.0, 0.0], [0.03, 0.02, 0.02], 0.01).unwrap();
        let k = CameraIntrinsics::from_fov(64, 64, 1.5);
        let pose = Pose::look_at_optical([-0.5, 0.01, 0.5], [0.015, 0.01, 0.0]);
        let sp = SampleProjections::new(&g, &k, &pose);
        let w2c = pose.to_isometry().inverse();
        let c = sp.corner_indices([2, 1, 1]);
        let last = project(&k, &w2c, Point3::new(0.03, 0.02, 0.02), 0.0);
        assert_eq!(sp.corners[c[7]], last);
        let first = project(&k, &w2c, Point3::new(0.02, 0.01, 0.01), 0.0);
        assert!(!first.on_support && sp.corners[0].on_support);
        assert_eq!(sp.corners[c[0]], first);
        assert!(sp.matches(&g, &k, &pose));
    }
}
