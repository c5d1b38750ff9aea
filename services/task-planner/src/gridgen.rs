//! Seeded generator of [`gridworld`](crate::gridworld) instances for the
//! completeness oracle.
//!
//! Instance `index` of a suite draws from a ChaCha stream of (seed,
//! index) and belongs to a family chosen by `index % 10` (see [`family_of`]),
//! so every prefix of a suite has the same mix: half [`Family::Open`], a
//! fifth [`Family::Tight`], and one each of the three families that are
//! unsolvable by construction. Every instance holds 3 to 6 objects
//! (crates included), and its target starts hidden in the back two rows.
//!
//! - **Open**: the target stands behind a taller object in the same
//!   column (a wall most often, as in the paper's scenes); further objects
//!   are drawn from {cube, wall, on-top, on-top, cube}, "on-top" stacking a
//!   block on the target or on a cube (the target first, with even odds).
//! - **Tight**: an open scene with 3–7 blind spots and up to two of its
//!   objects replaced by crates; the oracle decides.
//! - **NoSpace**: the target in an inner column behind an adjacent wall;
//!   every spot not holding an object is blind. Nothing can ever move
//!   anywhere but back, and the target's approaches are the wall and blind
//!   or occupied spots, so it can never be picked.
//! - **Stuck**: the target in the back row behind a wall, its side spots
//!   blind; the wall's front and outer side blind, a cube on its inner side
//!   whose front and outer side are blind. The wall and the cube block each
//!   other's last approach (mutual grasp blocking), so the wall never moves
//!   and the target's only approach stays blocked. Further objects (if
//!   any) stand in free space and can be juggled forever.
//! - **HiddenForever**: the target directly behind a crate, which hides it
//!   and can never be picked.

use crate::gridworld::{Family, Instance, Kind, ObjectSpec, Placed, Spot, View, COLS, ROWS};
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The family of instance `index`.
pub fn family_of(index: u64) -> Family {
    match index % 10 {
        3 => Family::NoSpace,
        5 => Family::Stuck,
        8 => Family::HiddenForever,
        1 | 7 => Family::Tight,
        _ => Family::Open,
    }
}

/// The first `count` instances of the suite of `seed`.
pub fn suite(seed: u64, count: usize) -> Vec<Instance> {
    (0..count as u64).map(|i| generate(seed, i)).collect()
}

/// Instance `index` of the suite of `seed`.
pub fn generate(seed: u64, index: u64) -> Instance {
    let family = family_of(index);
    let mut rng = ChaCha8Rng::seed_from_u64(
        seed.rotate_left(29) ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x6772_6964,
    );
    for _ in 0..1000 {
        let made = match family {
            Family::Open => open(&mut rng, false),
            Family::Tight => open(&mut rng, true),
            Family::NoSpace => no_space(&mut rng),
            Family::Stuck => stuck(&mut rng),
            Family::HiddenForever => hidden_forever(&mut rng),
        };
        if let Some(objects) = made {
            let (objects, blind) = objects;
            let target = objects
                .iter()
                .position(|o| o.kind == Kind::Target)
                .unwrap_or(0);
            let inst = Instance {
                name: format!("{}-{index:03}", family.name()),
                family,
                objects,
                target,
                blind,
            };
            let v = View::new(&inst, inst.layout());
            if inst.validate().is_ok() && v.hidden(target) {
                return inst;
            }
        }
    }
    panic!("could not generate instance {index} of family {family:?}");
}

/// Objects under construction and the blind mask.
type Draft = (Vec<ObjectSpec>, u32);

fn spec(kind: Kind, spot: Spot, level: u8) -> ObjectSpec {
    ObjectSpec {
        kind,
        at: Placed { spot, level },
    }
}

fn occupied(objs: &[ObjectSpec], s: Spot) -> bool {
    objs.iter().any(|o| o.at.spot == s)
}

fn free_spot(rng: &mut ChaCha8Rng, objs: &[ObjectSpec], blind: u32) -> Option<Spot> {
    let free: Vec<Spot> = Spot::all()
        .filter(|&s| !occupied(objs, s) && blind & (1 << s.0) == 0)
        .collect();
    free.choose(rng).copied()
}

/// Stacks a block on the target (first choice, even odds) or on a cube.
fn on_top(rng: &mut ChaCha8Rng, objs: &mut Vec<ObjectSpec>) -> bool {
    let supports: Vec<Spot> = objs
        .iter()
        .filter(|o| o.at.level == 0 && matches!(o.kind, Kind::Target | Kind::Cube))
        .map(|o| o.at.spot)
        .filter(|&s| !objs.iter().any(|p| p.at.spot == s && p.at.level == 1))
        .collect();
    let target = objs
        .iter()
        .find(|o| o.kind == Kind::Target)
        .map(|o| o.at.spot)
        .filter(|s| supports.contains(s));
    let pick = match target {
        Some(t) if rng.random_bool(0.5) => Some(t),
        _ => supports.choose(rng).copied(),
    };
    match pick {
        Some(s) => {
            objs.push(spec(Kind::Block, s, 1));
            true
        }
        None => false,
    }
}

/// Adds objects drawn from {cube, wall, on-top, on-top, cube} until `n`.
fn fill_up(rng: &mut ChaCha8Rng, objs: &mut Vec<ObjectSpec>, blind: u32, n: usize) -> Option<()> {
    const DRAW: [Option<Kind>; 5] = [
        Some(Kind::Cube),
        Some(Kind::Wall),
        None,
        None,
        Some(Kind::Cube),
    ];
    while objs.len() < n {
        let kind = *DRAW.choose(rng)?;
        if kind.is_none() && on_top(rng, objs) {
            continue;
        }
        let s = free_spot(rng, objs, blind)?;
        objs.push(spec(kind.unwrap_or(Kind::Cube), s, 0));
    }
    Some(())
}

