//! Recognition (which model) and pose estimation (where) of segments.
//!
//! Each library model is scored against a segment by
//! - colour: the mean colour must be the model's colour scaled by a shading
//!   factor in `[0.3, 1.1]` (residual in units of 8 % of the brightness);
//! - height: the segment's top (98th percentile of point heights) minus the
//!   model's height must land on a support, the table or the top of another
//!   segment (in units of 6 mm);
//! - bottom: the model's bottom may not lie above the points seen on the
//!   object's side (2nd percentile of their heights, 1 mm slack, in units
//!   of 3 mm): a look-alike too short for what is seen;
//! - footprint: the points' minimum-area rectangle may not exceed the
//!   model's footprint by more than 4 mm (excess in units of 4 mm).
//!
//! The cheapest model wins when its cost is below `max_match_cost` and its
//! estimated pose explains the points: at most `max_outside_fraction` of
//! them may lie more than `pose_tolerance` outside it (else the segment is
//! only partially seen). Poses
//! are upright (yaw only): cylinders from a circle fit of their side points
//! (Kåsa, then Gauss-Newton with the model's radius), boxes from the
//! minimum-area rectangle of the points' top-down projection, the centre
//! placed behind the visible faces using the model's footprint; both are
//! refined by minimising point-to-surface distances. Height comes from the
//! support, the table or a lower segment whose seen footprint touches the
//! object's (within [`SUPPORT_REACH`]), unless the measured top puts the
//! bottom above it: the bottom rests on the support when the model's
//! height puts it at most [`SUPPORT_SNAP`] above it (or anywhere below it:
//! the top is partly hidden, say under another object); a bottom higher
//! than that rests on something unseen, and the top is the measured one,
//! so the shape never sinks below the points seen on its top. Segments are
//! recognised lowest first, and a recognised segment offers the ones above
//! it its model's top as support height instead of its measured top (a
//! lower bound: what stands on it hides its highest points).

use crate::config::PerceptionConfig;
use crate::fit::{
    circle_known_radius, kasa_circle, min_area_rect, outside_fraction, refine_pose, Rect,
};
use crate::segment::Segment;
use crate::silhouette::render_model;
use nalgebra::{Point3, Vector2};
use rummage_geom::{Pose, Shape};
use rummage_msgs::objects::{ModelLibrary, ObjectModel, ObjectStatus};
use rummage_msgs::sensor::RgbdFrame;
use rummage_msgs::ModelId;

/// One recognised (or partially seen) object in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// The model, when recognised.
    pub model: Option<ModelId>,
    /// Estimated pose (for partially seen objects: the points' centroid).
    pub pose: Pose,
    /// Match cost (lower is better).
    pub cost: f64,
    /// Confidence in `[0, 1]`.
    pub confidence: f32,
    /// Seen pixels ÷ the model's unoccluded silhouette at the pose.
    pub visible_fraction: f32,
    /// Recognised or partially seen.
    pub status: ObjectStatus,
    /// The segment's pixels.
    pub pixels: Vec<usize>,
    /// The segment's world points.
    pub points: Vec<Point3<f64>>,
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// What recognition measures of a segment once, for every model it scores.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measured {
    /// Top height: the 98th percentile of its points' z.
    pub top: f64,
    /// Seen bottom: the 2nd percentile of its points' z.
    pub seen_bottom: f64,
    /// Minimum-area rectangle of its points seen from above.
    pub footprint: Option<Rect>,
}

impl Measured {
    /// Measures `seg`.
    pub fn of(seg: &Segment) -> Self {
        let z: Vec<f64> = seg.points.iter().map(|p| p.z).collect();
        let xy: Vec<Vector2<f64>> = seg.points.iter().map(|p| p.xy().coords).collect();
        Measured {
            top: percentile(z.clone(), 0.98),
            seen_bottom: percentile(z, 0.02),
            footprint: min_area_rect(&xy),
        }
    }
}

