use crate::collision::{
    CheckOptions, CollisionConfig, CollisionModel, ExemptScope, Exemption, Obstacle,
};
use crate::environment::{EnvObject, Environment, HeldObject, WorkspaceBox};
use crate::rng::SplitMix64;
use crate::sda10f::{GRIPPER_MAX_OPENING, START_CONFIG};
use crate::{IkConfig, IkTarget, RobotModel};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rummage_geom::{GridSpec, Pose, Shape};
use std::sync::OnceLock;
use std::time::Instant;

fn cm() -> &'static CollisionModel {
    static CM: OnceLock<CollisionModel> = OnceLock::new();
    CM.get_or_init(|| CollisionModel::new(RobotModel::default_sda10f(), CollisionConfig::default()))
}

/// The table: top at z = 0.90 under the workspace region (and a bit beyond).
fn table() -> WorkspaceBox {
    WorkspaceBox::aabb([0.64, -0.45, 0.80], [1.15, 0.45, 0.90])
}

fn top_down_at(x: f64, y: f64, z: f64) -> Vec<f64> {
    top_down_from(x, y, z, &START_CONFIG)
}

fn top_down_from(x: f64, y: f64, z: f64, seed: &[f64]) -> Vec<f64> {
    let m = cm().model();
    let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let target = Isometry3::from_parts(nalgebra::Translation3::new(x, y, z), rot);
    m.solve_ik(&IkTarget::free_z(target), Some(seed), &IkConfig::default())
        .unwrap()
        .q
}

#[test]
fn start_configuration_is_free_of_self_collision() {
    let c = cm();
    let env = Environment::new();
    let o = CheckOptions {
        all_contacts: true,
        ..Default::default()
    };
    let fast = c.check_config(&env, &START_CONFIG, &o);
    assert!(fast.is_free(), "{:?}", fast.describe(c.model()));
    assert!(c.exact_check_config(&env, &START_CONFIG, &o).is_free());
    let mut e2 = Environment::new();
    e2.add_box(table());
    let r = c.check_config(&e2, &START_CONFIG, &o);
    assert!(
        r.is_free(),
        "start config must clear the table: {:?}",
        r.describe(c.model())
    );
    // Some pairs remain checked (the arm against the torso and pedestal).
    let m = c.model();
    let pairs = c.allowed_pairs().checked_pairs();
    let names: Vec<(&str, &str)> = pairs
        .iter()
        .map(|&(a, b)| (m.link_name(a), m.link_name(b)))
        .collect();
    eprintln!("{} self-collision pairs checked: {names:?}", pairs.len());
    assert!(names
        .iter()
        .any(|p| p.0 == "torso_link" || p.1 == "torso_link"));
    assert!(names
        .iter()
        .any(|p| *p == ("gripper_base", "base_link") || *p == ("base_link", "gripper_base")));
}

#[test]
fn configuration_in_the_table_is_caught_and_free_one_passes() {
    let c = cm();
    let mut env = Environment::new();
    let ti = env.add_box(table());
    let o = CheckOptions::default();
    let above = top_down_at(0.95, 0.0, 1.05);
    let r = c.check_config(
        &env,
        &above,
        &CheckOptions {
            all_contacts: true,
            ..Default::default()
        },
    );
    assert!(r.is_free(), "{:?}", r.describe(c.model()));
    assert!(c.exact_check_config(&env, &above, &o).is_free());
    let into = top_down_at(0.95, 0.0, 0.90);
    let fast = c.check_config(&env, &into, &o);
    assert_eq!(fast.contacts[0].obstacle, Obstacle::WorkspaceBox(ti));
    assert!(!c.exact_check_config(&env, &into, &o).is_free());
    // The motion between them is caught by both checkers; lifting is free.
    assert!(!c.check_motion(&env, &above, &into, &o).is_free());
    assert!(!c.exact_check_motion(&env, &above, &into, &o).is_free());
    let higher = top_down_from(0.95, 0.0, 1.10, &above);
    let mv = c.check_motion(
        &env,
        &above,
        &higher,
        &CheckOptions {
            all_contacts: true,
            ..Default::default()
        },
    );
    if let crate::collision::MotionCheck::Collision { t, report, .. } = &mv {
        panic!(
            "lift collides at t = {t}: {:?} ({above:?} -> {higher:?})",
            report.describe(c.model())
        );
    }
    assert!(c.exact_check_motion(&env, &above, &higher, &o).is_free());
    // Timing of the fast check.
    let n = 20000;
    let t = Instant::now();
    let mut free = 0;
    for k in 0..n {
        let mut q = above.clone();
        q[6] += (k % 100) as f64 * 1e-4;
        free += c.check_config(&env, &q, &o).is_free() as usize;
    }
    let dt = t.elapsed().as_secs_f64() / n as f64;
    eprintln!(
        "fast config check (table only, free config): {:.2} µs",
        dt * 1e6
    );
    assert_eq!(free, n);
}

