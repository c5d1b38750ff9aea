//! RRT-Connect in joint space (Kuffner & LaValle), deterministic for a
//! given random stream.

use crate::config::RrtConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

/// Outcome counters of one search.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RrtStats {
    /// Tree extensions attempted.
    pub iterations: u64,
    /// Nodes in both trees at the end.
    pub nodes: u64,
}

/// A tree stored flat: `q` holds `dof` values per node.
struct Tree {
    dof: usize,
    q: Vec<f64>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: &[f64]) -> Self {
        Tree {
            dof: root.len(),
            q: root.to_vec(),
            parent: vec![usize::MAX],
        }
    }

    fn node(&self, i: usize) -> &[f64] {
        &self.q[i * self.dof..(i + 1) * self.dof]
    }

    fn len(&self) -> usize {
        self.parent.len()
    }

    fn push(&mut self, q: &[f64], parent: usize) -> usize {
        self.q.extend_from_slice(q);
        self.parent.push(parent);
        self.parent.len() - 1
    }

    fn nearest(&self, q: &[f64]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for i in 0..self.len() {
            let n = self.node(i);
            let mut d = 0.0;
            for k in 0..self.dof {
                let e = n[k] - q[k];
                d += e * e;
                if d >= best.0 {
                    break;
                }
            }
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// Root-to-node path.
    fn path_to(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        while i != usize::MAX {
            out.push(self.node(i).to_vec());
            i = self.parent[i];
        }
        out.reverse();
        out
    }
}

enum Extend {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

fn steer(from: &[f64], to: &[f64], step: f64, out: &mut [f64]) -> bool {
    let d: f64 = from
        .iter()
        .zip(to)
        .map(|(a, b)| (b - a) * (b - a))
        .sum::<f64>()
        .sqrt();
    if d <= step {
        out.copy_from_slice(to);
        true
    } else {
        let s = step / d;
        for k in 0..out.len() {
            out[k] = from[k] + (to[k] - from[k]) * s;
        }
        false
    }
}

fn extend(
    tree: &mut Tree,
    target: &[f64],
    step: f64,
    buf: &mut [f64],
    motion_free: &mut impl FnMut(&[f64], &[f64]) -> bool,
) -> Extend {
    let near = tree.nearest(target);
    let reached = steer(tree.node(near), target, step, buf);
    if !motion_free(tree.node(near), buf) {
        return Extend::Trapped;
    }
    let i = tree.push(buf, near);
    if reached {
        Extend::Reached(i)
    } else {
        Extend::Advanced(i)
    }
}

/// Searches a path `start → goal` inside `[lower, upper]` with
/// RRT-Connect; `motion_free(a, b)` must check the straight motion (both
/// ends). Tries the direct motion first. Returns the waypoints (start and
/// goal included) or `None` after `cfg.max_iterations` extensions or at
/// `deadline`.
#[allow(clippy::too_many_arguments)]
pub fn rrt_connect(
    start: &[f64],
    goal: &[f64],
    lower: &[f64],
    upper: &[f64],
    cfg: &RrtConfig,
    rng: &mut ChaCha8Rng,
    deadline: Option<Instant>,
    stats: &mut RrtStats,
    mut motion_free: impl FnMut(&[f64], &[f64]) -> bool,
) -> Option<Vec<Vec<f64>>> {
    if motion_free(start, goal) {
        return Some(vec![start.to_vec(), goal.to_vec()]);
    }
    let dof = start.len();
    let mut a = Tree::new(start);
    let mut b = Tree::new(goal);
    let mut a_is_start = true;
    let mut sample = vec![0.0; dof];
    let mut buf = vec![0.0; dof];
    let mut buf2 = vec![0.0; dof];
    let lo: Vec<f64> = lower.iter().map(|v| v.max(-std::f64::consts::PI)).collect();
    let hi: Vec<f64> = upper.iter().map(|v| v.min(std::f64::consts::PI)).collect();
    for it in 0..cfg.max_iterations {
        stats.iterations += 1;
        if it % 64 == 63 && deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        for k in 0..dof {
            sample[k] = if hi[k] > lo[k] {
                rng.random_range(lo[k]..hi[k])
            } else {
                lo[k]
            };
        }
        let new_a = match extend(&mut a, &sample, cfg.step, &mut buf, &mut motion_free) {
            Extend::Trapped => None,
            Extend::Reached(i) | Extend::Advanced(i) => Some(i),
        };
        if let Some(ia) = new_a {
            // Connect b towards the new node.
            let target = a.node(ia).to_vec();
            loop {
                stats.iterations += 1;
                match extend(&mut b, &target, cfg.step, &mut buf2, &mut motion_free) {
                    Extend::Reached(ib) => {
                        let pa = a.path_to(ia);
                        let mut pb = b.path_to(ib);
                        pb.pop(); // shared node
                        pb.reverse();
                        let mut path = pa;
                        path.extend(pb);
                        if !a_is_start {
                            path.reverse();
                        }
                        stats.nodes = (a.len() + b.len()) as u64;
                        return Some(path);
                    }
                    Extend::Advanced(_) => continue,
                    Extend::Trapped => break,
                }
            }
        }
        std::mem::swap(&mut a, &mut b);
        a_is_start = !a_is_start;
    }
    stats.nodes = (a.len() + b.len()) as u64;
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A 2-D world with a wall at x ∈ [0.4, 0.6] for y < 0.8.
    fn free(a: &[f64], b: &[f64]) -> bool {
        (0..=50).all(|k| {
            let t = k as f64 / 50.0;
            let x = a[0] + (b[0] - a[0]) * t;
            let y = a[1] + (b[1] - a[1]) * t;
            !((0.4..=0.6).contains(&x) && y < 0.8)
        })
    }

    #[test]
    fn finds_a_path_around_a_wall_deterministically() {
        let cfg = RrtConfig {
            step: 0.1,
            ..Default::default()
        };
        let run = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut st = RrtStats::default();
            rrt_connect(
                &[0.1, 0.1],
                &[0.9, 0.1],
                &[0.0, 0.0],
                &[1.0, 1.0],
                &cfg,
                &mut rng,
                None,
                &mut st,
                free,
            )
            .unwrap()
        };
        let p = run(3);
        assert_eq!(p.first().unwrap(), &vec![0.1, 0.1]);
        assert_eq!(p.last().unwrap(), &vec![0.9, 0.1]);
        assert!(p.windows(2).all(|w| free(&w[0], &w[1])));
        assert_eq!(p, run(3));
    }
}
