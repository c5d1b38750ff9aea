//! The exact checks: dense walks, motion rates and bounds, and the
//! exact distance queries against a prepared environment.

use super::*;

impl CollisionModel {
    /// The exact check of each motion of `path` in turn, each starting
    /// from the certificates the previous one left: the first motion with a
    /// contact and its check, or `None`.
    pub(super) fn exact_check_path_shift(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        path: &[Vec<f64>],
        opts: &CheckOptions,
        shift: f64,
    ) -> Option<(usize, MotionCheck)> {
        let mut carry = exact_walk::Carry::default();
        for (i, w) in path.windows(2).enumerate() {
            let r = self.exact_check_motion_shift(env, prep, &w[0], &w[1], opts, shift, &mut carry);
            if !r.is_free() {
                return Some((i, r));
            }
        }
        None
    }

    /// Checks the samples `k / n` of the motion `q0 → q1` with `check`,
    /// which reports the contacts at a sample and returns how many of the
    /// following samples are certified free (skipped; 0 to check every
    /// one). Stops at the first contact unless all are asked for.
    pub(super) fn walk(
        &self,
        q0: &[f64],
        q1: &[f64],
        n: usize,
        opts: &CheckOptions,
        mut check: impl FnMut(&[f64], &mut CollisionReport) -> usize,
    ) -> MotionCheck {
        let mut q = q0.to_vec();
        let mut first: Option<(f64, Vec<f64>)> = None;
        let mut all = CollisionReport::default();
        let mut rep = CollisionReport::default();
        let mut k = 0usize;
        loop {
            let t = k as f64 / n as f64;
            for i in 0..q.len() {
                q[i] = q0[i] + (q1[i] - q0[i]) * t;
            }
            rep.clear();
            let skip = check(&q, &mut rep);
            if !rep.is_free() {
                if first.is_none() {
                    first = Some((t, q.clone()));
                }
                for c in std::mem::take(&mut rep).contacts {
                    all.push(c);
                }
                if !opts.all_contacts {
                    break;
                }
            }
            if k >= n {
                break;
            }
            k = (k + 1 + skip).min(n);
        }
        match first {
            None => MotionCheck::Free,
            Some((t, q)) => MotionCheck::Collision { t, q, report: all },
        }
    }

    /// Exact check of configuration `q` with the links' real shapes (parry).
    pub fn exact_check_config(
        &self,
        env: &Environment,
        q: &[f64],
        opts: &CheckOptions,
    ) -> CollisionReport {
        self.exact_check_config_shift(env, &Self::exact_prepare(env), q, opts, 0.0)
    }

    pub(super) fn exact_check_config_shift(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        q: &[f64],
        opts: &CheckOptions,
        shift: f64,
    ) -> CollisionReport {
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        self.poses_into(q, shift, &mut poses);
        let mut aabbs = Vec::new();
        let mut rep = CollisionReport::default();
        self.exact_at(env, prep, &poses, opts, &mut aabbs, &mut rep);
        rep
    }

    /// Exact dense check of the straight joint-space motion `q0 → q1` at
    /// the exact-motion resolution (discrete: configurations between samples
    /// are not checked). Each body (link, pair of links, held object)
    /// skips the samples where its distances certify it free (bounding
    /// spheres of the exact shapes against the obstacles it may touch,
    /// exact distances between close links, per-link and per-pair
    /// displacement bounds; see the `exact_walk` module), so the answer is
    /// the one of checking every sample.
    pub fn exact_check_motion(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        self.exact_check_motion_shift(
            env,
            &Self::exact_prepare(env),
            q0,
            q1,
            opts,
            0.0,
            &mut exact_walk::Carry::default(),
        )
    }

    /// Per link: a bound on the displacement of its points over the motion
    /// `q0 → q1` (per unit motion parameter), from the reach bounds alone
    /// (the tests' reference for [`CollisionModel::motion_rates`]).
    #[cfg(test)]
    pub(crate) fn link_rates(&self, q0: &[f64], q1: &[f64]) -> Vec<f64> {
        self.link_reach
            .iter()
            .map(|r| {
                r.iter()
                    .zip(q0.iter().zip(q1))
                    .map(|(k, (a, b))| k * (b - a).abs())
                    .sum()
            })
            .collect()
    }

