//! URDF loading: parsing with `urdf-rs`, validation, mesh resolution.
//!
//! Only collision geometry is loaded; `<visual>` elements are ignored
//! entirely (their meshes are never opened).

use crate::error::RobotError;
use crate::geometry::{CollisionGeom, LinkShape};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::shape::ConvexPolyhedron;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// How to resolve mesh file names while loading a URDF.
#[derive(Clone, Debug)]
pub struct LoadOptions {
    /// Explicit package locations: `package://NAME/rest` resolves to
    /// `DIR/rest`. Searched before `ROS_PACKAGE_PATH`.
    pub package_paths: Vec<(String, PathBuf)>,
    /// Directory that relative mesh paths are resolved against (the URDF
    /// file's directory when loading from a file; the current directory
    /// when `None`).
    pub base_dir: Option<PathBuf>,
    /// Also search the `ROS_PACKAGE_PATH` environment variable: for each
    /// listed directory `D`, `D/NAME` (or `D` itself when its last component
    /// is `NAME`) is the package.
    pub use_ros_package_path: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            package_paths: Vec::new(),
            base_dir: None,
            use_ros_package_path: true,
        }
    }
}

impl LoadOptions {
    /// Adds a package location.
    pub fn with_package(mut self, name: impl Into<String>, dir: impl Into<PathBuf>) -> Self {
        self.package_paths.push((name.into(), dir.into()));
        self
    }

    /// Adds a package location given as a command-line `NAME=DIR` argument.
    pub fn with_package_arg(self, arg: &str) -> Result<Self, String> {
        match arg.split_once('=') {
            Some((name, dir)) if !name.is_empty() && !dir.is_empty() => {
                Ok(self.with_package(name, dir))
            }
            _ => Err(format!("package path `{arg}` is not of the form NAME=DIR")),
        }
    }

    /// Sets the directory for relative mesh paths.
    pub fn with_base_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.base_dir = Some(dir.into());
        self
    }

    fn find_package(&self, name: &str) -> Option<PathBuf> {
        if let Some((_, dir)) = self.package_paths.iter().find(|(n, _)| n == name) {
            return Some(dir.clone());
        }
        if self.use_ros_package_path {
            let var = std::env::var_os("ROS_PACKAGE_PATH")?;
            for dir in std::env::split_paths(&var) {
                let candidate = dir.join(name);
                if candidate.is_dir() {
                    return Some(candidate);
                }
                if dir.file_name().is_some_and(|f| f == name) && dir.is_dir() {
                    return Some(dir);
                }
            }
        }
        None
    }
}

/// A joint's type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Rotation about the axis, with limits.
    Revolute,
    /// Rotation about the axis, unlimited.
    Continuous,
    /// Translation along the axis, with limits.
    Prismatic,
    /// No motion.
    Fixed,
}

impl JointKind {
    /// The URDF type name.
    pub fn as_str(&self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
        }
    }

    /// True for every kind but `Fixed`.
    pub fn is_movable(&self) -> bool {
        !matches!(self, JointKind::Fixed)
    }
}

/// A `<mimic>` element: `value = multiplier · leader + offset`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Mimic {
    /// The leader joint's name.
    pub joint: String,
    /// Multiplier (default 1).
    pub multiplier: f64,
    /// Offset (default 0).
    pub offset: f64,
}

/// A validated joint.
#[derive(Clone, Debug)]
pub struct Joint {
    /// Name.
    pub name: String,
    /// Type.
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Pose of the joint frame in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Unit axis in the joint frame (meaningless for fixed joints).
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit (−∞ for continuous joints).
    pub lower: f64,
    /// Upper position limit (+∞ for continuous joints).
    pub upper: f64,
    /// Velocity limit (rad/s or m/s; 0 when not given).
    pub velocity: f64,
    /// Mimic relation, if any.
    pub mimic: Option<Mimic>,
}

/// A link with its collision geometry.
#[derive(Clone, Debug)]
pub struct Link {
    /// Name.
    pub name: String,
    /// Collision shapes, each with its own origin.
    pub collisions: Vec<CollisionGeom>,
}

/// A validated kinematic tree.
#[derive(Clone, Debug)]
pub struct RobotTree {
    /// The robot's name.
    pub name: String,
    /// Links, in file order.
    pub links: Vec<Link>,
    /// Joints, in file order.
    pub joints: Vec<Joint>,
    /// Index of the root link.
    pub root: usize,
    /// For each link, the joint whose child it is (`None` for the root).
    pub parent_joint: Vec<Option<usize>>,
    /// Links in topological order (every parent before its children).
    pub order: Vec<usize>,
}

