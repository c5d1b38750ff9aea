//! The simulated world. Ground truth lives here and only here.
//!
//! - [`scene`]: the scene file (workspace, camera, robot base, model
//!   library, object instances, target), loaded with errors that name the
//!   file, field and reason.
//! - [`generate`]: a deterministic generator of the seed paper's protocol.
//! - [`render`]: a ray-cast RGB-D camera (depth, shaded colour, instance
//!   segmentation) over a bounding-volume hierarchy, parallel over tiles.
//! - [`world`]: the world's state (object poses, held object, joints) and
//!   its rules for picking and placing.
//!
//! Only the robot driver's simulator backend, the launcher and evaluation
//! code may depend on this crate; perception, mapping and the planners
//! learn the world from messages.

pub mod generate;
pub mod render;
pub mod scene;
pub mod support;
pub mod world;

pub use generate::{generate, GenerateOptions};
pub use render::{robot_renderables, Renderable, Rendered, Renderer};
pub use scene::{CameraSpec, ObjectInstance, Scene, SceneError, Workspace, WorkspaceBox};
pub use world::{World, WorldError};
