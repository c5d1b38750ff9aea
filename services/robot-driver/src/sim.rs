//! The simulator backend: owns the simulated world and its camera.
//!
//! Gripper events name perception's object ids, which the simulator does
//! not know; an `Attach` grasps the true object the closing fingers
//! enclose: the line between the finger pads through the grasp centre
//! passes through it, or the one [`MIN_PAD_OVERLAP`] short of the
//! fingertips does (a fingertip grasp: at least that much pad overlaps
//! it), and it fits between the open fingers (sticking out past neither by more than
//! [`ENCLOSURE_TOLERANCE`]); of several, the one nearest to where the
//! planner believes the object is (tool pose × `tool_to_object`). A
//! `Detach` releases the held object where the gripper holds it; it
//! settles onto the support below, and a release that needs more than
//! [`MAX_SETTLE`] to settle (a drop, or a push into the support) is a
//! collision.
//!
//! Pre-flight, before anything moves, checks against the **true** world:
//! - every segment with the robot crate's continuous exact check
//!   ([`rummage_robot::collision::sweep`]): every instant of the motion,
//!   the whole held object (shrunk by [`CONTACT_TOLERANCE`], as it rests
//!   on its support), workspace boxes and every object, hidden ones
//!   included;
//! - every grasp (the fingers enclose an object that supports nothing)
//!   and every put-down (where it settles, the world's rules: upright,
//!   inside the workspace, no interpenetration, stably supported).

use crate::backend::{BackendError, JointLimits, RobotBackend};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d_f64::query::intersection_test;
use parry3d_f64::shape::Segment;
use rummage_geom::{GridSpec, Pose};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::objects::PerceivedObjects;
use rummage_msgs::robot::{GripperAction, JointState, JointTrajectory, Release};
use rummage_msgs::sensor::RgbdFrame;
use rummage_msgs::ObjectId;
use rummage_robot::collision::{CheckOptions, CollisionModel, ExemptScope, Exemption};
use rummage_robot::environment::{EnvObject, Environment, HeldObject, WorkspaceBox};
use rummage_robot::sda10f::{
    finger_opening_for, width_between_fingers, FINGER_REACH, MIN_PAD_OVERLAP,
};
use rummage_robot::RobotModel;
use rummage_scene::synthetic::{self, TruthObject};
use rummage_sim::{Renderable, Scene, World};

/// Largest distance (m) a released object may move to settle onto its
/// support (a drop, or a rise out of it); more is a collision.
pub const MAX_SETTLE: f64 = 0.002;
/// The held object is checked shrunk by this much on every side (m): it
/// starts on, and is set down onto, its support, where the exact distance
/// is 0. Anything deeper than this into the held object is a collision.
pub const CONTACT_TOLERANCE: f64 = 0.001;
/// How far (m) an object may stick out past a finger's plane (the fingers
/// open as the object needs) for a grasp to hold it.
pub const ENCLOSURE_TOLERANCE: f64 = 0.001;

/// The simulated robot, world and camera.
pub struct SimBackend {
    world: World,
    collision: CollisionModel,
    q: Vec<f64>,
    seq: u64,
    stamp_ns: u64,
    retrieved: bool,
    /// The planner's id of the held object (the attach event's), reported
    /// in joint states: the true id never leaves the simulator.
    held_as: Option<ObjectId>,
    /// The held object's pose in the tool frame, as the attach event named
    /// it (the planner's estimate).
    held_grasp: Option<Isometry3<f64>>,
    /// The last release (see [`Release`]).
    last_release: Option<Release>,
}

impl SimBackend {
    /// A simulator of `scene` with the robot at its home configuration.
    pub fn new(scene: Scene, robot: RobotModel) -> Self {
        let q = robot.home().to_vec();
        let collision = CollisionModel::new(robot, Default::default());
        let mut world = World::new(scene);
        world.set_joints(&q);
        SimBackend {
            world,
            collision,
            q,
            seq: 0,
            stamp_ns: 0,
            retrieved: false,
            held_as: None,
            held_grasp: None,
            last_release: None,
        }
    }

