//! Placement sampling (§ Placement Sampling).
//!
//! The top-down mask of the map (a column is blocked when any voxel in it
//! is occupied, occluded or unknown; the moved object's own voxels do not
//! block) is correlated with the object's footprint, padded by a few
//! voxels, at every yaw step: every cell where the kernel covers no blocked
//! cell and stays inside the workspace is a collision-free placement.
//!
//! Candidates are ordered by a biased shuffle towards low **shadow cost**:
//! the number of currently free columns the object would newly hide from
//! the camera. The shadow of an object of height `h` whose top is `H`
//! below the camera, at horizontal distance `d` from it, is the footprint
//! swept away from the camera by `h · d / H` (the exact length where the
//! ray grazing the object's top edge meets the table, for a point camera).
//! Candidates are sampled without replacement with weight
//! `exp(−cost / temperature)` (Gumbel-top-k), from a uniformly shuffled
//! pool of bounded size.

use rand::seq::SliceRandom;
use rand::Rng;
use rummage_geom::footprint::footprint_contains;
use rummage_geom::{GridSpec, Mask2, Pose, Shape};
use rummage_msgs::map::{VoxelMap, VoxelState};
use rummage_msgs::objects::{ModelLibrary, PerceivedObjects};
use rummage_msgs::ObjectId;

mod spread;
use spread::spread_order;

/// Parameters of one sampling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacementParams {
    /// Yaw steps over π.
    pub yaw_steps: u32,
    /// Footprint padding (cells).
    pub padding: u32,
    /// Candidate centres every `stride` cells along x and y.
    pub stride: u32,
    /// Shadow-bias temperature (columns); `0` sorts by cost.
    pub temperature: f64,
    /// Longest list returned.
    pub max_candidates: usize,
    /// Candidates whose shadow cost is evaluated.
    pub pool: usize,
    /// Also place on top of other objects.
    pub allow_restacking: bool,
    /// Table height (m).
    pub table_z: f64,
    /// Cost of each unseen column (occluded or unknown, not the moved
    /// object's own shadow) that the placement's shadow would cover, in
    /// newly shadowed free columns: an object parked in front of unseen
    /// space keeps it hidden after its occluder moves; `0` = the paper's
    /// cost (free columns only).
    pub unseen_weight: f64,
    /// Credit per blocked (or out-of-workspace) cell in the ring just
    /// outside the padded footprint, in columns: spots that pack against
    /// what is already there keep the free area in one piece; `0` = none.
    pub compact_weight: f64,
    /// Re-stacking spots only after every table spot (used when no table
    /// spot is left); `false` = mixed in with the table spots.
    pub restack_last: bool,
    /// Padding (cells, below `padding`) of a fallback set of table spots,
    /// offered after every spot with the full padding (and before any
    /// re-stacking spot) when those are fewer than `max_candidates`: tight
    /// spots leave less room for a later grasp of a neighbour, but on a
    /// crowded table they are often the only ones. `None`: no fallback.
    pub tight_padding: Option<u32>,
    /// The box `[x0, y0, x1, y1]` (world xy, m) every put-down's padded
    /// footprint stays inside, as its columns' centres; `None`: the grid.
    pub region: Option<[f64; 4]>,
    /// Spread (beyond the paper): top-down cells of this side (m) hold at
    /// most [`PlacementParams::spread_per_cell`] candidates each in the
    /// returned order; the others follow, each tier (plain, kept clear,
    /// tight, re-stacking) kept together and in its order. The cheapest
    /// spots of a cost ordering often crowd one strip (near the camera),
    /// where a tall object's grasp may be unreachable for every one of
    /// them; `0` = off (the cost order only).
    pub spread_cell: f64,
    /// Candidates per spread cell before the rest (see
    /// [`PlacementParams::spread_cell`]).
    pub spread_per_cell: usize,
    /// Where the arm reaches put-downs: `(origin xy, min, max)`, the ring
    /// of radii `min`–`max` (m) around `origin`; candidates outside it
    /// come after every other candidate (beyond the paper; a preference,
    /// never a filter). `None`: everywhere.
    pub reach: Option<([f64; 2], f64, f64)>,
}

/// A top-down region a new spot keeps clear of: the points within
/// `radius` of the segment from `a` to `b` (a disc when they coincide).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KeepClear {
    /// One end of the segment (world xy, m).
    pub a: [f64; 2],
    /// The other end.
    pub b: [f64; 2],
    /// Distance from the segment (m).
    pub radius: f64,
}

impl KeepClear {
    /// The disc of `radius` around `c`.
    pub fn disc(c: [f64; 2], radius: f64) -> Self {
        KeepClear { a: c, b: c, radius }
    }

    /// True when `(x, y)` lies strictly inside the region.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (dx, dy) = (self.b[0] - self.a[0], self.b[1] - self.a[1]);
        let len2 = dx * dx + dy * dy;
        let t = if len2 > 0.0 {
            (((x - self.a[0]) * dx + (y - self.a[1]) * dy) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (px, py) = (self.a[0] + t * dx, self.a[1] + t * dy);
        (x - px).powi(2) + (y - py).powi(2) < self.radius * self.radius
    }
}

/// One candidate placement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// Pose of the object (its local frame) in the world.
    pub pose: Pose,
    /// Grid column under its centre.
    pub cell: [u32; 2],
    /// Yaw (rad).
    pub yaw: f64,
    /// Free columns it would newly shadow.
    pub shadow_cost: u32,
    /// The object it would rest on (re-stacking), `None` for the table.
    pub support: Option<ObjectId>,
}