fn open(rng: &mut ChaCha8Rng, tight: bool) -> Option<Draft> {
    let n = rng.random_range(3..=6);
    let t = Spot::new(rng.random_range(1..ROWS), rng.random_range(0..COLS));
    let mut objs = vec![spec(Kind::Target, t, 0)];
    let hider_row = rng.random_range(0..t.row());
    let hider = Spot::new(hider_row, t.col());
    let kind = if rng.random_bool(0.7) {
        Kind::Wall
    } else {
        Kind::Cube
    };
    objs.push(spec(kind, hider, 0));
    if kind == Kind::Cube && rng.random_bool(0.5) {
        // A cube with a block on it: a taller stack.
        objs.push(spec(Kind::Block, hider, 1));
    }
    let mut blind = 0u32;
    if tight {
        let k = rng.random_range(3..=7);
        for _ in 0..k {
            if let Some(s) = free_spot(rng, &objs, blind) {
                blind |= 1 << s.0;
            }
        }
    }
    fill_up(rng, &mut objs, blind, n)?;
    if tight {
        // Up to two table-level non-target objects nothing rests on become crates.
        let crates = rng.random_range(0..=2);
        for _ in 0..crates {
            let idx: Vec<usize> = (0..objs.len())
                .filter(|&k| {
                    objs[k].at.level == 0
                        && objs[k].kind != Kind::Target
                        && !objs
                            .iter()
                            .any(|p| p.at.spot == objs[k].at.spot && p.at.level == 1)
                })
                .collect();
            if let Some(&k) = idx.choose(rng) {
                objs[k].kind = Kind::Crate;
            }
        }
    }
    Some((objs, blind))
}

fn no_space(rng: &mut ChaCha8Rng) -> Option<Draft> {
    let n = rng.random_range(3..=6);
    let t = Spot::new(rng.random_range(1..ROWS), rng.random_range(1..COLS - 1));
    let mut objs = vec![
        spec(Kind::Target, t, 0),
        spec(Kind::Wall, Spot::new(t.row() - 1, t.col()), 0),
    ];
    fill_up(rng, &mut objs, 0, n)?;
    let blind = Spot::all()
        .filter(|&s| !occupied(&objs, s))
        .fold(0u32, |m, s| m | (1 << s.0));
    Some((objs, blind))
}

fn stuck(rng: &mut ChaCha8Rng) -> Option<Draft> {
    let n = rng.random_range(3..=6);
    // `dir` points from the wall to the cube: −1 (left) or +1 (right).
    let dir: i64 = if rng.random_bool(0.5) { -1 } else { 1 };
    let j = if dir < 0 {
        rng.random_range(2..=4)
    } else {
        rng.random_range(1..=3)
    } as i64;
    let s = |r: i64, c: i64| Spot::at(r, c);
    let t = s(2, j)?;
    let wall = s(1, j)?;
    let cube = s(1, j + dir)?;
    let blind_spots = [
        s(2, j - 1)?,
        s(2, j + 1)?,
        s(0, j)?,
        s(1, j - dir)?,
        s(0, j + dir)?,
        s(1, j + 2 * dir)?,
    ];
    let blind = blind_spots.iter().fold(0u32, |m, s| m | (1 << s.0));
    let mut objs = vec![
        spec(Kind::Target, t, 0),
        spec(Kind::Wall, wall, 0),
        spec(Kind::Cube, cube, 0),
    ];
    // Extras on free spots only (never on the three above).
    while objs.len() < n {
        let sp = free_spot(rng, &objs, blind)?;
        let kind = *[Kind::Cube, Kind::Wall, Kind::Cube].choose(rng)?;
        objs.push(spec(kind, sp, 0));
        if objs.len() < n && kind == Kind::Cube && rng.random_bool(0.3) {
            objs.push(spec(Kind::Block, sp, 1));
        }
    }
    Some((objs, blind))
}

fn hidden_forever(rng: &mut ChaCha8Rng) -> Option<Draft> {
    let n = rng.random_range(3..=6);
    let t = Spot::new(rng.random_range(1..ROWS), rng.random_range(0..COLS));
    let mut objs = vec![
        spec(Kind::Target, t, 0),
        spec(Kind::Crate, Spot::new(t.row() - 1, t.col()), 0),
    ];
    fill_up(rng, &mut objs, 0, n)?;
    Some((objs, 0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::oracle::{solve, Verdict};

    #[test]
    fn suites_are_deterministic_and_hide_the_target() {
        let a = suite(7, 40);
        assert_eq!(a, suite(7, 40));
        for inst in &a {
            assert!((3..=6).contains(&inst.len()), "{}", inst.name);
            let v = View::new(inst, inst.layout());
            assert!(v.hidden(inst.target), "{}", inst.name);
        }
        assert_ne!(a[0], generate(8, 0));
    }

    #[test]
    fn unsolvable_families_are_unsolvable() {
        for i in 0..60u64 {
            let f = family_of(i);
            if matches!(f, Family::NoSpace | Family::Stuck | Family::HiddenForever) {
                let inst = generate(3, i);
                let v = solve(&inst, 2_000_000);
                assert!(
                    matches!(v, Verdict::Unsolvable { .. }),
                    "{}: {}\n{}",
                    inst.name,
                    v.describe(),
                    inst.render(&inst.layout(), u16::MAX)
                );
            }
        }
    }
}
