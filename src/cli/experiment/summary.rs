//! The paper's table from `results.csv`: success rate and time-outs per
//! object count and algorithm, then means on the commonly solved trials
//! (the scenes every algorithm solved), the moves per success (median, p90,
//! how often no object moved more than twice), rc-heuristic's moves against
//! clairvoyant's, and the safety totals.

use super::results::TrialRow;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt::Write as _;

/// Trial counts of one (object count, algorithm).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Trials recorded.
    pub trials: usize,
    /// Targets retrieved.
    pub successes: usize,
    /// Trials stopped at the time limit (or killed at the hard limit).
    pub timeouts: usize,
    /// Trials without a report (crashed or killed).
    pub errors: usize,
}

impl Counts {
    /// Success rate in percent (`None` without trials).
    pub fn success_pct(&self) -> Option<f64> {
        (self.trials > 0).then(|| 100.0 * self.successes as f64 / self.trials as f64)
    }
}

/// Means over the commonly solved scenes of one (object count, algorithm).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Means {
    /// Actions executed.
    pub actions: f64,
    /// Planning time (s).
    pub planning_s: f64,
    /// Simulated execution time (s).
    pub execution_s: f64,
    /// Wall-clock time (s).
    pub wall_s: f64,
}

/// Safety totals of one algorithm over all its trials.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Safety {
    /// Trials.
    pub trials: usize,
    /// Ground-truth collisions.
    pub collisions: u64,
    /// Refused trajectories.
    pub refusals: u64,
    /// Of those, the map pre-flight's.
    pub map_refusals: u64,
    /// Trials without a report.
    pub errors: usize,
}

/// Moves over the successes of one (object count, algorithm) that have a
/// move count (rows of an older `results.csv` have none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveStats {
    /// Successes with a move count.
    pub successes: usize,
    /// Median moves ([`median`]).
    pub median: f64,
    /// 90th percentile of moves ([`p90`]).
    pub p90: f64,
    /// Of those successes, how many moved no object more than twice.
    pub at_most_twice: usize,
}

impl MoveStats {
    /// The statistics of successes' (moves, most moves of one object);
    /// `None` without any.
    pub fn of(successes: &[(u64, u64)]) -> Option<MoveStats> {
        let moves: Vec<f64> = successes.iter().map(|&(m, _)| m as f64).collect();
        Some(MoveStats {
            successes: successes.len(),
            median: median(&moves)?,
            p90: p90(&moves)?,
            at_most_twice: successes.iter().filter(|&&(_, one)| one <= 2).count(),
        })
    }

    /// Percentage of successes that moved no object more than twice.
    pub fn at_most_twice_pct(&self) -> f64 {
        100.0 * self.at_most_twice as f64 / self.successes.max(1) as f64
    }
}

/// The median (the mean of the two middle values of an even count);
/// `None` for no values.
pub fn median(xs: &[f64]) -> Option<f64> {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
    }
}

/// The 90th percentile by nearest rank: the smallest value that at least
/// 90 % of the values do not exceed (`sorted[⌈0.9 n⌉ − 1]`); `None` for no
/// values.
pub fn p90(xs: &[f64]) -> Option<f64> {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = (v.len() * 9).div_ceil(10);
    v.get(rank.checked_sub(1)?).copied()
}

/// rc-heuristic's moves over clairvoyant's on one scene both solved:
/// `max(h, 1) / max(c, 1)`, so a scene either solves without a move counts
/// as if it took one (no division by zero; 0 against 0 is 1).
pub fn move_ratio(heuristic: u64, clairvoyant: u64) -> f64 {
    heuristic.max(1) as f64 / clairvoyant.max(1) as f64
}

/// The median [`move_ratio`] of one object count's scenes that both
/// rc-heuristic and clairvoyant solved (with move counts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ratio {
    /// Scenes solved by both.
    pub scenes: usize,
    /// Median of the ratios.
    pub median: f64,
}

/// The algorithm whose moves are compared with the yardstick's.
pub const RATIO_OF: &str = "rc-heuristic";
/// The yardstick.
pub const RATIO_TO: &str = "clairvoyant";

