//! The robot's own space at a motion's start: whatever the map says about
//! the space the robot (and the object it holds) fills, nothing else is
//! there (a frame taken with the arm in view, a gripper pixel
//! mislabelled).

use crate::scene::PlanningScene;
use crate::verify::HeldSpec;
use rummage_robot::collision::CheckOptions;
use rummage_robot::sda10f::finger_opening_for;
use rummage_robot::CollisionModel;

/// `scene` without the blocked voxels that the robot at `start` (with
/// `held`) occupies, grown by `margin`; `None` when the robot meets no
/// blocked voxel there (or `start` does not fit the robot).
pub fn clear_robot_space(
    cm: &CollisionModel,
    scene: &PlanningScene,
    start: &[f64],
    held: Option<&HeldSpec>,
    margin: f64,
) -> Option<PlanningScene> {
    let m = cm.model();
    let vox = scene.voxel_environment()?;
    if start.len() != m.dof() || start.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let view = cm.with_opening(held.map(|h| finger_opening_for(&h.shape, &h.tool_to_object)));
    let opts = CheckOptions {
        held: held.map(|h| h.full()),
        ..Default::default()
    };
    // Only the conservative fast check may skip the clearing: the
    // planners check a motion's start with it, and a voxel just outside
    // the exact links but inside their sphere cover blocked every plan
    // from there ("start configuration in collision").
    if view.check_config(vox, start, &opts).is_free() {
        return None;
    }
    let mut shapes = view.world_shapes(start);
    if let Some(h) = held {
        let (s, local) = h.shape.to_parry();
        shapes.push((s, m.tool_pose(start) * h.tool_to_object * local));
    }
    scene.without_space_of(&shapes, margin).map(|(s, _)| s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rules::SceneRules;
    use rummage_geom::GridSpec;
    use rummage_msgs::map::{VoxelMap, VoxelState};
    use rummage_msgs::objects::{ModelLibrary, PerceivedObjects};
    use rummage_robot::collision::CollisionConfig;
    use rummage_robot::RobotModel;

    /// A map of `grid`, free but for one unknown voxel.
    fn scene_with_unknown(grid: GridSpec, unknown: usize) -> PlanningScene {
        let mut states = vec![VoxelState::Free; grid.len()];
        states[unknown] = VoxelState::Unknown;
        let map = VoxelMap {
            version: 1,
            frame_seq: 1,
            objects_version: 1,
            grid,
            runs: VoxelMap::encode_runs(&states),
            occluder_sets: vec![],
            volumes: vec![],
            stacks: vec![],
            camera_eye: None,
        };
        let rules = SceneRules {
            static_boxes: vec![],
            ..Default::default()
        };
        let objects = PerceivedObjects {
            version: 1,
            frame_seq: 1,
            objects: vec![],
            discovered: vec![],
        };
        PlanningScene::build(
            &ModelLibrary { models: vec![] },
            &objects,
            Some(&map),
            &rules,
        )
        .unwrap()
    }

    #[test]
    fn a_voxel_only_the_fast_check_meets_at_the_start_is_cleared() {
        let cm = CollisionModel::new(RobotModel::default_sda10f(), CollisionConfig::default());
        let q = cm.model().home().to_vec();
        let tool = cm.model().tool_pose(&q).translation.vector;
        let c = [tool.x - 0.08, tool.y - 0.08, tool.z - 0.08];
        let grid = GridSpec::covering(c, [c[0] + 0.16, c[1] + 0.16, c[2] + 0.16], 0.01).unwrap();
        let view = cm.with_opening(None);
        let opts = CheckOptions::default();
        // A voxel in the gripper's sphere cover but clear of its exact shape.
        let found = (0..grid.len()).find_map(|i| {
            let s = scene_with_unknown(grid, i);
            let vox = s.voxel_environment().unwrap();
            let fast = !view.check_config(vox, &q, &opts).is_free();
            (fast && view.exact_check_config(vox, &q, &opts).is_free()).then_some(s)
        });
        let scene = found.expect("the sphere cover reaches past the exact links somewhere");
        let cleared = clear_robot_space(&cm, &scene, &q, None, 0.01)
            .expect("the voxel the fast check meets is cleared");
        let vox = cleared.voxel_environment().unwrap();
        assert!(view.check_config(vox, &q, &opts).is_free());
    }
}
