//! Completeness-oracle suite: the RC pipeline and the random baseline on
//! generated grid-world instances, checked against an exhaustive search.
//!
//! For every instance of `gridgen::suite(SEED, n)` the oracle decides
//! solvability and the minimum action count; then every algorithm runs on a
//! fresh [`GridWorld`] and the suite checks that
//!
//! - `rc-heuristic` and `rc-uniform` retrieve the target on every instance
//!   the oracle calls solvable;
//! - every algorithm fails (and the report lists its failure reason) on
//!   every instance the oracle calls unsolvable;
//! - no algorithm ever uses fewer actions than the oracle's minimum (for the
//!   random baseline this is the "never better than the oracle" check);
//! - no run commits a safety violation.
//!
//! It prints, per algorithm, the success counts and the ratio of the
//! pipeline's actions to the oracle's minimum (mean and worst). Actions
//! are counted as the oracle counts them: one per executed pick (with its
//! place, or its lift out of view and put-down) plus one for the retrieve.
//! Instances the oracle leaves undecided (node budget) are counted and
//! excluded from the checks.
//!
//! CI runs the first 30 instances (`oracle_suite`). The full suite of 200
//! runs on demand, either way:
//!
//! ```text
//! RUMMAGE_ORACLE_FULL=1 cargo test -p rummage-task-planner --test oracle -- --nocapture
//! cargo test -p rummage-task-planner --test oracle -- --ignored --nocapture
//! ```
//!
//! `RUMMAGE_ORACLE_INSTANCES=N` picks any other count;
//! `RUMMAGE_ORACLE_VERBOSE=1` prints one line per run.

use rummage_geom::{Mask2, Shape};
use rummage_msgs::map::{VoxelMap, VoxelState};
use rummage_msgs::task::{ActionOutcome, Algorithm, TargetSpec, TaskRequest};
use rummage_task_planner::gridgen;
use rummage_task_planner::gridworld::{object_id, GridWorld, Instance, Layout, Placed, Spot, View};
use rummage_task_planner::oracle::{self, Verdict};
use rummage_task_planner::{run, PlannerConfig};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Suite seed.
const SEED: u64 = 2024;
/// Instances in CI.
const CI_INSTANCES: usize = 30;
/// Instances in full mode.
const FULL_INSTANCES: usize = 200;
/// Iteration cap of every run: generous against oracle minima of at most
/// a handful of actions; unsolvable instances the pipeline cannot detect
/// (it juggles objects) end here with "iteration limit".
const MAX_ITERATIONS: u64 = 100;

const ALGORITHMS: [Algorithm; 3] = [
    Algorithm::RcHeuristic,
    Algorithm::RcUniform,
    Algorithm::Random,
];

fn config() -> PlannerConfig {
    PlannerConfig {
        max_iterations: MAX_ITERATIONS,
        ..PlannerConfig::default()
    }
}

/// One run's result.
struct Run {
    success: bool,
    failure: Option<String>,
    actions: u32,
    iterations: u64,
    violations: Vec<String>,
    world: GridWorld,
    log: Vec<String>,
}

fn run_one(inst: &Instance, algorithm: Algorithm, seed: u64) -> Run {
    let mut world = GridWorld::new(inst.clone());
    let req = TaskRequest {
        target: TargetSpec::Name("target".into()),
        algorithm: Some(algorithm),
        seed: Some(seed),
        time_limit_s: None,
        prior: None,
    };
    let out = run(&mut world, &req, &config(), &mut |_, _| {});
    let executed: Vec<_> = out
        .state
        .actions
        .iter()
        .filter(|a| a.outcome == ActionOutcome::Executed)
        .collect();
    let actions = executed
        .iter()
        .filter(|a| a.kind == "pick" || a.kind == "retrieve")
        .count() as u32;
    let log = executed
        .iter()
        .map(|a| format!("i{} {}: {}", a.iteration, a.kind, a.description))
        .collect();
    Run {
        success: out.success && world.retrieved == Some(inst.target),
        failure: out.failure.clone(),
        actions,
        iterations: out.iterations,
        violations: world.violations.clone(),
        world,
        log,
    }
}

