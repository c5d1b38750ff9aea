//! The map pre-flight with no ground truth: a backend that, like
//! hardware, knows nothing of the world and executes whatever reaches it.

mod common;
use common::req;
use rummage_geom::GridSpec;
use rummage_msgs::map::{VoxelMap, VoxelState};
use rummage_msgs::objects::PerceivedObjects;
use rummage_msgs::robot::{ExecuteOutcome, JointState, JointTrajectory, TrajectoryPoint};
use rummage_msgs::ObjectId;
use rummage_robot::collision::CollisionModel;
use rummage_robot::dynamics::min_jerk_samples;
use rummage_robot::RobotModel;
use rummage_robot_driver::{BackendError, Driver, JointLimits, MapCheck, RobotBackend};
use rummage_scene::SceneRules;

/// A robot with no world model: it moves wherever it is told.
struct Blind {
    robot: RobotModel,
    q: Vec<f64>,
    moves: usize,
}

impl RobotBackend for Blind {
    fn limits(&self) -> JointLimits {
        JointLimits::of(&self.robot)
    }

    fn joint_state(&self) -> JointState {
        JointState {
            stamp_ns: 0,
            names: self.limits().names,
            positions: self.q.clone(),
            velocities: vec![0.0; self.q.len()],
            held: None,
            last_release: None,
        }
    }

    fn execute(&mut self, t: &JointTrajectory) -> Result<f64, BackendError> {
        self.q = t
            .points
            .last()
            .map(|p| p.positions.clone())
            .unwrap_or_default();
        self.moves += 1;
        Ok(t.duration_s())
    }
}

fn driver() -> Driver<Blind> {
    let robot = RobotModel::default_sda10f();
    let check = MapCheck::new(
        SceneRules::default(),
        CollisionModel::new(robot.clone(), Default::default()),
        Default::default(),
    );
    let q = robot.home().to_vec();
    Driver::new(Blind { robot, q, moves: 0 }, check)
}

/// A shoulder swing from home, 4 s rest to rest.
fn swing(d: &Driver<Blind>) -> (JointTrajectory, Vec<f64>) {
    let js = d.backend().joint_state();
    let mut to = js.positions.clone();
    to[0] += 0.6;
    to[1] += 0.4;
    let points = min_jerk_samples(&js.positions, &to, 4.0)
        .into_iter()
        .map(|(t, positions)| TrajectoryPoint {
            positions,
            velocities: vec![],
            time_from_start_s: t,
        })
        .collect();
    let mid: Vec<f64> = js
        .positions
        .iter()
        .zip(&to)
        .map(|(a, b)| 0.5 * (a + b))
        .collect();
    (
        JointTrajectory {
            joint_names: js.names,
            points,
            events: vec![],
        },
        mid,
    )
}

/// A map of `grid`, every voxel free but those within 2 cm of `around`,
/// which an unknown object hides; with empty perceived objects.
fn map(version: u64, grid: GridSpec, around: Option<[f64; 3]>) -> (PerceivedObjects, VoxelMap) {
    let states: Vec<VoxelState> = (0..grid.len())
        .map(|i| {
            let c = grid.center(grid.ijk(i));
            match around {
                Some(p) if (c - nalgebra::Point3::from(p)).abs().max() < 0.02 => {
                    VoxelState::Occluded {
                        direct: ObjectId(99),
                        set: 0,
                    }
                }
                _ => VoxelState::Free,
            }
        })
        .collect();
    let objects = PerceivedObjects {
        version,
        frame_seq: version,
        objects: vec![],
        discovered: vec![],
    };
    let map = VoxelMap {
        version,
        frame_seq: version,
        objects_version: version,
        grid,
        runs: VoxelMap::encode_runs(&states),
        occluder_sets: vec![vec![ObjectId(99)]],
        volumes: vec![],
        stacks: vec![],
        camera_eye: Some([0.33, -0.04, 1.25]),
    };
    (objects, map)
}

#[test]
fn a_trajectory_through_an_occluded_voxel_is_refused_with_no_truth() {
    let mut d = driver();
    let (t, mid) = swing(&d);
    // The tool's position halfway along the swing, in a grid around it.
    let robot = RobotModel::default_sda10f();
    let p = robot.tool_pose(&mid).translation.vector;
    let grid = GridSpec::covering(
        [p.x - 0.1, p.y - 0.1, p.z - 0.1],
        [p.x + 0.1, p.y + 0.1, p.z + 0.1],
        0.01,
    )
    .unwrap();
    let (o, m) = map(1, grid, Some([p.x, p.y, p.z]));
    d.map_check_mut().observe_objects(o);
    d.map_check_mut().observe_map(m);
    let r = d.execute(&req("through-occluded", t.clone()));
    match &r.outcome {
        ExecuteOutcome::Refused { reason } => {
            assert!(reason.contains("map pre-flight"), "{reason}");
            assert!(reason.contains("voxel"), "{reason}");
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    assert_eq!(d.backend().moves, 0);
    assert_eq!(d.stats().map_refusals, 1);
    // Once the map shows that space free, the same motion runs.
    let (o, m) = map(2, grid, None);
    d.map_check_mut().observe_objects(o);
    d.map_check_mut().observe_map(m);
    let r = d.execute(&req("through-free", t));
    assert_eq!(r.outcome, ExecuteOutcome::Executed, "{:?}", r.outcome);
    assert_eq!(d.backend().moves, 1);
}

#[test]
fn without_a_map_nothing_moves() {
    let mut d = driver();
    let (t, _) = swing(&d);
    let r = d.execute(&req("no-map", t.clone()));
    match &r.outcome {
        ExecuteOutcome::Refused { reason } => assert!(reason.contains("no map"), "{reason}"),
        other => panic!("expected a refusal, got {other:?}"),
    }
    // A map whose objects message never came is no map either.
    let grid = GridSpec::covering([0.6, -0.4, 0.9], [1.1, 0.4, 1.2], 0.01).unwrap();
    let (_, m) = map(1, grid, None);
    d.map_check_mut().observe_map(m);
    let r = d.execute(&req("no-objects", t));
    assert!(
        matches!(&r.outcome, ExecuteOutcome::Refused { reason } if reason.contains("no map")),
        "{:?}",
        r.outcome
    );
    assert_eq!(d.backend().moves, 0);
    assert_eq!(d.stats().map_refusals, 2);
}

#[test]
fn the_table_of_action_ids_stays_bounded() {
    use rummage_robot_driver::driver::{MAX_ACTION_ID, REMEMBERED_ACTIONS};
    let mut d = driver();
    // Refused requests (no map) are remembered like any other.
    let empty = JointTrajectory {
        joint_names: vec![],
        points: vec![],
        events: vec![],
    };
    for i in 0..10_000 {
        d.execute(&req(&format!("{i:0>200}"), empty.clone()));
    }
    assert_eq!(d.remembered_actions(), REMEMBERED_ACTIONS);
    // A recent id still gets its first reply.
    let last = format!("{:0>200}", 9_999);
    assert_eq!(d.execute(&req(&last, empty.clone())).action_id, last);
    assert_eq!(d.stats().refusals, 10_000);
    // An over-long id is refused and not remembered.
    let long = "x".repeat(MAX_ACTION_ID + 1);
    let r = d.execute(&req(&long, empty));
    assert!(
        matches!(&r.outcome, ExecuteOutcome::Refused { reason } if reason.contains("at most")),
        "{:?}",
        r.outcome
    );
    assert_eq!(d.remembered_actions(), REMEMBERED_ACTIONS);
}
