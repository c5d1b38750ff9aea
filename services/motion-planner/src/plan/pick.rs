//! Picks: the lift, the descent onto a support, and the pick itself
//! (approach, grasp, attach, lift, transit).

use super::*;

impl<'a> Ctx<'a> {
    /// What blocks the lift (robot, swept held volume, held object against
    /// the arm and against the scene): `None` when it is free, else the
    /// blockers found (see [`movable_blockers`] for which of them count).
    pub(super) fn lift_blockers(
        &mut self,
        obj: &SceneObject,
        held: &HeldSpec,
        lift: &[Vec<f64>],
        height: f64,
    ) -> Option<Vec<Blocker>> {
        let env = self.env;
        let cfg = &self.p.cfg;
        if !is_upright(&obj.pose) {
            let o = CheckOptions {
                held: Some(held.trimmed(cfg.support_clearance)),
                ..Default::default()
            };
            if self.line_free(env, lift, &o) {
                return None;
            }
            return Some(self.path_blockers(env, lift, &o));
        }
        let (shape, pose) = extruded(&obj.shape, &obj.pose, height);
        if let Some((blocker, why)) =
            self.scene
                .lift_blocked(&shape, &pose, cfg.support_clearance, obj.id)
        {
            tracing::trace!("lift of {}: swept volume meets {why}", obj.id);
            return Some(vec![blocker]);
        }
        let robot = self.pick_opts(CheckOptions {
            exemptions: vec![Exemption {
                object: obj.id.0,
                scope: ExemptScope::Gripper,
            }],
            ..Default::default()
        });
        let links = CheckOptions {
            held: Some(held.full()),
            ..Default::default()
        };
        if !self.config_free(&Environment::new(), &lift[0], &links) {
            tracing::trace!("lift of {}: the held object meets the arm", obj.id);
            return Some(vec![Blocker::Static]);
        }
        if !self.path_free_near(env, lift, &robot) {
            if tracing::enabled!(tracing::Level::TRACE) {
                let o = CheckOptions {
                    all_contacts: true,
                    ..robot.clone()
                };
                for q in lift {
                    let r = self.view().exact_check_config(env, q, &o);
                    if !r.is_free() {
                        tracing::trace!(
                            "lift of {}: {}",
                            obj.id,
                            r.describe(self.model()).join("; ")
                        );
                        break;
                    }
                }
            }
            return Some(self.path_blockers(env, lift, &robot));
        }
        // The held object itself (its bottom trimmed, its own shell open),
        // as the final exact check sees it.
        if let Some(p) = self.pick_env {
            let o = CheckOptions {
                held: Some(held.trimmed(cfg.support_clearance)),
                exemptions: vec![
                    Exemption {
                        object: obj.id.0,
                        scope: ExemptScope::All,
                    },
                    Exemption {
                        object: p.shell_id,
                        scope: p.lift_scope(),
                    },
                ],
                ..Default::default()
            };
            if !self.path_free_near(env, lift, &o) {
                tracing::trace!("lift of {}: the held object meets the scene", obj.id);
                return Some(self.path_blockers(env, lift, &o));
            }
        }
        None
    }

    /// What the exact checker finds along the waypoints of `path`, each
    /// contact attributed (duplicates dropped, order of discovery).
    pub(super) fn path_blockers(
        &mut self,
        env: &Environment,
        path: &[Vec<f64>],
        o: &CheckOptions,
    ) -> Vec<Blocker> {
        let o = CheckOptions {
            all_contacts: true,
            one_voxel_per_group: true,
            ..o.clone()
        };
        let mut out = Vec::new();
        for q in path {
            self.stats.exact_checks += 1;
            for c in self.exact_config(env, q, &o).contacts {
                let b = self.scene.attribute(&c);
                if !out.contains(&b) {
                    out.push(b);
                }
            }
        }
        out
    }

    /// The straight lift from the grasp configuration `qg` of `obj` (held
    /// as `held`): the usual height, or higher by the hover height when the
    /// held object's cover does not clear the neighbours there. `Err` holds
    /// what blocks both (see [`Ctx::lift_blockers`]).
    pub(super) fn lift_from(
        &mut self,
        obj: &SceneObject,
        held: &HeldSpec,
        qg: &[f64],
    ) -> Result<Vec<Vec<f64>>, Vec<Blocker>> {
        let t = Instant::now();
        let r = self.lift_from_untimed(obj, held, qg);
        self.stats.lift_s += t.elapsed().as_secs_f64();
        r
    }

