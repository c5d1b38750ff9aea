//! The task-planner service shell.
//!
//! Answers `task/retrieve` (binary or JSON `TaskRequest`; a second request
//! while one runs is refused), runs Algorithm 1 on a blocking thread over a
//! [`ZenohCell`], publishes JSON `TaskEvent`s on `task/events`, and answers
//! `planner/state` (JSON `PlannerState`) and `planner/graph` (JSON
//! `DependencyGraph`, or Graphviz DOT with selector `format=dot`).

use super::Shutdown;
use anyhow::Result;
use rummage_bus::presence::names;
use rummage_bus::{Bus, Presence, WorkerPool};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{PlanReply, PlanRequest};
use rummage_msgs::objects::{ModelLibrary, PerceivedObjects};
use rummage_msgs::robot::{ExecuteReply, ExecuteRequest, JointState};
use rummage_msgs::sensor::{CaptureRequest, RgbdFrame};
use rummage_msgs::task::{
    CancelReply, CancelRequest, Phase, PlannerState, TargetStatus, TaskEvent, TaskReply,
    TaskRequest, Timings,
};
use rummage_task_planner::cell::{CameraModel, Cell, CellError, Observation};
use rummage_task_planner::config::PlannerConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Task-planner service settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskService {
    /// Camera whose frames the planner waits for.
    pub camera: String,
    /// Timeout of one plan request (s).
    pub plan_timeout_s: f64,
    /// A busy worker is sent its next chunk of a batch while it holds at
    /// most this many requests (see [`WorkerPool::with_prefetch`]).
    pub plan_prefetch: usize,
    /// The most plan requests one query carries (see
    /// [`WorkerPool::with_chunk_max`]).
    pub plan_chunk_max: usize,
    /// Timeout of sensing: capture → map (s).
    pub sense_timeout_s: f64,
    /// When the map of the awaited frame has not arrived after this long,
    /// capture a new frame and wait for that one instead (s).
    pub recapture_s: f64,
    /// Extra timeout of an execute request beyond the trajectory's duration (s).
    pub execute_timeout_s: f64,
    /// Algorithm 1 settings.
    pub planner: PlannerConfig,
}

impl Default for TaskService {
    fn default() -> Self {
        TaskService {
            camera: rummage_msgs::keys::DEFAULT_CAMERA.into(),
            plan_timeout_s: 30.0,
            plan_prefetch: 1,
            plan_chunk_max: 8,
            sense_timeout_s: 30.0,
            recapture_s: 3.0,
            execute_timeout_s: 60.0,
            planner: PlannerConfig::default(),
        }
    }
}

#[derive(Default)]
struct Latest {
    objects: BTreeMap<u64, PerceivedObjects>,
    map: Option<VoxelMap>,
    joints: Option<JointState>,
}

/// The task planner's view of the cell over Zenoh.
pub struct ZenohCell {
    bus: Bus,
    rt: tokio::runtime::Handle,
    pool: WorkerPool,
    library: ModelLibrary,
    latest: Arc<Mutex<Latest>>,
    camera: String,
    last_frame: Option<(u64, CameraModel)>,
    pending_seq: Option<u64>,
    cfg: TaskService,
    cancel: Arc<AtomicBool>,
    presence: Presence,
}

impl ZenohCell {
    /// Connects the cell's inputs (objects, maps, joint state) and the worker pool.
    pub async fn connect(
        bus: &Bus,
        library: ModelLibrary,
        cfg: &TaskService,
        cancel: Arc<AtomicBool>,
    ) -> Result<ZenohCell> {
        let keys = bus.keys().clone();
        let latest: Arc<Mutex<Latest>> = Arc::default();
        let objs = bus.subscribe::<PerceivedObjects>(&keys.objects()).await?;
        let maps = bus.subscribe::<VoxelMap>(&keys.map_voxels()).await?;
        let joints = bus.subscribe::<JointState>(&keys.joint_state()).await?;
        let l = latest.clone();
        tokio::spawn(async move {
            while let Some((o, _)) = objs.recv().await {
                let mut g = l.lock().unwrap_or_else(|e| e.into_inner());
                g.objects.insert(o.version, o);
                while g.objects.len() > 16 {
                    let k = *g.objects.keys().next().unwrap_or(&0);
                    g.objects.remove(&k);
                }
            }
        });
        let l = latest.clone();
        tokio::spawn(async move {
            while let Some((m, _)) = maps.recv().await {
                l.lock().unwrap_or_else(|e| e.into_inner()).map = Some(m);
            }
        });
        let l = latest.clone();
        tokio::spawn(async move {
            while let Some((j, _)) = joints.recv().await {
                l.lock().unwrap_or_else(|e| e.into_inner()).joints = Some(j);
            }
        });
        let pool = WorkerPool::new(bus, Duration::from_secs_f64(cfg.plan_timeout_s))
            .await?
            .with_prefetch(cfg.plan_prefetch)
            .with_chunk_max(cfg.plan_chunk_max);
        let presence = Presence::watch(bus).await?;
        Ok(ZenohCell {
            presence,
            bus: bus.clone(),
            rt: tokio::runtime::Handle::current(),
            pool,
            library,
            latest,
            camera: cfg.camera.clone(),
            last_frame: None,
            pending_seq: None,
            cfg: cfg.clone(),
            cancel,
        })
    }

