//! `--near`, `--region` and `--behind`: a target-location prior from the
//! command line, shared by `rummage up` and `rummage retrieve`.
//!
//! Each flag may be given several times; every value becomes one region of
//! weight 1 of the [`TargetPrior`] sent in the `TaskRequest`. A malformed
//! value is a clap error that names the flag.

use clap::Args;
use rummage_msgs::task::{PriorRegion, TargetPrior};
use rummage_msgs::ObjectId;

/// Radius of `--near X,Y` when none is given (m).
pub const DEFAULT_NEAR_RADIUS: f64 = 0.05;

/// The prior flags.
#[derive(Args, Debug, Clone, Default, PartialEq)]
pub struct PriorArgs {
    /// The target is probably within R m (default 0.05) of the table point
    /// X,Y (world coordinates, m); repeatable.
    #[arg(long, value_name = "X,Y[,R]", value_parser = parse_near, allow_hyphen_values = true)]
    pub near: Vec<PriorRegion>,
    /// The target is probably in the table box X0,Y0 – X1,Y1 (m, X0 < X1,
    /// Y0 < Y1); repeatable.
    #[arg(long, value_name = "X0,Y0,X1,Y1", value_parser = parse_region, allow_hyphen_values = true)]
    pub region: Vec<PriorRegion>,
    /// The target is probably behind the object perception calls N, as seen
    /// from the camera; repeatable.
    #[arg(long, value_name = "N", value_parser = parse_behind)]
    pub behind: Vec<PriorRegion>,
}

impl PriorArgs {
    /// True when no prior flag was given.
    pub fn is_empty(&self) -> bool {
        self.near.is_empty() && self.region.is_empty() && self.behind.is_empty()
    }

    /// The prior of the flags (`--near`, then `--region`, then `--behind`
    /// regions), `None` when none was given.
    pub fn prior(&self) -> Option<TargetPrior> {
        if self.is_empty() {
            return None;
        }
        let regions = self
            .near
            .iter()
            .chain(&self.region)
            .chain(&self.behind)
            .cloned()
            .collect();
        Some(TargetPrior { regions })
    }
}

/// Splits `a,b,…` into finite numbers; `what` names the expected form.
fn numbers(s: &str, what: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|w| {
            let w = w.trim();
            match w.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(format!("`{w}` is not a finite number (expected {what})")),
            }
        })
        .collect()
}

/// Checks one region as the task planner will (`TargetPrior::validate`).
fn checked(r: PriorRegion) -> Result<PriorRegion, String> {
    TargetPrior {
        regions: vec![r.clone()],
    }
    .validate()
    .map(|()| r)
    .map_err(|e| e.to_string())
}

/// Parses `X,Y` or `X,Y,R` (m) into a disc of weight 1.
pub fn parse_near(s: &str) -> Result<PriorRegion, String> {
    const FORM: &str = "X,Y or X,Y,R in metres";
    let v = numbers(s, FORM)?;
    let radius = match v.len() {
        2 => DEFAULT_NEAR_RADIUS,
        3 => v[2],
        k => return Err(format!("{k} numbers, expected {FORM}")),
    };
    if radius <= 0.0 {
        return Err(format!("radius {radius} is not > 0"));
    }
    checked(PriorRegion::Disc {
        centre: [v[0], v[1]],
        radius,
        weight: 1.0,
    })
}

/// Parses `X0,Y0,X1,Y1` (m) into a box of weight 1.
pub fn parse_region(s: &str) -> Result<PriorRegion, String> {
    const FORM: &str = "X0,Y0,X1,Y1 in metres";
    let v = numbers(s, FORM)?;
    if v.len() != 4 {
        return Err(format!("{} numbers, expected {FORM}", v.len()));
    }
    if v[0] >= v[2] || v[1] >= v[3] {
        return Err(format!(
            "the box needs X0 < X1 and Y0 < Y1 (got {},{} – {},{})",
            v[0], v[1], v[2], v[3]
        ));
    }
    checked(PriorRegion::Box {
        min: [v[0], v[1]],
        max: [v[2], v[3]],
        weight: 1.0,
    })
}

