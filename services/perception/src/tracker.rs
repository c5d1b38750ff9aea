//! The belief across frames: stable ids, association, discovery, removal.
//!
//! - A recognised detection whose place a recognised track of another
//!   model holds (one centre inside the other's model, within
//!   `association_distance`) is that object taken for a look-alike: it is
//!   associated with the track, which keeps its model and pose unless the
//!   new view sees `look_alike_margin` more of the object than its views
//!   so far.
//! - Recognised detections are associated with tracks of the same model:
//!   the nearest within `association_distance`, or, when the frame has a
//!   single detection of that model, the nearest at any distance (the
//!   object was moved by the robot: it takes the new pose).
//! - A partially seen detection whose points lie on the surface of a
//!   recognised track (90 % within 1 cm) confirms that track (occluded now,
//!   its pose kept); otherwise it is associated with the nearest partially
//!   seen track within `association_distance`.
//! - A recognised detection with no track of its model takes over the
//!   partially seen track whose points lie on its surface (90 % within
//!   1 cm): the object was seen only in part before, whole now; it keeps
//!   its id (listed as discovered). A partially seen track not seen in a
//!   frame whose points lie on an object recognised in that frame is a
//!   stale partial view of that object and is dropped.
//! - Unmatched detections become new tracks, listed in
//!   `PerceivedObjects::discovered` — unless a *missing* track of the same
//!   model exists: then that track is revived with its old id (an object
//!   the robot held out of view and put back).
//! - A track not seen in a frame is kept when its old place is hidden
//!   (something is in front of it); when at least `empty_fraction` of its
//!   silhouette is seen through (measured depth beyond the model) the old
//!   place is visibly empty and the track becomes missing: no longer
//!   published, remembered for revival.
//! - When the robot lets an object go ([`Tracker::released`], from the
//!   driver's joint state), its track (or missing record) takes the pose
//!   the trajectory put it at and is published: an object put down where
//!   the camera cannot see it stays in the belief while its place is
//!   hidden, instead of vanishing (its old place is seen empty).

use crate::config::PerceptionConfig;
use crate::fit::surface_distance;
use crate::recognise::Detection;
use crate::silhouette::render_model;
use nalgebra::Point3;
use rummage_msgs::objects::{ModelLibrary, ObjectStatus, PerceivedObject, PerceivedObjects};
use rummage_msgs::sensor::RgbdFrame;
use rummage_msgs::ObjectId;

/// The tracker's belief.
#[derive(Clone, Debug, Default)]
pub struct Tracker {
    tracks: Vec<PerceivedObject>,
    missing: Vec<PerceivedObject>,
    next_id: u32,
    version: u64,
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn position(o: &PerceivedObject) -> [f64; 3] {
    if o.status == ObjectStatus::Recognised || o.points.is_empty() {
        return o.pose.position;
    }
    let n = o.points.len() as f64;
    let mut c = [0.0; 3];
    for p in &o.points {
        for a in 0..3 {
            c[a] += p[a] as f64 / n;
        }
    }
    c
}

/// The points of a partially seen track.
fn track_points(t: &PerceivedObject) -> impl Iterator<Item = Point3<f64>> + '_ {
    t.points
        .iter()
        .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
}

/// True when at least 90 % of `points` (and at least one) lie inside the
/// shape of `model` at `pose` or within 1 cm of its surface.
fn points_on_model(
    model: Option<rummage_msgs::ModelId>,
    pose: &rummage_geom::Pose,
    points: impl Iterator<Item = Point3<f64>>,
    library: &ModelLibrary,
) -> bool {
    let Some(m) = model.and_then(|id| library.get(id)) else {
        return false;
    };
    let inv = pose.to_isometry().inverse();
    let (mut n, mut near) = (0usize, 0usize);
    for p in points {
        n += 1;
        let q = inv * p;
        if m.shape.contains_local(&q) || surface_distance(&m.shape, &q) < 0.01 {
            near += 1;
        }
    }
    n > 0 && near as f64 >= 0.9 * n as f64
}

fn to_f32(points: &[Point3<f64>]) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect()
}