/// Everything `summary.md` and the plots show.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// Algorithms: rc-heuristic, rc-uniform, random (those present), then
    /// any other name in order of first appearance.
    pub algorithms: Vec<String>,
    /// Object counts, ascending.
    pub objects: Vec<usize>,
    /// Counts per (object count, algorithm).
    pub counts: HashMap<(usize, String), Counts>,
    /// Distinct scenes per object count.
    pub scenes: BTreeMap<usize, usize>,
    /// Scenes that every algorithm solved, per object count.
    pub common: BTreeMap<usize, usize>,
    /// Means on those scenes per (object count, algorithm); absent where
    /// no scene was commonly solved.
    pub common_means: HashMap<(usize, String), Means>,
    /// Safety totals per algorithm.
    pub safety: BTreeMap<String, Safety>,
    /// Trials without a report, for the list at the end.
    pub errors: Vec<TrialRow>,
    /// (moves, most moves of one object) of every success with move
    /// counts, per (object count, algorithm), in row order.
    pub success_moves: HashMap<(usize, String), Vec<(u64, u64)>>,
    /// rc-heuristic ÷ clairvoyant moves per object count, where some scene
    /// was solved by both.
    pub ratios: BTreeMap<usize, Ratio>,
}

impl Summary {
    /// The counts of (n, algorithm), zero when none.
    pub fn counts_of(&self, n: usize, alg: &str) -> Counts {
        self.counts
            .get(&(n, alg.to_string()))
            .copied()
            .unwrap_or_default()
    }

    /// The commonly-solved means of (n, algorithm).
    pub fn means_of(&self, n: usize, alg: &str) -> Option<Means> {
        self.common_means.get(&(n, alg.to_string())).copied()
    }

    /// The moves of (n, algorithm)'s successes.
    pub fn moves_of(&self, n: usize, alg: &str) -> &[(u64, u64)] {
        self.success_moves
            .get(&(n, alg.to_string()))
            .map_or(&[], Vec::as_slice)
    }

    /// The move statistics of (n, algorithm)'s successes.
    pub fn move_stats(&self, n: usize, alg: &str) -> Option<MoveStats> {
        MoveStats::of(self.moves_of(n, alg))
    }
}

/// Per object count, the median [`move_ratio`] over the scenes whose
/// [`RATIO_OF`] and [`RATIO_TO`] rows are both successes with move counts.
fn ratios(rows: &[TrialRow]) -> BTreeMap<usize, Ratio> {
    let moves_of = |alg: &str| -> HashMap<&str, (usize, u64)> {
        rows.iter()
            .filter(|r| r.algorithm == alg && r.success)
            .filter_map(|r| Some((r.scene.as_str(), (r.objects, r.moves?))))
            .collect()
    };
    let (h, c) = (moves_of(RATIO_OF), moves_of(RATIO_TO));
    let mut per_n: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
    for (scene, &(n, hm)) in &h {
        if let Some(&(_, cm)) = c.get(scene) {
            per_n.entry(n).or_default().push(move_ratio(hm, cm));
        }
    }
    per_n
        .into_iter()
        .filter_map(|(n, v)| {
            Some((
                n,
                Ratio {
                    scenes: v.len(),
                    median: median(&v)?,
                },
            ))
        })
        .collect()
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, k) = xs.fold((0.0, 0usize), |(s, k), x| (s + x, k + 1));
    if k == 0 {
        f64::NAN
    } else {
        s / k as f64
    }
}

