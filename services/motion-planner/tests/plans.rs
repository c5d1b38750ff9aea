//! Planner tests on simulated paper scenes.

#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use rummage_geom::{Pose, Shape};
use rummage_motion_planner::synthetic::{
    paper_grid, perceived_objects, voxel_map, TruthObject, PAPER_CAMERA,
};
use rummage_motion_planner::{PlannerConfig, PlanningScene};
use rummage_msgs::motion::{HeldObject, PlanFailure, PlanGoal, PlanOutcome};
use rummage_msgs::objects::{ModelLibrary, ObjectModel};
use rummage_msgs::robot::GripperAction;
use rummage_msgs::{ModelId, ObjectId};
use std::time::Instant;

fn planned(out: PlanOutcome) -> rummage_msgs::motion::PlanSuccess {
    match out {
        PlanOutcome::Planned(s) => s,
        PlanOutcome::Failed(f) => panic!("expected a plan, got {f:?}"),
    }
}

fn failed(out: PlanOutcome) -> PlanFailure {
    match out {
        PlanOutcome::Failed(f) => f,
        PlanOutcome::Planned(_) => panic!("expected a failure"),
    }
}

#[test]
fn bad_requests_are_typed() {
    let p = problem(3, 14);
    let pl = planner();
    let obj = p.scene.objects()[0].id;
    let mut r = request(PlanGoal::Pick { object: obj }, 1);
    r.start.pop();
    assert!(matches!(
        failed(pl.plan(&p.scene, &r)),
        PlanFailure::BadRequest { .. }
    ));
    let mut r = request(PlanGoal::Pick { object: obj }, 1);
    r.start[2] = f64::NAN;
    assert!(matches!(
        failed(pl.plan(&p.scene, &r)),
        PlanFailure::BadRequest { .. }
    ));
    let mut r = request(PlanGoal::Pick { object: obj }, 1);
    r.start[1] = 100.0;
    assert!(matches!(
        failed(pl.plan(&p.scene, &r)),
        PlanFailure::BadRequest { .. }
    ));
    let r = request(
        PlanGoal::Pick {
            object: ObjectId(999),
        },
        1,
    );
    assert_eq!(
        failed(pl.plan(&p.scene, &r)),
        PlanFailure::UnknownObject {
            object: ObjectId(999)
        }
    );
    let r = request(
        PlanGoal::GraspCheck {
            object: ObjectId(999),
        },
        1,
    );
    assert!(matches!(
        failed(pl.plan(&p.scene, &r)),
        PlanFailure::UnknownObject { .. }
    ));
    // Place without holding.
    let r = request(
        PlanGoal::Place {
            object: obj,
            candidates: vec![Pose::IDENTITY],
            keep_reachable: vec![],
        },
        1,
    );
    assert!(matches!(
        failed(pl.plan(&p.scene, &r)),
        PlanFailure::BadRequest { .. }
    ));
    // Stale versions are the shell's business, but the scene tells.
    assert!(matches!(
        p.scene.check_versions(2, 1),
        Err(PlanFailure::StaleMap {
            requested: 2,
            latest: 1
        })
    ));
    assert!(p.scene.check_versions(1, 1).is_ok());
}

