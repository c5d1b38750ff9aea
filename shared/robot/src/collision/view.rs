//! [`GripperView`]: the collision checks at a given finger opening.

use super::*;

impl<'a> GripperView<'a> {
    /// The finger opening of this view (m).
    pub fn opening(&self) -> f64 {
        self.cm.cfg.nominal_finger_opening + 2.0 * self.shift
    }

    /// Link poses with the fingers at this view's opening.
    pub fn link_poses_into(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        self.cm.poses_into(q, self.shift, out)
    }

    /// The exact collision shapes of every link at `q`, in world poses.
    pub fn world_shapes(&self, q: &[f64]) -> Vec<(SharedShape, Isometry3<f64>)> {
        let mut poses = vec![Isometry3::identity(); self.cm.model.link_count()];
        self.link_poses_into(q, &mut poses);
        self.cm
            .exact
            .iter()
            .zip(&poses)
            .flat_map(|(shapes, p)| shapes.iter().map(move |(s, l)| (s.clone(), p * l)))
            .collect()
    }

    /// Fast conservative check of configuration `q`.
    pub fn check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        self.cm.check_config_shift(env, q, opts, self.shift)
    }

    /// Fast conservative check of the straight joint-space motion `q0 → q1`.
    pub fn check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.cm
            .check_motion_shift(env, q0, q1, opts, self.shift, true)
    }

    /// True when [`GripperView::check_motion`] finds the motion free (the
    /// same check, without building a collision's report).
    pub fn motion_free(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        self.cm
            .check_motion_shift(env, q0, q1, opts, self.shift, false)
            .is_free()
    }

    /// The fast check of the motions along `path` (consecutive waypoints),
    /// as [`GripperView::motion_free`] of each in turn but carrying each
    /// body's clearance certificate from one motion to the next: `None`
    /// when all are free, else the index of the first motion (from
    /// `path[i]` to `path[i + 1]`) not proved free.
    pub fn path_blocked_at(
        &self,
        env: &Environment,
        path: &[Vec<f64>],
        opts: &CheckOptions,
    ) -> Option<usize> {
        self.cm.check_path_shift(env, path, opts, self.shift)
    }

    /// True when the sphere model at `q` clears everything by `margin`
    /// (self pairs by twice that).
    #[cfg(test)]
    pub(crate) fn clear_by(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
        margin: f64,
    ) -> bool {
        let cm = self.cm;
        let mut poses = vec![Isometry3::identity(); cm.model.link_count()];
        cm.poses_into(q, self.shift, &mut poses);
        let prep = cm.prepare(env, opts);
        cm.clearance(env, &prep, opts, &poses, margin, &cm.moving, None)
            .is_some()
    }

    /// Exact check of configuration `q`.
    pub fn exact_check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        let prep = CollisionModel::exact_prepare(env);
        self.cm
            .exact_check_config_shift(env, &prep, q, opts, self.shift)
    }

    /// [`GripperView::exact_check_config`] in a prepared environment.
    pub fn exact_check_config_prepared(
        &self,
        env: &PreparedEnvironment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        self.cm
            .exact_check_config_shift(&env.env, &env.exact, q, opts, self.shift)
    }

    /// True when, at `q`, some gripper link's exact shape meets the
    /// environment (not the robot, not the held object). The gripper's
    /// pose is the tool's, so every arm posture with this tool pose meets
    /// it too.
    pub fn exact_gripper_meets_environment(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        self.gripper_meets(env, &CollisionModel::exact_prepare(env), q, opts)
    }

    /// [`GripperView::exact_gripper_meets_environment`] in a prepared
    /// environment.
    pub fn exact_gripper_meets_prepared(
        &self,
        env: &PreparedEnvironment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        self.gripper_meets(&env.env, &env.exact, q, opts)
    }

    pub(super) fn gripper_meets(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        q: &[f64],
        opts: &CheckOptions,
    ) -> bool {
        let cm = self.cm;
        let mut poses = vec![Isometry3::identity(); cm.model.link_count()];
        cm.poses_into(q, self.shift, &mut poses);
        let first = CheckOptions {
            all_contacts: false,
            ..opts.clone()
        };
        let mut rep = CollisionReport::default();
        for l in (0..cm.model.link_count()).filter(|&l| cm.model.is_gripper_link(l)) {
            for (s, local) in &cm.exact[l] {
                let p = poses[l] * local;
                let a = s.compute_aabb(&p);
                cm.exact_env(
                    env,
                    prep,
                    &first,
                    Body::Link(l),
                    s.as_ref(),
                    &p,
                    &a,
                    &mut rep,
                );
                if !rep.is_free() {
                    return true;
                }
            }
        }
        false
    }

    /// Exact dense check of the straight joint-space motion `q0 → q1`.
    pub fn exact_check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let prep = CollisionModel::exact_prepare(env);
        self.cm.exact_check_motion_shift(
            env,
            &prep,
            q0,
            q1,
            opts,
            self.shift,
            &mut exact_walk::Carry::default(),
        )
    }

    /// The continuous exact check of the straight joint-space motion
    /// `q0 → q1`: every instant of it, not samples ([`sweep`]).
    pub fn swept_check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let prep = CollisionModel::exact_prepare(env);
        self.cm
            .swept_check_motion_shift(env, &prep, q0, q1, opts, self.shift)
    }

    /// [`GripperView::swept_check_motion`] in a prepared environment.
    pub fn swept_check_motion_prepared(
        &self,
        env: &PreparedEnvironment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.cm
            .swept_check_motion_shift(&env.env, &env.exact, q0, q1, opts, self.shift)
    }

    /// The exact dense check of the motions between consecutive waypoints
    /// of `path`, as [`GripperView::exact_check_motion`] of each in turn
    /// (the same answer) but carrying each body's clearance certificate
    /// from one motion to the next: `None` when all are free, else the
    /// index of the first motion with a contact and its check.
    pub fn exact_check_path(
        &self,
        env: &Environment,
        path: &[Vec<f64>],
        opts: &CheckOptions,
    ) -> Option<(usize, MotionCheck)> {
        let prep = CollisionModel::exact_prepare(env);
        self.cm
            .exact_check_path_shift(env, &prep, path, opts, self.shift)
    }

    /// [`GripperView::exact_check_path`] in a prepared environment.
    pub fn exact_check_path_prepared(
        &self,
        env: &PreparedEnvironment,
        path: &[Vec<f64>],
        opts: &CheckOptions,
    ) -> Option<(usize, MotionCheck)> {
        self.cm
            .exact_check_path_shift(&env.env, &env.exact, path, opts, self.shift)
    }

    /// [`GripperView::exact_check_motion`] in a prepared environment
    /// (its bounding data computed once for many checks).
    pub fn exact_check_motion_prepared(
        &self,
        env: &PreparedEnvironment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.cm.exact_check_motion_shift(
            &env.env,
            &env.exact,
            q0,
            q1,
            opts,
            self.shift,
            &mut exact_walk::Carry::default(),
        )
    }
}