    pub(super) fn lift_from_untimed(
        &mut self,
        obj: &SceneObject,
        held: &HeldSpec,
        qg: &[f64],
    ) -> Result<Vec<Vec<f64>>, Vec<Blocker>> {
        let env = self.env;
        let tool = self.model().tool_pose(qg);
        let full = CheckOptions {
            held: Some(held.full()),
            ..Default::default()
        };
        let mut blockers = Vec::new();
        for extra in [0.0, self.p.cfg.hover_height] {
            // High enough that the object leaves its old place (and the
            // unseen space around it in this map) entirely.
            let height = self.p.cfg.lift_height.max(obj.shape.height() + 0.04) + extra;
            let lift_pose = Isometry3::from_parts(
                Translation3::from(tool.translation.vector + Vector3::z() * height),
                tool.rotation,
            );
            let Some(lift) = self.line(qg, &lift_pose) else {
                tracing::trace!("lift of {}: no straight lift line", obj.id);
                continue;
            };
            let top = &lift[lift.len() - 1];
            let found = match self.lift_blockers(obj, held, &lift, height) {
                None if self.config_free_near(env, top, &full) => return Ok(lift),
                None => {
                    tracing::trace!(
                        "lift of {}: lifted configuration: {}",
                        obj.id,
                        self.view()
                            .check_config(env, top, &full)
                            .describe(self.model())
                            .join("; ")
                    );
                    self.path_blockers(env, std::slice::from_ref(top), &full)
                }
                Some(b) => b,
            };
            for b in found {
                if !blockers.contains(&b) {
                    blockers.push(b);
                }
            }
        }
        Err(blockers)
    }

    /// The place descent (robot, swept held volume, held object against the arm).
    pub(super) fn descent_free(
        &mut self,
        h: &HeldSpec,
        obj_pose: &Isometry3<f64>,
        descent: &[Vec<f64>],
        height: f64,
    ) -> bool {
        let env = self.env;
        let cfg = &self.p.cfg;
        if !is_upright(obj_pose) {
            let o = CheckOptions {
                held: Some(h.trimmed(cfg.support_clearance)),
                ..Default::default()
            };
            return self
                .scene
                .volume_blocked(&h.shape, obj_pose, cfg.place_clearance, h.id)
                .is_none()
                && self.line_free(env, descent, &o);
        }
        let (shape, pose) = extruded(&h.shape, obj_pose, height);
        if let Some(why) = self
            .scene
            .volume_blocked(&shape, &pose, cfg.place_clearance, h.id)
        {
            tracing::trace!("descent of {}: swept volume meets {why}", h.id);
            return false;
        }
        // The held object's scene record is stale: ignore it for the arm.
        let robot = CheckOptions {
            exemptions: vec![Exemption {
                object: h.id.0,
                scope: ExemptScope::All,
            }],
            ..Default::default()
        };
        let links = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let last = descent.len() - 1;
        if !self.config_free(&Environment::new(), &descent[last], &links) {
            tracing::trace!("descent of {}: the held object meets the arm", h.id);
            return false;
        }
        if !self.line_free(env, descent, &robot) {
            if tracing::enabled!(tracing::Level::TRACE) {
                let o = CheckOptions {
                    all_contacts: true,
                    ..robot.clone()
                };
                let fine = refined(descent, self.req.resolution.max_joint_step_rad);
                let hit = fine.iter().enumerate().find_map(|(k, q)| {
                    let r = self.view().check_config(env, q, &o);
                    (!r.is_free()).then(|| (k, r.describe(self.model()).join("; ")))
                });
                tracing::trace!(
                    "descent of {} ({} waypoints): the arm meets {hit:?} top {:.2?} bottom {:.2?}",
                    h.id,
                    descent.len(),
                    descent[0],
                    descent[last]
                );
            }
            return false;
        }
        true
    }

    /// A straight tool line backwards along `axis` (the approach
    /// direction) from `from` to the first point, 2 to 10 cm back, whose
    /// configuration the cover finds free, with the line free by the
    /// exact fallback; returned from that entry point to `from`.
    pub(super) fn lead_in(
        &mut self,
        env: &Environment,
        from: &[f64],
        axis: &Vector3<f64>,
        opts: &CheckOptions,
    ) -> Option<Vec<Vec<f64>>> {
        let tool = self.model().tool_pose(from);
        for k in 1..=5 {
            let back = Translation3::from(-axis * (0.02 * k as f64)) * tool;
            let Some(mut line) = self.line(from, &back) else {
                continue;
            };
            let entry = line.last()?.clone();
            if self.config_free(env, &entry, opts) && self.path_free_near(env, &line, opts) {
                line.reverse();
                return Some(line);
            }
        }
        None
    }

