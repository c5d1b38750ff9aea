//! One frame's evidence about every voxel.
//!
//! Each sample point is classified against the pixel it projects to:
//!
//! | pixel | sample in front by more than the tolerance | within the tolerance | behind |
//! |---|---|---|---|
//! | object `o` | front | behind `o` | behind `o` |
//! | workspace (table, walls) | front | front (on the support surface) | no information |
//! | workspace, sample on the grid's bottom face | front | front | front within the support tolerance |
//! | robot, unlabelled, unknown object | front | no information | no information |
//! | invalid depth, with a configured range `r` | front when nearer than `r` | no information | |
//! | invalid depth without a range, or outside the image | no information | | |
//!
//! Object silhouettes are dilated by one pixel for the "behind" test: a
//! sample is also behind object `o` when any of the 8 neighbours of its
//! pixel shows `o` nearer than the sample (plus the tolerance). Pixel
//! centres sample the image, so a point just inside an object's true
//! silhouette may project to a pixel whose centre ray misses the object;
//! the dilation keeps such points from being seen "in front" of the
//! table behind (the paper's plain test can mark such voxels free).
//!
//! A voxel is occluded when any sample is behind an object (its occluders
//! are those objects; the direct one is the object with the nearest
//! measured surface), free when all nine samples are in front, and
//! otherwise gives no information.

use crate::projection::{ProjectedSample, SampleProjections, OUTSIDE};
use rayon::prelude::*;
use rummage_geom::GridSpec;

/// Pixel class: no object, but a workspace surface (table, shelf walls).
pub const CLASS_WORKSPACE: u8 = 254;
/// Pixel class: something that gives no occlusion label (robot, unlabelled, unknown).
pub const CLASS_OTHER: u8 = 255;
/// Largest object slot (slots are `0..MAX_SLOTS`).
pub const MAX_SLOTS: usize = 128;

/// A prepared image: depth in metres (NaN = invalid) and a class per pixel
/// (an object slot `< MAX_SLOTS`, [`CLASS_WORKSPACE`] or [`CLASS_OTHER`]).
#[derive(Clone, Debug, Default)]
pub struct PreparedImage {
    /// Depth along the optical axis (m), NaN when invalid.
    pub depth: Vec<f32>,
    /// Pixel class.
    pub class: Vec<u8>,
    /// Nearest object depth in the pixel's 3 × 3 neighbourhood (+∞ when none).
    pub near_object_depth: Vec<f32>,
    /// The object slot of `near_object_depth` (`CLASS_OTHER` when none).
    pub near_object: Vec<u8>,
}

impl PreparedImage {
    /// Builds the prepared image (and its dilated object layer) from depth
    /// and classes of a `width`-column image.
    pub fn new(depth: Vec<f32>, class: Vec<u8>, width: usize) -> Self {
        let n = depth.len().min(class.len());
        let w = width.max(1);
        let h = n / w;
        let mut near_object_depth = vec![f32::INFINITY; n];
        let mut near_object = vec![CLASS_OTHER; n];
        for v in 0..h {
            for u in 0..w {
                let mut best = f32::INFINITY;
                let mut slot = CLASS_OTHER;
                for dv in v.saturating_sub(1)..(v + 2).min(h) {
                    for du in u.saturating_sub(1)..(u + 2).min(w) {
                        let q = du + w * dv;
                        let d = depth[q];
                        if (class[q] as usize) < MAX_SLOTS && d.is_finite() && d < best {
                            best = d;
                            slot = class[q];
                        }
                    }
                }
                near_object_depth[u + w * v] = best;
                near_object[u + w * v] = slot;
            }
        }
        PreparedImage {
            depth,
            class,
            near_object_depth,
            near_object,
        }
    }
}

/// Evidence from one sample point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SampleObs {
    /// Seen in front of a measured surface.
    Front,
    /// At or behind the surface of object slot `slot`, measured at `depth`.
    Behind {
        /// Occluding object's slot.
        slot: u8,
        /// Measured depth of the occluding pixel (m).
        depth: f32,
    },
    /// Nothing known.
    NoInfo,
}

/// Evidence about one voxel from one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VoxelObs {
    /// Nothing learned.
    NoInfo,
    /// All nine samples in front of measured surfaces.
    Free,
    /// Hidden behind objects.
    Occluded {
        /// Slot of the direct (nearest) occluder.
        direct: u8,
        /// Bit set of occluder slots.
        mask: u128,
    },
}

#[inline]
fn classify(s: ProjectedSample, img: &PreparedImage, tol: [f32; 3]) -> SampleObs {
    let [tol, support_tol, range] = tol;
    if s.pixel == OUTSIDE {
        return SampleObs::NoInfo;
    }
    let p = s.pixel as usize;
    let (Some(&d), Some(&c)) = (img.depth.get(p), img.class.get(p)) else {
        return SampleObs::NoInfo;
    };
    let od = img.near_object_depth[p];
    if s.z >= od - tol {
        return SampleObs::Behind {
            slot: img.near_object[p],
            depth: od,
        };
    }
    if !d.is_finite() {
        return if s.z < range - tol {
            SampleObs::Front
        } else {
            SampleObs::NoInfo
        };
    }
    if s.z < d - tol {
        return SampleObs::Front;
    }
    match c {
        CLASS_WORKSPACE if s.z <= d + tol => SampleObs::Front,
        // A point of the table top seen as table (not as an object): its
        // pixel's depth differs only by the table's slope across the pixel.
        CLASS_WORKSPACE if s.on_support && s.z <= d + support_tol => SampleObs::Front,
        c if (c as usize) < MAX_SLOTS => SampleObs::Behind { slot: c, depth: d },
        _ => SampleObs::NoInfo,
    }
}

