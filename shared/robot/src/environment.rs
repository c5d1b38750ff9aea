//! The obstacles a robot is checked against (independent of the project's
//! message types): static boxes, objects with ids, a voxel obstacle grid,
//! and an object held in the gripper.

use crate::distance_field::DistanceField;
use nalgebra::{Isometry3, Point3, Vector3};
use rummage_geom::{GridSpec, Pose, Shape, VoxelCounts};
use std::sync::Arc;

/// A static oriented box (table, shelf wall).
#[derive(Clone, Debug, PartialEq)]
pub struct WorkspaceBox {
    /// Pose of the box centre in the world.
    pub pose: Isometry3<f64>,
    /// Half side lengths (m).
    pub half_extents: Vector3<f64>,
}

impl WorkspaceBox {
    /// An axis-aligned box between `min` and `max`.
    pub fn aabb(min: [f64; 3], max: [f64; 3]) -> Self {
        let c = (Vector3::from(min) + Vector3::from(max)) * 0.5;
        WorkspaceBox {
            pose: Isometry3::translation(c.x, c.y, c.z),
            half_extents: (Vector3::from(max) - Vector3::from(min)).map(f64::abs) * 0.5,
        }
    }
}

/// An object at a pose, identified by `id`.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvObject {
    /// Caller's object id (reported in contacts).
    pub id: u32,
    /// The shape (z-up local frame, centred).
    pub shape: Shape,
    /// Pose of the shape's local frame in the world.
    pub pose: Isometry3<f64>,
}

impl EnvObject {
    /// An object from a project pose.
    pub fn new(id: u32, shape: Shape, pose: &Pose) -> Self {
        EnvObject {
            id,
            shape,
            pose: pose.to_isometry(),
        }
    }
}

/// An object held in the gripper: fixed to the tool frame, moving with it.
#[derive(Clone, Debug, PartialEq)]
pub struct HeldObject {
    /// The object's id (it should not also be in the environment's objects;
    /// an environment object with the same id is ignored).
    pub id: u32,
    /// Its shape.
    pub shape: Shape,
    /// Pose of the object's frame in the tool frame.
    pub tool_from_object: Isometry3<f64>,
}

/// Blocked voxels (occupied ∪ occluded ∪ unknown) with their distance field.
#[derive(Clone, Debug)]
pub struct VoxelObstacles {
    grid: GridSpec,
    blocked: Vec<bool>,
    /// Counts of blocked voxels: exact, or of a superset (see
    /// [`VoxelObstacles::subset_of`]); used only to skip empty regions.
    counts: Arc<VoxelCounts>,
    /// Distance field: exact, or of a superset; used only as a lower bound.
    field: Arc<DistanceField>,
    /// A group per voxel (what the voxel is attributed to), if given: see
    /// [`crate::CheckOptions::one_voxel_per_group`].
    groups: Option<Arc<Vec<u32>>>,
}

impl VoxelObstacles {
    /// Builds the obstacle grid and its distance field. Panics when
    /// `blocked.len() != grid.len()`.
    pub fn new(grid: GridSpec, blocked: Vec<bool>) -> Self {
        let field = Arc::new(DistanceField::compute(&grid, &blocked));
        let counts = Arc::new(VoxelCounts::new(&grid, &blocked));
        VoxelObstacles {
            grid,
            blocked,
            counts,
            field,
            groups: None,
        }
    }

    /// These obstacles with a group for every voxel (indexed like the
    /// grid). Panics when `groups.len()` is not the grid's voxel count.
    pub fn with_groups(mut self, groups: Arc<Vec<u32>>) -> Self {
        assert_eq!(groups.len(), self.blocked.len(), "one group per voxel");
        self.groups = Some(groups);
        self
    }

    /// The voxel groups, if given ([`VoxelObstacles::with_groups`]).
    pub fn groups(&self) -> Option<&[u32]> {
        self.groups.as_deref().map(|g| &g[..])
    }

    /// Obstacles `blocked` (on `superset`'s grid, with its voxel groups)
    /// that share `superset`'s distance field and counts when every voxel
    /// blocked here is blocked there: distances to fewer blocked voxels are only larger, so the
    /// field stays a lower bound and the counts an upper bound, and every
    /// answer (which the blocked flags decide) is the same as with fields
    /// of their own. Otherwise (or on another grid size) they get their own.
    pub fn subset_of(superset: &VoxelObstacles, blocked: Vec<bool>) -> Self {
        let within = blocked.len() == superset.blocked.len()
            && blocked
                .iter()
                .zip(&superset.blocked)
                .all(|(&b, &s)| s || !b);
        let groups = superset.groups.clone().filter(|g| g.len() == blocked.len());
        if !within {
            let mut own = VoxelObstacles::new(superset.grid, blocked);
            own.groups = groups;
            return own;
        }
        VoxelObstacles {
            grid: superset.grid,
            blocked,
            counts: superset.counts.clone(),
            field: superset.field.clone(),
            groups,
        }
    }