#[test]
fn objects_are_reported_by_id_and_grasp_exemption_is_fingers_only() {
    let c = cm();
    let mut env = Environment::new();
    env.add_box(table());
    let q = top_down_at(0.85, 0.0, 0.95);
    let tool = c.model().tool_pose(&q);
    // An object pressed between the fingers (slightly wider than the
    // opening along the closing axis, tool y; short enough to stay below
    // the palm) and a far one.
    let grasped = Shape::Box {
        size: [0.02, GRIPPER_MAX_OPENING + 0.004, 0.05],
    };
    env.add_object(EnvObject {
        id: 7,
        shape: grasped,
        pose: tool,
    });
    let cube = Shape::Box {
        size: [0.03, 0.03, 0.05],
    };
    env.add_object(EnvObject::new(
        9,
        cube,
        &Pose::from_xyz_yaw([0.7, 0.3, 0.95], 0.0),
    ));
    let all = CheckOptions {
        all_contacts: true,
        ..Default::default()
    };
    let rep = c.check_config(&env, &q, &all);
    assert_eq!(rep.objects(), vec![7], "{:?}", rep.describe(c.model()));
    assert_eq!(c.exact_check_config(&env, &q, &all).objects(), vec![7]);
    // Exempt for the fingers: the fingers (open at 0.085 m) clear a 3 cm cube.
    let ex = CheckOptions {
        exemptions: vec![Exemption {
            object: 7,
            scope: ExemptScope::Fingers,
        }],
        ..all.clone()
    };
    assert!(
        c.check_config(&env, &q, &ex).is_free(),
        "{:?}",
        c.check_config(&env, &q, &ex).describe(c.model())
    );
    // A wide object (wider than the opening) also touches the palm: still reported.
    let mut env2 = Environment::new();
    let wide = Shape::Box {
        size: [0.03, GRIPPER_MAX_OPENING + 0.1, 0.25],
    };
    env2.add_object(EnvObject {
        id: 7,
        shape: wide,
        pose: tool * Isometry3::translation(0.0, 0.0, 0.0),
    });
    let rep = c.check_config(&env2, &q, &ex);
    assert_eq!(rep.objects(), vec![7], "palm must not be exempt");
}

#[test]
fn held_object_moves_with_the_tool() {
    let c = cm();
    let mut env = Environment::new();
    env.add_box(table());
    let held = HeldObject {
        id: 3,
        shape: Shape::Cylinder {
            radius: 0.02,
            height: 0.14,
        },
        tool_from_object: Isometry3::identity(),
    };
    let o = CheckOptions {
        held: Some(held),
        ..Default::default()
    };
    // Tool 4 cm above the table: the robot is clear, the held cylinder
    // (7 cm below the tool centre) is in the table.
    let q = top_down_at(0.85, 0.0, 0.94);
    let r = c.check_config(
        &env,
        &q,
        &CheckOptions {
            all_contacts: true,
            ..Default::default()
        },
    );
    assert!(r.is_free(), "{:?}", r.describe(c.model()));
    let rep = c.check_config(&env, &q, &o);
    assert!(
        matches!(rep.contacts[0].body, crate::collision::Body::Held(3)),
        "{:?}",
        rep
    );
    assert!(!c.exact_check_config(&env, &q, &o).is_free());
    let q_up = top_down_at(0.95, 0.0, 1.05);
    assert!(c.check_config(&env, &q_up, &o).is_free());
    assert!(c.exact_check_config(&env, &q_up, &o).is_free());
}

/// A configuration with the tool at a random position over the workspace
/// (height within `z`), its orientation near top-down, by IK from the
/// start pose; `None` when IK finds none.
fn random_reach(rng: &mut SplitMix64, z: (f64, f64)) -> Option<crate::IkSolution> {
    let target = Isometry3::from_parts(
        nalgebra::Translation3::new(
            rng.uniform(0.7, 1.04),
            rng.uniform(-0.32, 0.32),
            rng.uniform(z.0, z.1),
        ),
        UnitQuaternion::from_euler_angles(
            std::f64::consts::PI + rng.uniform(-0.6, 0.6),
            rng.uniform(-0.6, 0.6),
            rng.uniform(-3.0, 3.0),
        ),
    );
    let cfg = IkConfig {
        max_attempts: 4,
        ..Default::default()
    };
    cm().model()
        .solve_ik(&IkTarget::pose(target), Some(&START_CONFIG), &cfg)
        .ok()
}

/// Sometimes a held box, sometimes the shell of [`object_env`] exempt for
/// the fingers.
fn random_held_and_exemptions(rng: &mut SplitMix64) -> (Option<HeldObject>, Vec<Exemption>) {
    let held = (rng.next_f64() < 0.3).then(|| HeldObject {
        id: 99,
        shape: Shape::Box {
            size: [0.03, 0.03, 0.06],
        },
        tool_from_object: Isometry3::translation(0.0, 0.0, 0.02),
    });
    let exemptions = if rng.next_f64() < 0.3 {
        vec![Exemption {
            object: SHELL_ID,
            scope: ExemptScope::Fingers,
        }]
    } else {
        Vec::new()
    };
    (held, exemptions)
}