/// A 3 cm cube boxed in by four tall walls 1 cm away.
fn enclosed() -> (ModelLibrary, Vec<TruthObject>) {
    let cube = Shape::Box {
        size: [0.03, 0.03, 0.07],
    };
    let wall_x = Shape::Box {
        size: [0.02, 0.12, 0.16],
    };
    let wall_y = Shape::Box {
        size: [0.08, 0.02, 0.16],
    };
    let lib = ModelLibrary {
        models: vec![
            ObjectModel {
                id: ModelId(1),
                name: "target".into(),
                shape: cube,
                color: [220, 30, 30],
            },
            ObjectModel {
                id: ModelId(2),
                name: "wall_x".into(),
                shape: wall_x,
                color: [0, 0, 200],
            },
            ObjectModel {
                id: ModelId(3),
                name: "wall_y".into(),
                shape: wall_y,
                color: [0, 200, 0],
            },
        ],
    };
    let (cx, cy) = (0.90, 0.0);
    let mk = |id: u32, model: u32, shape: Shape, x: f64, y: f64| TruthObject {
        id: ObjectId(id),
        model: ModelId(model),
        shape,
        pose: Pose::from_xyz_yaw([x, y, 0.90 + shape.height() / 2.0], 0.0),
    };
    let objs = vec![
        mk(1, 1, cube, cx, cy),
        mk(2, 2, wall_x, cx - 0.035, cy),
        mk(3, 2, wall_x, cx + 0.035, cy),
        mk(4, 3, wall_y, cx, cy - 0.035),
        mk(5, 3, wall_y, cx, cy + 0.035),
    ];
    (lib, objs)
}

#[test]
fn enclosed_object_reports_its_neighbours() {
    let (lib, objs) = enclosed();
    let scene = PlanningScene::build(
        &lib,
        &perceived_objects(&objs, 1),
        Some(&voxel_map(&objs, paper_grid(), PAPER_CAMERA, 1, 1)),
        &PlannerConfig::default().scene_rules(),
    )
    .unwrap();
    let pl = planner();
    let f = failed(pl.plan(
        &scene,
        &request(
            PlanGoal::Pick {
                object: ObjectId(1),
            },
            5,
        ),
    ));
    let PlanFailure::AllGraspsInCollision { report } = f else {
        panic!("expected AllGraspsInCollision, got {f:?}");
    };
    eprintln!("enclosed report: {report:?}");
    assert_eq!(report.object, ObjectId(1));
    assert_eq!(report.feasible, 0);
    assert!(report.with_ik > 0);
    let names: Vec<ObjectId> = report.blocked_by.iter().map(|b| b.object).collect();
    assert!(names.iter().all(|id| (2..=5).contains(&id.0)), "{names:?}");
    assert!(names.len() >= 2, "{names:?}");
    // Every grasp is blocked at the grasp itself (the fingers meet the
    // walls): its stand-off posture comes from one IK solve, not from the
    // approach line's solve per centimetre.
    let (_, st) = pl.plan_with_stats(
        &scene,
        &request(
            PlanGoal::Pick {
                object: ObjectId(1),
            },
            5,
        ),
    );
    assert!(st.grasps_evaluated > 0);
    assert!(
        st.ik_calls <= 2 * st.grasps_evaluated,
        "{} IK calls for {} grasps",
        st.ik_calls,
        st.grasps_evaluated
    );
    // The grasp check gives the same report.
    let s = planned(pl.plan(
        &scene,
        &request(
            PlanGoal::GraspCheck {
                object: ObjectId(1),
            },
            5,
        ),
    ));
    assert_eq!(s.grasp_report.unwrap(), report);
    assert!(s.trajectory.points.is_empty());
    // A wall itself is graspable from above.
    let s = pl.plan(
        &scene,
        &request(
            PlanGoal::GraspCheck {
                object: ObjectId(2),
            },
            5,
        ),
    );
    assert!(planned(s).grasp_report.unwrap().with_ik > 0);
}

/// A 3 cm × 3 cm × `h` m box under a 5 cm plate that hangs `gap` m above
/// its top.
fn under_a_plate(h: f64, gap: f64) -> (ModelLibrary, Vec<TruthObject>) {
    let cube = Shape::Box {
        size: [0.03, 0.03, h],
    };
    let plate = Shape::Box {
        size: [0.05, 0.05, 0.02],
    };
    let model = |id: u32, name: &str, shape: Shape| ObjectModel {
        id: ModelId(id),
        name: name.into(),
        shape,
        color: [200, 30, 30],
    };
    let lib = ModelLibrary {
        models: vec![model(1, "cube", cube), model(2, "plate", plate)],
    };
    let at = |id: u32, shape: Shape, z: f64| TruthObject {
        id: ObjectId(id),
        model: ModelId(id),
        shape,
        pose: Pose::from_xyz_yaw([0.85, -0.1, z], 0.0),
    };
    let top = 0.90 + h;
    let objs = vec![at(1, cube, 0.90 + h / 2.0), at(2, plate, top + gap + 0.01)];
    (lib, objs)
}

