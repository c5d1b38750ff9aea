//! The task planner over the real perception, mapping, motion-planner and
//! simulator libraries, in one process (no Zenoh).

use rummage::inprocess::{InProcessCell, InProcessConfig};
use rummage_msgs::task::{ActionOutcome, Algorithm, TargetSpec, TaskRequest};
use rummage_sim::{generate, GenerateOptions};
use rummage_task_planner::config::PlannerConfig;

fn run(
    objects: usize,
    seed: u64,
    algorithm: Algorithm,
) -> (
    rummage_task_planner::TaskOutcome,
    rummage_msgs::robot::DriverStats,
) {
    let (out, cell) = run_in_cell(objects, seed, algorithm, 720.0);
    (out, cell.stats())
}

/// Runs `algorithm` on the generated scene (`objects`, `seed`) in an
/// in-process cell with two planning threads and a time limit; returns
/// the outcome and the cell as the run left it.
fn run_in_cell(
    objects: usize,
    seed: u64,
    algorithm: Algorithm,
    time_limit_s: f64,
) -> (rummage_task_planner::TaskOutcome, InProcessCell) {
    run_in_cell_with(
        objects,
        seed,
        algorithm,
        time_limit_s,
        PlannerConfig::default(),
    )
}

/// [`run_in_cell`] with the task planner's configuration `cfg`.
fn run_in_cell_with(
    objects: usize,
    seed: u64,
    algorithm: Algorithm,
    time_limit_s: f64,
    cfg: PlannerConfig,
) -> (rummage_task_planner::TaskOutcome, InProcessCell) {
    let scene = generate(&GenerateOptions {
        objects,
        seed,
        ..Default::default()
    })
    .unwrap();
    let mut cell = InProcessCell::new(
        scene,
        InProcessConfig {
            workers: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let req = TaskRequest {
        target: TargetSpec::Name("target".into()),
        algorithm: Some(algorithm),
        seed: Some(seed),
        time_limit_s: Some(time_limit_s),
        prior: None,
    };
    let out = rummage_task_planner::run(&mut cell, &req, &cfg, &mut |_, msg| eprintln!("  {msg}"));
    (out, cell)
}

/// Diagnostics' scene choice: `DIAG_SEEDS` (comma-separated) and
/// `DIAG_OBJECTS`, with defaults.
fn diag_scenes(seeds: u64, objects: usize) -> (Vec<u64>, usize) {
    let seeds = std::env::var("DIAG_SEEDS")
        .ok()
        .map(|s| s.split(',').map(|x| x.parse().unwrap()).collect())
        .unwrap_or(vec![seeds]);
    let objects = std::env::var("DIAG_OBJECTS")
        .ok()
        .map_or(objects, |s| s.parse().unwrap());
    (seeds, objects)
}

/// Diagnostics' planner (tracing filtered by `RUST_LOG`, to stderr) and
/// its configuration (the in-process default; `DIAG_GRIPPER` lets the
/// whole gripper into own-shadow shells, `DIAG_IK_RETRIES` sets the IK retries).
fn diag_planner() -> (
    rummage_motion_planner::Planner,
    rummage_motion_planner::config::PlannerConfig,
) {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .try_init();
    let mut mcfg = rummage::inprocess::default_motion_config();
    mcfg.own_shadow_gripper = std::env::var("DIAG_GRIPPER").is_ok();
    if let Some(n) = std::env::var("DIAG_IK_RETRIES")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        mcfg.ik_retries = n;
    }
    (rummage_motion_planner::Planner::new(mcfg.clone()), mcfg)
}

/// The planning scene of an observation, by `cfg`'s obstacle rules.
fn scene_of(
    obs: &rummage_task_planner::cell::Observation,
    cfg: &rummage_motion_planner::PlannerConfig,
) -> rummage_motion_planner::PlanningScene {
    rummage_motion_planner::PlanningScene::build(
        &obs.library,
        &obs.objects,
        Some(&obs.map),
        &cfg.scene_rules(),
    )
    .unwrap()
}

/// A generated scene (or the scene file `DIAG_SCENE`) in an in-process
/// cell, sensed once.
fn sensed(objects: usize, seed: u64) -> (InProcessCell, rummage_task_planner::cell::Observation) {
    use rummage_task_planner::cell::Cell;
    let scene = match std::env::var("DIAG_SCENE") {
        Ok(path) => rummage_sim::Scene::load(std::path::Path::new(&path)).unwrap(),
        Err(_) => generate(&GenerateOptions {
            objects,
            seed,
            ..Default::default()
        })
        .unwrap(),
    };
    let mut cell = InProcessCell::new(scene, InProcessConfig::default()).unwrap();
    let obs = cell.sense().unwrap();
    (cell, obs)
}

/// Prints the states (with occluder sets) of the voxels listed in
/// `DIAG_VOXELS` ("i,j,k;i,j,k") of an observation's map.
fn print_diag_voxels(obs: &rummage_task_planner::cell::Observation) {
    let Ok(v) = std::env::var("DIAG_VOXELS") else {
        return;
    };
    let states = obs.map.expand().unwrap();
    let g = obs.map.grid;
    for ijk in v.split(';') {
        let ijk: Vec<u32> = ijk.split(',').map(|x| x.parse().unwrap()).collect();
        let ijk = [ijk[0], ijk[1], ijk[2]];
        let s = states[g.linear(ijk)];
        let set = match s {
            rummage_msgs::map::VoxelState::Occluded { set, .. } => {
                obs.map.occluder_sets.get(set as usize).cloned()
            }
            _ => None,
        };
        eprintln!("voxel {ijk:?} at {:.3?}: {s:?} {set:?}", g.center(ijk));
    }
}

/// The grasp report of `object` in `ps` (sensed as `obs`), from the
/// robot's joint state, or `None` when the check fails.
fn grasp_check(
    planner: &rummage_motion_planner::Planner,
    ps: &rummage_motion_planner::PlanningScene,
    obs: &rummage_task_planner::cell::Observation,
    object: rummage_msgs::ObjectId,
) -> Option<rummage_msgs::motion::GraspReport> {
    use rummage_msgs::motion::{PlanGoal, PlanOutcome, PlanRequest, PlanResolution};
    let req = PlanRequest {
        request_id: object.0 as u64,
        map_version: obs.map.version,
        objects_version: obs.objects.version,
        start: obs.joints.positions.clone(),
        held: None,
        goal: PlanGoal::GraspCheck { object },
        resolution: PlanResolution::default(),
        seed: 1,
        budget_ms: 14_000,
        strict_unseen: false,
    };
    match planner.plan(ps, &req) {
        PlanOutcome::Planned(r) => r.grasp_report,
        PlanOutcome::Failed(_) => None,
    }
}

#[test]
fn rc_heuristic_on_a_small_scene() {
    let (out, stats) = run(6, 4, Algorithm::RcHeuristic);
    eprintln!(
        "outcome: success={} failure={:?} actions={} stats={stats:?}",
        out.success, out.failure, out.actions_executed
    );
    assert_eq!(stats.collisions, 0);
    assert_eq!(stats.refusals, 0);
    // The target is hidden: objects are moved before it is retrieved.
    assert!(out.success, "not retrieved: {:?}", out.failure);
    assert!(
        out.actions_executed >= 2,
        "{} actions",
        out.actions_executed
    );
}

/// Diagnostic: grasp reports of every perceived object of a sensed scene.
#[test]
#[ignore]
fn grasp_report_diagnostic() {
    use rummage_msgs::motion::{PlanGoal, PlanOutcome, PlanRequest, PlanResolution};
    use rummage_task_planner::cell::Cell;
    for seed in 0..3u64 {
        let scene = generate(&GenerateOptions {
            objects: 8,
            seed,
            ..Default::default()
        })
        .unwrap();
        let mut cell = InProcessCell::new(
            scene,
            InProcessConfig {
                workers: 2,
                ..Default::default()
            },
        )
        .unwrap();
        let obs = cell.sense().unwrap();
        let reqs: Vec<PlanRequest> = obs
            .objects
            .objects
            .iter()
            .map(|o| PlanRequest {
                request_id: o.id.0 as u64,
                map_version: obs.map.version,
                objects_version: obs.objects.version,
                start: obs.joints.positions.clone(),
                held: None,
                goal: PlanGoal::GraspCheck { object: o.id },
                resolution: PlanResolution::default(),
                seed: 1,
                budget_ms: 2000,
                strict_unseen: false,
            })
            .collect();
        for r in cell.plan(reqs) {
            match r.unwrap().outcome {
                PlanOutcome::Planned(s) => eprintln!("seed {seed}: {:?}", s.grasp_report),
                PlanOutcome::Failed(f) => eprintln!("seed {seed}: failed {f:?}"),
            }
        }
    }
}

/// Diagnostic: per grasp, the fast (sphere) and exact contacts at the grasp
/// and pre-grasp, and the ground-truth contacts.
#[test]
#[ignore]
fn grasp_contact_diagnostic() {
    use rummage_motion_planner::{enumerate_grasps, GraspGeometry};
    use rummage_msgs::motion::PlanResolution;
    use rummage_robot::collision::{CheckOptions, ExemptScope, Exemption};
    use rummage_robot::environment::{EnvObject, Environment};
    use rummage_robot::sda10f::finger_opening_for_width;
    use rummage_robot::{IkConfig, IkTarget};
    let cm = rummage_motion_planner::default_collision_model();
    let m = cm.model();
    let mcfg = rummage::inprocess::default_motion_config();
    let geo = GraspGeometry::from_config(&mcfg);
    let (seeds, objects) = diag_scenes(0, 8);
    for seed in seeds {
        let (cell, obs) = sensed(objects, seed);
        let ps = scene_of(&obs, &mcfg);
        let env = ps.environment();
        let mut truth = Environment::new();
        for b in &env.boxes {
            truth.add_box(b.clone());
        }
        for (id, shape, pose) in cell.driver().backend().world().objects() {
            truth.add_object(EnvObject {
                id: 1000 + id.0,
                shape,
                pose,
            });
        }
        eprintln!(
            "seed {seed}: {} recognised, {} partial, {} blocked voxels ({} outline voxels cleared)",
            ps.objects().len(),
            ps.partial_objects().len(),
            ps.blocked_voxels(),
            ps.outline_voxels_cleared()
        );
        let ik = IkConfig {
            max_attempts: mcfg.ik_attempts,
            max_iterations: mcfg.ik_iterations,
            ..Default::default()
        };
        for o in ps.objects() {
            let pick = ps.pick_environment(o.id);
            let env = pick.as_ref().map_or(env, |p| p.full.env());
            let gs = enumerate_grasps(&o.shape, &o.pose, &PlanResolution::default(), &geo);
            eprintln!(
                " object {} {:?} at {:.3?}: {} grasps",
                o.id,
                o.shape,
                o.pose.translation.vector.as_slice(),
                gs.len()
            );
            for g in &gs {
                let open = finger_opening_for_width(g.width);
                let v = cm.with_opening(Some(open));
                let Ok(sol) =
                    m.solve_ik(&IkTarget::pose(g.grasp), Some(&obs.joints.positions), &ik)
                else {
                    eprintln!("  {} {:?}: no IK", g.index, g.kind);
                    continue;
                };
                let q = sol.q;
                // DIAG_STRICT: the own-shadow shell stays an obstacle.
                let mut exemptions = vec![Exemption {
                    object: o.id.0,
                    scope: ExemptScope::Fingers,
                }];
                if std::env::var("DIAG_STRICT").is_err() {
                    exemptions.push(Exemption {
                        object: rummage_motion_planner::scene::shell_id(o.id),
                        scope: ExemptScope::Fingers,
                    });
                }
                let ex = CheckOptions {
                    exemptions,
                    all_contacts: true,
                    ..Default::default()
                };
                let fast = v.check_config(env, &q, &ex).describe(m);
                let exact = v.exact_check_config(env, &q, &ex).describe(m);
                let gt = v
                    .exact_check_config(
                        &truth,
                        &q,
                        &CheckOptions {
                            all_contacts: true,
                            skip_self: true,
                            ..Default::default()
                        },
                    )
                    .describe(m);
                let pre = m
                    .solve_ik(&IkTarget::pose(g.pre_grasp), Some(&q), &ik)
                    .ok()
                    .map(|s| {
                        let o2 = CheckOptions {
                            all_contacts: true,
                            ..Default::default()
                        };
                        (
                            v.check_config(env, &s.q, &o2).describe(m),
                            v.exact_check_config(env, &s.q, &o2).describe(m),
                        )
                    });
                let states = obs.map.expand().unwrap();
                let mut hist = std::collections::BTreeMap::<String, u32>::new();
                for c in v.exact_check_config(env, &q, &ex).contacts {
                    if let rummage_robot::collision::Obstacle::Voxel(ijk) = c.obstacle {
                        let st = states[obs.map.grid.linear(ijk)];
                        let k = match st {
                            rummage_msgs::map::VoxelState::Occluded { direct, .. }
                                if direct == o.id =>
                            {
                                "self-shadow".to_string()
                            }
                            rummage_msgs::map::VoxelState::Occluded { direct, .. } => {
                                format!("shadow-of-{direct}")
                            }
                            s => format!("{s:?}"),
                        };
                        if std::env::var("DIAG_VOX").is_ok() {
                            let c = obs.map.grid.center(ijk);
                            let l = o.pose.inverse_transform_point(&c);
                            let t = g.grasp.inverse_transform_point(&c);
                            eprintln!(
                                "      vox {ijk:?} {st:?} obj-local {:.3?} tool {:.3?}",
                                l.coords.as_slice(),
                                t.coords.as_slice()
                            );
                        }
                        *hist
                            .entry(format!(
                                "{}:{k}",
                                m.link_name(match c.body {
                                    rummage_robot::collision::Body::Link(l) => l,
                                    _ => 0,
                                })
                            ))
                            .or_default() += 1;
                    }
                }
                if std::env::var("DIAG_VERBOSE").is_ok() {
                    eprintln!(
                        "  {} {:?} w={:.3}\n    fast: {fast:?}\n    exact: {exact:?}\n    truth: {gt:?}\n    pre: {pre:?}",
                        g.index, g.kind, g.width,
                    );
                }
                eprintln!(
                    "  {} {:?} w={:.3} contacts fast={} exact={} truth={} pre={:?} voxels {hist:?}",
                    g.index,
                    g.kind,
                    g.width,
                    fast.len(),
                    exact.len(),
                    gt.len(),
                    pre.as_ref().map(|p| (p.0.len(), p.1.len())),
                );
            }
        }
    }
}

/// Diagnostic: plans a pick of every perceived object of a sensed scene
/// (env DIAG_OBJECTS, DIAG_SEEDS) with planner tracing on (`RUST_LOG`).
#[test]
#[ignore]
fn pick_diagnostic() {
    use rummage_msgs::motion::{PlanGoal, PlanOutcome, PlanRequest, PlanResolution};
    let (seeds, objects) = diag_scenes(1, 6);
    let (planner, mcfg) = diag_planner();
    for seed in seeds {
        let (_cell, obs) = sensed(objects, seed);
        let ps = scene_of(&obs, &mcfg);
        let states = obs.map.expand().unwrap();
        let g = obs.map.grid;
        let unknown: Vec<usize> = (0..states.len())
            .filter(|&i| states[i] == rummage_msgs::map::VoxelState::Unknown)
            .collect();
        let top = unknown
            .iter()
            .filter(|&&i| g.ijk(i)[2] + 5 >= g.dims[2])
            .count();
        eprintln!(
            "seed {seed}: {} unknown voxels of {} ({top} in the top 5 layers), grid {:?}",
            unknown.len(),
            states.len(),
            g.dims
        );
        print_diag_voxels(&obs);
        for o in ps.objects() {
            eprintln!(
                "object {} model {:?} at {:?}",
                o.id,
                o.model,
                o.pose.translation.vector.as_slice()
            );
            let req = PlanRequest {
                request_id: o.id.0 as u64,
                map_version: obs.map.version,
                objects_version: obs.objects.version,
                start: obs.joints.positions.clone(),
                held: None,
                goal: PlanGoal::Pick { object: o.id },
                resolution: PlanResolution::default(),
                seed: 1,
                budget_ms: 14_000,
                strict_unseen: false,
            };
            let (out, st) = planner.plan_with_stats(&ps, &req);
            let what = match out {
                PlanOutcome::Planned(_) => "planned".to_string(),
                PlanOutcome::Failed(f) => format!("failed {f:?}"),
            };
            eprintln!(
                "seed {seed} pick {} ({} shell voxels): {what}; {:.2} s, {} rrt iterations, {} checks",
                o.id,
                ps.shell_voxels(o.id),
                st.total_s,
                st.rrt_iterations,
                st.config_checks + st.motion_checks
            );
        }
    }
}

/// Diagnostic: pick every object of a sensed scene, then carry it out of
/// view from the lift's end (RUST_LOG=rummage_motion_planner=trace shows
/// why a transit fails).
#[test]
#[ignore]
fn carry_diagnostic() {
    use rummage_msgs::motion::{HeldObject, PlanGoal, PlanOutcome, PlanRequest, PlanResolution};
    let (seeds, objects) = diag_scenes(1, 6);
    let (planner, mcfg) = diag_planner();
    for seed in seeds {
        let (_cell, obs) = sensed(objects, seed);
        let ps = scene_of(&obs, &mcfg);
        for o in ps.objects() {
            let req = |start: Vec<f64>, held, goal| PlanRequest {
                request_id: o.id.0 as u64,
                map_version: obs.map.version,
                objects_version: obs.objects.version,
                start,
                held,
                goal,
                resolution: PlanResolution::default(),
                seed: 1,
                budget_ms: 14_000,
                strict_unseen: false,
            };
            let pick = planner.plan(
                &ps,
                &req(
                    obs.joints.positions.clone(),
                    None,
                    PlanGoal::Pick { object: o.id },
                ),
            );
            let PlanOutcome::Planned(p) = pick else {
                eprintln!("seed {seed} {}: no pick", o.id);
                continue;
            };
            let lift = p.trajectory.points.last().unwrap().positions.clone();
            let held = HeldObject {
                object: o.id,
                tool_to_object: p.grasp.unwrap(),
                shape: None,
            };
            let (out, st) = planner.plan_with_stats(
                &ps,
                &req(lift, Some(held), PlanGoal::MoveOutOfView { object: o.id }),
            );
            let what = match out {
                PlanOutcome::Planned(_) => "planned".to_string(),
                PlanOutcome::Failed(f) => format!("failed {f:?}"),
            };
            eprintln!(
                "seed {seed} carry {} out of view: {what}; {:.2} s, {} rrt iterations",
                o.id, st.total_s, st.rrt_iterations
            );
        }
    }
}

/// Diagnostic: perceived objects of a sensed scene and their "below" edges.
#[test]
#[ignore]
fn below_diagnostic() {
    let (seeds, objects) = diag_scenes(3, 6);
    for seed in seeds {
        let (_cell, obs) = sensed(objects, seed);
        for o in &obs.objects.objects {
            let s = rummage_task_planner::graph::shape_of(o, &obs.library);
            eprintln!(
                "seed {seed} {} {:?} {:?} at {:?}",
                o.id, o.status, s, o.pose.position
            );
        }
        let c = rummage_task_planner::graph::ContactParams {
            gap: 0.002,
            slack: 0.003,
            max_tilt_rad: 30f64.to_radians(),
        };
        let e = rummage_task_planner::graph::below_edges(&obs.objects, &obs.library, c);
        eprintln!("seed {seed} below edges: {e:?}");
    }
}

/// The three algorithms on generated scenes of 6 to 10 objects: the RC
/// variants retrieve the target on every scene where the random baseline
/// does, with no contact and no refusal. The scenes are ones the random
/// baseline solves (checked: the test fails when it solves none of them).
#[test]
fn rc_variants_retrieve_wherever_random_does() {
    let scenes = [(6, 4), (6, 6), (8, 6), (10, 6)];
    let mut random_solved = 0;
    for (objects, seed) in scenes {
        let (rand, rs) = run(objects, seed, Algorithm::Random);
        eprintln!(
            "{objects} objects, seed {seed}: random {} in {} actions",
            rand.success, rand.actions_executed
        );
        assert_eq!(
            (rs.collisions, rs.refusals),
            (0, 0),
            "random on {objects}/{seed}"
        );
        if !rand.success {
            continue;
        }
        random_solved += 1;
        for alg in [Algorithm::RcHeuristic, Algorithm::RcUniform] {
            let (out, stats) = run(objects, seed, alg);
            eprintln!(
                "{objects} objects, seed {seed}: {alg} {} in {} actions",
                out.success, out.actions_executed
            );
            assert_eq!(
                (stats.collisions, stats.refusals),
                (0, 0),
                "{alg} on {objects}/{seed}"
            );
            assert!(
                out.success,
                "{alg} failed on {objects} objects, seed {seed}, where random succeeded: {:?}",
                out.failure
            );
        }
    }
    assert!(
        random_solved >= 2,
        "random solved only {random_solved} scenes"
    );
}

/// MoveOrPlaceback on a crowded table: after the object is lifted out of
/// view no put-down plans (its old spot is unseen space now), and the
/// robot puts it back by running its pick and lift backwards — through
/// space it has just swept — instead of stopping with the object in hand.
/// The table is kept crowded by sampling with the full padding only (no
/// tight spots, which on this scene leave room to put every object down).
#[test]
fn a_lifted_object_that_cannot_be_put_down_goes_back_by_retracing_its_pick() {
    let cfg = PlannerConfig::default();
    let crowded = PlannerConfig {
        tight_padding: cfg.footprint_padding,
        ..cfg
    };
    let (out, cell) = run_in_cell_with(14, 2, Algorithm::RcHeuristic, 135.0, crowded);
    let stats = cell.stats();
    assert_eq!((stats.collisions, stats.refusals), (0, 0));
    let failure = out.failure.clone().unwrap_or_default();
    assert!(
        !failure.contains("cannot put down"),
        "stopped holding an object: {failure}"
    );
    let retraced: Vec<_> = out
        .state
        .actions
        .iter()
        .filter(|a| a.kind == "place_back" && a.description.contains("retracing"))
        .collect();
    assert!(!retraced.is_empty(), "no retraced put-back: {failure}");
    // Executed, and accepted by the simulator's pre-flight against the
    // true world (no refusal above).
    for a in &retraced {
        assert_eq!(a.outcome, ActionOutcome::Executed, "{}", a.description);
    }
}

/// Diagnostic: for each robot base in `DIAG_BASES` ("x,y,z;x,y,z", world
/// translation of `base_link`), the grasp checks of every perceived object
/// of the sensed scenes (`DIAG_OBJECTS`, `DIAG_SEEDS`): objects with a
/// feasible grasp, grasps with IK, grasps blocked by the environment only.
#[test]
#[ignore]
fn base_diagnostic() {
    use rummage_robot::{CollisionConfig, CollisionModel, RobotModel};
    let (seeds, objects) = diag_scenes(1, 10);
    let (_, mcfg) = diag_planner();
    let bases: Vec<[f64; 3]> = std::env::var("DIAG_BASES")
        .unwrap_or("0.4,0.265,0.25".into())
        .split(';')
        .map(|b| {
            let v: Vec<f64> = b.split(',').map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let scenes: Vec<_> = seeds.iter().map(|&s| sensed(objects, s).1).collect();
    for b in bases {
        let model = RobotModel::sda10f_with_base(
            rummage_geom::Pose {
                position: b,
                orientation: [0.0, 0.0, 0.0, 1.0],
            }
            .to_isometry(),
        )
        .unwrap();
        let cm = CollisionModel::new(model, CollisionConfig::default());
        let planner = rummage_motion_planner::Planner::with_collision_model(
            std::sync::Arc::new(cm),
            mcfg.clone(),
        );
        let (mut objs, mut feasible, mut total, mut with_ik, mut env, mut blocked) =
            (0, 0, 0, 0, 0, 0);
        for obs in &scenes {
            let ps = scene_of(obs, &mcfg);
            for o in ps.objects() {
                objs += 1;
                if let Some(r) = grasp_check(&planner, &ps, obs, o.id) {
                    if std::env::var("DIAG_VERBOSE").is_ok() {
                        eprintln!("  {}: {r:?}", o.id);
                    }
                    feasible += (r.feasible > 0) as usize;
                    total += r.total as usize;
                    with_ik += r.with_ik as usize;
                    env += r.blocked_by_environment as usize;
                    blocked += r
                        .blocked_by
                        .iter()
                        .map(|c| c.grasps as usize)
                        .sum::<usize>();
                }
            }
        }
        eprintln!(
            "base {b:?}: {feasible}/{objs} objects feasible; grasps {total}, with IK {with_ik}, blocked by the environment {env}, object blocks {blocked}"
        );
    }
}

/// Diagnostic: runs rc-heuristic on a generated scene (`DIAG_OBJECTS`,
/// `DIAG_SEEDS`, time limit `DIAG_TIME`, default 120 s), then senses the
/// final state and prints the grasp checks of every perceived object and
/// the state (with occluder sets) of the voxels in `DIAG_VOXELS`.
#[test]
#[ignore]
fn final_state_diagnostic() {
    use rummage_task_planner::cell::Cell;
    let (seeds, objects) = diag_scenes(0, 10);
    let (planner, mcfg) = diag_planner();
    let limit: f64 = std::env::var("DIAG_TIME")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(120.0);
    for seed in seeds {
        let (out, mut cell) = run_in_cell(objects, seed, Algorithm::RcHeuristic, limit);
        eprintln!(
            "seed {seed}: success {} after {} actions ({:?})",
            out.success, out.actions_executed, out.failure
        );
        let obs = cell.sense().unwrap();
        for o in &obs.objects.objects {
            eprintln!(
                "perceived {} {:?} model {:?} at {:.3?}, {} points, visible {:.2}, last seen {} (frame {})",
                o.id,
                o.status,
                o.model,
                o.pose.position,
                o.points.len(),
                o.visible_fraction,
                o.last_seen_seq,
                obs.objects.frame_seq
            );
        }
        print_diag_voxels(&obs);
        let ps = scene_of(&obs, &mcfg);
        for o in ps.objects() {
            eprintln!(
                "object {} (model {:?}, shell {} voxels) at {:.3?}: {:?}",
                o.id,
                o.model,
                ps.shell_voxels(o.id),
                o.pose.translation.vector.as_slice(),
                grasp_check(&planner, &ps, &obs, o.id)
            );
        }
    }
}