fn colour_cost(obs: Option<[f64; 3]>, model: [u8; 3]) -> f64 {
    let Some(o) = obs else { return 0.0 };
    let m = model.map(|v| v as f64);
    let mm: f64 = m.iter().map(|v| v * v).sum();
    let on = o.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0);
    let s = if mm > 0.0 {
        ((o[0] * m[0] + o[1] * m[1] + o[2] * m[2]) / mm).clamp(0.3, 1.1)
    } else {
        0.0
    };
    let r = ((0..3).map(|i| (o[i] - s * m[i]).powi(2)).sum::<f64>()).sqrt();
    r / on / 0.08
}

fn footprint_dims(shape: &Shape) -> [f64; 2] {
    match *shape {
        Shape::Box { size } => [size[0].max(size[1]), size[0].min(size[1])],
        Shape::Cylinder { radius, .. } => [2.0 * radius, 2.0 * radius],
    }
}

/// The support height nearest to `bottom`, among the table and `tops`.
fn nearest_support(bottom: f64, table_z: f64, tops: &[f64]) -> f64 {
    let mut best = table_z;
    for &t in tops {
        if (t - bottom).abs() < (best - bottom).abs() {
            best = t;
        }
    }
    best
}

/// Scores `model` against a segment measured as `m` (its top `m.top`); the
/// height cue compares the bottom the model gives with the table and the
/// support heights of the lower segments `lower_tops` (any of them: a
/// support's top is mostly hidden under what it carries, so the one under
/// the object may measure low, and a height seen elsewhere is the weaker
/// but fairer cue); the bottom cue penalises a model whose bottom lies
/// more than 1 mm above the segment's seen bottom (2nd percentile of its
/// point heights), in units of 3 mm.
pub fn match_cost(
    seg: &Segment,
    m: &Measured,
    model: &ObjectModel,
    table_z: f64,
    lower_tops: &[f64],
) -> f64 {
    let h = model.shape.height();
    let bottom = m.top - h;
    let support = nearest_support(bottom, table_z, lower_tops);
    let ch = (bottom - support).abs() / 0.006;
    // Seen points below the model's bottom speak against it (a model too
    // short for what the camera sees of the object's side).
    let cb = (bottom - m.seen_bottom - 0.001).max(0.0) / 0.003;
    let cc = colour_cost(seg.colour, model.color);
    let cf = match &m.footprint {
        Some(r) => {
            let (ea, eb) = (r.a[1] - r.a[0], r.b[1] - r.b[0]);
            let obs = [ea.max(eb), ea.min(eb)];
            let dims = footprint_dims(&model.shape);
            (0..2)
                .map(|i| (obs[i] - dims[i] - 0.004).max(0.0) / 0.004)
                .sum::<f64>()
        }
        None => 0.0,
    };
    cc + ch + cb + cf
}

fn estimate_box(
    size: [f64; 3],
    points: &[Point3<f64>],
    camera_xy: Vector2<f64>,
    z: f64,
) -> [f64; 3] {
    let xy: Vec<Vector2<f64>> = points.iter().map(|p| p.xy().coords).collect();
    let Some(r) = min_area_rect(&xy) else {
        let c = xy.iter().sum::<Vector2<f64>>() / xy.len().max(1) as f64;
        return [c.x, c.y, 0.0];
    };
    // (extents are judged per assignment below)
    let (s, c) = r.angle.sin_cos();
    let cam_a = c * camera_xy.x + s * camera_xy.y;
    let cam_b = -s * camera_xy.x + c * camera_xy.y;
    let place = |ext: [f64; 2], size: f64, cam: f64| -> f64 {
        if ext[1] - ext[0] >= size - 0.004 {
            0.5 * (ext[0] + ext[1])
        } else if cam < ext[0] {
            ext[0] + 0.5 * size
        } else if cam > ext[1] {
            ext[1] - 0.5 * size
        } else {
            0.5 * (ext[0] + ext[1])
        }
    };
    let shape = Shape::Box { size };
    // Try both assignments of the model's axes to the rectangle's; keep the
    // refined pose whose surface fits the points best.
    let mut best: Option<([f64; 3], f64)> = None;
    for along_x in [true, false] {
        let (yaw, sa, sb) = if along_x {
            (r.angle, size[0], size[1])
        } else {
            (r.angle + std::f64::consts::FRAC_PI_2, size[1], size[0])
        };
        let ca = place(r.a, sa, cam_a);
        let cb = place(r.b, sb, cam_b);
        let centre = Vector2::new(c * ca - s * cb, s * ca + c * cb);
        let x = refine_pose(&shape, points, [centre.x, centre.y, yaw], z);
        let cost = fit_cost(&shape, points, x, z);
        if best.is_none_or(|(_, b)| cost < b) {
            best = Some((x, cost));
        }
    }
    best.map(|(x, _)| x).unwrap_or([0.0; 3])
}