/// What placement sampling looks at.
#[derive(Clone, Copy, Debug)]
pub struct PlacementScene<'a> {
    /// The map's grid.
    pub grid: &'a GridSpec,
    /// The map's expanded voxel states.
    pub states: &'a [VoxelState],
    /// Perceived objects (supports for re-stacking).
    pub objects: &'a PerceivedObjects,
    /// Model library.
    pub library: &'a ModelLibrary,
    /// Camera position in the world.
    pub camera: [f64; 3],
    /// Regions to keep clear of: a candidate whose centre lies in one is
    /// ordered after every other (none is dropped).
    pub keep_clear: &'a [KeepClear],
}

/// World xy of the centre of column `(i, j)`.
pub(crate) fn column_xy(grid: &GridSpec, i: u32, j: u32) -> [f64; 2] {
    [
        grid.origin[0] + (i as f64 + 0.5) * grid.resolution,
        grid.origin[1] + (j as f64 + 0.5) * grid.resolution,
    ]
}

/// The set cells of a kernel as offsets from its centre.
fn offsets(kernel: &Mask2) -> Vec<(i64, i64)> {
    let hx = (kernel.width / 2) as i64;
    let hy = (kernel.height / 2) as i64;
    (0..kernel.height as i64)
        .flat_map(|j| (0..kernel.width as i64).map(move |i| (i, j)))
        .filter(|&(i, j)| kernel.get_or(i, j, false))
        .map(|(i, j)| (i - hx, j - hy))
        .collect()
}

/// Yaw of step `s` of `steps` over π.
pub(crate) fn yaw_of(s: u32, steps: u32) -> f64 {
    std::f64::consts::PI * s as f64 / steps.max(1) as f64
}

/// Length (m) of the shadow of an object of `height` whose top is at
/// `top_z`, at horizontal distance `dist` from a camera at height `cam_z`:
/// `height · dist / (cam_z − top_z)`, capped at `cap`.
pub fn shadow_length(height: f64, top_z: f64, dist: f64, cam_z: f64, cap: f64) -> f64 {
    let above = cam_z - top_z;
    if above <= 1e-3 {
        return cap;
    }
    (height * dist / above).clamp(0.0, cap)
}

/// Reusable scratch for [`shadow_cost`].
struct Stamp {
    marks: Vec<u32>,
    gen: u32,
}

/// Columns the footprint `fp` (offsets) centred at `cell` would shadow:
/// the footprint swept `len_cells` along `dir`, minus the footprint
/// itself, as (free columns of `mask`, columns set in `unseen`).
fn shadow_cost(
    mask: &Mask2,
    unseen: &Mask2,
    fp: &[(i64, i64)],
    cell: [i64; 2],
    dir: [f64; 2],
    len_cells: f64,
    stamp: &mut Stamp,
) -> (u32, u32) {
    stamp.gen = stamp.gen.wrapping_add(1);
    if stamp.gen == 0 {
        stamp.marks.iter_mut().for_each(|m| *m = 0);
        stamp.gen = 1;
    }
    let w = mask.width as i64;
    let h = mask.height as i64;
    for &(di, dj) in fp {
        let (i, j) = (cell[0] + di, cell[1] + dj);
        if i >= 0 && j >= 0 && i < w && j < h {
            // Footprint cells are occupied, not shadowed.
            stamp.marks[(i + w * j) as usize] = stamp.gen;
        }
    }
    let steps = (len_cells * 2.0).ceil() as i64;
    let mut cost = 0u32;
    let mut hidden = 0u32;
    for &(di, dj) in fp {
        for s in 1..=steps {
            let t = (s as f64 * 0.5).min(len_cells);
            let i = cell[0] + di + (dir[0] * t).round() as i64;
            let j = cell[1] + dj + (dir[1] * t).round() as i64;
            if i < 0 || j < 0 || i >= w || j >= h {
                continue;
            }
            let k = (i + w * j) as usize;
            if stamp.marks[k] != stamp.gen {
                stamp.marks[k] = stamp.gen;
                if !mask.cells[k] {
                    cost += 1;
                } else if unseen.cells[k] {
                    hidden += 1;
                }
            }
        }
    }
    (cost, hidden)
}

/// Columns holding an occluded or unknown voxel that is not `object`'s
/// own shadow (its direct occluder is another object, or nobody saw it).
pub fn unseen_columns(grid: &GridSpec, states: &[VoxelState], object: ObjectId) -> Mask2 {
    columns_where(grid, states, |s| match s {
        VoxelState::Unknown => true,
        VoxelState::Occluded { direct, .. } => *direct != object,
        _ => false,
    })
}

/// Blocked or out-of-grid cells of `mask` in `ring` (offsets) around `cell`.
fn ring_blocked(mask: &Mask2, ring: &[(i64, i64)], cell: [u32; 2]) -> u32 {
    ring.iter()
        .filter(|&&(di, dj)| mask.get_or(cell[0] as i64 + di, cell[1] as i64 + dj, true))
        .count() as u32
}

/// The cells of the footprint padded by `padding + 1` that the footprint
/// padded by `padding` does not cover, as offsets.
fn ring_offsets(shape: &Shape, yaw: f64, resolution: f64, padding: u32) -> Vec<(i64, i64)> {
    let inner: std::collections::HashSet<(i64, i64)> =
        offsets(&Mask2::footprint(shape, yaw, resolution, padding))
            .into_iter()
            .collect();
    offsets(&Mask2::footprint(shape, yaw, resolution, padding + 1))
        .into_iter()
        .filter(|o| !inner.contains(o))
        .collect()
}