impl RobotTree {
    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// The joints from `base` down to `tip` (in order), or `None` when
    /// `base` is not an ancestor of (or equal to) `tip`.
    pub fn path(&self, base: usize, tip: usize) -> Option<Vec<usize>> {
        let mut joints = Vec::new();
        let mut link = tip;
        while link != base {
            let j = self.parent_joint[link]?;
            joints.push(j);
            link = self.joints[j].parent;
        }
        joints.reverse();
        Some(joints)
    }

    /// Total number of collision shapes.
    pub fn collision_count(&self) -> usize {
        self.links.iter().map(|l| l.collisions.len()).sum()
    }
}

/// Reads and validates a URDF file; relative mesh paths resolve against
/// the file's directory unless `opts.base_dir` is set.
pub fn load_urdf_file(path: impl AsRef<Path>, opts: &LoadOptions) -> Result<RobotTree, RobotError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| RobotError::Io {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let mut opts = opts.clone();
    if opts.base_dir.is_none() {
        opts.base_dir = Some(path.parent().map(Path::to_path_buf).unwrap_or_default());
    }
    load_urdf_str(&text, &opts)
}

/// Parses and validates URDF text.
pub fn load_urdf_str(xml: &str, opts: &LoadOptions) -> Result<RobotTree, RobotError> {
    let robot = urdf_rs::read_from_string(xml).map_err(|e| RobotError::Parse(e.to_string()))?;
    build_tree(&robot, opts)
}

fn isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, yw] = pose.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yw),
    )
}

fn finite_pose(pose: &urdf_rs::Pose) -> bool {
    pose.xyz
        .0
        .iter()
        .chain(pose.rpy.0.iter())
        .all(|v| v.is_finite())
}

fn build_tree(robot: &urdf_rs::Robot, opts: &LoadOptions) -> Result<RobotTree, RobotError> {
    let mut link_ix: HashMap<&str, usize> = HashMap::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for l in &robot.links {
        if link_ix.insert(l.name.as_str(), links.len()).is_some() {
            return Err(RobotError::DuplicateLink {
                link: l.name.clone(),
            });
        }
        let mut collisions = Vec::with_capacity(l.collision.len());
        for c in &l.collision {
            if !finite_pose(&c.origin) {
                return Err(RobotError::BadOrigin {
                    element: format!("link `{}` collision", l.name),
                });
            }
            let shape = load_geometry(&l.name, &c.geometry, opts)?;
            collisions.push(CollisionGeom {
                origin: isometry(&c.origin),
                shape,
            });
        }
        links.push(Link {
            name: l.name.clone(),
            collisions,
        });
    }

    let mut joint_names: HashMap<&str, usize> = HashMap::new();
    let mut joints = Vec::with_capacity(robot.joints.len());
    for j in &robot.joints {
        if joint_names.insert(j.name.as_str(), joints.len()).is_some() {
            return Err(RobotError::DuplicateJoint {
                joint: j.name.clone(),
            });
        }
        joints.push(build_joint(j, &link_ix)?);
    }
    // Mimic leaders must exist, be movable and not form cycles.
    for j in &joints {
        if let Some(m) = &j.mimic {
            let bad = |reason: &str| RobotError::BadMimic {
                joint: j.name.clone(),
                leader: m.joint.clone(),
                reason: reason.to_string(),
            };
            let Some(&mut_ix) = joint_names.get(m.joint.as_str()) else {
                return Err(bad("no such joint"));
            };
            if !joints[mut_ix].kind.is_movable() {
                return Err(bad("the leader is a fixed joint"));
            }
            let mut seen = vec![j.name.as_str()];
            let mut cur = mut_ix;
            while let Some(m2) = &joints[cur].mimic {
                if seen.contains(&joints[cur].name.as_str()) {
                    return Err(bad("mimic cycle"));
                }
                seen.push(joints[cur].name.as_str());
                match joint_names.get(m2.joint.as_str()) {
                    Some(&n) => cur = n,
                    None => break, // reported when that joint is visited
                }
            }
        }
    }

    let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
    for (ji, j) in joints.iter().enumerate() {
        if let Some(prev) = parent_joint[j.child] {
            return Err(RobotError::MultipleParents {
                link: links[j.child].name.clone(),
                joints: vec![joints[prev].name.clone(), j.name.clone()],
            });
        }
        parent_joint[j.child] = Some(ji);
    }
    let roots: Vec<usize> = (0..links.len())
        .filter(|&l| parent_joint[l].is_none())
        .collect();
    let root = match roots.as_slice() {
        [] => return Err(RobotError::NoRootLink),
        [r] => *r,
        many => {
            return Err(RobotError::MultipleRoots {
                links: many.iter().map(|&l| links[l].name.clone()).collect(),
            })
        }
    };
    // Breadth-first order from the root; unreached links sit on a cycle.
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    for j in &joints {
        children[j.parent].push(j.child);
    }
    let mut order = vec![root];
    let mut k = 0;
    while k < order.len() {
        let l = order[k];
        order.extend(children[l].iter().copied());
        k += 1;
    }
    if order.len() != links.len() {
        let mut reached = vec![false; links.len()];
        order.iter().for_each(|&l| reached[l] = true);
        let l = (0..links.len()).find(|&l| !reached[l]).unwrap_or(0);
        return Err(RobotError::Cycle {
            link: links[l].name.clone(),
        });
    }
    Ok(RobotTree {
        name: robot.name.clone(),
        links,
        joints,
        root,
        parent_joint,
        order,
    })
}

