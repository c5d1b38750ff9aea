//! The occlusion map's state and its update from labelled frames.

use crate::config::MappingConfig;
use crate::error::MappingError;
use crate::observe::{observe, PreparedImage, VoxelObs, CLASS_OTHER, CLASS_WORKSPACE, MAX_SLOTS};
use crate::occupancy::{point_voxels, shape_voxels};
use crate::projection::SampleProjections;
use crate::volumes::{stacks, Extent};
use rummage_geom::{GridSpec, Pose};
use rummage_msgs::map::{MapSummary, ObjectVolumes, StackVolume, VoxelMap, VoxelState};
use rummage_msgs::objects::{LabelledFrame, ModelLibrary, ObjectStatus, PerceivedObject};
use rummage_msgs::sensor::{LABEL_OBJECT_BASE, LABEL_WORKSPACE};
use rummage_msgs::{ModelId, ObjectId};
use std::collections::HashMap;
use std::time::Instant;

const NO_SLOT: u8 = u8::MAX;

/// Persistent evidence of one voxel (occupancy is overlaid from the belief).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Cell {
    /// Never observed (or forgotten).
    Unknown,
    /// Seen free since the last object was placed here.
    Free,
    /// Hidden by the objects in `mask`, directly by `direct`.
    Occluded { direct: u8, mask: u128 },
}

/// What the map remembers of an object of the belief.
#[derive(Clone, Debug)]
struct Known {
    slot: u8,
    model: Option<ModelId>,
    pose: Pose,
    centroid: [f64; 3],
}

/// Figures of one update.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UpdateStats {
    /// Wall time of the whole update (ms).
    pub total_ms: f64,
    /// Of which: observing the frame (ms).
    pub observe_ms: f64,
    /// Whether the sample projections had to be (re)computed.
    pub reprojected: bool,
    /// Objects forgotten because they moved or left the belief.
    pub forgotten: usize,
    /// Pixels labelled with objects absent from the belief (ignored).
    pub unknown_label_pixels: usize,
}

/// The occlusion voxel map.
#[derive(Clone, Debug)]
pub struct OcclusionMap {
    config: MappingConfig,
    grid: GridSpec,
    library: ModelLibrary,
    proj: Option<SampleProjections>,
    cells: Vec<Cell>,
    occupied: Vec<u8>,
    known: HashMap<ObjectId, Known>,
    slot_ids: Vec<Option<ObjectId>>,
    objects: Vec<PerceivedObject>,
    version: u64,
    frame_seq: u64,
    objects_version: u64,
    camera_eye: Option<[f64; 3]>,
}

fn centroid(o: &PerceivedObject) -> [f64; 3] {
    if o.status == ObjectStatus::Recognised || o.points.is_empty() {
        return o.pose.position;
    }
    let mut c = [0.0; 3];
    for p in &o.points {
        for a in 0..3 {
            c[a] += p[a] as f64;
        }
    }
    c.map(|v| v / o.points.len() as f64)
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let r = a.rem_euclid(t);
    if r > std::f64::consts::PI {
        r - t
    } else {
        r
    }
}

impl OcclusionMap {
    /// An empty map (every voxel unknown) over the configured workspace.
    pub fn new(config: MappingConfig, library: ModelLibrary) -> Result<Self, MappingError> {
        if !(config.surface_tolerance.is_finite() && config.surface_tolerance >= 0.0) {
            return Err(MappingError::Config {
                field: "surface_tolerance",
                reason: format!(
                    "must be a finite length ≥ 0, got {}",
                    config.surface_tolerance
                ),
            });
        }
        let grid = GridSpec::covering(
            config.workspace_min,
            config.workspace_max,
            config.resolution,
        )?;
        let n = grid.len();
        Ok(OcclusionMap {
            config,
            grid,
            library,
            proj: None,
            cells: vec![Cell::Unknown; n],
            occupied: vec![NO_SLOT; n],
            known: HashMap::new(),
            slot_ids: vec![None; MAX_SLOTS],
            objects: Vec::new(),
            version: 0,
            frame_seq: 0,
            objects_version: 0,
            camera_eye: None,
        })
    }

    /// The grid geometry.
    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// The configuration.
    pub fn config(&self) -> &MappingConfig {
        &self.config
    }

