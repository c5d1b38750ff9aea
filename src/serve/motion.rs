//! The motion-planner worker shell.
//!
//! One worker per process (or task): it answers plan queries on its own key
//! `motion/worker/<id>` and holds the liveliness token `motion/alive/<id>`,
//! so the task planner's pool can find it. A query carries one request or
//! a chunk of a batch; the worker plans them in order and replies to each
//! as soon as it is planned, naming its position in the query. It keeps
//! the latest perceived objects and voxel maps (by version) from their
//! publications, so requests name versions instead of carrying the map; a
//! request naming a version it does not have gets `StaleMap`: at once when
//! a later version has arrived since (it was dropped from the history of
//! the last 8 arrivals, or never sent), else after a short wait for it.
//!
//! The planning scene of a (map, objects) pair is built once and shared by
//! the requests naming it. With `prebuild_scene`, a worker builds it, with
//! every object's pick environment, as soon as the newest map and the
//! objects version it was made with have both arrived (in either order),
//! so the requests that follow find it ready; a request that comes during
//! the build waits for it instead of building a second one. A
//! version republished with other contents replaces the stored one and
//! drops the scenes built on it.

use super::{fetch_library, Shutdown};
use anyhow::Result;
use rummage_bus::Bus;
use rummage_motion_planner::{Planner, PlannerConfig, PlanningScene};
use rummage_msgs::map::VoxelMap;
use rummage_msgs::motion::{PlanFailure, PlanOutcome, PlanReply, PlanRequest};
use rummage_msgs::objects::PerceivedObjects;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Motion-planner service settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionService {
    /// Worker id (a key segment); empty = `w<process id>-<n>`, unique per process.
    pub worker_id: String,
    /// Read the model library from this JSON file instead of querying `models`.
    pub library_file: Option<PathBuf>,
    /// How long a request waits for the map or objects version it names (ms).
    pub version_wait_ms: u64,
    /// Build the planning scene (and the pick environments) of each new map
    /// with the latest objects when the map arrives, before requests name it.
    pub prebuild_scene: bool,
    /// Planner settings.
    pub planner: PlannerConfig,
}

impl Default for MotionService {
    fn default() -> Self {
        MotionService {
            worker_id: String::new(),
            library_file: None,
            version_wait_ms: 2000,
            prebuild_scene: true,
            planner: crate::inprocess::default_motion_config(),
        }
    }
}

/// Versions kept of each input.
const HISTORY: usize = 8;

/// A planning scene, built once by whichever thread asks first.
type SceneCell = std::sync::OnceLock<Result<Arc<PlanningScene>, PlanFailure>>;

/// Scenes kept (the newest pair and the one before it, which requests in
/// flight may still name).
const SCENES: usize = 2;

/// The last [`HISTORY`] versions of one input, in the order they arrived
/// (not by number: a restarted publisher counts from 1 again, and its
/// new versions must not be the first evicted).
struct Versions<T> {
    items: Vec<(u64, Arc<T>)>,
}

impl<T> Default for Versions<T> {
    fn default() -> Self {
        Versions { items: Vec::new() }
    }
}

impl<T: PartialEq> Versions<T> {
    /// Version `v`, if held.
    fn get(&self, v: u64) -> Option<&Arc<T>> {
        self.items.iter().find(|(k, _)| *k == v).map(|(_, x)| x)
    }

    /// The version that arrived last, with its contents.
    fn newest(&self) -> Option<(u64, &Arc<T>)> {
        self.items.last().map(|(k, x)| (*k, x))
    }

    /// Keeps `item` as version `v` (the newest arrival; the oldest beyond
    /// [`HISTORY`] go); true when `v` was held with other contents.
    fn keep(&mut self, v: u64, item: T) -> bool {
        let old = self.items.iter().position(|(k, _)| *k == v);
        let replaced = old.is_some_and(|i| *self.items[i].1 != item);
        if let Some(i) = old {
            self.items.remove(i);
        }
        self.items.push((v, Arc::new(item)));
        if self.items.len() > HISTORY {
            self.items.remove(0);
        }
        replaced
    }

    /// True when version `v` is not held and never will be: a later
    /// version has arrived since (versions of one publisher arrive in
    /// order), so `v` was dropped from the history or never sent.
    fn superseded(&self, v: u64) -> bool {
        self.get(v).is_none() && self.newest().is_some_and(|(last, _)| v < last)
    }
}

