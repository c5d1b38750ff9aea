//! Path shortcutting: random shortcuts, then a greedy pass.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Shortens `path` (first and last waypoints kept) by replacing sub-paths
/// with straight motions that `motion_free` accepts: `iterations` random
/// pairs, then a greedy pass from the start (farthest reachable waypoint
/// first).
pub fn shortcut(
    mut path: Vec<Vec<f64>>,
    iterations: u32,
    rng: &mut ChaCha8Rng,
    mut motion_free: impl FnMut(&[f64], &[f64]) -> bool,
) -> Vec<Vec<f64>> {
    for _ in 0..iterations {
        if path.len() <= 2 {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if motion_free(&path[i], &path[j]) {
            path.drain(i + 1..j);
        }
    }
    if path.len() <= 2 {
        return path;
    }
    let mut out = vec![path[0].clone()];
    let mut i = 0;
    while i < path.len() - 1 {
        let mut next = i + 1;
        for j in (i + 2..path.len()).rev() {
            if motion_free(&path[i], &path[j]) {
                next = j;
                break;
            }
        }
        out.push(path[next].clone());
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
}
