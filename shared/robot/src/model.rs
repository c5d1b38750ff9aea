//! [`RobotModel`]: a kinematic tree with a chosen chain, a tool frame and
//! the active joints.

use crate::error::RobotError;
use crate::urdf_load::{JointKind, LoadOptions, RobotTree};
use nalgebra::{Isometry3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};

/// Which part of a tree is the manipulator, and how the rest is held.
#[derive(Clone, Debug)]
pub struct ModelSpec {
    /// First link of the chain (the joints above it never move).
    pub base_link: String,
    /// Last link of the chain (the flange).
    pub tip_link: String,
    /// Tool (grasp) frame relative to the tip link.
    pub tool_offset: Isometry3<f64>,
    /// World pose of the tree's root link.
    pub base_pose: Isometry3<f64>,
    /// Positions for movable joints that are not active (default: 0
    /// clamped into the joint's limits).
    pub fixed_positions: Vec<(String, f64)>,
    /// Movable chain joints that stay fixed anyway (at their fixed position).
    pub locked_joints: Vec<String>,
    /// Links that belong to the gripper (never checked against a held
    /// object). Default: the tip link and everything below it.
    pub gripper_links: Option<Vec<String>>,
    /// Links exempt from a grasped object at the grasp (the fingers).
    /// Default: gripper links whose name contains "finger", else all
    /// gripper links.
    pub finger_links: Option<Vec<String>>,
    /// Preferred ("home") configuration: IK's second seed and null-space
    /// bias. Default: every active joint at 0 clamped into its limits.
    pub home: Option<Vec<f64>>,
    /// Acceleration limits of the active joints (a data sheet's). Default:
    /// from the velocity limits ([`crate::dynamics::DynamicLimits::from_velocity`]).
    pub acceleration_limits: Option<Vec<f64>>,
    /// Jerk limits of the active joints. Default: from the acceleration
    /// limits ([`crate::dynamics::DynamicLimits::from_velocity`]).
    pub jerk_limits: Option<Vec<f64>>,
}

impl ModelSpec {
    /// A chain from `base_link` to `tip_link` with an identity tool offset
    /// and base pose.
    pub fn new(base_link: impl Into<String>, tip_link: impl Into<String>) -> Self {
        ModelSpec {
            base_link: base_link.into(),
            tip_link: tip_link.into(),
            tool_offset: Isometry3::identity(),
            base_pose: Isometry3::identity(),
            fixed_positions: Vec::new(),
            locked_joints: Vec::new(),
            gripper_links: None,
            finger_links: None,
            home: None,
            acceleration_limits: None,
            jerk_limits: None,
        }
    }

    /// The chain from the root to the leaf with the most revolute or
    /// continuous joints above it (ties: fewer prismatic joints, then the
    /// deeper leaf, then file order).
    pub fn auto(tree: &RobotTree) -> Self {
        let mut best = (tree.root, 0usize, usize::MAX, 0usize);
        for &l in &tree.order {
            let path = tree.path(tree.root, l).unwrap_or_default();
            let rot = path
                .iter()
                .filter(|&&j| {
                    matches!(
                        tree.joints[j].kind,
                        JointKind::Revolute | JointKind::Continuous
                    )
                })
                .count();
            let pri = path
                .iter()
                .filter(|&&j| tree.joints[j].kind == JointKind::Prismatic)
                .count();
            let key = (rot, std::cmp::Reverse(pri), path.len());
            if key > (best.1, std::cmp::Reverse(best.2), best.3) {
                best = (l, rot, pri, path.len());
            }
        }
        ModelSpec::new(
            tree.links[tree.root].name.clone(),
            tree.links[best.0].name.clone(),
        )
    }
}

/// Where a joint's position comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Source {
    /// Never moves.
    Const(f64),
    /// `multiplier · q[active] + offset` (plain active joints use 1 and 0).
    Active {
        index: usize,
        multiplier: f64,
        offset: f64,
    },
}

/// Motion of one FK step.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Motion {
    Fixed,
    Revolute(Unit<Vector3<f64>>),
    Prismatic(Unit<Vector3<f64>>),
}

/// One precomputed FK step: `pose[link] = pose[parent] · origin · motion(q)`.
#[derive(Clone, Debug)]
pub(crate) struct FkStep {
    pub link: usize,
    pub parent: usize,
    pub origin: Isometry3<f64>,
    pub motion: Motion,
    pub source: Source,
    /// Revolute: `origin.rotation · (0, axis)`, so that `origin · rot(axis,
    /// v)` has rotation `cos(v/2) · origin.rotation + sin(v/2) · turn`.
    /// Prismatic: the axis in the parent frame (`origin.rotation · axis`).
    /// Zero for fixed steps.
    turn: Quaternion<f64>,
}

