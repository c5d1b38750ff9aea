//! A single box in front of the camera: exactly which voxels are occluded,
//! and by whom, against an independent ray-geometry computation.

mod common;

use common::scene;
use nalgebra::{Point3, Vector3};
use rummage_geom::{Pose, Shape};
use rummage_mapping::{MappingConfig, OcclusionMap};
use rummage_msgs::map::VoxelState;
use rummage_msgs::objects::{LabelledFrame, ObjectStatus, PerceivedObject, PerceivedObjects};
use rummage_msgs::ObjectId;
use rummage_sim::scene::ObjectInstance;
use rummage_sim::{Scene, World};

const BOX_MIN: [f64; 3] = [0.85, -0.02, 0.90];
const BOX_MAX: [f64; 3] = [0.89, 0.02, 0.98];

fn single_box_scene() -> Scene {
    let mut s = scene(6, 0);
    s.objects.truncate(1);
    s.target = s.objects[0].id;
    s.models.retain(|m| m.id == s.objects[0].model);
    s.models[0].shape = Shape::Box {
        size: [0.04, 0.04, 0.08],
    };
    s.objects[0] = ObjectInstance {
        id: ObjectId(1),
        model: s.models[0].id,
        pose: Pose::from_xyz_yaw([0.87, 0.0, 0.94], 0.0),
        color: [255, 0, 0],
    };
    s
}

/// Ray / axis-aligned box entry time (slabs), if hit ahead.
fn slab(o: &Point3<f64>, d: &Vector3<f64>, min: [f64; 3], max: [f64; 3]) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        let inv = 1.0 / d[a];
        let (mut ta, mut tb) = ((min[a] - o[a]) * inv, (max[a] - o[a]) * inv);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    (t0 <= t1).then_some(t0)
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum Px {
    Nothing,
    Table(f64),
    Box(f64),
}