    /// Replaces the model library (objects are re-filled on the next update).
    pub fn set_library(&mut self, library: ModelLibrary) {
        self.library = library;
    }

    /// Number of updates so far.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// The objects of the belief last incorporated.
    pub fn objects(&self) -> &[PerceivedObject] {
        &self.objects
    }

    fn forget(&mut self, slot: u8) {
        let bit = 1u128 << slot;
        for c in &mut self.cells {
            if let Cell::Occluded { direct, mask } = *c {
                if mask & bit != 0 {
                    let m = mask & !bit;
                    *c = if m == 0 {
                        Cell::Unknown
                    } else if direct == slot {
                        Cell::Occluded {
                            direct: m.trailing_zeros() as u8,
                            mask: m,
                        }
                    } else {
                        Cell::Occluded { direct, mask: m }
                    };
                }
            }
        }
        self.slot_ids[slot as usize] = None;
    }

    fn moved(&self, k: &Known, o: &PerceivedObject) -> bool {
        let c = centroid(o);
        let d = ((0..3).map(|a| (c[a] - k.centroid[a]).powi(2)).sum::<f64>()).sqrt();
        let recognised = o.status == ObjectStatus::Recognised;
        let yaw = recognised && wrap(o.pose.yaw() - k.pose.yaw()).abs() > self.config.moved_yaw;
        k.model != o.model || d > self.config.moved_distance || yaw
    }

    /// Brings the object slots in line with the belief; returns how many
    /// objects were forgotten (moved or dropped).
    fn sync_objects(&mut self, objects: &[PerceivedObject]) -> Result<usize, MappingError> {
        let mut forgotten = 0;
        let ids: HashMap<ObjectId, &PerceivedObject> = objects.iter().map(|o| (o.id, o)).collect();
        let stale: Vec<ObjectId> = self
            .known
            .iter()
            .filter(|(id, k)| ids.get(id).is_none_or(|o| self.moved(k, o)))
            .map(|(id, _)| *id)
            .collect();
        for id in stale {
            if let Some(k) = self.known.remove(&id) {
                self.forget(k.slot);
                forgotten += 1;
            }
        }
        for o in objects {
            let c = centroid(o);
            if let Some(k) = self.known.get_mut(&o.id) {
                // Small corrections of the estimate keep the occlusion evidence.
                k.pose = o.pose;
                k.centroid = c;
                continue;
            }
            let Some(slot) = self.slot_ids.iter().position(|s| s.is_none()) else {
                return Err(MappingError::TooManyObjects {
                    got: objects.len(),
                    max: MAX_SLOTS,
                });
            };
            self.slot_ids[slot] = Some(o.id);
            self.known.insert(
                o.id,
                Known {
                    slot: slot as u8,
                    model: o.model,
                    pose: o.pose,
                    centroid: c,
                },
            );
        }
        Ok(forgotten)
    }

    fn fill_occupancy(&mut self, objects: &[PerceivedObject]) {
        self.occupied.fill(NO_SLOT);
        for o in objects {
            let slot = self.known[&o.id].slot;
            let shape = match (o.status, o.model.and_then(|m| self.library.get(m))) {
                (ObjectStatus::Recognised, Some(m)) => Some(m.shape),
                _ => None,
            };
            let voxels = match shape {
                Some(s) => shape_voxels(&self.grid, &s, &o.pose),
                None => point_voxels(&self.grid, &o.points),
            };
            for v in voxels {
                if self.occupied[v] == NO_SLOT {
                    self.occupied[v] = slot;
                }
            }
        }
    }

    fn prepare(&self, lf: &LabelledFrame) -> (PreparedImage, usize) {
        let f = &lf.frame;
        let n = f.intrinsics.pixel_count();
        let mut unknown = 0;
        let depth = (0..n)
            .map(|i| f.depth.metres(i).unwrap_or(f32::NAN))
            .collect();
        let class = lf
            .labels
            .iter()
            .map(|&l| {
                if l >= LABEL_OBJECT_BASE {
                    match self.known.get(&ObjectId(l - LABEL_OBJECT_BASE)) {
                        Some(k) => k.slot,
                        None => {
                            unknown += 1;
                            CLASS_OTHER
                        }
                    }
                } else if l == LABEL_WORKSPACE {
                    CLASS_WORKSPACE
                } else {
                    CLASS_OTHER
                }
            })
            .collect();
        (
            PreparedImage::new(depth, class, f.intrinsics.width as usize),
            unknown,
        )
    }