fn build_joint(j: &urdf_rs::Joint, link_ix: &HashMap<&str, usize>) -> Result<Joint, RobotError> {
    let name = j.name.clone();
    let kind = match j.joint_type {
        urdf_rs::JointType::Revolute => JointKind::Revolute,
        urdf_rs::JointType::Continuous => JointKind::Continuous,
        urdf_rs::JointType::Prismatic => JointKind::Prismatic,
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        ref other => {
            return Err(RobotError::UnsupportedJointType {
                joint: name,
                kind: format!("{other:?}").to_lowercase(),
            })
        }
    };
    let parent = *link_ix
        .get(j.parent.link.as_str())
        .ok_or_else(|| RobotError::UnknownLink {
            joint: name.clone(),
            role: "parent",
            link: j.parent.link.clone(),
        })?;
    let child = *link_ix
        .get(j.child.link.as_str())
        .ok_or_else(|| RobotError::UnknownLink {
            joint: name.clone(),
            role: "child",
            link: j.child.link.clone(),
        })?;
    if parent == child {
        return Err(RobotError::Cycle {
            link: j.parent.link.clone(),
        });
    }
    if !finite_pose(&j.origin) {
        return Err(RobotError::BadOrigin {
            element: format!("joint `{name}`"),
        });
    }
    let a = Vector3::from(j.axis.xyz.0);
    let axis = if kind.is_movable() {
        if !(a.iter().all(|v| v.is_finite()) && a.norm() > 1e-9) {
            return Err(RobotError::BadAxis {
                joint: name,
                axis: j.axis.xyz.0,
            });
        }
        Unit::new_normalize(a)
    } else {
        Vector3::z_axis()
    };
    let lim = &j.limit;
    let (lower, upper) = match kind {
        JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        JointKind::Fixed => (0.0, 0.0),
        _ => {
            if !(lim.lower.is_finite() && lim.upper.is_finite()) {
                return Err(RobotError::BadLimits {
                    joint: name,
                    reason: format!("lower {} and upper {} must be finite", lim.lower, lim.upper),
                });
            }
            if lim.lower > lim.upper {
                return Err(RobotError::BadLimits {
                    joint: name,
                    reason: format!("lower {} > upper {}", lim.lower, lim.upper),
                });
            }
            (lim.lower, lim.upper)
        }
    };
    let velocity = if lim.velocity.is_finite() {
        lim.velocity
    } else {
        0.0
    };
    if velocity < 0.0 {
        return Err(RobotError::BadLimits {
            joint: name,
            reason: format!("negative velocity limit {velocity}"),
        });
    }
    let mimic = j.mimic.as_ref().map(|m| Mimic {
        joint: m.joint.clone(),
        multiplier: m.multiplier.unwrap_or(1.0),
        offset: m.offset.unwrap_or(0.0),
    });
    if let Some(m) = &mimic {
        if !kind.is_movable() {
            return Err(RobotError::BadMimic {
                joint: name,
                leader: m.joint.clone(),
                reason: "a fixed joint cannot mimic".into(),
            });
        }
        if !(m.multiplier.is_finite() && m.offset.is_finite()) {
            return Err(RobotError::BadMimic {
                joint: name,
                leader: m.joint.clone(),
                reason: "multiplier and offset must be finite".into(),
            });
        }
    }
    Ok(Joint {
        name,
        kind,
        parent,
        child,
        origin: isometry(&j.origin),
        axis,
        lower,
        upper,
        velocity,
        mimic,
    })
}

