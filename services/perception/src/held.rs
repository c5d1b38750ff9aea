//! What the gripper holds is not a new object.
//!
//! The frame after a pick shows the held object in the gripper, in the
//! air. Its pixels are neither the robot (the self-filter renders the
//! robot's links only, and the simulator's instance mask labels the held
//! object as an object) nor the object's old spot, so the tracker would
//! take them for a new object floating above the table: a phantom that
//! later stands where the arm has to pass and makes every plan start in
//! collision. While the robot reports holding an object, the pixels whose
//! measured point lies within the held object's reach of the tool are
//! masked like the robot: no detection, and no occlusion evidence for the
//! mapping ("robot" pixels only say that the space in front is free).

use crate::cloud::Cloud;
use crate::pipeline::Perception;
use rummage_msgs::ObjectId;

/// Margin added to the held object's reach (m).
pub const HELD_MASK_MARGIN: f64 = 0.01;

impl Perception {
    /// How far from the tool the held `object` can reach (m): its model's
    /// full diagonal (the grasp may be anywhere on it, a fingertip grasp
    /// even above its top) plus [`HELD_MASK_MARGIN`]; the largest model's
    /// when the belief does not know the object.
    pub fn held_reach(&self, object: ObjectId) -> f64 {
        let library = self.library();
        let diagonal = |m: &rummage_msgs::objects::ObjectModel| 2.0 * m.shape.half_extents().norm();
        let known = self
            .tracker()
            .objects()
            .iter()
            .chain(self.tracker().missing())
            .find(|o| o.id == object)
            .and_then(|o| o.model)
            .and_then(|id| library.get(id))
            .map(diagonal);
        let largest = library.models.iter().map(diagonal).fold(0.0, f64::max);
        known.unwrap_or(largest) + HELD_MASK_MARGIN
    }
}

/// Pixels of `cloud` whose point lies within `radius` of `tool` (world).
pub fn near_tool_mask(cloud: &Cloud, tool: [f64; 3], radius: f64) -> Vec<bool> {
    let t = nalgebra::Point3::from(tool);
    cloud
        .points
        .iter()
        .map(|p| p.is_some_and(|p| (p - t).norm() <= radius))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(points: Vec<Option<[f64; 3]>>) -> Cloud {
        Cloud {
            width: points.len(),
            height: 1,
            depth: vec![1.0; points.len()],
            points: points
                .into_iter()
                .map(|p| p.map(nalgebra::Point3::from))
                .collect(),
        }
    }

    #[test]
    fn only_points_within_the_reach_of_the_tool_are_masked() {
        let c = cloud(vec![
            Some([0.7, 0.0, 1.10]),
            Some([0.7, 0.0, 1.25]),
            None,
            Some([0.7, 0.0, 0.93]),
        ]);
        let m = near_tool_mask(&c, [0.7, 0.0, 1.12], 0.1);
        assert_eq!(m, [true, false, false, false]);
    }
}
