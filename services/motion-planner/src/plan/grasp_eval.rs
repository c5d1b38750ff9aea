//! Grasp evaluation (IK, stand-off, approach) and the grasp reports of
//! `GraspCheck` (which objects block which grasps).

use super::*;

impl<'a> Ctx<'a> {
    /// IK and quick checks of one grasp.
    pub(super) fn eval_grasp(&mut self, obj: &SceneObject, g: &Grasp) -> GraspEval {
        let start = self.req.start.clone();
        let first = self.eval_grasp_from(obj, g, &start);
        if first.feasible() || !first.with_ik() {
            return first;
        }
        // Another arm posture cannot free a blocked gripper: its retries
        // would all fail. Their seeds are still drawn, so that the rest of
        // the request (RRT-Connect) sees the random stream it would have.
        let futile = self.gripper_blocked(obj, &first);
        // The first posture collides (an elbow in the table or the
        // torso): other IK branches, from seeds of the request's stream.
        for _ in 0..self.p.cfg.ik_retries {
            if Instant::now() >= self.deadline {
                break;
            }
            let seed = self.random_config();
            if futile {
                continue;
            }
            let alt = self.eval_grasp_from(obj, g, &seed);
            if alt.feasible() {
                return alt;
            }
        }
        first
    }

    /// True when the grasp evaluated as `ev` failed at its grasp or
    /// stand-off configuration because the gripper itself meets the scene
    /// there: another arm posture puts the gripper at the same pose, so it
    /// cannot help.
    pub(super) fn gripper_blocked(&mut self, obj: &SceneObject, ev: &GraspEval) -> bool {
        let (at, opts) = match (&ev.q_grasp, &ev.approach) {
            (Some(qg), _) if !ev.grasp_free => (
                qg,
                self.pick_opts(CheckOptions {
                    exemptions: Self::fingers(obj.id),
                    ..Default::default()
                }),
            ),
            (_, Some(app)) if !ev.pre_free => (&app[0], self.pick_opts(CheckOptions::default())),
            _ => return false,
        };
        self.stats.exact_checks += 1;
        self.view()
            .exact_gripper_meets_prepared(self.prepared, at, &opts)
    }

    /// A configuration drawn uniformly within the joint limits.
    pub(super) fn random_config(&mut self) -> Vec<f64> {
        let m = self.model();
        (0..m.dof())
            .map(|i| {
                let (lo, hi) = (m.lower_limits()[i], m.upper_limits()[i]);
                lo + (hi - lo) * self.rng.random::<f64>()
            })
            .collect()
    }

