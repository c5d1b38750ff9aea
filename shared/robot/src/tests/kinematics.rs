use crate::ik::{IkConfig, IkTarget};
use crate::rng::SplitMix64;
use crate::sda10f::START_CONFIG;
use crate::{LoadOptions, ModelSpec, RobotModel};
use nalgebra::{Isometry3, Vector6};
use std::time::Instant;

/// The default SDA10F and, when the third-party folder is present, the Panda.
pub(super) fn models() -> Vec<RobotModel> {
    let mut v = vec![RobotModel::default_sda10f()];
    if let Some(p) = super::panda_path() {
        let tree = crate::load_urdf_file(p, &LoadOptions::default()).unwrap();
        let mut spec = ModelSpec::new("panda_link0", "panda_hand_tcp");
        spec.home = Some(vec![0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
        v.push(RobotModel::new(tree, &spec).unwrap());
    }
    v
}

/// Twist (linear, angular) taking `a` to `b` over unit time, to first order.
fn twist(a: &Isometry3<f64>, b: &Isometry3<f64>) -> Vector6<f64> {
    let dp = b.translation.vector - a.translation.vector;
    let dr = (b.rotation * a.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

#[test]
fn jacobian_matches_finite_differences() {
    for m in models() {
        let mut rng = SplitMix64::new(11);
        for _ in 0..50 {
            let q = m.random_config(&mut rng);
            let j = m.jacobian(&q);
            let t0 = m.tool_pose(&q);
            let h = 1e-6;
            for i in 0..m.dof() {
                let mut qp = q.clone();
                qp[i] += h;
                let fd = twist(&t0, &m.tool_pose(&qp)) / h;
                let col = j.column(i);
                assert!(
                    (fd - col).norm() < 1e-5,
                    "joint {i}: fd {fd:?} vs jac {col:?}"
                );
            }
            // Tool pose from the full FK agrees with the chain-only FK.
            let all = m.link_poses(&q);
            let (_, tip) = m.chain_ends();
            let d = (all[tip] * m.tool_offset()).inverse() * t0;
            assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-12);
        }
    }
}

#[test]
fn ik_round_trips_random_reachable_poses() {
    for m in models() {
        let mut rng = SplitMix64::new(2024);
        let cfg = IkConfig::default();
        let (n, mut ok) = (300, 0);
        let t = Instant::now();
        let mut attempts = 0;
        for _ in 0..n {
            let q = m.random_config(&mut rng);
            let target = IkTarget::pose(m.tool_pose(&q));
            if let Ok(sol) = m.solve_ik(&target, None, &cfg) {
                let d = target.pose.inverse() * m.tool_pose(&sol.q);
                assert!(
                    d.translation.vector.norm() <= 1e-3 + 1e-12
                        && d.rotation.angle() <= 0.01 + 1e-12
                );
                assert!(m.within_limits(&sol.q, 1e-12));
                attempts += sol.attempts;
                ok += 1;
            }
        }
        let dt = t.elapsed().as_secs_f64() / n as f64;
        eprintln!(
            "IK {}: {ok}/{n} random reachable poses solved, {:.2} ms per solve, {:.2} seeds per success",
            m.tree().name,
            dt * 1e3,
            attempts as f64 / ok.max(1) as f64
        );
        assert!(
            ok as f64 >= 0.99 * n as f64,
            "{}: only {ok}/{n}",
            m.tree().name
        );
    }
}

#[test]
fn ik_with_given_seed_converges_near_it_and_free_z_works() {
    let m = RobotModel::default_sda10f();
    let cfg = IkConfig::default();
    let q0 = START_CONFIG.to_vec();
    let mut q1 = q0.clone();
    q1[0] += 0.1;
    q1[3] -= 0.1;
    let target = IkTarget::pose(m.tool_pose(&q1));
    let sol = m.solve_ik(&target, Some(&q0), &cfg).unwrap();
    assert_eq!(sol.attempts, 1);
    assert!(
        sol.q.iter().zip(&q1).all(|(a, b)| (a - b).abs() < 0.2),
        "{:?}",
        sol.q
    );
    // Free rotation about the tool z axis: a rotated target is still met.
    let rotated =
        target.pose * nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), 1.0);
    let sol = m
        .solve_ik(&IkTarget::free_z(rotated), Some(&q0), &cfg)
        .unwrap();
    let tool = m.tool_pose(&sol.q);
    let z_err = (tool.rotation * nalgebra::Vector3::z())
        .angle(&(rotated.rotation * nalgebra::Vector3::z()));
    assert!((tool.translation.vector - rotated.translation.vector).norm() < 1e-3 && z_err < 0.01);
    // Bad seed length is an error; an unreachable pose fails cleanly.
    assert!(m.solve_ik(&target, Some(&[0.0; 3]), &cfg).is_err());
    let far = IkTarget::pose(Isometry3::translation(5.0, 0.0, 1.0));
    let quick = IkConfig {
        max_attempts: 3,
        reach_check: false,
        ..cfg.clone()
    };
    assert!(matches!(
        m.solve_ik(&far, None, &quick),
        Err(crate::IkError::NoSolution { attempts: 3, .. })
    ));
    // With the reach check (the default) it is refused without a descent.
    assert!(matches!(
        m.solve_ik(&far, None, &cfg),
        Err(crate::IkError::OutOfReach { .. })
    ));
}

#[test]
fn fk_is_fast() {
    let m = RobotModel::default_sda10f();
    let mut out = vec![Isometry3::identity(); m.link_count()];
    let q = START_CONFIG;
    let n = 20000;
    let t = Instant::now();
    let mut acc = 0.0;
    for k in 0..n {
        let mut qq = q;
        qq[0] += k as f64 * 1e-6;
        m.link_poses_into(&qq, &mut out);
        acc += out[5].translation.x;
    }
    let dt = t.elapsed().as_secs_f64() / n as f64;
    eprintln!("FK all links: {:.2} µs ({acc:.1})", dt * 1e6);
}

#[test]
fn a_step_in_one_product_is_its_origin_times_its_joint_motion() {
    use crate::kinematics::motion_transform;
    use crate::model::{FkStep, Motion, Source};
    use nalgebra::{Translation3, Unit, UnitQuaternion, Vector3};
    let mut rng = SplitMix64::new(5);
    let unit = |rng: &mut SplitMix64| {
        Unit::new_normalize(Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0) + 1e-3,
        ))
    };
    for _ in 0..300 {
        let origin = Isometry3::from_parts(
            Translation3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            ),
            UnitQuaternion::from_axis_angle(&unit(&mut rng), rng.uniform(-3.2, 3.2)),
        );
        let axis = unit(&mut rng);
        let v = rng.uniform(-7.0, 7.0);
        for motion in [
            Motion::Fixed,
            Motion::Revolute(axis),
            Motion::Prismatic(axis),
        ] {
            let step = FkStep::new(1, 0, origin, motion, Source::Const(v));
            let expected = match motion_transform(&motion, v) {
                Some(m) => origin * m,
                None => origin,
            };
            let got = step.local(v);
            let p = Vector3::new(0.3, -0.2, 0.7);
            assert!(
                (got * nalgebra::Point3::from(p) - expected * nalgebra::Point3::from(p)).norm()
                    < 1e-12,
                "{motion:?} at {v}: {got} against {expected}"
            );
            assert!((got.rotation.into_inner().norm() - 1.0).abs() < 1e-12);
            assert!(got.rotation.angle_to(&expected.rotation) < 1e-12);
        }
    }
}