    /// Displacement bounds (per unit motion parameter) over the motion
    /// `q0 → q1` of every link, every checked pair of links relative to
    /// each other, and, with `held_extra`, of points up to that far from
    /// the tool frame's origin (a held object); `poses0` are the link poses
    /// at `q0`. Each is the sum over joints of the joint's motion times its
    /// reach (the model's bound for any configuration), the reach replaced,
    /// where smaller, by the distance of
    /// the link's bounding sphere (or the tool's) from the joint's axis at
    /// `q0` plus how far the joints after it can carry the link over the
    /// motion (the distance to an axis changes only through them).
    pub(crate) fn motion_rates(
        &self,
        q0: &[f64],
        q1: &[f64],
        poses0: &[Isometry3<f64>],
        held_extra: Option<f64>,
    ) -> MotionRates {
        let dof = q0.len();
        let dq: Vec<f64> = q0.iter().zip(q1).map(|(a, b)| (b - a).abs()).collect();
        let axes: Vec<Option<(Point3<f64>, Vector3<f64>)>> = self
            .joint_axes
            .iter()
            .map(|ja| {
                ja.map(|(step, a)| {
                    let p = &poses0[self.model.steps[step].link];
                    (Point3::from(p.translation.vector), p.rotation * a)
                })
            })
            .collect();
        let off_axis = |x: &Point3<f64>, (p, w): &(Point3<f64>, Vector3<f64>)| {
            let v = x - p;
            (v - w * w.dot(&v)).norm()
        };
        // Per link and joint: the tightened reach.
        let n_links = self.link_reach.len();
        let mut eff = vec![0.0; n_links * dof];
        for (l, k) in self.link_reach.iter().enumerate() {
            let (c, r) = self.spheres.link_bound(l);
            let has = !self.spheres.link_spheres(l).is_empty();
            let c = poses0[l] * c;
            let mut growth = 0.0;
            for j in (0..dof).rev() {
                eff[l * dof + j] = match &axes[j] {
                    Some(ax) if has && k[j] > 0.0 => k[j].min(off_axis(&c, ax) + r + growth),
                    _ => k[j],
                };
                growth += k[j] * dq[j];
            }
        }
        let links = (0..n_links)
            .map(|l| (0..dof).map(|j| eff[l * dof + j] * dq[j]).sum())
            .collect();
        let pairs = self
            .pairs
            .iter()
            .map(|&(a, b)| {
                let (ra, rb) = (&self.link_reach[a], &self.link_reach[b]);
                (0..dof)
                    .filter(|&j| (ra[j] > 0.0) != (rb[j] > 0.0))
                    .map(|j| (eff[a * dof + j] + eff[b * dof + j]) * dq[j])
                    .sum()
            })
            .collect();
        let held = held_extra.map_or(0.0, |extra| {
            let tool = poses0[self.model.tip_link] * self.model.tool_offset;
            let t = Point3::from(tool.translation.vector);
            let mut growth = 0.0;
            let mut rate = 0.0;
            for j in (0..dof).rev() {
                let k = self.tool_reach[j] + extra;
                let e = match &axes[j] {
                    Some(ax) if self.tool_reach[j] > 0.0 => {
                        k.min(off_axis(&t, ax) + extra + growth)
                    }
                    _ => k,
                };
                rate += e * dq[j];
                growth += k * dq[j];
            }
            rate
        });
        MotionRates { links, pairs, held }
    }

    /// A bound on the displacement over the motion `q0 → q1` of points up
    /// to `extra` from the tool frame's origin (a held object), from the
    /// reach bounds alone.
    #[cfg(test)]
    pub(crate) fn tool_rate(&self, q0: &[f64], q1: &[f64], extra: f64) -> f64 {
        q0.iter()
            .zip(q1)
            .enumerate()
            .map(|(i, (a, b))| (b - a).abs() * (self.tool_reach[i] + extra))
            .sum()
    }