    /// The IK seed of the `k`-th alternative posture of grasp `grasp`: a
    /// configuration drawn uniformly within the joint limits from a
    /// stream of its own (the request's seed, the grasp, `k`), so that a
    /// grasp check and a pick of the same request try the same postures
    /// whatever else each has drawn before (the task planner's "grasp
    /// blocked by" edges come from the check).
    pub(super) fn alternative_seed(&self, grasp: u32, k: u32) -> Vec<f64> {
        let key = ((grasp as u64) << 32 | k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut rng = ChaCha8Rng::seed_from_u64(self.req.seed ^ key ^ 0x616C_7473);
        let m = self.model();
        (0..m.dof())
            .map(|i| {
                let (lo, hi) = (m.lower_limits()[i], m.upper_limits()[i]);
                lo + (hi - lo) * rng.random::<f64>()
            })
            .collect()
    }

    /// Another arm posture for the feasible grasp `g` (first evaluated as
    /// `first`): IK from random seeds, up to `ik_alternatives` tries counted
    /// in `tries`, kept when feasible and different from the first solution.
    pub(super) fn alternative(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        first: &GraspEval,
        tries: &mut u32,
    ) -> Option<GraspEval> {
        while *tries < self.p.cfg.ik_alternatives && Instant::now() < self.deadline {
            *tries += 1;
            let seed = self.alternative_seed(g.index, *tries);
            let alt = self.eval_grasp_from(obj, g, &seed);
            let differs = match (&alt.q_grasp, &first.q_grasp) {
                (Some(a), Some(b)) => a.iter().zip(b).any(|(x, y)| (x - y).abs() > 0.3),
                _ => false,
            };
            if alt.feasible() && differs {
                return Some(alt);
            }
        }
        None
    }

    /// [`Ctx::eval_grasp`] with the grasp's IK seeded from `seed`.
    pub(super) fn eval_grasp_from(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        seed: &[f64],
    ) -> GraspEval {
        let t = Instant::now();
        let ev = self.eval_grasp_from_untimed(obj, g, seed);
        self.stats.grasps_s += t.elapsed().as_secs_f64();
        ev
    }

    pub(super) fn eval_grasp_from_untimed(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        seed: &[f64],
    ) -> GraspEval {
        self.stats.grasps_evaluated += 1;
        self.open = Some(finger_opening_for_width(g.width));
        let mut ev = GraspEval {
            open: self.open,
            ..Default::default()
        };
        let a = g.grasp.rotation * Vector3::z();
        let Some(qg) = self.solve(IkTarget::pose(g.grasp), seed) else {
            tracing::trace!(
                "grasp {} of {} ({:?}, approach {:.2?}, at {:.3?}): no IK",
                g.index,
                obj.id,
                g.kind,
                a.as_slice(),
                g.grasp.translation.vector.as_slice()
            );
            return ev;
        };
        let standoff = Isometry3::from_parts(
            Translation3::from(
                g.pre_grasp.translation.vector - a * self.p.cfg.approach_standoff.max(0.0),
            ),
            g.grasp.rotation,
        );
        let env = self.env;
        let grasp_opts = self.pick_opts(CheckOptions {
            exemptions: Self::fingers(obj.id),
            ..Default::default()
        });
        ev.grasp_free = self.config_free_near(env, &qg, &grasp_opts);
        if !ev.grasp_free {
            // Blocked at the grasp itself: no approach can make it
            // feasible, and what blocks it is read at the grasp and at the
            // stand-off (see `report_inner`), so the stand-off posture of
            // one solve seeded at the grasp stands in for the end of the
            // straight line (one IK solve instead of one per centimetre).
            // The line's own end when that solve fails or jumps further
            // than the line could.
            if let Some(q) = self.standoff_posture(&qg, &standoff) {
                ev.approach = Some(vec![q, qg.clone()]);
                ev.q_grasp = Some(qg);
                return ev;
            }
        }
        let Some(mut back) = self.line(&qg, &standoff) else {
            ev.q_grasp = Some(qg);
            return ev;
        };
        back.reverse();
        let free = self.pick_opts(CheckOptions::default());
        ev.pre_free = ev.grasp_free && self.config_free_near(env, &back[0], &free);
        if ev.pre_free {
            let n = back.len();
            // The last motion (into the grasp) with the fingers let in.
            ev.approach_free = n < 2
                || (self.path_free_near(env, &back[..n - 1], &free)
                    && self.motion_free_near(env, &back[n - 2], &back[n - 1], &grasp_opts));
        }
        ev.q_grasp = Some(qg);
        ev.approach = Some(back);
        ev
    }

    /// The grasp report (evaluates the grasps `evals` lacks).
    pub(super) fn report(
        &mut self,
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &mut Vec<GraspEval>,
    ) -> GraspReport {
        let open = self.open;
        let t = Instant::now();
        let rep = self.report_inner(obj, grasps, evals);
        self.stats.report_s += t.elapsed().as_secs_f64();
        self.open = open;
        rep
    }

    pub(super) fn report_inner(
        &mut self,
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &mut Vec<GraspEval>,
    ) -> GraspReport {
        while evals.len() < grasps.len() {
            let g = grasps[evals.len()].clone();
            let ev = self.eval_grasp(obj, &g);
            evals.push(ev);
        }
        let env = self.env;
        let mut rep = GraspReport {
            object: obj.id,
            total: grasps.len() as u32,
            with_ik: 0,
            feasible: 0,
            blocked_by: Vec::new(),
            blocked_by_environment: 0,
        };
        let mut counts: BTreeMap<ObjectId, u32> = BTreeMap::new();
        for ev in evals.iter() {
            let (Some(qg), Some(app)) = (&ev.q_grasp, &ev.approach) else {
                continue;
            };
            rep.with_ik += 1;
            if ev.feasible() {
                rep.feasible += 1;
                continue;
            }
            // Only which objects block counts: one voxel per group.
            let all = self.pick_opts(CheckOptions {
                all_contacts: true,
                one_voxel_per_group: true,
                ..Default::default()
            });
            let grasp_all = self.pick_opts(CheckOptions {
                exemptions: Self::fingers(obj.id),
                all_contacts: true,
                one_voxel_per_group: true,
                ..Default::default()
            });
            self.stats.exact_checks += 2;
            self.open = ev.open;
            // Exact contacts: the sphere cover overshoots by up to a
            // centimetre and would name neighbours the arm does not touch.
            let r1 = self.exact_config(env, qg, &grasp_all);
            let r2 = self.exact_config(env, &app[0], &all);
            let mut rest = Vec::new();
            if r1.is_free() && r2.is_free() {
                // Blocked along the approach only.
                for (k, q) in app.iter().enumerate().skip(1) {
                    let o = if k + 1 == app.len() { &grasp_all } else { &all };
                    self.stats.exact_checks += 1;
                    rest.extend(self.exact_config(env, q, o).contacts);
                }
            }
            let found: Vec<Blocker> = r1
                .contacts
                .iter()
                .chain(&r2.contacts)
                .chain(&rest)
                .map(|c| self.scene.attribute(c))
                .collect();
            let blockers = movable_blockers(&found, obj.id);
            if blockers.is_empty() {
                rep.blocked_by_environment += 1;
            }
            if tracing::enabled!(tracing::Level::TRACE) {
                let e1 = self.exact_config(env, qg, &grasp_all);
                let e2 = self.exact_config(env, &app[0], &all);
                tracing::trace!(
                    "grasp of {} infeasible (free: grasp {}, pre {}, approach {}); exact contacts at grasp: {}; at the stand-off: {}",
                    obj.id,
                    ev.grasp_free,
                    ev.pre_free,
                    ev.approach_free,
                    e1.describe(self.model()).join("; "),
                    e2.describe(self.model()).join("; ")
                );
            }
            for b in blockers {
                *counts.entry(b).or_default() += 1;
            }
        }
        if rep.feasible > 0 && self.p.cfg.lift_in_grasp_check {
            self.check_lifts(obj, grasps, evals, &mut rep, &mut counts);
        }
        rep.blocked_by = counts
            .into_iter()
            .map(|(object, grasps)| BlockCount { object, grasps })
            .collect();
        rep
    }

    /// The lifts of the grasps with a free approach, in order, until one is
    /// free; a grasp whose first arm posture cannot lift tries the
    /// `ik_alternatives` postures a pick would. When none is free, no grasp
    /// is feasible after all: each one counts as blocked by what blocks its
    /// first posture's lift (the environment when that is only the object
    /// itself, unseen space or the workspace).
    pub(super) fn check_lifts(
        &mut self,
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &[GraspEval],
        rep: &mut GraspReport,
        counts: &mut BTreeMap<ObjectId, u32>,
    ) {
        let mut blocked = Vec::new();
        for (g, ev) in grasps.iter().zip(evals).filter(|(_, e)| e.feasible()) {
            let mut tries = 0;
            let mut cand: Option<GraspEval> = None;
            loop {
                let c = cand.as_ref().unwrap_or(ev);
                let Some(qg) = c.q_grasp.clone() else { break };
                self.open = c.open;
                let held = held_at(obj, &self.model().tool_pose(&qg));
                match self.lift_from(obj, &held, &qg) {
                    Ok(_) => return,
                    Err(b) if cand.is_none() => blocked.push(b),
                    Err(_) => {}
                }
                cand = self.alternative(obj, g, ev, &mut tries);
                if cand.is_none() {
                    break;
                }
            }
        }
        rep.feasible = 0;
        for found in blocked {
            let ids = movable_blockers(&found, obj.id);
            if ids.is_empty() {
                rep.blocked_by_environment += 1;
            }
            for id in ids {
                *counts.entry(id).or_default() += 1;
            }
        }
    }
}
