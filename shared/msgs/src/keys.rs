//! Every Zenoh key expression rummage uses, built in one place.
//!
//! All keys live under `rummage/<cell>/…`, where `<cell>` names one robot
//! work cell so that several cells can share one Zenoh network. Names that
//! become key segments (cell, camera, worker id) are checked by
//! [`segment`]: one non-empty segment with no `/`, `*`, `$`, `?`, `#` or
//! whitespace.
//!
//! | key | kind | who publishes / answers | payload |
//! |---|---|---|---|
//! | `sensor/<camera>/rgbd` | pub/sub | robot driver (sim camera), sensor bridge | [`RgbdFrame`](crate::sensor::RgbdFrame) |
//! | `sensor/<camera>/capture` | query | robot driver (sim camera) | [`CaptureRequest`](crate::sensor::CaptureRequest) → `RgbdFrame` |
//! | `models` | query | robot driver / model-library owner | [`ModelLibrary`](crate::objects::ModelLibrary) |
//! | `perception/objects` | pub/sub + query | perception | [`PerceivedObjects`](crate::objects::PerceivedObjects) |
//! | `perception/labels` | pub/sub | perception | [`LabelledFrame`](crate::objects::LabelledFrame) |
//! | `map/voxels` | pub/sub | mapping | [`VoxelMap`](crate::map::VoxelMap) |
//! | `map/latest` | query | mapping | `VoxelMap` |
//! | `map/summary` | query | mapping | JSON [`MapSummary`](crate::map::MapSummary) |
//! | `motion/worker/<id>` | query | motion-planner worker `<id>` | [`PlanRequest`](crate::motion::PlanRequest) → [`PlanReply`](crate::motion::PlanReply) |
//! | `motion/alive/<id>` | liveliness | motion-planner worker `<id>` | — |
//! | `robot/execute` | query | robot driver | [`ExecuteRequest`](crate::robot::ExecuteRequest) → [`ExecuteReply`](crate::robot::ExecuteReply) |
//! | `robot/joint_state` | pub/sub | robot driver | [`JointState`](crate::robot::JointState) |
//! | `robot/stats` | query | robot driver | JSON [`DriverStats`](crate::robot::DriverStats) |
//! | `task/retrieve` | query | task planner | [`TaskRequest`](crate::task::TaskRequest) → [`TaskReply`](crate::task::TaskReply) (JSON or binary) |
//! | `task/cancel` | query | task planner | [`CancelRequest`](crate::task::CancelRequest) (JSON, optional) → [`CancelReply`](crate::task::CancelReply) (JSON) |
//! | `task/events` | pub/sub | task planner | JSON [`TaskEvent`](crate::task::TaskEvent) |
//! | `planner/state` | query | task planner | JSON [`PlannerState`](crate::task::PlannerState) |
//! | `planner/graph` | query | task planner | JSON [`DependencyGraph`](crate::graph::DependencyGraph), or DOT with `format=dot` |

/// The root of every key.
pub const ROOT: &str = "rummage";

/// Default cell name.
pub const DEFAULT_CELL: &str = "cell0";

/// Default camera name.
pub const DEFAULT_CAMERA: &str = "camera0";

/// A name that cannot be one key segment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{name}` cannot be a key segment: use a non-empty name without '/', '*', '$', '?', '#' or spaces")]
pub struct BadSegment {
    /// The rejected name.
    pub name: String,
}

/// Checks that `name` can be used as a single key segment.
pub fn segment(name: &str) -> Result<&str, BadSegment> {
    let bad = name.is_empty()
        || name
            .chars()
            .any(|c| matches!(c, '/' | '*' | '$' | '?' | '#') || c.is_whitespace());
    if bad {
        Err(BadSegment {
            name: name.to_string(),
        })
    } else {
        Ok(name)
    }
}