    /// Incorporates one labelled frame and the belief it carries.
    pub fn update(&mut self, lf: &LabelledFrame) -> Result<UpdateStats, MappingError> {
        let t0 = Instant::now();
        lf.frame.validate()?;
        let n = lf.frame.intrinsics.pixel_count();
        if lf.labels.len() != n {
            return Err(MappingError::LabelCount {
                got: lf.labels.len(),
                expected: n,
            });
        }
        let objects = &lf.objects.objects;
        let forgotten = self.sync_objects(objects)?;
        self.fill_occupancy(objects);
        let (img, unknown_label_pixels) = self.prepare(lf);
        let f = &lf.frame;
        let reprojected = !self
            .proj
            .as_ref()
            .is_some_and(|p| p.matches(&self.grid, &f.intrinsics, &f.camera_pose));
        if reprojected {
            self.proj = Some(SampleProjections::new(
                &self.grid,
                &f.intrinsics,
                &f.camera_pose,
            ));
        }
        let t1 = Instant::now();
        let proj = self.proj.as_ref().expect("projections just computed");
        let obs = observe(
            &self.grid,
            proj,
            &img,
            self.config.surface_tolerance,
            self.config.support_tolerance,
            self.config.invalid_depth_range,
            self.config.parallel,
        );
        let observe_ms = t1.elapsed().as_secs_f64() * 1e3;
        for ((cell, o), &occ) in self.cells.iter_mut().zip(&obs).zip(&self.occupied) {
            if occ != NO_SLOT && *cell == Cell::Free {
                // An object stands here now: earlier free evidence is void.
                *cell = Cell::Unknown;
            }
            *cell = match (*cell, *o) {
                (c, VoxelObs::NoInfo) => c,
                (_, VoxelObs::Free) => Cell::Free,
                (Cell::Free, VoxelObs::Occluded { .. }) => Cell::Free,
                (Cell::Unknown, VoxelObs::Occluded { direct, mask }) => {
                    Cell::Occluded { direct, mask }
                }
                (Cell::Occluded { mask: m0, .. }, VoxelObs::Occluded { direct, mask }) => {
                    Cell::Occluded {
                        direct,
                        mask: m0 | mask,
                    }
                }
            };
        }
        self.objects = objects.clone();
        self.version += 1;
        self.frame_seq = f.seq;
        self.camera_eye = Some(f.camera_pose.position);
        self.objects_version = lf.objects.version;
        Ok(UpdateStats {
            total_ms: t0.elapsed().as_secs_f64() * 1e3,
            observe_ms,
            reprojected,
            forgotten,
            unknown_label_pixels,
        })
    }

    fn id_of(&self, slot: u8) -> ObjectId {
        self.slot_ids[slot as usize].unwrap_or(ObjectId(u32::MAX))
    }

    fn mask_ids(&self, mask: u128) -> Vec<ObjectId> {
        let mut ids: Vec<ObjectId> = (0..MAX_SLOTS as u8)
            .filter(|&s| mask & (1u128 << s) != 0)
            .map(|s| self.id_of(s))
            .collect();
        ids.sort();
        ids
    }

    /// The state of every voxel (linear order) and the occluder sets they index.
    pub fn states(&self) -> (Vec<VoxelState>, Vec<Vec<ObjectId>>) {
        let mut sets: Vec<Vec<ObjectId>> = Vec::new();
        let mut index: HashMap<u128, u32> = HashMap::new();
        let states = self
            .cells
            .iter()
            .zip(&self.occupied)
            .map(|(c, &occ)| {
                if occ != NO_SLOT {
                    return VoxelState::Occupied(self.id_of(occ));
                }
                match *c {
                    Cell::Unknown => VoxelState::Unknown,
                    Cell::Free => VoxelState::Free,
                    Cell::Occluded { direct, mask } => {
                        let set = *index.entry(mask).or_insert_with(|| {
                            sets.push(self.mask_ids(mask));
                            sets.len() as u32 - 1
                        });
                        VoxelState::Occluded {
                            direct: self.id_of(direct),
                            set,
                        }
                    }
                }
            })
            .collect();
        (states, sets)
    }

