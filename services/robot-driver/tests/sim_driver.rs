//! The driver over the simulator backend.

mod common;
use common::req;
use rummage_msgs::robot::ExecuteReply;
use rummage_msgs::robot::{ExecuteOutcome, ExecuteRequest, JointTrajectory, TrajectoryPoint};
use rummage_msgs::sensor::LABEL_ROBOT;
use rummage_robot::collision::CollisionModel;
use rummage_robot::dynamics::min_jerk_samples;
use rummage_robot::RobotModel;
use rummage_robot_driver::{Driver, MapCheck, RobotBackend, SimBackend};
use rummage_scene::synthetic::paper_grid;
use rummage_scene::SceneRules;
use rummage_sim::{generate, GenerateOptions, Scene};

/// A driver of `scene` whose map pre-flight has `rules`.
fn driver_with(scene: Scene, rules: SceneRules) -> Driver<SimBackend> {
    let robot = RobotModel::default_sda10f();
    let check = MapCheck::new(
        rules,
        CollisionModel::new(robot.clone(), Default::default()),
        scene.library(),
    );
    Driver::new(SimBackend::new(scene, robot), check)
}

fn driver() -> Driver<SimBackend> {
    let scene = generate(&GenerateOptions {
        objects: 8,
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    driver_with(scene, SceneRules::default())
}

/// Gives the map pre-flight a perfect view of the world as it is now,
/// then executes `r`: these tests exercise the truth audit behind a map
/// that agrees with the truth.
fn exec(d: &mut Driver<SimBackend>, r: &ExecuteRequest) -> ExecuteReply {
    let version = d.map_check().map_version().unwrap_or(0) + 1;
    let (objects, map) = d.backend().perfect_view(paper_grid(), version);
    d.map_check_mut().observe_objects(objects);
    d.map_check_mut().observe_map(map);
    d.execute(r)
}

/// [`exec`] with perception wrong about one object: the map pre-flight
/// sees `id` at `position` (its true yaw and model).
fn exec_believing(
    d: &mut Driver<SimBackend>,
    r: &ExecuteRequest,
    id: rummage_msgs::ObjectId,
    position: [f64; 3],
) -> ExecuteReply {
    observe(d, Some((id, position)));
    d.execute(r)
}

/// Gives the map pre-flight the view of the true world (the held object
/// included, in the gripper in view of the camera), but with `moved`
/// seen at another position.
fn observe(d: &mut Driver<SimBackend>, moved: Option<(rummage_msgs::ObjectId, [f64; 3])>) {
    use rummage_scene::synthetic::{perceived_objects, voxel_map, TruthObject, PAPER_CAMERA};
    let w = d.backend().world();
    let truth: Vec<TruthObject> = w
        .objects()
        .map(|(o, shape, pose)| {
            let mut pose = rummage_geom::Pose::from_isometry(&pose);
            if let Some((_, p)) = moved.filter(|m| m.0 == o) {
                pose.position = p;
            }
            TruthObject {
                id: o,
                model: w.scene().objects.iter().find(|x| x.id == o).unwrap().model,
                shape,
                pose,
            }
        })
        .collect();
    let version = d.map_check().map_version().unwrap_or(0) + 1;
    d.map_check_mut()
        .observe_objects(perceived_objects(&truth, version));
    d.map_check_mut().observe_map(voxel_map(
        &truth,
        paper_grid(),
        PAPER_CAMERA,
        version,
        version,
    ));
}

/// Minimum-jerk rest-to-rest moves through `waypoints`, `seconds` each
/// (2 s for up to 2 rad stays within the robot's limits), and the sample
/// index of each waypoint.
fn rest_to_rest(waypoints: &[Vec<f64>], seconds: f64) -> (Vec<TrajectoryPoint>, Vec<usize>) {
    let mut out = vec![TrajectoryPoint {
        positions: waypoints[0].clone(),
        velocities: vec![],
        time_from_start_s: 0.0,
    }];
    let mut index = vec![0];
    for (w, pair) in waypoints.windows(2).enumerate() {
        for (t, q) in min_jerk_samples(&pair[0], &pair[1], seconds)
            .into_iter()
            .skip(1)
        {
            out.push(TrajectoryPoint {
                positions: q,
                velocities: vec![],
                time_from_start_s: seconds * w as f64 + t,
            });
        }
        index.push(out.len() - 1);
    }
    (out, index)
}

fn traj(d: &Driver<SimBackend>, to: &[f64], seconds: f64) -> JointTrajectory {
    let js = d.backend().joint_state();
    JointTrajectory {
        joint_names: js.names.clone(),
        points: rest_to_rest(&[js.positions.clone(), to.to_vec()], seconds).0,
        events: vec![],
    }
}

#[test]
fn frames_show_the_scene_and_validate() {
    let mut d = driver();
    let f = d.backend_mut().capture(true).unwrap();
    f.validate().unwrap();
    let seg = f.segmentation.as_ref().unwrap();
    // The table and objects are in view; the arm at home does not hide the workspace centre.
    let centre =
        seg[(f.intrinsics.height / 2 * f.intrinsics.width + f.intrinsics.width / 2) as usize];
    assert_ne!(centre, LABEL_ROBOT);
    if let Ok(dir) = std::env::var("RUMMAGE_DUMP_DIR") {
        let rgb = f.color.clone().unwrap();
        let mut ppm =
            format!("P6 {} {} 255\n", f.intrinsics.width, f.intrinsics.height).into_bytes();
        ppm.extend_from_slice(&rgb);
        std::fs::write(format!("{dir}/driver_view.ppm"), ppm).unwrap();
    }
}

#[test]
fn executes_safe_motion_refuses_unsafe_and_is_idempotent() {
    let mut d = driver();
    let home = d.backend().joint_state().positions;
    let mut small = home.clone();
    small[0] += 0.1;
    let r1 = req("a1", traj(&d, &small, 1.0));
    let r = exec(&mut d, &r1);
    assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
    assert!((d.backend().joint_state().positions[0] - small[0]).abs() < 1e-12);
    // Repeating the id returns the first result and does not move again.
    let r1 = req("a1", traj(&d, &home, 1.0));
    let again = exec(&mut d, &r1);
    assert_eq!(again, r);
    assert!((d.backend().joint_state().positions[0] - small[0]).abs() < 1e-12);
    // Too fast: refused, nothing moves.
    let mut far = small.clone();
    far[1] += 1.0;
    let r2 = req("a2", traj(&d, &far, 0.2));
    let r = exec(&mut d, &r2);
    assert!(
        matches!(r.outcome, ExecuteOutcome::Refused { ref reason } if reason.contains("faster")),
        "{:?}",
        r.outcome
    );
    assert_eq!(d.backend().joint_state().positions, small);
    assert_eq!(d.stats().refusals, 1);
    assert_eq!(d.stats().executed, 1);
}

#[test]
fn motion_into_the_table_is_refused_as_a_collision() {
    // Without the table among the map pre-flight's static boxes the
    // truth audit refuses it; with it, the map pre-flight already does.
    // Nothing on the table but the target, in its far corner: only the
    // table is in the way.
    let scene = |_: ()| {
        let mut s = generate(&GenerateOptions {
            objects: 2,
            seed: 1,
            ..Default::default()
        })
        .unwrap();
        let target = s.target;
        s.objects.retain(|o| o.id == target);
        s.objects[0].pose = rummage_geom::Pose::from_xyz_yaw([1.05, 0.33, 0.95], 0.0);
        s
    };
    let no_table = SceneRules {
        static_boxes: vec![],
        ..Default::default()
    };
    let mut d = driver_with(scene(()), no_table);
    let robot = RobotModel::default_sda10f();
    // IK to a tool pose 5 cm inside the table top.
    let start = d.backend().joint_state().positions;
    let target = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(0.85, 0.0, 0.85),
        nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
    );
    let q = robot
        .solve_ik(
            &rummage_robot::ik::IkTarget::pose(target),
            Some(&start),
            &Default::default(),
        )
        .expect("reachable below the table top");
    let into_table = req("into-table", traj(&d, &q.q, 20.0));
    let r = exec(&mut d, &into_table);
    match r.outcome {
        ExecuteOutcome::Refused { ref reason } => assert!(reason.contains("collide"), "{reason}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(d.backend().joint_state().positions, start);
    assert_eq!(d.stats().collisions, 1, "{:?}", r.outcome);
    assert_eq!(d.stats().map_refusals, 0);
    let mut d = driver_with(scene(()), SceneRules::default());
    let r = exec(&mut d, &into_table);
    match r.outcome {
        ExecuteOutcome::Refused { reason } => {
            assert!(reason.contains("map pre-flight"), "{reason}")
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(d.stats().map_refusals, 1);
    assert_eq!(d.stats().collisions, 0);
}

/// Pick-and-place trials on a table with one 3 × 3 × 6.5 cm box at
/// (0.90, 0.0): top-down grasps, the fingers closing along world y.
mod pick_and_place {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use rummage_msgs::robot::{GripperAction, GripperEvent};
    use rummage_msgs::ObjectId;

    const HEIGHT: f64 = 0.065;
    const TABLE: f64 = 0.90;

    fn one_box() -> Driver<SimBackend> {
        let mut scene = generate(&GenerateOptions {
            objects: 2,
            seed: 3,
            ..Default::default()
        })
        .unwrap();
        let target = scene.target;
        scene.objects.retain(|o| o.id == target);
        let model = scene.objects[0].model;
        for m in &mut scene.models {
            if m.id == model {
                m.shape = rummage_geom::Shape::Box {
                    size: [0.03, 0.03, HEIGHT],
                };
            }
        }
        scene.objects[0].pose =
            rummage_geom::Pose::from_xyz_yaw([0.90, 0.0, TABLE + HEIGHT / 2.0], 0.0);
        driver_with(scene, SceneRules::default())
    }

    /// The tool pointing down with its grasp centre at `(x, y, z)`.
    fn down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        )
    }

    /// A trajectory through the tool poses `via` (IK seeded by the previous
    /// waypoint; from one pose to the next in straight steps of at most
    /// 1 cm, as a planner's Cartesian segments), 2 s rest to rest per
    /// step, with an attach at `attach` and a detach at `detach` (indices
    /// into `via` counted from 1, the start being 0).
    fn through(
        d: &Driver<SimBackend>,
        via: &[Isometry3<f64>],
        attach: Option<(usize, Isometry3<f64>)>,
        detach: Option<usize>,
    ) -> JointTrajectory {
        let robot = RobotModel::default_sda10f();
        let js = d.backend().joint_state();
        let mut qs = vec![js.positions.clone()];
        // Index into `qs` of each of `via`'s poses (the start first).
        let mut at = vec![0];
        for (n, p) in via.iter().enumerate() {
            let steps = match n {
                0 => 1,
                _ => ((p.translation.vector - via[n - 1].translation.vector).norm() / 0.01)
                    .ceil()
                    .max(1.0) as usize,
            };
            for k in 1..=steps {
                let goal = match n {
                    0 => *p,
                    _ => Isometry3::from_parts(
                        (via[n - 1].translation.vector
                            + (p.translation.vector - via[n - 1].translation.vector)
                                * (k as f64 / steps as f64))
                            .into(),
                        p.rotation,
                    ),
                };
                let seed = qs.last().unwrap().clone();
                let s = robot
                    .solve_ik(
                        &rummage_robot::ik::IkTarget::pose(goal),
                        Some(&seed),
                        &Default::default(),
                    )
                    .expect("reachable");
                qs.push(s.q);
            }
            at.push(qs.len() - 1);
        }
        let (points, index) = rest_to_rest(&qs, 2.0);
        let index: Vec<usize> = at.iter().map(|&i| index[i]).collect();
        let mut events = Vec::new();
        if let Some((at, tool_to_object)) = attach {
            events.push(GripperEvent {
                at_point: index[at] as u32,
                action: GripperAction::Attach {
                    object: ObjectId(1),
                    tool_to_object: rummage_geom::Pose::from_isometry(&tool_to_object),
                },
            });
        }
        if let Some(at) = detach {
            events.push(GripperEvent {
                at_point: index[at] as u32,
                action: GripperAction::Detach {
                    object: ObjectId(1),
                },
            });
        }
        JointTrajectory {
            joint_names: js.names,
            points,
            events,
        }
    }

    /// Picks the box with its grasp centre `off` from the box's centre.
    fn pick(d: &mut Driver<SimBackend>, off: [f64; 3]) -> rummage_msgs::robot::ExecuteReply {
        let c = [0.90 + off[0], off[1], TABLE + HEIGHT / 2.0 + off[2]];
        let grasp = down(c[0], c[1], c[2]);
        // The planner's belief: the box at the grasp centre.
        let t = through(
            d,
            &[
                down(0.90, 0.0, TABLE + 0.35),
                down(c[0], c[1], c[2] + 0.12),
                grasp,
                down(c[0], c[1], c[2] + 0.12),
            ],
            Some((3, grasp.inverse() * Isometry3::translation(0.90, 0.0, c[2]))),
            None,
        );
        // Perception believes the box stands where the grasp is centred.
        exec_believing(
            d,
            &req("pick", t),
            ObjectId(1),
            [c[0], c[1], TABLE + HEIGHT / 2.0],
        )
    }

    /// Puts the held box down with its bottom `dz` above the table at (x, y).
    fn put(
        d: &mut Driver<SimBackend>,
        x: f64,
        y: f64,
        dz: f64,
    ) -> rummage_msgs::robot::ExecuteReply {
        let z = TABLE + HEIGHT / 2.0 + dz;
        let t = through(
            d,
            &[down(x, y, z + 0.12), down(x, y, z), down(x, y, z + 0.12)],
            None,
            Some(2),
        );
        exec(d, &req(&format!("put {x} {y} {dz}"), t))
    }

    fn refused(r: &rummage_msgs::robot::ExecuteReply) -> String {
        match &r.outcome {
            ExecuteOutcome::Refused { reason } => reason.clone(),
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    #[test]
    fn a_centred_grasp_and_a_put_down_on_the_table_execute() {
        let mut d = one_box();
        let r = pick(&mut d, [0.0; 3]);
        assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
        assert_eq!(d.backend().joint_state().held, Some(ObjectId(1)));
        let r = put(&mut d, 0.90, 0.15, 0.0005);
        assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
        let p = d.backend().world().pose(ObjectId(1)).unwrap();
        assert!((p.translation.y - 0.15).abs() < 1e-3, "{p}");
        assert!((p.translation.z - (TABLE + HEIGHT / 2.0)).abs() < 1e-9);
        assert_eq!(d.stats().refusals, 0);
        // The map the put-down was checked against does not show the box
        // where it now stands: a motion planned against it is refused.
        let before_release = d.map_check().map_version().unwrap();
        let mut to = d.backend().joint_state().positions;
        to[0] += 0.05;
        let mut r = req("after the release", traj(&d, &to, 1.0));
        r.map_version = before_release;
        let why = refused(&d.execute(&r));
        assert!(why.contains("predates the last release"), "{why}");
        // A map seen after the release does.
        assert_eq!(
            exec(&mut d, &req("with a new map", r.trajectory)).outcome,
            ExecuteOutcome::Executed
        );
    }

    #[test]
    fn a_grasp_2_cm_off_the_object_is_refused_before_moving() {
        for off in [[0.02, 0.0, 0.0], [0.0, 0.02, 0.0]] {
            let mut d = one_box();
            let start = d.backend().joint_state().positions;
            let why = refused(&pick(&mut d, off));
            assert!(why.contains("enclose"), "{off:?}: {why}");
            assert_eq!(d.backend().joint_state().positions, start);
            assert_eq!(d.backend().joint_state().held, None);
        }
    }

    #[test]
    fn a_fingertip_grasp_holds_with_enough_pad_on_the_object() {
        use rummage_robot::sda10f::{FINGER_REACH, MIN_PAD_OVERLAP};
        // The grasp centre above the top face: the pads overlap the box's
        // sides by `FINGER_REACH - above`.
        let above = FINGER_REACH - 0.010;
        let mut d = one_box();
        let r = pick(&mut d, [0.0, 0.0, HEIGHT / 2.0 + above]);
        assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
        assert_eq!(d.backend().joint_state().held, Some(ObjectId(1)));
        // Less pad than `MIN_PAD_OVERLAP` on it holds nothing.
        let above = FINGER_REACH - MIN_PAD_OVERLAP + 0.003;
        let mut d = one_box();
        let why = refused(&pick(&mut d, [0.0, 0.0, HEIGHT / 2.0 + above]));
        assert!(why.contains("enclose"), "{why}");
        assert_eq!(d.backend().joint_state().held, None);
    }

    #[test]
    fn a_release_5_mm_into_or_above_the_table_is_a_collision() {
        for dz in [-0.005, 0.005] {
            let mut d = one_box();
            assert_eq!(pick(&mut d, [0.0; 3]).outcome, ExecuteOutcome::Executed);
            let before = d.backend().joint_state().positions;
            let why = refused(&put(&mut d, 0.90, 0.15, dz));
            assert!(why.contains("collide"), "{dz}: {why}");
            assert_eq!(d.stats().collisions, 1, "{dz}: {why}");
            assert_eq!(d.backend().joint_state().positions, before);
            assert_eq!(d.backend().joint_state().held, Some(ObjectId(1)));
        }
    }

    #[test]
    fn a_put_down_off_the_table_is_refused_before_moving() {
        let mut d = one_box();
        assert_eq!(pick(&mut d, [0.0; 3]).outcome, ExecuteOutcome::Executed);
        let before = d.backend().joint_state().positions;
        // Half a centimetre over the table's edge (y ≥ −0.40).
        let why = refused(&put(&mut d, 0.80, -0.39, 0.0005));
        assert!(
            why.contains("put-down") && why.contains("table top"),
            "{why}"
        );
        assert_eq!(d.backend().joint_state().positions, before);
        assert_eq!(d.stats().collisions, 0);
    }

    #[test]
    fn a_put_down_on_the_table_beside_the_workspace_executes() {
        let mut d = one_box();
        assert_eq!(pick(&mut d, [0.0; 3]).outcome, ExecuteOutcome::Executed);
        // Past the workspace's edge (y ≤ 0.35), on the table (y ≤ 0.55).
        let r = put(&mut d, 0.90, 0.42, 0.0005);
        assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
        assert_eq!(d.backend().joint_state().held, None);
    }

    /// `t` run backwards, its grasp turned into a release.
    fn reversed(t: &JointTrajectory) -> JointTrajectory {
        let total = t.duration_s();
        let n = t.points.len() as u32;
        JointTrajectory {
            joint_names: t.joint_names.clone(),
            points: t
                .points
                .iter()
                .rev()
                .map(|p| TrajectoryPoint {
                    positions: p.positions.clone(),
                    velocities: vec![],
                    time_from_start_s: total - p.time_from_start_s,
                })
                .collect(),
            events: t
                .events
                .iter()
                .map(|e| GripperEvent {
                    at_point: n - 1 - e.at_point,
                    action: GripperAction::Detach {
                        object: ObjectId(1),
                    },
                })
                .collect(),
        }
    }

    #[test]
    fn the_pick_run_backwards_puts_back_where_the_map_sees_nothing() {
        let mut d = one_box();
        let c = [0.90, 0.0, TABLE + HEIGHT / 2.0];
        let grasp = down(c[0], c[1], c[2]);
        let t = through(
            &d,
            &[
                down(0.90, 0.0, TABLE + 0.35),
                down(c[0], c[1], c[2] + 0.12),
                grasp,
                down(c[0], c[1], c[2] + 0.12),
            ],
            Some((
                3,
                grasp.inverse() * Isometry3::translation(c[0], c[1], c[2]),
            )),
            None,
        );
        assert_eq!(
            exec(&mut d, &req("pick", t.clone())).outcome,
            ExecuteOutcome::Executed
        );
        // The box in the gripper, in view: the spot it left is in its
        // shadow, unseen.
        observe(&mut d, None);
        let before = d.backend().joint_state().positions;
        let down_again = through(
            &d,
            &[
                down(c[0], c[1], c[2] + 0.12),
                down(c[0], c[1], c[2] + 0.0005),
                down(c[0], c[1], c[2] + 0.12),
            ],
            None,
            Some(2),
        );
        let r = d.execute(&req("put back by a new descent", down_again));
        let why = refused(&r);
        assert!(why.contains("map pre-flight"), "{why}");
        assert_eq!(d.backend().joint_state().positions, before);
        // The pick run backwards retraces swept space: it passes.
        let r = d.execute(&req("put back by retracing", reversed(&t)));
        assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
        assert_eq!(d.backend().joint_state().held, None);
        // Only once: with nothing held, a retrace is checked against the map.
        assert_eq!(d.map_check().held(), None);
    }
}