    /// Per checked pair of links: a bound on how fast their points move
    /// relative to each other over the motion `q0 → q1` (per unit motion
    /// parameter). They move relative to each other only through the
    /// joints that move one of them and not the other. From the reach
    /// bounds alone.
    #[cfg(test)]
    pub(crate) fn pair_rates(&self, q0: &[f64], q1: &[f64]) -> Vec<f64> {
        self.pairs
            .iter()
            .map(|&(a, b)| {
                let (ra, rb) = (&self.link_reach[a], &self.link_reach[b]);
                (0..q0.len())
                    .filter(|&j| (ra[j] > 0.0) != (rb[j] > 0.0))
                    .map(|j| (ra[j] + rb[j]) * (q1[j] - q0[j]).abs())
                    .sum()
            })
            .collect()
    }

    /// The dense walk at every sample `k / n` (what
    /// [`CollisionModel::exact_check_motion`] answers, checked sample by
    /// sample).
    #[cfg(test)]
    pub(crate) fn exact_check_motion_every_sample(
        &self,
        env: &Environment,
        q0: &[f64],
        q1: &[f64],
        opts: &CheckOptions,
    ) -> MotionCheck {
        let (n, _) = self.steps(q0, q1, &self.cfg.exact_motion, opts.held.as_ref());
        let prep = Self::exact_prepare(env);
        let mut poses = vec![Isometry3::identity(); self.model.link_count()];
        let mut aabbs = Vec::new();
        self.walk(q0, q1, n, opts, |q, rep| {
            self.poses_into(q, 0.0, &mut poses);
            self.exact_at(env, &prep, &poses, opts, &mut aabbs, rep);
            0
        })
    }

    pub(super) fn exact_prepare(env: &Environment) -> ExactPrepared {
        let mut p = ExactPrepared {
            groups: Vec::new(),
            boxes: env
                .boxes
                .iter()
                .map(|b| {
                    let c = Cuboid::new(b.half_extents);
                    let a = c.compute_aabb(&b.pose);
                    (b.pose, c, a)
                })
                .collect(),
            objects: env
                .objects
                .iter()
                .map(|o| {
                    o.shape.with_parry(|s, l| {
                        let p = o.pose * l;
                        (o.id, o.shape, p, s.compute_aabb(&p))
                    })
                })
                .collect(),
        };
        p.groups = same_id_runs(&env.objects)
            .into_iter()
            .map(|r| {
                let mut a = p.objects[r.start].3;
                for o in &p.objects[r.clone()] {
                    a.merge(&o.3);
                }
                (r, a)
            })
            .collect();
        p
    }

