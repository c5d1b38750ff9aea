//! A small discrete world with full knowledge, for the completeness oracle.
//!
//! The world is the paper's table workspace (x ∈ [0.67, 1.07] m, y ∈
//! [−0.35, 0.35] m, table top at z = 0.90 m) cut into a coarse placement
//! grid of [`ROWS`] × [`COLS`] **spots** (13.3 cm along x, 11.7 cm along
//! y). Row 0 is nearest the robot and the camera, which stands in front at
//! [`CAMERA`] and looks along +x and down. Every object is an upright box
//! of one of a few [`Kind`]s, at yaw 0, centred on a spot, either on the
//! table (level 0) or resting on the object below it in the same spot
//! (level 1). Some spots may be **blind**: the camera never sees them (the
//! map reports them unknown), so nothing may be placed there and no arm may
//! pass through them.
//!
//! [`GridWorld`] implements [`Cell`] over this state, and
//! [`crate::oracle`] searches the very same rules, so where an object is
//! placed matters in both in the same way.
//!
//! # Rules
//!
//! **Heights.** A stack's top is the sum of its members' heights; an
//! object's bottom is the top of what it rests on (0 on the table).
//!
//! **Shadows.** The stack on spot (row `i`, column `j`), with top `h` above
//! the table and back face at `x_b`, casts the shadow of a point camera at
//! height `H` above the table: length `L = h·d / (H − h)` along +x, `d`
//! the horizontal distance from the camera to `x_b`. It **shadows** the
//! spots `(i + k, j)` behind it whose nominal front face (centre − 2 cm)
//! lies within `x_b + L` (k = 1, 2, …; consecutive). In the voxel map the
//! shadow is a prism: y within the stack's widest member ± 5 mm, x from
//! `x_b` to 3.5 cm past the centre of the last shadowed spot (3.5 cm
//! past `x_b` if it shadows none), z from the table to `h`; its voxels are
//! occluded. Perspective lengthens shadows with distance from the camera:
//! a 7 cm cube shadows one spot from row 0, a 6 cm target none from row 0
//! and one from row 1, a 15 cm wall two from row 0.
//!
//! **Visibility.** An object is **hidden** when a spot shadow covers its
//! spot and the shadowing stack's top is higher than the object's top;
//! otherwise it is visible, and every visible object is discovered at the
//! next sense (perception remembers discovered objects, also when they are
//! hidden again later). Undiscovered objects are reported as occluded
//! voxels, never as free ones; a held object is out of the scene (it
//! neither occludes nor is occluded).
//!
//! **Grasps.** The arm reaches an object through one of three approach
//! spots: front (row − 1, same column), left (column − 1) and right
//! (column + 1), four grasps each. An approach spot outside the grid is
//! always clear. An approach is **blocked by objects** when the stack on
//! that spot has members whose top is above the object's bottom (those
//! members are the blockers), and **blocked by the environment** when the
//! spot is blind or lies in a shadow whose top is above the object's bottom
//! (the arm never moves through unseen space). An object is **pickable**
//! when nothing rests on it, its kind is graspable ([`Kind::Crate`] is too
//! wide for the gripper) and at least one approach is clear. Pickability is
//! a property of the true state; the planner can only act on discovered
//! objects.
//!
//! **Placements.** A spot is a legal destination for the picked object
//! when it is inside the grid, not blind, holds no object, and no shadow
//! covers it — all judged with the picked object out of the scene. There
//! is no re-stacking: objects are only put on the table, or back exactly
//! where they were picked from (MoveOrPlaceback's put-back, which for a
//! stacked object returns it onto its support). The world accepts a place
//! candidate when its pose is a table pose whose centre lies in a legal
//! spot and whose footprint overlaps nothing but free voxels of the last
//! sensed map and no object, or when it is the put-back pose; the object
//! then lands at the spot's centre, yaw 0 (**snapping**). Any other
//! candidate is refused, so the pipeline moves on to its next candidate.
//!
//! # Why the oracle's verdicts hold for the pipeline
//!
//! The pipeline samples placements on the 1 cm voxel map, with footprints
//! padded by 4 voxels (the default). A candidate's padded footprint is at
//! least ±6 cm around its centre, so when its centre lies in a spot that
//! holds an object, is blind (the unknown region is the spot shrunk by
//! 3 cm) or is shadowed (the shadow prism runs through the spot's middle),
//! the footprint overlaps blocked voxels and the candidate is never
//! proposed; the world also refuses such candidates itself. Conversely,
//! every legal spot leaves room for a padded footprint at yaw 0 centred
//! within a few voxels of the spot's centre, so the sampler can reach every
//! legal spot (the test `every_legal_spot_admits_a_pipeline_placement`
//! checks this on generated states). So the pipeline's moves, snapped,
//! are exactly "pick a discovered pickable object, put it on a legal spot
//! or back". The oracle searches that action set, plus discovery of what
//! the picked object hid while it is lifted (the pipeline only gains that
//! through MoveOrPlaceback), so its knowledge and its moves are a superset
//! of the pipeline's: an oracle "unsolvable" binds the pipeline, and the
//! oracle's minimum is a lower bound of any pipeline's action count.