/// The oracle's verdict from where a run ended (the held object, if any,
/// put back where it came from).
fn verdict_after(run: &Run) -> Verdict {
    let w = &run.world;
    let mut layout: Layout = w.layout;
    if let (Some(h), Some(o)) = (w.held, w.origin) {
        layout.set(h, Some(o));
    }
    oracle::solve_from(&w.instance, &layout, w.known, oracle::DEFAULT_BUDGET)
}

#[derive(Default)]
struct AlgStats {
    solvable_runs: u32,
    solvable_ok: u32,
    unsolvable_runs: u32,
    unsolvable_failed: u32,
    reasons: BTreeMap<String, u32>,
    ratios: Vec<(f64, String)>,
    max_iterations_ok: u64,
    seconds: f64,
}

fn short_reason(r: &str) -> String {
    if let Some(rest) = r.strip_prefix("infeasible up to resolution ") {
        let tail = rest.split_once(": ").map_or(rest, |(_, t)| t);
        format!("infeasible (detected): {tail}")
    } else {
        r.to_string()
    }
}

/// Runs every algorithm on every decided instance, on up to two threads
/// (results do not depend on the thread count: each run is deterministic).
fn run_all(instances: &[Instance], verdicts: &[Verdict]) -> Vec<Vec<(Algorithm, Run, f64)>> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(2);
    let next = AtomicUsize::new(0);
    let done = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= instances.len() {
                    break;
                }
                let mut runs = Vec::new();
                if !matches!(verdicts[i], Verdict::Undecided { .. }) {
                    for alg in ALGORITHMS {
                        let t = Instant::now();
                        let r = run_one(&instances[i], alg, i as u64);
                        runs.push((alg, r, t.elapsed().as_secs_f64()));
                    }
                }
                done.lock()
                    .expect("no panics while holding")
                    .push((i, runs));
            });
        }
    });
    let mut done = done.into_inner().expect("no panics while holding");
    done.sort_by_key(|d| d.0);
    done.into_iter().map(|d| d.1).collect()
}