/// Random blocked voxels over the workspace (blobs), 1 cm voxels.
fn voxel_env(seed: u64) -> Environment {
    let grid = GridSpec::covering([0.67, -0.35, 0.90], [1.07, 0.35, 1.20], 0.01).unwrap();
    let mut rng = SplitMix64::new(seed);
    let centres: Vec<[f64; 4]> = (0..12)
        .map(|_| {
            [
                rng.uniform(0.67, 1.07),
                rng.uniform(-0.35, 0.35),
                rng.uniform(0.9, 1.05),
                rng.uniform(0.01, 0.04),
            ]
        })
        .collect();
    let blocked = (0..grid.len())
        .map(|i| {
            let c = grid.center(grid.ijk(i));
            centres
                .iter()
                .any(|b| (c.x - b[0]).hypot(c.y - b[1]).hypot(c.z - b[2]) < b[3])
        })
        .collect();
    let mut env = Environment::new();
    env.set_voxels(grid, blocked);
    env
}

#[test]
fn voxel_fast_check_is_never_less_conservative_than_exact() {
    let c = cm();
    let o = CheckOptions {
        skip_self: true,
        ..Default::default()
    };
    let (mut both, mut fast_only, mut free, mut exact_only) = (0, 0, 0, 0);
    let mut rng = SplitMix64::new(5);
    let mut fast_time = 0.0;
    for k in 0..12u64 {
        let env = voxel_env(k);
        for _ in 0..25 {
            // Tool positions over the grid, random orientation near top-down.
            let Some(sol) = random_reach(&mut rng, (0.93, 1.1)) else {
                continue;
            };
            let t = Instant::now();
            let fast = !c.check_config(&env, &sol.q, &o).is_free();
            fast_time += t.elapsed().as_secs_f64();
            let exact = !c.exact_check_config(&env, &sol.q, &o).is_free();
            match (fast, exact) {
                (true, true) => both += 1,
                (true, false) => fast_only += 1,
                (false, false) => free += 1,
                (false, true) => exact_only += 1,
            }
        }
    }
    let n = both + fast_only + free + exact_only;
    eprintln!(
        "voxel checks on {n} configs: both collide {both}, fast only {fast_only}, both free {free}, exact only {exact_only}; fast check {:.2} µs",
        fast_time / n as f64 * 1e6
    );
    assert_eq!(
        exact_only, 0,
        "the fast check said free where the exact check collides"
    );
    assert!(both > 10 && free > 10, "test must exercise both outcomes");
}

/// Random objects (boxes and cylinders) on the table.
fn object_env(rng: &mut SplitMix64, with_voxels: bool, seed: u64) -> Environment {
    let mut env = if with_voxels {
        voxel_env(seed)
    } else {
        Environment::new()
    };
    env.add_box(table());
    for id in 0..10 {
        let shape = if rng.next_f64() < 0.5 {
            Shape::Box {
                size: [
                    rng.uniform(0.02, 0.08),
                    rng.uniform(0.02, 0.08),
                    rng.uniform(0.03, 0.15),
                ],
            }
        } else {
            Shape::Cylinder {
                radius: rng.uniform(0.01, 0.04),
                height: rng.uniform(0.03, 0.15),
            }
        };
        let pose = Pose::from_xyz_yaw(
            [
                rng.uniform(0.7, 1.04),
                rng.uniform(-0.32, 0.32),
                0.90 + shape.height() / 2.0,
            ],
            rng.uniform(-3.0, 3.0),
        );
        env.add_object(EnvObject::new(id, shape, &pose));
    }
    // A run of 1 cm boxes sharing one id, like an own-shadow shell (the
    // checks bound such runs as a group).
    let (x0, y0) = (rng.uniform(0.7, 0.98), rng.uniform(-0.3, 0.25));
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..8 {
                let pose = Pose::from_xyz_yaw(
                    [
                        x0 + 0.01 * i as f64,
                        y0 + 0.01 * j as f64,
                        0.905 + 0.01 * k as f64,
                    ],
                    0.0,
                );
                let size = [0.01; 3];
                env.add_object(EnvObject::new(SHELL_ID, Shape::Box { size }, &pose));
            }
        }
    }
    env
}

/// Id of the run of boxes in [`object_env`].
const SHELL_ID: u32 = 77;

/// The fast checks (configurations and motions, any finger opening, with
/// and without a held object) never say free where the exact check
/// collides.
#[test]
fn fast_checks_are_conservative_at_any_finger_opening() {
    let c = cm();
    let m = c.model();
    let mut rng = SplitMix64::new(11);
    let (mut fast_free, mut exact_hit, mut motions_free) = (0, 0, 0);
    let (mut fast_s, mut n_fast) = (0.0, 0);
    for k in 0..8u64 {
        let env = object_env(&mut rng, k % 2 == 0, k);
        for _ in 0..30 {
            let Some(sol) = random_reach(&mut rng, (0.93, 1.1)) else {
                continue;
            };
            let opening = if rng.next_f64() < 0.2 {
                None
            } else {
                Some(rng.uniform(0.03, GRIPPER_MAX_OPENING))
            };
            let (held, exemptions) = random_held_and_exemptions(&mut rng);
            let o = CheckOptions {
                held,
                exemptions,
                ..Default::default()
            };
            let v = c.with_opening(opening);
            let t = Instant::now();
            let fast = v.check_config(&env, &sol.q, &o).is_free();
            fast_s += t.elapsed().as_secs_f64();
            n_fast += 1;
            let exact = v.exact_check_config(&env, &sol.q, &o).is_free();
            assert!(
                exact || !fast,
                "fast free, exact collides at {:?} opening {opening:?}: {:?}",
                sol.q,
                v.exact_check_config(&env, &sol.q, &o).describe(m)
            );
            fast_free += fast as usize;
            exact_hit += (!exact) as usize;
            // A random motion from there.
            let q1: Vec<f64> = sol
                .q
                .iter()
                .zip(m.lower_limits().iter().zip(m.upper_limits()))
                .map(|(q, (lo, hi))| (q + rng.uniform(-0.4, 0.4)).clamp(*lo, *hi))
                .collect();
            let checked = v.check_motion(&env, &sol.q, &q1, &o);
            // The boolean check is the same check without the report.
            assert_eq!(v.motion_free(&env, &sol.q, &q1, &o), checked.is_free());
            if checked.is_free() {
                motions_free += 1;
                assert!(
                    v.exact_check_motion(&env, &sol.q, &q1, &o).is_free(),
                    "fast motion free, exact collides ({:?} → {q1:?}, opening {opening:?})",
                    sol.q
                );
            }
        }
    }
    eprintln!(
        "fast free {fast_free}, exact collides {exact_hit}, free motions {motions_free}; fast check {:.2} µs",
        fast_s / n_fast as f64 * 1e6
    );
    assert!(fast_free > 10 && exact_hit > 10 && motions_free > 10 && motions_free < 200);
}

