//! Scene generator reproducing the seed paper's protocol.
//!
//! See `shared/reference/paper-facts.md`: a table-top workspace
//! x ∈ [0.67, 1.07], y ∈ [−0.35, 0.35] at z = 0.90; cubes, walls, cylinders
//! and boxes stacked on top of earlier objects; yaw uniform in ±π; the
//! target a box in the back half, hidden behind a wall, chosen as the
//! hidden box with the most objects above it. Every scene is checked by
//! rendering: if the target is visible the attempt is discarded and the
//! next one (still a pure function of the seed) is tried.

use crate::scene::{CameraSpec, ObjectInstance, Scene, Workspace, WorkspaceBox};
use crate::world::World;
use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rummage_geom::{CameraIntrinsics, Pose, Shape};
use rummage_msgs::objects::{ObjectModel, TARGET_MODEL_NAME};
use rummage_msgs::sensor::LABEL_OBJECT_BASE;
use rummage_msgs::{ModelId, ObjectId};
use std::f64::consts::PI;

/// Generator settings.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerateOptions {
    /// Number of objects, the target included (at least 2).
    pub objects: usize,
    /// Seed: the same seed and options always give the same scene.
    pub seed: u64,
    /// Add shelf walls (left, right, back) and a ceiling.
    pub shelf: bool,
    /// Attempts before giving up.
    pub max_attempts: u32,
}

impl Default for GenerateOptions {
    fn default() -> Self {
        GenerateOptions {
            objects: 10,
            seed: 0,
            shelf: false,
            max_attempts: 200,
        }
    }
}

/// The generator could not produce a scene.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    /// Too few objects requested.
    #[error("a scene needs at least 2 objects (the target and the wall hiding it), got {0}")]
    TooFewObjects(usize),
    /// No valid scene within the attempt budget.
    #[error("no valid scene with {objects} objects after {attempts} attempts (seed {seed})")]
    Exhausted {
        /// Objects requested.
        objects: usize,
        /// Attempts made.
        attempts: u32,
        /// Seed.
        seed: u64,
    },
}

/// Height of the paper's table top (m).
pub const TABLE_Z: f64 = 0.90;

/// Centre of the simulated table top's footprint (m).
pub const TABLE_CENTER_XY: [f64; 2] = [0.895, 0.075];

/// Size of the simulated table (m): x ∈ [0.62, 1.17], y ∈ [−0.40, 0.55],
/// the paper's workspace (x ∈ [0.67, 1.07], y ∈ [−0.35, 0.35]) with 5 cm
/// in front (the robot's pedestal stands there) and on the right arm's
/// side (its elbow passes below the table top there), 10 cm behind and
/// 20 cm on the left where objects may be put down (`--place-region
/// table`; the right arm reaches most of it).
pub const TABLE_SIZE: [f64; 3] = [0.55, 0.95, 0.05];

/// The paper's workspace: the table region, 0.30 m tall, with optional shelf walls.
pub fn paper_workspace(shelf: bool) -> Workspace {
    let (min, max) = ([0.67, -0.35, TABLE_Z], [1.07, 0.35, TABLE_Z + 0.30]);
    let mut boxes = vec![WorkspaceBox {
        name: "table".into(),
        center: [TABLE_CENTER_XY[0], TABLE_CENTER_XY[1], TABLE_Z - 0.025],
        size: TABLE_SIZE,
        color: [150, 120, 90],
    }];
    if shelf {
        let t = 0.02;
        let h = max[2] - min[2];
        let wall = |name: &str, center: [f64; 3], size: [f64; 3]| WorkspaceBox {
            name: name.into(),
            center,
            size,
            color: [190, 190, 200],
        };
        boxes.push(wall(
            "left_wall",
            [0.87, max[1] + t / 2.0, min[2] + h / 2.0],
            [0.44, t, h],
        ));
        boxes.push(wall(
            "right_wall",
            [0.87, min[1] - t / 2.0, min[2] + h / 2.0],
            [0.44, t, h],
        ));
        boxes.push(wall(
            "back_wall",
            [max[0] + t / 2.0, 0.0, min[2] + h / 2.0],
            [t, 0.74, h],
        ));
        boxes.push(wall(
            "ceiling",
            [0.87, 0.0, max[2] + 0.1 + t / 2.0],
            [0.44, 0.74, t],
        ));
    }
    Workspace { min, max, boxes }
}

