//! Shared helpers: simulated scenes → messages → planning scenes, and an
//! independent ground-truth check of trajectories.

#![allow(dead_code)]

use nalgebra::Isometry3;
use rummage_geom::{Pose, Shape};
use rummage_motion_planner::synthetic::{
    paper_grid, perceived_objects, voxel_map, TruthObject, PAPER_CAMERA,
};
use rummage_motion_planner::{default_collision_model, Planner, PlannerConfig, PlanningScene};
use rummage_msgs::motion::{PlanGoal, PlanRequest, PlanResolution};
use rummage_msgs::objects::ModelLibrary;
use rummage_msgs::robot::{GripperAction, JointTrajectory};
use rummage_msgs::ObjectId;
use rummage_robot::collision::{CheckOptions, ExemptScope, Exemption, MotionCheck};
use rummage_robot::environment::{EnvObject, Environment, HeldObject, WorkspaceBox};
use rummage_robot::sda10f::START_CONFIG;
use rummage_robot::CollisionModel;
use rummage_sim::{generate, GenerateOptions, Scene};
use std::sync::{Arc, OnceLock};

pub fn cm() -> Arc<CollisionModel> {
    static CM: OnceLock<Arc<CollisionModel>> = OnceLock::new();
    CM.get_or_init(|| Arc::new(default_collision_model()))
        .clone()
}

pub fn planner() -> Planner {
    Planner::with_collision_model(cm(), PlannerConfig::default())
}

pub struct Problem {
    pub sim: Scene,
    pub truth: Vec<TruthObject>,
    pub library: ModelLibrary,
    pub scene: PlanningScene,
}

pub fn truth_of(sim: &Scene) -> Vec<TruthObject> {
    sim.objects
        .iter()
        .map(|o| TruthObject {
            id: o.id,
            model: o.model,
            shape: sim.shape_of(o),
            pose: o.pose,
        })
        .collect()
}

pub fn problem_from(sim: Scene, cfg: &PlannerConfig) -> Problem {
    let truth = truth_of(&sim);
    let library = sim.library();
    let objects = perceived_objects(&truth, 1);
    let map = voxel_map(&truth, paper_grid(), PAPER_CAMERA, 1, 1);
    let scene = PlanningScene::build(&library, &objects, Some(&map), &cfg.scene_rules()).unwrap();
    Problem {
        sim,
        truth,
        library,
        scene,
    }
}

pub fn problem(seed: u64, objects: usize) -> Problem {
    let sim = generate(&GenerateOptions {
        objects,
        seed,
        ..Default::default()
    })
    .unwrap();
    problem_from(sim, &PlannerConfig::default())
}

pub fn request(goal: PlanGoal, seed: u64) -> PlanRequest {
    PlanRequest {
        request_id: seed,
        map_version: 1,
        objects_version: 1,
        start: START_CONFIG.to_vec(),
        held: None,
        goal,
        resolution: PlanResolution::default(),
        seed,
        budget_ms: 0,
        strict_unseen: false,
    }
}

/// Ground-truth environment: the simulator's boxes and objects (no voxels).
pub fn truth_env(sim: &Scene) -> Environment {
    let mut env = Environment::new();
    for b in &sim.workspace.boxes {
        let h = [b.size[0] / 2.0, b.size[1] / 2.0, b.size[2] / 2.0];
        env.add_box(WorkspaceBox::aabb(
            [b.center[0] - h[0], b.center[1] - h[1], b.center[2] - h[2]],
            [b.center[0] + h[0], b.center[1] + h[1], b.center[2] + h[2]],
        ));
    }
    for o in &sim.objects {
        env.add_object(EnvObject::new(o.id.0, sim.shape_of(o), &o.pose));
    }
    env
}

fn trimmed(shape: Shape, t2o: Isometry3<f64>, cut: f64) -> (Shape, Isometry3<f64>) {
    let s = match shape {
        Shape::Box { size } => Shape::Box {
            size: [size[0], size[1], size[2] - cut],
        },
        Shape::Cylinder { radius, height } => Shape::Cylinder {
            radius,
            height: height - cut,
        },
    };
    (s, t2o * Isometry3::translation(0.0, 0.0, cut / 2.0))
}

