//! Spreading put-down candidates over the table (see
//! [`super::PlacementParams::spread_cell`]).

use super::Placement;

/// The tier of an ordering key of [`super::sample`]: its penalties are multiples
/// of 1e12, far beyond any cost.
pub(super) fn key_tier(key: f64) -> i64 {
    (key / 1e12).round() as i64
}

/// The indices of `scored` (sorted by key, highest first) in spread order:
/// within each tier, at most `per_cell` per top-down cell of side `cell`
/// first, then the others, each group in order (see
/// [`super::PlacementParams::spread_cell`]). Identity when `cell` ≤ 0 or
/// `per_cell` = 0.
pub(super) fn spread_order(scored: &[(f64, Placement)], cell: f64, per_cell: usize) -> Vec<usize> {
    if cell <= 0.0 || per_cell == 0 {
        return (0..scored.len()).collect();
    }
    let mut out = Vec::with_capacity(scored.len());
    let mut start = 0;
    while start < scored.len() {
        let tier = key_tier(scored[start].0);
        let end = scored[start..]
            .iter()
            .position(|(k, _)| key_tier(*k) != tier)
            .map_or(scored.len(), |n| start + n);
        let mut counts: std::collections::HashMap<(i64, i64), usize> = Default::default();
        let mut later = Vec::new();
        for (i, (_, pl)) in scored.iter().enumerate().take(end).skip(start) {
            let bin = (
                (pl.pose.position[0] / cell).floor() as i64,
                (pl.pose.position[1] / cell).floor() as i64,
            );
            let n = counts.entry(bin).or_default();
            if *n < per_cell {
                *n += 1;
                out.push(i);
            } else {
                later.push(i);
            }
        }
        out.extend(later);
        start = end;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_geom::Pose;

    fn at(x: f64, y: f64) -> Placement {
        Placement {
            pose: Pose::from_xyz_yaw([x, y, 1.0], 0.0),
            cell: [0, 0],
            yaw: 0.0,
            shadow_cost: 0,
            support: None,
        }
    }

    #[test]
    fn spread_takes_a_few_per_cell_first_and_keeps_tiers_apart() {
        // Three cheap spots in one 10 cm cell, one in another, then a kept
        // clear tier (1e12 lower) in the first cell.
        let scored = vec![
            (5.0, at(0.71, 0.01)),
            (4.0, at(0.72, 0.02)),
            (3.0, at(0.73, 0.03)),
            (-2.0, at(0.95, 0.05)),
            (1.0 - 1e12, at(0.74, 0.04)),
            (0.5 - 1e12, at(0.75, 0.05)),
        ];
        assert_eq!(spread_order(&scored, 0.1, 2), vec![0, 1, 3, 2, 4, 5]);
        assert_eq!(spread_order(&scored, 0.1, 1), vec![0, 3, 1, 2, 4, 5]);
        assert_eq!(spread_order(&scored, 0.0, 1), vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(key_tier(-500.0), 0);
        assert_eq!(key_tier(3.0 - 1e13), -10);
    }
}
