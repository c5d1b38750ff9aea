//! Forward kinematics and the geometric Jacobian.
//!
//! FK walks precomputed steps (`parent · origin · motion(q)`), so the
//! `*_into` functions never allocate.

use crate::model::{Motion, RobotModel, Source};
use nalgebra::{Isometry3, Matrix6xX, Translation3, UnitQuaternion, Vector3, Vector6};

#[inline]
pub(crate) fn motion_transform(motion: &crate::model::Motion, v: f64) -> Option<Isometry3<f64>> {
    match motion {
        Motion::Fixed => None,
        Motion::Revolute(axis) => Some(Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(axis, v),
        )),
        Motion::Prismatic(axis) => Some(Isometry3::from_parts(
            Translation3::from(axis.into_inner() * v),
            UnitQuaternion::identity(),
        )),
    }
}

impl RobotModel {
    /// World poses of every link (indexed like [`crate::RobotTree::links`])
    /// for active joint values `q`, written into `out` (length ≥ link count).
    pub fn link_poses_into(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        debug_assert_eq!(q.len(), self.dof());
        out[self.tree.root] = self.base_pose;
        for s in &self.steps {
            out[s.link] = out[s.parent] * s.local(s.source.value(q));
        }
    }

    /// World poses of every link for active joint values `q`.
    pub fn link_poses(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut out = vec![Isometry3::identity(); self.link_count()];
        self.link_poses_into(q, &mut out);
        out
    }

    /// World pose of the chain's tip link.
    pub fn tip_pose(&self, q: &[f64]) -> Isometry3<f64> {
        let mut t = self.base_pose;
        for &k in &self.chain_steps {
            let s = &self.steps[k];
            t *= s.local(s.source.value(q));
        }
        t
    }

    /// World pose of the tool frame.
    pub fn tool_pose(&self, q: &[f64]) -> Isometry3<f64> {
        self.tip_pose(q) * self.tool_offset
    }

    /// The geometric Jacobian of the tool frame in the world frame, one
    /// column per active joint, rows `[linear velocity; angular velocity]`,
    /// written into `cols` (length ≥ dof). Returns the tool pose.
    pub fn jacobian_into(&self, q: &[f64], cols: &mut [Vector6<f64>]) -> Isometry3<f64> {
        for c in cols.iter_mut().take(self.dof()) {
            *c = Vector6::zeros();
        }
        // Joint frames along the chain: axis and origin in the world.
        let mut t = self.base_pose;
        // At most one pass to collect, one to fill: keep a small stack buffer.
        const MAX: usize = 64;
        let mut axes = [(Vector3::zeros(), Vector3::zeros(), 0usize, 0.0f64, false); MAX];
        let mut n = 0;
        for &k in &self.chain_steps {
            let s = &self.steps[k];
            // The joint's axis and origin in the world are the same before
            // and after its own motion (a turn about the axis keeps both; a
            // slide along it keeps the axis, and a prismatic column uses
            // only the axis).
            t *= s.local(s.source.value(q));
            if let (
                Source::Active {
                    index, multiplier, ..
                },
                true,
            ) = (s.source, n < MAX)
            {
                match s.motion {
                    Motion::Revolute(a) => {
                        axes[n] = (
                            t.rotation * a.into_inner(),
                            t.translation.vector,
                            index,
                            multiplier,
                            true,
                        );
                        n += 1;
                    }
                    Motion::Prismatic(a) => {
                        axes[n] = (
                            t.rotation * a.into_inner(),
                            t.translation.vector,
                            index,
                            multiplier,
                            false,
                        );
                        n += 1;
                    }
                    Motion::Fixed => {}
                }
            }
        }
        let tool = t * self.tool_offset;
        let p = tool.translation.vector;
        for &(axis, origin, index, mult, revolute) in axes.iter().take(n) {
            let col = if revolute {
                let lin = axis.cross(&(p - origin));
                Vector6::new(lin.x, lin.y, lin.z, axis.x, axis.y, axis.z)
            } else {
                Vector6::new(axis.x, axis.y, axis.z, 0.0, 0.0, 0.0)
            };
            cols[index] += col * mult;
        }
        tool
    }

    /// The geometric Jacobian of the tool frame (6 × dof, rows
    /// `[linear; angular]`, world frame).
    pub fn jacobian(&self, q: &[f64]) -> Matrix6xX<f64> {
        let mut cols = vec![Vector6::zeros(); self.dof()];
        self.jacobian_into(q, &mut cols);
        Matrix6xX::from_columns(&cols)
    }
}
