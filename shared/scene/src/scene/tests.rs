//! Tests of the planning scene's obstacle rules.

use super::*;
use rummage_msgs::objects::{ObjectModel, PerceivedObject};

const X: ObjectId = ObjectId(7);

/// One 4 × 4 × 8 cm box seen from the front (−y) and above, wrapped in
/// the mapping's kind of conservative outline: every voxel within
/// 2.5 cm of it is "occluded by X".
fn scene() -> (PlanningScene, GridSpec) {
    scene_with(SceneRules {
        static_boxes: vec![],
        ..Default::default()
    })
}

fn scene_with(cfg: SceneRules) -> (PlanningScene, GridSpec) {
    scene_with_objects(cfg, vec![])
}

/// [`scene_with`] where perception also reports `extra` objects.
fn scene_with_objects(cfg: SceneRules, extra: Vec<PerceivedObject>) -> (PlanningScene, GridSpec) {
    let grid = GridSpec::covering([0.6, -0.2, 0.9], [1.0, 0.2, 1.2], 0.01).unwrap();
    let shape = Shape::Box {
        size: [0.04, 0.04, 0.08],
    };
    let pose = Pose::from_xyz_yaw([0.8, 0.0, 0.94], 0.0);
    let iso = pose.to_isometry();
    let (s, local) = shape.grown(0.025).to_parry();
    let cube = Cuboid::new(Vector3::repeat(0.005));
    let states: Vec<VoxelState> = (0..grid.len())
        .map(|i| {
            let c = grid.center(grid.ijk(i));
            let cp = Isometry3::translation(c.x, c.y, c.z);
            if shape.contains_world(&iso, &c) {
                VoxelState::Occupied(X)
            } else if intersection_test(&(iso * local), s.as_ref(), &cp, &cube).unwrap() {
                VoxelState::Occluded { direct: X, set: 0 }
            } else {
                VoxelState::Free
            }
        })
        .collect();
    let scene = box_scene(
        (grid, &states, Some([0.8, -0.8, 1.4])),
        (shape, pose),
        extra,
        &cfg,
    );
    (scene, grid)
}

/// The scene of a map (`grid`, its voxels, the camera's position)
/// whose one occluder set is `{X}`, with X recognised as a box model
/// (`shape` at `pose`) and perception reporting `extra` objects too.
fn box_scene(
    (grid, states, camera_eye): (GridSpec, &[VoxelState], Option<[f64; 3]>),
    (shape, pose): (Shape, Pose),
    extra: Vec<PerceivedObject>,
    cfg: &SceneRules,
) -> PlanningScene {
    let map = VoxelMap {
        version: 1,
        frame_seq: 1,
        objects_version: 1,
        grid,
        runs: VoxelMap::encode_runs(states),
        occluder_sets: vec![vec![X]],
        volumes: vec![],
        stacks: vec![],
        camera_eye,
    };
    let library = ModelLibrary {
        models: vec![ObjectModel {
            id: ModelId(1),
            name: "box".into(),
            shape,
            color: [200, 0, 0],
        }],
    };
    let objects = PerceivedObjects {
        version: 1,
        frame_seq: 1,
        objects: vec![PerceivedObject {
            id: X,
            model: Some(ModelId(1)),
            pose,
            confidence: 1.0,
            visible_fraction: 1.0,
            status: ObjectStatus::Recognised,
            points: vec![],
            last_seen_seq: 1,
        }]
        .into_iter()
        .chain(extra)
        .collect(),
        discovered: vec![X],
    };
    PlanningScene::build(&library, &objects, Some(&map), cfg).unwrap()
}

#[test]
fn static_boxes_grow_by_the_margin_on_every_face_but_the_top() {
    let cfg = SceneRules {
        static_boxes: vec![crate::rules::StaticBox {
            name: "table".into(),
            center: [1.0, 0.0, 0.5],
            size: [0.4, 0.6, 0.2],
        }],
        static_box_margin: 0.005,
        ..SceneRules::default()
    };
    let objects = PerceivedObjects {
        version: 1,
        frame_seq: 1,
        objects: vec![],
        discovered: vec![],
    };
    let s = PlanningScene::build(&ModelLibrary::default(), &objects, None, &cfg).unwrap();
    let b = &s.environment().boxes[0];
    let (c, h) = (b.pose.translation.vector, b.half_extents);
    let (lo, hi) = (c - h, c + h);
    let want_lo = [0.795, -0.305, 0.395];
    let want_hi = [1.205, 0.305, 0.6];
    for i in 0..3 {
        assert!((lo[i] - want_lo[i]).abs() < 1e-12, "min {i}: {}", lo[i]);
        assert!((hi[i] - want_hi[i]).abs() < 1e-12, "max {i}: {}", hi[i]);
    }
}