/// Key builder for one work cell.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// Keys of cell `cell`.
    pub fn new(cell: &str) -> Result<Self, BadSegment> {
        Ok(Keys {
            prefix: format!("{ROOT}/{}", segment(cell)?),
        })
    }

    /// The cell's prefix, `rummage/<cell>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    fn key(&self, rest: &str) -> String {
        format!("{}/{rest}", self.prefix)
    }

    /// RGB-D frames of `camera`.
    pub fn rgbd(&self, camera: &str) -> Result<String, BadSegment> {
        Ok(self.key(&format!("sensor/{}/rgbd", segment(camera)?)))
    }

    /// All cameras' RGB-D frames (for subscribers).
    pub fn rgbd_any(&self) -> String {
        self.key("sensor/*/rgbd")
    }

    /// Capture queries of `camera`.
    pub fn capture(&self, camera: &str) -> Result<String, BadSegment> {
        Ok(self.key(&format!("sensor/{}/capture", segment(camera)?)))
    }

    /// The known model library.
    pub fn models(&self) -> String {
        self.key("models")
    }

    /// Perceived objects.
    pub fn objects(&self) -> String {
        self.key("perception/objects")
    }

    /// Labelled frames (perception → mapping).
    pub fn labels(&self) -> String {
        self.key("perception/labels")
    }

    /// Voxel map publications.
    pub fn map_voxels(&self) -> String {
        self.key("map/voxels")
    }

    /// Latest voxel map (query).
    pub fn map_latest(&self) -> String {
        self.key("map/latest")
    }

    /// JSON map summary (query).
    pub fn map_summary(&self) -> String {
        self.key("map/summary")
    }

    /// Plan queries of worker `id`.
    pub fn motion_worker(&self, id: &str) -> Result<String, BadSegment> {
        Ok(self.key(&format!("motion/worker/{}", segment(id)?)))
    }

    /// Liveliness token of worker `id`.
    pub fn motion_alive(&self, id: &str) -> Result<String, BadSegment> {
        Ok(self.key(&format!("motion/alive/{}", segment(id)?)))
    }

    /// Every worker's liveliness token (for discovery).
    pub fn motion_alive_any(&self) -> String {
        self.key("motion/alive/*")
    }

    /// The worker id at the end of a liveliness key, if it is one of this cell's.
    pub fn worker_of_alive_key<'a>(&self, key: &'a str) -> Option<&'a str> {
        let rest = key
            .strip_prefix(&self.prefix)?
            .strip_prefix("/motion/alive/")?;
        segment(rest).ok()
    }

    /// Liveliness token of the cell's `service` (perception, mapping,
    /// robot-driver, task-planner), declared once it is ready.
    pub fn service_alive(&self, service: &str) -> Result<String, BadSegment> {
        Ok(self.key(&format!("alive/{}", segment(service)?)))
    }

    /// Every service's liveliness token.
    pub fn service_alive_any(&self) -> String {
        self.key("alive/*")
    }

    /// The service name at the end of a liveliness key, if it is one of
    /// this cell's.
    pub fn service_of_alive_key<'a>(&self, key: &'a str) -> Option<&'a str> {
        let rest = key.strip_prefix(&self.prefix)?.strip_prefix("/alive/")?;
        segment(rest).ok()
    }

    /// Execute queries (robot driver).
    pub fn robot_execute(&self) -> String {
        self.key("robot/execute")
    }

    /// Joint-state publications.
    pub fn joint_state(&self) -> String {
        self.key("robot/joint_state")
    }

    /// Driver counters (query, JSON).
    pub fn robot_stats(&self) -> String {
        self.key("robot/stats")
    }

    /// Retrieval requests (task planner).
    pub fn task_retrieve(&self) -> String {
        self.key("task/retrieve")
    }

    /// Cancel requests (task planner; JSON).
    pub fn task_cancel(&self) -> String {
        self.key("task/cancel")
    }

    /// Task progress events.
    pub fn task_events(&self) -> String {
        self.key("task/events")
    }

    /// Planner state (query, JSON).
    pub fn planner_state(&self) -> String {
        self.key("planner/state")
    }

    /// Dependency graph (query, JSON or DOT).
    pub fn planner_graph(&self) -> String {
        self.key("planner/graph")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_under_the_cell() {
        let k = Keys::new("lab-a").unwrap();
        assert_eq!(k.rgbd("cam").unwrap(), "rummage/lab-a/sensor/cam/rgbd");
        assert_eq!(
            k.motion_worker("w1").unwrap(),
            "rummage/lab-a/motion/worker/w1"
        );
        assert_eq!(k.planner_graph(), "rummage/lab-a/planner/graph");
        assert_eq!(
            k.worker_of_alive_key("rummage/lab-a/motion/alive/w7"),
            Some("w7")
        );
        assert_eq!(k.worker_of_alive_key("rummage/lab-b/motion/alive/w7"), None);
        assert_eq!(
            k.service_alive("perception").unwrap(),
            "rummage/lab-a/alive/perception"
        );
        assert_eq!(
            k.service_of_alive_key("rummage/lab-a/alive/mapping"),
            Some("mapping")
        );
        assert_eq!(
            k.service_of_alive_key("rummage/lab-a/motion/alive/w7"),
            None
        );
        assert_eq!(k.worker_of_alive_key("rummage/lab-a/alive/mapping"), None);
    }

    #[test]
    fn bad_segments_are_rejected() {
        for bad in ["", "a/b", "a*", "$x", "a b", "q?", "#"] {
            assert!(Keys::new(bad).is_err(), "{bad}");
        }
        let k = Keys::new("c").unwrap();
        assert!(k.rgbd("x/y").is_err());
        assert!(k.motion_alive("**").is_err());
    }
}