#[test]
fn a_grasp_whose_lift_is_blocked_counts_as_blocked_by_what_blocks_the_lift() {
    let (lib, objs) = under_a_plate(0.12, 0.09);
    let check = |lift_in_grasp_check: bool| {
        let cfg = PlannerConfig {
            lift_in_grasp_check,
            ..PlannerConfig::default()
        };
        let scene = PlanningScene::build(
            &lib,
            &perceived_objects(&objs, 1),
            Some(&voxel_map(&objs, paper_grid(), PAPER_CAMERA, 1, 1)),
            &cfg.scene_rules(),
        )
        .unwrap();
        let pl = rummage_motion_planner::Planner::with_collision_model(cm(), cfg);
        let goal = PlanGoal::GraspCheck {
            object: ObjectId(1),
        };
        let report = planned(pl.plan(&scene, &request(goal, 5)))
            .grasp_report
            .unwrap();
        let pick = pl.plan(
            &scene,
            &request(
                PlanGoal::Pick {
                    object: ObjectId(1),
                },
                5,
            ),
        );
        (report, pick)
    };
    // Without the lift in the check, some grasp looks feasible, but the
    // pick cannot lift it.
    let (loose, pick) = check(false);
    assert!(loose.feasible > 0, "{loose:?}");
    assert!(matches!(pick, PlanOutcome::Failed(_)), "{pick:?}");
    // With it, no grasp is feasible and the plate is the blocker.
    let (strict, _) = check(true);
    assert_eq!(strict.feasible, 0, "{strict:?}");
    let plate = strict
        .blocked_by
        .iter()
        .find(|b| b.object == ObjectId(2))
        .expect("the plate blocks the lifts");
    assert!(plate.grasps >= loose.feasible, "{strict:?} vs {loose:?}");
}