/// Computes the summary of a set of rows (one per trial; see
/// [`super::results::read`], which keeps the last row of a repeated trial).
///
/// A scene is *commonly solved* when every algorithm of the results has a
/// successful row on it; a scene an algorithm has not run yet is not.
pub fn summarize(rows: &[TrialRow]) -> Summary {
    let mut s = Summary::default();
    for r in rows {
        if !s.algorithms.contains(&r.algorithm) {
            s.algorithms.push(r.algorithm.clone());
        }
    }
    // The command line's default order whatever order trials finished in;
    // other names after, as they appear.
    const ORDER: [&str; 4] = ["rc-heuristic", "rc-uniform", "random", "clairvoyant"];
    s.algorithms
        .sort_by_key(|a| ORDER.iter().position(|o| o == a).unwrap_or(ORDER.len()));
    let objects: BTreeSet<usize> = rows.iter().map(|r| r.objects).collect();
    s.objects = objects.into_iter().collect();

    // scene -> (objects, algorithms that solved it)
    let mut solved: BTreeMap<&str, (usize, BTreeSet<&str>)> = BTreeMap::new();
    for r in rows {
        let c = s
            .counts
            .entry((r.objects, r.algorithm.clone()))
            .or_default();
        c.trials += 1;
        c.successes += usize::from(r.success);
        c.timeouts += usize::from(r.timed_out);
        c.errors += usize::from(r.is_error());
        let safety = s.safety.entry(r.algorithm.clone()).or_default();
        safety.trials += 1;
        safety.collisions += r.collisions.unwrap_or(0);
        safety.refusals += r.refusals.unwrap_or(0);
        safety.map_refusals += r.map_refusals.unwrap_or(0);
        safety.errors += usize::from(r.is_error());
        if r.is_error() {
            s.errors.push(r.clone());
        }
        if let (true, Some(m)) = (r.success, r.moves) {
            s.success_moves
                .entry((r.objects, r.algorithm.clone()))
                .or_default()
                .push((m, r.max_moves_one_object.unwrap_or(0)));
        }
        let e = solved
            .entry(r.scene.as_str())
            .or_insert_with(|| (r.objects, BTreeSet::new()));
        if r.success {
            e.1.insert(r.algorithm.as_str());
        }
    }
    for (n, _) in solved.values() {
        *s.scenes.entry(*n).or_default() += 1;
    }
    s.ratios = ratios(rows);
    let common: BTreeSet<&str> = solved
        .iter()
        .filter(|(_, (_, algs))| s.algorithms.iter().all(|a| algs.contains(a.as_str())))
        .map(|(scene, _)| *scene)
        .collect();
    for &n in &s.objects {
        let k = solved
            .iter()
            .filter(|(scene, (m, _))| *m == n && common.contains(*scene))
            .count();
        s.common.insert(n, k);
        if k == 0 {
            continue;
        }
        for alg in &s.algorithms {
            let on: Vec<&TrialRow> = rows
                .iter()
                .filter(|r| {
                    r.objects == n && &r.algorithm == alg && common.contains(r.scene.as_str())
                })
                .collect();
            s.common_means.insert(
                (n, alg.clone()),
                Means {
                    actions: mean(on.iter().filter_map(|r| r.actions).map(|a| a as f64)),
                    planning_s: mean(on.iter().filter_map(|r| r.planning_s)),
                    execution_s: mean(on.iter().filter_map(|r| r.execution_s)),
                    wall_s: mean(on.iter().filter_map(|r| r.wall_s)),
                },
            );
        }
    }
    s
}

fn table_header(out: &mut String, first: &str, algorithms: &[String]) {
    let _ = writeln!(out, "| {first} | {} |", algorithms.join(" | "));
    let _ = writeln!(out, "|---:|{}", "---:|".repeat(algorithms.len()));
}

/// A table of one cell per (object count, algorithm), made by `cell` from
/// that pair's [`Counts`].
fn counts_table(out: &mut String, s: &Summary, cell: impl Fn(Counts) -> String) {
    table_header(out, "objects", &s.algorithms);
    for &n in &s.objects {
        let cells: Vec<String> = s
            .algorithms
            .iter()
            .map(|a| cell(s.counts_of(n, a)))
            .collect();
        let _ = writeln!(out, "| {n} | {} |", cells.join(" | "));
    }
}

