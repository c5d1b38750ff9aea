//! The closed-form S-R-S solver and the IK screen built on it.

use crate::ik::{IkConfig, IkError, IkTarget};
use crate::rng::SplitMix64;
use crate::RobotModel;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn root_tip(m: &RobotModel, q: &[f64]) -> Isometry3<f64> {
    m.base_pose().inverse() * m.tip_pose(q)
}

fn close(a: &Isometry3<f64>, b: &Isometry3<f64>, tol: f64) -> bool {
    (a.translation.vector - b.translation.vector).norm() <= tol
        && a.rotation.angle_to(&b.rotation) <= tol
}

#[test]
fn the_sda10f_is_an_srs_arm_and_the_panda_is_not() {
    let m = RobotModel::default_sda10f();
    let arm = m.srs_arm().expect("the SDA10F arm is S-R-S");
    let mut rng = SplitMix64::new(3);
    for _ in 0..200 {
        let q = m.random_config(&mut rng);
        assert!(close(&arm.tip_pose(&q), &root_tip(&m, &q), 1e-9));
    }
    if let Some(p) = super::panda_path() {
        let tree = crate::load_urdf_file(p, &crate::LoadOptions::default()).unwrap();
        let spec = crate::ModelSpec::new("panda_link0", "panda_link8");
        let panda = RobotModel::new(tree, &spec).unwrap();
        // Its elbow and wrist have offsets: no closed form.
        assert!(panda.srs_arm().is_none());
    }
}

#[test]
fn every_closed_form_solution_reaches_the_target_and_one_is_the_configuration_it_came_from() {
    let m = RobotModel::default_sda10f();
    let arm = m.srs_arm().unwrap();
    let mut rng = SplitMix64::new(11);
    let mut recovered = 0;
    let mut sols: Vec<[f64; 7]> = Vec::new();
    for _ in 0..300 {
        let q = m.random_config(&mut rng);
        let target = root_tip(&m, &q);
        // The arm angle of `q` is unknown: sample finely, every solution
        // must reach the target within the limits.
        let mut best = f64::INFINITY;
        for k in 0..720 {
            sols.clear();
            let psi = -std::f64::consts::PI + k as f64 * std::f64::consts::PI / 360.0;
            arm.solutions_at(&target, psi, 0.0, &mut sols);
            for s in &sols {
                assert!(m.within_limits(s, 1e-12), "{s:?}");
                assert!(
                    close(&arm.tip_pose(s), &target, 1e-8),
                    "{s:?} misses {target:?}"
                );
                let d = s
                    .iter()
                    .zip(&q)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                best = best.min(d);
            }
        }
        if best < 0.05 {
            recovered += 1;
        }
    }
    // Near singular postures the branch through `q` moves fast with the arm
    // angle; nearly every configuration is found at half-degree steps.
    assert!(recovered >= 290, "recovered {recovered} of 300");
}

#[test]
fn the_screen_passes_every_target_the_descent_solves() {
    let m = RobotModel::default_sda10f();
    let full = twenty_descents();
    let cfg = IkConfig::default();
    let (mut solved, mut refused) = (0, 0);
    for pose in edge_targets(7, 300) {
        let target = IkTarget::pose(pose);
        let screened = m.solve_ik(&target, Some(m.home()), &cfg);
        let refuses = matches!(screened, Err(IkError::NoArmAngle { .. }));
        if m.solve_ik(&target, Some(m.home()), &full).is_ok() {
            solved += 1;
            assert!(
                !refuses,
                "the screen refuses a target the descent solves: {pose:?}"
            );
        }
        refused += usize::from(refuses);
    }
    // Not vacuous: both kinds occur.
    assert!(
        solved > 100 && refused > 15,
        "solved {solved}, refused {refused}"
    );
}