#[derive(Default)]
struct Inputs {
    objects: Versions<PerceivedObjects>,
    maps: Versions<VoxelMap>,
    scenes: Vec<((u64, u64), Arc<SceneCell>)>,
}

impl Inputs {
    /// Keeps map `m`. A version already held with other contents (the
    /// mapping service restarted and counts from 1 again, say) replaces
    /// it and drops the scenes built on it: they would plan in the old
    /// map. Returns true when that happened.
    fn store_map(&mut self, m: VoxelMap) -> bool {
        let v = m.version;
        let replaced = self.maps.keep(v, m);
        if replaced {
            self.scenes.retain(|((mv, _), _)| *mv != v);
        }
        replaced
    }

    /// Keeps objects `o`, like [`Inputs::store_map`].
    fn store_objects(&mut self, o: PerceivedObjects) -> bool {
        let v = o.version;
        let replaced = self.objects.keep(v, o);
        if replaced {
            self.scenes.retain(|((_, ov), _)| *ov != v);
        }
        replaced
    }

    /// The (map, objects) pair to prebuild after an input arrived: the
    /// newest map with the objects version it was made with, once those
    /// objects are held too, unless its scene is built or being built. A
    /// map that comes before its objects is thus prebuilt when they
    /// arrive, not with older objects.
    /// Its scene's cell is taken here, so a second arrival before the
    /// build starts does not ask for a second one.
    fn prebuild_due(&mut self) -> Option<(u64, u64)> {
        let (mv, m) = self.maps.newest()?;
        let pair = (mv, m.objects_version);
        if self.objects.get(pair.1).is_none() || self.scenes.iter().any(|(k, _)| *k == pair) {
            return None;
        }
        self.cell(pair);
        Some(pair)
    }

    /// The scene cell of `key`, made (and the oldest dropped beyond
    /// [`SCENES`]) if there is none.
    fn cell(&mut self, key: (u64, u64)) -> Arc<SceneCell> {
        if let Some((_, c)) = self.scenes.iter().find(|(k, _)| *k == key) {
            return c.clone();
        }
        let c = Arc::new(SceneCell::new());
        self.scenes.push((key, c.clone()));
        if self.scenes.len() > SCENES {
            self.scenes.remove(0);
        }
        c
    }
}

static NEXT_WORKER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

/// A worker id unique to this process and call.
pub fn unique_worker_id() -> String {
    let n = NEXT_WORKER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    format!("w{}-{n}", std::process::id())
}

/// Runs one motion-planner worker.
pub async fn run(bus: Bus, cfg: MotionService, mut shutdown: Shutdown) -> Result<()> {
    let id = if cfg.worker_id.is_empty() {
        unique_worker_id()
    } else {
        cfg.worker_id.clone()
    };
    let keys = bus.keys().clone();
    let Some(library) = fetch_library(&bus, cfg.library_file.as_deref(), &mut shutdown).await?
    else {
        return Ok(());
    };
    let planner = Arc::new(Planner::new(cfg.planner.clone()));
    let inputs: Arc<Mutex<Inputs>> = Arc::default();

    let objs = bus.subscribe::<PerceivedObjects>(&keys.objects()).await?;
    let maps = bus.subscribe::<VoxelMap>(&keys.map_voxels()).await?;
    let prebuild: Prebuild = {
        let (inputs, library, cfg) = (inputs.clone(), library.clone(), cfg.planner.clone());
        Arc::new(move |(mv, ov)| {
            let (i, lib, cfg) = (inputs.clone(), library.clone(), cfg.clone());
            tokio::task::spawn_blocking(move || prebuild_scene(&i, &lib, &cfg, mv, ov));
        })
    };
    let prebuild = cfg.prebuild_scene.then_some(prebuild);
    keep_inputs(objs, &inputs, prebuild.clone(), "objects", |g, o| {
        (o.version, g.store_objects(o))
    });
    keep_inputs(maps, &inputs, prebuild, "map", |g, m| {
        (m.version, g.store_map(m))
    });
    // Late joiners fetch the current inputs once.
    if let Ok(m) = bus
        .query_empty::<VoxelMap>(&keys.map_latest(), Duration::from_secs(2))
        .await
    {
        inputs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .store_map(m);
    }
    if let Ok(o) = bus
        .query_empty::<PerceivedObjects>(&keys.objects(), Duration::from_secs(2))
        .await
    {
        inputs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .store_objects(o);
    }

    let q = bus.queryable(&keys.motion_worker(&id)?).await?;
    let _token = bus
        .session()
        .liveliness()
        .declare_token(keys.motion_alive(&id)?)
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    tracing::info!(worker = %id, "motion-planner worker ready");
    loop {
        let incoming = tokio::select! {
            q = q.recv() => match q { Some(q) => q, None => break },
            _ = shutdown.changed() => break,
        };
        let reqs: Vec<PlanRequest> = match incoming.decode_batch() {
            Ok(r) => r,
            Err(e) => {
                let _ = incoming
                    .reply_err(&format!("malformed plan request: {e}"))
                    .await;
                continue;
            }
        };
        for (k, req) in reqs.iter().enumerate() {
            if super::stopped(&shutdown) {
                break;
            }
            let reply = plan_one(&inputs, &library, &planner, &cfg, &id, req).await;
            if let Err(e) = incoming.reply_item(k, &reply).await {
                tracing::warn!(error = %e, "plan reply failed");
            }
        }
    }
    Ok(())
}