    /// The state of one voxel (`None` outside the grid).
    pub fn state_at(&self, idx: usize) -> Option<VoxelState> {
        let occ = *self.occupied.get(idx)?;
        if occ != NO_SLOT {
            return Some(VoxelState::Occupied(self.id_of(occ)));
        }
        Some(match self.cells[idx] {
            Cell::Unknown => VoxelState::Unknown,
            Cell::Free => VoxelState::Free,
            Cell::Occluded { direct, .. } => VoxelState::Occluded {
                direct: self.id_of(direct),
                set: 0,
            },
        })
    }

    /// The occluders of one voxel (empty unless occluded).
    pub fn occluders_at(&self, idx: usize) -> Vec<ObjectId> {
        match (self.cells.get(idx), self.occupied.get(idx)) {
            (Some(Cell::Occluded { mask, .. }), Some(&NO_SLOT)) => self.mask_ids(*mask),
            _ => Vec::new(),
        }
    }

    /// Per-object voxel counts: occupied, occluded (O_i), directly occluded (Õ_i),
    /// in the order of the belief.
    pub fn volumes(&self) -> Vec<ObjectVolumes> {
        let mut occ = [0u32; MAX_SLOTS];
        let mut hid = [0u32; MAX_SLOTS];
        let mut dir = [0u32; MAX_SLOTS];
        for (c, &o) in self.cells.iter().zip(&self.occupied) {
            if o != NO_SLOT {
                occ[o as usize] += 1;
            } else if let Cell::Occluded { direct, mask } = *c {
                dir[direct as usize] += 1;
                let mut m = mask;
                while m != 0 {
                    let s = m.trailing_zeros() as usize;
                    hid[s] += 1;
                    m &= m - 1;
                }
            }
        }
        self.objects
            .iter()
            .filter_map(|o| self.known.get(&o.id).map(|k| (o.id, k.slot as usize)))
            .map(|(object, s)| ObjectVolumes {
                object,
                occupied: occ[s],
                occluded: hid[s],
                direct: dir[s],
            })
            .collect()
    }

    /// Stacks (an object resting on the table and everything above it) with
    /// the direct occlusion volume of each: the "hidden by" weights.
    pub fn stacks(&self, volumes: &[ObjectVolumes]) -> Vec<StackVolume> {
        let extents: Vec<Extent> = self
            .objects
            .iter()
            .filter_map(|o| Extent::of(o, &self.library))
            .collect();
        let gap = self.config.contact_gap + self.config.stack_slack;
        stacks(&extents, self.config.table_z, gap)
            .into_iter()
            .map(|(base, members)| {
                let direct = members
                    .iter()
                    .filter_map(|m| volumes.iter().find(|v| v.object == *m))
                    .map(|v| v.direct)
                    .sum();
                StackVolume {
                    base,
                    members,
                    direct,
                }
            })
            .collect()
    }

    /// The map as a message (run-length encoded).
    pub fn to_message(&self) -> VoxelMap {
        let (states, occluder_sets) = self.states();
        let volumes = self.volumes();
        let stacks = self.stacks(&volumes);
        VoxelMap {
            version: self.version,
            frame_seq: self.frame_seq,
            objects_version: self.objects_version,
            grid: self.grid,
            runs: VoxelMap::encode_runs(&states),
            occluder_sets,
            volumes,
            stacks,
            camera_eye: self.camera_eye,
        }
    }

    /// A summary of `map` (as produced by [`Self::to_message`]), with its encoded size.
    pub fn summary(map: &VoxelMap) -> MapSummary {
        let (mut free, mut occupied, mut occluded, mut unknown) = (0, 0, 0, 0);
        for r in &map.runs {
            let n = r.len as u64;
            match r.state {
                VoxelState::Free => free += n,
                VoxelState::Occupied(_) => occupied += n,
                VoxelState::Occluded { .. } => occluded += n,
                VoxelState::Unknown => unknown += n,
            }
        }
        let encoded_bytes = rummage_msgs::codec::encode(map)
            .map(|b| b.len() as u64)
            .unwrap_or(0);
        MapSummary {
            version: map.version,
            frame_seq: map.frame_seq,
            grid: map.grid,
            free,
            occupied,
            occluded,
            unknown,
            volumes: map.volumes.clone(),
            stacks: map.stacks.clone(),
            encoded_bytes,
        }
    }
}
