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
    }
}