/// Plans `req` in the scene of the versions it names (waiting up to
/// `version_wait_ms` for them to arrive, unless a later version has
/// arrived since: then they never will).
async fn plan_one(
    inputs: &Mutex<Inputs>,
    library: &rummage_msgs::objects::ModelLibrary,
    planner: &Planner,
    cfg: &MotionService,
    id: &str,
    req: &PlanRequest,
) -> PlanReply {
    let t0 = Instant::now();
    let deadline = t0 + Duration::from_millis(cfg.version_wait_ms);
    let scene = loop {
        let found = tokio::task::block_in_place(|| {
            scene_for(
                inputs,
                library,
                &cfg.planner,
                req.map_version,
                req.objects_version,
            )
        });
        match found {
            Ok(s) => break Ok(s),
            Err(NoScene::Final(f)) => break Err(f),
            Err(NoScene::NotYet(f)) if Instant::now() >= deadline => break Err(f),
            Err(NoScene::NotYet(_)) => tokio::time::sleep(Duration::from_millis(10)).await,
        }
    };
    let outcome = match scene {
        Ok(scene) => tokio::task::block_in_place(|| planner.plan(&scene, req)),
        Err(f) => PlanOutcome::Failed(f),
    };
    PlanReply {
        request_id: req.request_id,
        worker: id.to_string(),
        outcome,
        planning_ms: t0.elapsed().as_secs_f64() * 1e3,
    }
}

/// Starts building the scene of a (map, objects) version pair.
type Prebuild = Arc<dyn Fn((u64, u64)) + Send + Sync>;

/// Keeps every `M` that `sub` delivers in `inputs` through `store` (which
/// returns its version and whether it replaced other contents under it,
/// warned about as `what`), then starts the prebuild that has become due
/// ([`Inputs::prebuild_due`]), if prebuilding is on.
fn keep_inputs<M: rummage_msgs::codec::Message + Send + Sync + 'static>(
    sub: rummage_bus::Subscriber<M>,
    inputs: &Arc<Mutex<Inputs>>,
    prebuild: Option<Prebuild>,
    what: &'static str,
    store: fn(&mut Inputs, M) -> (u64, bool),
) {
    let inputs = inputs.clone();
    tokio::spawn(async move {
        while let Some((m, _)) = sub.recv().await {
            let due = {
                let mut g = inputs.lock().unwrap_or_else(|e| e.into_inner());
                let (version, replaced) = store(&mut g, m);
                if replaced {
                    tracing::warn!(
                        version,
                        "{what} version republished with other contents: its scenes are rebuilt"
                    );
                }
                prebuild.as_ref().and_then(|_| g.prebuild_due())
            };
            if let (Some(p), Some(pair)) = (&prebuild, due) {
                p(pair);
            }
        }
    });
}

/// Builds the planning scene of (`mv`, `ov`) and every object's pick
/// environment, ahead of the requests that will name them.
fn prebuild_scene(
    inputs: &Mutex<Inputs>,
    library: &rummage_msgs::objects::ModelLibrary,
    cfg: &PlannerConfig,
    mv: u64,
    ov: u64,
) {
    let t = Instant::now();
    if let Ok(scene) = scene_for(inputs, library, cfg, mv, ov) {
        for o in scene.objects() {
            scene.pick_environment(o.id);
        }
        tracing::debug!(
            map = mv,
            objects = ov,
            ms = t.elapsed().as_secs_f64() * 1e3,
            "planning scene prebuilt"
        );
    }
}

