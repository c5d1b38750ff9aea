//! Robot model for rummage: URDF loading, kinematics (FK, Jacobian, IK) and
//! fast conservative collision checking.
//!
//! # Overview
//! - [`load_urdf_str`] / [`load_urdf_file`] parse a URDF (with `urdf-rs`)
//!   into a validated [`RobotTree`]: revolute, continuous, prismatic, fixed
//!   and mimic joints; collision boxes, cylinders, spheres, capsules and
//!   meshes (STL, OBJ, COLLADA via `mesh-loader`, each turned into its
//!   convex hull). `package://NAME/…` paths resolve through
//!   [`LoadOptions::package_paths`] and `ROS_PACKAGE_PATH`; relative paths
//!   against the URDF's directory. Visual geometry is ignored entirely.
//! - [`RobotModel`] picks a chain (base → tip link), a tool frame, the
//!   active joints and fixed values for the rest; it does FK
//!   ([`RobotModel::link_poses_into`], [`RobotModel::tool_pose`]), the
//!   geometric Jacobian ([`RobotModel::jacobian`]) and IK
//!   ([`RobotModel::solve_ik`]), which refuses at once a target whose
//!   wrist centre lies beyond the chain's shoulder-to-wrist reach
//!   ([`reach_bound`]), and, on a 7-joint S-R-S arm such as the SDA10F,
//!   refuses a target with no closed-form solution within the joint
//!   limits once the descent from the caller's seed has failed
//!   ([`srs_ik`]).
//! - [`RobotModel::default_sda10f`] is the project's robot (embedded URDF,
//!   see [`sda10f`]).
//! - [`collision::CollisionModel`] checks configurations and motions against
//!   an [`environment::Environment`], fast (sphere model + distance field)
//!   or exactly (parry3d).
//! - [`inspect::InspectReport`] backs `rummage robot inspect`.
//!
//! # Conventions
//! - World frame = the robot base frame of the project (metres, z up, x
//!   forward); the tree's root link sits at [`RobotModel::base_pose`].
//! - Configurations are the active joints' values in chain order (rad or m).
//! - Link frames are the URDF joint frames after the joint motion.
//! - Cylinders and capsules are z-up as in URDF (parry's are y-up; the
//!   conversion is in [`LinkShape::to_parry`]). A URDF `<capsule length>`
//!   is the length of the segment between the two cap centres.
//! - The Jacobian's rows are `[linear; angular]` velocity of the tool frame
//!   origin, in the world frame.
//! - Tool frame of the default robot: z = approach direction, y = finger
//!   closing direction, origin = grasp centre.
//!
//! # Limitations
//! - Floating, planar and spherical joints are rejected.
//! - A mesh collision shape is replaced by its convex hull (conservative,
//!   but concave links become fatter).
//! - The fast motion check is conservative for the continuous joint-space
//!   segment (spheres inflated by half the Cartesian step bound); the exact
//!   motion check is dense but discrete.
//! - Self-collision pairs that collide in the home configuration or in ≥ 95 %
//!   of random samples are never checked (as in MoveIt's setup assistant).
//! - The held object is only checked against the environment and the
//!   non-gripper links; voxels of the held object itself must be removed
//!   from the obstacle grid by the caller.
//! - The default SDA10F model keeps the torso at 0 and does not model the
//!   left arm; its URDF fingers sit at the maximum opening and the
//!   collision model moves them inwards per check
//!   ([`collision::CollisionModel::with_opening`]; the plain methods use
//!   the maximum opening); its default base pose is an assumption
//!   ([`sda10f::default_base_pose`]).
//! - The fast motion check uses conservative advancement per body: each
//!   moving link, checked pair of links and held-object piece is certified
//!   free for as long as its sphere model's clearance lower bound over its
//!   displacement bound allows, and is checked again only where that
//!   certificate ends (per-link bounding spheres as the broad phase); fixed
//!   links (pedestal, torso) are checked against the environment once per
//!   motion. The exact dense walk schedules the same pieces over its
//!   samples, so it checks at a sample only the bodies its distances do
//!   not certify there.

pub mod collision;
pub mod distance_field;
pub mod dynamics;
pub mod environment;
pub mod error;
pub mod geometry;
pub mod ik;
pub mod inspect;
pub mod kinematics;
pub mod model;
pub mod reach_bound;
pub mod rng;
pub mod sda10f;
pub mod self_collision;
pub mod spheres;
pub mod srs_ik;
pub mod urdf_load;

pub use collision::{
    CheckOptions, CollisionConfig, CollisionModel, CollisionReport, GripperView, MotionCheck,
};
pub use environment::{EnvObject, Environment, HeldObject, WorkspaceBox};
pub use error::RobotError;
pub use geometry::{CollisionGeom, LinkShape};
pub use ik::{IkConfig, IkError, IkSolution, IkTarget, IkWarmStart};
pub use inspect::{inspect_file, InspectReport};
pub use model::{ModelSpec, RobotModel};
pub use reach_bound::ReachBound;
pub use rng::SplitMix64;
pub use srs_ik::SrsArm;
pub use urdf_load::{
    load_urdf_file, load_urdf_str, Joint, JointKind, Link, LoadOptions, Mimic, RobotTree,
};

#[cfg(test)]
mod tests;
