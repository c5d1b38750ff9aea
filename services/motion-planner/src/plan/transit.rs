//! Transits (direct tries, hover tries, RRT-Connect, shortcutting) and
//! carrying the held object to a position.

use super::*;

impl<'a> Ctx<'a> {
    /// Transit path (RRT-Connect + shortcutting), start and goal included.
    pub(super) fn transit(
        &mut self,
        start: &[f64],
        goal: &[f64],
        opts: &CheckOptions,
    ) -> Result<Vec<Vec<f64>>, PlanFailure> {
        let env = self.env;
        self.transit_in(env, start, goal, opts)
    }

    /// [`Ctx::transit`] in `env`.
    pub(super) fn transit_in(
        &mut self,
        env: &Environment,
        start: &[f64],
        goal: &[f64],
        opts: &CheckOptions,
    ) -> Result<Vec<Vec<f64>>, PlanFailure> {
        let t = Instant::now();
        let r = self.transit_in_untimed(env, start, goal, opts);
        self.stats.transit_s += t.elapsed().as_secs_f64();
        r
    }

    pub(super) fn transit_in_untimed(
        &mut self,
        env: &Environment,
        start: &[f64],
        goal: &[f64],
        opts: &CheckOptions,
    ) -> Result<Vec<Vec<f64>>, PlanFailure> {
        if !self.config_free(env, start, opts) {
            let r = self.view().check_config(env, start, opts);
            return Err(no_path(format!(
                "start configuration in collision: {}",
                r.describe(self.model()).join("; ")
            )));
        }
        if !self.config_free(env, goal, opts) {
            return Err(no_path("goal configuration in collision"));
        }
        if self.motion_free(env, start, goal, opts) {
            return Ok(vec![start.to_vec(), goal.to_vec()]);
        }
        if tracing::enabled!(tracing::Level::TRACE) {
            let o = CheckOptions {
                all_contacts: false,
                ..opts.clone()
            };
            let r = self.view().exact_check_motion(env, start, goal, &o);
            let f = self.view().check_motion(env, start, goal, &o);
            tracing::trace!("transit: direct motion blocked: exact {r:?}; fast {f:?}");
            if let rummage_robot::collision::MotionCheck::Collision { q, .. } = &f {
                let all = CheckOptions {
                    all_contacts: true,
                    ..opts.clone()
                };
                let fa = self.view().check_config(env, q, &all);
                let ea = self.view().exact_check_config(env, q, &all);
                tracing::trace!("transit: at the fast contact: fast {fa:?}; exact {ea:?}");
            }
        }
        // Straight vertical tool lines up from the goal and the start (free
        // space above the clutter), joined by a joint motion.
        let lines: Vec<Option<Vec<Vec<f64>>>> = [goal, start]
            .iter()
            .map(|q| {
                let t = self.model().tool_pose(q);
                let up = Isometry3::translation(0.0, 0.0, self.p.cfg.hover_height) * t;
                self.line(q, &up)
            })
            .collect();
        tracing::trace!(
            "transit: vertical lines from goal {} and start {}",
            lines[0].is_some(),
            lines[1].is_some()
        );
        if let Some(g) = &lines[0] {
            let mut down = g.clone();
            down.reverse();
            let mut c = vec![start.to_vec()];
            c.extend(down.iter().cloned());
            if self.path_free(env, &c, opts) {
                return Ok(c);
            }
            if let Some(up) = &lines[1] {
                let mut c = up.clone();
                c.extend(down.iter().cloned());
                if self.path_free(env, &c, opts) {
                    return Ok(c);
                }
            }
        }
        tracing::trace!("transit: RRT-Connect");
        let cm = self.view();
        let model = self.model();
        let step = self.req.resolution.max_joint_step_rad;
        let mut rrt = self.p.cfg.rrt.clone();
        if self.rrt_quick {
            rrt.attempts = 1;
            rrt.max_iterations = rrt.quick_iterations.min(rrt.max_iterations);
        }
        for _ in 0..rrt.attempts.max(1) {
            let mut st = RrtStats::default();
            let stats = &mut self.stats;
            let found = rrt_connect(
                start,
                goal,
                model.lower_limits(),
                model.upper_limits(),
                &rrt,
                &mut self.rng,
                Some(self.deadline),
                &mut st,
                |a, b| motion_free(cm, env, a, b, opts, step, stats),
            );
            self.stats.rrt_iterations += st.iterations;
            if let Some(path) = found {
                let stats = &mut self.stats;
                let path = shortcut(path, rrt.shortcut_iterations, &mut self.rng, |a, b| {
                    motion_free(cm, env, a, b, opts, step, stats)
                });
                return Ok(path);
            }
            if Instant::now() >= self.deadline {
                return Err(no_path("planning budget exhausted"));
            }
        }
        self.rrt_cut_short = self.rrt_quick;
        Err(no_path(format!(
            "RRT-Connect found no path in {} attempts of {} iterations",
            rrt.attempts, rrt.max_iterations
        )))
    }

    /// IK for a goal tool position keeping the start's tool rotation (the
    /// held object keeps its orientation), else any top-down rotation.
    pub(super) fn goal_config(
        &mut self,
        from: &[f64],
        pos: [f64; 3],
        opts: &CheckOptions,
    ) -> Result<Vec<f64>, PlanFailure> {
        let rot = self.model().tool_pose(from).rotation;
        let t = Translation3::new(pos[0], pos[1], pos[2]);
        let env = self.env;
        let targets = [
            IkTarget::pose(Isometry3::from_parts(t, rot)),
            IkTarget::free_z(Isometry3::from_parts(
                t,
                tool_frame(-Vector3::z(), Vector3::y()),
            )),
        ];
        let mut any_ik = false;
        for target in targets {
            if let Some(q) = self.solve(target, from) {
                any_ik = true;
                if self.config_free(env, &q, opts) {
                    return Ok(q);
                }
            }
        }
        if any_ik {
            Err(no_path(format!(
                "goal tool position {pos:?} is in collision"
            )))
        } else {
            Err(PlanFailure::NoIk {
                detail: format!("no IK solution for the tool at {pos:?}"),
            })
        }
    }

    /// Carry the held object from `from` to a tool position.
    pub(super) fn carry(
        &mut self,
        from: &[f64],
        h: &HeldSpec,
        pos: [f64; 3],
    ) -> Result<PlannedMotion, PlanFailure> {
        let opts = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let goal = self.goal_config(from, pos, &opts)?;
        let path = self.transit(from, &goal, &opts)?;
        let mut m = PlannedMotion::start_at(from);
        m.extend(&path, SegmentMode::Transit);
        Ok(m)
    }
}