#[test]
fn pick_place_and_out_of_view_are_checked_and_timed() {
    let p = problem(11, 14);
    let pl = planner();
    let model = cm();
    let lim = model.model().velocity_limits().to_vec();
    let mut picked = 0;
    let mut placed = 0;
    let mut moved_out = 0;
    for o in p.scene.objects() {
        let r = request(PlanGoal::Pick { object: o.id }, 7);
        let PlanOutcome::Planned(s) = pl.plan(&p.scene, &r) else {
            continue;
        };
        picked += 1;
        let tr = &s.trajectory;
        assert_eq!(tr.points[0].positions, r.start);
        assert_eq!(tr.points[0].time_from_start_s, 0.0);
        assert_eq!(tr.joint_names.len(), 7);
        for w in tr.points.windows(2) {
            let dt = w[1].time_from_start_s - w[0].time_from_start_s;
            assert!(dt >= 0.0);
            for i in 0..7 {
                assert!(
                    (w[1].positions[i] - w[0].positions[i]).abs()
                        <= lim[i] * dt * (1.0 + 1e-9) + 1e-12
                );
                assert!(w[1].velocities[i].abs() <= lim[i] + 1e-9);
            }
        }
        assert_eq!(tr.events.len(), 1);
        let GripperAction::Attach {
            object,
            tool_to_object,
        } = &tr.events[0].action
        else {
            panic!("pick must attach");
        };
        assert_eq!(*object, o.id);
        assert_eq!(s.grasp, Some(*tool_to_object));
        // The attach waypoint holds the tool at the grasp.
        let at = &tr.points[tr.events[0].at_point as usize].positions;
        let obj = model.model().tool_pose(at) * tool_to_object.to_isometry();
        assert!((obj.translation.vector - o.pose.translation.vector).norm() < 1e-9);
        truth_check(&model, &p.sim, tr, None, 0.02).unwrap();
        // Lift ends lift_height above the grasp, or higher for a tall object
        // (its bottom ends 4 cm above its old top).
        let lift = &tr.points.last().unwrap().positions;
        let dz =
            model.model().tool_pose(lift).translation.z - model.model().tool_pose(at).translation.z;
        let want = 0.12f64.max(o.shape.height() + 0.04);
        assert!(
            (dz - want).abs() < 2e-3 || (dz - want - 0.15).abs() < 2e-3,
            "lift {dz}, expected {want} (or 0.15 more)"
        );
        // Move out of view, then place back.
        let held = HeldObject {
            object: o.id,
            tool_to_object: *tool_to_object,
            shape: None,
        };
        let mut r2 = request(PlanGoal::MoveOutOfView { object: o.id }, 8);
        r2.start = lift.clone();
        r2.held = Some(held);
        let s2 = match pl.plan(&p.scene, &r2) {
            PlanOutcome::Planned(s2) => s2,
            PlanOutcome::Failed(f) => {
                // A carry can fail (RRT-Connect within its budget); typed.
                assert!(matches!(f, PlanFailure::NoPath { .. }), "{f:?}");
                continue;
            }
        };
        moved_out += 1;
        truth_check(
            &model,
            &p.sim,
            &s2.trajectory,
            Some((o.id, *tool_to_object)),
            0.02,
        )
        .unwrap();
        let away = &s2.trajectory.points.last().unwrap().positions;
        let tool = model.model().tool_pose(away);
        let [x, y, z] = PlannerConfig::default().out_of_view_position;
        assert!((tool.translation.vector - nalgebra::Vector3::new(x, y, z)).norm() < 2e-3);
        let mut r3 = request(
            PlanGoal::Place {
                object: o.id,
                candidates: vec![
                    Pose::from_xyz_yaw([3.0, 0.0, 1.0], 0.0), // unreachable
                    Pose::from_isometry(&o.pose),
                ],
                keep_reachable: vec![],
            },
            9,
        );
        r3.start = away.clone();
        r3.held = Some(held);
        let s3 = match pl.plan(&p.scene, &r3) {
            PlanOutcome::Planned(s3) => s3,
            PlanOutcome::Failed(f) => {
                // Placing back can fail (see the report); the failure is typed.
                assert_eq!(f, PlanFailure::PlacementInfeasible { tried: 2 });
                continue;
            }
        };
        placed += 1;
        assert_eq!(s3.placement_index, Some(1));
        assert!(matches!(
            s3.trajectory.events[0].action,
            GripperAction::Detach { object } if object == o.id
        ));
        truth_check(
            &model,
            &p.sim,
            &s3.trajectory,
            Some((o.id, *tool_to_object)),
            0.02,
        )
        .unwrap();
        // Home from the retreat.
        let mut r4 = request(PlanGoal::Home, 10);
        r4.start = s3.trajectory.points.last().unwrap().positions.clone();
        let s4 = planned(pl.plan(&p.scene, &r4));
        assert_eq!(
            s4.trajectory.points.last().unwrap().positions,
            model.model().home().to_vec()
        );
        if placed >= 1 && picked >= 3 {
            break;
        }
    }
    eprintln!("picked {picked}, moved out of view {moved_out}, placed back {placed}");
    assert!(picked >= 2, "picked {picked}");
    assert!(moved_out >= 1, "moved out of view {moved_out}");
}