/// The fast motion check certifies the continuous motion: a motion it
/// calls free is free for the sphere model (the fast configuration check,
/// which reports a contact only where the spheres, or for two links their
/// exact shapes, touch) at every one of hundreds of configurations along
/// it, far finer than the steps it takes. Motions start in the clutter, so
/// many pass within millimetres of something.
#[test]
fn a_fast_free_motion_is_free_at_every_configuration_along_it() {
    let c = cm();
    let m = c.model();
    let mut rng = SplitMix64::new(77);
    let (mut free, mut blocked, mut grazing) = (0, 0, 0);
    clutter_cases(&mut rng, 8, 60, 25, (0.93, 1.15), |rng, env, sol| {
        // Half the motions turn one joint alone: the displacement
        // bounds are then nearly exact for the link's farthest points,
        // and a certificate stretched too far shows.
        let mut q1 = sol.q.clone();
        if rng.next_f64() < 0.5 {
            let j = (rng.next_f64() * m.dof() as f64) as usize % m.dof();
            q1[j] =
                (q1[j] + rng.uniform(-0.8, 0.8)).clamp(m.lower_limits()[j], m.upper_limits()[j]);
        } else {
            let span = if rng.next_f64() < 0.3 { 0.8 } else { 0.25 };
            for (j, q) in q1.iter_mut().enumerate() {
                *q =
                    (*q + rng.uniform(-span, span)).clamp(m.lower_limits()[j], m.upper_limits()[j]);
            }
        }
        let (o, v) = random_query(rng, None);
        if !v.motion_free(env, &sol.q, &q1, &o) {
            blocked += 1;
            return;
        }
        free += 1;
        let closest = assert_sphere_free_along(&v, env, &o, &sol.q, &q1, 400);
        grazing += (closest <= 0.005) as usize;
    });
    eprintln!("{free} free motions ({grazing} within 5 mm of something), {blocked} blocked");
    assert!(
        free > 30 && blocked > 30 && grazing > 5,
        "{free} free, {grazing} grazing, {blocked} blocked"
    );
}

#[test]
fn narrower_fingers_move_inwards_only() {
    let c = cm();
    let m = c.model();
    let q = START_CONFIG;
    let wide = m.link_poses(&q);
    let mut narrow = wide.clone();
    c.with_opening(Some(0.045)).link_poses_into(&q, &mut narrow);
    let tool = m.tool_pose(&q);
    for l in 0..m.link_count() {
        let a = tool.inverse_transform_point(&wide[l].translation.vector.into());
        let b = tool.inverse_transform_point(&narrow[l].translation.vector.into());
        if m.is_finger_link(l) {
            assert!((a.y.abs() - b.y.abs() - 0.02).abs() < 1e-9, "{a:?} {b:?}");
            assert!((a.x - b.x).abs() < 1e-9 && (a.z - b.z).abs() < 1e-9);
        } else {
            assert!((a - b).norm() < 1e-12);
        }
    }
    assert!((c.with_opening(Some(0.045)).opening() - 0.045).abs() < 1e-12);
    assert!((c.with_opening(Some(1.0)).opening() - GRIPPER_MAX_OPENING).abs() < 1e-12);
}