impl FkStep {
    /// A step from its joint's origin, motion and position source.
    pub(crate) fn new(
        link: usize,
        parent: usize,
        origin: Isometry3<f64>,
        motion: Motion,
        source: Source,
    ) -> Self {
        let turn = match motion {
            Motion::Fixed => Quaternion::new(0.0, 0.0, 0.0, 0.0),
            Motion::Revolute(a) => {
                origin.rotation.into_inner() * Quaternion::from_imag(a.into_inner())
            }
            Motion::Prismatic(a) => Quaternion::from_imag(origin.rotation * a.into_inner()),
        };
        FkStep {
            link,
            parent,
            origin,
            motion,
            source,
            turn,
        }
    }

    /// `origin · motion(v)` for the joint at position `v`, in one product
    /// (the same transform as composing the two isometries).
    #[inline]
    pub(crate) fn local(&self, v: f64) -> Isometry3<f64> {
        match self.motion {
            Motion::Fixed => self.origin,
            Motion::Revolute(_) => {
                let (s, c) = (0.5 * v).sin_cos();
                Isometry3::from_parts(
                    self.origin.translation,
                    UnitQuaternion::new_unchecked(
                        self.origin.rotation.into_inner() * c + self.turn * s,
                    ),
                )
            }
            Motion::Prismatic(_) => Isometry3::from_parts(
                Translation3::from(self.origin.translation.vector + self.turn.imag() * v),
                self.origin.rotation,
            ),
        }
    }
}

/// A robot: the kinematic tree, the chain, the tool frame and the active
/// joints (see the crate docs for conventions).
#[derive(Clone, Debug)]
pub struct RobotModel {
    pub(crate) tree: RobotTree,
    /// FK steps for every non-root link, in topological order.
    pub(crate) steps: Vec<FkStep>,
    /// Indices into `steps` of the joints from the root to the tip.
    pub(crate) chain_steps: Vec<usize>,
    pub(crate) active: Vec<usize>,
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
    pub(crate) velocity: Vec<f64>,
    pub(crate) dynamics: crate::dynamics::DynamicLimits,
    pub(crate) base_link: usize,
    pub(crate) tip_link: usize,
    pub(crate) chain_links: Vec<usize>,
    pub(crate) tool_offset: Isometry3<f64>,
    pub(crate) base_pose: Isometry3<f64>,
    pub(crate) gripper: Vec<bool>,
    pub(crate) fingers: Vec<bool>,
    pub(crate) home: Vec<f64>,
    /// Position of every joint when all active joints are 0 (fixed joints 0).
    pub(crate) joint_fixed: Vec<f64>,
    /// The chain's shoulder-to-wrist reach (IK's quick refusal).
    pub(crate) reach: Option<crate::reach_bound::ReachBound>,
    /// The closed-form S-R-S structure, when the chain has one (IK's
    /// screen of unsolvable targets).
    pub(crate) srs: Option<crate::srs_ik::SrsArm>,
}