#[test]
fn voxel_groups_are_what_each_voxel_is_attributed_to() {
    let (s, g) = scene();
    let v = s.environment().voxels.as_ref().unwrap();
    let groups = v.groups().expect("the scene gives its voxels groups");
    let mut seen = std::collections::BTreeSet::new();
    for i in (0..g.len()).filter(|&i| v.blocked()[i]) {
        let c = Contact {
            body: rummage_robot::collision::Body::Link(0),
            obstacle: Obstacle::Voxel(g.ijk(i)),
        };
        let want = match s.attribute(&c) {
            Blocker::Object(id) => id.0,
            Blocker::Environment => ENVIRONMENT_GROUP,
            other => panic!("a voxel attributed to {other:?}"),
        };
        assert_eq!(groups[i], want);
        seen.insert(want);
    }
    // The box's shadow (this map has no unseen space).
    assert_eq!(seen.into_iter().collect::<Vec<_>>(), vec![X.0]);
    // Pick environments keep them.
    if let Some(pe) = s.pick_environment(X) {
        assert!(pe.voxels.voxels.as_ref().unwrap().groups().is_some());
    }
}

fn blocked_at(s: &PlanningScene, p: [f64; 3]) -> bool {
    let e = 1e-4;
    s.any_blocked_in(
        [p[0] - e, p[1] - e, p[2] - e],
        [p[0] + e, p[1] + e, p[2] + e],
    )
}

#[test]
fn outline_beside_a_visible_face_is_seen_free_and_the_shadow_is_not() {
    let (s, g) = scene();
    assert!(s.outline_voxels_cleared() > 0);
    // Beside the +x face (edge-on to the camera), at mid height: lit.
    let side = g.center(g.locate(&Point3::new(0.835, 0.0, 0.965)).unwrap());
    assert!(!blocked_at(&s, side.into()), "{side}");
    // In front of the front face: lit.
    let front = g.center(g.locate(&Point3::new(0.8, -0.035, 0.945)).unwrap());
    assert!(!blocked_at(&s, front.into()), "{front}");
    // Right behind the back face, below the top: the box's shadow.
    let back = g.center(g.locate(&Point3::new(0.8, 0.035, 0.925)).unwrap());
    assert!(blocked_at(&s, back.into()), "{back}");
    // With the replacement off, the outline stays an obstacle.
    let (off, _) = scene_with(SceneRules {
        shadow_margin: -1.0,
        static_boxes: vec![],
        ..Default::default()
    });
    assert_eq!(off.outline_voxels_cleared(), 0);
    assert!(blocked_at(&off, side.into()));
}

#[test]
fn a_voxel_holding_a_partially_seen_objects_points_stays_blocked() {
    let cfg = SceneRules {
        static_boxes: vec![],
        ..Default::default()
    };
    let (alone, g) = scene_with(cfg.clone());
    let at = |p: [f64; 3]| g.linear(g.locate(&Point3::from(p)).unwrap());
    // Points of another object, seen in part: one in a voxel of X's
    // shell (behind its back corner), one in a voxel of X's outline
    // that is lit (seen free) without them.
    let (in_shell, lit) = ([0.845, 0.045, 0.925], [0.835, 0.0, 0.965]);
    assert!(alone.shell(X).contains(&at(in_shell)));
    let field = |s: &PlanningScene, i: usize| s.environment().voxels.as_ref().unwrap().blocked()[i];
    assert!(!field(&alone, at(lit)));
    let sliver = partially_seen(in_shell, &[in_shell, lit]);
    let (with, _) = scene_with_objects(cfg, vec![sliver]);
    for p in [in_shell, lit] {
        assert!(field(&with, at(p)), "{p:?}");
        assert!(!with.shell(X).contains(&at(p)), "{p:?}");
    }
    // The rest of the shell is what it was.
    let mut want = alone.shell(X).to_vec();
    want.retain(|&i| i != at(in_shell));
    assert_eq!(with.shell(X), want.as_slice());
}

