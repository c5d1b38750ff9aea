//! Path shortcutting: random shortcuts, then a greedy pass.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::HashSet;

/// Shortens `path` (first and last waypoints kept) by replacing sub-paths
/// with straight motions that `motion_free` accepts: `iterations` random
/// pairs, then a greedy pass from the start (farthest reachable waypoint
/// first). A pair of waypoints found blocked is not checked again (the
/// check is deterministic), so the result is the same as checking every
/// time, with fewer checks.
pub fn shortcut(
    path: Vec<Vec<f64>>,
    iterations: u32,
    rng: &mut ChaCha8Rng,
    mut motion_free: impl FnMut(&[f64], &[f64]) -> bool,
) -> Vec<Vec<f64>> {
    // Waypoints tagged with their index in the input path, so a blocked
    // pair stays known when the waypoints between them are removed.
    let mut path: Vec<(usize, Vec<f64>)> = path.into_iter().enumerate().collect();
    let mut blocked: HashSet<(usize, usize)> = HashSet::new();
    let mut free = |a: &(usize, Vec<f64>), b: &(usize, Vec<f64>)| {
        if blocked.contains(&(a.0, b.0)) {
            return false;
        }
        let ok = motion_free(&a.1, &b.1);
        if !ok {
            blocked.insert((a.0, b.0));
        }
        ok
    };
    for _ in 0..iterations {
        if path.len() <= 2 {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if free(&path[i], &path[j]) {
            path.drain(i + 1..j);
        }
    }
    if path.len() <= 2 {
        return path.into_iter().map(|w| w.1).collect();
    }
    let mut out = vec![path[0].1.clone()];
    let mut i = 0;
    while i < path.len() - 1 {
        let mut next = i + 1;
        for j in (i + 2..path.len()).rev() {
            if free(&path[i], &path[j]) {
                next = j;
                break;
            }
        }
        out.push(path[next].1.clone());
        i = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn removes_detours_when_free() {
        let path: Vec<Vec<f64>> = (0..10).map(|k| vec![k as f64, (k % 2) as f64]).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let s = shortcut(path.clone(), 10, &mut rng, |_, _| true);
        assert_eq!(s, vec![path[0].clone(), path[9].clone()]);
        let s = shortcut(path.clone(), 10, &mut rng, |_, _| false);
        assert_eq!(s, path);
    }

    #[test]
    fn a_blocked_pair_is_checked_once_and_the_path_is_unchanged() {
        // Only neighbours and the pair (0, 2) are free: the result keeps
        // the detour's other waypoints, and no blocked pair is asked twice.
        let path: Vec<Vec<f64>> = (0..6).map(|k| vec![k as f64]).collect();
        let mut asked = std::collections::HashMap::<(i64, i64), u32>::new();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = shortcut(path.clone(), 200, &mut rng, |a, b| {
            let (a, b) = (a[0] as i64, b[0] as i64);
            *asked.entry((a, b)).or_default() += 1;
            b - a == 1 || (a, b) == (0, 2)
        });
        let expect: Vec<Vec<f64>> = [0.0, 2.0, 3.0, 4.0, 5.0].iter().map(|v| vec![*v]).collect();
        assert_eq!(s, expect);
        for ((a, b), n) in &asked {
            if b - a > 1 && (*a, *b) != (0, 2) {
                assert_eq!(*n, 1, "blocked pair ({a}, {b}) asked {n} times");
            }
        }
    }
}