    /// Blocked voxels in the index box `[lo, hi)` (constant time): at least
    /// the true count (exactly it unless made by
    /// [`VoxelObstacles::subset_of`]), so 0 means none.
    pub fn count_in(&self, lo: [u32; 3], hi: [u32; 3]) -> u32 {
        self.counts.count(lo, hi)
    }

    /// The grid.
    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// The blocked flags.
    pub fn blocked(&self) -> &[bool] {
        &self.blocked
    }

    /// The distance field (a lower bound on the distances to these
    /// blocked voxels; see [`VoxelObstacles::subset_of`]).
    pub fn field(&self) -> &DistanceField {
        &self.field
    }

    /// The first blocked voxel whose cube intersects the sphere, if any.
    /// Uses the distance field to skip spheres far from every blocked voxel.
    pub fn sphere_hit(&self, c: &Point3<f64>, r: f64) -> Option<[u32; 3]> {
        let half_diag = self.grid.resolution * 0.5 * 3f64.sqrt();
        if self.field.lower_bound(c) - half_diag > r {
            return None;
        }
        let mut hit = None;
        self.scan_near(c, r, r * r, |ijk, _| {
            hit = Some(ijk);
            true
        });
        hit
    }

    /// Clearance of the sphere (`c`, `r`) to the blocked voxel cubes,
    /// capped at `reach`: the distance from the sphere's surface to the
    /// nearest blocked cube when that is below `reach`, else `reach`;
    /// 0 when the sphere touches one.
    pub fn sphere_clearance(&self, c: &Point3<f64>, r: f64, reach: f64) -> f64 {
        let half_diag = self.grid.resolution * 0.5 * 3f64.sqrt();
        if self.field.lower_bound(c) - half_diag - r >= reach {
            return reach;
        }
        let outer = r + reach;
        let mut best = outer * outer;
        let touch = r * r;
        self.scan_near(c, outer, best, |_, d2| {
            best = best.min(d2);
            best <= touch
        });
        if best <= touch {
            return 0.0;
        }
        if best >= outer * outer {
            // Nothing within reach.
            return reach;
        }
        (best.sqrt() - r).clamp(0.0, reach)
    }

    /// Visits, in index order (x fastest), the blocked voxels whose index
    /// box meets the cube of half side `reach` around `c` and whose cube is
    /// within squared distance `limit` of `c`, with that squared distance,
    /// until `visit` returns true. Rows and planes farther than `limit`
    /// are skipped whole.
    fn scan_near(
        &self,
        c: &Point3<f64>,
        reach: f64,
        limit: f64,
        mut visit: impl FnMut([u32; 3], f64) -> bool,
    ) {
        let g = &self.grid;
        let Some((lo, hi)) = g.index_range(
            [c.x - reach, c.y - reach, c.z - reach],
            [c.x + reach, c.y + reach, c.z + reach],
        ) else {
            return;
        };
        let half = g.resolution * 0.5;
        // Squared distance along one axis from `c` to the slab of index `i`.
        let axis = |a: usize, i: u32| {
            let centre = g.origin[a] + (i as f64 + 0.5) * g.resolution;
            let d = ((c[a] - centre).abs() - half).max(0.0);
            d * d
        };
        let (nx, ny) = (g.dims[0] as usize, g.dims[1] as usize);
        for k in lo[2]..hi[2] {
            let dz = axis(2, k);
            if dz > limit {
                continue;
            }
            for j in lo[1]..hi[1] {
                let dyz = dz + axis(1, j);
                if dyz > limit {
                    continue;
                }
                let row = nx * (j as usize + ny * k as usize);
                for i in lo[0]..hi[0] {
                    if !self.blocked[row + i as usize] {
                        continue;
                    }
                    let d2 = dyz + axis(0, i);
                    if d2 <= limit && visit([i, j, k], d2) {
                        return;
                    }
                }
            }
        }
    }
}

/// Everything a configuration is checked against.
#[derive(Clone, Debug, Default)]
pub struct Environment {
    /// Static boxes (reported by index).
    pub boxes: Vec<WorkspaceBox>,
    /// Objects (reported by id).
    pub objects: Vec<EnvObject>,
    /// Voxel obstacles, if any.
    pub voxels: Option<VoxelObstacles>,
}

impl Environment {
    /// An empty environment.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a static box; returns its index.
    pub fn add_box(&mut self, b: WorkspaceBox) -> usize {
        self.boxes.push(b);
        self.boxes.len() - 1
    }

    /// Adds an object.
    pub fn add_object(&mut self, o: EnvObject) {
        self.objects.push(o);
    }

    /// Sets the voxel obstacles (computes the distance field).
    pub fn set_voxels(&mut self, grid: GridSpec, blocked: Vec<bool>) {
        self.voxels = Some(VoxelObstacles::new(grid, blocked));
    }
}

/// Distance from a point (in the box frame) to a box of half extents `h`.
#[inline]
pub(crate) fn box_distance(local: &Point3<f64>, h: &Vector3<f64>) -> f64 {
    let d = Vector3::new(
        (local.x.abs() - h.x).max(0.0),
        (local.y.abs() - h.y).max(0.0),
        (local.z.abs() - h.z).max(0.0),
    );
    d.norm()
}