/// A voxel of a recognised object's rim that also holds points of a
/// partially seen neighbour touching it is that neighbour's: it stays
/// blocked (the rim is replaced by the recognised object's exact
/// shape, which does not cover the neighbour).
#[test]
fn a_rim_voxel_holding_a_partially_seen_neighbours_points_stays_blocked() {
    let cfg = SceneRules {
        static_boxes: vec![],
        ..Default::default()
    };
    let (alone, _) = scene_with(cfg.clone());
    // Just beyond X's +x face (x = 0.82), in the voxel layer touching it.
    let touching = [0.8215, 0.005, 0.955];
    assert!(
        !blocked_at(&alone, touching),
        "a rim voxel of X alone is X's shape"
    );
    let neighbour = partially_seen([0.84, 0.0, 0.95], &[touching]);
    let (with, _) = scene_with_objects(cfg, vec![neighbour]);
    assert!(blocked_at(&with, touching));
}

/// Object 9, seen only in part at `at`, with `points`.
fn partially_seen(at: [f64; 3], points: &[[f64; 3]]) -> PerceivedObject {
    PerceivedObject {
        id: ObjectId(9),
        model: None,
        pose: Pose::from_xyz_yaw(at, 0.0),
        confidence: 0.2,
        visible_fraction: 0.05,
        status: ObjectStatus::PartiallySeen,
        points: points.iter().map(|p| p.map(|v| v as f32)).collect(),
        last_seen_seq: 1,
    }
}

/// A recognised 4 × 4 × 8 cm box whose bottom face is at `bottom`,
/// mapped as the mapping would: voxels whose centre is inside it
/// occupied by it, the column under it hidden by it, the rest free.
fn standing_box(bottom: f64) -> (PlanningScene, GridSpec) {
    let grid = GridSpec::covering([0.6, -0.2, 0.9], [1.0, 0.2, 1.2], 0.01).unwrap();
    let shape = Shape::Box {
        size: [0.04, 0.04, 0.08],
    };
    let pose = Pose::from_xyz_yaw([0.8, 0.0, bottom + 0.04], 0.0);
    let iso = pose.to_isometry();
    let states: Vec<VoxelState> = (0..grid.len())
        .map(|i| {
            let c = grid.center(grid.ijk(i));
            if shape.contains_world(&iso, &c) {
                VoxelState::Occupied(X)
            } else if c.z < bottom && (c.x - 0.8).abs() < 0.02 && c.y.abs() < 0.02 {
                VoxelState::Occluded { direct: X, set: 0 }
            } else {
                VoxelState::Free
            }
        })
        .collect();
    let cfg = SceneRules {
        static_boxes: vec![],
        ..Default::default()
    };
    let scene = box_scene((grid, &states, None), (shape, pose), vec![], &cfg);
    (scene, grid)
}

#[test]
fn the_voxels_reaching_under_a_stacked_object_keep_its_hidden_support() {
    // Standing on something 10 cm above the table: the voxel layer
    // from 1.00 to 1.01 m holds the box's bottom 8.5 mm and the top
    // 1.5 mm of whatever it stands on, which nobody recognised.
    let (s, _) = standing_box(1.0015);
    assert!(blocked_at(&s, [0.8, 0.0, 1.005]));
    let c = |p: [f64; 3]| Contact {
        body: rummage_robot::collision::Body::Link(0),
        obstacle: Obstacle::Voxel(s.grid.unwrap().locate(&Point3::from(p)).unwrap()),
    };
    assert_eq!(s.attribute(&c([0.8, 0.0, 1.005])), Blocker::Object(X));
    // Above that layer the box's exact shape replaces its voxels.
    assert!(!blocked_at(&s, [0.8, 0.0, 1.015]));
    // On the table (the grid's floor) nothing is under it: the bottom
    // layer is the box's alone.
    let (t, _) = standing_box(0.9015);
    assert!(!blocked_at(&t, [0.8, 0.0, 0.905]));
}

