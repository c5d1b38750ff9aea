//! One TOML configuration file with a section per service.
//!
//! Every section is optional; missing fields take their documented
//! defaults (`rummage serve SERVICE --print-default-config` prints them,
//! and `docs/configuration.md` documents each field). Zenoh's own settings
//! pass through as a json5 file named by `bus.zenoh_config`.

use anyhow::Result;
use rummage_bus::BusConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Optional ROS 2 camera input of the perception service (CDR
/// `sensor_msgs/msg/Image` and `CameraInfo` on Zenoh keys, as published
/// by `zenoh-bridge-ros2dds` or `rmw_zenoh`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Input {
    /// Zenoh key of the depth `Image` (16UC1 mm or 32FC1 m).
    pub depth_key: String,
    /// Zenoh key of the colour `Image` (rgb8 or bgr8), if any.
    #[serde(default)]
    pub color_key: Option<String>,
    /// Zenoh key of the depth camera's `CameraInfo`.
    pub info_key: String,
    /// Camera name and extrinsic calibration (optical-frame pose in the world).
    #[serde(default)]
    pub camera: rummage_perception::ros2::Ros2CameraConfig,
}

/// Perception service settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionService {
    /// Ignore pixels where the robot (default model at the latest joint
    /// state) is the visible surface, for frames without an instance mask.
    pub self_filter: bool,
    /// Read the model library from this JSON file instead of querying `models`.
    pub library_file: Option<PathBuf>,
    /// ROS 2 camera input (in addition to native frames on `sensor/*/rgbd`).
    pub ros2: Option<Ros2Input>,
    /// Algorithm settings.
    pub pipeline: rummage_perception::PerceptionConfig,
}

impl Default for PerceptionService {
    fn default() -> Self {
        PerceptionService {
            self_filter: true,
            library_file: None,
            ros2: None,
            pipeline: Default::default(),
        }
    }
}

/// Mapping service settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MappingService {
    /// Read the model library from this JSON file instead of querying `models`.
    pub library_file: Option<PathBuf>,
    /// Grid and update settings.
    pub map: rummage_mapping::MappingConfig,
}

/// The whole configuration file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// How to reach the Zenoh router, and the cell name.
    pub bus: BusConfig,
    /// `rummage serve perception`.
    pub perception: PerceptionService,
    /// `rummage serve mapping`.
    pub mapping: MappingService,
    /// `rummage serve motion-planner`.
    pub motion_planner: super::motion::MotionService,
    /// `rummage serve task-planner`.
    pub task_planner: super::task::TaskService,
    /// `rummage serve robot-driver`.
    pub robot_driver: super::driver::DriverService,
}

impl Config {
    /// Reads a configuration file; errors name the file, the field and the reason.
    pub fn load(path: &Path) -> Result<Config> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    /// Parses configuration text (and widens the mapped and perceived
    /// boxes to the place region, [`Config::cover_place_region`]).
    pub fn parse(text: &str) -> Result<Config> {
        let de = toml::Deserializer::new(text);
        let mut cfg: Config = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = e.path().to_string();
            anyhow::anyhow!("field `{field}`: {}", e.into_inner().message().trim())
        })?;
        cfg.cover_place_region();
        Ok(cfg)
    }

    /// Widens the mapping's grid and perception's workspace (in x and y) to
    /// cover `[task_planner.planner] place_region`: a put-down must land in
    /// space the map has seen free, and an object put down there must stay
    /// perceived. The task planner searches what the map covers, so with a
    /// region beyond the workspace the searched volume grows with it. No
    /// change for `"workspace"`.
    pub fn cover_place_region(&mut self) {
        let Some([x0, y0, x1, y1]) = self.task_planner.planner.place_bounds() else {
            return;
        };
        let widen = |min: &mut [f64; 3], max: &mut [f64; 3]| {
            min[0] = min[0].min(x0);
            min[1] = min[1].min(y0);
            max[0] = max[0].max(x1);
            max[1] = max[1].max(y1);
        };
        let m = &mut self.mapping.map;
        widen(&mut m.workspace_min, &mut m.workspace_max);
        let w = &mut self.perception.pipeline.workspace;
        widen(&mut w.min, &mut w.max);
    }

    /// The defaults as TOML.
    pub fn default_toml() -> String {
        toml::to_string_pretty(&Config::default()).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_through_toml() {
        let text = Config::default_toml();
        assert_eq!(Config::parse(&text).unwrap(), Config::default());
    }

    #[test]
    fn a_place_region_beyond_the_workspace_is_mapped_and_perceived() {
        let c = Config::parse("").unwrap();
        assert_eq!(c.mapping.map.workspace_min, [0.67, -0.35, 0.90]);
        let c = Config::parse("[task_planner.planner]\nplace_region = \"table\"\n").unwrap();
        let t = c.task_planner.planner.table_region;
        assert_eq!(c.mapping.map.workspace_min, [t[0], t[1], 0.90]);
        assert_eq!(c.mapping.map.workspace_max, [t[2], t[3], 1.20]);
        assert_eq!(c.perception.pipeline.workspace.min, [t[0], t[1], 0.90]);
        // A region inside the workspace leaves the boxes alone.
        let c =
            Config::parse("[task_planner.planner]\nplace_region = \"0.7,-0.3,1.0,0.3\"\n").unwrap();
        assert_eq!(c.mapping.map.workspace_max, [1.07, 0.35, 1.20]);
        let e = Config::parse("[task_planner.planner]\nplace_region = \"tabel\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("task_planner.planner.place_region") && e.contains("tabel"),
            "{e}"
        );
    }

    #[test]
    fn errors_name_the_field() {
        let e = Config::parse("[mapping.map]\nresolution = \"fine\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("mapping.map.resolution"), "{e}");
        let e = Config::parse("[bus]\nconect = []\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("conect"), "{e}");
    }

    #[test]
    fn every_default_key_is_documented() {
        let doc = include_str!("../../docs/configuration.md");
        let v: toml::Value = toml::from_str(&Config::default_toml()).unwrap();
        fn walk(prefix: &str, v: &toml::Value, doc: &str) {
            if let toml::Value::Table(t) = v {
                for (k, child) in t {
                    let path = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    match child {
                        toml::Value::Table(_) => walk(&path, child, doc),
                        _ => assert!(
                            doc.contains(&format!("`{path}`")),
                            "docs/configuration.md lacks `{path}`"
                        ),
                    }
                }
            }
        }
        walk("", &v, doc);
    }
}
