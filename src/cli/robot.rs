//! `rummage robot …`: inspect robot descriptions.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use rummage_robot::urdf_load::LoadOptions;
use std::path::PathBuf;
use std::process::ExitCode;

/// Robot subcommands.
#[derive(Subcommand, Debug)]
pub enum RobotCommand {
    /// Load a URDF and print its joints, chain, link and collision-shape counts and tool pose at zero.
    Inspect(InspectArgs),
}

/// Arguments of `robot inspect`.
#[derive(Args, Debug)]
pub struct InspectArgs {
    /// URDF file.
    pub file: PathBuf,
    /// Resolve `package://NAME/...` mesh paths under DIR (repeatable); `ROS_PACKAGE_PATH` is searched too.
    #[arg(long = "package-path", value_name = "NAME=DIR")]
    pub package_path: Vec<String>,
    /// Tip link of the chain (default: the deepest movable chain).
    #[arg(long)]
    pub tip: Option<String>,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
}

/// Runs a robot subcommand.
pub fn run(cmd: RobotCommand) -> Result<ExitCode> {
    match cmd {
        RobotCommand::Inspect(a) => {
            let mut opts = LoadOptions::default();
            for p in &a.package_path {
                opts = opts
                    .with_package_arg(p)
                    .map_err(anyhow::Error::msg)
                    .context("--package-path")?;
            }
            let report = rummage_robot::inspect::inspect_file(&a.file, &opts, a.tip.as_deref())
                .with_context(|| format!("loading {}", a.file.display()))?;
            let text = report.to_string();
            print!("{text}");
            if !text.ends_with('\n') {
                println!();
            }
            if a.json {
                println!("{}", serde_json::to_string(&report)?);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
