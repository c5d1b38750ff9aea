//! `rummage scene …`: generate and render simulated scenes.

use crate::images::{depth_to_rgb, label_to_rgb, write_rgb_png};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use rummage_msgs::sensor::LABEL_OBJECT_BASE;
use rummage_sim::{generate, GenerateOptions, Scene, World};
use serde::Serialize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Scene subcommands.
#[derive(Subcommand, Debug)]
pub enum SceneCommand {
    /// Generate a scene of the seed paper's protocol and write it as JSON.
    Generate(GenerateArgs),
    /// Render a scene's camera view to color.png, depth.png and segmentation.png.
    Render(RenderArgs),
}

/// Arguments of `scene generate`.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Number of objects, the target included.
    #[arg(long, default_value_t = 10)]
    pub objects: usize,
    /// Random seed (the same seed gives the same scene).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Add shelf walls and a ceiling around the table.
    #[arg(long)]
    pub shelf: bool,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `scene render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Scene file.
    pub file: PathBuf,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Image width (default: the scene camera's).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height (default: the scene camera's).
    #[arg(long)]
    pub height: Option<u32>,
    /// Also write the raw frame for replay through a sensor bridge:
    /// `depth_mm.png` (16-bit, millimetres, 0 = invalid) and `camera.json`
    /// (camera name, intrinsics, optical-frame pose).
    #[arg(long)]
    pub raw: bool,
    /// Print one JSON object as the last line.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct ObjectReport {
    id: u32,
    model: String,
    target: bool,
    visible_pixels: usize,
}

#[derive(Serialize)]
struct RenderReport {
    objects: Vec<ObjectReport>,
    render_ms: f64,
    width: u32,
    height: u32,
    out: PathBuf,
}

/// Runs a scene subcommand.
pub fn run(cmd: SceneCommand) -> Result<ExitCode> {
    match cmd {
        SceneCommand::Generate(a) => {
            let opts = GenerateOptions {
                objects: a.objects,
                seed: a.seed,
                shelf: a.shelf,
                ..Default::default()
            };
            let scene = generate(&opts)?;
            scene.save(&a.out)?;
            println!(
                "wrote {} ({} objects, target {})",
                a.out.display(),
                scene.objects.len(),
                scene.target
            );
            Ok(ExitCode::SUCCESS)
        }
        SceneCommand::Render(a) => {
            let scene = Scene::load(&a.file)?;
            let w = a.width.unwrap_or(scene.camera.intrinsics.width);
            let h = a.height.unwrap_or(scene.camera.intrinsics.height);
            anyhow::ensure!(
                w > 0 && h > 0 && w <= 8192 && h <= 8192,
                "--width and --height must be in 1..=8192"
            );
            std::fs::create_dir_all(&a.out)
                .with_context(|| format!("creating {}", a.out.display()))?;
            let world = World::new(scene.clone());
            let t = Instant::now();
            let view = world.render(w, h, &[]);
            let render_ms = t.elapsed().as_secs_f64() * 1e3;
            write_rgb_png(&a.out.join("color.png"), w, h, &view.color)?;
            write_rgb_png(&a.out.join("depth.png"), w, h, &depth_to_rgb(&view.depth))?;
            write_rgb_png(
                &a.out.join("segmentation.png"),
                w,
                h,
                &label_to_rgb(&view.labels),
            )?;
            if a.raw {
                let mm: Vec<u16> = view
                    .depth
                    .iter()
                    .map(|&d| {
                        if d.is_finite() {
                            (d * 1000.0).round().clamp(1.0, u16::MAX as f32) as u16
                        } else {
                            0
                        }
                    })
                    .collect();
                crate::images::write_gray16_png(&a.out.join("depth_mm.png"), w, h, &mm)?;
                let camera = serde_json::json!({
                    "camera": scene.camera.name,
                    "intrinsics": scene.camera.intrinsics.resized(w, h),
                    "pose": scene.camera.pose,
                });
                std::fs::write(
                    a.out.join("camera.json"),
                    serde_json::to_string_pretty(&camera)?,
                )?;
            }
            let objects: Vec<ObjectReport> = scene
                .objects
                .iter()
                .map(|o| ObjectReport {
                    id: o.id.0,
                    model: scene
                        .model_of(o)
                        .map(|m| m.name.clone())
                        .unwrap_or_default(),
                    target: o.id == scene.target,
                    visible_pixels: view.count_label(LABEL_OBJECT_BASE + o.id.0),
                })
                .collect();
            for o in &objects {
                println!(
                    "object {:>3} {:<14} {:>7} px{}",
                    o.id,
                    o.model,
                    o.visible_pixels,
                    if o.target { "  <- target" } else { "" }
                );
            }
            println!(
                "rendered {w}x{h} in {render_ms:.2} ms into {}",
                a.out.display()
            );
            if a.json {
                let report = RenderReport {
                    objects,
                    render_ms,
                    width: w,
                    height: h,
                    out: a.out,
                };
                println!("{}", serde_json::to_string(&report)?);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
