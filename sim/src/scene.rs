//! Scene files: the whole simulated world in one JSON document.

use rummage_geom::{CameraIntrinsics, Pose, Shape};
use rummage_msgs::objects::{ModelLibrary, ObjectModel};
use rummage_msgs::sensor::LABEL_OBJECT_BASE;
use rummage_msgs::{ModelId, ObjectId};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// A static box of the workspace (table top, shelf wall, back, ceiling).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceBox {
    /// Name, for messages ("table", "left_wall", …).
    pub name: String,
    /// Centre in the world (m).
    pub center: [f64; 3],
    /// Full side lengths (m), axis-aligned.
    pub size: [f64; 3],
    /// Display colour.
    #[serde(default = "default_box_color")]
    pub color: [u8; 3],
}

fn default_box_color() -> [u8; 3] {
    [170, 160, 150]
}

/// The confined workspace: where objects may rest and the robot may reach.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Minimum corner of the workspace volume; `min[2]` is the table top.
    pub min: [f64; 3],
    /// Maximum corner of the workspace volume.
    pub max: [f64; 3],
    /// Static boxes: the table and, for a shelf, its walls.
    pub boxes: Vec<WorkspaceBox>,
}

impl Workspace {
    /// Height of the support surface (table top).
    pub fn table_z(&self) -> f64 {
        self.min[2]
    }

    /// Where objects may rest, `(min xy, max xy)`: the top of the box named
    /// `table` when there is one (objects may be put down anywhere on it),
    /// else the workspace region.
    pub fn rest_bounds(&self) -> ([f64; 2], [f64; 2]) {
        match self.boxes.iter().find(|b| b.name == "table") {
            Some(t) => (
                [t.center[0] - t.size[0] / 2.0, t.center[1] - t.size[1] / 2.0],
                [t.center[0] + t.size[0] / 2.0, t.center[1] + t.size[1] / 2.0],
            ),
            None => ([self.min[0], self.min[1]], [self.max[0], self.max[1]]),
        }
    }

    /// True when the (x, y) point lies inside the workspace region.
    pub fn contains_xy(&self, x: f64, y: f64) -> bool {
        x >= self.min[0] && x <= self.max[0] && y >= self.min[1] && y <= self.max[1]
    }
}

/// The fixed RGB-D camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Camera name (key segment).
    pub name: String,
    /// Intrinsics.
    pub intrinsics: CameraIntrinsics,
    /// Pose of the optical frame in the world.
    pub pose: Pose,
    /// Nearest valid depth (m).
    pub near: f64,
    /// Farthest valid depth (m); farther pixels read as invalid.
    pub far: f64,
}

/// One object in the world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectInstance {
    /// Ground-truth id.
    pub id: ObjectId,
    /// Its model in the library.
    pub model: ModelId,
    /// Pose of the model's local frame.
    pub pose: Pose,
    /// Colour of this instance.
    pub color: [u8; 3],
}

/// A whole simulated scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Free-form name (generator settings, for people).
    #[serde(default)]
    pub name: String,
    /// The workspace.
    pub workspace: Workspace,
    /// The camera.
    pub camera: CameraSpec,
    /// Pose of the robot's base in the world (identity: the world is the robot base frame).
    pub robot_base: Pose,
    /// The known model library.
    pub models: Vec<ObjectModel>,
    /// Object instances.
    pub objects: Vec<ObjectInstance>,
    /// The object to retrieve.
    pub target: ObjectId,
}

/// A scene file that cannot be used: names the file, the field and the reason.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read or written.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        reason: String,
    },
    /// The file is not valid scene JSON.
    #[error("{path}: field `{field}`: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// JSON path of the offending field (`.` for the document).
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The scene is well-formed but inconsistent.
    #[error("{path}: field `{field}`: {reason}")]
    Invalid {
        /// The file (`<memory>` for scenes not read from a file).
        path: PathBuf,
        /// The offending field.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> SceneError {
    SceneError::Invalid {
        path: PathBuf::from("<memory>"),
        field: field.into(),
        reason: reason.into(),
    }
}

