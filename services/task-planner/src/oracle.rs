//! The completeness oracle: exhaustive breadth-first search over a
//! [`gridworld`](crate::gridworld) instance with full knowledge of the true
//! state.
//!
//! **State**: the [`Layout`] (every object's spot and level) and the set
//! of objects perception has discovered, packed into one `u64` (six bits
//! per object, eight bits of knowledge) and hashed.
//!
//! **Actions** (each counts one): *move* — pick a discovered, pickable
//! object other than the target, lift it (discovering whatever it hid),
//! and put it on any legal destination spot of the view without it, or
//! back where it was; the knowledge then grows by what the camera sees in
//! the new layout. *Retrieve* — pick the target once it is discovered and
//! pickable; this ends the search. The oracle plans with the true state
//! (it knows where undiscovered objects are and what they block) but only
//! takes actions a robot could take with what it has perceived, which is
//! what makes its verdicts bind the pipeline (see the
//! [`gridworld`](crate::gridworld) module doc).
//!
//! BFS gives the minimum number of actions including the final retrieve.
//! The search gives up with [`Verdict::Undecided`] once it has stored more
//! than the node budget of distinct states; [`Verdict::Unsolvable`] means
//! every reachable state was expanded without reaching a retrieve.

use crate::gridworld::{Instance, Layout, Placed, Spot, View, SPOTS};
use std::collections::{HashMap, VecDeque};

/// One action of an oracle plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OracleAction {
    /// Pick object `object` (index) and put it at `to`.
    Move {
        /// Object index.
        object: usize,
        /// Where it goes (its old place for a put-back).
        to: Placed,
    },
    /// Pick the target and carry it away.
    Retrieve,
}

/// The oracle's answer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The target can be retrieved; `min_actions` counts moves plus the
    /// retrieve, `plan` is one shortest sequence.
    Solvable {
        /// Minimum number of actions.
        min_actions: u32,
        /// A shortest plan.
        plan: Vec<OracleAction>,
        /// Distinct states stored.
        states: usize,
    },
    /// Every reachable state was expanded: the target cannot be retrieved.
    Unsolvable {
        /// Distinct states reached.
        states: usize,
    },
    /// The node budget ran out first.
    Undecided {
        /// Distinct states stored.
        states: usize,
    },
}

impl Verdict {
    /// The minimum action count when solvable.
    pub fn min_actions(&self) -> Option<u32> {
        match self {
            Verdict::Solvable { min_actions, .. } => Some(*min_actions),
            _ => None,
        }
    }

    /// Short text for reports.
    pub fn describe(&self) -> String {
        match self {
            Verdict::Solvable {
                min_actions,
                states,
                ..
            } => format!("solvable in {min_actions} actions ({states} states)"),
            Verdict::Unsolvable { states } => format!("unsolvable ({states} states exhausted)"),
            Verdict::Undecided { states } => format!("undecided (budget hit at {states} states)"),
        }
    }
}

/// Default node budget: distinct states stored before giving up.
pub const DEFAULT_BUDGET: usize = 400_000;

fn key(layout: &Layout, known: u16) -> u64 {
    layout.pack() | ((known as u64 & 0xFF) << 48)
}

fn unkey(k: u64) -> (Layout, u16) {
    (
        Layout::unpack(k & ((1 << 48) - 1)),
        ((k >> 48) & 0xFF) as u16,
    )
}

/// Solves `inst` from its starting layout with nothing discovered yet.
pub fn solve(inst: &Instance, budget: usize) -> Verdict {
    solve_from(inst, &inst.layout(), 0, budget)
}