/// Mean truncated point-to-surface distance of an upright pose.
fn fit_cost(shape: &Shape, points: &[Point3<f64>], x: [f64; 3], z: f64) -> f64 {
    let (s, c) = x[2].sin_cos();
    let sum: f64 = points
        .iter()
        .map(|p| {
            let (dx, dy) = (p.x - x[0], p.y - x[1]);
            let q = Point3::new(c * dx + s * dy, -s * dx + c * dy, p.z - z);
            crate::fit::surface_distance(shape, &q).min(0.015)
        })
        .sum();
    sum / points.len().max(1) as f64
}

fn estimate_cylinder(
    radius: f64,
    height: f64,
    points: &[Point3<f64>],
    top: f64,
    camera_xy: Vector2<f64>,
    z: f64,
) -> [f64; 3] {
    let side: Vec<Vector2<f64>> = points
        .iter()
        .filter(|p| p.z < top - 0.004)
        .map(|p| p.xy().coords)
        .collect();
    let all: Vec<Vector2<f64>> = points.iter().map(|p| p.xy().coords).collect();
    let centroid = all.iter().sum::<Vector2<f64>>() / all.len().max(1) as f64;
    let away = (centroid - camera_xy)
        .try_normalize(1e-9)
        .unwrap_or_else(Vector2::x);
    let mut c = centroid + away * radius * 0.4;
    if side.len() >= 10 {
        if let Some((kc, kr)) = kasa_circle(&side) {
            if (kr - radius).abs() < 0.5 * radius {
                c = kc;
            }
        }
        c = circle_known_radius(&side, c, radius);
    }
    let shape = Shape::Cylinder { radius, height };
    let r = refine_pose(&shape, points, [c.x, c.y, 0.0], z);
    [r[0], r[1], 0.0]
}

/// Largest height (m) of the bottom that the measured top and the model's
/// height give above a support for the bottom to be put on that support
/// (the height cue's unit: a depth-noise-sized gap).
pub const SUPPORT_SNAP: f64 = 0.006;

/// Height difference (m) above which two look-alike models tell a different
/// height.
pub const LOOK_ALIKE_HEIGHT: f64 = 0.002;

/// Match-cost margin within which a look-alike of another height leaves a
/// recognised object's height in doubt (one unit: 6 mm of height or 8 %
/// of brightness).
pub const LOOK_ALIKE_COST: f64 = 1.0;

/// Height of the centre of an upright object of height `h` whose measured
/// top is `top` and whose nearest support height is `support`.
///
/// A measured top (of the object or of its support) is a lower bound of
/// the true one: it comes from points on the object, and what hides the
/// highest of them (an object on top) only lowers it. On the table (whose
/// height is fitted, not measured from a top) the object rests on it
/// unless the bottom this top gives lies more than [`SUPPORT_SNAP`] above
/// it; then the measured top decides. On another object both the support's
/// top and the object's own top minus its height bound the bottom from
/// below, so the higher of the two is the estimate.
pub fn centre_height(h: f64, top: f64, support: f64, support_is_table: bool) -> f64 {
    let bottom = top - h;
    if support_is_table && bottom - support <= SUPPORT_SNAP {
        support + 0.5 * h
    } else {
        bottom.max(support) + 0.5 * h
    }
}