impl RobotModel {
    /// Builds a model from a validated tree.
    pub fn new(tree: RobotTree, spec: &ModelSpec) -> Result<Self, RobotError> {
        let link = |name: &str| {
            tree.link_index(name).ok_or_else(|| RobotError::NoSuchLink {
                link: name.to_string(),
            })
        };
        let base = link(&spec.base_link)?;
        let tip = link(&spec.tip_link)?;
        let chain_joints = tree.path(base, tip).ok_or_else(|| RobotError::NotAChain {
            base: spec.base_link.clone(),
            tip: spec.tip_link.clone(),
        })?;
        for (name, _) in &spec.fixed_positions {
            tree.joint_index(name)
                .ok_or_else(|| RobotError::NoSuchJoint {
                    joint: name.clone(),
                })?;
        }
        for name in &spec.locked_joints {
            tree.joint_index(name)
                .ok_or_else(|| RobotError::NoSuchJoint {
                    joint: name.clone(),
                })?;
        }
        let active: Vec<usize> = chain_joints
            .iter()
            .copied()
            .filter(|&j| {
                let jt = &tree.joints[j];
                jt.kind.is_movable() && jt.mimic.is_none() && !spec.locked_joints.contains(&jt.name)
            })
            .collect();
        let n = tree.joints.len();
        // Fixed values of the non-active joints.
        let mut fixed = vec![0.0; n];
        for (j, jt) in tree.joints.iter().enumerate() {
            let v = spec
                .fixed_positions
                .iter()
                .find(|(name, _)| *name == jt.name)
                .map(|p| p.1)
                .unwrap_or(0.0);
            fixed[j] = v.clamp(jt.lower, jt.upper);
        }
        // Resolve each joint's source (following mimic chains).
        let mut sources = vec![Source::Const(0.0); n];
        for j in 0..n {
            let mut mult = 1.0;
            let mut off = 0.0;
            let mut cur = j;
            let mut guard = 0;
            while let Some(m) = &tree.joints[cur].mimic {
                let leader = tree
                    .joint_index(&m.joint)
                    .ok_or_else(|| RobotError::BadMimic {
                        joint: tree.joints[cur].name.clone(),
                        leader: m.joint.clone(),
                        reason: "no such joint".into(),
                    })?;
                off += mult * m.offset;
                mult *= m.multiplier;
                cur = leader;
                guard += 1;
                if guard > n {
                    return Err(RobotError::BadMimic {
                        joint: tree.joints[j].name.clone(),
                        leader: m.joint.clone(),
                        reason: "mimic cycle".into(),
                    });
                }
            }
            sources[j] = match active.iter().position(|&a| a == cur) {
                Some(index) => Source::Active {
                    index,
                    multiplier: mult,
                    offset: off,
                },
                None if !tree.joints[j].kind.is_movable() => Source::Const(0.0),
                None if cur == j => Source::Const(fixed[j]),
                None => {
                    let jt = &tree.joints[j];
                    Source::Const((mult * fixed[cur] + off).clamp(jt.lower, jt.upper))
                }
            };
        }
        let mut steps = Vec::with_capacity(tree.links.len());
        let mut step_of_joint = vec![usize::MAX; n];
        for &l in &tree.order {
            let Some(j) = tree.parent_joint[l] else {
                continue;
            };
            let jt = &tree.joints[j];
            let motion = match jt.kind {
                JointKind::Fixed => Motion::Fixed,
                JointKind::Revolute | JointKind::Continuous => Motion::Revolute(jt.axis),
                JointKind::Prismatic => Motion::Prismatic(jt.axis),
            };
            step_of_joint[j] = steps.len();
            steps.push(FkStep::new(l, jt.parent, jt.origin, motion, sources[j]));
        }
        let root_path = tree.path(tree.root, tip).unwrap_or_default();
        let chain_steps = root_path.iter().map(|&j| step_of_joint[j]).collect();
        let mut chain_links = vec![base];
        chain_links.extend(chain_joints.iter().map(|&j| tree.joints[j].child));

        let lower: Vec<f64> = active.iter().map(|&j| tree.joints[j].lower).collect();
        let upper: Vec<f64> = active.iter().map(|&j| tree.joints[j].upper).collect();
        let velocity: Vec<f64> = active.iter().map(|&j| tree.joints[j].velocity).collect();
        let mut dynamics = crate::dynamics::DynamicLimits::from_velocity(&velocity);
        for (given, into, what) in [
            (
                &spec.acceleration_limits,
                &mut dynamics.acceleration,
                "acceleration",
            ),
            (&spec.jerk_limits, &mut dynamics.jerk, "jerk"),
        ] {
            if let Some(v) = given {
                if v.len() != active.len() || v.iter().any(|x| !x.is_finite() || *x <= 0.0) {
                    return Err(RobotError::InvalidSpec(format!(
                        "{what} limits: {} positive values expected, got {v:?}",
                        active.len()
                    )));
                }
                into.clone_from(v);
            }
        }

        let mut below_tip = vec![false; tree.links.len()];
        below_tip[tip] = true;
        for &l in &tree.order {
            if let Some(j) = tree.parent_joint[l] {
                if below_tip[tree.joints[j].parent] {
                    below_tip[l] = true;
                }
            }
        }
        let names_to_mask = |names: &[String]| -> Result<Vec<bool>, RobotError> {
            let mut m = vec![false; tree.links.len()];
            for name in names {
                m[link(name)?] = true;
            }
            Ok(m)
        };
        let gripper = match &spec.gripper_links {
            Some(names) => names_to_mask(names)?,
            None => below_tip.clone(),
        };
        let fingers = match &spec.finger_links {
            Some(names) => names_to_mask(names)?,
            None => {
                let f: Vec<bool> = (0..tree.links.len())
                    .map(|l| gripper[l] && tree.links[l].name.to_lowercase().contains("finger"))
                    .collect();
                if f.iter().any(|&b| b) {
                    f
                } else {
                    gripper.clone()
                }
            }
        };
        let home = match &spec.home {
            Some(h) if h.len() != active.len() => {
                return Err(RobotError::WrongDof {
                    expected: active.len(),
                    got: h.len(),
                })
            }
            Some(h) => h
                .iter()
                .enumerate()
                .map(|(i, v)| v.clamp(lower[i], upper[i]))
                .collect(),
            None => (0..active.len())
                .map(|i| 0.0f64.clamp(lower[i], upper[i]))
                .collect(),
        };
        let mut model = RobotModel {
            tree,
            steps,
            chain_steps,
            active,
            lower,
            upper,
            velocity,
            dynamics,
            base_link: base,
            tip_link: tip,
            chain_links,
            tool_offset: spec.tool_offset,
            base_pose: spec.base_pose,
            gripper,
            fingers,
            home,
            joint_fixed: fixed,
            reach: None,
            srs: None,
        };
        model.reach = model.reach_bound();
        model.srs = crate::srs_ik::SrsArm::from_model(&model);
        Ok(model)
    }

