//! Helpers shared by the driver's integration tests.

use rummage_msgs::robot::{ExecuteRequest, JointTrajectory};

/// An execute request for `t` whose action id and description are `id`,
/// planned on no map in particular (version 0).
pub fn req(id: &str, t: JointTrajectory) -> ExecuteRequest {
    ExecuteRequest {
        action_id: id.into(),
        description: id.into(),
        trajectory: t,
        map_version: 0,
    }
}
