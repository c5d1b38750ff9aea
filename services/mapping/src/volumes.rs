//! Stacks of objects, from perceived poses and models.
//!
//! Object `a` rests on `b` when `a`'s bottom is within the contact gap of
//! `b`'s top and their footprints overlap; an object rests on the table
//! when its bottom is within the gap of the table top. A stack is an
//! object resting on the table and everything resting on it, transitively.
//! Objects that rest on nothing within the gap (pose-estimation error)
//! are given to the highest object below them whose footprint they
//! overlap, or else treated as resting on the table.

use rummage_geom::Shape;
use rummage_msgs::objects::{ModelLibrary, ObjectStatus, PerceivedObject};
use rummage_msgs::ObjectId;

/// Vertical extent and footprint disc of an object, as perceived.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extent {
    /// The object.
    pub id: ObjectId,
    /// Bottom height (m).
    pub bottom: f64,
    /// Top height (m).
    pub top: f64,
    /// Footprint centre (m).
    pub xy: [f64; 2],
    /// Footprint radius (m): an upper bound of the footprint's reach.
    pub radius: f64,
    /// Footprint half extents along the object's yaw axes (m) and the yaw,
    /// for boxes; `None` for discs.
    pub rect: Option<([f64; 2], f64)>,
}

impl Extent {
    /// The extent of a perceived object (model and pose, or its points).
    pub fn of(o: &PerceivedObject, library: &ModelLibrary) -> Option<Extent> {
        if o.status == ObjectStatus::Recognised {
            if let Some(m) = o.model.and_then(|id| library.get(id)) {
                let p = o.pose.position;
                let h = m.shape.height() * 0.5;
                let rect = match m.shape {
                    Shape::Box { size } => Some(([size[0] * 0.5, size[1] * 0.5], o.pose.yaw())),
                    Shape::Cylinder { .. } => None,
                };
                return Some(Extent {
                    id: o.id,
                    bottom: p[2] - h,
                    top: p[2] + h,
                    xy: [p[0], p[1]],
                    radius: m.shape.footprint_radius(),
                    rect,
                });
            }
        }
        if o.points.is_empty() {
            return None;
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in &o.points {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a] as f64);
                hi[a] = hi[a].max(p[a] as f64);
            }
        }
        let hx = 0.5 * (hi[0] - lo[0]);
        let hy = 0.5 * (hi[1] - lo[1]);
        Some(Extent {
            id: o.id,
            bottom: lo[2],
            top: hi[2],
            xy: [lo[0] + hx, lo[1] + hy],
            radius: (hx * hx + hy * hy).sqrt(),
            rect: Some(([hx, hy], 0.0)),
        })
    }

    fn contains_xy(&self, x: f64, y: f64) -> bool {
        let (dx, dy) = (x - self.xy[0], y - self.xy[1]);
        match self.rect {
            Some((h, yaw)) => {
                let (s, c) = yaw.sin_cos();
                (c * dx + s * dy).abs() <= h[0] && (-s * dx + c * dy).abs() <= h[1]
            }
            None => dx * dx + dy * dy <= self.radius * self.radius,
        }
    }

    /// Whether the footprints overlap (sampled on a 3 mm lattice over `self`).
    pub fn overlaps(&self, other: &Extent) -> bool {
        let d = ((self.xy[0] - other.xy[0]).powi(2) + (self.xy[1] - other.xy[1]).powi(2)).sqrt();
        if d > self.radius + other.radius {
            return false;
        }
        let step = 0.003;
        let n = (self.radius / step).ceil() as i64;
        (-n..=n).any(|j| {
            (-n..=n).any(|i| {
                let (x, y) = (self.xy[0] + i as f64 * step, self.xy[1] + j as f64 * step);
                self.contains_xy(x, y) && other.contains_xy(x, y)
            })
        })
    }
}

/// For every extent, the index of the extent it rests on (`None` = the table).
pub fn supports(extents: &[Extent], table_z: f64, gap: f64) -> Vec<Option<usize>> {
    extents
        .iter()
        .enumerate()
        .map(|(a, ea)| {
            let mut best: Option<(usize, f64)> = None;
            for (b, eb) in extents.iter().enumerate() {
                if a == b || eb.top > ea.bottom + gap || !ea.overlaps(eb) {
                    continue;
                }
                // `eb` lies below `ea`; prefer the nearest top.
                let dz = ea.bottom - eb.top;
                if best.is_none_or(|(_, d)| dz < d) {
                    best = Some((b, dz));
                }
            }
            if (ea.bottom - table_z).abs() <= gap {
                None
            } else {
                best.map(|(b, _)| b)
            }
        })
        .collect()
}

/// Stacks as `(base, members base first)`, in the order of `extents`.
pub fn stacks(extents: &[Extent], table_z: f64, gap: f64) -> Vec<(ObjectId, Vec<ObjectId>)> {
    let sup = supports(extents, table_z, gap);
    let mut out = Vec::new();
    for (i, e) in extents.iter().enumerate() {
        if sup[i].is_some() {
            continue;
        }
        let mut members = vec![i];
        let mut k = 0;
        while k < members.len() {
            let m = members[k];
            for (j, s) in sup.iter().enumerate() {
                if *s == Some(m) && !members.contains(&j) {
                    members.push(j);
                }
            }
            k += 1;
        }
        out.push((e.id, members.iter().map(|&m| extents[m].id).collect()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ext(id: u32, x: f64, bottom: f64, top: f64) -> Extent {
        Extent {
            id: ObjectId(id),
            bottom,
            top,
            xy: [x, 0.0],
            radius: 0.02,
            rect: None,
        }
    }

    #[test]
    fn stacks_follow_contacts() {
        let e = vec![
            ext(1, 0.8, 0.90, 0.98),
            ext(2, 0.805, 0.981, 1.04),
            ext(3, 0.9, 0.90, 1.0),
            ext(4, 0.8, 1.045, 1.1),
        ];
        let s = stacks(&e, 0.90, 0.002 + 0.008);
        assert_eq!(
            s,
            vec![
                (ObjectId(1), vec![ObjectId(1), ObjectId(2), ObjectId(4)]),
                (ObjectId(3), vec![ObjectId(3)])
            ]
        );
    }
}
