//! Action kinds, deterministic action ids and descriptions for the log.

use rummage_msgs::motion::PlanFailure;
use rummage_msgs::{ObjectId, Pose};

/// The kinds of action the planner logs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ActionKind {
    /// Pick an object.
    Pick,
    /// Place the held object at a new spot.
    Place,
    /// Lift the held object out of the camera's view.
    MoveOutOfView,
    /// Place the held object back where it was picked from.
    PlaceBack,
    /// Pick the target and carry it out of the workspace.
    Retrieve,
    /// Return home.
    Home,
}

impl ActionKind {
    /// The name used in [`rummage_msgs::task::ActionRecord::kind`].
    pub fn as_str(self) -> &'static str {
        match self {
            ActionKind::Pick => "pick",
            ActionKind::Place => "place",
            ActionKind::MoveOutOfView => "move_out_of_view",
            ActionKind::PlaceBack => "place_back",
            ActionKind::Retrieve => "retrieve",
            ActionKind::Home => "home",
        }
    }
}

/// A unique, deterministic action id: task, iteration, log index, kind and
/// object. The robot driver executes an id at most once, so retrying a
/// lost reply with the same id is safe.
pub fn action_id(
    task_id: &str,
    iteration: u64,
    index: u32,
    kind: ActionKind,
    object: Option<ObjectId>,
) -> String {
    match object {
        Some(o) => format!("{task_id}/i{iteration}/a{index}/{}-{o}", kind.as_str()),
        None => format!("{task_id}/i{iteration}/a{index}/{}", kind.as_str()),
    }
}

/// Short text of a pose: position (m) and yaw (degrees).
pub fn pose_text(p: &Pose) -> String {
    format!(
        "({:.3}, {:.3}, {:.3}) yaw {:.0}°",
        p.position[0],
        p.position[1],
        p.position[2],
        p.yaw().to_degrees()
    )
}

/// Human-readable reason of a planning failure.
pub fn failure_text(f: &PlanFailure) -> String {
    match f {
        PlanFailure::NoIk { detail } => format!("no IK: {detail}"),
        PlanFailure::AllGraspsInCollision { report } => format!(
            "all {} grasps with IK in collision (of {})",
            report.with_ik, report.total
        ),
        PlanFailure::NoPath { detail } => format!("no path: {detail}"),
        PlanFailure::PlacementInfeasible { tried } => {
            format!("no placement reachable ({tried} tried)")
        }
        PlanFailure::StaleMap { requested, latest } => {
            format!("stale map: requested {requested}, worker has {latest}")
        }
        PlanFailure::UnknownObject { object } => format!("unknown object {object}"),
        PlanFailure::BadRequest { reason } => format!("bad request: {reason}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_distinct_per_index_and_kind() {
        let a = action_id("t", 1, 0, ActionKind::Pick, Some(ObjectId(3)));
        assert_eq!(a, "t/i1/a0/pick-o3");
        assert_ne!(a, action_id("t", 1, 1, ActionKind::Pick, Some(ObjectId(3))));
        assert_eq!(action_id("t", 2, 5, ActionKind::Home, None), "t/i2/a5/home");
        assert!(pose_text(&Pose::from_xyz_yaw([1.0, 0.0, 0.9], 0.0)).contains("1.000"));
    }
}