/// Distance from a local point to a project shape (0 inside).
#[inline]
pub(crate) fn shape_distance(shape: &Shape, local: &Point3<f64>) -> f64 {
    match *shape {
        Shape::Box { size } => box_distance(local, &(Vector3::from(size) * 0.5)),
        Shape::Cylinder { radius, height } => {
            let dr = ((local.x * local.x + local.y * local.y).sqrt() - radius).max(0.0);
            let dz = (local.z.abs() - height * 0.5).max(0.0);
            (dr * dr + dz * dz).sqrt()
        }
    }
}

/// The project shape as a link shape (for sphere covers and parry).
pub(crate) fn shape_as_link_shape(shape: &Shape) -> crate::geometry::LinkShape {
    match *shape {
        Shape::Box { size } => crate::geometry::LinkShape::Box {
            half_extents: Vector3::from(size) * 0.5,
        },
        Shape::Cylinder { radius, height } => crate::geometry::LinkShape::Cylinder {
            radius,
            half_length: height * 0.5,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// Squared distance from `c` to the cube of voxel `ijk`.
    fn cube_d2(g: &GridSpec, ijk: [u32; 3], c: &Point3<f64>) -> f64 {
        let half = g.resolution * 0.5;
        (c - g.center(ijk))
            .map(|v| (v.abs() - half).max(0.0))
            .norm_squared()
    }

    #[test]
    fn sphere_queries_match_a_brute_force_scan_of_every_voxel() {
        let grid = GridSpec {
            origin: [-0.05, 0.1, 0.0],
            resolution: 0.01,
            dims: [17, 11, 9],
        };
        let mut rng = SplitMix64::new(7);
        let blocked: Vec<bool> = (0..grid.len()).map(|_| rng.next_f64() < 0.04).collect();
        let v = VoxelObstacles::new(grid, blocked.clone());
        let all: Vec<[u32; 3]> = (0..grid.len())
            .filter(|&i| blocked[i])
            .map(|i| grid.ijk(i))
            .collect();
        let (mut hits, mut misses, mut partial) = (0, 0, 0);
        for _ in 0..3000 {
            let c = Point3::new(
                -0.08 + 0.24 * rng.next_f64(),
                0.07 + 0.17 * rng.next_f64(),
                -0.03 + 0.15 * rng.next_f64(),
            );
            let r = 0.002 + 0.03 * rng.next_f64();
            let reach = 0.01;
            // The first blocked voxel in index order (z, then y, then x).
            let first = all.iter().find(|&&ijk| cube_d2(&grid, ijk, &c) <= r * r);
            assert_eq!(v.sphere_hit(&c, r), first.copied(), "{c} {r}");
            let nearest = all
                .iter()
                .map(|&ijk| cube_d2(&grid, ijk, &c).sqrt())
                .fold(f64::INFINITY, f64::min);
            let want = (nearest - r).clamp(0.0, reach);
            let got = v.sphere_clearance(&c, r, reach);
            assert!((got - want).abs() < 1e-12, "{c} {r}: {got} vs {want}");
            if got == 0.0 {
                hits += 1;
            } else if got == reach {
                misses += 1;
            } else {
                partial += 1;
            }
        }
        // The samples exercise touching, near and far spheres.
        assert!(
            hits > 100 && misses > 100 && partial > 100,
            "{hits} {misses} {partial}"
        );
    }

    #[test]
    fn a_subset_shares_the_field_and_answers_as_with_its_own() {
        let grid = GridSpec {
            origin: [0.0, 0.0, 0.0],
            resolution: 0.01,
            dims: [16, 12, 10],
        };
        let mut rng = SplitMix64::new(5);
        let full: Vec<bool> = (0..grid.len()).map(|_| rng.next_f64() < 0.05).collect();
        let sup = VoxelObstacles::new(grid, full.clone());
        // Clear a block of voxels (a shell taken out).
        let sub_blocked: Vec<bool> = (0..grid.len())
            .map(|i| full[i] && !(grid.ijk(i)[0] < 8 && grid.ijk(i)[2] < 5))
            .collect();
        let sub = VoxelObstacles::subset_of(&sup, sub_blocked.clone());
        let own = VoxelObstacles::new(grid, sub_blocked);
        assert!(Arc::ptr_eq(&sub.field, &sup.field));
        for _ in 0..2000 {
            let c = Point3::new(
                rng.uniform(-0.02, 0.18),
                rng.uniform(-0.02, 0.14),
                rng.uniform(-0.02, 0.12),
            );
            let r = rng.uniform(0.002, 0.03);
            assert_eq!(sub.sphere_hit(&c, r), own.sphere_hit(&c, r));
            assert_eq!(
                sub.sphere_clearance(&c, r, 0.01),
                own.sphere_clearance(&c, r, 0.01)
            );
            assert!(sub.field().lower_bound(&c) <= own.field().lower_bound(&c) + 1e-9);
        }
        // Not a subset: its own field.
        let more: Vec<bool> = full.iter().map(|b| !b).collect();
        let other = VoxelObstacles::subset_of(&sup, more);
        assert!(!Arc::ptr_eq(&other.field, &sup.field));
    }
}