    /// Approach, lift and transit of a feasible grasp.
    pub(super) fn complete_pick(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        ev: &GraspEval,
    ) -> Result<(PlannedMotion, Isometry3<f64>), String> {
        let approach = ev.approach.clone().ok_or("no approach")?;
        let qg = ev.q_grasp.clone().ok_or("no grasp configuration")?;
        let free = CheckOptions::default();
        let held = held_at(obj, &self.model().tool_pose(&qg));
        let t2o = held.tool_to_object;
        // Lift straight up (the vertical sweep is checked exactly, the next
        // transit uses the cover).
        let lift = self
            .lift_from(obj, &held, &qg)
            .map_err(|_| format!("grasp {}: no free lift", g.index))?;
        tracing::trace!("grasp {} of {}: lifted", g.index, obj.id);
        let start = self.req.start.clone();
        // The transit ends at the stand-off, normally clear of the shell:
        // plan it in the scene's environment (the shell as voxels, checked
        // through the distance field) unless the stand-off needs the shell.
        let plain = self.scene.environment();
        let (env, opts) = if self.shell.is_some() && !self.config_free(plain, &approach[0], &free) {
            (self.env, self.pick_opts(free))
        } else {
            (plain, free)
        };
        // A stand-off that only the exact check finds free (the sphere
        // cover overshoots next to neighbours) cannot end a transit, which
        // the cover checks: enter through a point farther back on the
        // approach axis instead.
        let lead_in = if self.config_free(env, &approach[0], &opts) {
            Vec::new()
        } else {
            let axis = g.grasp.rotation * Vector3::z();
            self.lead_in(env, &approach[0], &axis, &opts)
                .unwrap_or_default()
        };
        let entry = lead_in.first().unwrap_or(&approach[0]).clone();
        let transit = self
            .transit_in(env, &start, &entry, &opts)
            .map_err(|f| format!("grasp {}: {f:?}", g.index))?;
        let mut m = PlannedMotion::start_at(&start);
        m.extend(&transit, SegmentMode::Transit);
        m.extend(
            &lead_in,
            SegmentMode::Approach {
                object: obj.id,
                to_grasp: false,
            },
        );
        m.extend_with_last(
            &approach,
            SegmentMode::Approach {
                object: obj.id,
                to_grasp: false,
            },
            SegmentMode::Approach {
                object: obj.id,
                to_grasp: true,
            },
        );
        m.events.push(GripperEvent {
            at_point: m.last_index(),
            action: GripperAction::Attach {
                object: obj.id,
                tool_to_object: Pose::from_isometry(&t2o),
            },
        });
        m.extend(&lift, SegmentMode::Support);
        Ok((m, t2o))
    }

    #[allow(clippy::type_complexity)]
    pub(super) fn pick(
        &mut self,
        object: ObjectId,
    ) -> Result<(PlannedMotion, Isometry3<f64>, Option<GraspReport>), PlanFailure> {
        let obj = self.object(object)?;
        let grasps = self.grasps(&obj);
        if grasps.is_empty() {
            return Err(PlanFailure::NoIk {
                detail: format!(
                    "no grasp of {object} fits the gripper width {:.3} m",
                    self.p.cfg.gripper_width
                ),
            });
        }
        let mut evals = Vec::with_capacity(grasps.len());
        let mut last_failure = String::new();
        // Grasps that could not put the object down on the table (the
        // wrist would meet it) come after every other: they can only put
        // it back.
        let mut deferred = Vec::new();
        // Postures whose transit ran out of the quick RRT budget, retried
        // with the full one after every grasp had its quick try (the
        // deferred ones after the others).
        let mut again = Vec::new();
        for (i, g) in grasps.iter().enumerate() {
            let ev = self.eval_grasp(&obj, g);
            if ev.feasible()
                && self.p.cfg.prefer_table_placeable
                && !self.table_placeable(&obj, &ev)
            {
                tracing::trace!(
                    "grasp {} of {}: deferred (not placeable on the table)",
                    g.index,
                    obj.id
                );
                deferred.push(i);
            } else if ev.feasible() {
                if let Some(done) = self.try_postures(&obj, g, &ev, &mut last_failure, &mut again) {
                    evals.push(ev);
                    return Ok(self.picked(done, &obj, &grasps, &mut evals));
                }
            }
            evals.push(ev);
            if Instant::now() >= self.deadline {
                break;
            }
        }
        if let Some(done) = self.retry_full(&obj, &mut again, &mut last_failure) {
            return Ok(self.picked(done, &obj, &grasps, &mut evals));
        }
        for i in deferred {
            if Instant::now() >= self.deadline {
                break;
            }
            let ev = evals[i].clone();
            if let Some(done) =
                self.try_postures(&obj, &grasps[i], &ev, &mut last_failure, &mut again)
            {
                return Ok(self.picked(done, &obj, &grasps, &mut evals));
            }
        }
        if let Some(done) = self.retry_full(&obj, &mut again, &mut last_failure) {
            return Ok(self.picked(done, &obj, &grasps, &mut evals));
        }
        let report = self.report(&obj, &grasps, &mut evals);
        if report.with_ik == 0 {
            Err(PlanFailure::NoIk {
                detail: format!(
                    "none of the {} grasps of {object} has an IK solution",
                    report.total
                ),
            })
        } else if report.feasible == 0 {
            Err(PlanFailure::AllGraspsInCollision { report })
        } else {
            Err(no_path(format!(
                "{} feasible grasps of {object}, none with a free approach, lift and path (last: {last_failure})",
                report.feasible
            )))
        }
    }

