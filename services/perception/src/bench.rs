//! Perception accuracy figures from plain inputs: the caller (which may
//! depend on the simulator) renders frames and supplies ground truth.

use crate::silhouette::render_model;
use rummage_geom::{CameraIntrinsics, Pose, Shape};
use rummage_msgs::objects::{ModelLibrary, ObjectStatus, PerceivedObjects};
use rummage_msgs::ModelId;
use serde::{Deserialize, Serialize};

/// One true object of a scene, for evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TruthObject {
    /// Its true model.
    pub model: ModelId,
    /// Its true pose.
    pub pose: Pose,
    /// Pixels of the frame that show it (from the simulator's labels).
    pub visible_pixels: usize,
}

/// Error of one well-seen object.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectError {
    /// True visible fraction (visible pixels ÷ unoccluded silhouette).
    pub visible_fraction: f64,
    /// Whether a perceived object nearby has the right model.
    pub recognised: bool,
    /// Position error (mm), when recognised.
    pub position_mm: Option<f64>,
    /// Yaw error (degrees, modulo the model's symmetry), when recognised.
    pub yaw_deg: Option<f64>,
    /// Height error (mm, absolute, of the pose's z), when recognised.
    #[serde(default)]
    pub height_mm: Option<f64>,
}

/// Aggregated figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PerceptionFigures {
    /// Objects with at least the visibility threshold.
    pub well_seen: usize,
    /// Fraction of those recognised as the right model.
    pub recognition_rate: f64,
    /// Mean position error of recognised well-seen objects (mm).
    pub position_error_mm_mean: f64,
    /// 95th percentile of the same (mm).
    pub position_error_mm_p95: f64,
    /// Mean yaw error (degrees; boxes modulo 180°, cylinders ignored).
    pub yaw_error_deg_mean: f64,
    /// 95th percentile of the same (degrees).
    pub yaw_error_deg_p95: f64,
    /// Largest height (z) error of a recognised well-seen object (mm): a
    /// pose sunk below the top seen on the object, or floating above its
    /// support, shows here.
    #[serde(default)]
    pub height_error_mm_max: f64,
}

/// Yaw error modulo the shape's symmetry (boxes 180°; cylinders: none).
pub fn yaw_error_deg(shape: &Shape, a: f64, b: f64) -> Option<f64> {
    match shape {
        Shape::Cylinder { .. } => None,
        Shape::Box { .. } => {
            let d = (a - b).rem_euclid(std::f64::consts::PI);
            Some(d.min(std::f64::consts::PI - d).to_degrees())
        }
    }
}

/// Evaluates one frame's belief against the truth: every true object with
/// at least `min_visible` of its silhouette seen is matched to the nearest
/// perceived object (within 3 cm of its true position).
pub fn evaluate_frame(
    perceived: &PerceivedObjects,
    truth: &[TruthObject],
    library: &ModelLibrary,
    intrinsics: &CameraIntrinsics,
    camera_pose: &Pose,
    min_visible: f64,
) -> Vec<ObjectError> {
    let mut out = Vec::new();
    for t in truth {
        let Some(model) = library.get(t.model) else {
            continue;
        };
        let full = render_model(&model.shape, &t.pose, intrinsics, camera_pose).len();
        let vf = t.visible_pixels as f64 / full.max(1) as f64;
        if vf < min_visible {
            continue;
        }
        let tp = t.pose.position;
        let nearest = perceived
            .objects
            .iter()
            .filter(|o| o.status == ObjectStatus::Recognised)
            .map(|o| {
                let p = o.pose.position;
                let d = ((p[0] - tp[0]).powi(2) + (p[1] - tp[1]).powi(2) + (p[2] - tp[2]).powi(2))
                    .sqrt();
                (o, d)
            })
            .filter(|(_, d)| *d < 0.03)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let e = match nearest {
            Some((o, d)) if o.model == Some(t.model) => ObjectError {
                visible_fraction: vf,
                recognised: true,
                position_mm: Some(d * 1e3),
                yaw_deg: yaw_error_deg(&model.shape, o.pose.yaw(), t.pose.yaw()),
                height_mm: Some((o.pose.position[2] - tp[2]).abs() * 1e3),
            },
            _ => ObjectError {
                visible_fraction: vf,
                recognised: false,
                position_mm: None,
                yaw_deg: None,
                height_mm: None,
            },
        };
        out.push(e);
    }
    out
}

fn stats(mut v: Vec<f64>) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (mean, v[((v.len() - 1) as f64 * 0.95).round() as usize])
}

/// Aggregates per-object errors.
pub fn aggregate(errors: &[ObjectError]) -> PerceptionFigures {
    let rec = errors.iter().filter(|e| e.recognised).count();
    let (pm, pp) = stats(errors.iter().filter_map(|e| e.position_mm).collect());
    let (ym, yp) = stats(errors.iter().filter_map(|e| e.yaw_deg).collect());
    PerceptionFigures {
        well_seen: errors.len(),
        recognition_rate: if errors.is_empty() {
            0.0
        } else {
            rec as f64 / errors.len() as f64
        },
        position_error_mm_mean: pm,
        position_error_mm_p95: pp,
        yaw_error_deg_mean: ym,
        yaw_error_deg_p95: yp,
        height_error_mm_max: errors
            .iter()
            .filter_map(|e| e.height_mm)
            .fold(0.0, f64::max),
    }
}
