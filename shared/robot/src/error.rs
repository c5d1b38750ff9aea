//! The crate's error type.

use std::path::PathBuf;

/// Why a robot description or model specification is unusable.
///
/// Every variant names the offending element (link or joint) and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// The URDF text is not well-formed XML or does not follow the URDF schema.
    #[error("URDF parse error: {0}")]
    Parse(String),
    /// A file could not be read.
    #[error("cannot read {path:?}: {reason}")]
    Io {
        /// The path that was read.
        path: PathBuf,
        /// The operating system's reason.
        reason: String,
    },
    /// Two links share a name.
    #[error("link `{link}` is defined more than once")]
    DuplicateLink {
        /// The repeated link name.
        link: String,
    },
    /// Two joints share a name.
    #[error("joint `{joint}` is defined more than once")]
    DuplicateJoint {
        /// The repeated joint name.
        joint: String,
    },
    /// A joint names a parent or child link that does not exist.
    #[error("joint `{joint}`: its {role} link `{link}` does not exist")]
    UnknownLink {
        /// The joint.
        joint: String,
        /// `"parent"` or `"child"`.
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// A link is the child of more than one joint.
    #[error("link `{link}` is the child of several joints: {joints:?}")]
    MultipleParents {
        /// The link.
        link: String,
        /// The joints that claim it as child.
        joints: Vec<String>,
    },
    /// Every link is some joint's child: the tree has no root.
    #[error("the URDF has no root link (every link is the child of a joint, so the joints form a cycle)")]
    NoRootLink,
    /// More than one link has no parent joint.
    #[error("the URDF has several root links (disconnected trees): {links:?}")]
    MultipleRoots {
        /// The parentless links.
        links: Vec<String>,
    },
    /// Some links are not reachable from the root: their joints form a cycle.
    #[error("link `{link}` is part of a kinematic cycle (not reachable from the root)")]
    Cycle {
        /// A link on the cycle.
        link: String,
    },
    /// A joint's limits are inconsistent or not finite.
    #[error("joint `{joint}`: bad limits ({reason})")]
    BadLimits {
        /// The joint.
        joint: String,
        /// What is wrong.
        reason: String,
    },
    /// A joint type this crate does not support (floating, planar, spherical).
    #[error("joint `{joint}`: unsupported joint type `{kind}`")]
    UnsupportedJointType {
        /// The joint.
        joint: String,
        /// The URDF type name.
        kind: String,
    },
    /// A movable joint with a zero or non-finite axis.
    #[error("joint `{joint}`: axis {axis:?} is not a finite non-zero vector")]
    BadAxis {
        /// The joint.
        joint: String,
        /// The axis as written.
        axis: [f64; 3],
    },
    /// A non-finite origin.
    #[error("{element}: origin is not finite")]
    BadOrigin {
        /// `joint NAME` or `link NAME`.
        element: String,
    },
    /// A mimic joint whose leader does not exist, is not movable, or that
    /// forms a mimic cycle.
    #[error("joint `{joint}`: bad mimic of `{leader}` ({reason})")]
    BadMimic {
        /// The mimicking joint.
        joint: String,
        /// The joint it names as leader.
        leader: String,
        /// What is wrong.
        reason: String,
    },
    /// A collision geometry with a zero, negative or non-finite size.
    #[error("link `{link}`: bad collision geometry ({reason})")]
    BadGeometry {
        /// The link.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// A `package://NAME/...` mesh whose package is not known.
    #[error("link `{link}`: collision mesh `{filename}`: package `{package}` not found (give --package-path {package}=DIR or set ROS_PACKAGE_PATH)")]
    UnknownPackage {
        /// The link.
        link: String,
        /// The filename as written in the URDF.
        filename: String,
        /// The package name.
        package: String,
    },
    /// A collision mesh that could not be read or has no usable convex hull.
    #[error("link `{link}`: collision mesh `{filename}` (resolved to {resolved:?}): {reason}")]
    Mesh {
        /// The link.
        link: String,
        /// The filename as written in the URDF.
        filename: String,
        /// The path it resolved to.
        resolved: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The model spec's limits are malformed.
    #[error("model spec: {0}")]
    InvalidSpec(String),
    /// A model specification names a link that does not exist.
    #[error("model spec: no link named `{link}`")]
    NoSuchLink {
        /// The missing link.
        link: String,
    },
    /// A model specification names a joint that does not exist.
    #[error("model spec: no joint named `{joint}`")]
    NoSuchJoint {
        /// The missing joint.
        joint: String,
    },
    /// The chain's base link is not an ancestor of its tip link.
    #[error("model spec: link `{base}` is not an ancestor of `{tip}`")]
    NotAChain {
        /// The base link.
        base: String,
        /// The tip link.
        tip: String,
    },
    /// A configuration with the wrong number of joint values.
    #[error("expected {expected} joint values, got {got}")]
    WrongDof {
        /// Number of active joints.
        expected: usize,
        /// Number of values given.
        got: usize,
    },
}