impl Tracker {
    /// An empty belief.
    pub fn new() -> Self {
        Self::default()
    }

    /// The published objects.
    pub fn objects(&self) -> &[PerceivedObject] {
        &self.tracks
    }

    /// Objects no longer published (their place was seen empty), kept so a
    /// reappearing one keeps its id.
    pub fn missing(&self) -> &[PerceivedObject] {
        &self.missing
    }

    /// The robot let `object` go at `pose` (where its trajectory put it):
    /// the track, or the missing record of an object that was held out of
    /// view, takes that pose and is published, so an object put where the
    /// camera cannot see it is not lost. The next frames treat it as any
    /// track: associated when detected, kept while its place is hidden,
    /// missing when its place is seen empty. False for an unknown object.
    pub fn released(&mut self, object: ObjectId, pose: rummage_geom::Pose) -> bool {
        let tr = if let Some(k) = self.missing.iter().position(|o| o.id == object) {
            let tr = self.missing.remove(k);
            self.tracks.push(tr);
            self.tracks.last_mut()
        } else {
            self.tracks.iter_mut().find(|o| o.id == object)
        };
        let Some(tr) = tr else {
            return false;
        };
        // Points (of a partly seen object) move with it.
        let moved = pose.to_isometry() * tr.pose.to_isometry().inverse();
        for p in &mut tr.points {
            let q = moved * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            *p = [q.x as f32, q.y as f32, q.z as f32];
        }
        tr.pose = pose;
        true
    }

    fn fresh_id(&mut self) -> ObjectId {
        self.next_id += 1;
        ObjectId(self.next_id)
    }

    fn on_surface(track: &PerceivedObject, det: &Detection, library: &ModelLibrary) -> bool {
        points_on_model(
            track.model,
            &track.pose,
            det.points.iter().copied(),
            library,
        )
    }

    /// The untaken track nearest `at` for which `pick` holds.
    fn nearest_track(
        &self,
        taken: &[bool],
        at: [f64; 3],
        pick: impl Fn(&PerceivedObject) -> bool,
    ) -> Option<usize> {
        (0..self.tracks.len())
            .filter(|&t| !taken[t] && pick(&self.tracks[t]))
            .min_by(|&a, &b| {
                dist(position(&self.tracks[a]), at).total_cmp(&dist(position(&self.tracks[b]), at))
            })
    }

    /// True when the recognised `track` and the recognised detection `det`
    /// share their place: each centre within `association_distance` of
    /// the other and one inside the other's model.
    fn overlaps(
        track: &PerceivedObject,
        det: &Detection,
        library: &ModelLibrary,
        cfg: &PerceptionConfig,
    ) -> bool {
        if track.status != ObjectStatus::Recognised || det.status != ObjectStatus::Recognised {
            return false;
        }
        if dist(track.pose.position, det.pose.position) > cfg.association_distance {
            return false;
        }
        let inside =
            |model: Option<rummage_msgs::ModelId>, pose: &rummage_geom::Pose, p: [f64; 3]| {
                model.and_then(|id| library.get(id)).is_some_and(|m| {
                    let q = pose.to_isometry().inverse() * Point3::new(p[0], p[1], p[2]);
                    m.shape.contains_local(&q)
                })
            };
        inside(track.model, &track.pose, det.pose.position)
            || inside(det.model, &det.pose, track.pose.position)
    }

    /// True when the points of the partially seen `track` lie on the
    /// surface of the recognised detection `det`: the same object, seen
    /// whole now.
    fn partial_is(track: &PerceivedObject, det: &Detection, library: &ModelLibrary) -> bool {
        track.status == ObjectStatus::PartiallySeen
            && points_on_model(det.model, &det.pose, track_points(track), library)
    }

