//! Planning benchmarks (`rummage bench motion`).

use crate::plan::{PlanStats, Planner};
use crate::scene::PlanningScene;
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{HeldObject, PlanGoal, PlanOutcome, PlanRequest, PlanResolution};
use rummage_msgs::objects::{ModelLibrary, PerceivedObjects};
use rummage_robot::collision::CheckOptions;
use rummage_robot::SplitMix64;
use serde::Serialize;
use std::time::Instant;

/// One benchmark problem: the messages a worker would hold, and a start.
#[derive(Clone, Debug)]
pub struct MotionProblem {
    /// Model library.
    pub library: ModelLibrary,
    /// Perceived objects.
    pub objects: PerceivedObjects,
    /// Voxel map.
    pub map: VoxelMap,
    /// Start configuration.
    pub start: Vec<f64>,
}

/// Benchmark figures (all times wall-clock, one thread).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MotionFigures {
    /// Problems (scenes).
    pub problems: usize,
    /// Pick requests (one per recognised object).
    pub picks: usize,
    /// Picks for which some grasp has a collision-free IK solution.
    pub picks_feasible: usize,
    /// Picks planned (checked trajectory returned) among the feasible ones.
    pub picks_planned: usize,
    /// `picks_planned / picks_feasible`.
    pub success_rate: f64,
    /// Median pick planning time (request → checked trajectory or failure), ms.
    pub pick_plan_ms_median: f64,
    /// 95th percentile pick planning time, ms.
    pub pick_plan_ms_p95: f64,
    /// Median pick planning time of successful picks, ms.
    pub pick_plan_ms_median_planned: f64,
    /// Median time of the final exact check within successful picks, ms.
    pub pick_verify_ms_median: f64,
    /// Median IK time within a pick, ms.
    pub pick_ik_ms_median: f64,
    /// Mean time of one IK solve (grasp poses and Cartesian waypoints), µs.
    pub ik_us_mean: f64,
    /// Place requests, from the lift: the picked object elsewhere on the
    /// table (see [`place_candidates`]).
    pub places: usize,
    /// Places planned.
    pub places_planned: usize,
    /// Median place planning time, ms.
    pub place_plan_ms_median: f64,
    /// 95th percentile place planning time, ms.
    pub place_plan_ms_p95: f64,
    /// Fast configuration checks per second (random configurations in the
    /// benchmark scenes, first contact).
    pub checks_per_s: f64,
    /// Median scene build time (expand map, rims, distance fields), ms.
    pub scene_build_ms_median: f64,
    /// Where pick planning time goes: mean per pick request, ms.
    pub pick_phase_ms_mean: PhaseTimes,
}

/// Mean time per pick request in each phase of planning (ms); the phases
/// do not overlap except `report`, which includes the grasp evaluations it
/// triggers.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct PhaseTimes {
    /// Environments of the request (the robot's own space, the pick shell).
    pub setup: f64,
    /// Grasp evaluation: IK, stand-off and approach checks.
    pub grasps: f64,
    /// Transits: direct tries, hover tries, RRT-Connect and shortcutting.
    pub transit: f64,
    /// Lifts.
    pub lift: f64,
    /// Grasp reports (failed picks).
    pub report: f64,
    /// Final exact check.
    pub verify: f64,
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i]
}

/// Spacing of the place candidates (m).
const PLACE_STEP: f64 = 0.06;
/// Candidates this close to where the object stood are left out: that spot
/// is unseen space once the object is lifted (m).
const PLACE_AWAY: f64 = 0.12;