#[test]
fn the_own_shadow_shell_is_only_for_a_pick_of_its_object() {
    let (s, g) = scene();
    let n = s.shell_voxels(X);
    assert!(n > 0);
    assert_eq!(s.shell_voxels(ObjectId(99)), 0);
    assert!(s.pick_environment(ObjectId(99)).is_none());
    let pick = s.pick_environment(X).unwrap();
    // The shell's boxes hold exactly its voxels, in fewer boxes.
    assert_eq!(shell_box_voxels(&pick, &g), n);
    assert!(
        pick.shell.len() < n,
        "{} boxes of {n} voxels",
        pick.shell.len()
    );
    assert!(pick.shell.iter().all(|b| b.id == shell_id(X)));
    // The shadow voxel behind the box is in a shell box, not a voxel, in
    // the pick environment, and still a voxel obstacle in the scene's.
    let back = g.locate(&Point3::new(0.8, 0.035, 0.925)).unwrap();
    let c = g.center(back);
    assert!(pick.shell.iter().any(|b| box_holds(b, &c)));
    let field = |env: &Environment| env.voxels.as_ref().unwrap().blocked()[g.linear(back)];
    assert!(!field(&pick.voxels) && !field(pick.full.env()));
    assert!(field(s.environment()));
    // Contacts with the shell are the object's that casts it: moving
    // it reveals the space.
    let c = Contact {
        body: rummage_robot::collision::Body::Link(0),
        obstacle: Obstacle::Object(shell_id(X)),
    };
    assert_eq!(s.attribute(&c), Blocker::Object(X));
    // So is an occluded voxel behind it (X is its direct occluder).
    let c = Contact {
        body: rummage_robot::collision::Body::Link(0),
        obstacle: Obstacle::Voxel(back),
    };
    assert_eq!(s.attribute(&c), Blocker::Object(X));
}

#[test]
fn a_pick_environment_is_built_once_per_scene_and_again_for_changed_voxels() {
    let (s, g) = scene();
    let a = s.pick_environment(X).unwrap();
    assert!(Arc::ptr_eq(&a, &s.pick_environment(X).unwrap()));
    assert!(s.pick_environment(ObjectId(99)).is_none());
    // A scene with the shadow voxel behind the box cleared (a robot
    // standing there) gets its own environment, without that voxel.
    let back = g.locate(&Point3::new(0.8, 0.035, 0.925)).unwrap();
    let c = g.center(back);
    let cube = parry3d_f64::shape::SharedShape::cuboid(0.001, 0.001, 0.001);
    let (cleared, n) = s
        .without_space_of(&[(cube, Isometry3::translation(c.x, c.y, c.z))], 0.0)
        .unwrap();
    assert!(n >= 1);
    let b = cleared.pick_environment(X).unwrap();
    assert!(!Arc::ptr_eq(&a, &b));
    assert_eq!(shell_box_voxels(&b, &g) + n, shell_box_voxels(&a, &g));
    // A clone shares nothing either (its cache starts empty).
    assert!(!Arc::ptr_eq(&a, &s.clone().pick_environment(X).unwrap()));
}

#[test]
fn a_derived_scene_is_remembered_for_its_key_only() {
    let (s, _) = scene();
    let mut calls = 0;
    let mut derive = |k: &str| {
        s.derived(k.to_string(), || {
            calls += 1;
            Some(s.clone())
        })
    };
    let a = derive("start A").unwrap();
    let again = derive("start A").unwrap();
    let b = derive("start B").unwrap();
    assert!(Arc::ptr_eq(&a, &again));
    assert!(!Arc::ptr_eq(&a, &b));
    assert_eq!(calls, 2);
}

/// Voxels in the shell boxes of a pick environment.
fn shell_box_voxels(p: &PickEnvironment, g: &GridSpec) -> usize {
    p.shell
        .iter()
        .map(|b| match b.shape {
            Shape::Box { size } => size
                .iter()
                .map(|s| (s / g.resolution).round() as usize)
                .product::<usize>(),
            _ => panic!("a shell box is a box: {b:?}"),
        })
        .sum()
}

/// Whether the point `c` lies inside the (axis-aligned) shell box `b`.
fn box_holds(b: &EnvObject, c: &Point3<f64>) -> bool {
    let Shape::Box { size } = b.shape else {
        return false;
    };
    let d = c.coords - b.pose.translation.vector;
    (0..3).all(|a| d[a].abs() < 0.5 * size[a])
}