#[test]
fn exact_voxel_contacts_are_those_of_a_brute_force_shape_test_on_every_voxel() {
    use parry3d_f64::query::intersection_test;
    use parry3d_f64::shape::Cuboid;
    use std::collections::BTreeSet;
    let c = cm();
    let all = CheckOptions {
        skip_self: true,
        all_contacts: true,
        ..Default::default()
    };
    let mut rng = SplitMix64::new(11);
    let (mut touching, mut free) = (0, 0);
    for k in 0..6u64 {
        let env = voxel_env(100 + k);
        let v = env.voxels.as_ref().unwrap();
        let g = *v.grid();
        let cube = Cuboid::new(Vector3::repeat(g.resolution * 0.5));
        for _ in 0..8 {
            let Some(sol) = random_reach(&mut rng, (0.93, 1.1)) else {
                continue;
            };
            let got: BTreeSet<[u32; 3]> = c
                .exact_check_config(&env, &sol.q, &all)
                .contacts
                .iter()
                .filter_map(|ct| match ct.obstacle {
                    Obstacle::Voxel(ijk) => Some(ijk),
                    _ => None,
                })
                .collect();
            let shapes = c.with_opening(None).world_shapes(&sol.q);
            let want: BTreeSet<[u32; 3]> = (0..g.len())
                .filter(|&i| v.blocked()[i])
                .map(|i| g.ijk(i))
                .filter(|&ijk| {
                    let cc = g.center(ijk);
                    let at = Isometry3::translation(cc.x, cc.y, cc.z);
                    shapes
                        .iter()
                        .any(|(s, p)| intersection_test(p, s.as_ref(), &at, &cube).unwrap())
                })
                .collect();
            assert_eq!(got, want);
            if want.is_empty() {
                free += 1;
            } else {
                touching += 1;
            }
        }
    }
    assert!(touching > 5 && free > 5, "{touching} touching, {free} free");
}

#[test]
fn one_voxel_per_group_names_the_same_groups_per_body_as_every_contact() {
    use std::collections::{BTreeMap, BTreeSet};
    let c = cm();
    let mut rng = SplitMix64::new(23);
    let (mut deduped, mut cases) = (0, 0);
    for k in 0..6u64 {
        let mut env = voxel_env(200 + k);
        let v = env.voxels.take().unwrap();
        // Groups in slabs along x, so that a link meets several.
        let g = *v.grid();
        let groups: Vec<u32> = (0..g.len()).map(|i| (g.ijk(i)[0] / 7) % 4).collect();
        env.voxels = Some(v.with_groups(std::sync::Arc::new(groups.clone())));
        for _ in 0..10 {
            let Some(sol) = random_reach(&mut rng, (0.93, 1.1)) else {
                continue;
            };
            let (held, exemptions) = random_held_and_exemptions(&mut rng);
            let every = CheckOptions {
                held,
                exemptions,
                all_contacts: true,
                ..Default::default()
            };
            let one = CheckOptions {
                one_voxel_per_group: true,
                ..every.clone()
            };
            let pairs = |o: &CheckOptions| {
                let mut per: BTreeMap<String, usize> = BTreeMap::new();
                let mut rest = BTreeSet::new();
                for ct in c.exact_check_config(&env, &sol.q, o).contacts {
                    match ct.obstacle {
                        Obstacle::Voxel(ijk) => {
                            let key = format!("{:?} {}", ct.body, groups[g.linear(ijk)]);
                            *per.entry(key).or_default() += 1;
                        }
                        other => {
                            rest.insert(format!("{:?} {other:?}", ct.body));
                        }
                    }
                }
                (per, rest)
            };
            let (all_groups, all_rest) = pairs(&every);
            let (one_groups, one_rest) = pairs(&one);
            assert_eq!(
                all_groups.keys().collect::<Vec<_>>(),
                one_groups.keys().collect::<Vec<_>>()
            );
            assert!(one_groups.values().all(|&n| n == 1), "{one_groups:?}");
            assert_eq!(all_rest, one_rest);
            cases += !all_groups.is_empty() as usize;
            deduped += all_groups.values().any(|&n| n > 1) as usize;
        }
    }
    assert!(
        cases > 5 && deduped > 3,
        "{cases} cases, {deduped} with repeats"
    );
}

#[test]
fn only_the_gripper_meeting_the_scene_counts_as_the_gripper_blocked() {
    let c = cm();
    let m = c.model();
    let q = top_down_at(0.85, 0.0, 1.05);
    let mut poses = vec![Isometry3::identity(); m.link_count()];
    let view = c.with_opening(None);
    view.link_poses_into(&q, &mut poses);
    let o = CheckOptions::default();
    let cube_at = |l: &str| {
        let p = poses[m.link_index(l).unwrap()].translation.vector;
        let mut env = Environment::new();
        env.add_object(EnvObject::new(
            7,
            Shape::Box {
                size: [0.03, 0.03, 0.03],
            },
            &Pose::from_isometry(&Isometry3::translation(p.x, p.y, p.z)),
        ));
        env
    };
    // A cube at the gripper's base: blocked whatever the arm does.
    let at_gripper = cube_at("gripper_base");
    assert!(!c.exact_check_config(&at_gripper, &q, &o).is_free());
    assert!(view.exact_gripper_meets_environment(&at_gripper, &q, &o));
    // A cube at the elbow: the arm collides, the gripper does not.
    let at_elbow = cube_at("arm_right_link_3_e");
    assert!(!c.exact_check_config(&at_elbow, &q, &o).is_free());
    assert!(!view.exact_gripper_meets_environment(&at_elbow, &q, &o));
    // An object exempt for the gripper does not block it.
    let gripper_exempt = CheckOptions {
        exemptions: vec![Exemption {
            object: 7,
            scope: ExemptScope::Gripper,
        }],
        ..Default::default()
    };
    assert!(!view.exact_gripper_meets_environment(&at_gripper, &q, &gripper_exempt));
}