    /// The simulated world (ground truth).
    pub fn world(&self) -> &World {
        &self.world
    }

    fn model(&self) -> &RobotModel {
        self.collision.model()
    }

    /// What a perfect perception and mapping of the true world would
    /// publish, numbered `version`: every object recognised at its true
    /// pose and the voxel map of `grid` seen from the scene's camera
    /// ([`rummage_scene::synthetic`]), the held object left out (the task
    /// planner looks with it out of the camera's view). For tests of the
    /// map pre-flight that need a map to agree with the truth.
    pub fn perfect_view(&self, grid: GridSpec, version: u64) -> (PerceivedObjects, VoxelMap) {
        let scene = self.world.scene();
        let held = self.world.held().map(|h| h.0);
        let truth: Vec<TruthObject> = self
            .world
            .objects()
            .filter(|(id, _, _)| Some(*id) != held)
            .filter_map(|(id, shape, pose)| {
                let model = scene.objects.iter().find(|o| o.id == id)?.model;
                Some(TruthObject {
                    id,
                    model,
                    shape,
                    pose: Pose::from_isometry(&pose),
                })
            })
            .collect();
        let eye = scene.camera.pose.position;
        (
            synthetic::perceived_objects(&truth, version),
            synthetic::voxel_map(&truth, grid, eye, version, version),
        )
    }

    /// The robot's links as renderables for the camera (the held object is a world object).
    pub fn robot_renderables(&self) -> Vec<Renderable> {
        rummage_sim::robot_renderables(self.model(), &self.q, [200, 200, 210])
    }

    /// Renders the camera at its native size, robot included.
    pub fn render_frame(&mut self, with_segmentation: bool) -> RgbdFrame {
        let cam = self.world.scene().camera.clone();
        let robot = self.robot_renderables();
        let view = self
            .world
            .render(cam.intrinsics.width, cam.intrinsics.height, &robot);
        self.seq += 1;
        view.to_frame(&cam, self.seq, self.stamp_ns, true, with_segmentation)
    }

    fn environment(&self, except: Option<ObjectId>) -> Environment {
        let mut env = Environment::new();
        for b in &self.world.scene().workspace.boxes {
            let h = Vector3::from(b.size) * 0.5;
            env.add_box(WorkspaceBox {
                pose: Isometry3::translation(b.center[0], b.center[1], b.center[2]),
                half_extents: h,
            });
        }
        for (id, shape, pose) in self.world.objects() {
            if Some(id) != except {
                env.add_object(EnvObject {
                    id: id.0,
                    shape,
                    pose,
                });
            }
        }
        env
    }

    /// The true object the fingers enclose when they close with the tool at
    /// `q` (see the module documentation); the error says why none.
    fn enclosed_object(
        &self,
        q: &[f64],
        tool_to_object: &Isometry3<f64>,
    ) -> Result<(ObjectId, Isometry3<f64>), String> {
        let tool = self.model().tool_pose(q);
        let believed = Point3::from((tool * tool_to_object).translation.vector);
        let held = self.world.held().map(|h| h.0);
        let mut best: Option<(f64, ObjectId, Isometry3<f64>)> = None;
        let mut sticks_out = Vec::new();
        for (id, shape, pose) in self.world.objects() {
            if Some(id) == held {
                continue;
            }
            let tf = tool.inverse() * pose;
            let open = finger_opening_for(&shape, &tf);
            let (ps, local) = shape.to_parry();
            let between = [0.0, FINGER_REACH - MIN_PAD_OVERLAP].iter().any(|&z| {
                let pads = Segment::new(
                    Point3::new(0.0, -open / 2.0, z),
                    Point3::new(0.0, open / 2.0, z),
                );
                intersection_test(&Isometry3::identity(), &pads, &(tf * local), ps.as_ref())
                    .unwrap_or(false)
            });
            if !between {
                continue;
            }
            let half = width_between_fingers(&shape, &tf) / 2.0;
            let out = tf.translation.y.abs() + half - open / 2.0;
            if out > ENCLOSURE_TOLERANCE {
                sticks_out.push(format!("{id} sticks out {:.1} mm past a finger", out * 1e3));
                continue;
            }
            let d = (Point3::from(pose.translation.vector) - believed).norm();
            if best.as_ref().is_none_or(|b| d < b.0) {
                best = Some((d, id, tf));
            }
        }
        best.map(|(_, id, tf)| (id, tf)).ok_or_else(|| {
            if sticks_out.is_empty() {
                "the fingers enclose no object".to_string()
            } else {
                format!("the fingers enclose no object ({})", sticks_out.join(", "))
            }
        })
    }

