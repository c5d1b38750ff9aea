//! rummage perception: what objects are on the table, where, and which
//! pixels show them.
//!
//! The pipeline of one frame ([`Perception::process`]):
//!
//! 1. [`cloud`]: validate the frame and back-project every valid pixel to a
//!    world point.
//! 2. [`segment`]: split the pixels into object segments, from the frame's
//!    instance mask when it has one, otherwise from depth alone
//!    ([`plane`] RANSAC removes the table, the rest is clustered on the
//!    image grid with 3-D distance and colour thresholds).
//! 3. [`recognise`]: match each segment to a library model by colour and
//!    size and estimate its upright pose ([`fit`]: circle fits for
//!    cylinders, minimum-area rectangles for boxes, then a point-to-surface
//!    refinement); [`silhouette`] renders the model alone to measure how
//!    much of it was seen.
//! 4. [`tracker`]: associate detections with the belief, keep ids stable,
//!    flag discoveries, drop objects whose old place is visibly empty.
//! 5. Output: [`rummage_msgs::objects::PerceivedObjects`] and a
//!    [`rummage_msgs::objects::LabelledFrame`] for mapping.
//!
//! [`ros2`] decodes `sensor_msgs/Image` and `CameraInfo` CDR bytes into
//! frames. [`bench`] computes accuracy figures from plain inputs.

pub mod bench;
pub mod cloud;
pub mod config;
pub mod error;
pub mod fit;
pub mod held;
pub mod pipeline;
pub mod plane;
pub mod recognise;
pub mod ros2;
pub mod segment;
pub mod silhouette;
pub mod tracker;

pub use config::{PerceptionConfig, WorkspaceConfig};
pub use error::PerceptionError;
pub use pipeline::{Perception, PerceptionOutput};
pub use tracker::Tracker;