fn run_suite(count: usize) {
    let t0 = Instant::now();
    let instances = gridgen::suite(SEED, count);
    let mut verdicts = Vec::with_capacity(count);
    let mut families: BTreeMap<(String, &'static str), u32> = BTreeMap::new();
    let t_oracle = Instant::now();
    for inst in &instances {
        let v = oracle::solve(inst, oracle::DEFAULT_BUDGET);
        let kind = match v {
            Verdict::Solvable { .. } => "solvable",
            Verdict::Unsolvable { .. } => "unsolvable",
            Verdict::Undecided { .. } => "undecided",
        };
        *families
            .entry((inst.family.name().to_string(), kind))
            .or_default() += 1;
        verdicts.push(v);
    }
    let oracle_s = t_oracle.elapsed().as_secs_f64();
    let mut stats: Vec<(Algorithm, AlgStats)> = ALGORITHMS
        .iter()
        .map(|&a| (a, AlgStats::default()))
        .collect();
    let mut problems: Vec<String> = Vec::new();
    let mut undecided = 0;
    let mut min_hist: BTreeMap<u32, u32> = BTreeMap::new();
    let verbose = std::env::var("RUMMAGE_ORACLE_VERBOSE").is_ok_and(|v| v == "1");
    let all_runs = run_all(&instances, &verdicts);
    for ((inst, verdict), runs) in instances.iter().zip(&verdicts).zip(all_runs) {
        if matches!(verdict, Verdict::Undecided { .. }) {
            undecided += 1;
            continue;
        }
        if let Some(m) = verdict.min_actions() {
            *min_hist.entry(m).or_default() += 1;
        }
        for (alg, r, secs) in runs {
            let s = &mut stats.iter_mut().find(|e| e.0 == alg).expect("listed").1;
            s.seconds += secs;
            if verbose {
                eprintln!(
                    "  run {} {alg}: {} in {} actions, {} iterations, {secs:.2} s; oracle: {}",
                    inst.name,
                    if r.success { "retrieved" } else { "failed" },
                    r.actions,
                    r.iterations,
                    verdict.describe()
                );
            }
            let picture = || inst.render(&inst.layout(), u16::MAX);
            if !r.violations.is_empty() {
                problems.push(format!(
                    "SAFETY {} {alg}: {:?}\n{}",
                    inst.name,
                    r.violations,
                    picture()
                ));
            }
            match verdict {
                Verdict::Solvable {
                    min_actions, plan, ..
                } => {
                    s.solvable_runs += 1;
                    if r.success {
                        s.solvable_ok += 1;
                        s.max_iterations_ok = s.max_iterations_ok.max(r.iterations);
                        s.ratios
                            .push((r.actions as f64 / *min_actions as f64, inst.name.clone()));
                        if r.actions < *min_actions {
                            problems.push(format!(
                                "BELOW ORACLE {} {alg}: {} actions < oracle minimum {min_actions}\n{}\n{}",
                                inst.name,
                                r.actions,
                                picture(),
                                r.log.join("\n")
                            ));
                        }
                    } else if alg != Algorithm::Random {
                        let after = verdict_after(&r);
                        let w = &r.world;
                        problems.push(format!(
                            "COMPLETENESS {} {alg}: failed ({:?}) on an instance the oracle solves in {min_actions} (plan {plan:?}); from the final state the oracle says: {}\nstart:\n{}\nend:\n{}\nexecuted:\n{}",
                            inst.name,
                            r.failure,
                            after.describe(),
                            picture(),
                            inst.render(&w.layout, w.known),
                            r.log.join("\n")
                        ));
                    }
                }
                Verdict::Unsolvable { .. } => {
                    s.unsolvable_runs += 1;
                    if r.success {
                        problems.push(format!(
                            "ORACLE {} {alg}: retrieved the target on an instance the oracle calls unsolvable\n{}\n{}",
                            inst.name,
                            picture(),
                            r.log.join("\n")
                        ));
                    } else {
                        s.unsolvable_failed += 1;
                        *s.reasons
                            .entry(short_reason(r.failure.as_deref().unwrap_or("?")))
                            .or_default() += 1;
                    }
                }
                Verdict::Undecided { .. } => unreachable!(),
            }
        }
    }
    let elapsed = t0.elapsed().as_secs_f64();
    eprintln!(
        "oracle suite: {count} instances (seed {SEED}), oracle {oracle_s:.2} s, total {elapsed:.1} s"
    );
    let solvable = verdicts
        .iter()
        .filter(|v| matches!(v, Verdict::Solvable { .. }))
        .count();
    let unsolvable = verdicts
        .iter()
        .filter(|v| matches!(v, Verdict::Unsolvable { .. }))
        .count();
    eprintln!("  verdicts: {solvable} solvable, {unsolvable} unsolvable, {undecided} undecided (excluded)");
    for ((family, kind), n) in &families {
        eprintln!("    {family:<15} {kind:<11} {n}");
    }
    eprintln!("  oracle minimum actions (solvable): {min_hist:?}");
    for (alg, s) in &stats {
        let (mean, worst) = if s.ratios.is_empty() {
            (f64::NAN, (f64::NAN, String::new()))
        } else {
            let mean = s.ratios.iter().map(|r| r.0).sum::<f64>() / s.ratios.len() as f64;
            let worst = s
                .ratios
                .iter()
                .cloned()
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap_or((f64::NAN, String::new()));
            (mean, worst)
        };
        eprintln!(
            "  {alg:<12} solvable: {}/{} retrieved; unsolvable: {}/{} reported failure; actions/oracle-minimum mean {mean:.2} worst {:.2} ({}); most iterations on a success {}; {:.1} s",
            s.solvable_ok,
            s.solvable_runs,
            s.unsolvable_failed,
            s.unsolvable_runs,
            worst.0,
            worst.1,
            s.max_iterations_ok,
            s.seconds
        );
        for (reason, n) in &s.reasons {
            eprintln!("      failure reason on unsolvable: {n} × {reason}");
        }
    }
    assert!(
        solvable > 0 && unsolvable > 0,
        "the suite must hold both verdicts"
    );
    assert!(
        problems.is_empty(),
        "{} problem(s):\n\n{}",
        problems.len(),
        problems.join("\n\n")
    );
}

fn instances_from_env() -> usize {
    if let Some(n) = std::env::var("RUMMAGE_ORACLE_INSTANCES")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        return n;
    }
    match std::env::var("RUMMAGE_ORACLE_FULL").as_deref() {
        Ok("1") | Ok("true") | Ok("yes") => FULL_INSTANCES,
        _ => CI_INSTANCES,
    }
}