#[test]
fn unreachable_or_blocked_placements_are_infeasible() {
    let p = problem(11, 14);
    let pl = planner();
    let o = p
        .scene
        .objects()
        .iter()
        .find_map(
            |o| match pl.plan(&p.scene, &request(PlanGoal::Pick { object: o.id }, 3)) {
                PlanOutcome::Planned(s) => Some((o.clone(), s)),
                _ => None,
            },
        )
        .expect("some object can be picked");
    let (o, s) = o;
    let other = p.scene.objects().iter().find(|x| x.id != o.id).unwrap();
    let mut r = request(
        PlanGoal::Place {
            object: o.id,
            candidates: vec![
                Pose::from_xyz_yaw([3.0, 0.0, 1.0], 0.0),
                Pose::from_isometry(&other.pose), // inside another object
                Pose::from_xyz_yaw([0.87, 0.0, 0.80], 0.0), // inside the table
            ],
            keep_reachable: vec![],
        },
        4,
    );
    r.start = s.trajectory.points.last().unwrap().positions.clone();
    r.held = Some(HeldObject {
        object: o.id,
        tool_to_object: s.grasp.unwrap(),
        shape: None,
    });
    assert_eq!(
        failed(pl.plan(&p.scene, &r)),
        PlanFailure::PlacementInfeasible { tried: 3 }
    );
}

#[test]
fn same_seed_same_trajectory() {
    let pl = planner();
    let mut compared = 0;
    let problems: Vec<_> = [21u64, 11, 5].iter().map(|s| problem(*s, 14)).collect();
    for (p, o) in problems
        .iter()
        .flat_map(|p| p.scene.objects().iter().map(move |o| (p, o)))
    {
        let r = request(PlanGoal::Retrieve { object: o.id }, 42);
        let a = pl.plan(&p.scene, &r);
        let b = pl.plan(&p.scene, &r);
        assert_eq!(a, b);
        if let PlanOutcome::Planned(s) = &a {
            compared += 1;
            truth_check(&cm(), &p.sim, &s.trajectory, None, 0.02).unwrap();
            let end = cm()
                .model()
                .tool_pose(&s.trajectory.points.last().unwrap().positions);
            assert!(end.translation.y < -0.35, "retrieved out of the workspace");
        }
        if compared >= 3 {
            break;
        }
    }
    assert!(compared >= 1);
}

/// The loop: many plans over generated scenes, every returned
/// trajectory checked against ground truth. `RUMMAGE_PLAN_LOOP` sets the
/// number of plans (default 300; the full run is 1000).
#[test]
fn many_plans_are_all_collision_free() {
    let target: usize = std::env::var("RUMMAGE_PLAN_LOOP")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let pl = planner();
    let model = cm();
    let (mut plans, mut returned, mut feasible, mut picked) = (0usize, 0usize, 0usize, 0usize);
    let mut unexpected = Vec::new();
    let mut pick_ms = Vec::new();
    let t0 = Instant::now();
    let mut seed = 100;
    while plans < target {
        seed += 1;
        let p = problem(seed, 14);
        for o in p.scene.objects() {
            if plans >= target {
                break;
            }
            let rep = planned(pl.plan(
                &p.scene,
                &request(PlanGoal::GraspCheck { object: o.id }, seed),
            ))
            .grasp_report
            .unwrap();
            let r = request(PlanGoal::Pick { object: o.id }, seed);
            let t = Instant::now();
            let out = pl.plan(&p.scene, &r);
            pick_ms.push(t.elapsed().as_secs_f64() * 1e3);
            plans += 1;
            if rep.feasible > 0 {
                feasible += 1;
            }
            let PlanOutcome::Planned(s) = out else {
                continue;
            };
            returned += 1;
            if rep.feasible > 0 {
                picked += 1;
            } else {
                unexpected.push((seed, o.id));
            }
            truth_check(&model, &p.sim, &s.trajectory, None, 0.02)
                .unwrap_or_else(|e| panic!("scene {seed} pick {}: {e}", o.id));
            let g = s.grasp.unwrap();
            let mut r2 = request(
                PlanGoal::Place {
                    object: o.id,
                    candidates: vec![Pose::from_isometry(&o.pose)],
                    keep_reachable: vec![],
                },
                seed,
            );
            r2.start = s.trajectory.points.last().unwrap().positions.clone();
            r2.held = Some(HeldObject {
                object: o.id,
                tool_to_object: g,
                shape: None,
            });
            plans += 1;
            if let PlanOutcome::Planned(s2) = pl.plan(&p.scene, &r2) {
                returned += 1;
                truth_check(&model, &p.sim, &s2.trajectory, Some((o.id, g)), 0.02)
                    .unwrap_or_else(|e| panic!("scene {seed} place {}: {e}", o.id));
            }
        }
    }
    pick_ms.sort_by(f64::total_cmp);
    eprintln!(
        "{plans} plans over {} scenes in {:.1} s: {returned} trajectories returned, all collision-free against ground truth; picks {picked}/{feasible} feasible planned; pick median {:.2} ms; planned picks the grasp check called infeasible: {unexpected:?}",
        seed - 100,
        t0.elapsed().as_secs_f64(),
        pick_ms[pick_ms.len() / 2]
    );
    // The grasp check tries the arm postures a pick tries: a pick it
    // calls infeasible is not planned (the task planner's "grasp blocked
    // by" edges come from it).
    assert!(unexpected.is_empty(), "{unexpected:?}");
    // The 95 % success rate on picks with a feasible grasp
    // (measured 93/93 at 300 plans; 70/104 in session 5).
    assert!(
        picked as f64 >= 0.95 * feasible as f64 && picked >= 40,
        "{picked}/{feasible}"
    );
}

