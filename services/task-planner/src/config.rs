//! Planner configuration and the resolution levels it escalates through.

use rummage_msgs::motion::PlanResolution;
use rummage_msgs::task::Algorithm;
use serde::{Deserialize, Serialize};

/// Where put-downs may go (`[task_planner.planner] place_region`).
///
/// Written as `"workspace"`, `"table"` or `"X0,Y0,X1,Y1"` (world xy, m).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum PlaceRegion {
    /// The map's grid: the workspace that is searched (the paper's rule).
    #[default]
    Workspace,
    /// The table top of [`PlannerConfig::table_region`].
    Table,
    /// A box `[x0, y0, x1, y1]` in world xy (m), `x0 < x1`, `y0 < y1`.
    Rect([f64; 4]),
}

/// A place region that is not `workspace`, `table` or `X0,Y0,X1,Y1`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("place region `{text}`: {reason} (expected `workspace`, `table` or `X0,Y0,X1,Y1` in m)")]
pub struct PlaceRegionError {
    /// What was given.
    pub text: String,
    /// What is wrong with it.
    pub reason: String,
}

impl std::str::FromStr for PlaceRegion {
    type Err = PlaceRegionError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let err = |reason: &str| PlaceRegionError {
            text: text.into(),
            reason: reason.into(),
        };
        match text.trim() {
            "workspace" => return Ok(PlaceRegion::Workspace),
            "table" => return Ok(PlaceRegion::Table),
            _ => {}
        }
        let v: Vec<f64> = text
            .split(',')
            .map(|t| t.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| err("not a name and not four numbers"))?;
        let r: [f64; 4] = v
            .try_into()
            .map_err(|_| err("needs exactly four numbers"))?;
        if r.iter().any(|c| !c.is_finite()) {
            return Err(err("every corner must be finite"));
        }
        if r[0] >= r[2] || r[1] >= r[3] {
            return Err(err("needs X0 < X1 and Y0 < Y1"));
        }
        Ok(PlaceRegion::Rect(r))
    }
}

impl std::fmt::Display for PlaceRegion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlaceRegion::Workspace => f.write_str("workspace"),
            PlaceRegion::Table => f.write_str("table"),
            PlaceRegion::Rect([a, b, c, d]) => write!(f, "{a},{b},{c},{d}"),
        }
    }
}

impl TryFrom<String> for PlaceRegion {
    type Error = PlaceRegionError;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<PlaceRegion> for String {
    fn from(r: PlaceRegion) -> String {
        r.to_string()
    }
}

/// How each resolution-escalation level refines the discretisation: level
/// `L` multiplies yaw and grasp steps by `factor^L`, adds `L` grasp heights
/// and divides the placement stride by `stride_divisor^L` (never below 1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Refinement {
    /// Multiplier of placement yaw steps per level; default `2`.
    pub yaw_factor: u32,
    /// Multiplier of top and side grasp steps per level; default `2`.
    pub grasp_factor: u32,
    /// Grasp heights added per level; default `1`.
    pub grasp_heights_step: u32,
    /// Divisor of the placement stride per level; default `2`.
    pub stride_divisor: u32,
}

impl Default for Refinement {
    fn default() -> Self {
        Refinement {
            yaw_factor: 2,
            grasp_factor: 2,
            grasp_heights_step: 1,
            stride_divisor: 2,
        }
    }
}