    /// Where a released object comes to rest: upright, on the highest
    /// support under it within [`MAX_SETTLE`] below its bottom (the table
    /// or an object's top); an error when it would have to move more than
    /// [`MAX_SETTLE`] to get there.
    fn settle(&self, id: ObjectId, pose: &Isometry3<f64>) -> Result<Isometry3<f64>, String> {
        let shape = self
            .world
            .shape(id)
            .unwrap_or(rummage_geom::Shape::Box { size: [0.01; 3] });
        let yaw = pose.rotation.euler_angles().2;
        let (x, y) = (pose.translation.x, pose.translation.y);
        let bottom = pose.translation.z - shape.height() * 0.5;
        let mut support = self.world.scene().workspace.table_z();
        for (other, s, p) in self.world.objects() {
            if other == id {
                continue;
            }
            let top = p.translation.z + s.height() * 0.5;
            let dxy = ((p.translation.x - x).powi(2) + (p.translation.y - y).powi(2)).sqrt();
            if top <= bottom + MAX_SETTLE
                && top > support
                && dxy < s.footprint_radius() + shape.footprint_radius()
            {
                support = top;
            }
        }
        let gap = bottom - support;
        if gap.abs() > MAX_SETTLE {
            return Err(format!(
                "{id} released {:.1} mm {} its support (more than {:.0} mm to settle)",
                gap.abs() * 1e3,
                if gap > 0.0 { "above" } else { "into" },
                MAX_SETTLE * 1e3
            ));
        }
        Ok(Isometry3::from_parts(
            nalgebra::Translation3::new(x, y, support + shape.height() * 0.5),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        ))
    }

    /// Checks every segment of the trajectory against the true world.
    fn check(&self, t: &JointTrajectory) -> Result<(), BackendError> {
        let model = self.model();
        let mut held: Option<(ObjectId, Isometry3<f64>)> = self.world.held();
        let mut detached: Option<ObjectId> = None;
        let mut exempt: Option<ObjectId> = None;
        let mut events = t.events.iter().peekable();
        let mut env = self.environment(held.map(|h| h.0));
        // The gripper opens only as wide as the object it holds or is about
        // to grasp needs, for the whole trajectory (as the planner assumes).
        let opening = self.opening_for(t, held);
        for i in 0..t.points.len() {
            // Events at waypoint i change what is held after it.
            let mut attach_here = None;
            while let Some(e) = events.peek() {
                if e.at_point as usize != i {
                    break;
                }
                match &e.action {
                    GripperAction::Attach { tool_to_object, .. } => {
                        let q = &t.points[i].positions;
                        let (id, tool_to_true) = self
                            .enclosed_object(q, &tool_to_object.to_isometry())
                            .map_err(|e| {
                                BackendError::Refused(format!("grasp at waypoint {i}: {e}"))
                            })?;
                        self.world.check_grasp(id).map_err(|e| {
                            BackendError::Refused(format!("grasp at waypoint {i}: {e}"))
                        })?;
                        attach_here = Some((id, tool_to_true));
                    }
                    GripperAction::Detach { .. } => {
                        detached = held.map(|h| h.0);
                    }
                }
                events.next();
            }
            if let Some(a) = attach_here {
                // The approach to this waypoint may touch the grasped object with the fingers.
                if i > 0 {
                    self.segment(&env, t, i - 1, held, Some(a.0), opening)?;
                }
                held = Some(a);
                env = self.environment(Some(a.0));
                exempt = Some(a.0);
                continue;
            }
            if let Some(d) = detached.take() {
                if i > 0 {
                    self.segment(&env, t, i - 1, held, exempt, opening)?;
                }
                // Released: the object joins the environment where it settles.
                let tool = model.tool_pose(&t.points[i].positions);
                let at = held.map(|h| tool * h.1).unwrap_or_else(Isometry3::identity);
                let rest = self.settle(d, &at).map_err(|e| {
                    BackendError::Collision(format!("release at waypoint {i}: {e}"))
                })?;
                self.world
                    .check_placement(d, &rest)
                    .map_err(|e| BackendError::Refused(format!("put-down at waypoint {i}: {e}")))?;
                held = None;
                env = self.environment(None);
                let shape = self
                    .world
                    .shape(d)
                    .unwrap_or(rummage_geom::Shape::Box { size: [0.01; 3] });
                // The object now rests where it settled, not where it was picked.
                env.objects.retain(|o| o.id != d.0);
                env.objects.push(EnvObject {
                    id: d.0,
                    shape,
                    pose: rest,
                });
                exempt = Some(d);
                continue;
            }
            if i > 0 {
                self.segment(&env, t, i - 1, held, exempt, opening)?;
                // The exemption lasts one segment beyond the grasp or release point.
                exempt = None;
            }
        }
        Ok(())
    }