/// Combines the nine sample observations of a voxel.
#[inline]
pub fn combine(samples: &[SampleObs; 9]) -> VoxelObs {
    let mut mask = 0u128;
    let mut direct = 0u8;
    let mut nearest = f32::INFINITY;
    let mut all_front = true;
    for s in samples {
        match *s {
            SampleObs::Front => {}
            SampleObs::Behind { slot, depth } => {
                mask |= 1u128 << slot;
                if depth < nearest {
                    nearest = depth;
                    direct = slot;
                }
                all_front = false;
            }
            SampleObs::NoInfo => all_front = false,
        }
    }
    if mask != 0 {
        VoxelObs::Occluded { direct, mask }
    } else if all_front {
        VoxelObs::Free
    } else {
        VoxelObs::NoInfo
    }
}

/// Observes every voxel of `grid` in the prepared image (tolerances and
/// `invalid_depth_range`: see [`crate::MappingConfig`]).
pub fn observe(
    grid: &GridSpec,
    proj: &SampleProjections,
    img: &PreparedImage,
    tolerance: f64,
    support_tolerance: f64,
    invalid_depth_range: Option<f64>,
    parallel: bool,
) -> Vec<VoxelObs> {
    let tol = tolerance as f32;
    let support_tol = support_tolerance as f32;
    let range = invalid_depth_range.unwrap_or(0.0) as f32;
    let classify_all = |v: &[ProjectedSample]| -> Vec<SampleObs> {
        if parallel {
            v.par_iter()
                .map(|&s| classify(s, img, [tol, support_tol, range]))
                .collect()
        } else {
            v.iter()
                .map(|&s| classify(s, img, [tol, support_tol, range]))
                .collect()
        }
    };
    let corners = classify_all(&proj.corners);
    let centres = classify_all(&proj.centres);
    let voxel = |idx: usize| {
        let c = proj.corner_indices(grid.ijk(idx));
        let s = [
            corners[c[0]],
            corners[c[1]],
            corners[c[2]],
            corners[c[3]],
            corners[c[4]],
            corners[c[5]],
            corners[c[6]],
            corners[c[7]],
            centres[idx],
        ];
        combine(&s)
    };
    if parallel {
        (0..grid.len())
            .into_par_iter()
            .with_min_len(4096)
            .map(voxel)
            .collect()
    } else {
        (0..grid.len()).map(voxel).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn combine_rules() {
        let f = SampleObs::Front;
        assert_eq!(combine(&[f; 9]), VoxelObs::Free);
        let mut s = [f; 9];
        s[3] = SampleObs::NoInfo;
        assert_eq!(combine(&s), VoxelObs::NoInfo);
        s[4] = SampleObs::Behind {
            slot: 2,
            depth: 0.5,
        };
        s[5] = SampleObs::Behind {
            slot: 5,
            depth: 0.4,
        };
        assert_eq!(
            combine(&s),
            VoxelObs::Occluded {
                direct: 5,
                mask: (1 << 2) | (1 << 5)
            }
        );
    }

    #[test]
    fn classify_table_surface_is_front_object_surface_is_not() {
        let img = PreparedImage {
            depth: vec![1.0, 1.0, f32::NAN],
            class: vec![CLASS_WORKSPACE, 3, 3],
            near_object_depth: vec![f32::INFINITY, 1.0, f32::INFINITY],
            near_object: vec![CLASS_OTHER, 3, CLASS_OTHER],
        };
        let at = |pixel, z| ProjectedSample {
            pixel,
            z,
            on_support: false,
        };
        assert_eq!(
            classify(at(0, 1.001), &img, [0.002, 0.02, 0.0]),
            SampleObs::Front
        );
        assert_eq!(
            classify(at(0, 1.01), &img, [0.002, 0.02, 0.0]),
            SampleObs::NoInfo
        );
        assert_eq!(
            classify(at(1, 1.001), &img, [0.002, 0.02, 0.0]),
            SampleObs::Behind {
                slot: 3,
                depth: 1.0
            }
        );
        assert_eq!(
            classify(at(1, 0.9), &img, [0.002, 0.02, 0.0]),
            SampleObs::Front
        );
        assert_eq!(
            classify(at(2, 0.5), &img, [0.002, 0.02, 0.0]),
            SampleObs::NoInfo
        );
        assert_eq!(
            classify(at(OUTSIDE, 0.5), &img, [0.002, 0.02, 0.0]),
            SampleObs::NoInfo
        );
    }
}
