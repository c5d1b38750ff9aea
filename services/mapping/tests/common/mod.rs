//! Ground-truth labelled frames from the simulator (test code only).

#![allow(dead_code)]

use nalgebra::Point3;
use rummage_geom::{GridSpec, Pose};
use rummage_msgs::objects::{LabelledFrame, ObjectStatus, PerceivedObject, PerceivedObjects};
use rummage_msgs::ObjectId;
use rummage_sim::{generate, GenerateOptions, Scene, World};

/// A paper-protocol scene.
pub fn scene(n: usize, seed: u64) -> Scene {
    generate(&GenerateOptions {
        objects: n,
        seed,
        ..Default::default()
    })
    .expect("scene generates")
}

/// What a perfect perception would publish for the world's current view:
/// simulator labels as object ids, true poses (shifted by `pose_noise`
/// metres and `yaw_noise` radians, alternating in sign per object), only
/// objects that are visible or already in `previous`.
pub fn truth_frame(
    world: &World,
    seq: u64,
    pose_noise: f64,
    yaw_noise: f64,
    previous: &[ObjectId],
) -> LabelledFrame {
    let s = world.scene();
    let view = world.render(s.camera.intrinsics.width, s.camera.intrinsics.height, &[]);
    let frame = view.to_frame(&s.camera, seq, seq * 1000, false, false);
    let mut objects = Vec::new();
    for (k, (id, _shape, iso)) in world.objects().enumerate() {
        let label = rummage_msgs::sensor::LABEL_OBJECT_BASE + id.0;
        let seen = view.labels.iter().filter(|&&l| l == label).count();
        if seen == 0 && !previous.contains(&id) {
            continue;
        }
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        let mut pose = Pose::from_isometry(&iso);
        pose.position[0] += sign * pose_noise;
        pose.position[1] -= sign * pose_noise * 0.5;
        let yaw = pose.yaw() + sign * yaw_noise;
        pose = Pose::from_xyz_yaw(pose.position, yaw);
        let model = s.object(id).map(|o| o.model);
        objects.push(PerceivedObject {
            id,
            model,
            pose,
            confidence: 1.0,
            visible_fraction: 1.0,
            status: ObjectStatus::Recognised,
            points: Vec::new(),
            last_seen_seq: seq,
        });
    }
    LabelledFrame {
        frame,
        labels: view.labels.clone(),
        objects: PerceivedObjects {
            version: seq,
            frame_seq: seq,
            objects,
            discovered: Vec::new(),
        },
    }
}

/// The 9 sample points of a voxel, corners moved 0.1 mm towards the centre.
pub fn samples(grid: &GridSpec, idx: usize) -> [Point3<f64>; 9] {
    let ijk = grid.ijk(idx);
    let c = grid.center(ijk);
    let h = grid.resolution * 0.5 - 1e-4;
    let mut out = [c; 9];
    for (n, o) in out.iter_mut().take(8).enumerate() {
        let sx = if n & 1 == 0 { -h } else { h };
        let sy = if n & 2 == 0 { -h } else { h };
        let sz = if n & 4 == 0 { -h } else { h };
        *o = Point3::new(c.x + sx, c.y + sy, c.z + sz);
    }
    out
}