/// Estimates the pose of `model` from a segment with measured top `top`
/// whose nearest support height is `support` (see [`centre_height`]).
pub fn estimate_pose(
    model: &ObjectModel,
    seg: &Segment,
    support: f64,
    support_is_table: bool,
    top: f64,
    camera_xy: Vector2<f64>,
) -> Pose {
    let h = model.shape.height();
    let z = centre_height(h, top, support, support_is_table);
    let [x, y, yaw] = match model.shape {
        Shape::Box { size } => estimate_box(size, &seg.points, camera_xy, z),
        Shape::Cylinder { radius, height } => {
            estimate_cylinder(radius, height, &seg.points, top, camera_xy, z)
        }
    };
    Pose::from_xyz_yaw([x, y, z], yaw)
}

fn centroid(points: &[Point3<f64>]) -> [f64; 3] {
    let n = points.len().max(1) as f64;
    let s = points
        .iter()
        .fold(nalgebra::Vector3::zeros(), |a, p| a + p.coords);
    [s.x / n, s.y / n, s.z / n]
}

/// How far apart (m) the seen footprints of two segments may be for the
/// lower one to be the upper one's support: the support's seen part ends
/// where the object on it hides the rest, so the two touch up to the
/// footprint estimate's error.
pub const SUPPORT_REACH: f64 = 0.01;

/// Whether a segment with seen footprint `lower` can hold one with seen
/// footprint `upper`: only what lies under an object carries it, so the
/// top of an object elsewhere is no support height.
fn may_support(lower: Option<&Rect>, upper: Option<&Rect>) -> bool {
    match (lower, upper) {
        (Some(l), Some(u)) => l.overlaps(u, 0.5 * SUPPORT_REACH),
        _ => false,
    }
}

/// Recognises every segment of a frame, lowest measured top first: a
/// recognised segment offers the segments above it its model top as their
/// support height. A measured top is a lower bound of the true one (what
/// stands on an object hides the highest of its points); a recognised
/// model's top is a tighter one, unless a look-alike of another height
/// matches nearly as well (a wrong model's top would lift everything on
/// it).
pub fn recognise(
    segments: &[Segment],
    library: &ModelLibrary,
    frame: &RgbdFrame,
    cfg: &PerceptionConfig,
) -> Vec<Detection> {
    let measured: Vec<Measured> = segments.iter().map(Measured::of).collect();
    let tops: Vec<f64> = measured.iter().map(|m| m.top).collect();
    let cam = frame.camera_pose.position;
    let ctx = Context {
        library,
        frame,
        cfg,
        camera_xy: Vector2::new(cam[0], cam[1]),
    };
    let mut order: Vec<usize> = (0..segments.len()).collect();
    order.sort_by(|&a, &b| tops[a].total_cmp(&tops[b]));
    // Support heights the segments offer: measured tops, model tops once
    // recognised.
    let mut support_tops = tops.clone();
    let mut dets: Vec<Option<Detection>> = vec![None; segments.len()];
    for &i in &order {
        let lower = |under_only: bool| -> Vec<f64> {
            (0..segments.len())
                .filter(|&j| {
                    j != i
                        && tops[j] < tops[i] - 0.01
                        && (!under_only
                            || may_support(
                                measured[j].footprint.as_ref(),
                                measured[i].footprint.as_ref(),
                            ))
                })
                .map(|j| support_tops[j])
                .collect()
        };
        let (d, height_certain) = recognise_segment(
            &segments[i],
            &measured[i],
            &lower(false),
            &lower(true),
            &ctx,
        );
        if let Some(m) = d
            .model
            .and_then(|m| library.get(m))
            .filter(|_| height_certain)
        {
            support_tops[i] = d.pose.position[2] + 0.5 * m.shape.height();
        }
        dets[i] = Some(d);
    }
    dets.into_iter().flatten().collect()
}

/// What recognising one segment needs of its frame.
struct Context<'a> {
    library: &'a ModelLibrary,
    frame: &'a RgbdFrame,
    cfg: &'a PerceptionConfig,
    camera_xy: Vector2<f64>,
}