fn finite3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Scene {
    /// Reads and validates a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Self::from_json_str(&text).map_err(|e| e.with_path(path))
    }

    /// Parses and validates scene JSON.
    pub fn from_json_str(text: &str) -> Result<Scene, SceneError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let scene: Scene = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = e.path().to_string();
            SceneError::Parse {
                path: PathBuf::from("<memory>"),
                field,
                reason: e.into_inner().to_string(),
            }
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// Writes the scene as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<(), SceneError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| SceneError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        std::fs::write(path, text + "\n").map_err(|e| SceneError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })
    }

    /// Checks the scene's consistency.
    pub fn validate(&self) -> Result<(), SceneError> {
        let ws = &self.workspace;
        if !finite3(&ws.min) || !finite3(&ws.max) || (0..3).any(|a| ws.min[a] >= ws.max[a]) {
            return Err(invalid(
                "workspace",
                "`min` must be finite and below `max` on every axis",
            ));
        }
        for (i, b) in ws.boxes.iter().enumerate() {
            if !finite3(&b.center) {
                return Err(invalid(
                    format!("workspace.boxes[{i}].center"),
                    "must be finite",
                ));
            }
            if !b.size.iter().all(|s| s.is_finite() && *s > 0.0) {
                return Err(invalid(
                    format!("workspace.boxes[{i}].size"),
                    "sides must be finite and positive",
                ));
            }
        }
        let cam = &self.camera;
        rummage_msgs::keys::segment(&cam.name)
            .map_err(|e| invalid("camera.name", e.to_string()))?;
        if !cam.intrinsics.is_valid() {
            return Err(invalid(
                "camera.intrinsics",
                "width/height must be positive and fx, fy positive and finite",
            ));
        }
        if cam.intrinsics.width > 8192 || cam.intrinsics.height > 8192 {
            return Err(invalid(
                "camera.intrinsics",
                "images larger than 8192 pixels per side are not supported",
            ));
        }
        if !cam.pose.is_valid() {
            return Err(invalid(
                "camera.pose",
                "position must be finite and orientation a unit quaternion [x, y, z, w]",
            ));
        }
        if !(cam.near.is_finite() && cam.far.is_finite() && cam.near > 0.0 && cam.near < cam.far) {
            return Err(invalid("camera", "need 0 < near < far"));
        }
        if !self.robot_base.is_valid() {
            return Err(invalid(
                "robot_base",
                "position must be finite and orientation a unit quaternion [x, y, z, w]",
            ));
        }
        let mut model_ids = HashSet::new();
        let mut names = HashSet::new();
        for (i, m) in self.models.iter().enumerate() {
            if !model_ids.insert(m.id) {
                return Err(invalid(
                    format!("models[{i}].id"),
                    format!("duplicate model id {}", m.id.0),
                ));
            }
            if !names.insert(m.name.as_str()) {
                return Err(invalid(
                    format!("models[{i}].name"),
                    format!("duplicate model name `{}`", m.name),
                ));
            }
            m.shape
                .validate()
                .map_err(|e| invalid(format!("models[{i}].shape"), e.to_string()))?;
        }
        let mut ids = HashSet::new();
        for (i, o) in self.objects.iter().enumerate() {
            if !ids.insert(o.id) {
                return Err(invalid(
                    format!("objects[{i}].id"),
                    format!("duplicate object id {}", o.id.0),
                ));
            }
            if o.id.0 > u32::MAX - LABEL_OBJECT_BASE {
                return Err(invalid(format!("objects[{i}].id"), "id too large"));
            }
            if !model_ids.contains(&o.model) {
                return Err(invalid(
                    format!("objects[{i}].model"),
                    format!("no model with id {}", o.model.0),
                ));
            }
            if !o.pose.is_valid() {
                return Err(invalid(
                    format!("objects[{i}].pose"),
                    "position must be finite and orientation a unit quaternion [x, y, z, w]",
                ));
            }
        }
        if !ids.contains(&self.target) {
            return Err(invalid(
                "target",
                format!("no object with id {}", self.target.0),
            ));
        }
        Ok(())
    }

    /// The model library as a message.
    pub fn library(&self) -> ModelLibrary {
        ModelLibrary {
            models: self.models.clone(),
        }
    }

    /// The object with this id.
    pub fn object(&self, id: ObjectId) -> Option<&ObjectInstance> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// The shape of an object's model.
    pub fn shape_of(&self, o: &ObjectInstance) -> Shape {
        self.models
            .iter()
            .find(|m| m.id == o.model)
            .map(|m| m.shape)
            .unwrap_or(Shape::Box { size: [0.01; 3] })
    }

    /// The model of an object.
    pub fn model_of(&self, o: &ObjectInstance) -> Option<&ObjectModel> {
        self.models.iter().find(|m| m.id == o.model)
    }
}

impl SceneError {
    fn with_path(self, p: &Path) -> SceneError {
        match self {
            SceneError::Parse { field, reason, .. } => SceneError::Parse {
                path: p.to_path_buf(),
                field,
                reason,
            },
            SceneError::Invalid { field, reason, .. } => SceneError::Invalid {
                path: p.to_path_buf(),
                field,
                reason,
            },
            other => other,
        }
    }
}