/// A raw candidate before scoring.
#[derive(Clone, Copy, Debug)]
struct Raw {
    cell: [u32; 2],
    yaw_step: u32,
    /// Top of the support (table or object).
    base_z: f64,
    support: Option<ObjectId>,
    /// A table spot free only with [`PlacementParams::tight_padding`].
    tight: bool,
}

/// Every collision-free table placement of `shape` on `mask` (centres on the
/// stride lattice), as `(cell, yaw step)`.
pub fn table_placements(
    mask: &Mask2,
    grid: &GridSpec,
    shape: &Shape,
    p: &PlacementParams,
) -> Vec<([u32; 2], u32)> {
    let stride = p.stride.max(1);
    let restricted = p.region.map(|r| outside_blocked(mask, grid, r));
    let mask = restricted.as_ref().unwrap_or(mask);
    let mut out = Vec::new();
    for s in 0..p.yaw_steps.max(1) {
        let kernel = Mask2::footprint(shape, yaw_of(s, p.yaw_steps), grid.resolution, p.padding);
        for (i, j) in mask.free_placements(&kernel) {
            if i % stride == 0 && j % stride == 0 {
                out.push(([i, j], s));
            }
        }
    }
    out
}

/// Whether the centre of column `(i, j)` lies in `region` (`[x0, y0, x1, y1]`).
fn column_in(grid: &GridSpec, i: u32, j: u32, region: [f64; 4]) -> bool {
    let [x, y] = column_xy(grid, i, j);
    (region[0]..=region[2]).contains(&x) && (region[1]..=region[3]).contains(&y)
}

/// `mask` with every column whose centre lies outside `region` blocked.
fn outside_blocked(mask: &Mask2, grid: &GridSpec, region: [f64; 4]) -> Mask2 {
    let mut out = mask.clone();
    for j in 0..mask.height {
        for i in 0..mask.width {
            if !column_in(grid, i, j, region) {
                out.set(i, j, true);
            }
        }
    }
    out
}

/// Voxel layer index of the first voxel whose bottom is at or above `z`.
fn layer_at_or_above(grid: &GridSpec, z: f64) -> u32 {
    let k = ((z - grid.origin[2]) / grid.resolution - 1e-6).ceil();
    k.clamp(0.0, grid.dims[2] as f64) as u32
}

/// Re-stacking candidates: on top of recognised upright objects other than
/// `object` and those in `no_support`, with the (unpadded) footprint fully
/// on the support's top face and the padded footprint's columns free above it.
fn restack_candidates(
    scene: &PlacementScene<'_>,
    object: ObjectId,
    no_support: &[ObjectId],
    shape: &Shape,
    p: &PlacementParams,
) -> Vec<Raw> {
    let grid = scene.grid;
    let [nx, ny, nz] = grid.dims;
    let stride = p.stride.max(1);
    let mut out = Vec::new();
    for s in &scene.objects.objects {
        if s.id == object || no_support.contains(&s.id) || !s.pose.is_upright(10f64.to_radians()) {
            continue;
        }
        let Some(sshape) = crate::graph::shape_of(s, scene.library) else {
            continue;
        };
        let iso = s.pose.to_isometry();
        let top = s.pose.position[2] + 0.5 * sshape.height();
        let k0 = layer_at_or_above(grid, top);
        if top + shape.height() > grid.max_corner()[2] {
            // It would stick out of the mapped (known) volume.
            continue;
        }
        let k1 = layer_at_or_above(grid, top + shape.height()).min(nz);
        let aabb = sshape.world_aabb(&iso);
        let Some((lo, hi)) = grid.index_range(
            [aabb.mins.x, aabb.mins.y, grid.origin[2]],
            [aabb.maxs.x, aabb.maxs.y, grid.max_corner()[2]],
        ) else {
            continue;
        };
        for ys in 0..p.yaw_steps.max(1) {
            let yaw = yaw_of(ys, p.yaw_steps);
            let fp = offsets(&Mask2::footprint(shape, yaw, grid.resolution, 0));
            let padded = offsets(&Mask2::footprint(shape, yaw, grid.resolution, p.padding));
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    if i % stride != 0 || j % stride != 0 {
                        continue;
                    }
                    if p.region.is_some_and(|r| !column_in(grid, i, j, r)) {
                        continue;
                    }
                    let supported = fp.iter().all(|&(di, dj)| {
                        let (ci, cj) = (i as i64 + di, j as i64 + dj);
                        if ci < 0 || cj < 0 || ci >= nx as i64 || cj >= ny as i64 {
                            return false;
                        }
                        let [x, y] = column_xy(grid, ci as u32, cj as u32);
                        footprint_contains(&sshape, &iso, x, y)
                    });
                    if !supported {
                        continue;
                    }
                    let clear = padded.iter().all(|&(di, dj)| {
                        let (ci, cj) = (i as i64 + di, j as i64 + dj);
                        if ci < 0 || cj < 0 || ci >= nx as i64 || cj >= ny as i64 {
                            return false;
                        }
                        (k0..k1).all(|k| {
                            matches!(
                                scene.states[grid.linear([ci as u32, cj as u32, k])],
                                VoxelState::Free
                            ) || scene.states[grid.linear([ci as u32, cj as u32, k])]
                                == VoxelState::Occupied(object)
                        })
                    });
                    if clear {
                        out.push(Raw {
                            cell: [i, j],
                            yaw_step: ys,
                            base_z: top,
                            support: Some(s.id),
                            tight: false,
                        });
                    }
                }
            }
        }
    }
    out
}

