//! Command-line parsing and dispatch.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

pub mod algorithm;
pub mod bench;
pub mod bench_motion;
pub mod bench_transport;
pub mod cpu_time;
pub mod experiment;
pub mod prior;
pub mod retrieve;
pub mod robot;
pub mod scene;
pub mod up;

/// rummage: find and retrieve a hidden target object from clutter, safely.
#[derive(Parser, Debug)]
#[command(name = "rummage", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Generate, inspect and render simulated scenes.
    #[command(subcommand)]
    Scene(scene::SceneCommand),
    /// Start the whole system (router + all services), retrieve the target of a simulated scene, stop.
    Up(up::UpArgs),
    /// Ask a running system to retrieve a target and follow its progress.
    Retrieve(retrieve::RetrieveArgs),
    /// Run one service (connects to a Zenoh router as a client).
    Serve(crate::serve::ServeArgs),
    /// Run a stand-alone Zenoh router.
    Router(crate::serve::RouterArgs),
    /// Inspect robot descriptions (URDF).
    #[command(subcommand)]
    Robot(robot::RobotCommand),
    /// Run every algorithm on every scene of the paper's protocol; write results.csv, summary.md and plots (resumable).
    Experiment(experiment::ExperimentArgs),
    /// Measure performance and print the figures.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Sets up logging from `RUST_LOG` (default `info,zenoh=warn`), to stderr.
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Parses the command line and runs the command.
pub fn run() -> ExitCode {
    init_tracing();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Scene(c) => scene::run(c),
        Command::Bench(c) => bench::run(c),
        Command::Robot(c) => robot::run(c),
        Command::Serve(a) => crate::serve::serve(a),
        Command::Up(a) => up::up(a),
        Command::Experiment(a) => experiment::experiment(a),
        Command::Retrieve(a) => retrieve::retrieve(a),
        Command::Router(a) => crate::serve::router(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