/// The exact motion check skips samples only where distances certify the
/// motion free: its answer (first contact, every contact) is the walk's
/// over every sample.
#[test]
fn the_exact_motion_check_answers_as_checking_every_sample() {
    let c = cm();
    let m = c.model();
    let mut rng = SplitMix64::new(21);
    let (mut free, mut hit, mut long) = (0, 0, 0);
    clutter_cases(&mut rng, 6, 40, 12, (0.95, 1.2), |rng, env, sol| {
        // Short random motions, and long ones back to the start pose.
        let q1: Vec<f64> = if rng.next_f64() < 0.4 {
            long += 1;
            START_CONFIG.to_vec()
        } else {
            sol.q
                .iter()
                .zip(m.lower_limits().iter().zip(m.upper_limits()))
                .map(|(q, (lo, hi))| (q + rng.uniform(-0.4, 0.4)).clamp(*lo, *hi))
                .collect()
        };
        let (held, mut exemptions) = random_held_and_exemptions(rng);
        // An object some bodies may touch: the walk does not let it
        // limit their steps, and never reports it for them.
        if rng.next_f64() < 0.4 {
            let scopes = [
                ExemptScope::Fingers,
                ExemptScope::Gripper,
                ExemptScope::FingersAndHeld,
                ExemptScope::All,
            ];
            exemptions.push(Exemption {
                object: (rng.next_f64() * 10.0) as u32,
                scope: scopes[(rng.next_f64() * 4.0) as usize % 4],
            });
        }
        let o = CheckOptions {
            held,
            exemptions,
            all_contacts: rng.next_f64() < 0.3,
            skip_self: rng.next_f64() < 0.2,
            ..Default::default()
        };
        let got = c.exact_check_motion(env, &sol.q, &q1, &o);
        let want = c.exact_check_motion_every_sample(env, &sol.q, &q1, &o);
        assert_eq!(got, want, "{:?} -> {q1:?}", sol.q);
        if got.is_free() {
            free += 1;
        } else {
            hit += 1;
        }
    });
    assert!(
        free > 5 && hit > 5 && long > 5,
        "{free} free, {hit} hit, {long} long"
    );
}

/// Calls `case` with `per_env` random reachable configurations (tool
/// height in `z`) in each of `envs` cluttered environments (every other one
/// with voxels; seeds from `seed`).
fn clutter_cases(
    rng: &mut SplitMix64,
    envs: u64,
    seed: u64,
    per_env: usize,
    z: (f64, f64),
    mut case: impl FnMut(&mut SplitMix64, &Environment, crate::IkSolution),
) {
    for k in 0..envs {
        let env = object_env(rng, k % 2 == 0, seed + k);
        for _ in 0..per_env {
            if let Some(sol) = random_reach(rng, z) {
                case(rng, &env, sol);
            }
        }
    }
}

/// Random query options (a held object and exemptions, all contacts with
/// probability `all_contacts` when given, self checks skipped one time in
/// five) and the model at a random finger opening.
fn random_query(
    rng: &mut SplitMix64,
    all_contacts: Option<f64>,
) -> (CheckOptions, crate::collision::GripperView<'static>) {
    let (held, exemptions) = random_held_and_exemptions(rng);
    let o = CheckOptions {
        held,
        exemptions,
        all_contacts: all_contacts.is_some_and(|p| rng.next_f64() < p),
        skip_self: rng.next_f64() < 0.2,
        ..Default::default()
    };
    let v = cm().with_opening(Some(rng.uniform(0.03, GRIPPER_MAX_OPENING)));
    (o, v)
}

/// Asserts that the fast configuration check finds `a → b` free at `n + 1`
/// evenly spaced configurations; returns how close the motion passes to
/// something (0.002 or 0.005 m when within that margin, else infinity).
fn assert_sphere_free_along(
    v: &crate::collision::GripperView<'_>,
    env: &Environment,
    o: &CheckOptions,
    a: &[f64],
    b: &[f64],
    n: usize,
) -> f64 {
    let mut closest = f64::INFINITY;
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let q: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + (y - x) * t).collect();
        let r = v.check_config(env, &q, o);
        assert!(
            r.is_free(),
            "free motion meets {:?} at t = {t} ({a:?} -> {b:?})",
            r.describe(cm().model())
        );
        for d in [0.002, 0.005] {
            if d < closest && !v.clear_by(env, &q, o, d) {
                closest = d;
            }
        }
    }
    closest
}

/// A path of `steps` short random motions from `q` (each joint by up to
/// `span`, or one joint alone), as the planner's tool lines are sampled.
fn random_path(rng: &mut SplitMix64, q: &[f64], steps: usize, span: f64) -> Vec<Vec<f64>> {
    let m = cm().model();
    let one = rng.next_f64() < 0.4;
    let j = (rng.next_f64() * m.dof() as f64) as usize % m.dof();
    let mut path = vec![q.to_vec()];
    for _ in 0..steps {
        let mut next = path[path.len() - 1].clone();
        for (i, v) in next.iter_mut().enumerate() {
            if !one || i == j {
                *v =
                    (*v + rng.uniform(-span, span)).clamp(m.lower_limits()[i], m.upper_limits()[i]);
            }
        }
        path.push(next);
    }
    path
}

