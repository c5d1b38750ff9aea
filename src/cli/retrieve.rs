//! `rummage retrieve TARGET`: ask a running system to retrieve a target and follow it.

use super::prior::PriorArgs;
use crate::serve;
use anyhow::{Context, Result};
use clap::Args;
use rummage_bus::{Bus, BusConfig};
use rummage_msgs::task::{
    Algorithm, Phase, PlannerState, TargetSpec, TaskEvent, TaskReply, TaskRequest,
};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Arguments of `rummage retrieve`.
#[derive(Args, Debug)]
pub struct RetrieveArgs {
    /// The target: a model name (e.g. `target`) or `#<model id>`.
    pub target: String,
    /// Router endpoint.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub connect: String,
    /// Work-cell name.
    #[arg(long, default_value = rummage_msgs::keys::DEFAULT_CELL)]
    pub cell: String,
    /// Algorithm (default: the planner's configured one).
    #[arg(long)]
    pub algorithm: Option<Algorithm>,
    /// Seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Time limit (s).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Print the final planner state as one JSON object on the last line.
    #[arg(long)]
    pub json: bool,
    /// Where the target probably is (`--near`, `--region`, `--behind`).
    #[command(flatten)]
    pub prior: PriorArgs,
}

/// Runs `rummage retrieve`.
pub fn retrieve(a: RetrieveArgs) -> Result<ExitCode> {
    serve::runtime()?.block_on(async move {
        let bus = Bus::open(&BusConfig::client_of(&a.connect, &a.cell))
            .await
            .context("connecting to the router")?;
        let keys = bus.keys().clone();
        let events = bus
            .session()
            .declare_subscriber(keys.task_events())
            .await
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let target = match a.target.strip_prefix('#') {
            Some(id) => TargetSpec::Model(rummage_msgs::ModelId(
                id.parse().context("`#<model id>` needs a number")?,
            )),
            None => TargetSpec::Name(a.target.clone()),
        };
        let req = TaskRequest {
            target,
            algorithm: a.algorithm,
            seed: a.seed,
            time_limit_s: a.time_limit,
            prior: a.prior.prior(),
        };
        let reply: TaskReply = bus
            .query(&keys.task_retrieve(), &req, Duration::from_secs(10))
            .await
            .context("asking the task planner")?;
        let task_id = match reply {
            TaskReply::Accepted { task_id } => task_id,
            TaskReply::Refused { reason } => anyhow::bail!("refused: {reason}"),
        };
        eprintln!("task {task_id} started");
        let start = Instant::now();
        loop {
            let Ok(sample) = events.recv_async().await else {
                break;
            };
            let Ok(ev) = serde_json::from_slice::<TaskEvent>(&sample.payload().to_bytes()) else {
                continue;
            };
            if ev.task_id != task_id {
                continue;
            }
            eprintln!(
                "[{:7.2} s] {:<16} {}",
                start.elapsed().as_secs_f64(),
                format!("{:?}", ev.phase),
                ev.message
            );
            if matches!(ev.phase, Phase::Succeeded | Phase::Failed) {
                break;
            }
        }
        let state: PlannerState = bus
            .query_json(&keys.planner_state(), Duration::from_secs(5))
            .await?;
        if a.json {
            println!("{}", serde_json::to_string(&state)?);
        }
        bus.close().await.ok();
        Ok(if state.phase == Phase::Succeeded {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        })
    })
}