use crate::cell::{CameraModel, Cell, CellError, Observation};
use rummage_geom::{CameraIntrinsics, GridSpec, Pose, Shape};
use rummage_msgs::map::{StackVolume, VoxelMap, VoxelState};
use rummage_msgs::motion::{
    BlockCount, GraspReport, PlanFailure, PlanGoal, PlanOutcome, PlanReply, PlanRequest,
    PlanSuccess,
};
use rummage_msgs::objects::{
    ModelLibrary, ObjectModel, ObjectStatus, PerceivedObject, PerceivedObjects, TARGET_MODEL_NAME,
};
use rummage_msgs::robot::{
    ExecuteOutcome, ExecuteReply, ExecuteRequest, GripperAction, GripperEvent, JointState,
    JointTrajectory, TrajectoryPoint,
};
use rummage_msgs::{ModelId, ObjectId};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Rows of the placement grid along x (row 0 nearest the camera).
pub const ROWS: usize = 3;
/// Columns of the placement grid along y (column 0 at y = −0.35 m).
pub const COLS: usize = 6;
/// Spots of the grid.
pub const SPOTS: usize = ROWS * COLS;
/// Most objects an instance may hold.
pub const MAX_OBJECTS: usize = 8;
/// Workspace extent along x (m).
pub const X_RANGE: [f64; 2] = [0.67, 1.07];
/// Workspace extent along y (m).
pub const Y_RANGE: [f64; 2] = [-0.35, 0.35];
/// Table top (m).
pub const TABLE_Z: f64 = 0.90;
/// Top of the mapped volume (m).
pub const MAP_TOP_Z: f64 = 1.10;
/// Camera position (m): in front of the workspace, above the table.
pub const CAMERA: [f64; 3] = [0.33, 0.0, 1.25];
/// Half depth of a nominal object when testing whether a shadow reaches a
/// spot (m).
const NOMINAL_HALF: f64 = 0.02;
/// How far past the centre of the last shadowed spot a shadow prism runs (m).
const SHADOW_TAIL: f64 = 0.035;
/// Widening of a shadow prism on each side in y (m).
const BAND_MARGIN: f64 = 0.005;
/// Inset of a blind spot's unknown region from the spot's edges (m).
const BLIND_INSET: f64 = 0.03;
/// Grasps per approach direction.
const GRASPS_PER_APPROACH: u32 = 4;
/// Height comparisons tolerance (m).
const EPS: f64 = 1e-6;
/// Encoding of "not on the table" in a [`Layout`].
const OFF: u8 = u8::MAX;

/// Spot size along x (m).
pub fn spot_dx() -> f64 {
    (X_RANGE[1] - X_RANGE[0]) / ROWS as f64
}

/// Spot size along y (m).
pub fn spot_dy() -> f64 {
    (Y_RANGE[1] - Y_RANGE[0]) / COLS as f64
}

/// A spot of the placement grid, `row * COLS + col`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Spot(pub u8);

impl Spot {
    /// The spot at `row`, `col` (both must be inside the grid).
    pub fn new(row: usize, col: usize) -> Spot {
        debug_assert!(row < ROWS && col < COLS);
        Spot((row * COLS + col) as u8)
    }

    /// The spot at `row`, `col`, or `None` outside the grid.
    pub fn at(row: i64, col: i64) -> Option<Spot> {
        (row >= 0 && col >= 0 && (row as usize) < ROWS && (col as usize) < COLS)
            .then(|| Spot::new(row as usize, col as usize))
    }

    /// Its row (along x).
    pub fn row(self) -> usize {
        self.0 as usize / COLS
    }

    /// Its column (along y).
    pub fn col(self) -> usize {
        self.0 as usize % COLS
    }

    /// World xy of its centre.
    pub fn centre(self) -> [f64; 2] {
        [
            X_RANGE[0] + (self.row() as f64 + 0.5) * spot_dx(),
            Y_RANGE[0] + (self.col() as f64 + 0.5) * spot_dy(),
        ]
    }

    /// The spot whose area contains world `(x, y)`, `None` outside the grid.
    pub fn containing(x: f64, y: f64) -> Option<Spot> {
        let r = ((x - X_RANGE[0]) / spot_dx()).floor();
        let c = ((y - Y_RANGE[0]) / spot_dy()).floor();
        if !(r.is_finite() && c.is_finite()) {
            return None;
        }
        Spot::at(r as i64, c as i64)
    }

    /// The approach spot in direction `a`, `None` when outside the grid.
    pub fn approach(self, a: Approach) -> Option<Spot> {
        let (r, c) = (self.row() as i64, self.col() as i64);
        match a {
            Approach::Front => Spot::at(r - 1, c),
            Approach::Left => Spot::at(r, c - 1),
            Approach::Right => Spot::at(r, c + 1),
        }
    }