/// Settings of the task planner; every field has a documented default (the
/// seed paper's protocol where it fixes one).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Algorithm when the request names none; default `rc-heuristic`.
    pub algorithm: Algorithm,
    /// Seed when the request names none; default `0`.
    pub seed: u64,
    /// Time limit (s) when the request names none; default `1200` (20 min).
    /// Elapsed time counts wall-clock time outside execute calls plus the
    /// execution time the robot reports, so a simulator that executes
    /// faster than real time is charged as a real robot would be.
    pub time_limit_s: f64,
    /// Candidates planned at once in TryMoveOne; `0` (default) = the cell's
    /// live worker count.
    pub top_k: usize,
    /// Grasp and motion discretisation at level 0; default
    /// [`PlanResolution::default`].
    pub resolution: PlanResolution,
    /// Placement yaw steps for boxes at level 0, over π (a box footprint is
    /// symmetric under a half turn); default `12`.
    pub box_yaw_steps: u32,
    /// Placement yaw steps for cylinders at level 0, over π; default `1`.
    pub cylinder_yaw_steps: u32,
    /// Footprint padding in voxels; default `4` (the paper used 2; 4 cm
    /// leaves room for the fingers of a later grasp of a neighbour).
    pub footprint_padding: u32,
    /// Padding in voxels of the fallback table spots offered after every
    /// spot with `footprint_padding` when those are few (RC variants only);
    /// default `2` (the paper's padding); `footprint_padding` or more turns
    /// the fallback off.
    pub tight_padding: u32,
    /// Placement stride in cells at level 0 (every `stride`-th cell along x
    /// and y is a candidate centre); default `2`.
    pub placement_stride: u32,
    /// Shadow bias: candidates are sampled without replacement with weight
    /// `exp(−cost / shadow_temperature)`, cost in newly shadowed columns;
    /// `0` sorts strictly by cost; default `8`.
    pub shadow_temperature: f64,
    /// A new spot of a moved object within this distance (m, plus the
    /// object's own footprint radius, centre to centre) of an object whose
    /// grasps it has blocked, of the target, or of what stands on the
    /// target is tried only after every other spot
    /// (RC variants; the random baseline samples uniformly); `0` turns it
    /// off; default `0.12`.
    pub keep_clear_m: f64,
    /// The kept-clear objects' discs extend into a corridor this long (m)
    /// towards [`PlannerConfig::reach_origin_xy`], half as wide: the arm
    /// reaches them through it; `0` turns it off; default `0.25`.
    pub keep_clear_corridor_m: f64,
    /// Most objects a put-down asks the motion planner to keep reachable
    /// (`PlanGoal::Place::keep_reachable`: the target and what it depends
    /// on in the latest graph, nearest first, then the objects whose grasps
    /// the moved object has blocked): spots in the arm's way to their
    /// grasps are tried last (RC variants; beyond the paper); `0` turns it
    /// off; default `8`.
    pub keep_reachable_max: usize,
    /// Put-down candidates are spread over the table: at most
    /// [`PlannerConfig::place_per_cell`] of them per top-down cell of this
    /// side (m) come before the rest (RC variants with the shadow bias;
    /// beyond the paper); `0` turns it off; default `0.1`.
    pub place_spread_m: f64,
    /// See [`PlannerConfig::place_spread_m`]; default `4`.
    pub place_per_cell: usize,
    /// The ring around [`PlannerConfig::reach_origin_xy`] (radii in m)
    /// where the arm reaches a put-down from above: candidates outside it
    /// are tried after all others (RC variants; beyond the paper). Default
    /// `[0.28, 0.66]`, measured for the default robot's right arm (IK of
    /// a top-down tool 5–20 cm above the table); `[0, ∞)`-like values such
    /// as `[0.0, 100.0]` turn it off.
    pub place_reach_m: [f64; 2],
    /// Where the arm comes from, top-down (world xy, m): the default
    /// robot's right shoulder; default `[0.5, 0.0]`.
    pub reach_origin_xy: [f64; 2],
    /// Longest candidate list sent in one place request; default `64`.
    pub max_place_candidates: usize,
    /// Candidates whose shadow cost is evaluated (a uniformly shuffled pool
    /// of the free placements); default `2048`.
    pub shadow_pool: usize,
    /// Also place on the top face of another object that fully supports the
    /// footprint (recognised, upright, its top free and seen, never the
    /// target), after every table spot (RC variants: used when no table
    /// spot is left); default `true` (the paper's implementation never
    /// re-stacks; `false` restores that).
    pub allow_restacking: bool,
    /// Where put-downs may go: `"workspace"` (the map's grid, which is the
    /// searched workspace: the paper's rule), `"table"` (the
    /// [`PlannerConfig::table_region`]) or `"X0,Y0,X1,Y1"` (a box in world
    /// xy, m). A region beyond the workspace must be mapped too: `rummage`
    /// widens the mapping and perception boxes to cover it
    /// ([`PlaceRegion`]); default `"workspace"`.
    pub place_region: PlaceRegion,
    /// The table top the robot may put objects on when `place_region` is
    /// `"table"`, `[x0, y0, x1, y1]` in world xy (m); default the simulated
    /// cell's table inset by 2 cm, `[0.64, -0.38, 1.15, 0.53]`.
    pub table_region: [f64; 4],
    /// Cost, in newly shadowed free columns, of each unseen column a
    /// put-down's shadow would cover (RC variants; an object parked in
    /// front of unseen space keeps it hidden after its occluder moves, and
    /// has to move again); `0` = the paper's cost; default `2`.
    pub unseen_shadow_weight: f64,
    /// Credit, in columns, per blocked or out-of-workspace cell just
    /// outside a put-down's padded footprint (RC variants; packs objects
    /// against each other and the workspace's edges so the free area stays
    /// in one piece for long objects); `0` = none; default `0.5`.
    pub compact_weight: f64,
    /// Drop placements whose (unpadded) footprint overlaps the columns the
    /// object occupies now, so TryMoveOne failing means "no placement except
    /// its current spot" (the paper's detectable failure); default `true`.
    pub avoid_current_spot: bool,
    /// When a sink the target depends on (a path from the target reaches
    /// it) has no free table placement off its current spot, TryMoveOne
    /// tries next the later sinks whose leaving would open one for it
    /// (the columns they occupy and directly shadow; see
    /// [`crate::place_blockers`]), once each until it is placed, and (with
    /// `keep_clear_m` > 0) keeps their new spots off the opened place (RC
    /// variants; beyond the paper); default `true`.
    pub place_blockers_first: bool,
    /// RC heuristic: sinks worth moving for the target (a path from it
    /// reaches them through real weights, [`crate::rank::has_value`]) are
    /// tried before those whose move reveals and frees nothing (beyond the
    /// paper, whose `rank³ + 0.001` prefers a sink that hides nothing to
    /// one of rank 0.05); default `true`.
    pub value_first: bool,
    /// RC heuristic: a sink that TryMoveOne cannot move for want of a spot
    /// (or a place plan) is lifted out of view (MoveOrPlaceback) before a
    /// sink later in the order moves, unless it was lifted before and the
    /// space it hides is the same since ([`crate::runner::behind_signature`]):
    /// the lift shows what it hides (more than the later sinks, by rank)
    /// and, with it gone, the space in its own shadow where it may be put
    /// down, while moving the later ones fills the few free spots it needs.
    /// Nothing is dropped, only the order changes (beyond the paper);
    /// default `true`.
    pub look_before_moving_others: bool,
    /// Resolution escalation levels after the first; default `2`.
    pub max_escalations: u32,
    /// Iterations after a failed place during which TryMoveOne tries that
    /// object after every other sink (it is still tried); `0` = never;
    /// default `2`.
    pub place_failure_backoff: u32,
    /// Iterations without a change in the dependency graph (while every
    /// sink the target depends on was moved, or tried and not movable) that
    /// count as a detected failure (see [`crate::progress`]); `0` = never
    /// (the paper's behaviour); default `6`.
    pub stall_iterations: u32,
    /// Moves of one object to a new spot, while the dependency graph stays
    /// the same, after which TryMoveOne tries it after every other sink
    /// until the graph changes (a juggle, see [`crate::progress`]; it is
    /// still tried); `0` = never; default `2`.
    pub juggle_moves: u32,
    /// With a target prior in the request, the share of each "hidden by"
    /// weight that stays the paper's volume fraction (the rest is the
    /// prior's mass fraction; see [`crate::prior`]); keeps every stack
    /// reachable; default `0.05`.
    pub prior_floor: f64,
    /// How each level refines; default [`Refinement::default`].
    pub refinement: Refinement,
    /// Budget of one plan request (ms); default `14000` (the paper's 14 s).
    pub plan_budget_ms: u32,
    /// Safety cap on outer-loop iterations; default `500`.
    pub max_iterations: u64,
    /// Largest contact gap (m) of a "below" edge; default `0.002`.
    pub contact_gap_m: f64,
    /// Extra contact tolerance (m) absorbing pose-estimation error; default `0.003`.
    pub contact_slack_m: f64,
    /// Largest tilt (degrees) of a "below" contact normal from vertical; default `30`.
    pub contact_max_tilt_deg: f64,
    /// Table height (m); `None` (default) = the voxel grid's bottom face.
    pub table_z: Option<f64>,
    /// Cap on DFS node expansions when ranking (ranks are partial sums past
    /// it); default `200000`.
    pub max_rank_expansions: usize,
    /// Retries of an execute request whose reply was lost (same action
    /// id, so the robot never moves twice); default `2`.
    pub execute_retries: u32,
    /// Retries of sensing; default `2`.
    pub sense_retries: u32,
    /// Re-sends of plan requests refused with `StaleMap`; default `2`.
    pub stale_retries: u32,
    /// Task id used in action ids and the planner state; `None` (default)
    /// = `task-<seed>`. The shell sets a fresh one per task so action ids
    /// never repeat across tasks.
    pub task_id: Option<String>,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            algorithm: Algorithm::RcHeuristic,
            seed: 0,
            time_limit_s: 1200.0,
            top_k: 0,
            resolution: PlanResolution::default(),
            box_yaw_steps: 12,
            cylinder_yaw_steps: 1,
            footprint_padding: 4,
            tight_padding: 2,
            placement_stride: 2,
            shadow_temperature: 8.0,
            keep_clear_m: 0.12,
            keep_clear_corridor_m: 0.25,
            keep_reachable_max: 8,
            place_spread_m: 0.1,
            place_per_cell: 4,
            place_reach_m: [0.28, 0.66],
            reach_origin_xy: [0.5, 0.0],
            max_place_candidates: 64,
            shadow_pool: 2048,
            allow_restacking: true,
            place_region: PlaceRegion::Workspace,
            table_region: [0.64, -0.38, 1.15, 0.53],
            unseen_shadow_weight: 2.0,
            compact_weight: 0.5,
            avoid_current_spot: true,
            place_blockers_first: true,
            value_first: true,
            look_before_moving_others: true,
            max_escalations: 2,
            stall_iterations: 6,
            juggle_moves: 2,
            place_failure_backoff: 2,
            prior_floor: 0.05,
            refinement: Refinement::default(),
            plan_budget_ms: 14_000,
            max_iterations: 500,
            contact_gap_m: 0.002,
            contact_slack_m: 0.003,
            contact_max_tilt_deg: 30.0,
            table_z: None,
            max_rank_expansions: 200_000,
            execute_retries: 2,
            sense_retries: 2,
            stale_retries: 2,
            task_id: None,
        }
    }
}