/// Parses an object id `N` (perception's) into a `behind` region of weight 1.
pub fn parse_behind(s: &str) -> Result<PriorRegion, String> {
    let id: u32 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not an object id (a number ≥ 0)"))?;
    Ok(PriorRegion::Behind {
        object: ObjectId(id),
        weight: 1.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Cmd {
        #[command(flatten)]
        prior: PriorArgs,
    }

    fn parse(args: &[&str]) -> Result<PriorArgs, String> {
        Cmd::try_parse_from(std::iter::once("cmd").chain(args.iter().copied()))
            .map(|c| c.prior)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn near_with_and_without_radius() {
        assert_eq!(
            parse_near("0.9,0.1"),
            Ok(PriorRegion::Disc {
                centre: [0.9, 0.1],
                radius: DEFAULT_NEAR_RADIUS,
                weight: 1.0
            })
        );
        assert_eq!(
            parse_near(" 0.9, -0.2 ,0.1"),
            Ok(PriorRegion::Disc {
                centre: [0.9, -0.2],
                radius: 0.1,
                weight: 1.0
            })
        );
    }

    #[test]
    fn region_and_behind() {
        assert_eq!(
            parse_region("0.7,-0.3,0.8,0"),
            Ok(PriorRegion::Box {
                min: [0.7, -0.3],
                max: [0.8, 0.0],
                weight: 1.0
            })
        );
        assert_eq!(
            parse_behind("3"),
            Ok(PriorRegion::Behind {
                object: ObjectId(3),
                weight: 1.0
            })
        );
    }

    #[test]
    fn bad_values_are_refused_with_a_reason() {
        for bad in [
            "",
            "0.9",
            "0.9,x",
            "1,2,3,4",
            "0.9,0.1,0",
            "0.9,0.1,-1",
            "nan,0",
            "inf,0",
        ] {
            assert!(parse_near(bad).is_err(), "--near {bad}");
        }
        assert!(parse_near("0.9,0.1,-1").unwrap_err().contains("radius"));
        for bad in [
            "0,0,1",
            "0,0,1,1,1",
            "1,0,0,1",
            "0,1,1,0",
            "0,0,0,1",
            "a,b,c,d",
        ] {
            assert!(parse_region(bad).is_err(), "--region {bad}");
        }
        assert!(parse_region("1,0,0,1").unwrap_err().contains("X0 < X1"));
        for bad in ["", "-1", "o3", "1.5", "99999999999"] {
            assert!(parse_behind(bad).is_err(), "--behind {bad}");
        }
    }

    #[test]
    fn flags_combine_into_one_prior_of_unit_weights() {
        let p = parse(&[
            "--near",
            "-0.1,0.2",
            "--region",
            "0.5,-0.2,0.6,0.1",
            "--behind",
            "4",
            "--near=0.3,0.3,0.02",
        ])
        .unwrap();
        let prior = p.prior().unwrap();
        assert_eq!(prior.regions.len(), 4);
        assert!(prior.regions.iter().all(|r| r.weight() == 1.0));
        assert_eq!(prior.validate(), Ok(()));
        assert!(prior.regions[0].contains_xy(-0.1, 0.2));
        assert!(prior.regions[1].contains_xy(0.3, 0.3));
        assert!(matches!(prior.regions[2], PriorRegion::Box { .. }));
        assert!(matches!(
            prior.regions[3],
            PriorRegion::Behind {
                object: ObjectId(4),
                ..
            }
        ));
        assert_eq!(parse(&[]).unwrap().prior(), None);
    }

    #[test]
    fn a_malformed_value_is_a_clap_error_naming_the_flag() {
        let e = parse(&["--near", "0.9"]).unwrap_err();
        assert!(e.contains("--near"), "{e}");
        let e = parse(&["--region", "1,1,0,0"]).unwrap_err();
        assert!(e.contains("--region") && e.contains("X0 < X1"), "{e}");
        let e = parse(&["--behind", "x"]).unwrap_err();
        assert!(e.contains("--behind"), "{e}");
    }
}