/// Where the default camera stands (world frame, m).
///
/// The paper's camera stood at about (0.33, −0.04, 1.25), behind and
/// above the robot's front. With this project's SDA10F placement (base at
/// (0.40, 0.265, 0.25) so that the right arm reaches the whole table) that
/// spot lies inside the robot's torso and arm, which would hide a fifth of
/// the table. The default camera therefore stands above the robot's front
/// right, where the robot at its home configuration hides none of the table
/// (`services/robot-driver/tests/camera_probe.rs` measures this), still
/// looking down at the table centre with the paper's resolution.
pub const CAMERA_EYE: [f64; 3] = [0.60, -0.50, 1.45];

/// The default camera: 320 × 320 pixels, 90° horizontal field of view,
/// looking at the table centre from [`CAMERA_EYE`].
pub fn paper_camera() -> CameraSpec {
    CameraSpec {
        name: rummage_msgs::keys::DEFAULT_CAMERA.into(),
        intrinsics: CameraIntrinsics::from_fov(320, 320, 90f64.to_radians()),
        pose: Pose::look_at_optical(CAMERA_EYE, [0.87, 0.0, 0.90]),
        near: 0.01,
        far: 1.2,
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Cube,
    Wall,
    OnTop,
    Cylinder,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Cube => "cube",
            Kind::Wall => "wall",
            Kind::OnTop => "ontop",
            Kind::Cylinder => "cylinder",
        }
    }
}

struct Placed {
    kind: Kind,
    shape: Shape,
    pose: Isometry3<f64>,
}

fn cube_shape(rng: &mut ChaCha8Rng) -> Shape {
    Shape::Box {
        size: [
            rng.random_range(0.025..=0.040),
            rng.random_range(0.025..=0.040),
            rng.random_range(0.060..=0.095),
        ],
    }
}

fn wall_shape(rng: &mut ChaCha8Rng) -> Shape {
    Shape::Box {
        size: [
            rng.random_range(0.025..=0.040),
            rng.random_range(0.100..=0.195),
            rng.random_range(0.120..=0.180),
        ],
    }
}

fn cylinder_shape(rng: &mut ChaCha8Rng) -> Shape {
    Shape::Cylinder {
        radius: rng.random_range(0.025..=0.040) / 2.0,
        height: rng.random_range(0.100..=0.145),
    }
}

/// Distinct, non-red colours for non-target objects.
const PALETTE: [[u8; 3]; 12] = [
    [60, 120, 220],
    [60, 180, 90],
    [230, 180, 40],
    [150, 90, 200],
    [40, 190, 190],
    [240, 130, 40],
    [120, 120, 120],
    [200, 100, 160],
    [100, 70, 40],
    [160, 200, 60],
    [30, 60, 140],
    [230, 230, 230],
];
/// The target's colour.
pub const TARGET_COLOR: [u8; 3] = [220, 30, 30];

/// Builds a scene from placed objects; `target` indexes `placed`.
fn assemble(placed: &[Placed], target: usize, opts: &GenerateOptions, attempt: u32) -> Scene {
    let mut models = Vec::new();
    let mut objects = Vec::new();
    for (i, p) in placed.iter().enumerate() {
        let id = i as u32 + 1;
        let is_target = i == target;
        let color = if is_target {
            TARGET_COLOR
        } else {
            PALETTE[i % PALETTE.len()]
        };
        let name = if is_target {
            TARGET_MODEL_NAME.to_string()
        } else {
            format!("{}_{id}", p.kind.name())
        };
        models.push(ObjectModel {
            id: ModelId(id),
            name,
            shape: p.shape,
            color,
        });
        objects.push(ObjectInstance {
            id: ObjectId(id),
            model: ModelId(id),
            pose: Pose::from_isometry(&p.pose),
            color,
        });
    }
    Scene {
        name: format!(
            "paper protocol: {} objects, seed {}, attempt {attempt}{}",
            opts.objects,
            opts.seed,
            if opts.shelf { ", shelf" } else { "" }
        ),
        workspace: paper_workspace(opts.shelf),
        camera: paper_camera(),
        robot_base: Pose::IDENTITY,
        models,
        objects,
        target: ObjectId(target as u32 + 1),
    }
}