/// Scene 33 (10 objects), o5: its only feasible grasp has a stand-off
/// that the sphere cover finds blocked (a neighbour within the cover's
/// overshoot) and the exact check free. The transit cannot end there (it
/// is checked with the cover), so the pick enters through a point farther
/// back on the approach axis. Before, the grasp check called o5 pickable
/// and every pick failed with "goal configuration in collision".
#[test]
fn a_stand_off_only_the_exact_check_clears_is_entered_from_farther_back() {
    let p = problem(33, 10);
    let pl = planner();
    let o5 = ObjectId(5);
    let rep = planned(pl.plan(&p.scene, &request(PlanGoal::GraspCheck { object: o5 }, 1)))
        .grasp_report
        .unwrap();
    assert!(rep.feasible >= 1, "{rep:?}");
    let s = planned(pl.plan(&p.scene, &request(PlanGoal::Pick { object: o5 }, 1)));
    truth_check(&cm(), &p.sim, &s.trajectory, None, 0.02).unwrap();
}

/// The final check refuses a motion into a scene object, and a motion
/// through an object the motion itself put down (the objects it checks
/// against follow the gripper events); the same motions without the
/// contact pass.
#[test]
fn the_final_check_refuses_motions_into_scene_objects_and_into_what_they_released() {
    use rummage_motion_planner::{verify_motion, HeldSpec, PlannedMotion, SegmentMode};
    use rummage_msgs::robot::GripperEvent;
    use rummage_robot::sda10f::START_CONFIG;
    use rummage_robot::{IkConfig, IkTarget};
    let p = problem(3, 8);
    let model = cm();
    let m = model.model();
    let start = START_CONFIG.to_vec();
    let motion = |points: Vec<Vec<f64>>, events: Vec<GripperEvent>| PlannedMotion {
        modes: vec![SegmentMode::Transit; points.len() - 1],
        points,
        events,
        finger_opening: None,
    };
    // Down into an object from above it: the tool at its centre.
    let ik = IkConfig::default();
    let tool = m.tool_pose(&start);
    let solve = |x: &nalgebra::Translation3<f64>| {
        let at = nalgebra::Isometry3::from_parts(*x, tool.rotation);
        m.solve_ik(&IkTarget::pose(at), Some(&start), &ik)
            .ok()
            .map(|s| s.q)
    };
    let (id, above, inside) = p
        .scene
        .objects()
        .iter()
        .find_map(|o| {
            let up = nalgebra::Translation3::from(
                o.pose.translation.vector + nalgebra::Vector3::z() * 0.3,
            );
            let (above, inside) = (solve(&up)?, solve(&o.pose.translation)?);
            let there = motion(vec![start.clone(), above.clone()], vec![]);
            verify_motion(&model, &p.scene, None, &there, 0.005, None)
                .is_ok()
                .then_some((o.id, above, inside))
        })
        .expect("some object can be reached from above");
    let down = motion(vec![start.clone(), above, inside], vec![]);
    let err = verify_motion(&model, &p.scene, None, &down, 0.005, None)
        .expect_err("a motion into an object");
    // The walk checks objects and voxels together: the first contact on
    // the way down may be the unseen space around the object.
    assert!(
        err.starts_with("segment 1") && (err.contains("object") || err.contains("voxel")),
        "{err} ({id})"
    );
    // Put down at a free configuration, then moved away: the gripper
    // starts inside the released object.
    let aside = [(1, -0.2), (1, 0.2), (3, 0.2), (3, -0.2), (0, -0.1)]
        .iter()
        .map(|&(j, d)| {
            let mut q = start.clone();
            q[j] += d;
            q
        })
        .find(|q| {
            let there = motion(vec![start.clone(), q.clone()], vec![]);
            verify_motion(&model, &p.scene, None, &there, 0.005, None).is_ok()
        })
        .expect("a free motion from the start");
    let obj = &p.scene.objects()[0];
    let held = HeldSpec {
        id: obj.id,
        shape: Shape::Box {
            size: [0.1, 0.1, 0.06],
        },
        tool_to_object: nalgebra::Isometry3::identity(),
    };
    let detach = GripperEvent {
        at_point: 1,
        action: GripperAction::Detach { object: obj.id },
    };
    let back = motion(
        vec![start.clone(), aside.clone(), start.clone()],
        vec![detach.clone()],
    );
    let err = verify_motion(&model, &p.scene, Some(held), &back, 0.005, None)
        .expect_err("a motion through what it released");
    assert!(err.starts_with("segment 1"), "{err}");
    // Released at the end instead: nothing to meet.
    let end = GripperEvent {
        at_point: 2,
        ..detach
    };
    let fine = motion(vec![start.clone(), aside, start], vec![end]);
    let checked =
        verify_motion(&model, &p.scene, Some(held), &fine, 0.005, None).expect("a free motion");
    // Both segments are checked (as one run: one mode, no event between).
    assert_eq!(checked.segments, 2);
}

