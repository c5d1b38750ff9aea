//! `rummage retrieve TARGET`: ask a running system to retrieve a target and follow it.

use super::prior::PriorArgs;
use crate::serve;
use anyhow::{Context, Result};
use clap::Args;
use rummage_bus::presence::{names, Presence};
use rummage_bus::{Bus, BusConfig};
use rummage_msgs::task::{
    Algorithm, CancelReply, CancelRequest, Phase, PlannerState, TargetSpec, TaskEvent, TaskReply,
    TaskRequest,
};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Arguments of `rummage retrieve`.
#[derive(Args, Debug)]
pub struct RetrieveArgs {
    /// The target: a model name (e.g. `target`) or `#<model id>`.
    #[arg(required_unless_present = "cancel")]
    pub target: Option<String>,
    /// Cancel the running task instead (it stops after its current
    /// action and puts down what it holds), then follow it to its end.
    /// Ctrl-C while following a retrieval does the same.
    #[arg(long, conflicts_with = "target")]
    pub cancel: bool,
    /// With `--cancel`: only if this task is the one running.
    #[arg(long, requires = "cancel")]
    pub task_id: Option<String>,
    /// Router endpoint.
    #[arg(long, default_value = rummage_bus::DEFAULT_ENDPOINT)]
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
    /// Give up waiting after this many seconds (default: wait until the
    /// task ends or the task planner is lost).
    #[arg(long)]
    pub timeout: Option<f64>,
    /// Where the target probably is (`--near`, `--region`, `--behind`).
    #[command(flatten)]
    pub prior: PriorArgs,
}

/// How long the task planner may be gone before its task counts as lost
/// (a supervisor's restart takes about a second, but the restarted
/// planner has no record of the task either way).
const LOST_AFTER: Duration = Duration::from_secs(3);

/// Sleeps until `deadline`, or forever without one.
async fn sleep_until(deadline: Option<tokio::time::Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

/// Submits the retrieval of `target`; the task's id.
async fn start_task(bus: &Bus, a: &RetrieveArgs, target: &str) -> Result<String> {
    let target = match target.strip_prefix('#') {
        Some(id) => TargetSpec::Model(rummage_msgs::ModelId(
            id.parse().context("`#<model id>` needs a number")?,
        )),
        None => TargetSpec::Name(target.to_string()),
    };
    let req = TaskRequest {
        target,
        algorithm: a.algorithm,
        seed: a.seed,
        time_limit_s: a.time_limit,
        prior: a.prior.prior(),
    };
    let reply: TaskReply = bus
        .query(&bus.keys().task_retrieve(), &req, Duration::from_secs(10))
        .await
        .context("asking the task planner")?;
    match reply {
        TaskReply::Accepted { task_id } => {
            eprintln!("task {task_id} started");
            Ok(task_id)
        }
        TaskReply::Refused { reason } => anyhow::bail!("refused: {reason}"),
    }
}

/// Asks the task planner to cancel (`task_id`, or whatever runs); the id
/// of the task that will stop.
async fn send_cancel(bus: &Bus, task_id: Option<String>) -> Result<String> {
    let body = serde_json::to_vec(&CancelRequest { task_id })?;
    let reply: CancelReply = bus
        .query_json_with(&bus.keys().task_cancel(), body, Duration::from_secs(10))
        .await
        .context("asking the task planner to cancel")?;
    match reply {
        CancelReply::Cancelling { task_id } => {
            eprintln!("task {task_id}: cancelling after its current action");
            Ok(task_id)
        }
        CancelReply::Refused { reason } => anyhow::bail!("cancel refused: {reason}"),
    }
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
        let task_id = match &a.target {
            Some(target) => start_task(&bus, &a, target).await?,
            None => send_cancel(&bus, a.task_id.clone()).await?,
        };
        let mut cancel_sent = a.cancel;
        eprintln!("following task {task_id}");
        let start = Instant::now();
        let presence = Presence::watch(&bus).await?;
        let mut changed = presence.subscribe();
        let deadline = a
            .timeout
            .map(|s| tokio::time::Instant::now() + Duration::from_secs_f64(s.max(0.0)));
        let mut gone_since: Option<Instant> = None;
        let mut tick = tokio::time::interval(Duration::from_millis(500));
        let state = loop {
            let sample = tokio::select! {
                s = events.recv_async() => s.ok(),
                _ = changed.changed() => None,
                _ = tick.tick() => None,
                c = tokio::signal::ctrl_c() => {
                    c.context("waiting for Ctrl-C")?;
                    if cancel_sent {
                        bus.close().await.ok();
                        anyhow::bail!("task {task_id}: interrupted while it stops");
                    }
                    cancel_sent = true;
                    eprintln!("Ctrl-C: cancelling (again to quit without waiting)");
                    send_cancel(&bus, Some(task_id.clone())).await?;
                    None
                }
                _ = sleep_until(deadline) => {
                    bus.close().await.ok();
                    anyhow::bail!(
                        "task {task_id}: no end after {:.0} s (--timeout)",
                        start.elapsed().as_secs_f64()
                    );
                }
            };
            // A task planner gone for LOST_AFTER has lost the task (a
            // restarted one starts idle).
            if presence.missing(&[names::TASK_PLANNER]).is_empty() {
                gone_since = None;
            } else if gone_since.get_or_insert_with(Instant::now).elapsed() > LOST_AFTER {
                bus.close().await.ok();
                anyhow::bail!("task {task_id}: the task planner went away; the task is lost");
            }
            let Some(sample) = sample else { continue };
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
            if !matches!(ev.phase, Phase::Succeeded | Phase::Failed) {
                continue;
            }
            // An end is believed only when the planner's own state says so
            // (anyone can publish an event).
            let state: PlannerState = bus
                .query_json(&keys.planner_state(), Duration::from_secs(5))
                .await?;
            if state.task_id.as_deref() == Some(task_id.as_str()) && state.phase == ev.phase {
                break state;
            }
            tracing::warn!(
                phase = ?ev.phase,
                "an end event the planner's state does not confirm: ignored"
            );
        };
        if a.json {
            println!("{}", serde_json::to_string(&state)?);
        }
        bus.close().await.ok();
        let ok = if a.cancel {
            state.failure.as_deref() == Some("cancelled")
        } else {
            state.phase == Phase::Succeeded
        };
        Ok(if ok {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        })
    })
}