/// Independent dense exact check of a trajectory against ground truth.
/// Held objects are checked with their full shape, except on vertical tool
/// motions (lift and place descent), where the bottom `cut` may touch the
/// support. The grasped object may touch the fingers at the attach point;
/// a released object may touch the fingers afterwards.
pub fn truth_check(
    cm: &CollisionModel,
    sim: &Scene,
    traj: &JointTrajectory,
    held_at_start: Option<(ObjectId, Pose)>,
    cut: f64,
) -> Result<(), String> {
    let model = cm.model();
    let mut env = truth_env(sim);
    let shape = |id: ObjectId| sim.shape_of(sim.object(id).unwrap());
    let mut held: Option<HeldObject> = held_at_start.map(|(id, p)| HeldObject {
        id: id.0,
        shape: shape(id),
        tool_from_object: p.to_isometry(),
    });
    if let Some(h) = &held {
        env.objects.retain(|o| o.id != h.id);
    }
    let mut released: Option<u32> = None;
    // The gripper opens only as wide as the grasp needs (the planner's and
    // executor's shared rule), derived from the held or grasped object.
    let open = held
        .as_ref()
        .map(|h| (h.shape, h.tool_from_object))
        .or_else(|| {
            traj.events.iter().find_map(|e| match &e.action {
                GripperAction::Attach {
                    object,
                    tool_to_object,
                } => Some((shape(*object), tool_to_object.to_isometry())),
                _ => None,
            })
        })
        .map(|(s, t)| rummage_robot::sda10f::finger_opening_for(&s, &t));
    let cm = cm.with_opening(open);
    let pts = &traj.points;
    if pts.is_empty() {
        return Err("empty trajectory".into());
    }
    for k in 0..pts.len() - 1 {
        let (q0, q1) = (&pts[k].positions, &pts[k + 1].positions);
        let attach_next = traj.events.iter().find_map(|e| match &e.action {
            GripperAction::Attach { object, .. } if e.at_point as usize == k + 1 => Some(*object),
            _ => None,
        });
        let mut opts = CheckOptions {
            held: held.clone(),
            ..Default::default()
        };
        if let Some(r) = released {
            opts.exemptions.push(Exemption {
                object: r,
                scope: ExemptScope::Fingers,
            });
        }
        let mut res = cm.exact_check_motion(&env, q0, q1, &opts);
        if let (MotionCheck::Collision { t, .. }, Some(obj)) = (&res, attach_next) {
            if *t >= 1.0 - 1e-12 {
                let mut o2 = opts.clone();
                o2.exemptions.push(Exemption {
                    object: obj.0,
                    scope: ExemptScope::Fingers,
                });
                if cm.exact_check_config(&env, q1, &o2).is_free() {
                    res = MotionCheck::Free;
                }
            }
        }
        if let (MotionCheck::Collision { .. }, Some(h)) = (&res, &held) {
            let a = model.tool_pose(q0).translation.vector;
            let b = model.tool_pose(q1).translation.vector;
            let vertical = (a.xy() - b.xy()).norm() < 2e-3;
            if vertical {
                let (s, t) = trimmed(h.shape, h.tool_from_object, cut);
                let o2 = CheckOptions {
                    held: Some(HeldObject {
                        id: h.id,
                        shape: s,
                        tool_from_object: t,
                    }),
                    ..opts.clone()
                };
                res = cm.exact_check_motion(&env, q0, q1, &o2);
            }
        }
        if let MotionCheck::Collision { t, report, .. } = res {
            return Err(format!(
                "segment {k} at t = {t:.3}: {:?}",
                report.describe(model)
            ));
        }
        for e in traj.events.iter().filter(|e| e.at_point as usize == k + 1) {
            match &e.action {
                GripperAction::Attach {
                    object,
                    tool_to_object,
                } => {
                    held = Some(HeldObject {
                        id: object.0,
                        shape: shape(*object),
                        tool_from_object: tool_to_object.to_isometry(),
                    });
                    env.objects.retain(|o| o.id != object.0);
                }
                GripperAction::Detach { object } => {
                    let h = held.take().expect("detach while holding");
                    assert_eq!(h.id, object.0);
                    env.objects.retain(|o| o.id != object.0);
                    env.add_object(EnvObject {
                        id: object.0,
                        shape: h.shape,
                        pose: model.tool_pose(q1) * h.tool_from_object,
                    });
                    released = Some(object.0);
                }
            }
        }
    }
    Ok(())
}
