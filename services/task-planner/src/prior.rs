//! A target-location prior turned into "hidden by" weights (beyond the
//! paper; the hook for language or semantic hints).
//!
//! Each region's weight is spread uniformly over the unseen voxels it
//! covers: for a box or disc, the occluded or unknown voxels whose column
//! centre lies inside it; for `behind N`, the occluded voxels whose
//! occluder set holds `N`. A stack's prior mass is the mass of the voxels
//! it directly occludes (their nearest occluder is one of its members).
//! Its "hidden by" weight is then
//! `(1 − floor) · mass / Σ mass + floor · volume / Σ volume`, so a stack
//! outside the prior keeps a positive weight (nothing becomes unreachable,
//! and the RC pipeline stays complete). Without a prior, or when the
//! prior's regions hold no unseen voxel, the weights are the paper's
//! volumes exactly.

use rummage_geom::GridSpec;
use rummage_msgs::map::{StackVolume, VoxelState};
use rummage_msgs::task::{PriorRegion, TargetPrior};
use rummage_msgs::ObjectId;
use std::collections::BTreeMap;

/// The unseen voxels region `r` covers.
fn covers(
    r: &PriorRegion,
    grid: &GridSpec,
    occluder_sets: &[Vec<ObjectId>],
    idx: usize,
    s: &VoxelState,
) -> bool {
    match (r, s) {
        (PriorRegion::Behind { object, .. }, VoxelState::Occluded { direct, set }) => {
            *direct == *object
                || occluder_sets
                    .get(*set as usize)
                    .is_some_and(|v| v.contains(object))
        }
        (PriorRegion::Behind { .. }, _) => false,
        (_, VoxelState::Occluded { .. } | VoxelState::Unknown) => {
            let [i, j] = crate::placement::column_of(grid, idx);
            let [x, y] = crate::placement::column_xy(grid, i, j);
            r.contains_xy(x, y)
        }
        _ => false,
    }
}

/// The prior mass of each voxel (0 for seen ones); the masses sum to 1
/// unless no region covers an unseen voxel (then every mass is 0).
pub fn voxel_masses(
    prior: &TargetPrior,
    grid: &GridSpec,
    states: &[VoxelState],
    occluder_sets: &[Vec<ObjectId>],
) -> Vec<f64> {
    let mut mass = vec![0.0; states.len()];
    let covered: Vec<(f64, Vec<usize>)> = prior
        .regions
        .iter()
        .map(|r| {
            let v: Vec<usize> = states
                .iter()
                .enumerate()
                .filter(|(i, s)| covers(r, grid, occluder_sets, *i, s))
                .map(|(i, _)| i)
                .collect();
            (r.weight().max(0.0), v)
        })
        .filter(|(w, v)| *w > 0.0 && !v.is_empty())
        .collect();
    let total: f64 = covered.iter().map(|(w, _)| w).sum();
    if total <= 0.0 {
        return mass;
    }
    for (w, v) in &covered {
        let each = w / total / v.len() as f64;
        for &i in v {
            mass[i] += each;
        }
    }
    mass
}

/// Per stack base, the prior mass of the voxels the stack directly
/// occludes.
pub fn stack_masses(
    prior: &TargetPrior,
    grid: &GridSpec,
    states: &[VoxelState],
    occluder_sets: &[Vec<ObjectId>],
    stacks: &[StackVolume],
) -> BTreeMap<ObjectId, f64> {
    let mass = voxel_masses(prior, grid, states, occluder_sets);
    let mut of_member: BTreeMap<ObjectId, ObjectId> = BTreeMap::new();
    for s in stacks {
        for &m in &s.members {
            of_member.entry(m).or_insert(s.base);
        }
        of_member.entry(s.base).or_insert(s.base);
    }
    let mut out: BTreeMap<ObjectId, f64> = stacks.iter().map(|s| (s.base, 0.0)).collect();
    for (s, m) in states.iter().zip(&mass) {
        if let (VoxelState::Occluded { direct, .. }, true) = (s, *m > 0.0) {
            if let Some(base) = of_member.get(direct) {
                *out.entry(*base).or_default() += m;
            }
        }
    }
    out
}

