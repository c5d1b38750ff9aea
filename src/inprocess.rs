//! The whole system in one process, without Zenoh: the simulator (robot
//! driver's sim backend), perception, mapping and the motion planner behind
//! the task planner's [`Cell`] trait.
//!
//! Used by tests, benchmarks and the completeness oracle: the same
//! libraries as the services, wired by direct calls. Ground truth stays in
//! the driver's backend: perception only sees rendered frames.

use rayon::prelude::*;
use rummage_mapping::{MappingConfig, OcclusionMap};
use rummage_motion_planner::{Planner, PlannerConfig as MotionConfig, PlanningScene};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{PlanFailure, PlanOutcome, PlanReply, PlanRequest};
use rummage_msgs::objects::{ModelLibrary, PerceivedObjects};
use rummage_msgs::robot::{DriverStats, ExecuteReply, ExecuteRequest, Release};
use rummage_perception::{Perception, PerceptionConfig};
use rummage_robot::collision::{CollisionConfig, CollisionModel};
use rummage_robot::RobotModel;
use rummage_robot_driver::{Driver, MapCheck, RobotBackend, SimBackend};
use rummage_scene::SceneRules;
use rummage_sim::Scene;
use rummage_task_planner::cell::{CameraModel, Cell, CellError, Observation};
use std::sync::Arc;

/// The motion-planner configuration used with the default scene camera:
/// the library's defaults, whose out-of-view pose is for that camera.
pub fn default_motion_config() -> MotionConfig {
    MotionConfig::default()
}

/// Settings of an in-process cell.
#[derive(Clone, Debug, Default)]
pub struct InProcessConfig {
    /// Perception settings.
    pub perception: PerceptionConfig,
    /// Mapping settings.
    pub mapping: MappingConfig,
    /// Motion-planner settings.
    pub motion: Option<MotionConfig>,
    /// Planning "workers": requests of one batch are planned on this many threads.
    pub workers: usize,
    /// Obstacle rules of the driver's map pre-flight; `None`: the motion
    /// planner's.
    pub map_rules: Option<SceneRules>,
}

/// Sense → perceive → map → plan → execute, all in this process.
pub struct InProcessCell {
    driver: Driver<SimBackend>,
    perception: Perception,
    map: OcclusionMap,
    planner: Planner,
    motion: MotionConfig,
    library: ModelLibrary,
    latest: Option<(PerceivedObjects, VoxelMap, Arc<PlanningScene>)>,
    /// The driver's last release told to perception.
    last_release: Option<Release>,
    workers: usize,
    pool: rayon::ThreadPool,
    /// Planning time spent inside this cell (s).
    pub planning_s: f64,
}

impl InProcessCell {
    /// A cell around `scene` with the default robot.
    pub fn new(scene: Scene, cfg: InProcessConfig) -> anyhow::Result<Self> {
        let library = scene.library();
        let robot = RobotModel::default_sda10f();
        let backend = SimBackend::new(scene, robot.clone());
        let motion = cfg.motion.clone().unwrap_or_else(default_motion_config);
        let workers = cfg.workers.max(1);
        let rules = cfg
            .map_rules
            .clone()
            .unwrap_or_else(|| motion.scene_rules());
        let map_check = MapCheck::new(
            rules,
            CollisionModel::new(robot, CollisionConfig::default()),
            library.clone(),
        );
        Ok(InProcessCell {
            driver: Driver::new(backend, map_check),
            perception: Perception::new(cfg.perception.clone(), library.clone())?,
            map: OcclusionMap::new(cfg.mapping.clone(), library.clone())?,
            planner: Planner::new(motion.clone()),
            motion,
            library,
            latest: None,
            last_release: None,
            workers,
            pool: rayon::ThreadPoolBuilder::new()
                .num_threads(workers)
                .build()?,
            planning_s: 0.0,
        })
    }

    /// The driver (ground-truth counters).
    pub fn driver(&self) -> &Driver<SimBackend> {
        &self.driver
    }

    /// Driver counters.
    pub fn stats(&self) -> DriverStats {
        self.driver.stats()
    }
}

impl Cell for InProcessCell {
    fn sense(&mut self) -> Result<Observation, CellError> {
        // As the perception service does: a release the driver reports is
        // told to perception before the frame that follows it, so an
        // object put down where the arm still hides it stays known.
        let joints = self.driver.backend().joint_state();
        if let Some(r) = joints
            .last_release
            .filter(|r| Some(*r) != self.last_release)
        {
            self.last_release = Some(r);
            self.perception.released(r.object, r.pose);
        }
        let frame = self
            .driver
            .backend_mut()
            .capture(true)
            .ok_or_else(|| CellError::Sense("no camera".into()))?;
        // As the perception service does: what the gripper holds is
        // masked like the robot.
        let holding = joints.held.map(|h| {
            let t = self
                .planner
                .collision_model()
                .model()
                .tool_pose(&joints.positions)
                .translation
                .vector;
            (h, [t.x, t.y, t.z])
        });
        let out = self
            .perception
            .process_holding(&frame, None, holding)
            .map_err(|e| CellError::Sense(e.to_string()))?;
        self.map
            .update(&out.labelled)
            .map_err(|e| CellError::Sense(e.to_string()))?;
        let map = self.map.to_message();
        let scene = PlanningScene::build(
            &self.library,
            &out.objects,
            Some(&map),
            &self.motion.scene_rules(),
        )
        .map_err(|e| CellError::Sense(format!("planning scene: {e}")))?;
        // The driver's map pre-flight gets the same messages a service
        // driver subscribes to.
        let check = self.driver.map_check_mut();
        check.observe_objects(out.objects.clone());
        check.observe_map(map.clone());
        self.latest = Some((out.objects.clone(), map.clone(), Arc::new(scene)));
        Ok(Observation {
            library: self.library.clone(),
            objects: out.objects,
            map,
            joints,
            camera: CameraModel {
                intrinsics: frame.intrinsics,
                pose: frame.camera_pose,
            },
        })
    }

    fn plan(&mut self, requests: Vec<PlanRequest>) -> Vec<Result<PlanReply, CellError>> {
        let Some((objects, map, scene)) = &self.latest else {
            return requests
                .into_iter()
                .map(|_| Err(CellError::Plan("nothing sensed yet".into())))
                .collect();
        };
        let t = std::time::Instant::now();
        let planner = &self.planner;
        let replies = self.pool.install(|| {
            requests
                .par_iter()
                .map(|r| {
                    let t0 = std::time::Instant::now();
                    let outcome =
                        if r.map_version != map.version || r.objects_version != objects.version {
                            PlanOutcome::Failed(PlanFailure::StaleMap {
                                requested: r.map_version,
                                latest: map.version,
                            })
                        } else {
                            planner.plan(scene, r)
                        };
                    Ok(PlanReply {
                        request_id: r.request_id,
                        worker: "in-process".into(),
                        outcome,
                        planning_ms: t0.elapsed().as_secs_f64() * 1e3,
                    })
                })
                .collect()
        });
        self.planning_s += t.elapsed().as_secs_f64();
        replies
    }

    fn execute(&mut self, request: ExecuteRequest) -> Result<ExecuteReply, CellError> {
        Ok(self.driver.execute(&request))
    }

    fn workers(&self) -> usize {
        self.workers
    }
}
