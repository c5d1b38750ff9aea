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
    // The conservative fast check first: free there means free exactly.
    if view.check_config(vox, start, &opts).is_free()
        || view.exact_check_config(vox, start, &opts).is_free()
    {
        return None;
    }
    let mut shapes = view.world_shapes(start);
    if let Some(h) = held {
        let (s, local) = h.shape.to_parry();
        shapes.push((s, m.tool_pose(start) * h.tool_to_object * local));
    }
    scene.without_space_of(&shapes, margin).map(|(s, _)| s)
}
