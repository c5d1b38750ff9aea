//! Which link pairs are checked for self-collision.
//!
//! Like MoveIt's setup assistant: pairs are *not* checked when the links are
//! rigidly connected (only fixed or non-active joints between them), are
//! adjacent across one moving joint, collide in the home configuration, or
//! collide in nearly every random configuration. Collision is judged with
//! the sphere model.

use crate::model::{RobotModel, Source};
use crate::rng::SplitMix64;
use crate::spheres::SphereModel;
use nalgebra::{Isometry3, Point3};

/// Why a pair is not checked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DisabledReason {
    /// Rigidly connected.
    Rigid,
    /// Adjacent across one moving joint.
    Adjacent,
    /// In contact in the home configuration.
    Default,
    /// In contact in nearly all sampled configurations.
    Always,
    /// One of the links has no collision geometry.
    NoGeometry,
}

/// The allowed-collision matrix: which link pairs are never checked.
#[derive(Clone, Debug)]
pub struct AllowedPairs {
    n: usize,
    disabled: Vec<Option<DisabledReason>>,
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

pub(crate) fn links_touch(
    spheres: &SphereModel,
    poses: &[Isometry3<f64>],
    a: usize,
    b: usize,
    inflate: f64,
) -> bool {
    let (ca, ra) = spheres.link_bound(a);
    let (cb, rb) = spheres.link_bound(b);
    let wa = poses[a] * ca;
    let wb = poses[b] * cb;
    let lim = ra + rb + 2.0 * inflate;
    if (wa - wb).norm_squared() > lim * lim {
        return false;
    }
    // Work in b's frame: one transform per sphere of a, none for b.
    let ab = poses[b].inv_mul(&poses[a]);
    spheres.link_spheres(a).iter().any(|s| {
        let c: Point3<f64> = ab * s.center;
        spheres.link_spheres(b).iter().any(|t| {
            let l = s.radius + t.radius + 2.0 * inflate;
            (c - t.center).norm_squared() <= l * l
        })
    })
}

impl AllowedPairs {
    /// Computes the matrix from adjacency, the home configuration and
    /// `samples` random configurations (a pair colliding in at least
    /// `always_fraction` of them is disabled).
    pub fn compute(
        model: &RobotModel,
        spheres: &SphereModel,
        samples: usize,
        always_fraction: f64,
        seed: u64,
    ) -> Self {
        let n = model.link_count();
        let mut disabled = vec![None; n * n];
        let set = |d: &mut Vec<Option<DisabledReason>>, a: usize, b: usize, r: DisabledReason| {
            if a != b && d[a * n + b].is_none() {
                d[a * n + b] = Some(r);
                d[b * n + a] = Some(r);
            }
        };
        let has_geom: Vec<bool> = (0..n)
            .map(|l| !spheres.link_spheres(l).is_empty())
            .collect();
        // Rigid groups: union over joints that never move.
        let mut parent: Vec<usize> = (0..n).collect();
        for s in &model.steps {
            if matches!(s.source, Source::Const(_)) {
                let (a, b) = (find(&mut parent, s.link), find(&mut parent, s.parent));
                parent[a] = b;
            }
        }
        let group: Vec<usize> = (0..n).map(|l| find(&mut parent, l)).collect();
        for a in 0..n {
            for b in 0..n {
                if !(has_geom[a] && has_geom[b]) {
                    set(&mut disabled, a, b, DisabledReason::NoGeometry);
                } else if group[a] == group[b] {
                    set(&mut disabled, a, b, DisabledReason::Rigid);
                }
            }
        }
        for s in &model.steps {
            if !matches!(s.source, Source::Const(_)) {
                let (ga, gb) = (group[s.link], group[s.parent]);
                for a in (0..n).filter(|&a| group[a] == ga) {
                    for b in (0..n).filter(|&b| group[b] == gb) {
                        set(&mut disabled, a, b, DisabledReason::Adjacent);
                    }
                }
            }
        }
        let mut poses = vec![Isometry3::identity(); n];
        model.link_poses_into(model.home(), &mut poses);
        for a in 0..n {
            for b in a + 1..n {
                if disabled[a * n + b].is_none() && links_touch(spheres, &poses, a, b, 0.0) {
                    set(&mut disabled, a, b, DisabledReason::Default);
                }
            }
        }
        if samples > 0 {
            let mut counts = vec![0usize; n * n];
            let mut rng = SplitMix64::new(seed);
            for _ in 0..samples {
                let q = model.random_config(&mut rng);
                model.link_poses_into(&q, &mut poses);
                for a in 0..n {
                    for b in a + 1..n {
                        if disabled[a * n + b].is_none() && links_touch(spheres, &poses, a, b, 0.0)
                        {
                            counts[a * n + b] += 1;
                        }
                    }
                }
            }
            for a in 0..n {
                for b in a + 1..n {
                    if counts[a * n + b] as f64 >= always_fraction * samples as f64 {
                        set(&mut disabled, a, b, DisabledReason::Always);
                    }
                }
            }
        }
        AllowedPairs { n, disabled }
    }

    /// Why the pair is not checked, or `None` when it is checked.
    pub fn reason(&self, a: usize, b: usize) -> Option<DisabledReason> {
        if a == b {
            Some(DisabledReason::Rigid)
        } else {
            self.disabled[a * self.n + b]
        }
    }

    /// The link pairs `(a, b)`, `a < b`, that are checked.
    pub fn checked_pairs(&self) -> Vec<(usize, usize)> {
        (0..self.n)
            .flat_map(|a| (a + 1..self.n).map(move |b| (a, b)))
            .filter(|&(a, b)| self.reason(a, b).is_none())
            .collect()
    }
}
