//! Deterministic seed derivation.
//!
//! Every randomised choice (sink order, placement shuffle, each plan
//! request's planner seed) draws from a seed derived from the task seed
//! and *what* is being decided — iteration, object, attempt, purpose —
//! never from dispatch order or reply timing. So 1, 2 or 8 workers give
//! the same action sequence.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What a derived seed is for (keeps streams of different decisions apart).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum Purpose {
    /// Order of the sinks in TryMoveOne.
    SinkOrder = 1,
    /// Grasp check of an object.
    GraspCheck = 2,
    /// Pick plan.
    Pick = 3,
    /// Place plan.
    Place = 4,
    /// Placement sampling.
    Placement = 5,
    /// Move-out-of-view plan.
    MoveOut = 6,
    /// Retrieve plan.
    Retrieve = 7,
    /// Random baseline's object choice.
    RandomChoice = 8,
}

/// SplitMix64 finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed for `purpose` at (`iteration`, `object`, `attempt`) of the task
/// seeded with `task_seed`.
pub fn derive(task_seed: u64, purpose: Purpose, iteration: u64, object: u64, attempt: u64) -> u64 {
    [purpose as u64, iteration, object, attempt]
        .iter()
        .fold(mix(task_seed), |h, &v| mix(h ^ mix(v)))
}

/// A ChaCha RNG seeded by [`derive`].
pub fn rng(
    task_seed: u64,
    purpose: Purpose,
    iteration: u64,
    object: u64,
    attempt: u64,
) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive(task_seed, purpose, iteration, object, attempt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_differ_by_every_component() {
        let base = derive(1, Purpose::Pick, 2, 3, 4);
        assert_eq!(base, derive(1, Purpose::Pick, 2, 3, 4));
        for other in [
            derive(0, Purpose::Pick, 2, 3, 4),
            derive(1, Purpose::Place, 2, 3, 4),
            derive(1, Purpose::Pick, 3, 3, 4),
            derive(1, Purpose::Pick, 2, 4, 4),
            derive(1, Purpose::Pick, 2, 3, 5),
            derive(1, Purpose::Pick, 3, 2, 4),
        ] {
            assert_ne!(base, other);
        }
    }
}