    pub(super) fn exact_at(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        poses: &[Isometry3<f64>],
        opts: &CheckOptions,
        aabbs: &mut Vec<(Isometry3<f64>, Aabb)>,
        rep: &mut CollisionReport,
    ) {
        let stop = |rep: &CollisionReport| !opts.all_contacts && !rep.is_free();
        // World pose and AABB of every link shape, flat in link order.
        aabbs.clear();
        for l in 0..self.model.link_count() {
            for (s, local) in &self.exact[l] {
                let p = poses[l] * local;
                aabbs.push((p, s.compute_aabb(&p)));
            }
        }
        let mut k = 0;
        for l in 0..self.model.link_count() {
            for (s, _) in &self.exact[l] {
                let (p, a) = aabbs[k];
                k += 1;
                self.exact_env(env, prep, opts, Body::Link(l), s.as_ref(), &p, &a, rep);
                if stop(rep) {
                    return;
                }
            }
        }
        let offset = |l: usize| -> usize { (0..l).map(|i| self.exact[i].len()).sum() };
        if !opts.skip_self {
            for &(a, b) in &self.pairs {
                let (oa, ob) = (offset(a), offset(b));
                let hit = placed_shapes_meet(
                    &self.exact[a],
                    &aabbs[oa..oa + self.exact[a].len()],
                    &self.exact[b],
                    &aabbs[ob..ob + self.exact[b].len()],
                );
                if hit {
                    rep.push(Contact {
                        body: Body::Link(a),
                        obstacle: Obstacle::Link(b),
                    });
                    if stop(rep) {
                        return;
                    }
                }
            }
        }
        if let Some(h) = &opts.held {
            let (s, local) = h.shape.to_parry();
            let p =
                poses[self.model.tip_link] * self.model.tool_offset * h.tool_from_object * local;
            let ha = s.compute_aabb(&p);
            let body = Body::Held(h.id);
            self.exact_env(env, prep, opts, body, s.as_ref(), &p, &ha, rep);
            if stop(rep) {
                return;
            }
            for l in 0..self.model.link_count() {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let ol = offset(l);
                let hit = self.exact[l].iter().enumerate().any(|(i, (sl, _))| {
                    let (pl, al) = &aabbs[ol + i];
                    al.intersects(&ha)
                        && intersection_test(pl, sl.as_ref(), &p, s.as_ref()).unwrap_or(true)
                });
                if hit {
                    rep.push(Contact {
                        body,
                        obstacle: Obstacle::Link(l),
                    });
                    if stop(rep) {
                        return;
                    }
                }
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    pub(super) fn exact_env(
        &self,
        env: &Environment,
        prep: &ExactPrepared,
        opts: &CheckOptions,
        body: Body,
        s: &dyn ParryShape,
        p: &Isometry3<f64>,
        aabb: &Aabb,
        rep: &mut CollisionReport,
    ) {
        let stop = |rep: &CollisionReport| !opts.all_contacts && !rep.is_free();
        for (i, (bp, c, ba)) in prep.boxes.iter().enumerate() {
            if aabb.intersects(ba) && intersection_test(p, s, bp, c).unwrap_or(true) {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::WorkspaceBox(i),
                });
                if stop(rep) {
                    return;
                }
            }
        }
        for (range, ga) in &prep.groups {
            let id = prep.objects[range.start].0;
            if !aabb.intersects(ga) || self.exact_ignores(opts, body, id) {
                continue;
            }
            for (_, os, op, oa) in &prep.objects[range.clone()] {
                if aabb.intersects(oa)
                    && os.with_parry(|os, _| intersection_test(p, s, op, os).unwrap_or(true))
                {
                    rep.push(Contact {
                        body,
                        obstacle: Obstacle::Object(id),
                    });
                    if stop(rep) {
                        return;
                    }
                }
            }
        }
        if let Some(v) = &env.voxels {
            let g = v.grid();
            let Some((lo, hi)) = g.index_range(aabb.mins.into(), aabb.maxs.into()) else {
                return;
            };
            if v.count_in(lo, hi) == 0 {
                return;
            }
            let cube = Cuboid::new(nalgebra::Vector3::repeat(g.resolution * 0.5));
            let half_diag = g.resolution * 0.5 * 3f64.sqrt();
            // Groups this body already meets (one voxel per group asked).
            let groups = v
                .groups()
                .filter(|_| opts.all_contacts && opts.one_voxel_per_group);
            let mut met: Vec<u32> = match groups {
                Some(gr) => rep
                    .contacts
                    .iter()
                    .filter(|c| c.body == body)
                    .filter_map(|c| match c.obstacle {
                        Obstacle::Voxel(ijk) => Some(gr[g.linear(ijk)]),
                        _ => None,
                    })
                    .collect(),
                None => Vec::new(),
            };
            // For a convex shape the distance from a voxel's centre settles
            // most voxels: farther than the cube's half diagonal, apart;
            // inside the shape, meeting it.
            let convex = s.is_convex();
            for k in lo[2]..hi[2] {
                for j in lo[1]..hi[1] {
                    for i in lo[0]..hi[0] {
                        let ijk = [i, j, k];
                        let idx = g.linear(ijk);
                        if !v.blocked()[idx] || groups.is_some_and(|gr| met.contains(&gr[idx])) {
                            continue;
                        }
                        let c = g.center(ijk);
                        let meets = if convex {
                            let d = s.distance_to_point(p, &c, true);
                            d <= half_diag
                                && (d <= 0.0
                                    || intersection_test(
                                        p,
                                        s,
                                        &Isometry3::translation(c.x, c.y, c.z),
                                        &cube,
                                    )
                                    .unwrap_or(true))
                        } else {
                            intersection_test(p, s, &Isometry3::translation(c.x, c.y, c.z), &cube)
                                .unwrap_or(true)
                        };
                        if meets {
                            if let Some(gr) = groups {
                                met.push(gr[idx]);
                            }
                            rep.push(Contact {
                                body,
                                obstacle: Obstacle::Voxel(ijk),
                            });
                            if stop(rep) {
                                return;
                            }
                        }
                    }
                }
            }
        }
    }
}
