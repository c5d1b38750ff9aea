//! Object segments: from the instance mask, or from depth alone.

use crate::cloud::Cloud;
use crate::config::PerceptionConfig;
use crate::plane::{ransac_plane, Plane};
use nalgebra::Point3;
use rummage_msgs::sensor::{RgbdFrame, LABEL_OBJECT_BASE};
use std::collections::BTreeMap;

/// The pixels and world points of one object candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Pixel indices.
    pub pixels: Vec<usize>,
    /// Their world points.
    pub points: Vec<Point3<f64>>,
    /// Mean `rgb8` colour, when the frame has colour.
    pub colour: Option<[f64; 3]>,
}

/// How the frame's pixels were split.
#[derive(Clone, Debug)]
pub struct Segmentation {
    /// Object candidates.
    pub segments: Vec<Segment>,
    /// Pixels that belong to the static workspace (table and walls, or,
    /// from depth alone, the support plane and everything outside the
    /// workspace volume).
    pub workspace: Vec<bool>,
    /// The support plane found by RANSAC (depth-only segmentation).
    pub plane: Option<Plane>,
}

fn mean_colour(frame: &RgbdFrame, pixels: &[usize]) -> Option<[f64; 3]> {
    let c = frame.color.as_ref()?;
    if pixels.is_empty() {
        return None;
    }
    let mut s = [0.0; 3];
    for &p in pixels {
        for (ch, v) in s.iter_mut().enumerate() {
            *v += c[3 * p + ch] as f64;
        }
    }
    Some(s.map(|v| v / pixels.len() as f64))
}

fn make_segment(frame: &RgbdFrame, cloud: &Cloud, pixels: Vec<usize>) -> Segment {
    let points = pixels.iter().filter_map(|&p| cloud.points[p]).collect();
    let colour = mean_colour(frame, &pixels);
    Segment {
        pixels,
        points,
        colour,
    }
}

/// Segments from the frame's instance mask: one segment per object label
/// (labels `LABEL_OBJECT_BASE + n`), pixels with invalid depth left out;
/// workspace, robot and unlabelled pixels are no segment.
pub fn from_mask(
    frame: &RgbdFrame,
    cloud: &Cloud,
    labels: &[u32],
    robot_mask: Option<&[bool]>,
    min_pixels: usize,
) -> Segmentation {
    let mut groups: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    let mut workspace = vec![false; labels.len()];
    for (i, &l) in labels.iter().enumerate() {
        if robot_mask.is_some_and(|m| m[i]) || cloud.points[i].is_none() {
            continue;
        }
        if l >= LABEL_OBJECT_BASE {
            groups.entry(l).or_default().push(i);
        } else if l == rummage_msgs::sensor::LABEL_WORKSPACE {
            workspace[i] = true;
        }
    }
    let segments = groups
        .into_values()
        .filter(|px| px.len() >= min_pixels)
        .map(|px| make_segment(frame, cloud, px))
        .collect();
    Segmentation {
        segments,
        workspace,
        plane: None,
    }
}

fn chroma(c: &[u8]) -> Option<[f64; 3]> {
    let s = c[0] as f64 + c[1] as f64 + c[2] as f64;
    (s >= 40.0).then(|| [c[0] as f64 / s, c[1] as f64 / s, c[2] as f64 / s])
}

/// Segments from depth alone: the support plane (RANSAC) and points
/// outside the workspace or within `wall_margin` of its walls are
/// workspace; the remaining points are clustered on the image grid
/// (8-neighbours joined when their world points are within
/// `cluster_distance` and, with colour, their chromaticities within
/// `cluster_chroma`). Pixels under `robot_mask` are ignored.
pub fn from_depth(
    frame: &RgbdFrame,
    cloud: &Cloud,
    robot_mask: Option<&[bool]>,
    cfg: &PerceptionConfig,
) -> Segmentation {
    let ws = &cfg.workspace;
    let n = cloud.points.len();
    let usable = |i: usize| !robot_mask.is_some_and(|m| m[i]);
    let near_table: Vec<Point3<f64>> = (0..n)
        .filter(|&i| usable(i))
        .filter_map(|i| cloud.points[i])
        .filter(|p| {
            p.x >= ws.min[0]
                && p.x <= ws.max[0]
                && p.y >= ws.min[1]
                && p.y <= ws.max[1]
                && (p.z - ws.table_z).abs() < 0.03
        })
        .collect();
    let plane = ransac_plane(
        &near_table,
        cfg.ransac_iterations,
        cfg.ransac_threshold,
        cfg.ransac_seed,
    );
    let height = |p: &Point3<f64>| match &plane {
        Some(pl) => pl.distance(p),
        None => p.z - ws.table_z,
    };
    let m = cfg.wall_margin;
    let mut workspace = vec![false; n];
    let mut candidate = vec![false; n];
    for i in 0..n {
        let Some(p) = cloud.points[i] else { continue };
        if !usable(i) {
            continue;
        }
        let inside = p.x > ws.min[0] + m
            && p.x < ws.max[0] - m
            && p.y > ws.min[1] + m
            && p.y < ws.max[1] - m
            && p.z < ws.max[2];
        if !inside || height(&p) < 1.5 * cfg.ransac_threshold {
            workspace[i] = true;
        } else {
            candidate[i] = true;
        }
    }
    let colour = frame.color.as_deref();
    let chromas: Option<Vec<Option<[f64; 3]>>> =
        colour.map(|c| (0..n).map(|i| chroma(&c[3 * i..3 * i + 3])).collect());
    let joins = |a: usize, b: usize| -> bool {
        let (Some(pa), Some(pb)) = (cloud.points[a], cloud.points[b]) else {
            return false;
        };
        if (pa - pb).norm() > cfg.cluster_distance {
            return false;
        }
        match &chromas {
            Some(ch) => match (ch[a], ch[b]) {
                (Some(x), Some(y)) => {
                    (x[0] - y[0]).abs() + (x[1] - y[1]).abs() + (x[2] - y[2]).abs()
                        < cfg.cluster_chroma
                }
                _ => true,
            },
            None => true,
        }
    };
    let (w, h) = (cloud.width, cloud.height);
    let mut comp = vec![usize::MAX; n];
    let mut segments = Vec::new();
    let mut stack = Vec::new();
    for start in 0..n {
        if !candidate[start] || comp[start] != usize::MAX {
            continue;
        }
        let id = segments.len();
        comp[start] = id;
        stack.push(start);
        let mut pixels = Vec::new();
        while let Some(p) = stack.pop() {
            pixels.push(p);
            let (u, v) = ((p % w) as i64, (p / w) as i64);
            for dv in -1..=1i64 {
                for du in -1..=1i64 {
                    let (uu, vv) = (u + du, v + dv);
                    if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                        continue;
                    }
                    let q = uu as usize + w * vv as usize;
                    if candidate[q] && comp[q] == usize::MAX && joins(p, q) {
                        comp[q] = id;
                        stack.push(q);
                    }
                }
            }
        }
        pixels.sort_unstable();
        segments.push(pixels);
    }
    let segments = segments
        .into_iter()
        .filter(|px| px.len() >= cfg.min_segment_pixels)
        .map(|px| make_segment(frame, cloud, px))
        .collect();
    Segmentation {
        segments,
        workspace,
        plane,
    }
}