    /// Every spot, in index order.
    pub fn all() -> impl Iterator<Item = Spot> {
        (0..SPOTS as u8).map(Spot)
    }
}

/// A direction the arm approaches an object from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Approach {
    /// From the robot's side (−x), through the spot in front.
    Front,
    /// From −y, through the spot on the left.
    Left,
    /// From +y, through the spot on the right.
    Right,
}

impl Approach {
    /// All three approaches.
    pub const ALL: [Approach; 3] = [Approach::Front, Approach::Left, Approach::Right];
}

/// The object kinds (all upright boxes).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// The target: 3 × 3 × 6 cm.
    Target,
    /// A cube-like box: 4 × 4 × 7 cm.
    Cube,
    /// A thin tall box: 3 × 4 × 15 cm (narrow enough to fit one spot).
    Wall,
    /// A box stacked on top of another object: 3.5 × 3.5 × 5 cm.
    Block,
    /// A box too wide for the gripper (never pickable): 6 × 6 × 10 cm.
    Crate,
}

impl Kind {
    /// Every kind, in model-id order.
    pub const ALL: [Kind; 5] = [
        Kind::Target,
        Kind::Cube,
        Kind::Wall,
        Kind::Block,
        Kind::Crate,
    ];

    /// Full box size `[x, y, z]` (m).
    pub fn size(self) -> [f64; 3] {
        match self {
            Kind::Target => [0.03, 0.03, 0.06],
            Kind::Cube => [0.04, 0.04, 0.07],
            Kind::Wall => [0.03, 0.04, 0.15],
            Kind::Block => [0.035, 0.035, 0.05],
            Kind::Crate => [0.06, 0.06, 0.10],
        }
    }

    /// Height (m).
    pub fn height(self) -> f64 {
        self.size()[2]
    }

    /// Model name in the library.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Target => TARGET_MODEL_NAME,
            Kind::Cube => "cube",
            Kind::Wall => "wall",
            Kind::Block => "block",
            Kind::Crate => "crate",
        }
    }

    /// Model id in the library.
    pub fn model(self) -> ModelId {
        ModelId(Kind::ALL.iter().position(|k| *k == self).unwrap_or(0) as u32)
    }

    /// False for kinds the gripper cannot hold.
    pub fn graspable(self) -> bool {
        self != Kind::Crate
    }

    /// One-letter symbol used by [`Instance::render`].
    pub fn symbol(self) -> char {
        match self {
            Kind::Target => 'T',
            Kind::Cube => 'c',
            Kind::Wall => 'W',
            Kind::Block => 'b',
            Kind::Crate => 'X',
        }
    }

    /// The model library of the grid world.
    pub fn library() -> ModelLibrary {
        ModelLibrary {
            models: Kind::ALL
                .iter()
                .map(|k| ObjectModel {
                    id: k.model(),
                    name: k.name().into(),
                    shape: Shape::Box { size: k.size() },
                    color: [40 * k.model().0 as u8, 0, 0],
                })
                .collect(),
        }
    }
}

/// Where an object rests: a spot and a level (0 on the table, 1 on the
/// object at level 0 of the same spot).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Placed {
    /// The spot.
    pub spot: Spot,
    /// The level.
    pub level: u8,
}

/// One object of an instance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObjectSpec {
    /// Its kind.
    pub kind: Kind,
    /// Where it starts.
    pub at: Placed,
}

/// How an instance was generated (see [`crate::gridgen`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Family {
    /// Free space, a target hidden behind a taller object, some stacks.
    Open,
    /// Like `Open` plus blind spots and crates: tight, either verdict.
    Tight,
    /// Unsolvable by construction: every spot not holding an object is
    /// blind, and the target's approaches are all blocked.
    NoSpace,
    /// Unsolvable by construction: the target's only approach is through
    /// a wall that is mutually grasp-blocked with a cube.
    Stuck,
    /// Unsolvable by construction: the target stands behind a crate that
    /// hides it forever.
    HiddenForever,
}

impl Family {
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Family::Open => "open",
            Family::Tight => "tight",
            Family::NoSpace => "no-space",
            Family::Stuck => "stuck",
            Family::HiddenForever => "hidden-forever",
        }
    }
}

/// Why an instance description is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InstanceError {
    /// Too few or too many objects.
    #[error("an instance holds 1 to {MAX_OBJECTS} objects, got {0}")]
    ObjectCount(usize),
    /// The target index is out of range or not of kind `Target`.
    #[error("object {0} is not a target")]
    BadTarget(usize),
    /// Two objects share a place, or a level-1 object has no support.
    #[error("object {0} overlaps another or floats")]
    BadPlacement(usize),
    /// An object stands on a blind spot.
    #[error("object {0} stands on a blind spot")]
    OnBlindSpot(usize),
}