/// Where the bench asks to put a lifted object (at `pose`) down: its pose
/// moved across the workspace `grid` in x and y on a 6 cm lattice 5 cm
/// inside the grid's edges, nearest first, none within 12 cm of `pose`.
pub fn place_candidates(
    grid: &rummage_geom::GridSpec,
    pose: &nalgebra::Isometry3<f64>,
) -> Vec<rummage_geom::Pose> {
    let (lo, hi) = (grid.origin, grid.max_corner());
    let at = pose.translation.vector;
    let mut out = Vec::new();
    let mut x = lo[0] + 0.05;
    while x <= hi[0] - 0.05 {
        let mut y = lo[1] + 0.05;
        while y <= hi[1] - 0.05 {
            let d = (x - at.x).hypot(y - at.y);
            if d >= PLACE_AWAY {
                let mut p = *pose;
                p.translation.vector.x = x;
                p.translation.vector.y = y;
                out.push((d, rummage_geom::Pose::from_isometry(&p)));
            }
            y += PLACE_STEP;
        }
        x += PLACE_STEP;
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out.into_iter().map(|(_, p)| p).collect()
}

/// Plans a pick of every recognised object of every problem (and, after
/// each successful pick, a place elsewhere on the table) and measures.
pub fn bench_motion(
    planner: &Planner,
    problems: &[MotionProblem],
    resolution: PlanResolution,
    seed: u64,
) -> MotionFigures {
    let mut f = MotionFigures {
        problems: problems.len(),
        ..Default::default()
    };
    let (mut pick_ms, mut pick_ok_ms, mut verify_ms, mut ik_ms) = (vec![], vec![], vec![], vec![]);
    let mut place_ms = vec![];
    let mut build_ms = vec![];
    let mut phases = PhaseTimes::default();
    let (mut ik_s, mut ik_calls) = (0.0, 0u64);
    let (mut checks, mut check_s) = (0u64, 0.0);
    let mut add = |st: &PlanStats| {
        ik_s += st.ik_s;
        ik_calls += st.ik_calls;
    };
    for (pi, p) in problems.iter().enumerate() {
        let t = Instant::now();
        let scene = match PlanningScene::build(
            &p.library,
            &p.objects,
            Some(&p.map),
            &planner.config().scene_rules(),
        ) {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("bench problem {pi}: {e}");
                continue;
            }
        };
        build_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let req = |goal, start: &[f64], held, s: u64| PlanRequest {
            request_id: s,
            map_version: scene.map_version(),
            objects_version: scene.objects_version(),
            start: start.to_vec(),
            held,
            goal,
            resolution,
            seed: seed.wrapping_add(s),
            budget_ms: 0,
            strict_unseen: false,
        };
        for (oi, o) in scene.objects().iter().enumerate() {
            let s = (pi * 1000 + oi) as u64;
            let feasible = match planner.plan(
                &scene,
                &req(PlanGoal::GraspCheck { object: o.id }, &p.start, None, s),
            ) {
                PlanOutcome::Planned(r) => r.grasp_report.is_some_and(|r| r.feasible > 0),
                PlanOutcome::Failed(_) => false,
            };
            f.picks += 1;
            let t = Instant::now();
            let (out, st) = planner.plan_with_stats(
                &scene,
                &req(PlanGoal::Pick { object: o.id }, &p.start, None, s),
            );
            let ms = t.elapsed().as_secs_f64() * 1e3;
            pick_ms.push(ms);
            tracing::debug!(
                "problem {pi} pick {}: feasible {feasible}, planned {}, {ms:.1} ms \
                 (setup {:.1}, grasps {:.1}, IK {:.1}, transit {:.1}, lift {:.1}, report {:.1}, \
                 verify {:.1} ms), {} grasps, {} config / {} motion / {} exact \
                 checks, {} RRT iterations",
                o.id,
                matches!(out, PlanOutcome::Planned(_)),
                st.setup_s * 1e3,
                st.grasps_s * 1e3,
                st.ik_s * 1e3,
                st.transit_s * 1e3,
                st.lift_s * 1e3,
                st.report_s * 1e3,
                st.verify_s * 1e3,
                st.grasps_evaluated,
                st.config_checks,
                st.motion_checks,
                st.exact_checks,
                st.rrt_iterations
            );
            ik_ms.push(st.ik_s * 1e3);
            for (sum, v) in [
                (&mut phases.setup, st.setup_s),
                (&mut phases.grasps, st.grasps_s),
                (&mut phases.transit, st.transit_s),
                (&mut phases.lift, st.lift_s),
                (&mut phases.report, st.report_s),
                (&mut phases.verify, st.verify_s),
            ] {
                *sum += v * 1e3;
            }
            add(&st);
            if feasible {
                f.picks_feasible += 1;
            }
            let ok = match out {
                PlanOutcome::Planned(ok) => ok,
                PlanOutcome::Failed(e) => {
                    if feasible {
                        tracing::debug!("bench problem {pi}: pick of {} failed: {e:?}", o.id);
                    }
                    continue;
                }
            };
            if feasible {
                f.picks_planned += 1;
            }
            pick_ok_ms.push(ms);
            verify_ms.push(st.verify_s * 1e3);
            let (Some(lift), Some(grasp)) = (ok.trajectory.points.last(), ok.grasp) else {
                continue;
            };
            let held = HeldObject {
                object: o.id,
                tool_to_object: grasp,
                shape: None,
            };
            let goal = PlanGoal::Place {
                object: o.id,
                candidates: place_candidates(&p.map.grid, &o.pose),
                keep_reachable: vec![],
            };
            f.places += 1;
            let t = Instant::now();
            let (out, st) =
                planner.plan_with_stats(&scene, &req(goal, &lift.positions, Some(held), s));
            place_ms.push(t.elapsed().as_secs_f64() * 1e3);
            add(&st);
            if matches!(out, PlanOutcome::Planned(_)) {
                f.places_planned += 1;
            }
        }
        // Raw fast-check throughput.
        let cm = planner.collision_model();
        let mut rng = SplitMix64::new(seed ^ pi as u64);
        let qs: Vec<Vec<f64>> = (0..2000)
            .map(|_| cm.model().random_config(&mut rng))
            .collect();
        let o = CheckOptions::default();
        let t = Instant::now();
        let mut free = 0usize;
        for q in &qs {
            free += cm.check_config(scene.environment(), q, &o).is_free() as usize;
        }
        check_s += t.elapsed().as_secs_f64();
        checks += qs.len() as u64;
        std::hint::black_box(free);
    }
    f.success_rate = if f.picks_feasible > 0 {
        f.picks_planned as f64 / f.picks_feasible as f64
    } else {
        0.0
    };
    f.pick_plan_ms_median = percentile(&mut pick_ms, 0.5);
    f.pick_plan_ms_p95 = percentile(&mut pick_ms, 0.95);
    f.pick_plan_ms_median_planned = percentile(&mut pick_ok_ms, 0.5);
    f.pick_verify_ms_median = percentile(&mut verify_ms, 0.5);
    f.pick_ik_ms_median = percentile(&mut ik_ms, 0.5);
    f.ik_us_mean = if ik_calls > 0 {
        ik_s / ik_calls as f64 * 1e6
    } else {
        0.0
    };
    f.place_plan_ms_median = percentile(&mut place_ms, 0.5);
    f.place_plan_ms_p95 = percentile(&mut place_ms, 0.95);
    f.checks_per_s = if check_s > 0.0 {
        checks as f64 / check_s
    } else {
        0.0
    };
    f.scene_build_ms_median = percentile(&mut build_ms, 0.5);
    let n = f.picks.max(1) as f64;
    for v in [
        &mut phases.setup,
        &mut phases.grasps,
        &mut phases.transit,
        &mut phases.lift,
        &mut phases.report,
        &mut phases.verify,
    ] {
        *v /= n;
    }
    f.pick_phase_ms_mean = phases;
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn place_candidates_cover_the_table_nearest_first_away_from_the_old_spot() {
        let grid = crate::synthetic::paper_grid();
        let pose = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(0.80, 0.10, 0.95),
            nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4),
        );
        let c = place_candidates(&grid, &pose);
        assert!(c.len() > 20, "{}", c.len());
        let hi = grid.max_corner();
        let mut last = 0.0;
        for p in &c {
            let iso = p.to_isometry();
            let t = iso.translation.vector;
            let d = (t.x - 0.80).hypot(t.y - 0.10);
            assert!(d >= PLACE_AWAY && d + 1e-12 >= last, "{d} after {last}");
            last = d;
            assert!(t.x >= grid.origin[0] + 0.05 - 1e-9 && t.x <= hi[0] - 0.05 + 1e-9);
            assert!(t.y >= grid.origin[1] + 0.05 - 1e-9 && t.y <= hi[1] - 0.05 + 1e-9);
            // Same height and orientation as where it stood.
            assert!((t.z - 0.95).abs() < 1e-9);
            assert!(iso.rotation.angle_to(&pose.rotation) < 1e-9);
        }
    }
}