#[test]
fn the_sweep_starts_at_the_seeds_arm_angle() {
    let m = RobotModel::default_sda10f();
    let arm = m.srs_arm().unwrap();
    let mut rng = SplitMix64::new(5);
    let mut near = 0;
    for _ in 0..300 {
        let q = m.random_config(&mut rng);
        let target = root_tip(&m, &q);
        let sw = arm.sweep(&target, 180, 0.05, 0.0, &q);
        let got = sw.nearest.expect("a reachable target has a solution");
        assert!(sw.within_slack);
        assert!(m.within_limits(&got, 1e-12));
        assert!(close(&arm.tip_pose(&got), &target, 1e-8));
        // The sample next to q's own arm angle is at most a degree away.
        let d = got
            .iter()
            .zip(&q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        near += usize::from(d < 0.2);
    }
    assert!(near >= 285, "{near} of 300 near their seed");
}

/// IK without the closed form: the seeded descent, the home configuration
/// and random restarts, twenty seeds in all.
fn twenty_descents() -> IkConfig {
    IkConfig {
        arm_angle_samples: 0,
        max_attempts: 20,
        ..IkConfig::default()
    }
}

/// Reachable poses moved by up to 10 cm and tilted by up to 0.6 rad from
/// random configurations: targets on both sides of the edge of the
/// solvable set.
fn edge_targets(seed: u64, n: usize) -> Vec<Isometry3<f64>> {
    let m = RobotModel::default_sda10f();
    let mut rng = SplitMix64::new(seed);
    let u = |r: &mut SplitMix64| r.next_f64() * 2.0 - 1.0;
    (0..n)
        .map(|_| {
            let q = m.random_config(&mut rng);
            let t = Translation3::new(0.1 * u(&mut rng), 0.1 * u(&mut rng), 0.1 * u(&mut rng));
            let r = UnitQuaternion::from_scaled_axis(Vector3::new(
                0.35 * u(&mut rng),
                0.35 * u(&mut rng),
                0.35 * u(&mut rng),
            ));
            Isometry3::from_parts(t, r) * m.tool_pose(&q)
        })
        .collect()
}

#[test]
fn the_closed_form_solves_what_twenty_descents_solve_after_a_short_seeded_one() {
    let m = RobotModel::default_sda10f();
    let full = twenty_descents();
    // The seeded descent hands over after 30 iterations; no other seeds.
    let cfg = IkConfig::default();
    assert_eq!(cfg.arm_angle_after, 30);
    let (mut both, mut only_full, mut only_closed, mut handed_over) = (0, 0, 0, 0);
    for pose in edge_targets(7, 300) {
        let target = IkTarget::pose(pose);
        let closed = m.solve_ik(&target, Some(m.home()), &cfg);
        if let Ok(s) = &closed {
            assert!(m.within_limits(&s.q, 1e-12));
            let at = m.tool_pose(&s.q);
            assert!((at.translation.vector - pose.translation.vector).norm() <= 1e-3);
            assert!(at.rotation.angle_to(&pose.rotation) <= 0.01 + 1e-9);
            assert!(s.attempts <= 2, "no seeds beyond the closed form's");
            handed_over += usize::from(s.attempts == 2);
        }
        match (
            m.solve_ik(&target, Some(m.home()), &full).is_ok(),
            closed.is_ok(),
        ) {
            (true, true) => both += 1,
            (true, false) => only_full += 1,
            (false, true) => only_closed += 1,
            (false, false) => {}
        }
    }
    assert!(
        both > 100 && handed_over > 20,
        "both {both}, from the closed form {handed_over}"
    );
    assert!(
        only_full <= both / 50,
        "twenty descents solve {only_full} targets the closed form misses (both solve {both})"
    );
    eprintln!("both {both}, only the descents {only_full}, only the closed form {only_closed}, {handed_over} from the closed form");
}

#[test]
fn a_sweep_without_a_solution_within_the_limits_offers_the_one_least_beyond_them() {
    let m = RobotModel::default_sda10f();
    let arm = m.srs_arm().unwrap();
    let slack = 0.05;
    let mut outside = 0;
    for pose in edge_targets(13, 1500) {
        let tip = m.base_pose().inverse() * pose * m.tool_offset().inverse();
        let sw = arm.sweep(&tip, 180, slack, 0.0, m.home());
        match (sw.nearest, sw.within_slack) {
            (Some(_), _) => {}
            (None, false) => assert!(sw.least_outside.is_none()),
            (None, true) => {
                outside += 1;
                let q = sw
                    .least_outside
                    .expect("a solution within the widened limits");
                assert!(m.within_limits(&q, slack + 1e-12));
                assert!(!m.within_limits(&q, 0.0));
                assert!(close(&arm.tip_pose(&q), &tip, 1e-8));
            }
        }
    }
    eprintln!("{outside} targets with solutions only beyond the limits");
    assert!(
        outside >= 6,
        "{outside} targets with solutions only beyond the limits"
    );
}

#[test]
fn ranked_solutions_reach_the_target_nearest_the_seed_first() {
    let m = RobotModel::default_sda10f();
    let arm = m.srs_arm().unwrap();
    let mut rng = SplitMix64::new(17);
    for _ in 0..50 {
        let q = m.random_config(&mut rng);
        let seed = m.random_config(&mut rng);
        let target = root_tip(&m, &q);
        let sols = arm.ranked_solutions(&target, 360, 0.0, &seed, 40);
        assert!(!sols.is_empty() && sols.len() <= 40);
        let d = |s: &[f64; 7]| -> f64 { s.iter().zip(&seed).map(|(a, b)| (a - b) * (a - b)).sum() };
        assert!(sols.windows(2).all(|w| d(&w[0]) <= d(&w[1])));
        for s in &sols {
            assert!(m.within_limits(s, 1e-12));
            assert!(close(&arm.tip_pose(s), &target, 1e-8));
        }
    }
}

#[test]
fn an_accepting_solve_offers_other_solutions_of_the_same_pose_until_one_is_accepted() {
    let m = RobotModel::default_sda10f();
    let cfg = IkConfig::default();
    let mut rng = SplitMix64::new(23);
    let mut differs = 0;
    for _ in 0..30 {
        let q = m.random_config(&mut rng);
        let target = IkTarget::pose(m.tool_pose(&q));
        let mut warm = Default::default();
        let first = m.solve_ik(&target, Some(&q), &cfg).unwrap().q;
        // Refuse the solver's own answer (and anything near it).
        let far = |a: &[f64]| a.iter().zip(&first).any(|(x, y)| (x - y).abs() > 0.2);
        let mut offers = 0;
        let got = m.solve_ik_accepting(&target, &q, &cfg, &mut warm, 16, &mut |s: &[f64]| {
            offers += 1;
            far(s)
        });
        if let Ok(got) = got {
            assert!(far(&got.q) && offers >= 2);
            let reached = m.tool_pose(&got.q);
            assert!(close(&reached, &target.pose, 1e-2), "{reached:?}");
            differs += 1;
        }
        // Refusing everything ends in `Refused`, counting the offers.
        match m.solve_ik_accepting(&target, &q, &cfg, &mut warm, 4, &mut |_: &[f64]| false) {
            Err(IkError::Refused { offered }) => assert!((2..=5).contains(&offered)),
            other => panic!("{other:?}"),
        }
    }
    // Most poses have another arm angle or branch within the limits.
    assert!(differs >= 20, "{differs} of 30");
}
