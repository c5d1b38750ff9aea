//! Mapping configuration.

use serde::{Deserialize, Serialize};

/// Settings of the occlusion map; every field has a documented default
/// (the seed paper's workspace at 1 cm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MappingConfig {
    /// Minimum corner of the mapped volume (m); default `[0.67, -0.35, 0.90]`.
    pub workspace_min: [f64; 3],
    /// Maximum corner of the mapped volume (m); default `[1.07, 0.35, 1.20]`.
    pub workspace_max: [f64; 3],
    /// Height of the support surface (table top, m); default `0.90`.
    pub table_z: f64,
    /// Voxel side (m); default `0.01` (the paper's 1 cm).
    pub resolution: f64,
    /// Depth tolerance (m) within which a sample counts as *at* the
    /// measured surface; default `0.002`. Samples at an object's surface
    /// are occluded; samples at a workspace surface (the table top) are
    /// consistent with free space.
    pub surface_tolerance: f64,
    /// Depth tolerance (m) for sample points on the table top (the grid's
    /// bottom face) seen against workspace pixels: the table's depth changes
    /// across one pixel at grazing angles, so those points need a larger
    /// tolerance than `surface_tolerance`; default `0.02`.
    pub support_tolerance: f64,
    /// Largest gap (m) between a bottom and a top face for "resting on";
    /// default `0.002` (the paper's contact gap).
    pub contact_gap: f64,
    /// Extra slack (m) added to `contact_gap` to absorb pose-estimation
    /// error when building stacks; default `0.008`.
    pub stack_slack: f64,
    /// An object whose estimated position changes by more than this (m)
    /// between updates is treated as moved: its old voxels and its
    /// occlusion are forgotten; default `0.01`.
    pub moved_distance: f64,
    /// Same as `moved_distance` for yaw (rad); default `0.17` (≈ 10°).
    pub moved_yaw: f64,
    /// What a pixel with invalid depth means. `None`: no information.
    /// `Some(r)`: the sensor saw nothing nearer than `r` metres along that
    /// pixel (true of the simulator, whose camera reports nothing beyond its
    /// far plane), so samples nearer than `r` are seen free. Default
    /// `Some(1.2)`, the paper camera's far plane: with `None` every voxel
    /// seen only against the background (most of the upper workspace from
    /// the paper's camera) stays unknown. Set `None` for real sensors whose
    /// invalid pixels may be dropouts on dark or shiny surfaces.
    pub invalid_depth_range: Option<f64>,
    /// Use rayon for the per-voxel work; default `true`.
    pub parallel: bool,
}

impl Default for MappingConfig {
    fn default() -> Self {
        MappingConfig {
            workspace_min: [0.67, -0.35, 0.90],
            workspace_max: [1.07, 0.35, 1.20],
            table_z: 0.90,
            resolution: 0.01,
            surface_tolerance: 0.002,
            support_tolerance: 0.02,
            contact_gap: 0.002,
            stack_slack: 0.008,
            moved_distance: 0.01,
            moved_yaw: 0.17,
            invalid_depth_range: Some(1.2),
            parallel: true,
        }
    }
}
