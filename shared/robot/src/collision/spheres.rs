//! The fast conservative checks' sphere tests: spheres against the
//! environment, and the clearance of each body.

use super::*;

impl CollisionModel {
    /// Sphere against the environment; pushes contacts; returns true when
    /// the check may stop.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn sphere_env(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        body: Body,
        c: &Point3<f64>,
        r: f64,
        rep: &mut CollisionReport,
    ) -> bool {
        for (i, b) in env.boxes.iter().enumerate() {
            if box_distance(&b.pose.inverse_transform_point(c), &b.half_extents) <= r {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::WorkspaceBox(i),
                });
                if !opts.all_contacts {
                    return true;
                }
            }
        }
        for (range, gc, gr) in &prep.groups {
            let id = env.objects[range.start].id;
            if *gr < 0.0
                || matches!(body, Body::Held(h) if h == id)
                || (c - gc).norm() > r + gr
                || self.exempt(opts, id, body)
            {
                continue;
            }
            for k in range.clone() {
                let (o, (oc, or)) = (&env.objects[k], prep.objects[k]);
                if (c - oc).norm() > r + or {
                    continue;
                }
                if shape_distance(&o.shape, &o.pose.inverse_transform_point(c)) <= r {
                    rep.push(Contact {
                        body,
                        obstacle: Obstacle::Object(id),
                    });
                    if !opts.all_contacts {
                        return true;
                    }
                    // One contact per run: its members share the id.
                    break;
                }
            }
        }
        if let Some(v) = &env.voxels {
            if let Some(ijk) = v.sphere_hit(c, r) {
                rep.push(Contact {
                    body,
                    obstacle: Obstacle::Voxel(ijk),
                });
                if !opts.all_contacts {
                    return true;
                }
            }
        }
        false
    }

    pub(super) fn prepare(&self, env: &Environment, opts: &CheckOptions) -> Prepared {
        let held_id = opts.held.as_ref().map(|h| h.id);
        let objects: Vec<(Point3<f64>, f64)> = env
            .objects
            .iter()
            .map(|o| {
                let r = if Some(o.id) == held_id {
                    -1.0
                } else {
                    o.shape.half_extents().norm()
                };
                (Point3::from(o.pose.translation.vector), r)
            })
            .collect();
        let groups = object_groups(env, &objects);
        let (cover, cover_bound) = match &opts.held {
            Some(h) => {
                let cover = cover_shape(&shape_as_link_shape(&h.shape), &Isometry3::identity());
                let r = cover
                    .iter()
                    .map(|(c, r)| c.coords.norm() + r)
                    .fold(0.0, f64::max);
                (cover, (Point3::origin(), r))
            }
            None => (Vec::new(), (Point3::origin(), 0.0)),
        };
        Prepared {
            objects,
            groups,
            cover,
            cover_bound,
        }
    }

    /// Lower bound of the clearance of spheres `sph` (world centres through
    /// `pose`, bounding sphere `bound` in world) to the environment, or
    /// `None` when one of them inflated by `margin` touches an obstacle.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn spheres_env_clearance<'s>(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        body: Body,
        bound: (Point3<f64>, f64),
        sph: impl Iterator<Item = (Point3<f64>, f64)> + Clone + 's,
        margin: f64,
    ) -> Option<f64> {
        let (bc, br) = bound;
        let mut min = f64::INFINITY;
        // The spheres are placed once, when the first obstacle is near
        // enough to need them (most calls need none).
        let mut sph = PlacedSpheres::new(sph);
        for b in &env.boxes {
            let g = box_distance(&b.pose.inverse_transform_point(&bc), &b.half_extents) - br;
            if g > margin {
                min = min.min(g);
                continue;
            }
            for &(c, r) in sph.get() {
                let d = box_distance(&b.pose.inverse_transform_point(&c), &b.half_extents) - r;
                if d <= margin {
                    return None;
                }
                min = min.min(d);
            }
        }
        for (range, gc, gr) in &prep.groups {
            let id = env.objects[range.start].id;
            if *gr < 0.0 || matches!(body, Body::Held(h) if h == id) {
                continue;
            }
            let g = (bc - gc).norm() - br - gr;
            if g > margin {
                min = min.min(g);
                continue;
            }
            if self.exempt(opts, id, body) {
                continue;
            }
            for k in range.clone() {
                let (o, (oc, or)) = (&env.objects[k], prep.objects[k]);
                let g = (bc - oc).norm() - br - or;
                if g > margin {
                    min = min.min(g);
                    continue;
                }
                for &(c, r) in sph.get() {
                    // A sphere whose gap to the object's bounding sphere is
                    // already no less than the minimum cannot lower it (nor
                    // reach `margin`, which the minimum exceeds).
                    let reach = min + r + or;
                    if reach.is_finite() && (c - oc).norm_squared() >= reach * reach {
                        continue;
                    }
                    let d = shape_distance(&o.shape, &o.pose.inverse_transform_point(&c)) - r;
                    if d <= margin {
                        return None;
                    }
                    min = min.min(d);
                }
            }
        }
        if let Some(v) = &env.voxels {
            let half_diag = v.grid().resolution * 0.5 * 3f64.sqrt();
            let g = v.field().lower_bound(&bc) - half_diag - br;
            if g > margin {
                min = min.min(g);
            } else {
                let reach = margin.max(v.grid().resolution);
                for &(c, r) in sph.get() {
                    let d = v.field().lower_bound(&c) - half_diag - r;
                    if d > margin {
                        min = min.min(d);
                        continue;
                    }
                    let d = v.sphere_clearance(&c, r, reach);
                    if d <= margin {
                        return None;
                    }
                    min = min.min(d);
                }
            }
        }
        Some(min)
    }

    /// Lower bound of the sphere model's clearance at `poses` (self pairs and
    /// the held object against the links count half: both sides move), or
    /// `None` when something is within `margin`.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn clearance(
        &self,
        env: &Environment,
        prep: &Prepared,
        opts: &CheckOptions,
        poses: &[Isometry3<f64>],
        margin: f64,
        links: &[usize],
        rates: Option<(&[f64], &[f64], f64)>,
    ) -> Option<f64> {
        // Displacement bounds of each link and of the held object over the
        // motion: the result is a time (motion parameter) to contact.
        let rate = |l: usize| rates.map_or(1.0, |(r, _, _)| r[l]).max(1e-12);
        let pair_rate = |k: usize| rates.map_or(2.0, |(_, p, _)| p[k]).max(1e-12);
        let held_rate = rates.map_or(1.0, |(_, _, h)| h).max(1e-12);
        let mut min = f64::INFINITY;
        for &l in links {
            let p = &poses[l];
            let (c, r) = self.spheres.link_bound(l);
            let sph = self
                .spheres
                .link_spheres(l)
                .iter()
                .map(move |s| (p * s.center, s.radius));
            let d = self.spheres_env_clearance(
                env,
                prep,
                opts,
                Body::Link(l),
                (p * c, r),
                sph,
                margin,
            )?;
            min = min.min(d / rate(l));
        }
        if !opts.skip_self {
            for (k, &(a, b)) in self.pairs.iter().enumerate() {
                let (ca, ra) = self.spheres.link_bound(a);
                let (cb, rb) = self.spheres.link_bound(b);
                let g = (poses[a] * ca - poses[b] * cb).norm() - ra - rb;
                let pr = pair_rate(k);
                if g > 2.0 * margin {
                    min = min.min(g / pr);
                    continue;
                }
                let ab = poses[b].inv_mul(&poses[a]);
                let sa = self
                    .spheres
                    .link_spheres(a)
                    .iter()
                    .map(|s| (ab * s.center, s.radius));
                let sb = self
                    .spheres
                    .link_spheres(b)
                    .iter()
                    .map(|t| (t.center, t.radius));
                // The sphere covers overshoot the links by up to a
                // centimetre: when they touch, the exact shapes decide.
                let g = match spheres_gap(sa, sb, 2.0 * margin) {
                    Some(g) => g,
                    None => self.exact_pair_distance(poses, a, b),
                };
                if g <= 2.0 * margin {
                    return None;
                }
                min = min.min(g / pr);
            }
        }
        if let Some(h) = &opts.held {
            let pose = poses[self.model.tip_link] * self.model.tool_offset * h.tool_from_object;
            let body = Body::Held(h.id);
            let (cc, cr) = prep.cover_bound;
            let hb = (pose * cc, cr);
            let sph = prep.cover.iter().map(|(c, r)| (pose * c, *r));
            let d = self.spheres_env_clearance(env, prep, opts, body, hb, sph.clone(), margin)?;
            min = min.min(d / held_rate);
            for &l in &self.moving {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let (c, r) = self.spheres.link_bound(l);
                let g = (poses[l] * c - hb.0).norm() - r - hb.1;
                let pr = rate(l) + held_rate;
                if g > 2.0 * margin {
                    min = min.min(g / pr);
                    continue;
                }
                let sl = self
                    .spheres
                    .link_spheres(l)
                    .iter()
                    .map(|s| (poses[l] * s.center, s.radius));
                // Both covers overshoot: when they touch, the exact shapes decide.
                let g = match spheres_gap(sl, sph.clone(), 2.0 * margin) {
                    Some(g) => g,
                    None => self.exact_held_distance(poses, h, l),
                };
                if g <= 2.0 * margin {
                    return None;
                }
                min = min.min(g / pr);
            }
            // Fixed links against the held object.
            for &l in &self.fixed {
                if self.model.is_gripper_link(l) || self.exempt(opts, h.id, Body::Link(l)) {
                    continue;
                }
                let (c, r) = self.spheres.link_bound(l);
                let g = (poses[l] * c - hb.0).norm() - r - hb.1;
                if g > margin {
                    min = min.min(g / held_rate);
                    continue;
                }
                for s in self.spheres.link_spheres(l) {
                    let c = poses[l] * s.center;
                    for (d, r) in sph.clone() {
                        let g = (c - d).norm() - s.radius - r;
                        if g <= margin {
                            return None;
                        }
                        min = min.min(g / held_rate);
                    }
                }
            }
        }
        Some(min)
    }
}