#[test]
fn single_box_occludes_exactly_the_voxels_behind_it() {
    let s = single_box_scene();
    let world = World::new(s.clone());
    let view = world.render(320, 320, &[]);
    let frame = view.to_frame(&s.camera, 1, 0, false, false);
    let lf = LabelledFrame {
        frame: frame.clone(),
        labels: view.labels.clone(),
        objects: PerceivedObjects {
            version: 1,
            frame_seq: 1,
            objects: vec![PerceivedObject {
                id: ObjectId(1),
                model: Some(s.models[0].id),
                pose: s.objects[0].pose,
                confidence: 1.0,
                visible_fraction: 1.0,
                status: ObjectStatus::Recognised,
                points: vec![],
                last_seen_seq: 1,
            }],
            discovered: vec![],
        },
    };
    let cfg = MappingConfig::default();
    let mut map = OcclusionMap::new(cfg.clone(), s.library()).unwrap();
    map.update(&lf).unwrap();
    let (states, sets) = map.states();

    // Independent image: analytic ray casts through every pixel centre.
    let k = frame.intrinsics;
    let cam = s.camera.pose.to_isometry();
    let o = Point3::from(cam.translation.vector);
    let table = &s.workspace.boxes[0];
    let tmin = [0, 1, 2].map(|a| table.center[a] - table.size[a] / 2.0);
    let tmax = [0, 1, 2].map(|a| table.center[a] + table.size[a] / 2.0);
    let (w, h) = (k.width as usize, k.height as usize);
    let px: Vec<Px> = (0..w * h)
        .map(|i| {
            let d = cam.rotation * k.ray_dir((i % w) as u32, (i / w) as u32);
            let tb = slab(&o, &d, BOX_MIN, BOX_MAX).filter(|t| *t <= s.camera.far);
            let tt = slab(&o, &d, tmin, tmax).filter(|t| *t <= s.camera.far);
            match (tb, tt) {
                (Some(b), Some(t)) if b <= t => Px::Box(b),
                (Some(b), None) => Px::Box(b),
                (_, Some(t)) => Px::Table(t),
                _ => Px::Nothing,
            }
        })
        .collect();
    // Expected classification (the documented rule: behind the box, or
    // behind a box pixel among the 8 neighbours; free when all nine samples
    // are in front; the table surface counts as seen).
    let tol = cfg.surface_tolerance;
    let g = *map.grid();
    let w2c = cam.inverse();
    let sample_state = |p: Point3<f64>| -> u8 {
        // 0 front, 1 behind box, 2 nothing known
        let pc = w2c * p;
        let Some((x, y)) = k.project(&pc) else {
            return 2;
        };
        if x < 0.0 || y < 0.0 || x >= w as f64 || y >= h as f64 {
            return 2;
        }
        let (u, v) = (x as usize, y as usize);
        let mut near_box = f64::INFINITY;
        for vv in v.saturating_sub(1)..(v + 2).min(h) {
            for uu in u.saturating_sub(1)..(u + 2).min(w) {
                if let Px::Box(t) = px[uu + w * vv] {
                    near_box = near_box.min(t);
                }
            }
        }
        if pc.z >= near_box - tol {
            return 1;
        }
        match px[u + w * v] {
            Px::Nothing => {
                if pc.z < cfg.invalid_depth_range.unwrap_or(0.0) - tol {
                    0
                } else {
                    2
                }
            }
            Px::Box(_) => 0,
            Px::Table(t) => {
                let on_table = p.z <= g.origin[2] + 1e-9;
                if pc.z <= t + tol || (on_table && pc.z <= t + cfg.support_tolerance) {
                    0
                } else {
                    2
                }
            }
        }
    };
    let (mut occluded, mut free, mut occupied) = (0, 0, 0);
    let mut mismatches = Vec::new();
    #[allow(clippy::needless_range_loop)]
    for idx in 0..g.len() {
        let ijk = g.ijk(idx);
        let c0 = g.corner(ijk);
        let r = g.resolution;
        let mut pts = vec![g.center(ijk)];
        for n in 0..8 {
            pts.push(Point3::new(
                c0.x + r * (n & 1) as f64,
                c0.y + r * ((n >> 1) & 1) as f64,
                c0.z + r * ((n >> 2) & 1) as f64,
            ));
        }
        let cls: Vec<u8> = pts.iter().map(|&p| sample_state(p)).collect();
        let centre = g.center(ijk);
        let inside = [0, 1, 2].iter().all(|&a| {
            let _ = a;
            true
        }) && [0usize, 1, 2]
            .into_iter()
            .all(|a| centre[a] > BOX_MIN[a] && centre[a] < BOX_MAX[a]);
        let expected = if inside {
            occupied += 1;
            VoxelState::Occupied(ObjectId(1))
        } else if cls.contains(&1) {
            occluded += 1;
            VoxelState::Occluded {
                direct: ObjectId(1),
                set: 0,
            }
        } else if cls.iter().all(|&c| c == 0) {
            free += 1;
            VoxelState::Free
        } else {
            VoxelState::Unknown
        };
        if states[idx] != expected {
            mismatches.push((ijk, states[idx], expected));
        }
    }
    assert!(
        mismatches.is_empty(),
        "{} mismatches: {:?}",
        mismatches.len(),
        &mismatches[..mismatches.len().min(10)]
    );
    assert_eq!(sets, vec![vec![ObjectId(1)]]);
    assert_eq!(occupied, 4 * 4 * 8);
    assert!(
        occluded > 200,
        "the box hides a volume behind it: {occluded}"
    );
    assert!(free > 60_000, "most of the workspace is seen free: {free}");
    let vols = map.volumes();
    assert_eq!(vols[0].occupied as usize, occupied);
    assert_eq!(vols[0].direct as usize, occluded);
    assert_eq!(vols[0].occluded as usize, occluded);
    let msg = map.to_message();
    assert_eq!(msg.stacks.len(), 1);
    assert_eq!(msg.stacks[0].direct as usize, occluded);
    assert_eq!(msg.expand().unwrap(), states);
    let sum = OcclusionMap::summary(&msg);
    eprintln!(
        "single box: occupied {occupied}, occluded {occluded}, free {free}, unknown {}, {} bytes",
        sum.unknown, sum.encoded_bytes
    );
    // Top-down: the box's columns and the shadow are blocked, the rest mostly free.
    let m = map.topdown_mask(&[]);
    assert!(m.get_or(20, 35, false), "box column blocked");
    assert!(m.count() < m.cells.len() / 2);
    // Ignoring the box's own voxels cannot block more; its columns stay
    // blocked by the voxels resting on its top face ("at" the surface is occluded).
    let m2 = map.topdown_mask(&[ObjectId(1)]);
    assert!(m2.count() <= m.count() && m2.get_or(20, 35, false));
}