/// Mixes prior masses into volume weights: per base,
/// `(1 − floor) · mass / Σ mass + floor · volume / Σ volume`. `None` when
/// the stacks hold no prior mass (the caller keeps the volumes).
pub fn mix(
    volumes: &[(ObjectId, f64)],
    masses: &BTreeMap<ObjectId, f64>,
    floor: f64,
) -> Option<Vec<(ObjectId, f64)>> {
    let floor = floor.clamp(0.0, 1.0);
    let m_total: f64 = volumes
        .iter()
        .map(|(b, _)| masses.get(b).copied().unwrap_or(0.0))
        .sum();
    if m_total <= 0.0 {
        return None;
    }
    let v_total: f64 = volumes.iter().map(|(_, v)| v).sum();
    let n = volumes.len().max(1) as f64;
    Some(
        volumes
            .iter()
            .map(|&(b, v)| {
                let m = masses.get(&b).copied().unwrap_or(0.0) / m_total;
                let vol = if v_total > 0.0 { v / v_total } else { 1.0 / n };
                (b, (1.0 - floor) * m + floor * vol)
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> GridSpec {
        GridSpec {
            origin: [0.0, 0.0, 0.0],
            resolution: 0.1,
            dims: [4, 1, 1],
        }
    }

    fn occ(direct: u32) -> VoxelState {
        VoxelState::Occluded {
            direct: ObjectId(direct),
            set: direct,
        }
    }

    fn stacks() -> Vec<StackVolume> {
        vec![
            StackVolume {
                base: ObjectId(1),
                members: vec![ObjectId(1)],
                direct: 1,
            },
            StackVolume {
                base: ObjectId(2),
                members: vec![ObjectId(2), ObjectId(3)],
                direct: 2,
            },
        ]
    }

    #[test]
    fn a_disc_puts_its_mass_on_the_stack_hiding_its_columns() {
        // Columns at x = 0.05, 0.15, 0.25, 0.35: free, hidden by 1, hidden by 3 (on 2), hidden by 2.
        let states = vec![VoxelState::Free, occ(1), occ(3), occ(2)];
        let sets = vec![
            vec![],
            vec![ObjectId(1)],
            vec![ObjectId(2)],
            vec![ObjectId(3)],
        ];
        let near = TargetPrior::near(0.30, 0.05, 0.06);
        let m = stack_masses(&near, &grid(), &states, &sets, &stacks());
        assert_eq!(m[&ObjectId(1)], 0.0);
        assert!((m[&ObjectId(2)] - 1.0).abs() < 1e-12);
        // Far from everything unseen: no mass, the caller keeps the volumes.
        let far = TargetPrior::near(0.05, 0.05, 0.04);
        let m = stack_masses(&far, &grid(), &states, &sets, &stacks());
        let vols = [(ObjectId(1), 1.0), (ObjectId(2), 2.0)];
        assert_eq!(mix(&vols, &m, 0.05), None);
    }

    #[test]
    fn behind_follows_the_occluder_sets_and_the_floor_keeps_every_stack() {
        let states = vec![VoxelState::Free, occ(1), occ(3), occ(2)];
        // Voxel 1 is hidden by 1 and (across frames) by 3, voxel 2 by 3
        // (its direct occluder), voxel 3 by 2 alone.
        let sets = vec![
            vec![],
            vec![ObjectId(1), ObjectId(3)],
            vec![ObjectId(2)],
            vec![ObjectId(3)],
        ];
        let behind = TargetPrior {
            regions: vec![PriorRegion::Behind {
                object: ObjectId(3),
                weight: 1.0,
            }],
        };
        let v = voxel_masses(&behind, &grid(), &states, &sets);
        assert_eq!(v, vec![0.0, 0.5, 0.5, 0.0]);
        let m = stack_masses(&behind, &grid(), &states, &sets, &stacks());
        let vols = [(ObjectId(1), 1.0), (ObjectId(2), 3.0)];
        let w = mix(&vols, &m, 0.1).unwrap();
        assert!((w[0].1 - (0.9 * 0.5 + 0.1 * 0.25)).abs() < 1e-12);
        assert!((w[1].1 - (0.9 * 0.5 + 0.1 * 0.75)).abs() < 1e-12);
        let w0 = mix(&[(ObjectId(1), 1.0), (ObjectId(9), 1.0)], &m, 0.1).unwrap();
        assert!(w0[1].1 > 0.0, "a stack outside the prior keeps the floor");
    }
}