    /// Fraction of a track's silhouette through which the frame sees
    /// farther than the track's surface (its old place is empty). An
    /// invalid depth counts as seen through when the surface is nearer than
    /// `invalid_range` (the sensor would have returned it), and is ignored
    /// otherwise.
    fn seen_through(
        track: &PerceivedObject,
        frame: &RgbdFrame,
        library: &ModelLibrary,
        invalid_range: f64,
    ) -> f64 {
        let k = &frame.intrinsics;
        let samples: Vec<(usize, f32)> = match track.model.and_then(|id| library.get(id)) {
            Some(m) if track.status == ObjectStatus::Recognised => {
                render_model(&m.shape, &track.pose, k, &frame.camera_pose)
            }
            _ => {
                let w2c = frame.camera_pose.to_isometry().inverse();
                track
                    .points
                    .iter()
                    .filter_map(|p| {
                        let pc = w2c * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                        let (u, v) = k.project(&pc)?;
                        (u >= 0.0 && v >= 0.0 && u < k.width as f64 && v < k.height as f64)
                            .then(|| (u as usize + k.width as usize * v as usize, pc.z as f32))
                    })
                    .collect()
            }
        };
        let mut valid = 0usize;
        let mut through = 0usize;
        for (px, z) in samples {
            match frame.depth.metres(px) {
                Some(d) => {
                    valid += 1;
                    if d > z + 0.01 {
                        through += 1;
                    }
                }
                None if (z as f64) < invalid_range => {
                    valid += 1;
                    through += 1;
                }
                None => {}
            }
        }
        if valid == 0 {
            0.0
        } else {
            through as f64 / valid as f64
        }
    }

