//! The random baseline, RAND-ACT: every iteration picks a random graspable
//! object and places it at a random valid placement, until the target is
//! discovered and pickable (then retrieves it) or time runs out.

use crate::cell::Cell;
use crate::pipeline::MoveResult;
use crate::runner::{Halt, RetrieveResult, Runner};
use crate::seeds::{self, Purpose};
use rand::Rng;
use rummage_msgs::task::Phase;
use rummage_msgs::ObjectId;

/// Runs RAND-ACT until the target is retrieved (`Ok`) or the task stops.
///
/// The baseline has no failure detection, except that a scene where no
/// object at all can be grasped can never change, so it stops there with
/// "no object can be grasped".
pub(crate) fn run_random<C: Cell + ?Sized>(r: &mut Runner<'_, C>) -> Result<(), Halt> {
    loop {
        r.next_iteration()?;
        let scene = r.sense()?;
        if scene.obs.joints.held.is_some() {
            r.release_held(&scene)?;
            continue;
        }
        r.tracker.phase(Phase::Ranking, "checking grasps");
        let grasps = r.grasp_checks(&scene);
        let pickable = |o: &ObjectId| grasps.get(o).is_some_and(|g| g.feasible > 0);
        if let Some(t) = scene.target.filter(pickable) {
            match r.retrieve(&scene, t)? {
                RetrieveResult::Retrieved => return Ok(()),
                RetrieveResult::Disturbed => continue,
                RetrieveResult::NotPossible => {}
            }
        }
        let candidates: Vec<ObjectId> = grasps
            .keys()
            .copied()
            .filter(|o| Some(*o) != scene.target && pickable(o))
            .collect();
        if candidates.is_empty() {
            return Err(Halt("no object can be grasped".into()));
        }
        let mut rng = seeds::rng(r.seed, Purpose::RandomChoice, r.iteration, 0, 0);
        let chosen = candidates[rng.random_range(0..candidates.len())];
        // One candidate: plan its pick, then a uniformly shuffled placement list.
        // RAND-ACT has no stall check: what could not be moved is not kept.
        match r.try_move_one(&scene, &[chosen], 0, true, None)?.0 {
            MoveResult::Moved(_)
            | MoveResult::Disturbed
            | MoveResult::NotMoved { .. }
            | MoveResult::LookFirst(_) => {}
        }
    }
}