/// The discretisation at one resolution level.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Level {
    /// Level index (0 = the configured base resolution).
    pub index: u32,
    /// Grasp and motion discretisation.
    pub resolution: PlanResolution,
    /// Placement yaw steps for boxes.
    pub box_yaw_steps: u32,
    /// Placement yaw steps for cylinders.
    pub cylinder_yaw_steps: u32,
    /// Placement stride in cells.
    pub stride: u32,
}

impl Level {
    /// One-line description, used in failure reports.
    pub fn describe(&self) -> String {
        format!(
            "level {} (grasp steps {}/{}, heights {}, box yaws {}, stride {})",
            self.index,
            self.resolution.top_grasp_steps,
            self.resolution.side_grasp_steps,
            self.resolution.grasp_heights,
            self.box_yaw_steps,
            self.stride
        )
    }
}

impl PlannerConfig {
    /// The box put-downs must stay inside (`[x0, y0, x1, y1]`, world xy),
    /// `None` for the map's grid (`place_region = "workspace"`).
    pub fn place_bounds(&self) -> Option<[f64; 4]> {
        match self.place_region {
            PlaceRegion::Workspace => None,
            PlaceRegion::Table => Some(self.table_region),
            PlaceRegion::Rect(r) => Some(r),
        }
    }

    /// The discretisation at escalation level `index`.
    pub fn level(&self, index: u32) -> Level {
        let r = &self.refinement;
        let mul = |base: u32, f: u32| base.saturating_mul(f.max(1).saturating_pow(index)).max(1);
        let mut res = self.resolution;
        res.top_grasp_steps = mul(res.top_grasp_steps, r.grasp_factor);
        res.side_grasp_steps = mul(res.side_grasp_steps, r.grasp_factor);
        res.grasp_heights = res
            .grasp_heights
            .saturating_add(r.grasp_heights_step.saturating_mul(index))
            .max(1);
        res.grasp_positions = res
            .grasp_positions
            .saturating_add(2 * r.grasp_heights_step.saturating_mul(index))
            .max(1);
        let div = r.stride_divisor.max(1).saturating_pow(index).max(1);
        Level {
            index,
            resolution: res,
            box_yaw_steps: mul(self.box_yaw_steps, r.yaw_factor),
            cylinder_yaw_steps: mul(self.cylinder_yaw_steps, r.yaw_factor),
            stride: (self.placement_stride.max(1) / div).max(1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::PlaceRegion;

    #[test]
    fn place_regions_parse_and_print_back() {
        for (text, want) in [
            ("workspace", PlaceRegion::Workspace),
            ("table", PlaceRegion::Table),
            ("0.6,-0.5,1.1,0.5", PlaceRegion::Rect([0.6, -0.5, 1.1, 0.5])),
        ] {
            let r: PlaceRegion = text.parse().unwrap();
            assert_eq!(r, want);
            assert_eq!(r.to_string().parse::<PlaceRegion>().unwrap(), r);
        }
        for bad in ["tabel", "1,2,3", "1,0,0.5,1", "0,0,1,nan", "0,0,1,1,2"] {
            let e = bad.parse::<PlaceRegion>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }

    use super::*;

    #[test]
    fn levels_refine() {
        let c = PlannerConfig::default();
        let l0 = c.level(0);
        assert_eq!(l0.box_yaw_steps, 12);
        assert_eq!(l0.cylinder_yaw_steps, 1);
        assert_eq!(l0.stride, 2);
        let l2 = c.level(2);
        assert_eq!(l2.box_yaw_steps, 48);
        assert_eq!(l2.resolution.top_grasp_steps, 32);
        assert_eq!(l2.resolution.side_grasp_steps, 64);
        assert_eq!(l2.resolution.grasp_heights, 5);
        assert_eq!(l2.stride, 1);
    }

    #[test]
    fn config_round_trips_and_defaults_fill_in() {
        let c: PlannerConfig = serde_json::from_str(r#"{"seed": 7}"#).unwrap();
        assert_eq!(c.seed, 7);
        assert_eq!(c.box_yaw_steps, 12);
        let s = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<PlannerConfig>(&s).unwrap(), c);
    }
}
