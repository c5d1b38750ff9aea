//! The plots, as PNG, drawn with `plotters` on its bitmap backend.
//!
//! Text uses no system font: Noto Sans Regular (Apache-2.0, from the
//! `ttf-noto-sans` crate, compiled into the binary) is registered with
//! plotters' `ab_glyph` renderer as `sans-serif`.

use super::summary::Summary;
use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The files [`write_plots`] writes, relative to the experiment directory.
pub const PLOTS: [&str; 5] = [
    "success_rate.png",
    "timeouts.png",
    "actions.png",
    "planning_time.png",
    "moves.png",
];

const FONT: &str = "sans-serif";
const SIZE: (u32, u32) = (900, 560);

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        if plotters::style::register_font(FONT, FontStyle::Normal, ttf_noto_sans::REGULAR).is_err()
        {
            tracing::warn!("the embedded font did not load: plots will lack text");
        }
    });
}

fn color(i: usize) -> RGBColor {
    const C: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    C[i % C.len()]
}

/// One line per algorithm: (algorithm, runs of [(objects, value)]); a
/// missing value (no trial, no commonly solved scene) breaks the line.
type Lines = Vec<(String, Vec<Vec<(i32, f64)>>)>;

const LEGEND_WIDTH: u32 = 170;

/// A chart's title, marked when there is nothing to plot.
fn caption(title: &str, empty: bool) -> String {
    if empty {
        format!("{title} (no data)")
    } else {
        title.to_string()
    }
}

/// A drawing area of a bitmap.
type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// A white canvas of [`SIZE`] at `path`: the whole of it (to present) and
/// its plot area, with the legend beside it where it hides no data.
fn canvas(path: &Path) -> Result<(Area<'_>, Area<'_>, Area<'_>)> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE)
        .map_err(|e| anyhow!("plotting {}: {e}", path.display()))?;
    let (plot_area, legend_area) = root.split_horizontally(SIZE.0 - LEGEND_WIDTH);
    Ok((root, plot_area, legend_area))
}