    /// The worker pool.
    pub fn pool(&self) -> &WorkerPool {
        &self.pool
    }

    /// Asks the camera for a frame; returns its sequence number. While
    /// perception or mapping is not up (their liveliness tokens), first
    /// waits for them up to `recapture_s`, once for a service that does not
    /// come up ([`Presence::wait_once_for`]): a frame published before they
    /// subscribe is lost, and only the recapture would notice.
    fn capture(&mut self) -> Result<u64, CellError> {
        let need = [names::PERCEPTION, names::MAPPING];
        let wait = Duration::from_secs_f64(self.cfg.recapture_s);
        let missing = self.rt.block_on(self.presence.wait_once_for(&need, wait));
        if !missing.is_empty() {
            tracing::warn!(
                ?missing,
                "capturing although these services have not announced themselves: \
                 the frame may be lost (later captures do not wait for them again)"
            );
        }
        let key = self
            .bus
            .keys()
            .capture(&self.camera)
            .map_err(|e| CellError::Sense(e.to_string()))?;
        let req = CaptureRequest {
            camera: self.camera.clone(),
            with_segmentation: true,
        };
        let frame: RgbdFrame = self
            .rt
            .block_on(self.bus.query(&key, &req, Duration::from_secs(10)))
            .map_err(|e| CellError::Sense(format!("capture: {e}")))?;
        self.last_frame = Some((
            frame.seq,
            CameraModel {
                intrinsics: frame.intrinsics,
                pose: frame.camera_pose,
            },
        ));
        Ok(frame.seq)
    }
}