/// The default planner with a quick RRT budget of one extension: every
/// transit that needs RRT-Connect runs out of it.
fn one_extension_quick_planner() -> rummage_motion_planner::Planner {
    let mut cfg = PlannerConfig::default();
    cfg.rrt.quick_iterations = 1;
    rummage_motion_planner::Planner::with_collision_model(cm(), cfg)
}

/// A pick tries each arm posture's transit with the quick RRT budget
/// first, then gives the full budget to the postures that ran out of it:
/// with a quick budget of one extension, the picks whose transit needs
/// RRT-Connect still plan, through the second pass.
#[test]
fn a_transit_that_runs_out_of_the_quick_budget_gets_the_full_one() {
    let pl = planner();
    let quick = one_extension_quick_planner();
    let mut found = 0;
    for seed in 101..111 {
        let p = problem(seed, 14);
        for o in p.scene.objects() {
            let r = request(PlanGoal::Pick { object: o.id }, seed);
            let (out, st) = pl.plan_with_stats(&p.scene, &r);
            if !matches!(out, PlanOutcome::Planned(_)) || st.rrt_iterations < 10 {
                continue;
            }
            let (out, st) = quick.plan_with_stats(&p.scene, &r);
            let s = planned(out);
            assert!(
                st.rrt_iterations > 1,
                "scene {seed} pick {}: {} iterations",
                o.id,
                st.rrt_iterations
            );
            truth_check(&cm(), &p.sim, &s.trajectory, None, 0.02)
                .unwrap_or_else(|e| panic!("scene {seed} pick {}: {e}", o.id));
            found += 1;
        }
        if found >= 3 {
            break;
        }
    }
    assert!(found >= 3, "only {found} picks needed RRT-Connect");
}

