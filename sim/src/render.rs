//! A ray-cast RGB-D camera.
//!
//! Every pixel's ray is cast with parry against the shapes of the scene.
//! Rays are traced in 16 × 16 pixel tiles: each tile's frustum traverses a
//! bounding-volume hierarchy (parry's [`Bvh`]) of the shapes' bounding
//! boxes once, and the tile's rays are then cast only against the shapes
//! whose boxes meet its frustum. Tiles are rendered in parallel (rayon).
//!
//! Ray directions have optical z = 1, so a ray's time of impact *is* the
//! depth along the optical axis.

use crate::scene::CameraSpec;
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy, TraversalAction};
use parry3d_f64::query::Ray;
use parry3d_f64::shape::SharedShape;
use rayon::prelude::*;
use rummage_msgs::sensor::{Depth, RgbdFrame, LABEL_NONE};

/// Side of a square tile of pixels traced together.
pub const TILE: u32 = 16;

/// One thing the camera can see.
#[derive(Clone)]
pub struct Renderable {
    /// Its geometry.
    pub shape: SharedShape,
    /// Its pose (already including any shape-local correction).
    pub iso: Isometry3<f64>,
    /// Segmentation label (see `rummage_msgs::sensor::LABEL_*`).
    pub label: u32,
    /// Flat colour.
    pub color: [u8; 3],
}

/// The robot's collision shapes at joint positions `q`, as renderables
/// with label `LABEL_ROBOT` (the simulated camera sees them; perception
/// uses the same shapes to filter the robot out of depth-only frames).
pub fn robot_renderables(
    model: &rummage_robot::RobotModel,
    q: &[f64],
    color: [u8; 3],
) -> Vec<Renderable> {
    let poses = model.link_poses(q);
    let mut out = Vec::new();
    for (i, link) in model.tree().links.iter().enumerate() {
        for c in &link.collisions {
            let (shape, local) = c.shape.to_parry();
            out.push(Renderable {
                shape,
                iso: poses[i] * c.origin * local,
                label: rummage_msgs::sensor::LABEL_ROBOT,
                color,
            });
        }
    }
    out
}

/// A rendered view.
#[derive(Clone, Debug, PartialEq)]
pub struct Rendered {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Depth along the optical axis in metres; NaN where nothing was hit within range.
    pub depth: Vec<f32>,
    /// Shaded `rgb8` colour.
    pub color: Vec<u8>,
    /// Segmentation label per pixel.
    pub labels: Vec<u32>,
}

impl Rendered {
    /// Number of pixels that show `label`.
    pub fn count_label(&self, label: u32) -> usize {
        self.labels.iter().filter(|&&l| l == label).count()
    }

    /// The view as an RGB-D frame message (depth in metres or millimetres).
    pub fn to_frame(
        &self,
        camera: &CameraSpec,
        seq: u64,
        stamp_ns: u64,
        millimetres: bool,
        segmentation: bool,
    ) -> RgbdFrame {
        let depth = if millimetres {
            Depth::Millimetres(
                self.depth
                    .iter()
                    .map(|&d| {
                        if d.is_finite() {
                            (d * 1000.0).round().clamp(1.0, u16::MAX as f32) as u16
                        } else {
                            0
                        }
                    })
                    .collect(),
            )
        } else {
            Depth::Metres(self.depth.clone())
        };
        RgbdFrame {
            camera: camera.name.clone(),
            seq,
            stamp_ns,
            intrinsics: camera.intrinsics.resized(self.width, self.height),
            camera_pose: camera.pose,
            depth,
            color: Some(self.color.clone()),
            segmentation: segmentation.then(|| self.labels.clone()),
        }
    }
}

/// The scene's shapes, indexed for ray casting.
pub struct Renderer {
    items: Vec<Renderable>,
    bvh: Bvh,
}

/// Inward-facing planes of a tile's view frustum.
struct Frustum {
    origin: Point3<f64>,
    normals: [Vector3<f64>; 4],
    forward: Vector3<f64>,
    near: f64,
    far: f64,
}

impl Frustum {
    fn intersects(&self, aabb: &Aabb) -> bool {
        let o = self.origin.coords;
        // Positive vertex (farthest along n) of the box must be on the inner side of each plane.
        let pvert = |n: &Vector3<f64>| {
            Vector3::new(
                if n.x >= 0.0 { aabb.maxs.x } else { aabb.mins.x },
                if n.y >= 0.0 { aabb.maxs.y } else { aabb.mins.y },
                if n.z >= 0.0 { aabb.maxs.z } else { aabb.mins.z },
            )
        };
        for n in &self.normals {
            if n.dot(&(pvert(n) - o)) < 0.0 {
                return false;
            }
        }
        let f = self.forward;
        if f.dot(&(pvert(&f) - o)) < self.near {
            return false;
        }
        let nf = -f;
        // Negative vertex along forward must be nearer than `far`.
        f.dot(&(pvert(&nf) - o)) <= self.far
    }
}