/// The moves tables: median and p90 per success, the share of successes
/// that moved no object more than twice, and rc-heuristic ÷ clairvoyant.
fn moves_section(out: &mut String, s: &Summary) {
    let _ = writeln!(
        out,
        "## Moves per success\n\n\
         Moves are executed relocations (picks that ended in a place or a \
         put-back; the retrieve not counted), over every success of the object \
         count and algorithm: median / p90 (nearest rank: the smallest count \
         that at least 90 % of the successes do not exceed), then the number of \
         successes counted.\n"
    );
    moves_table(out, s, |m| {
        format!(
            "{} / {} ({})",
            fmt_num(m.median),
            fmt_num(m.p90),
            m.successes
        )
    });
    let _ = writeln!(
        out,
        "\n### Successes that moved no object more than twice\n"
    );
    moves_table(out, s, |m| {
        format!(
            "{:.0} % ({}/{})",
            m.at_most_twice_pct(),
            m.at_most_twice,
            m.successes
        )
    });
    if s.ratios.is_empty() {
        let _ = writeln!(out);
        return;
    }
    let _ = writeln!(
        out,
        "\n### {RATIO_OF} moves ÷ {RATIO_TO} moves\n\n\
         Per scene solved by both, max(h, 1) / max(c, 1) with h and c the two \
         algorithms' moves (a retrieval without a move counts as one, so the \
         ratio is always defined); the median over those scenes.\n\n\
         | objects | scenes | median ratio |\n|---:|---:|---:|"
    );
    for (n, r) in &s.ratios {
        let _ = writeln!(out, "| {n} | {} | {:.2} |", r.scenes, r.median);
    }
    let _ = writeln!(out);
}

/// One table of the moves section: a row per object count, a cell per
/// algorithm made by `cell` from its move statistics ("–" without successes).
fn moves_table(out: &mut String, s: &Summary, cell: impl Fn(&MoveStats) -> String) {
    table_header(out, "objects", &s.algorithms);
    for &n in &s.objects {
        let cells: Vec<String> = s
            .algorithms
            .iter()
            .map(|a| s.move_stats(n, a).map_or("–".into(), |m| cell(&m)))
            .collect();
        let _ = writeln!(out, "| {n} | {} |", cells.join(" | "));
    }
}