    /// Completes the feasible grasp `g` (its evaluation `ev`, then IK
    /// alternatives) with the quick transit budget: the motion and the
    /// object's pose in the tool frame, or `None` (the reason in
    /// `last_failure`). A posture whose transit goal lies in a pocket that
    /// RRT-Connect takes thousands of extensions to enter should not hold
    /// up another grasp that it reaches in a few: postures whose transit
    /// only ran out of the quick budget are pushed to `again` (with `g`'s
    /// index) for [`Ctx::retry_full`]. Without a quick budget every
    /// posture gets the full one here.
    pub(super) fn try_postures(
        &mut self,
        obj: &SceneObject,
        g: &Grasp,
        ev: &GraspEval,
        last_failure: &mut String,
        again: &mut Vec<(Grasp, GraspEval)>,
    ) -> Option<(PlannedMotion, Isometry3<f64>)> {
        self.rrt_quick = self.p.cfg.rrt.quick_iterations > 0;
        let mut tries = 0;
        let mut alt: Option<GraspEval> = None;
        let mut done = None;
        loop {
            let cand = alt.as_ref().unwrap_or(ev);
            self.open = cand.open;
            self.rrt_cut_short = false;
            match self.complete_pick(obj, g, cand) {
                Ok(d) => {
                    done = Some(d);
                    break;
                }
                Err(e) => *last_failure = e,
            }
            if self.rrt_cut_short {
                again.push((g.clone(), cand.clone()));
            }
            alt = self.alternative(obj, g, ev, &mut tries);
            if alt.is_none() {
                break;
            }
        }
        self.rrt_quick = false;
        done
    }

    /// The postures of `again` (grasp, evaluation) with the full transit
    /// budget, in order, until one completes; `again` is emptied.
    pub(super) fn retry_full(
        &mut self,
        obj: &SceneObject,
        again: &mut Vec<(Grasp, GraspEval)>,
        last_failure: &mut String,
    ) -> Option<(PlannedMotion, Isometry3<f64>)> {
        for (g, cand) in std::mem::take(again) {
            if Instant::now() >= self.deadline {
                break;
            }
            self.open = cand.open;
            match self.complete_pick(obj, &g, &cand) {
                Ok(done) => return Some(done),
                Err(e) => *last_failure = e,
            }
        }
        None
    }

    /// A completed pick with its report when configured.
    pub(super) fn picked(
        &mut self,
        (m, t2o): (PlannedMotion, Isometry3<f64>),
        obj: &SceneObject,
        grasps: &[Grasp],
        evals: &mut Vec<GraspEval>,
    ) -> (PlannedMotion, Isometry3<f64>, Option<GraspReport>) {
        let report = if self.p.cfg.report_on_pick {
            Some(self.report(obj, grasps, evals))
        } else {
            None
        };
        (m, t2o, report)
    }

    /// True unless the object stands above a static support box (another
    /// object, say) and, lowered onto it in this grasp, the arm would meet
    /// the box: such a grasp can put the object back but nowhere on the
    /// table. Checked with the boxes raised by the object's height above
    /// them instead (exact shapes, no self-collision).
    pub(super) fn table_placeable(&mut self, obj: &SceneObject, ev: &GraspEval) -> bool {
        let Some(qg) = &ev.q_grasp else {
            return true;
        };
        let bottom = obj.shape.world_aabb(&obj.pose).mins.z;
        let mut raised = Environment::new();
        for b in &self.scene.environment().boxes {
            let top = b.pose.translation.z + b.half_extents.z;
            let dz = bottom - top;
            if dz > 0.01 {
                let mut up = b.clone();
                up.pose = Isometry3::translation(0.0, 0.0, dz) * up.pose;
                raised.boxes.push(up);
            }
        }
        if raised.boxes.is_empty() {
            return true;
        }
        let o = CheckOptions {
            skip_self: true,
            ..Default::default()
        };
        self.open = ev.open;
        self.stats.exact_checks += 1;
        self.view().exact_check_config(&raised, qg, &o).is_free()
    }
}