impl Cell for ZenohCell {
    fn sense(&mut self) -> Result<Observation, CellError> {
        // A fresh frame: the one the driver published after the last action, or a capture.
        let mut seq = match self.pending_seq.take() {
            Some(s) => s,
            None => self.capture()?,
        };
        let deadline = Instant::now() + Duration::from_secs_f64(self.cfg.sense_timeout_s);
        let mut recapture = Instant::now() + Duration::from_secs_f64(self.cfg.recapture_s);
        loop {
            {
                let g = self.latest.lock().unwrap_or_else(|e| e.into_inner());
                let joints_known = g.joints.as_ref().is_some_and(|j| !j.positions.is_empty());
                if let Some(map) = g
                    .map
                    .as_ref()
                    .filter(|m| m.frame_seq >= seq && joints_known)
                {
                    if let Some(objects) = g.objects.get(&map.objects_version) {
                        let camera = match self.last_frame {
                            Some((_, c)) => c,
                            None => return Err(CellError::Sense("no camera model yet".into())),
                        };
                        return Ok(Observation {
                            library: self.library.clone(),
                            objects: objects.clone(),
                            map: map.clone(),
                            joints: g.joints.clone().unwrap_or_default(),
                            camera,
                        });
                    }
                }
            }
            if Instant::now() > deadline {
                return Err(CellError::Sense(format!(
                    "no map for frame {seq} within {} s",
                    self.cfg.sense_timeout_s
                )));
            }
            if Instant::now() > recapture {
                // The frame or its map was lost (a service that was still
                // starting, a restarted worker): ask for a new one.
                tracing::info!(seq, "no map for the awaited frame yet: capturing a new one");
                seq = self.capture()?;
                recapture = Instant::now() + Duration::from_secs_f64(self.cfg.recapture_s);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn plan(&mut self, requests: Vec<PlanRequest>) -> Vec<Result<PlanReply, CellError>> {
        self.rt
            .block_on(self.pool.request_all::<PlanRequest, PlanReply>(requests))
            .into_iter()
            .map(|r| {
                r.map_err(|e| {
                    tracing::warn!(error = %e, "plan request failed");
                    CellError::Plan(e.to_string())
                })
            })
            .collect()
    }

    fn execute(&mut self, request: ExecuteRequest) -> Result<ExecuteReply, CellError> {
        let timeout = Duration::from_secs_f64(
            request.trajectory.duration_s() * 2.0 + self.cfg.execute_timeout_s,
        );
        let key = self.bus.keys().robot_execute();
        let reply: ExecuteReply = self
            .rt
            .block_on(self.bus.query(&key, &request, timeout))
            .map_err(|e| CellError::Execute(e.to_string()))?;
        if let Some(s) = reply.frame_seq {
            self.pending_seq = Some(s);
        }
        Ok(reply)
    }

    fn workers(&self) -> usize {
        self.pool.live().len().max(1)
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

fn idle_state(cfg: &PlannerConfig) -> PlannerState {
    PlannerState {
        task_id: None,
        phase: Phase::Idle,
        iteration: 0,
        algorithm: cfg.algorithm,
        target: TargetStatus::Undiscovered,
        actions: vec![],
        graph: None,
        timings: Timings::default(),
        failure: None,
        prior: None,
        moves: Default::default(),
    }
}

/// The answer to a cancel request, given whether a task runs and its id.
fn cancel_reply(
    req: Result<CancelRequest, String>,
    running: bool,
    current: Option<String>,
) -> CancelReply {
    let refused = |reason: String| CancelReply::Refused { reason };
    match (req, running.then_some(current).flatten()) {
        (Err(e), _) => refused(format!("malformed cancel request: {e}")),
        (Ok(_), None) => refused("no task is running".into()),
        (
            Ok(CancelRequest {
                task_id: Some(want),
            }),
            Some(now),
        ) if want != now => refused(format!("task {want} is not running (task {now} is)")),
        (Ok(_), Some(now)) => CancelReply::Cancelling { task_id: now },
    }
}

/// Runs the task-planner service.
pub async fn run(bus: Bus, cfg: TaskService, mut shutdown: Shutdown) -> Result<()> {
    let keys = bus.keys().clone();
    let Some(library) = super::fetch_library(&bus, None, &mut shutdown).await? else {
        return Ok(());
    };
    let state = Arc::new(Mutex::new(idle_state(&cfg.planner)));
    let running = Arc::new(AtomicBool::new(false));
    let cancel = Arc::new(AtomicBool::new(false));

    let (q_state, q_graph) = (
        bus.queryable(&keys.planner_state()).await?,
        bus.queryable(&keys.planner_graph()).await?,
    );
    let s1 = state.clone();
    tokio::spawn(async move {
        while let Some(i) = q_state.recv().await {
            let s = s1.lock().unwrap_or_else(|e| e.into_inner()).clone();
            let _ = i.reply_json(&s).await;
        }
    });
    let s2 = state.clone();
    tokio::spawn(async move {
        while let Some(i) = q_graph.recv().await {
            let g = s2
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .graph
                .clone()
                .unwrap_or_default();
            let _ = if i.param("format").as_deref() == Some("dot") {
                i.reply_text("text/vnd.graphviz", g.to_dot()).await
            } else {
                i.reply_json(&g).await
            };
        }
    });

    // One cell (subscriptions + worker pool) for the service's lifetime,
    // lent to one task at a time.
    let cell = Arc::new(Mutex::new(
        ZenohCell::connect(&bus, library, &cfg, cancel.clone()).await?,
    ));
    let q_cancel = bus.queryable(&keys.task_cancel()).await?;
    let (s3, r3, c3) = (state.clone(), running.clone(), cancel.clone());
    tokio::spawn(async move {
        while let Some(i) = q_cancel.recv().await {
            let req: Result<CancelRequest, String> = if i.has_payload() {
                i.decode_json().map_err(|e| e.to_string())
            } else {
                Ok(CancelRequest::default())
            };
            let current = s3.lock().unwrap_or_else(|e| e.into_inner()).task_id.clone();
            let reply = cancel_reply(req, r3.load(Ordering::SeqCst), current);
            if let CancelReply::Cancelling { task_id } = &reply {
                tracing::info!(task = %task_id, "cancel requested");
                c3.store(true, Ordering::SeqCst);
            }
            let _ = i.reply_json(&reply).await;
        }
    });
    let q_task = bus.queryable(&keys.task_retrieve()).await?;
    let mut task_no = 0u64;
    // Declared last: whoever sees it can rely on the inputs above.
    let _alive = bus
        .announce(rummage_bus::presence::names::TASK_PLANNER)
        .await?;
    tracing::info!("task planner ready");
    loop {
        let incoming = tokio::select! {
            q = q_task.recv() => match q { Some(q) => q, None => break },
            _ = shutdown.changed() => { cancel.store(true, Ordering::Relaxed); break },
        };
        let json = incoming.is_json();
        let req: Result<TaskRequest, String> = if json {
            incoming.decode_json().map_err(|e| e.to_string())
        } else {
            incoming.decode().map_err(|e| e.to_string())
        };
        let reply = match req {
            Err(e) => TaskReply::Refused {
                reason: format!("malformed task request: {e}"),
            },
            Ok(_) if running.load(Ordering::SeqCst) => TaskReply::Refused {
                reason: "a retrieval is already running".into(),
            },
            Ok(TaskRequest {
                prior: Some(prior), ..
            }) if prior.validate().is_err() => TaskReply::Refused {
                reason: format!(
                    "bad target prior: {}",
                    prior
                        .validate()
                        .err()
                        .map(|e| e.to_string())
                        .unwrap_or_default()
                ),
            },
            Ok(req) => {
                task_no += 1;
                let task_id = format!("task-{}-{task_no}", std::process::id());
                running.store(true, Ordering::SeqCst);
                cancel.store(false, Ordering::Relaxed);
                let mut pcfg = cfg.planner.clone();
                pcfg.task_id = Some(task_id.clone());
                spawn_task(
                    bus.clone(),
                    cell.clone(),
                    req,
                    pcfg,
                    task_id.clone(),
                    state.clone(),
                    running.clone(),
                );
                TaskReply::Accepted { task_id }
            }
        };
        let _ = if json {
            incoming.reply_json(&reply).await
        } else {
            incoming.reply(&reply).await
        };
    }
    Ok(())
}

fn spawn_task(
    bus: Bus,
    cell: Arc<Mutex<ZenohCell>>,
    req: TaskRequest,
    cfg: PlannerConfig,
    task_id: String,
    state: Arc<Mutex<PlannerState>>,
    running: Arc<AtomicBool>,
) {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<TaskEvent>();
    let key = bus.keys().task_events();
    tokio::spawn(async move {
        while let Some(ev) = rx.recv().await {
            let _ = bus.put_json(&key, &ev).await;
        }
    });
    tokio::task::spawn_blocking(move || {
        let mut cell = cell.lock().unwrap_or_else(|e| e.into_inner());
        // A new task senses a fresh frame first.
        cell.pending_seq = None;
        let mut seq = 0u64;
        // The end (a terminal phase) is announced only once the next
        // retrieval would be accepted: a client that sees it may start one.
        let mut end: Option<TaskEvent> = None;
        let out = rummage_task_planner::run(
            &mut *cell,
            &req,
            &cfg,
            &mut |s: &PlannerState, msg: &str| {
                seq += 1;
                let ev = TaskEvent {
                    task_id: task_id.clone(),
                    seq,
                    phase: s.phase,
                    iteration: s.iteration,
                    message: msg.to_string(),
                };
                if matches!(s.phase, Phase::Succeeded | Phase::Failed) {
                    end = Some(ev);
                } else {
                    *state.lock().unwrap_or_else(|e| e.into_inner()) = s.clone();
                    let _ = tx.send(ev);
                }
            },
        );
        running.store(false, Ordering::SeqCst);
        *state.lock().unwrap_or_else(|e| e.into_inner()) = out.state;
        if let Some(ev) = end {
            let _ = tx.send(ev);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cancel_replies_name_what_runs() {
        let req = |id: Option<&str>| {
            Ok(CancelRequest {
                task_id: id.map(str::to_string),
            })
        };
        let now = Some("task-1".to_string());
        assert_eq!(
            cancel_reply(req(None), true, now.clone()),
            CancelReply::Cancelling {
                task_id: "task-1".into()
            }
        );
        assert_eq!(
            cancel_reply(req(Some("task-1")), true, now.clone()),
            CancelReply::Cancelling {
                task_id: "task-1".into()
            }
        );
        let refused = |r: CancelReply| match r {
            CancelReply::Refused { reason } => reason,
            other => panic!("not refused: {other:?}"),
        };
        assert!(
            refused(cancel_reply(req(Some("task-2")), true, now.clone()))
                .contains("task task-2 is not running")
        );
        assert!(refused(cancel_reply(req(None), false, now)).contains("no task is running"));
        assert!(refused(cancel_reply(Err("bad".into()), true, None)).contains("malformed"));
    }
}