/// Every grasp gets its quick transit try before any posture gets the full
/// budget. With a quick budget of one extension, the picks of a fixed
/// 14-object scene whose grasp the default planner reached only through
/// RRT-Connect are mostly completed by another grasp whose transit needs
/// no RRT-Connect (at most the one quick extension per posture tried);
/// giving the full budget to each grasp in turn completed none that way.
#[test]
fn a_later_grasp_with_a_quick_transit_wins_over_the_full_budget_on_an_earlier_one() {
    let pl = planner();
    let quick = one_extension_quick_planner();
    let seed = 103;
    let p = problem(seed, 14);
    let (mut needed_rrt, mut quick_other) = (0, 0);
    for o in p.scene.objects() {
        let r = request(PlanGoal::Pick { object: o.id }, seed);
        let (out, st) = pl.plan_with_stats(&p.scene, &r);
        if !matches!(out, PlanOutcome::Planned(_)) || st.rrt_iterations < 10 {
            continue;
        }
        needed_rrt += 1;
        let first = planned(out).grasp;
        let (out, qst) = quick.plan_with_stats(&p.scene, &r);
        let s = planned(out);
        truth_check(&cm(), &p.sim, &s.trajectory, None, 0.02)
            .unwrap_or_else(|e| panic!("pick {}: {e}", o.id));
        if qst.rrt_iterations <= qst.grasps_evaluated && s.grasp != first {
            quick_other += 1;
        }
    }
    assert!(
        needed_rrt >= 4,
        "only {needed_rrt} picks needed RRT-Connect"
    );
    assert!(
        2 * quick_other >= needed_rrt,
        "{quick_other} of {needed_rrt} picks completed by another grasp's quick transit"
    );
}

/// A put-down that keeps another object reachable: of two free spots, the
/// one standing where the arm reaches for the kept object is tried after
/// the other; without `keep_reachable` the given order wins.
#[test]
fn a_put_down_keeps_out_of_the_arms_way_to_a_kept_object() {
    let mut sim = rummage_sim::generate(&rummage_sim::GenerateOptions {
        objects: 2,
        seed: 7,
        ..Default::default()
    })
    .unwrap();
    for m in &mut sim.models {
        m.shape = Shape::Box {
            size: [0.03, 0.03, 0.08],
        };
    }
    let top = 0.9;
    let at = |x: f64, y: f64| Pose::from_xyz_yaw([x, y, top + 0.04], 0.0);
    // Held: the first object; kept: the second.
    sim.objects[0].pose = at(0.80, -0.20);
    sim.objects[1].pose = at(0.95, 0.10);
    let (held_id, kept) = (sim.objects[0].id, sim.objects[1].id);
    let p = problem_from(sim, &PlannerConfig::default());
    let pl = planner();
    let pick = planned(pl.plan(&p.scene, &request(PlanGoal::Pick { object: held_id }, 3)));
    let g = pick.grasp.unwrap();
    // In the kept object's approach (its grasps come from the robot's
    // side and from above), and far from it.
    let in_the_way = at(0.88, 0.10);
    let aside = at(0.78, 0.25);
    let place = |keep: Vec<ObjectId>| {
        let mut r = request(
            PlanGoal::Place {
                object: held_id,
                candidates: vec![in_the_way, aside],
                keep_reachable: keep,
            },
            4,
        );
        r.start = pick.trajectory.points.last().unwrap().positions.clone();
        r.held = Some(HeldObject {
            object: held_id,
            tool_to_object: g,
            shape: None,
        });
        planned(pl.plan(&p.scene, &r)).placement_index
    };
    assert_eq!(
        place(vec![]),
        Some(0),
        "the spot in the way is free and reachable"
    );
    assert_eq!(place(vec![kept]), Some(1));
    // The held object itself is never kept (it is being moved).
    assert_eq!(place(vec![held_id]), Some(0));
}
