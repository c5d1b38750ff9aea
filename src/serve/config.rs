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

    /// Parses configuration text.
    pub fn parse(text: &str) -> Result<Config> {
        let de = toml::Deserializer::new(text);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let field = e.path().to_string();
            anyhow::anyhow!("field `{field}`: {}", e.into_inner().message().trim())
        })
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
