//! `rummage bench …`: benchmarks that measure and print.

use anyhow::Result;
use clap::{Args, Subcommand};
use rummage_sim::{generate, GenerateOptions, Renderer, World};
use serde::Serialize;
use std::process::ExitCode;
use std::time::Instant;

/// Benchmarks.
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// Ray-cast rendering of generated scenes (depth, colour, segmentation).
    Render(RenderBenchArgs),
    /// Perception accuracy and map update time on rendered paper-protocol frames.
    Perception(PerceptionBenchArgs),
    /// Pick and place planning time and success on sensed 14-object scenes.
    Motion(super::bench_motion::MotionBenchArgs),
    /// The same batch of plan requests through the worker pool with 1 and 2 worker processes.
    Parallel(super::bench_motion::ParallelBenchArgs),
    /// Zenoh round trips of a plan query and a voxel-map publication vs bare Zenoh of the same size.
    Transport(super::bench_transport::TransportBenchArgs),
    /// Every benchmark, one table.
    All(super::bench_transport::AllBenchArgs),
}

/// Arguments of `bench perception`.
#[derive(Args, Debug)]
pub struct PerceptionBenchArgs {
    /// Object counts of the generated scenes.
    #[arg(long, value_delimiter = ',', default_value = "6,8,10,12,14")]
    pub objects: Vec<usize>,
    /// Scenes per object count.
    #[arg(long, default_value_t = 4)]
    pub scenes: u64,
    /// Seed of the first scene (scenes use consecutive seeds).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Map updates timed per scene (after the first).
    #[arg(long, default_value_t = 10)]
    pub repeats: usize,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
}

/// Figures of the perception benchmark.
#[derive(Serialize, Debug)]
pub struct PerceptionBenchFigures {
    /// With the simulator's instance mask (as the paper assumes).
    pub with_mask: rummage_perception::bench::PerceptionFigures,
    /// Depth and colour only (plane fit + clustering, as the paper's real demo).
    pub depth_only: rummage_perception::bench::PerceptionFigures,
    /// Mask-based mean position error of objects ≥ 30 % visible (mm).
    pub position_error_mm_mean: f64,
    /// Mask-based p95 position error (mm).
    pub position_error_mm_p95: f64,
    /// Mask-based mean yaw error (degrees, modulo symmetry).
    pub yaw_error_deg_mean: f64,
    /// Mask-based recognition rate.
    pub recognition_rate: f64,
    /// Depth-only recognition rate.
    pub recognition_rate_depth_only: f64,
    /// Median perception time per frame, mask-based (ms).
    pub perception_ms_median: f64,
    /// Map update figures.
    pub mapping: rummage_mapping::bench::MappingFigures,
    /// Median map update time per 320×320 frame (ms).
    pub map_update_ms_median: f64,
    /// Median encoded map size (bytes).
    pub map_bytes: u64,
}

/// Runs the perception benchmark.
pub fn perception_bench(a: &PerceptionBenchArgs) -> Result<PerceptionBenchFigures> {
    use rummage_msgs::sensor::LABEL_OBJECT_BASE;
    use rummage_perception::bench::{aggregate, evaluate_frame, TruthObject};
    use rummage_perception::{Perception, PerceptionConfig};
    let (mut with_mask, mut depth_only, mut times, mut labelled) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for &n in &a.objects {
        for seed in a.seed..a.seed + a.scenes {
            let s = generate(&GenerateOptions {
                objects: n,
                seed,
                ..Default::default()
            })?;
            let world = World::new(s.clone());
            let cam = &s.camera;
            let view = world.render(cam.intrinsics.width, cam.intrinsics.height, &[]);
            let truth: Vec<TruthObject> = s
                .objects
                .iter()
                .map(|o| TruthObject {
                    model: o.model,
                    pose: o.pose,
                    visible_pixels: view.count_label(LABEL_OBJECT_BASE + o.id.0),
                })
                .collect();
            for mask in [true, false] {
                let frame = view.to_frame(cam, 1, 0, true, mask);
                let mut p = Perception::new(PerceptionConfig::default(), s.library())?;
                let t = Instant::now();
                let out = p.process(&frame, None)?;
                if mask {
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                    labelled.push((s.library(), out.labelled.clone()));
                }
                let errs = evaluate_frame(
                    &out.objects,
                    &truth,
                    &s.library(),
                    &frame.intrinsics,
                    &frame.camera_pose,
                    0.3,
                );
                if mask {
                    with_mask.extend(errs)
                } else {
                    depth_only.extend(errs)
                }
            }
        }
    }
    let with_mask = aggregate(&with_mask);
    let depth_only = aggregate(&depth_only);
    let mapping = rummage_mapping::bench::measure(
        &rummage_mapping::MappingConfig::default(),
        &labelled,
        a.repeats,
    )?;
    Ok(PerceptionBenchFigures {
        position_error_mm_mean: with_mask.position_error_mm_mean,
        position_error_mm_p95: with_mask.position_error_mm_p95,
        yaw_error_deg_mean: with_mask.yaw_error_deg_mean,
        recognition_rate: with_mask.recognition_rate,
        recognition_rate_depth_only: depth_only.recognition_rate,
        perception_ms_median: median_p95(times).0,
        map_update_ms_median: mapping.map_update_ms_median,
        map_bytes: mapping.map_bytes,
        with_mask,
        depth_only,
        mapping,
    })
}

