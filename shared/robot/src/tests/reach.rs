use crate::ik::{IkConfig, IkTarget};
use crate::sda10f::START_CONFIG;
use crate::RobotModel;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Tool orientation with z = `approach` and y = `closing`.
fn frame(approach: Vector3<f64>, closing: Vector3<f64>) -> UnitQuaternion<f64> {
    let z = approach.normalize();
    let y = closing.normalize();
    let x = y.cross(&z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// The workspace test points: a 5 × 5 grid over the table at heights `zs`.
fn grid_points(zs: &[f64]) -> Vec<Translation3<f64>> {
    let xs = [0.67, 0.77, 0.87, 0.97, 1.07];
    let ys = [-0.35, -0.175, 0.0, 0.175, 0.35];
    let mut out = Vec::new();
    for &x in &xs {
        for &y in &ys {
            for &z in zs {
                out.push(Translation3::new(x, y, z));
            }
        }
    }
    out
}

/// Fraction of grid points reachable with top-down and side grasps.
pub(crate) fn reachability(m: &RobotModel) -> (f64, f64, usize) {
    let cfg = IkConfig::default();
    let (mut top, mut side) = (0, 0);
    let points = grid_points(&[0.93, 1.015, 1.10]);
    for t in &points {
        // Top-down: approach −z, any rotation about the approach axis.
        let down = Isometry3::from_parts(*t, frame(-Vector3::z(), Vector3::y()));
        match m.solve_ik(&IkTarget::free_z(down), Some(&START_CONFIG), &cfg) {
            Ok(_) => top += 1,
            Err(e) if std::env::var_os("RUMMAGE_REACH_DEBUG").is_some() => {
                eprintln!("top-down {:?}: {e}", t.vector.as_slice())
            }
            Err(_) => {}
        }
        // Side: approach +x (from the −x side), fingers closing horizontally.
        let ok = [Vector3::y(), -Vector3::y()].iter().any(|c| {
            let side = Isometry3::from_parts(*t, frame(Vector3::x(), *c));
            m.solve_ik(&IkTarget::pose(side), Some(&START_CONFIG), &cfg)
                .is_ok()
        });
        if ok {
            side += 1;
        }
    }
    let n = points.len();
    (top as f64 / n as f64, side as f64 / n as f64, n)
}

#[test]
fn default_robot_reaches_the_table_workspace() {
    let m = RobotModel::default_sda10f();
    let (top, side, n) = reachability(&m);
    eprintln!(
        "reachability over {n} points: top-down {:.1} %, side {:.1} %",
        top * 100.0,
        side * 100.0
    );
    assert!(top >= 0.9 && side >= 0.97, "top-down {top}, side {side}");
}

/// Scans base positions (run with `--ignored --nocapture` to re-tune
/// [`crate::sda10f::DEFAULT_BASE_XYZ`]).
#[test]
#[ignore]
fn scan_base_positions() {
    for x in [0.35, 0.4, 0.45] {
        for y in [0.265] {
            for z in [0.2, 0.25, 0.3] {
                let m = RobotModel::sda10f_with_base(Isometry3::translation(x, y, z)).unwrap();
                let (top, side, _) = reachability(&m);
                eprintln!(
                    "base ({x:.2}, {y:.2}, {z:.2}): top {:.1} % side {:.1} %",
                    top * 100.0,
                    side * 100.0
                );
            }
        }
    }
}

/// Fraction of grid points with a **collision-free** grasp posture (no
/// self-collision, clear of the table): top-down (any yaw) and side
/// (approach +x), over up to `seeds` IK seeds each.
pub(crate) fn free_reachability(m: &RobotModel, seeds: usize) -> (f64, f64, usize) {
    use crate::collision::{CheckOptions, CollisionConfig, CollisionModel};
    use crate::environment::{Environment, WorkspaceBox};
    use crate::rng::SplitMix64;
    let cm = CollisionModel::new(m.clone(), CollisionConfig::default());
    let mut env = Environment::new();
    env.add_box(WorkspaceBox::aabb([0.62, -0.4, 0.85], [1.12, 0.4, 0.9]));
    let cfg = IkConfig::default();
    let mut rng = SplitMix64::new(7);
    let opts = CheckOptions::default();
    let free = |target: IkTarget, rng: &mut SplitMix64| {
        (0..seeds).any(|k| {
            let seed = if k == 0 {
                START_CONFIG.to_vec()
            } else {
                m.random_config(rng)
            };
            m.solve_ik(&target, Some(&seed), &cfg)
                .is_ok_and(|s| cm.exact_check_config(&env, &s.q, &opts).is_free())
        })
    };
    let (mut top, mut side) = (0, 0);
    let points = grid_points(&[0.95, 1.015, 1.10]);
    for t in &points {
        let down = Isometry3::from_parts(*t, frame(-Vector3::z(), Vector3::y()));
        if free(IkTarget::free_z(down), &mut rng) {
            top += 1;
        }
        let s = Isometry3::from_parts(*t, frame(Vector3::x(), Vector3::y()));
        if free(IkTarget::pose(s), &mut rng) {
            side += 1;
        }
    }
    let n = points.len();
    (top as f64 / n as f64, side as f64 / n as f64, n)
}

/// Scans base positions for collision-free reach (run with `--ignored
/// --nocapture`).
#[test]
#[ignore]
fn scan_base_positions_collision_free() {
    for y in [0.265, 0.2, 0.13, 0.0] {
        for x in [0.3, 0.4] {
            for z in [0.15, 0.25] {
                let m = RobotModel::sda10f_with_base(Isometry3::translation(x, y, z)).unwrap();
                let (top, side, n) = free_reachability(&m, 6);
                eprintln!(
                    "base ({x:.2}, {y:.2}, {z:.2}): collision-free top {:.1} % side {:.1} % of {n}",
                    top * 100.0,
                    side * 100.0
                );
            }
        }
    }
}
