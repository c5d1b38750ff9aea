//! Robot model for rummage: URDF loading, kinematics and collision checking.
pub mod distance_field;
pub mod error;
pub mod geometry;
pub mod ik;
pub mod kinematics;
pub mod model;
pub mod rng;
pub mod sda10f;
pub mod spheres;
pub mod urdf_load;

pub use error::RobotError;
pub use geometry::{CollisionGeom, LinkShape};
pub use ik::{IkConfig, IkError, IkSolution, IkTarget};
pub use model::{ModelSpec, RobotModel};
pub use rng::SplitMix64;
pub use urdf_load::{load_urdf_file, load_urdf_str, Joint, JointKind, Link, LoadOptions, Mimic, RobotTree};
pub mod collision;
pub mod environment;
pub mod self_collision;
pub mod inspect;