/// Arguments of `bench render`.
#[derive(Args, Debug)]
pub struct RenderBenchArgs {
    /// Image width.
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Image height.
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Objects per scene.
    #[arg(long, default_value_t = 14)]
    pub objects: usize,
    /// Scenes to render.
    #[arg(long, default_value_t = 10)]
    pub scenes: u64,
    /// Renders per scene.
    #[arg(long, default_value_t = 10)]
    pub repeats: u32,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
}

/// Figures of the render benchmark.
#[derive(Serialize, Debug)]
pub struct RenderFigures {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Objects per scene.
    pub objects: usize,
    /// Renders timed.
    pub renders: usize,
    /// Median render time (ms).
    pub render_ms_median: f64,
    /// 95th-percentile render time (ms).
    pub render_ms_p95: f64,
    /// Rays per second at the median.
    pub rays_per_s: f64,
    /// Worker threads used.
    pub threads: usize,
}

/// Median and p95 of a sample.
pub fn median_p95(mut v: Vec<f64>) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.95))
}

/// Runs the render benchmark.
pub fn render_bench(a: &RenderBenchArgs) -> Result<RenderFigures> {
    let mut times = Vec::new();
    for seed in 0..a.scenes {
        let scene = generate(&GenerateOptions {
            objects: a.objects,
            seed,
            ..Default::default()
        })?;
        let world = World::new(scene.clone());
        let renderer = Renderer::new(world.renderables(&[]));
        // Warm up once per scene.
        let _ = renderer.render(&scene.camera, a.width, a.height);
        for _ in 0..a.repeats {
            let t = Instant::now();
            let view = renderer.render(&scene.camera, a.width, a.height);
            times.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(view);
        }
    }
    let renders = times.len();
    let (median, p95) = median_p95(times);
    Ok(RenderFigures {
        width: a.width,
        height: a.height,
        objects: a.objects,
        renders,
        render_ms_median: median,
        render_ms_p95: p95,
        rays_per_s: (a.width as f64 * a.height as f64) / (median * 1e-3),
        threads: rayon::current_num_threads(),
    })
}