/// A grid-world problem: objects, the target, blind spots.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Instance {
    /// A name for reports.
    pub name: String,
    /// How it was made.
    pub family: Family,
    /// The objects; object `k` has id `ObjectId(k + 1)`.
    pub objects: Vec<ObjectSpec>,
    /// Index of the target in `objects`.
    pub target: usize,
    /// Blind spots, one bit per spot index.
    pub blind: u32,
}

/// The positions of an instance's objects (the mutable part of a state).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Layout {
    at: [u8; MAX_OBJECTS],
}

impl Layout {
    /// A layout with every object off the table.
    pub fn empty() -> Layout {
        Layout {
            at: [OFF; MAX_OBJECTS],
        }
    }

    /// Where object `k` rests, `None` when off the table (held or retrieved).
    pub fn get(&self, k: usize) -> Option<Placed> {
        let v = self.at[k];
        (v != OFF).then_some(Placed {
            spot: Spot(v / 2),
            level: v % 2,
        })
    }

    /// Puts object `k` at `p` (or off the table).
    pub fn set(&mut self, k: usize, p: Option<Placed>) {
        self.at[k] = p.map_or(OFF, |p| p.spot.0 * 2 + p.level.min(1));
    }

    /// Six bits per object, for hashing search states.
    pub fn pack(&self) -> u64 {
        self.at.iter().enumerate().fold(0u64, |acc, (k, &v)| {
            let code = if v == OFF { 63 } else { v as u64 };
            acc | (code << (6 * k))
        })
    }

    /// Inverse of [`Layout::pack`].
    pub fn unpack(bits: u64) -> Layout {
        let mut l = Layout::empty();
        for k in 0..MAX_OBJECTS {
            let code = (bits >> (6 * k)) & 63;
            l.at[k] = if code == 63 { OFF } else { code as u8 };
        }
        l
    }
}

/// Object id of object index `k`.
pub fn object_id(k: usize) -> ObjectId {
    ObjectId(k as u32 + 1)
}

/// Object index of an object id, if it is one of the first `n`.
pub fn object_index(id: ObjectId, n: usize) -> Option<usize> {
    let k = (id.0 as usize).checked_sub(1)?;
    (k < n).then_some(k)
}

/// What blocks one approach of an object.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ApproachState {
    /// Objects in the way (bit per object index).
    pub blockers: u16,
    /// Blind or shadowed space in the way.
    pub environment: bool,
}

impl ApproachState {
    /// True when the arm can come through.
    pub fn clear(&self) -> bool {
        self.blockers == 0 && !self.environment
    }
}

/// The grasp situation of one object.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GraspInfo {
    /// False for crates.
    pub graspable: bool,
    /// Objects resting on it (bit per object index).
    pub on_top: u16,
    /// Front, left, right.
    pub approaches: [ApproachState; 3],
}

impl GraspInfo {
    /// True when the object can be picked.
    pub fn pickable(&self) -> bool {
        self.graspable && self.on_top == 0 && self.approaches.iter().any(|a| a.clear())
    }

    /// The grasp report the world's motion planner returns.
    pub fn report(&self, object: ObjectId, n: usize) -> GraspReport {
        if !self.graspable {
            return GraspReport {
                object,
                total: 3 * GRASPS_PER_APPROACH,
                with_ik: 0,
                feasible: 0,
                blocked_by: vec![],
                blocked_by_environment: 0,
            };
        }
        let mut counts = [0u32; MAX_OBJECTS];
        let mut env = 0;
        let mut clear = 0;
        for a in &self.approaches {
            if a.clear() {
                clear += 1;
            }
            for (k, c) in counts.iter_mut().enumerate().take(n) {
                if a.blockers & (1 << k) != 0 {
                    *c += GRASPS_PER_APPROACH;
                }
            }
            if a.environment && a.blockers == 0 {
                env += GRASPS_PER_APPROACH;
            }
        }
        for (k, c) in counts.iter_mut().enumerate().take(n) {
            if self.on_top & (1 << k) != 0 {
                *c = 3 * GRASPS_PER_APPROACH;
            }
        }
        GraspReport {
            object,
            total: 3 * GRASPS_PER_APPROACH,
            with_ik: 3 * GRASPS_PER_APPROACH,
            feasible: if self.on_top == 0 {
                clear * GRASPS_PER_APPROACH
            } else {
                0
            },
            blocked_by: counts
                .iter()
                .enumerate()
                .take(n)
                .filter(|(_, &c)| c > 0)
                .map(|(k, &c)| BlockCount {
                    object: object_id(k),
                    grasps: c,
                })
                .collect(),
            blocked_by_environment: env,
        }
    }
}

/// The stack on one spot.
#[derive(Clone, Copy, Debug)]
struct StackInfo {
    /// Members by level (`OFF` when empty).
    members: [u8; 2],
    /// Top above the table (m), 0 when empty.
    top: f64,
    /// Largest half depth (x) of a member (m).
    half_depth: f64,
    /// Largest half width (y) of a member (m).
    half_width: f64,
    /// Spots shadowed behind it.
    shadow_rows: u8,
}

