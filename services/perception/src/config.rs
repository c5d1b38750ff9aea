//! Perception configuration (serde, with documented defaults).

use serde::{Deserialize, Serialize};

/// The workspace: where objects may be. Defaults are the paper's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorkspaceConfig {
    /// Minimum corner (m); default `[0.67, -0.35, 0.90]`.
    pub min: [f64; 3],
    /// Maximum corner (m); default `[1.07, 0.35, 1.20]`.
    pub max: [f64; 3],
    /// Height of the table top (m); default `0.90`.
    pub table_z: f64,
}

impl Default for WorkspaceConfig {
    fn default() -> Self {
        WorkspaceConfig {
            min: [0.67, -0.35, 0.90],
            max: [1.07, 0.35, 1.20],
            table_z: 0.90,
        }
    }
}

/// Every perception setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    /// The workspace.
    pub workspace: WorkspaceConfig,
    /// Segments with fewer pixels are ignored (labelled "none"); default 8.
    pub min_segment_pixels: usize,
    /// Segments with fewer pixels are only partially seen; default 40.
    pub min_pose_pixels: usize,
    /// RANSAC iterations of the table-plane fit; default 200.
    pub ransac_iterations: usize,
    /// RANSAC inlier distance (m); default 0.004.
    pub ransac_threshold: f64,
    /// RANSAC seed (deterministic); default 7.
    pub ransac_seed: u64,
    /// Points this close to the workspace walls (m) are discarded in
    /// depth-only segmentation; default 0.003.
    pub wall_margin: f64,
    /// Neighbouring pixels join a cluster when their points are closer than
    /// this (m); default 0.008.
    pub cluster_distance: f64,
    /// …and their chromaticities differ by less than this (L1 of
    /// normalised rgb); default 0.08. Ignored without colour.
    pub cluster_chroma: f64,
    /// Recognition cost above which a segment is only partially seen; default 3.0.
    pub max_match_cost: f64,
    /// A segment point lying farther than this (m) outside the recognised
    /// model at its estimated pose is unexplained by the pose; default
    /// 0.005.
    pub pose_tolerance: f64,
    /// A recognised segment with more than this fraction of unexplained
    /// points (see `pose_tolerance`) is only partially seen: its voxels
    /// stay blocked rather than being replaced by a shape that misses what
    /// the camera saw; default 0.02.
    pub max_outside_fraction: f64,
    /// Tracks are associated with detections of the same model within this
    /// distance (m) of their last position, even when moved; default 0.05
    /// for a model seen several times, unlimited for unique models.
    pub association_distance: f64,
    /// A detection of another model where a recognised track stands (a
    /// look-alike) replaces the track's model and pose only when it sees
    /// at least this much more of the object (visible fraction); default
    /// 0.2.
    pub look_alike_margin: f32,
    /// A track is dropped when at least this fraction of its silhouette is
    /// seen through (measured depth beyond the model); default 0.6.
    pub empty_fraction: f64,
    /// What an invalid depth pixel means when deciding whether a track's
    /// old place is seen through: "nothing nearer than this many metres"
    /// (true of the simulator's camera, whose far plane is 1.2 m), so a
    /// track nearer than that whose pixels return nothing is gone; `None`
    /// (or 0) for real sensors whose dropouts say nothing. Default 1.2, as
    /// the mapping's `invalid_depth_range`.
    pub invalid_depth_range: Option<f64>,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        PerceptionConfig {
            workspace: WorkspaceConfig::default(),
            min_segment_pixels: 8,
            min_pose_pixels: 40,
            ransac_iterations: 200,
            ransac_threshold: 0.004,
            ransac_seed: 7,
            wall_margin: 0.003,
            cluster_distance: 0.008,
            cluster_chroma: 0.08,
            max_match_cost: 3.0,
            pose_tolerance: 0.005,
            max_outside_fraction: 0.02,
            association_distance: 0.05,
            look_alike_margin: 0.2,
            empty_fraction: 0.6,
            invalid_depth_range: Some(1.2),
        }
    }
}