/// The CI suite (30 instances), or the full one with
/// `RUMMAGE_ORACLE_FULL=1` (200), or `RUMMAGE_ORACLE_INSTANCES=N`.
#[test]
fn oracle_suite() {
    run_suite(instances_from_env());
}

/// The full suite (200 instances), on demand:
/// `cargo test -p rummage-task-planner --test oracle -- --ignored --nocapture`.
#[test]
#[ignore = "full oracle suite (200 instances); run on demand"]
fn oracle_suite_full() {
    run_suite(FULL_INSTANCES);
}

/// The sampler and the grid agree: on states reached by random legal
/// moves, every legal destination spot of a lifted object receives
/// collision-free table candidates (the pipeline's default padding, yaw
/// steps and stride of level 0), every candidate snaps to a legal spot, and
/// candidates on the map before the pick (TryMoveOne's) are legal too.
///
/// The candidates are those `placement::table_placements` draws from (the
/// top-down mask of blocked columns correlated with the padded footprint at
/// every yaw step, centres on the stride lattice), rebuilt here from the
/// public geometry primitives so the test does not depend on the sampler's
/// parameter structs.
#[test]
fn every_legal_spot_admits_a_pipeline_placement() {
    let cfg = PlannerConfig::default();
    let lvl = cfg.level(0);
    let grid = GridWorld::map_grid();
    let instances = if instances_from_env() > CI_INSTANCES {
        instances_from_env()
    } else {
        20
    };
    let mut checked = 0;
    let mut rng_state = 12345u64;
    let mut next = || {
        rng_state = rng_state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (rng_state >> 33) as usize
    };
    for inst in gridgen::suite(SEED, instances) {
        let world = GridWorld::new(inst.clone());
        let mut layout = inst.layout();
        let known = u16::MAX;
        // A short random walk of legal moves, checking every state on it.
        for _step in 0..3 {
            let v = View::new(&inst, layout);
            let movable: Vec<usize> = (0..inst.len()).filter(|&k| v.pickable(k)).collect();
            if movable.is_empty() {
                break;
            }
            for &k in &movable {
                let shape = Shape::Box {
                    size: inst.objects[k].kind.size(),
                };
                let spots = |states: &[VoxelState]| {
                    let mask = VoxelMap::top_down_mask(&grid, states, &[object_id(k)]);
                    let steps = lvl.box_yaw_steps.max(1);
                    let stride = lvl.stride.max(1);
                    let mut got = 0u32;
                    for s in 0..steps {
                        let yaw = std::f64::consts::PI * s as f64 / steps as f64;
                        let kernel =
                            Mask2::footprint(&shape, yaw, grid.resolution, cfg.footprint_padding);
                        for (i, j) in mask.free_placements(&kernel) {
                            if i % stride == 0 && j % stride == 0 {
                                let c = grid.center([i, j, 0]);
                                let spot = Spot::containing(c.x, c.y).expect("inside the grid");
                                got |= 1 << spot.0;
                            }
                        }
                    }
                    got
                };
                let mut lifted = layout;
                lifted.set(k, None);
                let legal = View::new(&inst, lifted).destinations();
                let (lifted_states, _) = world.map_states(&lifted, known);
                let got = spots(&lifted_states);
                assert_eq!(
                    got,
                    legal,
                    "{}: object {} lifted: candidate spots {got:#x} vs legal {legal:#x}\n{}",
                    inst.name,
                    k + 1,
                    inst.render(&lifted, known)
                );
                let (before, _) = world.map_states(&layout, known);
                let pre = spots(&before);
                assert_eq!(
                    pre & !legal,
                    0,
                    "{}: TryMoveOne's map proposes illegal spots",
                    inst.name
                );
                checked += 1;
            }
            let k = movable[next() % movable.len()];
            let mut lifted = layout;
            lifted.set(k, None);
            let legal = View::new(&inst, lifted).destinations();
            let choices: Vec<u8> = Spot::all()
                .map(|s| s.0)
                .filter(|s| legal & (1 << s) != 0)
                .collect();
            if choices.is_empty() {
                break;
            }
            let s = choices[next() % choices.len()];
            lifted.set(
                k,
                Some(Placed {
                    spot: Spot(s),
                    level: 0,
                }),
            );
            layout = lifted;
        }
    }
    assert!(checked > 50, "{checked}");
}