/// The rules evaluated on one layout: stacks, shadows, visibility, grasps,
/// legal destinations. Cheap to build (the oracle builds one per state).
#[derive(Clone, Debug)]
pub struct View<'a> {
    inst: &'a Instance,
    layout: Layout,
    stacks: [StackInfo; SPOTS],
    /// Highest shadowing stack top over each spot (0 when unshadowed).
    over: [f64; SPOTS],
    /// The spot of that stack.
    over_by: [u8; SPOTS],
}

impl<'a> View<'a> {
    /// Evaluates the rules on `layout`.
    pub fn new(inst: &'a Instance, layout: Layout) -> View<'a> {
        let empty = StackInfo {
            members: [OFF; 2],
            top: 0.0,
            half_depth: 0.0,
            half_width: 0.0,
            shadow_rows: 0,
        };
        let mut stacks = [empty; SPOTS];
        for (k, o) in inst.objects.iter().enumerate() {
            if let Some(p) = layout.get(k) {
                let s = &mut stacks[p.spot.0 as usize];
                s.members[p.level as usize] = k as u8;
                let size = o.kind.size();
                s.top += size[2];
                s.half_depth = s.half_depth.max(0.5 * size[0]);
                s.half_width = s.half_width.max(0.5 * size[1]);
            }
        }
        let mut over = [0.0; SPOTS];
        let mut over_by = [OFF; SPOTS];
        for spot in Spot::all() {
            let s = &mut stacks[spot.0 as usize];
            if s.top <= 0.0 {
                continue;
            }
            s.shadow_rows = shadow_rows(spot, s.top, s.half_depth);
            for k in 1..=s.shadow_rows as usize {
                let behind = Spot::new(spot.row() + k, spot.col());
                if s.top > over[behind.0 as usize] {
                    over[behind.0 as usize] = s.top;
                    over_by[behind.0 as usize] = spot.0;
                }
            }
        }
        View {
            inst,
            layout,
            stacks,
            over,
            over_by,
        }
    }

    /// The layout the view was built from.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    fn height(&self, k: usize) -> f64 {
        self.inst.objects[k].kind.height()
    }

    /// Bottom of object `k` above the table (m); 0 when off the table.
    pub fn bottom(&self, k: usize) -> f64 {
        match self.layout.get(k) {
            Some(Placed { spot, level: 1 }) => {
                let base = self.stacks[spot.0 as usize].members[0];
                if base == OFF {
                    0.0
                } else {
                    self.height(base as usize)
                }
            }
            _ => 0.0,
        }
    }

    /// Top of object `k` above the table (m).
    pub fn top(&self, k: usize) -> f64 {
        self.bottom(k) + self.height(k)
    }

    /// Objects on spot `s`, bottom first.
    pub fn stack(&self, s: Spot) -> impl Iterator<Item = usize> + '_ {
        self.stacks[s.0 as usize]
            .members
            .into_iter()
            .filter(|&m| m != OFF)
            .map(|m| m as usize)
    }

    /// Top of the stack on `s` above the table (m), 0 when empty.
    pub fn stack_top(&self, s: Spot) -> f64 {
        self.stacks[s.0 as usize].top
    }

    /// Spots behind `s` its stack shadows.
    pub fn shadow_rows(&self, s: Spot) -> usize {
        self.stacks[s.0 as usize].shadow_rows as usize
    }

    /// True when a shadow covers spot `s`.
    pub fn shadowed(&self, s: Spot) -> bool {
        self.over[s.0 as usize] > 0.0
    }

    /// True when `s` is blind.
    pub fn blind(&self, s: Spot) -> bool {
        self.inst.blind & (1 << s.0) != 0
    }

    /// True when object `k` is on the table and hidden from the camera.
    pub fn hidden(&self, k: usize) -> bool {
        self.layout
            .get(k)
            .is_some_and(|p| self.over[p.spot.0 as usize] > self.top(k) + EPS)
    }

    /// The spot whose stack hides object `k`, if hidden.
    pub fn hider(&self, k: usize) -> Option<Spot> {
        if !self.hidden(k) {
            return None;
        }
        let p = self.layout.get(k)?;
        Some(Spot(self.over_by[p.spot.0 as usize]))
    }

    /// Objects on the table the camera sees (bit per object index).
    pub fn visible_mask(&self) -> u16 {
        (0..self.inst.objects.len())
            .filter(|&k| self.layout.get(k).is_some() && !self.hidden(k))
            .fold(0, |m, k| m | (1 << k))
    }

    /// The grasp situation of object `k` (which must be on the table).
    pub fn grasp(&self, k: usize) -> GraspInfo {
        let graspable = self.inst.objects[k].kind.graspable();
        let mut info = GraspInfo {
            graspable,
            on_top: 0,
            approaches: [ApproachState::default(); 3],
        };
        let Some(p) = self.layout.get(k) else {
            info.approaches = [ApproachState {
                blockers: 0,
                environment: true,
            }; 3];
            return info;
        };
        if p.level == 0 {
            let above = self.stacks[p.spot.0 as usize].members[1];
            if above != OFF {
                info.on_top = 1 << above;
            }
        }
        let bottom = self.bottom(k);
        for (n, a) in Approach::ALL.iter().enumerate() {
            let Some(s) = p.spot.approach(*a) else {
                continue;
            };
            let st = &mut info.approaches[n];
            for m in self.stack(s) {
                if self.top(m) > bottom + EPS {
                    st.blockers |= 1 << m;
                }
            }
            st.environment = self.blind(s) || self.over[s.0 as usize] > bottom + EPS;
        }
        info
    }

    /// True when object `k` can be picked (in the true state).
    pub fn pickable(&self, k: usize) -> bool {
        self.layout.get(k).is_some() && self.grasp(k).pickable()
    }

    /// True when `s` may receive a placed object: not blind, empty,
    /// unshadowed (the picked object must already be out of this view).
    pub fn destination_ok(&self, s: Spot) -> bool {
        !self.blind(s) && self.stacks[s.0 as usize].top <= 0.0 && !self.shadowed(s)
    }

    /// The legal destinations (bit per spot).
    pub fn destinations(&self) -> u32 {
        Spot::all()
            .filter(|&s| self.destination_ok(s))
            .fold(0, |m, s| m | (1 << s.0))
    }
}