/// Runs a benchmark subcommand.
pub fn run(cmd: BenchCommand) -> Result<ExitCode> {
    match cmd {
        BenchCommand::Render(a) => {
            let f = render_bench(&a)?;
            println!(
                "render {}x{} ({} objects, {} renders, {} threads)",
                f.width, f.height, f.objects, f.renders, f.threads
            );
            println!(
                "  median {:.2} ms   p95 {:.2} ms   {:.1} M rays/s",
                f.render_ms_median,
                f.render_ms_p95,
                f.rays_per_s / 1e6
            );
            if a.json {
                println!("{}", serde_json::to_string(&f)?);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Motion(a) => {
            let f = super::bench_motion::motion_bench(&a)?;
            println!(
                "motion planning on {} sensed scenes of {} objects",
                f.problems, a.objects
            );
            println!(
                "  picks: {} tried, {} with a feasible grasp, {} planned: success rate {:.1} %",
                f.picks,
                f.picks_feasible,
                f.picks_planned,
                f.success_rate * 100.0
            );
            println!(
                "  pick plan {:.2} ms median, p95 {:.2} ms (planned picks: {:.2} ms median, verification {:.2} ms)",
                f.pick_plan_ms_median, f.pick_plan_ms_p95, f.pick_plan_ms_median_planned, f.pick_verify_ms_median
            );
            let ph = &f.pick_phase_ms_mean;
            println!(
                "  mean per pick: setup {:.2}, grasps {:.2}, transit {:.2}, lift {:.2}, report {:.2}, final check {:.2} ms",
                ph.setup, ph.grasps, ph.transit, ph.lift, ph.report, ph.verify
            );
            println!(
                "  places: {} of {} planned, {:.2} ms median",
                f.places_planned, f.places, f.place_plan_ms_median
            );
            println!(
                "  {:.0} collision checks/s, IK {:.1} µs per solve",
                f.checks_per_s, f.ik_us_mean
            );
            if a.json {
                println!("{}", serde_json::to_string(&f)?);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Parallel(a) => {
            let f = super::bench_motion::parallel_bench(&a)?;
            let from = match f.pool_session {
                super::bench_motion::PoolSession::Router => "the router's own session",
                super::bench_motion::PoolSession::Client => "a client session of the router",
            };
            println!(
                "{} plan requests through the worker pool over Zenoh, from {from}, {} rounds (medians)",
                f.requests, f.rounds
            );
            println!(
                "  1 worker:  {:.2} s (median latency {:.2} ms, {:.2} s of planning)",
                f.one_worker_s, f.latency_ms_median_1, f.planning_s_1
            );
            println!(
                "  2 workers: {:.2} s (median latency {:.2} ms, {:.2} s of planning)",
                f.two_workers_s, f.latency_ms_median_2, f.planning_s_2
            );
            if let (Some(c1), Some(c2)) =
                (f.client_cpu_ms_per_request_1, f.client_cpu_ms_per_request_2)
            {
                println!(
                    "  CPU per request outside planning: client and router {c1:.2} ms (1 worker), {c2:.2} ms (2 workers)"
                );
            }
            if let (Some(o1), Some(o2), Some(m1), Some(m2)) = (
                f.worker_other_cpu_ms_per_request_1,
                f.worker_other_cpu_ms_per_request_2,
                f.worker_main_cpu_s_1,
                f.worker_main_cpu_s_2,
            ) {
                println!(
                    "  workers' Zenoh threads: {o1:.2} ms CPU per request (1 worker), {o2:.2} ms (2 workers)"
                );
                println!(
                    "  workers' planning threads on a core: {m1:.2} s of {:.2} s planning (1 worker), {m2:.2} s of {:.2} s (2 workers)",
                    f.planning_s_1, f.planning_s_2
                );
            }
            if let (Some(c1), Some(c2), Some(w1), Some(w2)) = (
                f.client_switches_per_request_1,
                f.client_switches_per_request_2,
                f.worker_switches_per_request_1,
                f.worker_switches_per_request_2,
            ) {
                println!(
                    "  context switches per request: client and router {c1:.1} (1 worker), {c2:.1} (2 workers); workers {w1:.1}, {w2:.1}"
                );
            }
            let each: Vec<String> = f.speedup_rounds.iter().map(|v| format!("{v:.2}")).collect();
            println!(
                "  speedup with 2 workers: {:.2}x (rounds: {})",
                f.speedup_2_workers,
                each.join(", ")
            );
            let each: Vec<String> = f
                .in_process_speedup_rounds
                .iter()
                .map(|v| format!("{v:.2}"))
                .collect();
            println!(
                "  the same batches in this process, no messaging: 1 thread {:.2} s, 2 threads {:.2} s, {:.2}x (rounds: {})",
                f.in_process_1_thread_s,
                f.in_process_2_threads_s,
                f.in_process_speedup_2_threads,
                each.join(", ")
            );
            println!(
                "  two ideal workers taking these requests in order (one thread's planning times): {:.2}x",
                f.schedule_bound_2_workers
            );
            if a.json {
                println!("{}", serde_json::to_string(&f)?);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Transport(a) => {
            let f = super::bench_transport::transport_bench(&a)?;
            println!(
                "transport through a local router ({} round trips each)",
                a.iterations
            );
            println!(
                "  plan query ({} B):   {:.1} µs median; bare Zenoh get of the same size {:.1} µs",
                f.plan_request_bytes, f.plan_query_us_median, f.bare_query_us_median
            );
            println!(
                "  voxel map ({} B) pub/sub echo: {:.1} µs median; bare Zenoh put {:.1} µs",
                f.map_bytes, f.map_pubsub_us_median, f.bare_pubsub_us_median
            );
            if a.json {
                println!("{}", serde_json::to_string(&f)?);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::All(a) => {
            let f = super::bench_transport::all_bench(&a)?;
            if a.json {
                println!("{}", serde_json::to_string(&f)?);
            }
            Ok(ExitCode::SUCCESS)
        }
        BenchCommand::Perception(a) => {
            let f = perception_bench(&a)?;
            println!(
                "perception on {} scenes of {:?} objects (objects ≥ 30 % visible)",
                a.scenes, a.objects
            );
            for (name, p) in [("with mask", &f.with_mask), ("depth only", &f.depth_only)] {
                println!(
                    "  {name:<10}  {:>4} objects  recognised {:>5.1} %  position {:.2} mm (p95 {:.2})  height ≤ {:.2} mm  yaw {:.2}° (p95 {:.2})",
                    p.well_seen,
                    p.recognition_rate * 100.0,
                    p.position_error_mm_mean,
                    p.position_error_mm_p95,
                    p.height_error_mm_max,
                    p.yaw_error_deg_mean,
                    p.yaw_error_deg_p95
                );
            }
            println!(
                "  perception {:.2} ms/frame (median, with mask)",
                f.perception_ms_median
            );
            println!(
                "  map update {:.2} ms median, p95 {:.2} ms, first {:.2} ms; map message {} bytes; {} voxels",
                f.mapping.map_update_ms_median,
                f.mapping.map_update_ms_p95,
                f.mapping.map_first_update_ms_median,
                f.mapping.map_bytes,
                f.mapping.voxels
            );
            if a.json {
                println!("{}", serde_json::to_string(&f)?);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