#[test]
fn a_warm_started_chain_of_solves_gives_the_cold_answers_bit_for_bit() {
    use crate::ik::IkWarmStart;
    for m in models() {
        let mut rng = SplitMix64::new(77);
        let cfg = IkConfig {
            max_attempts: 1,
            ..IkConfig::default()
        };
        let mut warm = IkWarmStart::default();
        let (mut chains, mut solved) = (0, 0);
        for _ in 0..40 {
            // A straight line of 1 cm steps from a random posture, each solve
            // seeded with the last solution (as Cartesian segments are).
            let q0 = m.random_config(&mut rng);
            let from = m.tool_pose(&q0);
            let dir = nalgebra::Vector3::new(rng.next_f64() - 0.5, rng.next_f64() - 0.5, 0.3);
            let dir = dir.normalize() * 0.01;
            let (mut cold_q, mut warm_q) = (q0.clone(), q0.clone());
            chains += 1;
            for k in 1..=15 {
                let mut pose = from;
                pose.translation.vector += dir * k as f64;
                let target = IkTarget::pose(pose);
                let cold = m.solve_ik(&target, Some(&cold_q), &cfg);
                let hot = m.solve_ik_warm(&target, Some(&warm_q), &cfg, &mut warm);
                assert_eq!(cold, hot, "step {k}");
                match cold {
                    Ok(s) => {
                        solved += 1;
                        cold_q = s.q.clone();
                        warm_q = s.q;
                    }
                    Err(_) => break,
                }
            }
        }
        assert!(
            solved > 10 * chains / 2,
            "{solved} solves in {chains} chains"
        );
    }
}