/// Spots behind `spot` shadowed by a stack of top `h` and half depth `r`.
fn shadow_rows(spot: Spot, h: f64, r: f64) -> u8 {
    let cam_h = CAMERA[2] - TABLE_Z;
    let x_back = spot.centre()[0] + r;
    let d = x_back - CAMERA[0];
    let len = if h < cam_h - 1e-3 {
        h * d / (cam_h - h)
    } else {
        f64::INFINITY
    };
    let mut n = 0;
    for k in 1..ROWS - spot.row() {
        let behind = Spot::new(spot.row() + k, spot.col());
        if behind.centre()[0] - NOMINAL_HALF < x_back + len {
            n = k as u8;
        } else {
            break;
        }
    }
    n
}

impl Instance {
    /// Checks object count, target, placements and blind spots.
    pub fn validate(&self) -> Result<(), InstanceError> {
        let n = self.objects.len();
        if n == 0 || n > MAX_OBJECTS {
            return Err(InstanceError::ObjectCount(n));
        }
        if self.target >= n || self.objects[self.target].kind != Kind::Target {
            return Err(InstanceError::BadTarget(self.target));
        }
        for (k, o) in self.objects.iter().enumerate() {
            if o.at.level > 1
                || self
                    .objects
                    .iter()
                    .enumerate()
                    .any(|(m, p)| m != k && p.at == o.at)
            {
                return Err(InstanceError::BadPlacement(k));
            }
            if o.at.level == 1
                && !self
                    .objects
                    .iter()
                    .any(|p| p.at.spot == o.at.spot && p.at.level == 0)
            {
                return Err(InstanceError::BadPlacement(k));
            }
            if self.blind & (1 << o.at.spot.0) != 0 {
                return Err(InstanceError::OnBlindSpot(k));
            }
        }
        Ok(())
    }

    /// The starting layout.
    pub fn layout(&self) -> Layout {
        let mut l = Layout::empty();
        for (k, o) in self.objects.iter().enumerate() {
            l.set(k, Some(o.at));
        }
        l
    }

    /// Object count.
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// True when the instance has no objects.
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// The pose of object `k` when resting at `p` in `layout` (its support
    /// taken from the layout).
    pub fn pose_at(&self, layout: &Layout, k: usize, p: Placed) -> Pose {
        let mut l = *layout;
        l.set(k, Some(p));
        let v = View::new(self, l);
        let [x, y] = p.spot.centre();
        let z = TABLE_Z + v.bottom(k) + 0.5 * self.objects[k].kind.height();
        Pose::from_xyz_yaw([x, y, z], 0.0)
    }

    /// A text picture of `layout`: back row first, one cell per spot
    /// (`#` blind, `.` empty, else kind symbols and ids, base first);
    /// `known` marks undiscovered objects with `?`.
    pub fn render(&self, layout: &Layout, known: u16) -> String {
        let v = View::new(self, *layout);
        let mut out = String::new();
        for row in (0..ROWS).rev() {
            let _ = write!(out, "row {row} |");
            for col in 0..COLS {
                let s = Spot::new(row, col);
                let mut cell = String::new();
                if v.blind(s) {
                    cell.push('#');
                } else if v.stack_top(s) <= 0.0 {
                    cell.push('.');
                }
                for (n, m) in v.stack(s).enumerate() {
                    if n > 0 {
                        cell.push('/');
                    }
                    cell.push(self.objects[m].kind.symbol());
                    let _ = write!(cell, "{}", m + 1);
                    if known & (1 << m) == 0 {
                        cell.push('?');
                    }
                }
                if v.shadowed(s) {
                    cell.push('~');
                }
                let _ = write!(out, " {cell:<8}");
            }
            out.push('\n');
        }
        let _ = write!(
            out,
            "        camera and robot this side (row 0 at x = 0.74 m)"
        );
        out
    }
}