fn line_chart(
    path: &Path,
    title: &str,
    y_desc: &str,
    objects: &[usize],
    lines: &Lines,
    y_max: Option<f64>,
) -> Result<()> {
    register_font();
    let lo = objects.iter().copied().min().unwrap_or(0) as i32 - 1;
    let hi = objects.iter().copied().max().unwrap_or(0) as i32 + 1;
    let data_max = lines
        .iter()
        .flat_map(|(_, runs)| runs.iter().flatten().map(|p| p.1))
        .fold(0.0f64, f64::max);
    let y_hi = y_max.unwrap_or(if data_max > 0.0 { data_max * 1.15 } else { 1.0 });
    let caption = caption(title, lines.iter().all(|(_, runs)| runs.is_empty()));
    let err = |e: &dyn std::fmt::Display| anyhow!("plotting {}: {e}", path.display());
    let (root, plot_area, legend_area) = canvas(path)?;
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(caption, (FONT, 26))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(lo..hi, 0.0..y_hi)
        .map_err(|e| err(&e))?;
    let shown: Vec<i32> = objects.iter().map(|&n| n as i32).collect();
    chart
        .configure_mesh()
        .x_labels((hi - lo + 1) as usize)
        .x_label_formatter(&|x| {
            if shown.contains(x) {
                x.to_string()
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|y| {
            if y_hi >= 10.0 {
                format!("{y:.0}")
            } else {
                format!("{y:.1}")
            }
        })
        .x_desc("objects")
        .y_desc(y_desc)
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| err(&e))?;
    for (i, (name, runs)) in lines.iter().enumerate() {
        let c = color(i);
        for run in runs {
            chart
                .draw_series(LineSeries::new(run.iter().copied(), c.stroke_width(3)))
                .map_err(|e| err(&e))?;
            chart
                .draw_series(run.iter().map(|&p| Circle::new(p, 5, c.filled())))
                .map_err(|e| err(&e))?;
        }
        let y = 70 + 28 * i as i32;
        legend_area
            .draw(&PathElement::new(vec![(8, y), (36, y)], c.stroke_width(3)))
            .map_err(|e| err(&e))?;
        legend_area
            .draw(&Circle::new((22, y), 5, c.filled()))
            .map_err(|e| err(&e))?;
        legend_area
            .draw(&Text::new(
                name.clone(),
                (44, y - 9),
                (FONT, 16).into_font().color(&BLACK),
            ))
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// The horizontal offsets of `k` algorithms' strips around an object count
/// whose neighbours are `spacing` apart, and each strip's width.
fn strip_offsets(k: usize, spacing: f64) -> (Vec<f64>, f64) {
    let band = 0.8 * spacing;
    let width = band / k.max(1) as f64;
    let offsets = (0..k)
        .map(|i| -band / 2.0 + width * (i as f64 + 0.5))
        .collect();
    (offsets, width)
}

/// A point's spread inside its strip, in [-0.5, 0.5): deterministic (the
/// golden-ratio sequence of its index), so a plot is reproducible.
fn jitter(i: usize) -> f64 {
    (i as f64 * 0.618_033_988_75).fract() - 0.5
}

/// `moves.png`: a strip plot of the moves of every success, one strip per
/// algorithm beside each object count, with the median as a bar across the
/// strip.
fn moves_chart(path: &Path, s: &Summary) -> Result<()> {
    register_font();
    let spacing = s
        .objects
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64)
        .fold(f64::INFINITY, f64::min);
    let spacing = if spacing.is_finite() { spacing } else { 2.0 };
    let lo = s.objects.first().copied().unwrap_or(0) as f64 - spacing / 2.0;
    let hi = s.objects.last().copied().unwrap_or(0) as f64 + spacing / 2.0;
    let data_max = s
        .success_moves
        .values()
        .flatten()
        .map(|&(m, _)| m as f64)
        .fold(0.0f64, f64::max);
    let y_hi = (data_max * 1.1).max(5.0);
    let caption = caption(
        "Moves per success",
        s.success_moves.values().all(Vec::is_empty),
    );
    let err = |e: &dyn std::fmt::Display| anyhow!("plotting {}: {e}", path.display());
    let (root, plot_area, legend_area) = canvas(path)?;
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(caption, (FONT, 26))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(lo..hi, -0.5..y_hi)
        .map_err(|e| err(&e))?;
    let shown: Vec<usize> = s.objects.clone();
    chart
        .configure_mesh()
        .x_labels(((hi - lo) * 2.0).ceil() as usize + 1)
        .x_label_formatter(&|x| {
            let n = x.round();
            if (x - n).abs() < 1e-6 && n >= 0.0 && shown.contains(&(n as usize)) {
                format!("{n:.0}")
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|y| format!("{y:.0}"))
        .x_desc("objects")
        .y_desc("moves (relocations) per success")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 18))
        .disable_x_mesh()
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| err(&e))?;
    let (offsets, width) = strip_offsets(s.algorithms.len(), spacing);
    for (i, alg) in s.algorithms.iter().enumerate() {
        let c = color(i);
        for &n in &s.objects {
            let x0 = n as f64 + offsets[i];
            let moves = s.moves_of(n, alg);
            chart
                .draw_series(moves.iter().enumerate().map(|(j, &(m, _))| {
                    Circle::new(
                        (x0 + 0.6 * width * jitter(j), m as f64),
                        4,
                        c.mix(0.7).filled(),
                    )
                }))
                .map_err(|e| err(&e))?;
            if let Some(st) = s.move_stats(n, alg) {
                let half = 0.45 * width;
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x0 - half, st.median), (x0 + half, st.median)],
                        BLACK.stroke_width(3),
                    )))
                    .map_err(|e| err(&e))?;
            }
        }
        let y = 70 + 28 * i as i32;
        legend_area
            .draw(&Circle::new((22, y), 5, c.filled()))
            .map_err(|e| err(&e))?;
        legend_area
            .draw(&Text::new(
                alg.clone(),
                (44, y - 9),
                (FONT, 16).into_font().color(&BLACK),
            ))
            .map_err(|e| err(&e))?;
    }
    let y = 70 + 28 * s.algorithms.len() as i32;
    legend_area
        .draw(&PathElement::new(
            vec![(8, y), (36, y)],
            BLACK.stroke_width(3),
        ))
        .map_err(|e| err(&e))?;
    legend_area
        .draw(&Text::new(
            "median",
            (44, y - 9),
            (FONT, 16).into_font().color(&BLACK),
        ))
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Writes [`PLOTS`] into `dir`: success rate and time-outs against the
/// object count (one line per algorithm), the mean actions and planning
/// time on the commonly solved scenes, and a strip plot of the moves of
/// every success. Returns the files written.
pub fn write_plots(s: &Summary, dir: &Path) -> Result<Vec<PathBuf>> {
    let per_alg = |f: &dyn Fn(usize, &str) -> Option<f64>| -> Lines {
        s.algorithms
            .iter()
            .map(|a| {
                let mut runs: Vec<Vec<(i32, f64)>> = Vec::new();
                let mut run = Vec::new();
                for &n in &s.objects {
                    match f(n, a).filter(|v| v.is_finite()) {
                        Some(v) => run.push((n as i32, v)),
                        None if !run.is_empty() => runs.push(std::mem::take(&mut run)),
                        None => {}
                    }
                }
                if !run.is_empty() {
                    runs.push(run);
                }
                (a.clone(), runs)
            })
            .collect()
    };
    let max_trials = s
        .counts
        .values()
        .map(|c| c.trials)
        .max()
        .unwrap_or(1)
        .max(1);
    let charts: [(&str, &str, &str, Lines, Option<f64>); 4] = [
        (
            PLOTS[0],
            "Success rate",
            "targets retrieved (%)",
            per_alg(&|n, a| s.counts_of(n, a).success_pct()),
            Some(105.0),
        ),
        (
            PLOTS[1],
            "Time-outs",
            "trials that timed out",
            per_alg(&|n, a| {
                let c = s.counts_of(n, a);
                (c.trials > 0).then_some(c.timeouts as f64)
            }),
            Some(max_trials as f64 * 1.05),
        ),
        (
            PLOTS[2],
            "Actions on the commonly solved scenes",
            "mean actions",
            per_alg(&|n, a| s.means_of(n, a).map(|m| m.actions)),
            None,
        ),
        (
            PLOTS[3],
            "Planning time on the commonly solved scenes",
            "mean planning time (s)",
            per_alg(&|n, a| s.means_of(n, a).map(|m| m.planning_s)),
            None,
        ),
    ];
    let mut written = Vec::new();
    for (file, title, y, lines, y_max) in charts {
        let path = dir.join(file);
        line_chart(&path, title, y, &s.objects, &lines, y_max)?;
        written.push(path);
    }
    let path = dir.join(PLOTS[4]);
    moves_chart(&path, s)?;
    written.push(path);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::experiment::results::TrialRow;
    use crate::cli::experiment::summary::summarize;

    #[test]
    fn plots_are_png_files_even_without_common_scenes() {
        let dir = std::env::temp_dir().join(format!("rummage-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let row = |n: usize, alg: &str, success: bool| TrialRow {
            scene: format!("n{n}_s0"),
            objects: n,
            seed: 0,
            algorithm: alg.into(),
            success,
            failure: None,
            timed_out: !success,
            actions: Some(5),
            planning_s: Some(1.0),
            execution_s: Some(1.0),
            wall_s: Some(1.0),
            collisions: Some(0),
            refusals: Some(0),
            moves: Some(3),
            objects_moved: Some(2),
            max_moves_one_object: Some(2),
            map_refusals: Some(0),
        };
        let rows = vec![
            row(6, "rc-heuristic", true),
            row(6, "random", true),
            row(8, "rc-heuristic", true),
            row(8, "random", false),
        ];
        // One object count only (no spacing to measure), too.
        for rows in [
            rows.clone(),
            rows[2..].to_vec(),
            rows[..1].to_vec(),
            Vec::new(),
        ] {
            let files = write_plots(&summarize(&rows), &dir).unwrap();
            assert_eq!(files.len(), PLOTS.len());
            for f in files {
                let bytes = std::fs::read(&f).unwrap();
                assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{}", f.display());
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn strips_sit_side_by_side_inside_their_object_count() {
        let (off, w) = strip_offsets(4, 2.0);
        assert_eq!(off.len(), 4);
        assert!((w - 0.4).abs() < 1e-12);
        assert!(off.windows(2).all(|p| (p[1] - p[0] - w).abs() < 1e-12));
        assert!(off[0] - w / 2.0 >= -0.8 - 1e-12 && off[3] + w / 2.0 <= 0.8 + 1e-12);
        assert!((0..100).map(jitter).all(|j| (-0.5..0.5).contains(&j)));
    }
}