/// Recognises one segment, measured as `measured`; `lower_tops` are the
/// support heights of every lower segment (the height cue of
/// [`match_cost`]), `under_tops` those of the segments that may carry it.
/// Also returns whether the recognised height is certain: no other model
/// more than [`LOOK_ALIKE_HEIGHT`] taller or shorter costs within
/// [`LOOK_ALIKE_COST`] of the best.
fn recognise_segment(
    seg: &Segment,
    measured: &Measured,
    lower_tops: &[f64],
    under_tops: &[f64],
    ctx: &Context<'_>,
) -> (Detection, bool) {
    let (library, frame, cfg) = (ctx.library, ctx.frame, ctx.cfg);
    let top = measured.top;
    let table_z = cfg.workspace.table_z;
    let partial = Detection {
        model: None,
        pose: Pose::from_xyz_yaw(centroid(&seg.points), 0.0),
        cost: f64::INFINITY,
        confidence: 0.0,
        visible_fraction: 0.0,
        status: ObjectStatus::PartiallySeen,
        pixels: seg.pixels.clone(),
        points: seg.points.clone(),
    };
    if seg.points.len() < cfg.min_pose_pixels {
        return (partial, false);
    }
    let costs: Vec<(&ObjectModel, f64)> = library
        .models
        .iter()
        .filter(|m| m.shape.validate().is_ok())
        .map(|m| (m, match_cost(seg, measured, m, table_z, lower_tops)))
        .collect();
    let best = costs.iter().min_by(|a, b| a.1.total_cmp(&b.1)).copied();
    let Some((model, cost)) = best else {
        return (partial, false);
    };
    if cost > cfg.max_match_cost {
        return (partial, false);
    }
    // A model of another height that matches nearly as well (a look-alike:
    // the same colour, or greys that shading cannot tell apart) leaves the
    // object's height in doubt.
    let height_certain = !costs.iter().any(|(m, c)| {
        m.id != model.id
            && (m.shape.height() - model.shape.height()).abs() > LOOK_ALIKE_HEIGHT
            && *c <= cost + LOOK_ALIKE_COST
    });
    let bottom = top - model.shape.height();
    let support = nearest_support(bottom, table_z, under_tops);
    let pose = estimate_pose(model, seg, support, support == table_z, top, ctx.camera_xy);
    // A pose that leaves seen points outside the model would let
    // the planner replace what the camera saw by a shape that
    // misses it.
    let outside = outside_fraction(&model.shape, &pose, &seg.points, cfg.pose_tolerance);
    if outside > cfg.max_outside_fraction {
        return (partial, false);
    }
    let full = render_model(&model.shape, &pose, &frame.intrinsics, &frame.camera_pose);
    let vf = (seg.pixels.len() as f64 / full.len().max(1) as f64).min(1.0);
    let d = Detection {
        model: Some(model.id),
        pose,
        cost,
        confidence: (-cost / 2.0).exp() as f32,
        visible_fraction: vf as f32,
        status: ObjectStatus::Recognised,
        pixels: seg.pixels.clone(),
        points: seg.points.clone(),
    };
    (d, height_certain)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bottom_rests_on_a_support_only_when_the_seen_top_agrees() {
        let h = 0.0916;
        // Measured top 4 mm above what the support gives: snapped.
        let z = centre_height(h, 1.02 + h + 0.004, 1.02, true);
        assert!((z - (1.02 + 0.5 * h)).abs() < 1e-12);
        // 14 mm: the support belongs to something else; the top decides.
        let top = 1.02 + h + 0.014;
        assert!((centre_height(h, top, 1.02, true) - (top - 0.5 * h)).abs() < 1e-12);
        // Below the support (the top is partly hidden): on the support.
        let z = centre_height(h, 1.02 + h - 0.01, 1.02, true);
        assert!((z - (1.02 + 0.5 * h)).abs() < 1e-12);
    }

    #[test]
    fn on_another_object_the_higher_of_two_lower_bounds_decides() {
        let h = 0.0852;
        // The support's top is hidden under the object and measured 3 mm
        // low; the object's own top is seen: the top decides.
        let top = 1.0256 + h;
        let z = centre_height(h, top, 1.0226, false);
        assert!((z - (1.0256 + 0.5 * h)).abs() < 1e-12, "{z}");
        // The object's top is hidden under another one: the support decides.
        let z = centre_height(h, 1.0256 + h - 0.008, 1.0256, false);
        assert!((z - (1.0256 + 0.5 * h)).abs() < 1e-12);
    }
}