/// Generates a scene of the paper's protocol.
pub fn generate(opts: &GenerateOptions) -> Result<Scene, GenerateError> {
    if opts.objects < 2 {
        return Err(GenerateError::TooFewObjects(opts.objects));
    }
    for attempt in 0..opts.max_attempts {
        let mut rng = ChaCha8Rng::seed_from_u64(
            opts.seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(attempt as u64),
        );
        let Some(placed) = place_objects(&mut rng, opts) else {
            continue;
        };
        // Probe scene with object 0 (the planned target) as target, to render and count.
        let probe = assemble(&placed, 0, opts, attempt);
        let world = World::new(probe.clone());
        if world.check_resting().is_err() {
            continue;
        }
        let cam = &probe.camera;
        let view = world.render(cam.intrinsics.width, cam.intrinsics.height, &[]);
        let mut best: Option<(usize, usize)> = None;
        for (i, p) in placed.iter().enumerate() {
            let back_half =
                p.pose.translation.x >= 0.5 * (probe.workspace.min[0] + probe.workspace.max[0]);
            let boxy = matches!(p.kind, Kind::Cube | Kind::OnTop);
            if !back_half || !boxy {
                continue;
            }
            let id = ObjectId(i as u32 + 1);
            if view.count_label(LABEL_OBJECT_BASE + id.0) > 0 {
                continue;
            }
            let above = world.count_above(id);
            if best.is_none_or(|(_, b)| above > b) {
                best = Some((i, above));
            }
        }
        if let Some((target, _)) = best {
            return Ok(assemble(&placed, target, opts, attempt));
        }
    }
    Err(GenerateError::Exhausted {
        objects: opts.objects,
        attempts: opts.max_attempts,
        seed: opts.seed,
    })
}

fn region_ok(shape: &Shape, pose: &Isometry3<f64>, ws: &Workspace) -> bool {
    let a = shape.world_aabb(pose);
    a.mins.x >= ws.min[0]
        && a.mins.y >= ws.min[1]
        && a.maxs.x <= ws.max[0]
        && a.maxs.y <= ws.max[1]
        && a.maxs.z <= ws.max[2]
}

/// Clearance kept between generated objects (m).
const GAP: f64 = 0.003;

fn clear_of(
    shape: &Shape,
    pose: &Isometry3<f64>,
    placed: &[Placed],
    except: Option<usize>,
) -> bool {
    let (s, l) = shape.to_parry();
    let iso = pose * l;
    placed.iter().enumerate().all(|(i, p)| {
        if Some(i) == except {
            return true;
        }
        let (ps, pl) = p.shape.to_parry();
        match parry3d_f64::query::distance(&iso, s.as_ref(), &(p.pose * pl), ps.as_ref()) {
            Ok(d) => d >= GAP,
            Err(_) => false,
        }
    })
}

fn on_table(shape: &Shape, x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Pose::from_xyz_yaw([x, y, TABLE_Z + shape.height() / 2.0], yaw).to_isometry()
}