/// Solves `inst` from `layout` with `known` discovered (bit per object);
/// what the camera sees in `layout` is discovered first.
pub fn solve_from(inst: &Instance, layout: &Layout, known: u16, budget: usize) -> Verdict {
    let n = inst.len();
    let t = inst.target;
    let goal = |v: &View<'_>, known: u16| known & (1 << t) != 0 && v.pickable(t);
    let v0 = View::new(inst, *layout);
    let known0 = known | v0.visible_mask();
    if goal(&v0, known0) {
        return Verdict::Solvable {
            min_actions: 1,
            plan: vec![OracleAction::Retrieve],
            states: 1,
        };
    }
    let start = key(layout, known0);
    // state → (parent, object, destination code); the start maps to itself.
    let mut parent: HashMap<u64, (u64, u8, u8)> = HashMap::new();
    parent.insert(start, (start, u8::MAX, u8::MAX));
    let mut queue = VecDeque::from([start]);
    while let Some(cur) = queue.pop_front() {
        let (l, known) = unkey(cur);
        let v = View::new(inst, l);
        for k in 0..n {
            if k == t || known & (1 << k) == 0 || !v.pickable(k) {
                continue;
            }
            let Some(from) = l.get(k) else { continue };
            let mut lifted = l;
            lifted.set(k, None);
            let lv = View::new(inst, lifted);
            let known1 = known | lv.visible_mask();
            let dests = lv.destinations();
            let targets = (0..SPOTS as u8)
                .filter(|s| dests & (1 << s) != 0)
                .map(|s| Placed {
                    spot: Spot(s),
                    level: 0,
                })
                .chain(std::iter::once(from));
            for to in targets {
                let mut nl = lifted;
                nl.set(k, Some(to));
                let nv = View::new(inst, nl);
                let known2 = known1 | nv.visible_mask();
                let nk = key(&nl, known2);
                if parent.contains_key(&nk) {
                    continue;
                }
                parent.insert(nk, (cur, k as u8, to.spot.0 * 2 + to.level));
                if goal(&nv, known2) {
                    let mut plan = vec![OracleAction::Retrieve];
                    let mut at = nk;
                    while at != start {
                        let (p, obj, code) = parent[&at];
                        plan.push(OracleAction::Move {
                            object: obj as usize,
                            to: Placed {
                                spot: Spot(code / 2),
                                level: code % 2,
                            },
                        });
                        at = p;
                    }
                    plan.reverse();
                    return Verdict::Solvable {
                        min_actions: plan.len() as u32,
                        plan,
                        states: parent.len(),
                    };
                }
                if parent.len() > budget {
                    return Verdict::Undecided {
                        states: parent.len(),
                    };
                }
                queue.push_back(nk);
            }
        }
    }
    Verdict::Unsolvable {
        states: parent.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gridworld::{test_instance, Kind};

    #[test]
    fn visible_free_target_takes_one_action() {
        let i = test_instance(vec![(Kind::Target, 0, 0, 0), (Kind::Cube, 2, 3, 0)], &[]);
        assert_eq!(solve(&i, 1000).min_actions(), Some(1));
    }

    #[test]
    fn hidden_target_behind_a_wall_takes_two() {
        let i = test_instance(vec![(Kind::Wall, 0, 2, 0), (Kind::Target, 1, 2, 0)], &[]);
        let v = solve(&i, 10_000);
        assert_eq!(v.min_actions(), Some(2), "{v:?}");
        let Verdict::Solvable { plan, .. } = v else {
            unreachable!()
        };
        assert!(matches!(plan[0], OracleAction::Move { object: 0, .. }));
    }

    #[test]
    fn a_block_on_the_target_adds_a_move() {
        let i = test_instance(
            vec![
                (Kind::Wall, 0, 2, 0),
                (Kind::Target, 1, 2, 0),
                (Kind::Block, 1, 2, 1),
            ],
            &[],
        );
        assert_eq!(solve(&i, 100_000).min_actions(), Some(3));
    }

    #[test]
    fn no_free_spot_is_unsolvable() {
        let mut blind = vec![];
        for r in 0..3 {
            for c in 0..6 {
                if (r, c) != (0, 2) && (r, c) != (1, 2) {
                    blind.push((r, c));
                }
            }
        }
        let i = test_instance(vec![(Kind::Wall, 0, 2, 0), (Kind::Target, 1, 2, 0)], &blind);
        assert!(matches!(solve(&i, 10_000), Verdict::Unsolvable { .. }));
    }

    #[test]
    fn target_behind_a_crate_is_unsolvable_and_budget_gives_undecided() {
        let i = test_instance(
            vec![
                (Kind::Crate, 0, 2, 0),
                (Kind::Target, 1, 2, 0),
                (Kind::Cube, 2, 5, 0),
            ],
            &[],
        );
        assert!(matches!(solve(&i, 100_000), Verdict::Unsolvable { .. }));
        assert!(matches!(solve(&i, 3), Verdict::Undecided { .. }));
    }
}
