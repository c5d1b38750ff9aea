//! Put-downs: the place IK and the place motion of each candidate.

use super::*;

impl<'a> Ctx<'a> {
    /// The arm posture that puts the held object `h` down with the tool
    /// at `tool`: the IK solution nearest `seed` whose arm is free of
    /// itself and of the held object and, the held object's own record
    /// aside, of the scene; when the nearest is not, the closed form's
    /// other solutions (other arm angles and branches, up to
    /// `place_ik_alternatives`), nearest first. Most refused place
    /// postures fold the elbow into the upper arm, and another arm angle
    /// reaches the same tool pose without doing so.
    pub(super) fn place_ik(
        &mut self,
        h: &HeldSpec,
        tool: &Isometry3<f64>,
        seed: &[f64],
    ) -> Option<Vec<f64>> {
        let t = Instant::now();
        self.stats.ik_calls += 1;
        let view = self.view();
        let env = self.env;
        let empty = Environment::new();
        let links = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let robot = CheckOptions {
            exemptions: vec![Exemption {
                object: h.id.0,
                scope: ExemptScope::All,
            }],
            ..Default::default()
        };
        let mut checks = 0;
        let mut accept = |q: &[f64]| {
            checks += 2;
            view.check_config(&empty, q, &links).is_free()
                && view.check_config(env, q, &robot).is_free()
        };
        let r = self
            .model()
            .solve_ik_accepting(
                &IkTarget::pose(*tool),
                seed,
                &self.ik,
                &mut self.warm,
                self.p.cfg.place_ik_alternatives as usize,
                &mut accept,
            )
            .ok();
        self.stats.config_checks += checks;
        self.stats.ik_s += t.elapsed().as_secs_f64();
        r.map(|s| s.q)
    }

    pub(super) fn place(
        &mut self,
        h: &HeldSpec,
        candidates: &[Pose],
        keep_reachable: &[ObjectId],
    ) -> Result<(PlannedMotion, u32), PlanFailure> {
        let start = self.req.start.clone();
        let held_full = CheckOptions {
            held: Some(h.full()),
            ..Default::default()
        };
        let order = if keep_reachable.is_empty() {
            (0..candidates.len()).collect()
        } else {
            let t = Instant::now();
            let postures = self.reach_postures(keep_reachable, h.id);
            let (order, blocking) = self.reach_ordered(candidates, &h.shape, &postures);
            tracing::debug!(
                keep = ?keep_reachable,
                grasps = postures.grasps(),
                blocking,
                ms = t.elapsed().as_secs_f64() * 1e3,
                "place: candidates in the arm's way to kept grasps tried later"
            );
            self.stats.reach_s += t.elapsed().as_secs_f64();
            order
        };
        let mut tried = 0;
        for i in order {
            let c = &candidates[i];
            if Instant::now() >= self.deadline {
                break;
            }
            tried += 1;
            if !c.is_valid() {
                continue;
            }
            for (turn, obj_pose) in same_volume_poses(&h.shape, &c.to_isometry())
                .into_iter()
                .enumerate()
            {
                if turn > 0 && Instant::now() >= self.deadline {
                    break;
                }
                if let Some(m) = self.place_at(h, &obj_pose, &start, &held_full, i, turn) {
                    return Ok((m, i as u32));
                }
            }
        }
        Err(PlanFailure::PlacementInfeasible { tried })
    }

    /// The motion that puts the held object `h` down at `obj_pose` from
    /// `start` (transit, descent, release, retreat, and home when
    /// configured), or `None` when some part of it is blocked; `i` and
    /// `turn` name the candidate in the log.
    pub(super) fn place_at(
        &mut self,
        h: &HeldSpec,
        obj_pose: &Isometry3<f64>,
        start: &[f64],
        held_full: &CheckOptions,
        i: usize,
        turn: usize,
    ) -> Option<PlannedMotion> {
        let (pre_place, hover) = (self.p.cfg.pre_place_offset, self.p.cfg.hover_height);
        // Released a little above the spot: what the gripper holds may sit
        // a millimetre lower than perception measured.
        let obj_pose = Isometry3::translation(0.0, 0.0, self.p.cfg.release_height) * obj_pose;
        let tool = obj_pose * h.tool_to_object.inverse();
        let Some(qp) = self.place_ik(h, &tool, start) else {
            if tracing::enabled!(tracing::Level::TRACE) {
                self.trace_place_ik(h, &tool, start);
            }
            tracing::debug!(candidate = i, turn, "place: no IK");
            return None;
        };
        // Descent from the pre-place (or from higher up, through the
        // pre-place, when the held cover does not clear the neighbours).
        let mut found = None;
        for extra in [0.0, hover] {
            let height = pre_place + extra;
            let pre = Isometry3::translation(0.0, 0.0, height) * tool;
            let Some(mut d) = self.line(&qp, &pre) else {
                continue;
            };
            d.reverse();
            if self.descent_free(h, &obj_pose, &d, height)
                && self.config_free(self.env, &d[0], held_full)
            {
                found = Some(d);
                break;
            }
        }
        let Some(descent) = found else {
            tracing::debug!(candidate = i, turn, "place: descent blocked");
            return None;
        };
        // Retreat: the descent reversed, against the released object.
        let placed = EnvObject {
            id: h.id.0,
            shape: h.shape,
            pose: self.model().tool_pose(&qp) * h.tool_to_object,
        };
        let mut local = Environment::new();
        local.add_object(placed);
        let retreat_opts = CheckOptions {
            exemptions: Self::fingers(h.id),
            skip_self: true,
            ..Default::default()
        };
        let retreat: Vec<Vec<f64>> = descent.iter().rev().cloned().collect();
        if !self.line_free(&local, &retreat, &retreat_opts) {
            tracing::debug!(candidate = i, turn, "place: retreat blocked");
            return None;
        }
        let transit = match self.transit(start, &descent[0], held_full) {
            Ok(t) => t,
            Err(e) => {
                tracing::debug!(candidate = i, turn, "place: no transit: {e:?}");
                return None;
            }
        };
        let mut m = PlannedMotion::start_at(start);
        m.extend(&transit, SegmentMode::Transit);
        m.extend(&descent, SegmentMode::Support);
        m.events.push(GripperEvent {
            at_point: m.last_index(),
            action: GripperAction::Detach { object: h.id },
        });
        m.extend(&retreat, SegmentMode::Retreat { object: h.id });
        if self.p.cfg.home_after_place {
            // Out of the camera's way before the next frame, around the
            // object just released.
            let mut after = self.env.clone();
            after.add_object(EnvObject {
                id: h.id.0,
                shape: h.shape,
                pose: self.model().tool_pose(&qp) * h.tool_to_object,
            });
            let home = self.model().home().to_vec();
            let from = descent[0].clone();
            match self.transit_in(&after, &from, &home, &CheckOptions::default()) {
                Ok(back) => m.extend(&back, SegmentMode::Transit),
                Err(e) => tracing::debug!(candidate = i, turn, "place: no way home: {e:?}"),
            }
        }
        Some(m)
    }
}
