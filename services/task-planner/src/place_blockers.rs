//! Which objects stand in the way of placing another one (beyond the
//! paper).
//!
//! Placement sampling ([`crate::placement`]) blocks every column holding an
//! occupied, occluded or unknown voxel. When the object TryMoveOne would
//! move first can be picked but put down nowhere, the paper's loop moves
//! the next sink instead, which is as likely to land on free table as to
//! free any. On a crowded table a long wall then stays unplaceable while
//! small objects shuttle between the same few spots until the time limit.
//!
//! The columns are what an object `X` would free by leaving: those whose
//! blocking voxels all belong to `X`, occupied by it or occluded with `X`
//! the nearest occluder along the camera ray (moving `X` lets the camera
//! see them). Unknown voxels and voxels of several objects stay blocked.
//! [`placement_blockers`] lists, for each candidate `X`, how many
//! placements of the unplaceable object its leaving would open, so that
//! TryMoveOne can try those objects next and keep their new spots off the
//! opened places. This is a preference, never a safety rule: the freed
//! columns only become placeable once a new frame shows them free.

use crate::placement::{column_xy, overlaps_at, table_placements, yaw_of, PlacementParams};
use rummage_geom::{GridSpec, Mask2, Shape};
use rummage_msgs::map::VoxelState;
use rummage_msgs::ObjectId;

/// Who blocks one column of the top-down mask.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ColumnBlock {
    /// Nothing: free.
    Free,
    /// Only this object's voxels (occupied by it or occluded directly by it).
    Only(ObjectId),
    /// Unknown voxels, or voxels of several objects.
    Hard,
}

/// One object whose leaving would let the unplaceable object be placed.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaceBlocker {
    /// The object in the way.
    pub object: ObjectId,
    /// Placements (cell × yaw step, at the sampling's stride) its leaving
    /// would open.
    pub opened: usize,
    /// World xy of the first opened placement's centre.
    pub at: [f64; 2],
}

/// The columns' blockers, ignoring `object`'s own voxels (as placement
/// sampling does). Panics when `states.len() != grid.len()`.
fn column_blocks(grid: &GridSpec, states: &[VoxelState], object: ObjectId) -> Vec<ColumnBlock> {
    assert_eq!(states.len(), grid.len(), "one state per voxel");
    let [nx, ny, nz] = grid.dims;
    let mut cols = vec![ColumnBlock::Free; nx as usize * ny as usize];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let by = match states[grid.linear([i, j, k])] {
                    VoxelState::Free => continue,
                    VoxelState::Occupied(o) if o == object => continue,
                    VoxelState::Occupied(o) => Some(o),
                    VoxelState::Occluded { direct, .. } => Some(direct),
                    VoxelState::Unknown => None,
                };
                let c = &mut cols[i as usize + nx as usize * j as usize];
                *c = match (*c, by) {
                    (ColumnBlock::Hard, _) | (_, None) => ColumnBlock::Hard,
                    (ColumnBlock::Free, Some(o)) => ColumnBlock::Only(o),
                    (ColumnBlock::Only(a), Some(o)) if a == o => ColumnBlock::Only(a),
                    (ColumnBlock::Only(_), Some(_)) => ColumnBlock::Hard,
                };
            }
        }
    }
    cols
}