/// Samples placements of `object` (of `shape`): every free table placement
/// (plus re-stacking ones when enabled; never on `no_support`, e.g. the
/// target), scored by shadow cost, ordered by the biased shuffle, at most
/// `max_candidates`.
pub fn sample<R: Rng + ?Sized>(
    scene: &PlacementScene<'_>,
    object: ObjectId,
    no_support: &[ObjectId],
    shape: &Shape,
    p: &PlacementParams,
    rng: &mut R,
) -> Vec<Placement> {
    let grid = scene.grid;
    if scene.states.len() != grid.len() || p.max_candidates == 0 {
        return vec![];
    }
    let mask = VoxelMap::top_down_mask(grid, scene.states, &[object]);
    let unseen = if p.unseen_weight > 0.0 {
        unseen_columns(grid, scene.states, object)
    } else {
        Mask2::filled(mask.width, mask.height, false)
    };
    let table = table_placements(&mask, grid, shape, p);
    let padded = table.len();
    let on_table = |(cell, yaw_step): ([u32; 2], u32), tight: bool| Raw {
        cell,
        yaw_step,
        base_z: p.table_z,
        support: None,
        tight,
    };
    let mut raws: Vec<Raw> = table.iter().map(|&c| on_table(c, false)).collect();
    if p.allow_restacking {
        raws.extend(restack_candidates(scene, object, no_support, shape, p));
    }
    raws.shuffle(rng);
    raws.truncate(p.pool.max(p.max_candidates));
    if let Some(tp) = p
        .tight_padding
        .filter(|&t| t < p.padding && padded < p.max_candidates)
    {
        let have: std::collections::HashSet<([u32; 2], u32)> = table.into_iter().collect();
        let tight_p = PlacementParams { padding: tp, ..*p };
        let mut tight: Vec<Raw> = table_placements(&mask, grid, shape, &tight_p)
            .into_iter()
            .filter(|c| !have.contains(c))
            .map(|c| on_table(c, true))
            .collect();
        tight.shuffle(rng);
        tight.truncate(p.pool.max(p.max_candidates));
        raws.extend(tight);
    }
    let fps: Vec<Vec<(i64, i64)>> = (0..p.yaw_steps.max(1))
        .map(|s| {
            offsets(&Mask2::footprint(
                shape,
                yaw_of(s, p.yaw_steps),
                grid.resolution,
                0,
            ))
        })
        .collect();
    let rings: Vec<Vec<(i64, i64)>> = if p.compact_weight > 0.0 {
        (0..p.yaw_steps.max(1))
            .map(|s| ring_offsets(shape, yaw_of(s, p.yaw_steps), grid.resolution, p.padding))
            .collect()
    } else {
        vec![Vec::new(); p.yaw_steps.max(1) as usize]
    };
    let mut stamp = Stamp {
        marks: vec![0; mask.cells.len()],
        gen: 0,
    };
    let ext = grid.max_corner();
    let cap_m = ((ext[0] - grid.origin[0]).powi(2) + (ext[1] - grid.origin[1]).powi(2)).sqrt();
    let mut scored: Vec<(f64, Placement)> = raws
        .iter()
        .map(|r| {
            let [x, y] = column_xy(grid, r.cell[0], r.cell[1]);
            let (dx, dy) = (x - scene.camera[0], y - scene.camera[1]);
            let dist = (dx * dx + dy * dy).sqrt();
            let dir = if dist > 1e-9 {
                [dx / dist, dy / dist]
            } else {
                [0.0, 0.0]
            };
            let top = r.base_z + shape.height();
            let len =
                shadow_length(top - p.table_z, top, dist, scene.camera[2], cap_m) / grid.resolution;
            let (newly, hidden) = shadow_cost(
                &mask,
                &unseen,
                &fps[r.yaw_step as usize],
                [r.cell[0] as i64, r.cell[1] as i64],
                dir,
                len,
                &mut stamp,
            );
            let packed = if r.support.is_none() {
                ring_blocked(&mask, &rings[r.yaw_step as usize], r.cell)
            } else {
                0
            };
            let score =
                newly as f64 + p.unseen_weight * hidden as f64 - p.compact_weight * packed as f64;
            let yaw = yaw_of(r.yaw_step, p.yaw_steps);
            let u: f64 = rng.random::<f64>().clamp(1e-300, 1.0 - 1e-16);
            let gumbel = -(-u.ln()).ln();
            let key = if p.temperature > 0.0 {
                -score / p.temperature + gumbel
            } else {
                -score + gumbel.tanh() * 0.49
            };
            let near = scene.keep_clear.iter().any(|k| k.contains(x, y));
            // Behind every other candidate, in the same relative order.
            let key = if near { key - 1e12 } else { key };
            // Re-stacking last: after every table spot, kept clear or not;
            // tight table spots after every padded one.
            let key = if p.restack_last && r.support.is_some() {
                key - 1e15
            } else if r.tight {
                key - 1e13
            } else {
                key
            };
            // Out of the arm's reach: after everything else.
            let key = match p.reach {
                Some((o, lo, hi)) if !(lo..=hi).contains(&(x - o[0]).hypot(y - o[1])) => key - 1e16,
                _ => key,
            };
            let placement = Placement {
                pose: Pose::from_xyz_yaw([x, y, r.base_z + 0.5 * shape.height()], yaw),
                cell: r.cell,
                yaw,
                shadow_cost: newly,
                support: r.support,
            };
            (key, placement)
        })
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let spread = spread_order(&scored, p.spread_cell, p.spread_per_cell);
    spread
        .into_iter()
        .take(p.max_candidates)
        .map(|i| scored[i].1)
        .collect()
}

/// The columns (top-down cells) holding a voxel occupied by `object`.
pub fn own_columns(grid: &GridSpec, states: &[VoxelState], object: ObjectId) -> Mask2 {
    columns_where(grid, states, |s| *s == VoxelState::Occupied(object))
}