/// A whole number without decimals, anything else with one.
fn fmt_num(x: f64) -> String {
    if x.fract() == 0.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

/// `summary.md`: the tables, the trials without a report, how the seeds
/// were chosen and the command lines that produced the results.
pub fn to_markdown(s: &Summary, commands: &[String]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Experiment results\n");
    let total: usize = s.counts.values().map(|c| c.trials).sum();
    let _ = writeln!(
        out,
        "{total} trials: {} algorithm(s) on {} scene(s) ({} object counts). \
         Regenerated from `results.csv` by `rummage experiment`.\n",
        s.algorithms.len(),
        s.scenes.values().sum::<usize>(),
        s.objects.len()
    );

    let _ = writeln!(out, "## Success rate\n");
    counts_table(&mut out, s, |c| match c.success_pct() {
        Some(p) => format!("{p:.0} % ({}/{})", c.successes, c.trials),
        None => "–".into(),
    });

    let _ = writeln!(out, "\n## Time-outs\n");
    counts_table(&mut out, s, |c| {
        if c.trials == 0 {
            "–".into()
        } else {
            format!("{}/{}", c.timeouts, c.trials)
        }
    });

    let _ = writeln!(
        out,
        "\n## On the commonly solved scenes\n\n\
         Means over the scenes that every algorithm solved (`scenes` of the \
         object count's scenes).\n"
    );
    type Pick = fn(&Means) -> f64;
    let metrics: [(&str, Pick, usize, &str); 4] = [
        ("Actions", |m| m.actions, 1, ""),
        ("Planning time", |m| m.planning_s, 2, " s"),
        ("Wall time", |m| m.wall_s, 2, " s"),
        ("Simulated execution time", |m| m.execution_s, 1, " s"),
    ];
    for (title, pick, digits, unit) in metrics {
        let _ = writeln!(out, "### {title}\n");
        let _ = writeln!(out, "| objects | scenes | {} |", s.algorithms.join(" | "));
        let _ = writeln!(out, "|---:|---:|{}", "---:|".repeat(s.algorithms.len()));
        for &n in &s.objects {
            let cells: Vec<String> = s
                .algorithms
                .iter()
                .map(|a| match s.means_of(n, a).map(|m| pick(&m)) {
                    Some(v) if v.is_finite() => format!("{v:.digits$}{unit}"),
                    _ => "–".into(),
                })
                .collect();
            let _ = writeln!(
                out,
                "| {n} | {}/{} | {} |",
                s.common.get(&n).copied().unwrap_or(0),
                s.scenes.get(&n).copied().unwrap_or(0),
                cells.join(" | ")
            );
        }
        let _ = writeln!(out);
    }

    moves_section(&mut out, s);

    let _ = writeln!(out, "## Safety\n");
    let _ = writeln!(
        out,
        "| algorithm | trials | collisions | refusals | of them by the map pre-flight | trials without a report |"
    );
    let _ = writeln!(out, "|---|---:|---:|---:|---:|---:|");
    let mut all = Safety::default();
    for a in &s.algorithms {
        let x = s.safety.get(a).cloned().unwrap_or_default();
        let _ = writeln!(
            out,
            "| {a} | {} | {} | {} | {} | {} |",
            x.trials, x.collisions, x.refusals, x.map_refusals, x.errors
        );
        all.trials += x.trials;
        all.collisions += x.collisions;
        all.refusals += x.refusals;
        all.map_refusals += x.map_refusals;
        all.errors += x.errors;
    }
    let _ = writeln!(
        out,
        "| **all** | {} | {} | {} | {} | {} |",
        all.trials, all.collisions, all.refusals, all.map_refusals, all.errors
    );

    if !s.errors.is_empty() {
        let _ = writeln!(
            out,
            "\n## Trials without a report\n\n\
             Counted as failures above; their logs are in `logs/`. Rerun them \
             with `--retry-errors`.\n"
        );
        for r in &s.errors {
            let _ = writeln!(
                out,
                "- {} {}: {}",
                r.scene,
                r.algorithm,
                r.failure.as_deref().unwrap_or("").replace('|', "\\|")
            );
        }
    }

    let _ = writeln!(
        out,
        "\n## How it was made\n\n\
         Scene `n{{N}}_s{{S}}` (`scenes/n{{N}}_s{{S}}.json`) is the paper-protocol \
         scene of N objects with generator seed S (`rummage scene generate \
         --objects N --seed S`); the i-th scene of every object count has seed \
         `--seed` + i, and every algorithm's planner on it uses seed S too. Each \
         trial is one `rummage up --scene FILE --algorithm A --time-limit T \
         --workers K --planner-seed S --json` process. A time-out is a trial \
         whose planner stopped at the time limit (planning wall time plus \
         simulated execution time) or that was killed at the hard wall-clock limit.\n"
    );
    if commands.is_empty() {
        let _ = writeln!(out, "Command line: not recorded.");
    } else {
        let _ = writeln!(
            out,
            "Produced by (in order; a repeated line is a resumed run):\n\n```sh"
        );
        for c in commands {
            let _ = writeln!(out, "{c}");
        }
        let _ = writeln!(out, "```");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::experiment::results::CRASHED;

    fn row(n: usize, seed: u64, alg: &str, success: bool, actions: u64, plan: f64) -> TrialRow {
        TrialRow {
            scene: format!("n{n}_s{seed}"),
            objects: n,
            seed,
            algorithm: alg.into(),
            success,
            failure: (!success).then(|| "time limit".into()),
            timed_out: !success,
            actions: Some(actions),
            planning_s: Some(plan),
            execution_s: Some(10.0 * actions as f64),
            wall_s: Some(plan + 1.0),
            collisions: Some(0),
            refusals: Some(u64::from(!success)),
            moves: Some(actions / 2),
            objects_moved: Some(1),
            max_moves_one_object: Some(actions / 4),
            map_refusals: Some(0),
        }
    }

    /// Two 6-object scenes (s0 solved by both, s1 only by rc-heuristic),
    /// one 8-object scene solved by neither, one 8-object scene where random
    /// crashed.
    fn rows() -> Vec<TrialRow> {
        let mut crashed = row(8, 1, "random", false, 0, 0.0);
        crashed.failure = Some(format!("{CRASHED} signal: 9 (SIGKILL), no report"));
        crashed.timed_out = false;
        crashed.actions = None;
        crashed.planning_s = None;
        crashed.collisions = None;
        crashed.refusals = None;
        vec![
            row(6, 0, "rc-heuristic", true, 4, 2.0),
            row(6, 0, "random", true, 10, 1.0),
            row(6, 1, "rc-heuristic", true, 6, 3.0),
            row(6, 1, "random", false, 50, 9.0),
            row(8, 0, "rc-heuristic", false, 30, 9.0),
            row(8, 0, "random", false, 40, 9.0),
            row(8, 1, "rc-heuristic", true, 5, 2.5),
            crashed,
        ]
    }

    #[test]
    fn success_rates_timeouts_and_errors_per_object_count_and_algorithm() {
        let mut reversed = rows();
        reversed.reverse();
        assert_eq!(summarize(&reversed).algorithms, ["rc-heuristic", "random"]);
        let s = summarize(&rows());
        assert_eq!(s.algorithms, ["rc-heuristic", "random"]);
        assert_eq!(s.objects, [6, 8]);
        let c = s.counts_of(6, "rc-heuristic");
        assert_eq!((c.trials, c.successes, c.timeouts, c.errors), (2, 2, 0, 0));
        assert_eq!(c.success_pct(), Some(100.0));
        let c = s.counts_of(6, "random");
        assert_eq!((c.trials, c.successes, c.timeouts), (2, 1, 1));
        assert_eq!(c.success_pct(), Some(50.0));
        let c = s.counts_of(8, "random");
        assert_eq!((c.trials, c.successes, c.timeouts, c.errors), (2, 0, 1, 1));
        assert_eq!(s.counts_of(10, "random"), Counts::default());
        assert_eq!(s.scenes, BTreeMap::from([(6, 2), (8, 2)]));
        assert_eq!(s.errors.len(), 1);
        assert_eq!(
            s.safety["random"],
            Safety {
                trials: 4,
                collisions: 0,
                refusals: 2,
                map_refusals: 0,
                errors: 1
            }
        );
    }

    #[test]
    fn means_only_on_scenes_every_algorithm_solved() {
        let s = summarize(&rows());
        assert_eq!(s.common, BTreeMap::from([(6, 1), (8, 0)]));
        // Only n6_s0 counts: rc-heuristic's s1 success is not common.
        let h = s.means_of(6, "rc-heuristic").unwrap();
        assert_eq!(
            (h.actions, h.planning_s, h.wall_s, h.execution_s),
            (4.0, 2.0, 3.0, 40.0)
        );
        let r = s.means_of(6, "random").unwrap();
        assert_eq!((r.actions, r.planning_s), (10.0, 1.0));
        assert!(s.means_of(8, "rc-heuristic").is_none());

        // A third algorithm that has not run a scene makes it not common.
        let mut more = rows();
        more.push(row(6, 0, "rc-uniform", true, 5, 2.0));
        let s = summarize(&more);
        assert_eq!(s.common[&6], 1);
        more.retain(|r| !(r.scene == "n6_s0" && r.algorithm == "rc-uniform"));
        more.push(row(6, 1, "rc-uniform", true, 5, 2.0));
        assert_eq!(summarize(&more).common[&6], 0);
    }

    #[test]
    fn markdown_tables() {
        let md = to_markdown(&summarize(&rows()), &["rummage experiment --out x".into()]);
        assert!(md.contains("| objects | rc-heuristic | random |"), "{md}");
        assert!(md.contains("| 6 | 100 % (2/2) | 50 % (1/2) |"), "{md}");
        assert!(md.contains("| 8 | 50 % (1/2) | 0 % (0/2) |"), "{md}");
        assert!(md.contains("## Time-outs"));
        assert!(md.contains("| 6 | 0/2 | 1/2 |"), "{md}");
        assert!(md.contains("| 6 | 1/2 | 4.0 | 10.0 |"), "{md}");
        assert!(md.contains("| 6 | 1/2 | 2.00 s | 1.00 s |"), "{md}");
        assert!(md.contains("| 8 | 0/2 | – | – |"), "{md}");
        assert!(md.contains("| random | 4 | 0 | 2 | 0 | 1 |"), "{md}");
        assert!(md.contains("| **all** | 8 | 0 | 3 | 0 | 1 |"), "{md}");
        assert!(md.contains("- n8_s1 random: crashed:"), "{md}");
        assert!(
            md.contains("```sh\nrummage experiment --out x\n```"),
            "{md}"
        );
    }

    #[test]
    fn median_and_nearest_rank_p90() {
        assert_eq!(median(&[]), None);
        assert_eq!(median(&[3.0]), Some(3.0));
        assert_eq!(median(&[4.0, 1.0, 3.0]), Some(3.0));
        assert_eq!(median(&[10.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(p90(&[]), None);
        assert_eq!(p90(&[5.0]), Some(5.0));
        assert_eq!(p90(&[3.0, 1.0, 2.0]), Some(3.0));
        let ten: Vec<f64> = (1..=10).rev().map(f64::from).collect();
        assert_eq!(p90(&ten), Some(9.0));
        let eleven: Vec<f64> = (1..=11).map(f64::from).collect();
        assert_eq!(p90(&eleven), Some(10.0));
        let twenty: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(p90(&twenty), Some(18.0));
    }

    #[test]
    fn the_move_ratio_counts_no_move_as_one() {
        assert_eq!(move_ratio(6, 3), 2.0);
        assert_eq!(move_ratio(0, 0), 1.0);
        assert_eq!(move_ratio(0, 2), 0.5);
        assert_eq!(move_ratio(3, 0), 3.0);
    }

    /// A row with the given moves and most moves of one object.
    fn mv(n: usize, seed: u64, alg: &str, success: bool, moves: u64, one: u64) -> TrialRow {
        let mut r = row(n, seed, alg, success, 2 * moves + 1, 1.0);
        r.moves = Some(moves);
        r.objects_moved = Some(moves.min(1));
        r.max_moves_one_object = Some(one);
        r
    }

    #[test]
    fn moves_over_successes_and_the_ratio_on_scenes_solved_by_both() {
        let mut old = mv(6, 4, "rc-heuristic", true, 99, 99);
        old.moves = None; // a row of an older results.csv
        old.max_moves_one_object = None;
        let rows = vec![
            mv(6, 0, "rc-heuristic", true, 4, 3),
            mv(6, 0, "clairvoyant", true, 2, 1),
            mv(6, 1, "rc-heuristic", true, 2, 1),
            mv(6, 1, "clairvoyant", true, 2, 2),
            mv(6, 2, "rc-heuristic", false, 50, 9),
            mv(6, 2, "clairvoyant", true, 1, 1),
            mv(6, 3, "rc-heuristic", true, 0, 0),
            old,
            mv(8, 0, "rc-heuristic", true, 6, 2),
            mv(8, 0, "clairvoyant", false, 3, 1),
        ];
        let s = summarize(&rows);
        assert_eq!(s.algorithms, ["rc-heuristic", "clairvoyant"]);
        // Successes with move counts only: 4, 2, 0 (not the failure's 50,
        // not the old row).
        let h = s.move_stats(6, "rc-heuristic").unwrap();
        assert_eq!(h.successes, 3);
        assert_eq!((h.median, h.p90), (2.0, 4.0));
        assert_eq!(h.at_most_twice, 2);
        assert!((h.at_most_twice_pct() - 200.0 / 3.0).abs() < 1e-9);
        let c = s.move_stats(6, "clairvoyant").unwrap();
        assert_eq!(
            (c.successes, c.median, c.p90, c.at_most_twice),
            (3, 2.0, 2.0, 3)
        );
        assert!(s.move_stats(8, "clairvoyant").is_none());
        // Scenes solved by both: n6_s0 (4 / 2 = 2) and n6_s1 (2 / 2 = 1).
        assert_eq!(
            s.ratios,
            BTreeMap::from([(
                6,
                Ratio {
                    scenes: 2,
                    median: 1.5
                }
            )])
        );

        let md = to_markdown(&s, &[]);
        assert!(md.contains("## Moves per success"), "{md}");
        assert!(md.contains("| 6 | 2 / 4 (3) | 2 / 2 (3) |"), "{md}");
        assert!(md.contains("| 8 | 6 / 6 (1) | – |"), "{md}");
        assert!(md.contains("| 6 | 67 % (2/3) | 100 % (3/3) |"), "{md}");
        assert!(
            md.contains("rc-heuristic moves ÷ clairvoyant moves"),
            "{md}"
        );
        assert!(md.contains("max(h, 1) / max(c, 1)"), "{md}");
        assert!(md.contains("| 6 | 2 | 1.50 |"), "{md}");

        // Without clairvoyant there is no ratio table.
        let md = to_markdown(&summarize(&rows[..1]), &[]);
        assert!(!md.contains("÷"), "{md}");
    }
}