/// What an execute request will do.
#[derive(Clone, Copy, Debug)]
enum Effect {
    Pick(usize),
    Retrieve(usize),
    Place {
        object: usize,
        requested: Pose,
        to: Placed,
    },
    MoveOut(usize),
}

/// The grasp of every scripted pick: the object 10 cm below the tool.
pub(crate) fn scripted_grasp() -> Pose {
    Pose::from_xyz_yaw([0.0, 0.0, 0.1], 0.0)
}

/// The world-frame bounding box of `shape` at `pose`, as (min, max).
pub(crate) fn aabb(shape: &Shape, pose: &Pose) -> ([f64; 3], [f64; 3]) {
    let a = shape.world_aabb(&pose.to_isometry());
    (
        [a.mins.x, a.mins.y, a.mins.z],
        [a.maxs.x, a.maxs.y, a.maxs.z],
    )
}

/// Sets every voxel of `grid` within the box `min`..`max` to `s`.
pub(crate) fn fill_box(
    grid: &GridSpec,
    states: &mut [VoxelState],
    min: [f64; 3],
    max: [f64; 3],
    s: VoxelState,
) {
    if let Some((lo, hi)) = grid.index_range(min, max) {
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    states[grid.linear([i, j, k])] = s;
                }
            }
        }
    }
}

/// The joint state of a scripted six-joint arm at rest.
pub(crate) fn scripted_joints(version: u64, held: Option<ObjectId>) -> JointState {
    JointState {
        stamp_ns: version,
        names: (0..6).map(|i| format!("j{i}")).collect(),
        positions: vec![0.0; 6],
        velocities: vec![],
        held,
        last_release: None,
    }
}

/// A scripted two-point trajectory from `first` whose end point carries
/// `token` in its first joint (how a scripted world finds the plan an
/// execute request runs), attaching and detaching objects at the end.
pub(crate) fn token_trajectory(
    first: Vec<f64>,
    token: u64,
    attach: Option<ObjectId>,
    detach: Option<ObjectId>,
) -> JointTrajectory {
    let mut end = vec![0.0; 6];
    end[0] = token as f64;
    let mut events = vec![];
    if let Some(object) = attach {
        events.push(GripperEvent {
            at_point: 1,
            action: GripperAction::Attach {
                object,
                tool_to_object: scripted_grasp(),
            },
        });
    }
    if let Some(object) = detach {
        events.push(GripperEvent {
            at_point: 1,
            action: GripperAction::Detach { object },
        });
    }
    JointTrajectory {
        joint_names: (0..6).map(|i| format!("j{i}")).collect(),
        points: vec![
            TrajectoryPoint {
                positions: first,
                velocities: vec![0.0; 6],
                time_from_start_s: 0.0,
            },
            TrajectoryPoint {
                positions: end,
                velocities: vec![0.0; 6],
                time_from_start_s: 1.0,
            },
        ],
        events,
    }
}

/// A successful plan outcome.
pub(crate) fn planned(
    trajectory: JointTrajectory,
    grasp: Option<Pose>,
    idx: Option<u32>,
    report: Option<GraspReport>,
) -> PlanOutcome {
    PlanOutcome::Planned(PlanSuccess {
        trajectory,
        grasp,
        placement_index: idx,
        grasp_report: report,
    })
}

mod world;
pub use world::GridWorld;