/// Why [`scene_for`] has no scene for a request.
#[derive(Debug)]
enum NoScene {
    /// A version it names has not arrived yet: worth waiting for.
    NotYet(PlanFailure),
    /// It never will (a later version came since), or the scene cannot
    /// be built: the reply goes at once.
    Final(PlanFailure),
}

/// The planning scene of the map and objects versions named, built on
/// first use (a second caller waits for the first's build); `StaleMap`
/// when either version is missing.
fn scene_for(
    inputs: &Mutex<Inputs>,
    library: &rummage_msgs::objects::ModelLibrary,
    cfg: &PlannerConfig,
    map_version: u64,
    objects_version: u64,
) -> Result<Arc<PlanningScene>, NoScene> {
    let key = (map_version, objects_version);
    let (cell, inputs) = {
        let mut g = inputs.lock().unwrap_or_else(|e| e.into_inner());
        let (Some(map), Some(objs)) = (g.maps.get(map_version), g.objects.get(objects_version))
        else {
            let stale = PlanFailure::StaleMap {
                requested: map_version,
                latest: g.maps.newest().map_or(0, |(v, _)| v),
            };
            let never = g.maps.superseded(map_version) || g.objects.superseded(objects_version);
            return Err(if never {
                NoScene::Final(stale)
            } else {
                NoScene::NotYet(stale)
            });
        };
        let pair = (map.clone(), objs.clone());
        (g.cell(key), pair)
    };
    cell.get_or_init(|| {
        PlanningScene::build(library, &inputs.1, Some(&inputs.0), &cfg.scene_rules())
            .map(Arc::new)
            .map_err(|e| PlanFailure::BadRequest {
                reason: format!("cannot build the planning scene: {e}"),
            })
    })
    .clone()
    .map_err(NoScene::Final)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stores `p`'s inputs under map version `mv` and objects version `ov`.
    fn store(
        inputs: &Mutex<Inputs>,
        p: &rummage_motion_planner::bench::MotionProblem,
        mv: u64,
        ov: u64,
    ) {
        let mut g = inputs.lock().unwrap();
        let mut map = p.map.clone();
        map.version = mv;
        let mut objs = p.objects.clone();
        objs.version = ov;
        g.store_map(map);
        g.store_objects(objs);
    }

    #[test]
    fn a_map_is_prebuilt_with_the_objects_it_was_made_with_once_both_arrived() {
        let p = &crate::cli::bench_motion::sensed_problems(5, 1).unwrap()[0];
        let mut g = Inputs::default();
        let objects = |v: u64| {
            let mut o = p.objects.clone();
            o.version = v;
            o
        };
        let map = |v: u64, ov: u64| {
            let mut m = p.map.clone();
            (m.version, m.objects_version) = (v, ov);
            m
        };
        assert_eq!(g.prebuild_due(), None);
        g.store_objects(objects(1));
        assert_eq!(g.prebuild_due(), None, "no map yet");
        g.store_map(map(1, 1));
        assert_eq!(g.prebuild_due(), Some((1, 1)));
        assert_eq!(g.prebuild_due(), None, "its build is under way");
        // Map 2 comes before the objects it was made with: nothing is
        // built with objects 1; objects 2 bring it.
        g.store_map(map(2, 2));
        assert_eq!(g.prebuild_due(), None);
        g.store_objects(objects(2));
        assert_eq!(g.prebuild_due(), Some((2, 2)));
        // Newer objects than the newest map's are not its objects.
        g.store_objects(objects(3));
        assert_eq!(g.prebuild_due(), None);
        let keys: Vec<_> = g.scenes.iter().map(|(k, _)| *k).collect();
        assert_eq!(keys, [(1, 1), (2, 2)]);
    }

    #[test]
    fn a_version_republished_with_other_contents_is_planned_in_the_new_contents() {
        let ps = crate::cli::bench_motion::sensed_problems(5, 2).unwrap();
        let cfg = crate::inprocess::default_motion_config();
        let inputs = Mutex::new(Inputs::default());
        let get = |mv, ov| scene_for(&inputs, &ps[0].library, &cfg, mv, ov).unwrap();
        store(&inputs, &ps[0], 1, 1);
        let first = get(1, 1);
        // The same inputs again (a late joiner's query and the publication,
        // say): the scene stays.
        store(&inputs, &ps[0], 1, 1);
        assert!(Arc::ptr_eq(&get(1, 1), &first));
        // Another scene under the same versions (a restarted mapping
        // service counts from 1 again): first its map, then its objects;
        // each is planned in at once.
        let mut map = ps[1].map.clone();
        (map.version, map.objects_version) = (1, 1);
        assert!(inputs.lock().unwrap().store_map(map));
        let second = get(1, 1);
        assert!(!Arc::ptr_eq(&second, &first));
        let mut objs = ps[1].objects.clone();
        objs.version = 1;
        assert!(inputs.lock().unwrap().store_objects(objs));
        let third = get(1, 1);
        assert!(!Arc::ptr_eq(&third, &second));
        let poses = |s: &PlanningScene| -> Vec<_> { s.objects().iter().map(|o| o.pose).collect() };
        assert_ne!(poses(&first), poses(&third));
    }

    #[test]
    fn a_scene_is_built_once_per_version_pair_and_shared_by_concurrent_callers() {
        let p = &crate::cli::bench_motion::sensed_problems(5, 1).unwrap()[0];
        let cfg = crate::inprocess::default_motion_config();
        let inputs = Mutex::new(Inputs::default());
        let get = |mv, ov| scene_for(&inputs, &p.library, &cfg, mv, ov);
        assert!(matches!(
            get(1, 1),
            Err(NoScene::NotYet(PlanFailure::StaleMap { requested: 1, .. }))
        ));
        store(&inputs, p, 1, 1);
        // Two callers at once: one builds, the other waits and shares it.
        let (a, b) = std::thread::scope(|s| {
            let h1 = s.spawn(|| get(1, 1).unwrap());
            let h2 = s.spawn(|| get(1, 1).unwrap());
            (h1.join().unwrap(), h2.join().unwrap())
        });
        assert!(Arc::ptr_eq(&a, &b));
        assert_eq!(a.objects().len(), p.objects.objects.len());
        // The pair before the newest stays; older ones are built anew.
        store(&inputs, p, 2, 2);
        let second = get(2, 2).unwrap();
        assert!(Arc::ptr_eq(&get(1, 1).unwrap(), &a));
        store(&inputs, p, 3, 3);
        get(3, 3).unwrap();
        assert!(Arc::ptr_eq(&get(2, 2).unwrap(), &second));
        let rebuilt = get(1, 1).unwrap();
        assert!(!Arc::ptr_eq(&rebuilt, &a));
        assert_eq!(inputs.lock().unwrap().scenes.len(), SCENES);
    }

    #[test]
    fn versions_are_kept_by_arrival_and_a_dropped_one_is_known_never_to_come() {
        let mut v = Versions::<u64>::default();
        assert!(!v.superseded(1), "nothing arrived yet: wait");
        for k in 1..=10u64 {
            assert!(!v.keep(k, k));
        }
        // The last HISTORY arrivals stay; an older one will not come back.
        assert!(v.get(2).is_none() && v.get(3).is_some());
        assert!(v.superseded(2));
        assert!(!v.superseded(3), "held");
        assert!(!v.superseded(11), "not yet arrived");
        // A restarted publisher counts from 1 again: its versions are the
        // newest arrivals, kept while the old ones are dropped.
        for k in 1..=3u64 {
            assert!(!v.keep(k, 100 + k));
        }
        assert_eq!(v.newest().map(|(k, x)| (k, **x)), Some((3, 103)));
        assert_eq!(v.get(1).map(|x| **x), Some(101));
        assert!(
            v.get(4).is_none() && !v.superseded(4),
            "the new run's 4 is still to come"
        );
        assert!(v.keep(3, 7), "other contents under a held version");
    }

    #[test]
    fn a_request_naming_a_dropped_version_is_answered_at_once() {
        let p = &crate::cli::bench_motion::sensed_problems(5, 1).unwrap()[0];
        let cfg = crate::inprocess::default_motion_config();
        let inputs = Mutex::new(Inputs::default());
        for k in 1..=(HISTORY as u64 + 1) {
            store(&inputs, p, k, k);
        }
        let get = |mv, ov| scene_for(&inputs, &p.library, &cfg, mv, ov);
        assert!(matches!(
            get(1, 1),
            Err(NoScene::Final(PlanFailure::StaleMap { requested: 1, latest })) if latest == HISTORY as u64 + 1
        ));
        assert!(matches!(
            get(HISTORY as u64 + 2, 2),
            Err(NoScene::NotYet(_))
        ));
        assert!(get(2, 2).is_ok());
    }
}