impl Renderer {
    /// Indexes `items`.
    pub fn new(items: Vec<Renderable>) -> Self {
        let aabbs: Vec<Aabb> = items
            .iter()
            .map(|it| it.shape.compute_aabb(&it.iso))
            .collect();
        let bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &aabbs);
        Renderer { items, bvh }
    }

    /// The indexed items.
    pub fn items(&self) -> &[Renderable] {
        &self.items
    }

    /// Nearest hit of a world ray within `max_toi`: item index, time of impact and normal.
    pub fn cast_ray(&self, ray: &Ray, max_toi: f64) -> Option<(usize, f64, Vector3<f64>)> {
        let hit = self.bvh.cast_ray(ray, max_toi, |leaf, best| {
            let it = &self.items[leaf as usize];
            it.shape.cast_ray(&it.iso, ray, best, true)
        })?;
        let it = &self.items[hit.0 as usize];
        let n = it
            .shape
            .cast_ray_and_get_normal(&it.iso, ray, max_toi, true)
            .map(|i| i.normal)
            .unwrap_or_else(Vector3::z);
        Some((hit.0 as usize, hit.1, n))
    }

    /// Renders the view of `camera` at `width × height` (the camera's
    /// intrinsics are rescaled to that size, keeping its fields of view).
    pub fn render(&self, camera: &CameraSpec, width: u32, height: u32) -> Rendered {
        let k = camera.intrinsics.resized(width, height);
        let cam = camera.pose.to_isometry();
        let rot = cam.rotation.to_rotation_matrix();
        let origin = Point3::from(cam.translation.vector);
        let (w, h) = (width as usize, height as usize);
        let mut depth = vec![f32::NAN; w * h];
        let mut color = vec![0u8; 3 * w * h];
        let mut labels = vec![LABEL_NONE; w * h];
        let rows = TILE as usize;
        let forward = rot * Vector3::z();
        // World direction through continuous image point (x, y), optical z = 1.
        let dir_at = |x: f64, y: f64| rot * Vector3::new((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);

        depth
            .par_chunks_mut(w * rows)
            .zip(color.par_chunks_mut(3 * w * rows))
            .zip(labels.par_chunks_mut(w * rows))
            .enumerate()
            .for_each(|(band, ((depth, color), labels))| {
                let v0 = band * rows;
                let v1 = (v0 + rows).min(h);
                let mut cands: Vec<u32> = Vec::with_capacity(16);
                let mut u0 = 0usize;
                while u0 < w {
                    let u1 = (u0 + rows).min(w);
                    let corners = [
                        dir_at(u0 as f64, v0 as f64),
                        dir_at(u1 as f64, v0 as f64),
                        dir_at(u1 as f64, v1 as f64),
                        dir_at(u0 as f64, v1 as f64),
                    ];
                    let centre = (corners[0] + corners[2]) * 0.5;
                    let mut normals = [Vector3::zeros(); 4];
                    for i in 0..4 {
                        let mut n = corners[i].cross(&corners[(i + 1) % 4]);
                        if n.dot(&centre) < 0.0 {
                            n = -n;
                        }
                        normals[i] = n;
                    }
                    let fr = Frustum {
                        origin,
                        normals,
                        forward,
                        near: camera.near,
                        far: camera.far,
                    };
                    cands.clear();
                    self.bvh.traverse(|node| {
                        if !fr.intersects(&node.aabb()) {
                            return TraversalAction::Prune;
                        }
                        if let Some(leaf) = node.leaf_data() {
                            cands.push(leaf);
                        }
                        TraversalAction::Continue
                    });
                    if !cands.is_empty() {
                        for v in v0..v1 {
                            for u in u0..u1 {
                                let d = dir_at(u as f64 + 0.5, v as f64 + 0.5);
                                let ray = Ray::new(origin, d);
                                let mut best = camera.far;
                                let mut hit: Option<(u32, Vector3<f64>)> = None;
                                for &c in &cands {
                                    let it = &self.items[c as usize];
                                    if let Some(i) =
                                        it.shape.cast_ray_and_get_normal(&it.iso, &ray, best, true)
                                    {
                                        if i.time_of_impact < best {
                                            best = i.time_of_impact;
                                            hit = Some((c, i.normal));
                                        }
                                    }
                                }
                                if let Some((c, n)) = hit {
                                    if best >= camera.near {
                                        let idx = (v - v0) * w + u;
                                        let it = &self.items[c as usize];
                                        depth[idx] = best as f32;
                                        labels[idx] = it.label;
                                        let shade =
                                            0.35 + 0.65 * (-n.dot(&d) / d.norm()).clamp(0.0, 1.0);
                                        for ch in 0..3 {
                                            color[3 * idx + ch] =
                                                (it.color[ch] as f64 * shade).round() as u8;
                                        }
                                    }
                                }
                            }
                        }
                    }
                    u0 = u1;
                }
            });
        Rendered {
            width,
            height,
            depth,
            color,
            labels,
        }
    }
}