/// A valid test instance named "t" of [`Family::Open`]: objects as
/// `(kind, row, col, level)`, the first [`Kind::Target`] the target, blind
/// spots as `(row, col)`. Panics when the instance is invalid.
#[cfg(test)]
pub(crate) fn test_instance(
    objects: Vec<(Kind, usize, usize, u8)>,
    blind: &[(usize, usize)],
) -> Instance {
    let objects: Vec<ObjectSpec> = objects
        .into_iter()
        .map(|(kind, row, col, level)| ObjectSpec {
            kind,
            at: Placed {
                spot: Spot::new(row, col),
                level,
            },
        })
        .collect();
    let target = objects.iter().position(|o| o.kind == Kind::Target).unwrap();
    let i = Instance {
        name: "t".into(),
        family: Family::Open,
        objects,
        target,
        blind: blind
            .iter()
            .fold(0, |m, &(r, c)| m | (1 << Spot::new(r, c).0)),
    };
    i.validate().unwrap();
    i
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shadows_lengthen_with_height_and_distance() {
        let s0 = Spot::new(0, 2);
        let s1 = Spot::new(1, 2);
        assert_eq!(shadow_rows(s0, Kind::Target.height(), 0.015), 0);
        assert_eq!(shadow_rows(s1, Kind::Target.height(), 0.015), 1);
        assert_eq!(shadow_rows(s0, Kind::Cube.height(), 0.02), 1);
        assert_eq!(shadow_rows(s0, Kind::Wall.height(), 0.015), 2);
        assert_eq!(shadow_rows(s0, Kind::Crate.height(), 0.03), 1);
        assert_eq!(shadow_rows(s1, Kind::Crate.height(), 0.03), 1);
    }

    #[test]
    fn a_wall_hides_the_target_and_blocks_its_front_grasp() {
        let i = test_instance(
            vec![
                (Kind::Wall, 0, 2, 0),
                (Kind::Target, 2, 2, 0),
                (Kind::Cube, 2, 3, 0),
            ],
            &[(2, 1)],
        );
        let v = View::new(&i, i.layout());
        assert!(v.hidden(1));
        assert!(!v.hidden(0));
        // The cube at (2,3) is shorter than the wall, but the wall shadows
        // its own column only.
        assert!(!v.hidden(2));
        let g = v.grasp(1);
        // Front: (1,2) is shadowed by the wall; left: blind; right: the cube.
        assert!(g.approaches[0].environment && g.approaches[0].blockers == 0);
        assert!(g.approaches[1].environment);
        assert_eq!(g.approaches[2].blockers, 1 << 2);
        assert!(!g.pickable());
        assert!(v.pickable(0) && v.pickable(2));
        assert!(!v.destination_ok(Spot::new(1, 2)));
        assert!(!v.destination_ok(Spot::new(2, 1)));
        assert!(v.destination_ok(Spot::new(1, 3)));
        // With the wall lifted, the target is visible and (1,2) free.
        let mut l = i.layout();
        l.set(0, None);
        let w = View::new(&i, l);
        assert!(!w.hidden(1));
        assert!(w.pickable(1));
        assert!(w.destination_ok(Spot::new(1, 2)));
    }

    #[test]
    fn stacked_objects_block_from_below_and_only_tall_neighbours_block_them() {
        let i = test_instance(
            vec![
                (Kind::Cube, 1, 1, 0),
                (Kind::Block, 1, 1, 1),
                (Kind::Cube, 1, 2, 0),
                (Kind::Target, 2, 4, 0),
                (Kind::Wall, 1, 0, 0),
            ],
            &[],
        );
        let v = View::new(&i, i.layout());
        assert_eq!(v.grasp(0).on_top, 1 << 1);
        assert!(!v.pickable(0));
        // The block's bottom is 7 cm up: the cubes next to it do not reach,
        // the wall on the left does.
        let g = v.grasp(1);
        assert_eq!(g.approaches[1].blockers, 1 << 4);
        assert!(g.approaches[2].clear());
        assert!(v.pickable(1));
        assert!((v.top(1) - 0.12).abs() < 1e-9);
    }

    #[test]
    fn layouts_pack_round_trip() {
        let i = test_instance(
            vec![
                (Kind::Cube, 1, 1, 0),
                (Kind::Block, 1, 1, 1),
                (Kind::Target, 2, 5, 0),
            ],
            &[],
        );
        let mut l = i.layout();
        l.set(0, None);
        assert_eq!(Layout::unpack(l.pack()), l);
    }

    #[test]
    fn map_reports_shadows_blind_spots_and_hidden_objects_as_not_free() {
        let i = test_instance(
            vec![
                (Kind::Wall, 0, 2, 0),
                (Kind::Target, 2, 2, 0),
                (Kind::Cube, 1, 4, 0),
            ],
            &[(0, 0)],
        );
        let mut w = GridWorld::new(i);
        let obs = w.sense().unwrap();
        assert_eq!(obs.objects.discovered, vec![ObjectId(1), ObjectId(3)]);
        let states = obs.map.expand().unwrap();
        let g = obs.map.grid;
        let at = |x: f64, y: f64, z: f64| {
            states[g.linear(g.locate(&nalgebra::Point3::new(x, y, z)).unwrap())]
        };
        let [tx, ty] = Spot::new(2, 2).centre();
        assert!(matches!(at(tx, ty, 0.92), VoxelState::Occluded { .. }));
        let [mx, my] = Spot::new(1, 2).centre();
        assert!(matches!(at(mx, my, 0.91), VoxelState::Occluded { .. }));
        let [bx, by] = Spot::new(0, 0).centre();
        assert_eq!(at(bx, by, 0.95), VoxelState::Unknown);
        let [cx, cy] = Spot::new(1, 4).centre();
        assert_eq!(at(cx, cy, 0.93), VoxelState::Occupied(ObjectId(3)));
        assert_eq!(at(cx, cy + 0.05, 0.93), VoxelState::Free);
        // One stack volume per discovered stack, the wall's the largest.
        assert_eq!(obs.map.stacks.len(), 2);
        assert!(obs.map.stacks[0].direct > obs.map.stacks[1].direct);
    }
}
