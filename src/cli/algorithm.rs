//! The launcher's algorithms: the task planner's three, plus the
//! evaluation-only `clairvoyant`.

use rummage_msgs::task::{Algorithm, TargetPrior};

/// Radius of the point prior `clairvoyant` puts at the target's true
/// position (m).
pub const CLAIRVOYANT_RADIUS: f64 = 0.03;

/// An algorithm `rummage up` and `rummage experiment` can run.
///
/// `clairvoyant` is a yardstick, not a planner: the launcher, which reads
/// the simulated world, hands rc-heuristic a point prior
/// ([`TargetPrior::near`], radius [`CLAIRVOYANT_RADIUS`]) at the target's
/// true position; everything else is sensed as usual.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EvalAlgorithm {
    /// One of the task planner's algorithms, as it is.
    Planner(Algorithm),
    /// rc-heuristic with the target's true position as its prior.
    Clairvoyant,
}

impl EvalAlgorithm {
    /// The algorithm's name on the command line, in reports and in
    /// `results.csv`.
    pub fn name(self) -> &'static str {
        match self {
            EvalAlgorithm::Planner(a) => a.name(),
            EvalAlgorithm::Clairvoyant => "clairvoyant",
        }
    }

    /// The algorithm the task planner runs.
    pub fn planner(self) -> Algorithm {
        match self {
            EvalAlgorithm::Planner(a) => a,
            EvalAlgorithm::Clairvoyant => Algorithm::RcHeuristic,
        }
    }

    /// The prior to send, given the target's true table position: only
    /// `clairvoyant` has one.
    pub fn prior(self, target_xy: [f64; 2]) -> Option<TargetPrior> {
        match self {
            EvalAlgorithm::Planner(_) => None,
            EvalAlgorithm::Clairvoyant => Some(TargetPrior::near(
                target_xy[0],
                target_xy[1],
                CLAIRVOYANT_RADIUS,
            )),
        }
    }
}

impl From<Algorithm> for EvalAlgorithm {
    fn from(a: Algorithm) -> Self {
        EvalAlgorithm::Planner(a)
    }
}

impl std::fmt::Display for EvalAlgorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for EvalAlgorithm {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "clairvoyant" {
            return Ok(EvalAlgorithm::Clairvoyant);
        }
        s.parse::<Algorithm>()
            .map(EvalAlgorithm::Planner)
            .map_err(|_| {
                format!(
                "unknown algorithm `{s}`: expected rc-heuristic, rc-uniform, random or clairvoyant"
            )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rummage_msgs::task::PriorRegion;

    #[test]
    fn four_names_parse_and_map_to_the_planner() {
        for (name, planner) in [
            ("rc-heuristic", Algorithm::RcHeuristic),
            ("rc-uniform", Algorithm::RcUniform),
            ("random", Algorithm::Random),
            ("clairvoyant", Algorithm::RcHeuristic),
        ] {
            let a: EvalAlgorithm = name.parse().unwrap();
            assert_eq!(a.name(), name);
            assert_eq!(a.to_string(), name);
            assert_eq!(a.planner(), planner);
        }
        assert_eq!(
            "dep-act".parse::<EvalAlgorithm>(),
            Ok(EvalAlgorithm::Planner(Algorithm::RcUniform))
        );
        let e = "oracle".parse::<EvalAlgorithm>().unwrap_err();
        assert!(e.contains("clairvoyant"), "{e}");
    }

    #[test]
    fn only_clairvoyant_has_a_prior_at_the_true_position() {
        assert_eq!(
            EvalAlgorithm::Planner(Algorithm::RcHeuristic).prior([0.8, 0.1]),
            None
        );
        let p = EvalAlgorithm::Clairvoyant.prior([0.8, 0.1]).unwrap();
        assert_eq!(p.validate(), Ok(()));
        match p.regions.as_slice() {
            [PriorRegion::Disc {
                centre,
                radius,
                weight,
            }] => {
                assert_eq!(
                    (*centre, *radius, *weight),
                    ([0.8, 0.1], CLAIRVOYANT_RADIUS, 1.0)
                );
            }
            other => panic!("{other:?}"),
        }
    }
}