/// The exact path check carries each body's certificate from one motion to
/// the next, skipping only samples those certify: it finds the first
/// contact that checking each motion in turn finds, with the same check.
#[test]
fn the_exact_path_check_answers_as_checking_each_motion() {
    let mut rng = SplitMix64::new(41);
    let (mut free, mut hit, mut later) = (0, 0, 0);
    clutter_cases(&mut rng, 6, 90, 12, (0.93, 1.15), |rng, env, sol| {
        let path = random_path(rng, &sol.q, 8, 0.06);
        let (o, v) = random_query(rng, Some(0.3));
        let want = path.windows(2).enumerate().find_map(|(i, w)| {
            let r = v.exact_check_motion(env, &w[0], &w[1], &o);
            (!r.is_free()).then_some((i, r))
        });
        let got = v.exact_check_path(env, &path, &o);
        assert_eq!(got, want, "path {path:?}");
        match got {
            None => free += 1,
            Some((i, _)) => {
                hit += 1;
                later += (i > 0) as usize;
            }
        }
    });
    assert!(
        free > 5 && hit > 5 && later > 3,
        "{free} free, {hit} hit, {later} hit after the first motion"
    );
}

/// The fast path check carries each body's certificate from one motion to
/// the next: a path it calls free is free for the sphere model at every one
/// of a hundred configurations along each of its motions.
#[test]
fn a_fast_free_path_is_free_at_every_configuration_along_it() {
    let mut rng = SplitMix64::new(43);
    let (mut free, mut blocked, mut grazing) = (0, 0, 0);
    clutter_cases(&mut rng, 8, 100, 25, (0.93, 1.15), |rng, env, sol| {
        let path = random_path(rng, &sol.q, 10, 0.05);
        let (o, v) = random_query(rng, None);
        let Some(first) = v.path_blocked_at(env, &path, &o) else {
            free += 1;
            let closest = path
                .windows(2)
                .map(|w| assert_sphere_free_along(&v, env, &o, &w[0], &w[1], 100))
                .fold(f64::INFINITY, f64::min);
            grazing += (closest <= 0.005) as usize;
            return;
        };
        blocked += 1;
        // The motions before the first one not proved free are free.
        for w in path[..=first].windows(2) {
            assert!(
                v.motion_free(env, &w[0], &w[1], &o) || {
                    // Certificates differ from the single motion's: the
                    // exact check is the judge.
                    v.exact_check_motion(env, &w[0], &w[1], &o).is_free()
                }
            );
        }
    });
    eprintln!("{free} free paths ({grazing} within 5 mm of something), {blocked} blocked");
    assert!(
        free > 30 && blocked > 30 && grazing > 5,
        "{free} free, {grazing} grazing, {blocked} blocked"
    );
}

/// The checks in a prepared environment answer as the plain ones.
#[test]
fn prepared_environments_answer_as_plain_ones() {
    use crate::collision::PreparedEnvironment;
    let c = cm();
    let mut rng = SplitMix64::new(31);
    let (mut hits, mut cases) = (0, 0);
    for k in 0..4u64 {
        let env = object_env(&mut rng, k % 2 == 0, 80 + k);
        let prepared = PreparedEnvironment::new(env.clone());
        for _ in 0..15 {
            let Some(sol) = random_reach(&mut rng, (0.93, 1.15)) else {
                continue;
            };
            let (held, exemptions) = random_held_and_exemptions(&mut rng);
            let o = CheckOptions {
                held,
                exemptions,
                all_contacts: rng.next_f64() < 0.5,
                ..Default::default()
            };
            let v = c.with_opening(Some(rng.uniform(0.03, GRIPPER_MAX_OPENING)));
            let plain = v.exact_check_config(&env, &sol.q, &o);
            assert_eq!(plain, v.exact_check_config_prepared(&prepared, &sol.q, &o));
            assert_eq!(
                v.exact_gripper_meets_environment(&env, &sol.q, &o),
                v.exact_gripper_meets_prepared(&prepared, &sol.q, &o)
            );
            cases += 1;
            hits += (!plain.is_free()) as usize;
        }
    }
    assert!(cases > 20 && hits > 5, "{cases} cases, {hits} in contact");
}

/// The distance between a point of one link and a point of another
/// changes no faster than their pair rate says (the motion checks'
/// self-collision steps rely on it; a joint that moves both turns the pair
/// rigidly and leaves the distance alone).
/// The `k`-th test motion: long (every third), short, or one joint alone
/// (its points turn about its axis: the bounds' tightest case). Short ones
/// are where the start's distances to the axes tighten the bounds most.
fn test_motion(m: &RobotModel, rng: &mut SplitMix64, k: usize) -> (Vec<f64>, Vec<f64>) {
    let q0 = m.random_config(rng);
    let span = if k % 3 == 0 { 1.0 } else { 0.05 };
    let mut q1: Vec<f64> = m
        .random_config(rng)
        .iter()
        .zip(&q0)
        .map(|(b, a)| a + (b - a) * span)
        .collect();
    if k % 3 == 2 {
        q1.clone_from(&q0);
        q1[k % m.dof()] += 0.05;
    }
    (q0, q1)
}

/// Link poses at motion times `t` and `t + h` of the motion `q0 → q1`.
fn poses_at_steps(
    view: &crate::GripperView<'_>,
    q0: &[f64],
    q1: &[f64],
    t: f64,
    h: f64,
    a: &mut [Isometry3<f64>],
    b: &mut [Isometry3<f64>],
) {
    let at = |t: f64| -> Vec<f64> { q0.iter().zip(q1).map(|(x, y)| x + (y - x) * t).collect() };
    view.link_poses_into(&at(t), a);
    view.link_poses_into(&at(t + h), b);
}