    /// Parses URDF text and builds a model from it.
    pub fn from_urdf_str(
        xml: &str,
        opts: &LoadOptions,
        spec: &ModelSpec,
    ) -> Result<Self, RobotError> {
        RobotModel::new(crate::urdf_load::load_urdf_str(xml, opts)?, spec)
    }

    /// The kinematic tree.
    pub fn tree(&self) -> &RobotTree {
        &self.tree
    }

    /// The chain's closed-form S-R-S structure, if it has one (see
    /// [`crate::srs_ik`]).
    pub fn srs_arm(&self) -> Option<&crate::srs_ik::SrsArm> {
        self.srs.as_ref()
    }

    /// Number of active joints (degrees of freedom).
    pub fn dof(&self) -> usize {
        self.active.len()
    }

    /// Number of links.
    pub fn link_count(&self) -> usize {
        self.tree.links.len()
    }

    /// Name of link `i`.
    pub fn link_name(&self, i: usize) -> &str {
        &self.tree.links[i].name
    }

    /// Index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.tree.link_index(name)
    }

    /// Names of the active joints, in chain order.
    pub fn active_joint_names(&self) -> Vec<&str> {
        self.active
            .iter()
            .map(|&j| self.tree.joints[j].name.as_str())
            .collect()
    }

    /// Indices (into [`RobotTree::joints`]) of the active joints.
    pub fn active_joints(&self) -> &[usize] {
        &self.active
    }

    /// Lower position limits of the active joints.
    pub fn lower_limits(&self) -> &[f64] {
        &self.lower
    }

    /// Upper position limits of the active joints.
    pub fn upper_limits(&self) -> &[f64] {
        &self.upper
    }

    /// Velocity limits of the active joints (0 when the URDF gives none).
    pub fn velocity_limits(&self) -> &[f64] {
        &self.velocity
    }

    /// Velocity, acceleration and jerk limits of the active joints.
    pub fn dynamic_limits(&self) -> &crate::dynamics::DynamicLimits {
        &self.dynamics
    }

    /// The chain's base and tip link indices.
    pub fn chain_ends(&self) -> (usize, usize) {
        (self.base_link, self.tip_link)
    }

    /// Links of the chain, base first.
    pub fn chain_links(&self) -> &[usize] {
        &self.chain_links
    }

    /// Tool frame relative to the tip link.
    pub fn tool_offset(&self) -> &Isometry3<f64> {
        &self.tool_offset
    }

    /// Sets the tool frame relative to the tip link.
    pub fn set_tool_offset(&mut self, offset: Isometry3<f64>) {
        self.tool_offset = offset;
    }

    /// World pose of the tree's root link.
    pub fn base_pose(&self) -> &Isometry3<f64> {
        &self.base_pose
    }

    /// Sets the world pose of the tree's root link.
    pub fn set_base_pose(&mut self, pose: Isometry3<f64>) {
        self.base_pose = pose;
    }

    /// The preferred configuration (IK seed and null-space bias).
    pub fn home(&self) -> &[f64] {
        &self.home
    }

    /// True when link `i` belongs to the gripper.
    pub fn is_gripper_link(&self, i: usize) -> bool {
        self.gripper[i]
    }

    /// True when link `i` is a finger (exempt from a grasped object at the grasp).
    pub fn is_finger_link(&self, i: usize) -> bool {
        self.fingers[i]
    }

    /// True when every value is finite and within the limits (with `tol`).
    pub fn within_limits(&self, q: &[f64], tol: f64) -> bool {
        q.len() == self.dof()
            && q.iter().enumerate().all(|(i, v)| {
                v.is_finite() && *v >= self.lower[i] - tol && *v <= self.upper[i] + tol
            })
    }

    /// Clamps `q` into the joint limits.
    pub fn clamp(&self, q: &mut [f64]) {
        for (i, v) in q.iter_mut().enumerate() {
            *v = v.clamp(self.lower[i], self.upper[i]);
        }
    }

    /// Position of every joint of the tree (file order) for active values `q`.
    pub fn joint_positions(&self, q: &[f64]) -> Vec<f64> {
        let mut out = self.joint_fixed.clone();
        for s in &self.steps {
            if let Some(j) = self.tree.parent_joint[s.link] {
                out[j] = s.source.value(q);
            }
        }
        out
    }
}

impl Source {
    #[inline]
    pub(crate) fn value(&self, q: &[f64]) -> f64 {
        match *self {
            Source::Const(v) => v,
            Source::Active {
                index,
                multiplier,
                offset,
            } => multiplier * q[index] + offset,
        }
    }
}
