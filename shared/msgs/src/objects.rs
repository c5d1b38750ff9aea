//! The known model library and perceived objects.

use crate::ids::{ModelId, ObjectId};
use crate::sensor::RgbdFrame;
use rummage_geom::{Pose, Shape};
use serde::{Deserialize, Serialize};

/// Name of the model the task looks for, by convention.
pub const TARGET_MODEL_NAME: &str = "target";

/// A known object model: a shape with a name and a nominal colour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct ObjectModel {
    /// Library id.
    pub id: ModelId,
    /// Human-readable name (unique in a library; the target's is `target`).
    pub name: String,
    /// Geometry in the model's local frame (origin at the centre, z up).
    pub shape: Shape,
    /// Nominal `rgb8` colour, used for recognition.
    pub color: [u8; 3],
}

/// The library of models the robot knows (prior knowledge, not sensing).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct ModelLibrary {
    /// Every known model.
    pub models: Vec<ObjectModel>,
}

impl ModelLibrary {
    /// The model with this id.
    pub fn get(&self, id: ModelId) -> Option<&ObjectModel> {
        self.models.iter().find(|m| m.id == id)
    }

    /// The model with this name.
    pub fn by_name(&self, name: &str) -> Option<&ObjectModel> {
        self.models.iter().find(|m| m.name == name)
    }
}

/// How well perception knows an object.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
#[serde(rename_all = "snake_case")]
pub enum ObjectStatus {
    /// Recognised as a model with a pose estimate.
    Recognised,
    /// Seen too little to fix model or pose: its points still count as an obstacle.
    PartiallySeen,
}

/// One object as perception believes it to be.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct PerceivedObject {
    /// Perception's tracking id, stable across frames.
    pub id: ObjectId,
    /// Recognised model, if any.
    pub model: Option<ModelId>,
    /// Estimated pose of the model's local frame in the world.
    pub pose: Pose,
    /// Recognition confidence in `[0, 1]`.
    pub confidence: f32,
    /// Fraction of the model's camera-facing surface seen in the last frame, `[0, 1]`.
    pub visible_fraction: f32,
    /// Recognised or only partially seen.
    pub status: ObjectStatus,
    /// World points seen on the object in the last frame where it was seen
    /// (kept for partially seen objects; may be empty otherwise).
    pub points: Vec<[f32; 3]>,
    /// Sequence number of the last frame in which the object was seen.
    pub last_seen_seq: u64,
}

/// Perception's current belief about every object it has discovered.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct PerceivedObjects {
    /// Increases with every publication.
    pub version: u64,
    /// Sequence number of the frame this belief last incorporated.
    pub frame_seq: u64,
    /// Every object discovered so far (moved objects carry their new poses).
    pub objects: Vec<PerceivedObject>,
    /// Objects discovered for the first time in this frame (the pipeline's DidDiscoverObject).
    pub discovered: Vec<ObjectId>,
}

/// A frame with perception's per-pixel object labels, for the mapping service.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(proptest_derive::Arbitrary))]
pub struct LabelledFrame {
    /// The frame (colour and segmentation may be stripped).
    pub frame: RgbdFrame,
    /// Per pixel: `LABEL_NONE`, `LABEL_WORKSPACE`, `LABEL_ROBOT`, or
    /// `LABEL_OBJECT_BASE + ObjectId` of perception's object.
    pub labels: Vec<u32>,
    /// The belief after this frame.
    pub objects: PerceivedObjects,
}