fn positive(link: &str, what: &str, v: f64) -> Result<f64, RobotError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(RobotError::BadGeometry {
            link: link.to_string(),
            reason: format!("{what} must be finite and positive, got {v}"),
        })
    }
}

fn load_geometry(
    link: &str,
    g: &urdf_rs::Geometry,
    opts: &LoadOptions,
) -> Result<LinkShape, RobotError> {
    Ok(match g {
        urdf_rs::Geometry::Box { size } => {
            let [x, y, z] = size.0;
            LinkShape::Box {
                half_extents: Vector3::new(
                    positive(link, "box size x", x)?,
                    positive(link, "box size y", y)?,
                    positive(link, "box size z", z)?,
                ) * 0.5,
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => LinkShape::Cylinder {
            radius: positive(link, "cylinder radius", *radius)?,
            half_length: positive(link, "cylinder length", *length)? * 0.5,
        },
        urdf_rs::Geometry::Capsule { radius, length } => LinkShape::Capsule {
            radius: positive(link, "capsule radius", *radius)?,
            half_length: {
                if !(length.is_finite() && *length >= 0.0) {
                    return Err(RobotError::BadGeometry {
                        link: link.to_string(),
                        reason: format!(
                            "capsule length must be finite and non-negative, got {length}"
                        ),
                    });
                }
                length * 0.5
            },
        },
        urdf_rs::Geometry::Sphere { radius } => LinkShape::Sphere {
            radius: positive(link, "sphere radius", *radius)?,
        },
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
            for (v, axis) in scale.iter().zip(["x", "y", "z"]) {
                if !(v.is_finite() && *v != 0.0) {
                    return Err(RobotError::BadGeometry {
                        link: link.to_string(),
                        reason: format!(
                            "mesh `{filename}` scale {axis} must be finite and non-zero, got {v}"
                        ),
                    });
                }
            }
            let path = resolve_mesh_path(link, filename, opts)?;
            LinkShape::Convex {
                hull: Arc::new(load_hull(link, filename, &path, scale)?),
            }
        }
    })
}

/// Resolves a mesh file name (`package://NAME/...`, `file://...`, absolute
/// or relative) to a path.
pub fn resolve_mesh_path(
    link: &str,
    filename: &str,
    opts: &LoadOptions,
) -> Result<PathBuf, RobotError> {
    if let Some(rest) = filename.strip_prefix("package://") {
        let (package, rel) = rest.split_once('/').unwrap_or((rest, ""));
        let dir = opts
            .find_package(package)
            .ok_or_else(|| RobotError::UnknownPackage {
                link: link.to_string(),
                filename: filename.to_string(),
                package: package.to_string(),
            })?;
        return Ok(dir.join(rel));
    }
    let plain = filename.strip_prefix("file://").unwrap_or(filename);
    let p = Path::new(plain);
    if p.is_absolute() {
        Ok(p.to_path_buf())
    } else {
        Ok(opts.base_dir.clone().unwrap_or_default().join(p))
    }
}

fn load_hull(
    link: &str,
    filename: &str,
    path: &Path,
    scale: [f64; 3],
) -> Result<ConvexPolyhedron, RobotError> {
    let err = |reason: String| RobotError::Mesh {
        link: link.to_string(),
        filename: filename.to_string(),
        resolved: path.to_path_buf(),
        reason,
    };
    let scene = mesh_loader::Loader::default()
        .load(path)
        .map_err(|e| err(e.to_string()))?;
    let points: Vec<Point3<f64>> = scene
        .meshes
        .iter()
        .flat_map(|m| m.vertices.iter())
        .map(|v| {
            Point3::new(
                v[0] as f64 * scale[0],
                v[1] as f64 * scale[1],
                v[2] as f64 * scale[2],
            )
        })
        .collect();
    if points.len() < 4 {
        return Err(err(format!(
            "only {} vertices, a convex hull needs at least 4",
            points.len()
        )));
    }
    if !points
        .iter()
        .all(|p| p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(err("non-finite vertex".into()));
    }
    ConvexPolyhedron::from_convex_hull(&points)
        .ok_or_else(|| err("degenerate (flat) mesh: no convex hull".into()))
}