    /// Incorporates one frame's detections; returns the new belief and, per
    /// detection, the id it was given.
    pub fn update(
        &mut self,
        detections: &[Detection],
        frame: &RgbdFrame,
        library: &ModelLibrary,
        cfg: &PerceptionConfig,
    ) -> (PerceivedObjects, Vec<ObjectId>) {
        let seq = frame.seq;
        let mut assigned: Vec<Option<usize>> = vec![None; detections.len()];
        let mut taken = vec![false; self.tracks.len()];
        // Recognised detections, best first.
        let mut order: Vec<usize> = (0..detections.len())
            .filter(|&i| detections[i].status == ObjectStatus::Recognised)
            .collect();
        order.sort_by(|&a, &b| detections[a].cost.total_cmp(&detections[b].cost));
        // A detection of another model where a recognised track stands is
        // that object, taken for a look-alike (two solids cannot share
        // their place): it keeps its track.
        let mut look_alike = vec![false; detections.len()];
        for &i in &order {
            let d = &detections[i];
            let t = self.nearest_track(&taken, d.pose.position, |tr| {
                tr.model != d.model && Self::overlaps(tr, d, library, cfg)
            });
            if let Some(t) = t {
                assigned[i] = Some(t);
                taken[t] = true;
                look_alike[i] = true;
            }
        }
        for &i in &order {
            if assigned[i].is_some() {
                continue;
            }
            let d = &detections[i];
            let same_model = detections.iter().filter(|e| e.model == d.model).count();
            let best = self
                .tracks
                .iter()
                .enumerate()
                .filter(|(t, tr)| !taken[*t] && tr.model == d.model)
                .map(|(t, tr)| (t, dist(position(tr), d.pose.position)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((t, dd)) = best {
                if dd <= cfg.association_distance || same_model == 1 {
                    assigned[i] = Some(t);
                    taken[t] = true;
                }
            }
        }
        // Recognised detections without a track of their model: a partially
        // seen track whose points lie on the detection is that object,
        // seen whole now (it keeps its id, and is listed as discovered: its
        // identity is new).
        let mut recognised_now = Vec::new();
        for &i in &order {
            if assigned[i].is_some() {
                continue;
            }
            let d = &detections[i];
            let t = self.nearest_track(&taken, d.pose.position, |tr| {
                Self::partial_is(tr, d, library)
            });
            if let Some(t) = t {
                assigned[i] = Some(t);
                taken[t] = true;
                recognised_now.push(self.tracks[t].id);
            }
        }
        // Partially seen detections.
        for (i, d) in detections.iter().enumerate() {
            if d.status == ObjectStatus::Recognised {
                continue;
            }
            let c = d.pose.position;
            let t = self.nearest_track(&taken, c, |tr| {
                if tr.status == ObjectStatus::Recognised {
                    Self::on_surface(tr, d, library)
                } else {
                    dist(position(tr), c) <= cfg.association_distance
                }
            });
            if let Some(t) = t {
                assigned[i] = Some(t);
                taken[t] = true;
            }
        }
        // Apply associations.
        let mut ids = vec![ObjectId(0); detections.len()];
        for (i, d) in detections.iter().enumerate() {
            let Some(t) = assigned[i] else { continue };
            let tr = &mut self.tracks[t];
            ids[i] = tr.id;
            tr.last_seen_seq = seq;
            // A look-alike view replaces the track's model only when it
            // sees clearly more of the object than its views so far.
            let keep_model =
                look_alike[i] && d.visible_fraction < tr.visible_fraction + cfg.look_alike_margin;
            if keep_model {
                tr.visible_fraction = tr.visible_fraction.max(d.visible_fraction);
            } else if d.status == ObjectStatus::Recognised
                || tr.status == ObjectStatus::PartiallySeen
            {
                tr.model = d.model;
                tr.pose = d.pose;
                tr.status = d.status;
                tr.confidence = d.confidence;
                tr.visible_fraction = d.visible_fraction;
                tr.points = if d.status == ObjectStatus::PartiallySeen {
                    to_f32(&d.points)
                } else {
                    Vec::new()
                };
            } else {
                // A recognised track seen only partly: keep its pose.
                tr.visible_fraction = d.visible_fraction.min(tr.visible_fraction);
            }
        }
        // Tracks not seen: keep when hidden, drop to missing when seen
        // through; a partially seen track whose points lie on an object
        // recognised in this frame is a stale view of that object: dropped.
        let seen_whole: Vec<_> = (0..self.tracks.len())
            .filter(|&t| taken[t] && self.tracks[t].status == ObjectStatus::Recognised)
            .map(|t| (self.tracks[t].model, self.tracks[t].pose))
            .chain(
                detections
                    .iter()
                    .zip(&assigned)
                    .filter(|(d, a)| a.is_none() && d.status == ObjectStatus::Recognised)
                    .map(|(d, _)| (d.model, d.pose)),
            )
            .collect();
        let mut keep = Vec::new();
        for (t, tr) in std::mem::take(&mut self.tracks).into_iter().enumerate() {
            let range = cfg.invalid_depth_range.unwrap_or(0.0);
            let stale = tr.status == ObjectStatus::PartiallySeen
                && seen_whole
                    .iter()
                    .any(|(m, p)| points_on_model(*m, p, track_points(&tr), library));
            if !taken[t] && stale {
                continue;
            }
            if taken[t] || Self::seen_through(&tr, frame, library, range) < cfg.empty_fraction {
                keep.push(tr);
            } else if tr.status == ObjectStatus::Recognised {
                self.missing.push(tr);
            }
        }
        self.tracks = keep;
        // New detections: revive a missing track of the model, or discover.
        let mut discovered = recognised_now;
        for (i, d) in detections.iter().enumerate() {
            if assigned[i].is_some() {
                continue;
            }
            let revived = d
                .model
                .and_then(|m| self.missing.iter().position(|o| o.model == Some(m)));
            let id = match revived {
                Some(k) => self.missing.remove(k).id,
                None => {
                    let id = self.fresh_id();
                    discovered.push(id);
                    id
                }
            };
            ids[i] = id;
            self.tracks.push(PerceivedObject {
                id,
                model: d.model,
                pose: d.pose,
                confidence: d.confidence,
                visible_fraction: d.visible_fraction,
                status: d.status,
                points: if d.status == ObjectStatus::PartiallySeen {
                    to_f32(&d.points)
                } else {
                    Vec::new()
                },
                last_seen_seq: seq,
            });
        }
        self.tracks.sort_by_key(|o| o.id);
        self.version += 1;
        (
            PerceivedObjects {
                version: self.version,
                frame_seq: seq,
                objects: self.tracks.clone(),
                discovered,
            },
            ids,
        )
    }
}