fn place_objects(rng: &mut ChaCha8Rng, opts: &GenerateOptions) -> Option<Vec<Placed>> {
    let ws = paper_workspace(opts.shelf);
    let cam = paper_camera().pose.position;
    let mut placed: Vec<Placed> = Vec::with_capacity(opts.objects);
    let mid_x = 0.5 * (ws.min[0] + ws.max[0]);

    // 1. The target: a cube-like box in the back half.
    let target = cube_shape(rng);
    let r = target.footprint_radius();
    let (tx, ty) = (
        rng.random_range(mid_x + r..ws.max[0] - r),
        rng.random_range(ws.min[1] + r + 0.05..ws.max[1] - r - 0.05),
    );
    let tpose = on_table(&target, tx, ty, rng.random_range(-PI..PI));
    placed.push(Placed {
        kind: Kind::Cube,
        shape: target,
        pose: tpose,
    });

    // 2. A wall between the camera and the target.
    let wall = wall_shape(rng);
    let Shape::Box { size } = wall else {
        return None;
    };
    let dir = nalgebra::Vector2::new(tx - cam[0], ty - cam[1]).normalize();
    let back = r + size[0] / 2.0 + rng.random_range(0.01..0.03);
    let (wx, wy) = (tx - dir.x * back, ty - dir.y * back);
    let wpose = on_table(&wall, wx, wy, dir.y.atan2(dir.x));
    if !region_ok(&wall, &wpose, &ws) || !clear_of(&wall, &wpose, &placed, None) {
        return None;
    }
    placed.push(Placed {
        kind: Kind::Wall,
        shape: wall,
        pose: wpose,
    });

    // 3. The rest, drawn from {cube, wall, on-top, on-top, cylinder}.
    const KINDS: [Kind; 5] = [
        Kind::Cube,
        Kind::Wall,
        Kind::OnTop,
        Kind::OnTop,
        Kind::Cylinder,
    ];
    while placed.len() < opts.objects {
        let mut done = false;
        for _ in 0..8 {
            let kind = KINDS[rng.random_range(0..KINDS.len())];
            if let Some(p) = try_place(rng, kind, &placed, &ws) {
                placed.push(p);
                done = true;
                break;
            }
        }
        if !done {
            return None;
        }
    }
    Some(placed)
}

fn try_place(
    rng: &mut ChaCha8Rng,
    kind: Kind,
    placed: &[Placed],
    ws: &Workspace,
) -> Option<Placed> {
    for _ in 0..40 {
        let shape = match kind {
            Kind::Cube | Kind::OnTop => cube_shape(rng),
            Kind::Wall => wall_shape(rng),
            Kind::Cylinder => cylinder_shape(rng),
        };
        let yaw = rng.random_range(-PI..PI);
        let pose = if kind == Kind::OnTop {
            // Stack on an earlier object whose top is free.
            let s = rng.random_range(0..placed.len());
            let sup = &placed[s];
            let top = sup.pose.translation.z + sup.shape.height() / 2.0;
            let covered = placed.iter().any(|p| {
                let bottom = p.pose.translation.z - p.shape.height() / 2.0;
                (bottom - top).abs() < 1e-6
                    && (p.pose.translation.vector.xy() - sup.pose.translation.vector.xy()).norm()
                        < p.shape.footprint_radius() + sup.shape.footprint_radius()
            });
            if covered {
                continue;
            }
            // Centre of mass well inside the support's top face.
            let reach = match sup.shape {
                Shape::Box { size } => 0.5 * size[0].min(size[1]),
                Shape::Cylinder { radius, .. } => radius,
            } * 0.5;
            let off = nalgebra::Vector3::new(
                rng.random_range(-reach..=reach),
                rng.random_range(-reach..=reach),
                0.0,
            );
            let c = sup.pose * nalgebra::Point3::from(off);
            let pose =
                Pose::from_xyz_yaw([c.x, c.y, top + shape.height() / 2.0], yaw).to_isometry();
            if !clear_of(&shape, &pose, placed, Some(s)) {
                continue;
            }
            pose
        } else {
            let r = shape.footprint_radius();
            let x = rng.random_range(ws.min[0] + r..ws.max[0] - r);
            let y = rng.random_range(ws.min[1] + r..ws.max[1] - r);
            let pose = on_table(&shape, x, y, yaw);
            if !clear_of(&shape, &pose, placed, None) {
                continue;
            }
            pose
        };
        if region_ok(&shape, &pose, ws) {
            return Some(Placed { kind, shape, pose });
        }
    }
    None
}