/// For each of `candidates` (other than `object`), how many table
/// placements of `object` (of `shape`, sampled with `p`) would open if it
/// left: only those that open any, most first (ties by id). A placement
/// whose unpadded footprint overlaps `avoid` (the object's current spot,
/// as TryMoveOne's `avoid_current_spot` drops) does not count. Empty when
/// `object` can be placed already, or when no single candidate frees a
/// placement.
pub fn placement_blockers(
    grid: &GridSpec,
    states: &[VoxelState],
    object: ObjectId,
    shape: &Shape,
    p: &PlacementParams,
    avoid: Option<&Mask2>,
    candidates: &[ObjectId],
) -> Vec<PlaceBlocker> {
    if states.len() != grid.len() {
        return Vec::new();
    }
    let placements = |mask: &Mask2| -> Vec<[u32; 2]> {
        table_placements(mask, grid, shape, p)
            .into_iter()
            .filter(|&(cell, s)| {
                avoid.is_none_or(|a| {
                    !overlaps_at(a, shape, cell, yaw_of(s, p.yaw_steps), grid.resolution)
                })
            })
            .map(|(cell, _)| cell)
            .collect()
    };
    let cols = column_blocks(grid, states, object);
    let [nx, ny, _] = grid.dims;
    let mask_without = |gone: Option<ObjectId>| Mask2 {
        width: nx,
        height: ny,
        cells: cols
            .iter()
            .map(|c| match *c {
                ColumnBlock::Free => false,
                ColumnBlock::Only(o) => Some(o) != gone,
                ColumnBlock::Hard => true,
            })
            .collect(),
    };
    if !placements(&mask_without(None)).is_empty() {
        return Vec::new();
    }
    let mut out: Vec<PlaceBlocker> = candidates
        .iter()
        .copied()
        .filter(|&x| x != object)
        .filter(|&x| cols.contains(&ColumnBlock::Only(x)))
        .filter_map(|x| {
            let opened = placements(&mask_without(Some(x)));
            let &[i, j] = opened.first()?;
            Some(PlaceBlocker {
                object: x,
                opened: opened.len(),
                at: column_xy(grid, i, j),
            })
        })
        .collect();
    out.sort_by(|a, b| b.opened.cmp(&a.opened).then(a.object.cmp(&b.object)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 × 10 × 3 grid of 1 cm cells at the origin.
    fn grid() -> GridSpec {
        GridSpec {
            origin: [0.0, 0.0, 0.0],
            resolution: 0.01,
            dims: [20, 10, 3],
        }
    }

    fn params() -> PlacementParams {
        PlacementParams {
            yaw_steps: 1,
            padding: 0,
            stride: 1,
            temperature: 0.0,
            max_candidates: 64,
            pool: 2048,
            allow_restacking: false,
            table_z: 0.0,
            unseen_weight: 0.0,
            compact_weight: 0.0,
            restack_last: false,
            tight_padding: None,
            region: None,
            spread_cell: 0.0,
            spread_per_cell: 0,
            reach: None,
        }
    }

    /// Sets every voxel of columns `i0..i1` (all rows) to `s`.
    fn columns(states: &mut [VoxelState], g: &GridSpec, i0: u32, i1: u32, s: VoxelState) {
        for k in 0..g.dims[2] {
            for j in 0..g.dims[1] {
                for i in i0..i1 {
                    states[g.linear([i, j, k])] = s;
                }
            }
        }
    }

    /// An 8 × 4 cm box: fits between x = 0 and 0.20 only where 8 free
    /// columns run side by side.
    fn wall() -> Shape {
        Shape::Box {
            size: [0.08, 0.04, 0.05],
        }
    }

    /// The sampling's own mask of `states` for moving `object`.
    fn mask(g: &GridSpec, s: &[VoxelState], object: ObjectId) -> Mask2 {
        rummage_msgs::map::VoxelMap::top_down_mask(g, s, &[object])
    }

    #[test]
    fn the_object_whose_leaving_opens_a_placement_is_named() {
        let g = grid();
        let mut s = vec![VoxelState::Free; g.len()];
        let (a, b, c) = (ObjectId(1), ObjectId(2), ObjectId(3));
        let me = ObjectId(9);
        // Columns 0–5 a's shadow, 6–11 occupied by b, 12–19 unknown: the
        // box (9 columns wide with the conservative footprint) fits
        // nowhere, and neither a's 6 columns nor b's 6 alone make room.
        columns(&mut s, &g, 0, 6, VoxelState::Occluded { direct: a, set: 0 });
        columns(&mut s, &g, 6, 12, VoxelState::Occupied(b));
        columns(&mut s, &g, 12, 20, VoxelState::Unknown);
        let p = params();
        assert!(table_placements(&mask(&g, &s, me), &g, &wall(), &p).is_empty());
        let found = placement_blockers(&g, &s, me, &wall(), &p, None, &[a, b, c]);
        assert!(found.is_empty(), "{found:?}");
        // b's own shadow instead of a's: b's leaving frees 12 columns.
        columns(&mut s, &g, 0, 6, VoxelState::Occluded { direct: b, set: 0 });
        let found = placement_blockers(&g, &s, me, &wall(), &p, None, &[a, b, c]);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!(found[0].object, b);
        // Centres at columns 4–7 and rows 2–7.
        assert_eq!(found[0].opened, 4 * 6);
        assert!((0.04..0.08).contains(&found[0].at[0]), "{:?}", found[0].at);
    }

    #[test]
    fn unknown_or_shared_columns_are_freed_by_no_one() {
        let g = grid();
        let mut s = vec![VoxelState::Free; g.len()];
        let (a, b, me) = (ObjectId(1), ObjectId(2), ObjectId(9));
        columns(&mut s, &g, 0, 20, VoxelState::Unknown);
        // Columns 0–11: a in the bottom layers, b's shadow on top: both
        // would have to leave.
        columns(&mut s, &g, 0, 12, VoxelState::Occupied(a));
        for j in 0..g.dims[1] {
            for i in 0..12 {
                s[g.linear([i, j, 2])] = VoxelState::Occluded { direct: b, set: 0 };
            }
        }
        let found = placement_blockers(&g, &s, me, &wall(), &params(), None, &[a, b]);
        assert!(found.is_empty(), "{found:?}");
        // The same columns with a's voxels only: a frees them.
        columns(&mut s, &g, 0, 12, VoxelState::Occupied(a));
        let found = placement_blockers(&g, &s, me, &wall(), &params(), None, &[a, b]);
        assert_eq!(found.iter().map(|f| f.object).collect::<Vec<_>>(), [a]);
    }

    #[test]
    fn a_placeable_object_has_no_blockers_and_its_own_voxels_never_block_it() {
        let g = grid();
        let mut s = vec![VoxelState::Free; g.len()];
        let (me, a) = (ObjectId(9), ObjectId(1));
        columns(&mut s, &g, 0, 10, VoxelState::Occupied(me));
        columns(&mut s, &g, 10, 20, VoxelState::Occupied(a));
        // Its own ten columns are free to it: placeable, nothing blocks it.
        assert!(placement_blockers(&g, &s, me, &wall(), &params(), None, &[a]).is_empty());
        // A third object finds both halves blocked; each half's owner
        // opens the same number of places: ties in id order.
        let found = placement_blockers(&g, &s, ObjectId(5), &wall(), &params(), None, &[me, a]);
        let names: Vec<_> = found.iter().map(|f| f.object).collect();
        assert_eq!(names, [a, me]);
        assert_eq!(found[0].opened, found[1].opened);
        // Kept off its own spot, it needs a's half.
        let own = crate::placement::own_columns(&g, &s, me);
        let found = placement_blockers(&g, &s, me, &wall(), &params(), Some(&own), &[a]);
        assert_eq!(found.iter().map(|f| f.object).collect::<Vec<_>>(), [a]);
        assert!(found[0].at[0] >= 0.14, "{:?}", found[0].at);
    }
}
