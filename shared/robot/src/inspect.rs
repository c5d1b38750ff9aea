//! A serialisable inspection report of a robot description (for
//! `rummage robot inspect FILE [--package-path NAME=DIR …] [--json]`).

use crate::error::RobotError;
use crate::model::{ModelSpec, RobotModel};
use crate::urdf_load::{load_urdf_file, LoadOptions, Mimic};
use serde::Serialize;
use std::fmt;
use std::path::Path;

/// One joint of the report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JointReport {
    /// Name.
    pub name: String,
    /// `"revolute"`, `"continuous"`, `"prismatic"` or `"fixed"`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Parent link.
    pub parent: String,
    /// Child link.
    pub child: String,
    /// Lower limit (`None` when unbounded or fixed).
    pub lower: Option<f64>,
    /// Upper limit (`None` when unbounded or fixed).
    pub upper: Option<f64>,
    /// Velocity limit (`None` for fixed joints).
    pub velocity: Option<f64>,
    /// Mimic relation.
    pub mimic: Option<Mimic>,
}

/// The chain of the report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChainReport {
    /// Base link.
    pub base: String,
    /// Tip link.
    pub tip: String,
    /// Links from base to tip.
    pub links: Vec<String>,
    /// Active joints in chain order.
    pub active_joints: Vec<String>,
}

/// What `rummage robot inspect` prints.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct InspectReport {
    /// The robot's name.
    pub robot: String,
    /// The root link.
    pub root_link: String,
    /// Every joint, in file order.
    pub joints: Vec<JointReport>,
    /// The chain.
    pub chain: ChainReport,
    /// Number of links.
    #[serde(rename = "links")]
    pub link_count: usize,
    /// Number of collision shapes.
    #[serde(rename = "collision_shapes")]
    pub collision_shape_count: usize,
    /// Tool pose at the zero configuration (world frame = root frame).
    pub tool_pose_at_zero: rummage_geom::Pose,
    /// The same as xyz (m) and roll-pitch-yaw (rad).
    pub tool_xyz_rpy_at_zero: [f64; 6],
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl InspectReport {
    /// The report of a model.
    pub fn of_model(model: &RobotModel) -> Self {
        let t = model.tree();
        let joints = t
            .joints
            .iter()
            .map(|j| {
                let fixed = !j.kind.is_movable();
                JointReport {
                    name: j.name.clone(),
                    kind: j.kind.as_str().to_string(),
                    parent: t.links[j.parent].name.clone(),
                    child: t.links[j.child].name.clone(),
                    lower: if fixed { None } else { finite(j.lower) },
                    upper: if fixed { None } else { finite(j.upper) },
                    velocity: if fixed { None } else { Some(j.velocity) },
                    mimic: j.mimic.clone(),
                }
            })
            .collect();
        let (base, tip) = model.chain_ends();
        let zero = vec![0.0; model.dof()];
        let tool = model.tool_pose(&zero);
        let (r, p, y) = tool.rotation.euler_angles();
        let v = tool.translation.vector;
        InspectReport {
            robot: t.name.clone(),
            root_link: t.links[t.root].name.clone(),
            joints,
            chain: ChainReport {
                base: model.link_name(base).to_string(),
                tip: model.link_name(tip).to_string(),
                links: model
                    .chain_links()
                    .iter()
                    .map(|&l| model.link_name(l).to_string())
                    .collect(),
                active_joints: model
                    .active_joint_names()
                    .iter()
                    .map(|s| s.to_string())
                    .collect(),
            },
            link_count: model.link_count(),
            collision_shape_count: t.collision_count(),
            tool_pose_at_zero: rummage_geom::Pose::from_isometry(&tool),
            tool_xyz_rpy_at_zero: [v.x, v.y, v.z, r, p, y],
        }
    }
}

/// Loads a URDF file and reports on it. The chain runs from the root to
/// `tip` (default: the leaf with the most revolute joints above it, see
/// [`ModelSpec::auto`]); the tool frame is the tip frame.
pub fn inspect_file(
    path: impl AsRef<Path>,
    opts: &LoadOptions,
    tip: Option<&str>,
) -> Result<InspectReport, RobotError> {
    let tree = load_urdf_file(path, opts)?;
    let mut spec = ModelSpec::auto(&tree);
    if let Some(t) = tip {
        spec.tip_link = t.to_string();
    }
    // Home defaults to zero (clamped); inspection reports the zero config
    // even if it lies outside the limits.
    let model = RobotModel::new(tree, &spec)?;
    Ok(InspectReport::of_model(&model))
}

impl fmt::Display for InspectReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_else(|| "-".into());
        writeln!(f, "robot `{}` (root link `{}`)", self.robot, self.root_link)?;
        writeln!(
            f,
            "{} links, {} collision shapes, {} joints",
            self.link_count,
            self.collision_shape_count,
            self.joints.len()
        )?;
        writeln!(f, "joints:")?;
        for j in &self.joints {
            write!(
                f,
                "  {:28} {:10} {} -> {}  limits [{}, {}]  velocity {}",
                j.name,
                j.kind,
                j.parent,
                j.child,
                opt(j.lower),
                opt(j.upper),
                opt(j.velocity)
            )?;
            if let Some(m) = &j.mimic {
                write!(f, "  mimics {} (x{} {:+})", m.joint, m.multiplier, m.offset)?;
            }
            writeln!(f)?;
        }
        writeln!(
            f,
            "chain: {} -> {} ({} active joints)",
            self.chain.base,
            self.chain.tip,
            self.chain.active_joints.len()
        )?;
        writeln!(f, "  links:  {}", self.chain.links.join(" -> "))?;
        writeln!(f, "  active: {}", self.chain.active_joints.join(", "))?;
        let t = &self.tool_xyz_rpy_at_zero;
        write!(
            f,
            "tool pose at zero: xyz ({:.4}, {:.4}, {:.4}) m, rpy ({:.4}, {:.4}, {:.4}) rad",
            t[0], t[1], t[2], t[3], t[4], t[5]
        )
    }
}