/// The column `[i, j]` of the voxel at linear index `idx`.
pub(crate) fn column_of(grid: &GridSpec, idx: usize) -> [u32; 2] {
    let nx = grid.dims[0] as usize;
    let c = idx % grid.columns();
    [(c % nx) as u32, (c / nx) as u32]
}

/// The columns holding a voxel whose state satisfies `pred`.
fn columns_where(
    grid: &GridSpec,
    states: &[VoxelState],
    pred: impl Fn(&VoxelState) -> bool,
) -> Mask2 {
    let [nx, ny, _] = grid.dims;
    let mut m = Mask2::filled(nx, ny, false);
    for (idx, s) in states.iter().enumerate() {
        if pred(s) {
            let [i, j] = column_of(grid, idx);
            m.set(i, j, true);
        }
    }
    m
}

/// True when the (unpadded) footprint of `shape` at `placement` covers a
/// set cell of `columns` (e.g. the object's current spot).
pub fn overlaps(columns: &Mask2, shape: &Shape, placement: &Placement, resolution: f64) -> bool {
    overlaps_at(columns, shape, placement.cell, placement.yaw, resolution)
}

/// [`overlaps`] for a placement centred on column `cell` at `yaw`.
pub fn overlaps_at(
    columns: &Mask2,
    shape: &Shape,
    cell: [u32; 2],
    yaw: f64,
    resolution: f64,
) -> bool {
    offsets(&Mask2::footprint(shape, yaw, resolution, 0))
        .iter()
        .any(|&(di, dj)| columns.get_or(cell[0] as i64 + di, cell[1] as i64 + dj, false))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rummage_msgs::objects::{ObjectModel, ObjectStatus, PerceivedObject};
    use rummage_msgs::ModelId;

    fn grid() -> GridSpec {
        GridSpec {
            origin: [0.6, -0.2, 0.9],
            resolution: 0.01,
            dims: [40, 40, 20],
        }
    }

    fn params() -> PlacementParams {
        PlacementParams {
            yaw_steps: 12,
            padding: 2,
            stride: 1,
            temperature: 0.0,
            max_candidates: 10_000,
            pool: 100_000,
            allow_restacking: false,
            table_z: 0.9,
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

    const BOX: Shape = Shape::Box {
        size: [0.04, 0.02, 0.06],
    };

    fn fill(states: &mut [VoxelState], g: &GridSpec, lo: [u32; 3], hi: [u32; 3], s: VoxelState) {
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    states[g.linear([i, j, k])] = s;
                }
            }
        }
    }

    fn empty_objects() -> PerceivedObjects {
        PerceivedObjects::default()
    }

    /// A placement scene over `states` with the camera at low x and
    /// nothing kept clear.
    fn scene_of<'a>(
        g: &'a GridSpec,
        states: &'a [VoxelState],
        objects: &'a PerceivedObjects,
        lib: &'a ModelLibrary,
    ) -> PlacementScene<'a> {
        PlacementScene {
            grid: g,
            states,
            objects,
            library: lib,
            camera: [0.3, 0.0, 1.25],
            keep_clear: &[],
        }
    }

    #[test]
    fn placements_are_free_and_inside() {
        let g = grid();
        let mut states = vec![VoxelState::Free; g.len()];
        fill(
            &mut states,
            &g,
            [10, 10, 0],
            [20, 25, 6],
            VoxelState::Occupied(ObjectId(3)),
        );
        fill(
            &mut states,
            &g,
            [20, 10, 0],
            [30, 25, 4],
            VoxelState::Occluded {
                direct: ObjectId(3),
                set: 0,
            },
        );
        fill(
            &mut states,
            &g,
            [0, 30, 10],
            [5, 40, 20],
            VoxelState::Unknown,
        );
        // The moved object's own voxels do not block.
        fill(
            &mut states,
            &g,
            [32, 32, 0],
            [36, 34, 6],
            VoxelState::Occupied(ObjectId(7)),
        );
        let objects = empty_objects();
        let lib = ModelLibrary::default();
        let scene = scene_of(&g, &states, &objects, &lib);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let out = sample(&scene, ObjectId(7), &[], &BOX, &params(), &mut rng);
        assert!(!out.is_empty());
        let blocked = VoxelMap::top_down_mask(&g, &states, &[ObjectId(7)]);
        assert!(
            out.iter().any(|p| p.cell == [34, 33]),
            "own cells stay usable"
        );
        for p in &out {
            let kernel = Mask2::footprint(&BOX, p.yaw, g.resolution, 2);
            for (di, dj) in offsets(&kernel) {
                let (i, j) = (p.cell[0] as i64 + di, p.cell[1] as i64 + dj);
                assert!(i >= 0 && j >= 0 && i < 40 && j < 40, "inside the workspace");
                assert!(!blocked.get_or(i, j, true), "free at {:?}", p.cell);
            }
            assert!((p.pose.position[2] - 0.93).abs() < 1e-12);
            assert!((p.pose.yaw() - p.yaw).abs() < 1e-9 || (p.pose.yaw() - p.yaw).abs() > 3.0);
        }
        // Sorted by cost with temperature 0.
        assert!(out.windows(2).all(|w| w[0].shadow_cost <= w[1].shadow_cost));
    }

    #[test]
    fn a_place_region_keeps_every_footprint_inside_it() {
        // An empty, seen-free grid over x ∈ [0.6, 1.0], y ∈ [−0.2, 0.2];
        // the region is its quarter x < 0.8, y < 0.
        let g = grid();
        let states = vec![VoxelState::Free; g.len()];
        let objects = empty_objects();
        let lib = ModelLibrary::default();
        let scene = scene_of(&g, &states, &objects, &lib);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let everywhere = sample(&scene, ObjectId(7), &[], &BOX, &params(), &mut rng);
        assert!(everywhere.iter().any(|p| p.pose.position[0] > 0.85));
        let region = [0.6, -0.2, 0.8, 0.0];
        let p = PlacementParams {
            region: Some(region),
            ..params()
        };
        let out = sample(&scene, ObjectId(7), &[], &BOX, &p, &mut rng);
        assert!(!out.is_empty());
        for pl in &out {
            let kernel = Mask2::footprint(&BOX, pl.yaw, g.resolution, p.padding);
            for (di, dj) in offsets(&kernel) {
                let [x, y] = column_xy(
                    &g,
                    (pl.cell[0] as i64 + di) as u32,
                    (pl.cell[1] as i64 + dj) as u32,
                );
                assert!(x <= 0.8 && y <= 0.0, "{x}, {y} of {:?}", pl.cell);
            }
        }
    }

    #[test]
    fn tight_spots_come_after_padded_ones_and_only_when_those_are_few() {
        // A free 11 × 11 hole in a blocked workspace, and a free strip:
        // the box fits the hole only with the tight padding, the strip
        // with either.
        let g = grid();
        let mut states = vec![VoxelState::Unknown; g.len()];
        fill(&mut states, &g, [5, 5, 0], [16, 16, 20], VoxelState::Free);
        fill(&mut states, &g, [25, 0, 0], [40, 40, 20], VoxelState::Free);
        let objects = empty_objects();
        let lib = ModelLibrary::default();
        let scene = scene_of(&g, &states, &objects, &lib);
        let padded = PlacementParams {
            padding: 4,
            ..params()
        };
        let in_hole = |p: &Placement| p.cell[0] < 20;
        let run = |p: &PlacementParams| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
            sample(&scene, ObjectId(1), &[], &BOX, p, &mut rng)
        };
        let without = run(&padded);
        assert!(!without.is_empty() && !without.iter().any(in_hole));
        let with = run(&PlacementParams {
            tight_padding: Some(2),
            region: None,
            ..padded
        });
        let key = |p: &Placement| (p.cell, (p.yaw * 1e6).round() as i64);
        let padded_set: std::collections::HashSet<_> = without.iter().map(key).collect();
        assert!(with.len() > without.len(), "tight spots offered");
        assert!(
            with[..without.len()]
                .iter()
                .all(|p| padded_set.contains(&key(p))),
            "every padded spot first"
        );
        let tight = &with[without.len()..];
        assert!(tight.iter().all(|p| !padded_set.contains(&key(p))));
        assert!(tight.iter().any(in_hole), "the hole is offered");
        for p in tight {
            let kernel = Mask2::footprint(&BOX, p.yaw, g.resolution, 2);
            let blocked = VoxelMap::top_down_mask(&g, &states, &[]);
            assert!(offsets(&kernel).iter().all(|&(di, dj)| {
                !blocked.get_or(p.cell[0] as i64 + di, p.cell[1] as i64 + dj, true)
            }));
        }
        // Enough padded spots: no tight ones.
        let few = run(&PlacementParams {
            tight_padding: Some(2),
            region: None,
            max_candidates: 5,
            ..padded
        });
        assert_eq!(few.len(), 5);
        assert!(!few.iter().any(in_hole));
    }

    #[test]
    fn keep_clear_orders_nearby_candidates_last_and_drops_none() {
        let g = grid();
        let states = vec![VoxelState::Free; g.len()];
        let objects = empty_objects();
        let lib = ModelLibrary::default();
        let c = g.center([20, 20, 0]);
        let keep = [KeepClear::disc([c.x, c.y], 0.1)];
        let plain = scene_of(&g, &states, &objects, &lib);
        let guarded = PlacementScene {
            keep_clear: &keep,
            ..plain
        };
        let p = PlacementParams {
            temperature: 8.0,
            max_candidates: 1_000_000,
            ..params()
        };
        let run = |s: &PlacementScene<'_>| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            sample(s, ObjectId(1), &[], &BOX, &p, &mut rng)
        };
        let (a, b) = (run(&plain), run(&guarded));
        assert_eq!(a.len(), b.len());
        let near =
            |pl: &Placement| (pl.pose.position[0] - c.x).hypot(pl.pose.position[1] - c.y) < 0.1;
        let first_plain = a.iter().position(near).expect("near spots exist");
        assert!(
            !a[first_plain..].iter().all(near),
            "without it, near and far spots interleave"
        );
        let first_near = b.iter().position(near).expect("near spots are kept");
        assert!(
            b[first_near..].iter().all(near),
            "every far spot comes first"
        );
        let key = |v: &[Placement]| {
            let mut k: Vec<_> = v.iter().map(|p| (p.cell, (p.yaw * 1e6) as i64)).collect();
            k.sort();
            k
        };
        assert!(key(&a) == key(&b), "the same candidates");
    }

    #[test]
    fn spots_out_of_reach_come_after_all_others_and_none_is_dropped() {
        let g = grid();
        let states = vec![VoxelState::Free; g.len()];
        let objects = empty_objects();
        let lib = ModelLibrary::default();
        let c = g.center([20, 20, 0]);
        let scene = scene_of(&g, &states, &objects, &lib);
        let plain = PlacementParams {
            temperature: 8.0,
            max_candidates: 1_000_000,
            ..params()
        };
        // A ring of radii 0.05–0.15 around the grid's centre.
        let ringed = PlacementParams {
            reach: Some(([c.x, c.y], 0.05, 0.15)),
            ..plain
        };
        let run = |p: &PlacementParams| {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
            sample(&scene, ObjectId(1), &[], &BOX, p, &mut rng)
        };
        let (a, b) = (run(&plain), run(&ringed));
        assert_eq!(a.len(), b.len());
        let inside = |pl: &Placement| {
            let r = (pl.pose.position[0] - c.x).hypot(pl.pose.position[1] - c.y);
            (0.05..=0.15).contains(&r)
        };
        let n_in = b.iter().filter(|p| inside(p)).count();
        assert!(n_in > 0 && n_in < b.len());
        assert!(b[..n_in].iter().all(inside), "every reachable spot first");
        assert!(!a[..n_in].iter().all(inside), "without the ring they mix");
    }

    #[test]
    fn a_keep_clear_corridor_holds_the_points_near_its_segment() {
        let k = KeepClear {
            a: [1.0, 0.0],
            b: [0.6, 0.0],
            radius: 0.1,
        };
        assert!(k.contains(0.8, 0.05), "beside the middle");
        assert!(k.contains(1.05, 0.0) && k.contains(0.55, 0.0), "round ends");
        assert!(!k.contains(0.8, 0.11), "too far to the side");
        assert!(
            !k.contains(1.11, 0.0) && !k.contains(0.49, 0.0),
            "past the ends"
        );
        let d = KeepClear::disc([0.0, 0.0], 0.1);
        assert!(d.contains(0.07, 0.07) && !d.contains(0.08, 0.08));
    }

    #[test]
    fn blocked_workspace_yields_none() {
        let g = grid();
        let states = vec![VoxelState::Unknown; g.len()];
        let objects = empty_objects();
        let lib = ModelLibrary::default();
        let scene = scene_of(&g, &states, &objects, &lib);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert!(sample(&scene, ObjectId(1), &[], &BOX, &params(), &mut rng).is_empty());
        // A gap narrower than the padded footprint is not enough either.
        let mut states = vec![VoxelState::Occupied(ObjectId(2)); g.len()];
        fill(&mut states, &g, [0, 0, 0], [40, 5, 20], VoxelState::Free);
        let scene = PlacementScene {
            states: &states,
            ..scene
        };
        assert!(sample(&scene, ObjectId(1), &[], &BOX, &params(), &mut rng).is_empty());
    }

    #[test]
    fn shadow_cost_grows_away_from_camera_and_bias_prefers_low_cost() {
        let g = grid();
        let states = vec![VoxelState::Free; g.len()];
        let objects = empty_objects();
        let lib = ModelLibrary::default();
        let scene = scene_of(&g, &states, &objects, &lib);
        let p = PlacementParams {
            temperature: 0.0,
            yaw_steps: 1,
            ..params()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let out = sample(&scene, ObjectId(1), &[], &BOX, &p, &mut rng);
        let near = out.iter().find(|q| q.cell == [6, 20]).unwrap().shadow_cost;
        let far = out.iter().find(|q| q.cell == [20, 20]).unwrap().shadow_cost;
        assert!(far > near, "{near} {far}");
        assert!(shadow_length(0.1, 1.0, 0.5, 1.25, 1.0) - 0.2 < 1e-12);
        // Far-edge placements (whose shadow leaves the grid) are cheap: the best is cheaper than the median.
        let median = out[out.len() / 2].shadow_cost;
        assert!(out[0].shadow_cost < median);
        // With a temperature the order is a biased shuffle: mean cost of the
        // first ten is below the overall mean, and seeds change the order.
        let q = PlacementParams {
            temperature: 4.0,
            max_candidates: 10,
            ..p
        };
        let a = sample(
            &scene,
            ObjectId(1),
            &[],
            &BOX,
            &q,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(5),
        );
        let b = sample(
            &scene,
            ObjectId(1),
            &[],
            &BOX,
            &q,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(6),
        );
        assert_ne!(a, b);
        let mean_all = out.iter().map(|q| q.shadow_cost as f64).sum::<f64>() / out.len() as f64;
        let mean_a = a.iter().map(|q| q.shadow_cost as f64).sum::<f64>() / a.len() as f64;
        assert!(mean_a < mean_all, "{mean_a} {mean_all}");
        assert_eq!(a.len(), 10);
    }

    #[test]
    fn restacking_uses_supporting_tops_only_when_enabled() {
        let g = grid();
        let lib = ModelLibrary {
            models: vec![ObjectModel {
                id: ModelId(1),
                name: "slab".into(),
                shape: Shape::Box {
                    size: [0.1, 0.1, 0.04],
                },
                color: [0; 3],
            }],
        };
        let objects = PerceivedObjects {
            version: 1,
            frame_seq: 1,
            objects: vec![PerceivedObject {
                id: ObjectId(2),
                model: Some(ModelId(1)),
                pose: Pose::from_xyz_yaw([0.8, 0.0, 0.92], 0.0),
                confidence: 1.0,
                visible_fraction: 1.0,
                status: ObjectStatus::Recognised,
                points: vec![],
                last_seen_seq: 1,
            }],
            discovered: vec![],
        };
        // Everything unknown except the slab and the free space above it.
        let mut states = vec![VoxelState::Unknown; g.len()];
        fill(
            &mut states,
            &g,
            [15, 15, 0],
            [25, 25, 4],
            VoxelState::Occupied(ObjectId(2)),
        );
        fill(&mut states, &g, [10, 10, 4], [30, 30, 20], VoxelState::Free);
        let scene = scene_of(&g, &states, &objects, &lib);
        let small = Shape::Box {
            size: [0.03, 0.03, 0.05],
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert!(sample(&scene, ObjectId(1), &[], &small, &params(), &mut rng).is_empty());
        let p = PlacementParams {
            allow_restacking: true,
            ..params()
        };
        let out = sample(&scene, ObjectId(1), &[], &small, &p, &mut rng);
        assert!(!out.is_empty());
        for q in &out {
            assert_eq!(q.support, Some(ObjectId(2)));
            assert!((q.pose.position[2] - (0.94 + 0.025)).abs() < 1e-9);
            let iso = objects.objects[0].pose.to_isometry();
            let slab = lib.models[0].shape;
            for (di, dj) in offsets(&Mask2::footprint(&small, q.yaw, 0.01, 0)) {
                let [x, y] = column_xy(
                    &g,
                    (q.cell[0] as i64 + di) as u32,
                    (q.cell[1] as i64 + dj) as u32,
                );
                assert!(footprint_contains(&slab, &iso, x, y));
            }
        }
        // Never on a forbidden support.
        assert!(sample(&scene, ObjectId(1), &[ObjectId(2)], &small, &p, &mut rng).is_empty());
        // With table spots too, re-stacking comes after every one of them
        // when it is last (mixed in otherwise).
        let mut wider = states.clone();
        fill(&mut wider, &g, [30, 0, 0], [40, 40, 20], VoxelState::Free);
        let scene = PlacementScene {
            states: &wider,
            ..scene
        };
        let order = |restack_last: bool| -> Vec<bool> {
            let q = PlacementParams {
                restack_last,
                temperature: 8.0,
                ..p
            };
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
            sample(&scene, ObjectId(1), &[], &small, &q, &mut rng)
                .iter()
                .map(|c| c.support.is_some())
                .collect()
        };
        let last = order(true);
        let first_restack = last.iter().position(|&r| r).unwrap();
        assert!(
            first_restack > 0 && last[first_restack..].iter().all(|&r| r),
            "{last:?}"
        );
        let mixed = order(false);
        let first_table = mixed.iter().position(|&r| !r).unwrap();
        assert!(mixed[first_table..].iter().any(|&r| r), "{mixed:?}");
    }

    #[test]
    fn a_spot_whose_shadow_would_keep_unseen_space_hidden_costs_more() {
        // Camera at low x: shadows fall towards +x. Unseen space from
        // column 20 on (hidden by object 5): a box just in front of it
        // shadows it, which the paper's cost counts as free of charge.
        let g = grid();
        let mut states = vec![VoxelState::Free; g.len()];
        fill(
            &mut states,
            &g,
            [20, 0, 0],
            [40, 40, 20],
            VoxelState::Occluded {
                direct: ObjectId(5),
                set: 0,
            },
        );
        let scene = PlacementScene {
            grid: &g,
            states: &states,
            objects: &empty_objects(),
            library: &ModelLibrary::default(),
            camera: [0.3, 0.0, 1.25],
            keep_clear: &[],
        };
        // Spots right in front of the band (the padded box reaches x ± 4).
        let in_front = |unseen_weight: f64| {
            let p = PlacementParams {
                yaw_steps: 1,
                unseen_weight,
                ..params()
            };
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let out = sample(&scene, ObjectId(1), &[], &BOX, &p, &mut rng);
            out[..10]
                .iter()
                .filter(|c| (12..=15).contains(&c.cell[0]))
                .count()
        };
        assert!(
            in_front(0.0) > 0,
            "the paper's cost parks it in front of the band"
        );
        assert_eq!(in_front(2.0), 0, "counting the band, it goes elsewhere");
        // Its own shadow does not count as unseen: moving it reveals that.
        let own = unseen_columns(&g, &states, ObjectId(5));
        assert!(own.cells.iter().all(|&c| !c));
        assert!(unseen_columns(&g, &states, ObjectId(1)).get_or(21, 3, false));
    }

    #[test]
    fn packing_credits_blocked_cells_just_outside_the_padding() {
        let g = grid();
        let mut mask = Mask2::filled(g.dims[0], g.dims[1], false);
        for j in 0..g.dims[1] {
            mask.set(0, j, true);
        }
        let ring = ring_offsets(&BOX, 0.0, g.resolution, 2);
        assert!(!ring.is_empty());
        // The box (4 × 2 cells) padded by 2 spans x ± 4 cells: the ring is at ± 5.
        assert!(ring_blocked(&mask, &ring, [5, 20]) > 0);
        assert_eq!(ring_blocked(&mask, &ring, [6, 20]), 0);
        // Outside the grid counts as blocked (the workspace's edge).
        assert!(ring_blocked(&mask, &ring, [20, 3]) > 0);
        // With the credit, the best spot of an empty grid touches an edge.
        let states = vec![VoxelState::Free; g.len()];
        let scene = PlacementScene {
            grid: &g,
            states: &states,
            objects: &empty_objects(),
            library: &ModelLibrary::default(),
            camera: [0.8, 0.0, 3.0],
            keep_clear: &[],
        };
        let p = PlacementParams {
            yaw_steps: 1,
            compact_weight: 10.0,
            ..params()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let out = sample(&scene, ObjectId(1), &[], &BOX, &p, &mut rng);
        let fp = offsets(&Mask2::footprint(&BOX, 0.0, g.resolution, 2));
        let touches = |c: [u32; 2]| {
            fp.iter().any(|&(di, dj)| {
                let (i, j) = (c[0] as i64 + di, c[1] as i64 + dj);
                i == 0 || j == 0 || i == g.dims[0] as i64 - 1 || j == g.dims[1] as i64 - 1
            })
        };
        assert!(touches(out[0].cell), "{:?}", out[0].cell);
    }
}