#[test]
fn links_move_relative_to_each_other_within_their_pair_rate() {
    let c = cm();
    let m = c.model();
    let pairs = c.allowed_pairs().checked_pairs();
    let mut rng = SplitMix64::new(4);
    let mut poses_a = vec![Isometry3::identity(); m.link_count()];
    let mut poses_b = vec![Isometry3::identity(); m.link_count()];
    let view = c.with_opening(None);
    let mut tightest: f64 = 0.0;
    let (mut tighter, mut pairs_seen) = (0, 0);
    for k in 0..90 {
        let (q0, q1) = test_motion(m, &mut rng, k);
        view.link_poses_into(&q0, &mut poses_a);
        let rates = c.motion_rates(&q0, &q1, &poses_a, None).pairs;
        let global = c.pair_rates(&q0, &q1);
        for (r, g) in rates.iter().zip(&global) {
            assert!(*r <= g * (1.0 + 1e-12));
            tighter += usize::from(*r < 0.9 * g);
            pairs_seen += 1;
        }
        let h = 0.01;
        for s in 0..100 {
            poses_at_steps(&view, &q0, &q1, s as f64 * h, h, &mut poses_a, &mut poses_b);
            for (k, &(a, b)) in pairs.iter().enumerate() {
                for sa in c.spheres().link_spheres(a) {
                    for sb in c.spheres().link_spheres(b) {
                        let before = poses_a[b] * sb.center - poses_a[a] * sa.center;
                        let after = poses_b[b] * sb.center - poses_b[a] * sa.center;
                        let moved = (after.norm() - before.norm()).abs();
                        assert!(
                            moved <= rates[k] * h * (1.0 + 1e-9) + 1e-12,
                            "pair {a}-{b}: moved {moved} in {h}, rate {}",
                            rates[k]
                        );
                        if rates[k] > 0.0 {
                            tightest = tightest.max(moved / (rates[k] * h));
                        }
                    }
                }
            }
        }
    }
    // The bound is not vacuous, and the start's distances tighten it.
    assert!(tightest > 0.3, "tightest {tightest}");
    assert!(
        tighter * 4 > pairs_seen,
        "{tighter} of {pairs_seen} tighter"
    );
}

/// Every link sphere and every point of a held object moves, over a
/// motion, no farther than the motion's link and held rates allow.
#[test]
fn links_and_the_held_object_move_within_their_rates() {
    let c = cm();
    let m = c.model();
    let mut rng = SplitMix64::new(9);
    let mut poses_a = vec![Isometry3::identity(); m.link_count()];
    let mut poses_b = vec![Isometry3::identity(); m.link_count()];
    let view = c.with_opening(None);
    // Held points 25 cm off the tool origin every way, the extra the rate
    // allows.
    let extra = 0.25;
    let offs: Vec<Vector3<f64>> = (0..6)
        .map(|i| {
            let mut v = Vector3::zeros();
            v[i % 3] = if i < 3 { extra } else { -extra };
            v
        })
        .collect();
    let (mut tightest, mut tighter, mut seen): (f64, usize, usize) = (0.0, 0, 0);
    for k in 0..90 {
        let (q0, q1) = test_motion(m, &mut rng, k);
        view.link_poses_into(&q0, &mut poses_a);
        let r = c.motion_rates(&q0, &q1, &poses_a, Some(extra));
        let global = c.link_rates(&q0, &q1);
        for (t, g) in r.links.iter().zip(&global) {
            assert!(*t <= g * (1.0 + 1e-12));
            tighter += usize::from(*t < 0.9 * g);
            seen += 1;
        }
        assert!(r.held <= c.tool_rate(&q0, &q1, extra) * (1.0 + 1e-12));
        let h = 0.01;
        for s in 0..100 {
            poses_at_steps(&view, &q0, &q1, s as f64 * h, h, &mut poses_a, &mut poses_b);
            for l in 0..m.link_count() {
                for sp in c.spheres().link_spheres(l) {
                    let moved = (poses_b[l] * sp.center - poses_a[l] * sp.center).norm();
                    assert!(
                        moved <= r.links[l] * h * (1.0 + 1e-9) + 1e-12,
                        "link {l}: moved {moved} in {h}, rate {}",
                        r.links[l]
                    );
                    if r.links[l] > 0.0 {
                        tightest = tightest.max(moved / (r.links[l] * h));
                    }
                }
            }
            let tip = m.chain_ends().1;
            let held = |p: &[Isometry3<f64>], o: &Vector3<f64>| {
                p[tip] * *m.tool_offset() * Point3::from(*o)
            };
            let moved = offs
                .iter()
                .map(|o| (held(&poses_b, o) - held(&poses_a, o)).norm())
                .fold(0.0, f64::max);
            assert!(
                moved <= r.held * h * (1.0 + 1e-9) + 1e-12,
                "held point moved {moved}, rate {}",
                r.held
            );
        }
    }
    assert!(tightest > 0.3, "tightest {tightest}");
    assert!(tighter * 4 > seen, "{tighter} of {seen} tighter");
}