    /// Finger opening for a trajectory: from the object held at its start or
    /// grasped by its first attach event; `None` (widest) otherwise.
    fn opening_for(
        &self,
        t: &JointTrajectory,
        held: Option<(ObjectId, Isometry3<f64>)>,
    ) -> Option<f64> {
        let shape_of = |id: ObjectId| self.world.shape(id);
        if let Some((id, tf)) = held {
            return shape_of(id).map(|s| finger_opening_for(&s, &tf));
        }
        t.events.iter().find_map(|e| match &e.action {
            GripperAction::Attach { tool_to_object, .. } => {
                let q = &t.points.get(e.at_point as usize)?.positions;
                let (id, tf) = self
                    .enclosed_object(q, &tool_to_object.to_isometry())
                    .ok()?;
                shape_of(id).map(|s| finger_opening_for(&s, &tf))
            }
            GripperAction::Detach { .. } => None,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn segment(
        &self,
        env: &Environment,
        t: &JointTrajectory,
        i: usize,
        held: Option<(ObjectId, Isometry3<f64>)>,
        exempt: Option<ObjectId>,
        opening: Option<f64>,
    ) -> Result<(), BackendError> {
        let (q0, q1) = (&t.points[i].positions, &t.points[i + 1].positions);
        let opts = CheckOptions {
            held: held.map(|(id, tf)| {
                let shape = self
                    .world
                    .shape(id)
                    .unwrap_or(rummage_geom::Shape::Box { size: [0.01; 3] });
                HeldObject {
                    id: id.0,
                    shape: shrunk(shape, CONTACT_TOLERANCE),
                    tool_from_object: tf,
                }
            }),
            exemptions: exempt
                .map(|o| {
                    vec![Exemption {
                        object: o.0,
                        scope: ExemptScope::Fingers,
                    }]
                })
                .unwrap_or_default(),
            all_contacts: false,
            skip_self: false,
            one_voxel_per_group: false,
        };
        let r = self
            .collision
            .with_opening(opening)
            .swept_check_motion(env, q0, q1, &opts);
        if r.is_free() {
            Ok(())
        } else {
            let what = match &r {
                rummage_robot::collision::MotionCheck::Collision { report, .. } => {
                    report.describe(self.model()).join("; ")
                }
                _ => String::new(),
            };
            Err(BackendError::Collision(format!(
                "segment {i}→{}: {what}",
                i + 1
            )))
        }
    }
}

/// `shape` shrunk by `by` on every side.
fn shrunk(shape: rummage_geom::Shape, by: f64) -> rummage_geom::Shape {
    match shape {
        rummage_geom::Shape::Box { size } => rummage_geom::Shape::Box {
            size: size.map(|s| (s - 2.0 * by).max(by)),
        },
        rummage_geom::Shape::Cylinder { radius, height } => rummage_geom::Shape::Cylinder {
            radius: (radius - by).max(by),
            height: (height - 2.0 * by).max(by),
        },
    }
}

impl RobotBackend for SimBackend {
    fn limits(&self) -> JointLimits {
        JointLimits::of(self.model())
    }

    fn joint_state(&self) -> JointState {
        JointState {
            stamp_ns: self.stamp_ns,
            names: self
                .model()
                .active_joint_names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            positions: self.q.clone(),
            velocities: vec![0.0; self.q.len()],
            held: self.world.held().and(self.held_as),
            last_release: self.last_release,
        }
    }

    fn preflight(&self, t: &JointTrajectory) -> Result<(), BackendError> {
        self.check(t)
    }

    fn execute(&mut self, t: &JointTrajectory) -> Result<f64, BackendError> {
        let mut events = t.events.iter().peekable();
        for (i, p) in t.points.iter().enumerate() {
            self.q.clone_from(&p.positions);
            self.world.set_joints(&self.q);
            let tool = self.model().tool_pose(&self.q);
            self.world.move_held(&tool);
            while let Some(e) = events.peek() {
                if e.at_point as usize != i {
                    break;
                }
                match &e.action {
                    GripperAction::Attach {
                        object,
                        tool_to_object,
                    } => {
                        let (id, tf) = self
                            .enclosed_object(&self.q, &tool_to_object.to_isometry())
                            .map_err(|e| {
                                BackendError::Failed(format!("grasp at waypoint {i}: {e}"))
                            })?;
                        self.world
                            .attach(id, tf)
                            .map_err(|e| BackendError::Failed(e.to_string()))?;
                        self.held_as = Some(*object);
                        self.held_grasp = Some(tool_to_object.to_isometry());
                    }
                    GripperAction::Detach { .. } => {
                        if let Some((id, tf)) = self.world.held() {
                            let rest = self
                                .settle(id, &(tool * tf))
                                .map_err(|e| BackendError::Failed(format!("release: {e}")))?;
                            self.world
                                .place(id, &rest)
                                .map_err(|e| BackendError::Failed(e.to_string()))?;
                        }
                        // Where the trajectory put it, as a real driver
                        // knows it: the commanded tool pose and grasp.
                        if let (Some(object), Some(grasp)) = (self.held_as, self.held_grasp) {
                            self.last_release = Some(Release {
                                object,
                                pose: Pose::from_isometry(&(tool * grasp)),
                                count: self.last_release.map_or(1, |r| r.count + 1),
                            });
                        }
                        self.held_as = None;
                        self.held_grasp = None;
                    }
                }
                events.next();
            }
        }
        // Retrieved: the target is held outside the workspace volume.
        if let Some((id, _)) = self.world.held() {
            if id == self.world.scene().target {
                let p = self
                    .world
                    .pose(id)
                    .map(|p| p.translation.vector)
                    .unwrap_or_default();
                let ws = &self.world.scene().workspace;
                let inside = p.x >= ws.min[0]
                    && p.x <= ws.max[0]
                    && p.y >= ws.min[1]
                    && p.y <= ws.max[1]
                    && p.z <= ws.max[2];
                if !inside {
                    self.retrieved = true;
                }
            }
        }
        let dt = t.duration_s();
        self.stamp_ns += (dt * 1e9) as u64;
        Ok(dt)
    }

    fn capture(&mut self, with_segmentation: bool) -> Option<RgbdFrame> {
        Some(self.render_frame(with_segmentation))
    }

    fn target_retrieved(&self) -> bool {
        self.retrieved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shrunk_shape_loses_the_same_on_every_side() {
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        let b = rummage_geom::Shape::Box {
            size: [0.04, 0.03, 0.1],
        };
        let rummage_geom::Shape::Box { size } = shrunk(b, 0.001) else {
            panic!("a box stays a box")
        };
        assert!(close(&size, &[0.038, 0.028, 0.098]), "{size:?}");
        let c = rummage_geom::Shape::Cylinder {
            radius: 0.02,
            height: 0.1,
        };
        let rummage_geom::Shape::Cylinder { radius, height } = shrunk(c, 0.001) else {
            panic!("a cylinder stays a cylinder")
        };
        assert!(close(&[radius, height], &[0.019, 0.098]));
    }
}
