//! Images for people to look at: PNG writing and colour maps.

use anyhow::{Context, Result};
use std::path::Path;

/// Writes an 8-bit RGB PNG.
pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc
        .write_header()
        .with_context(|| format!("writing {}", path.display()))?;
    w.write_image_data(rgb)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Writes a 16-bit greyscale PNG (e.g. depth in millimetres).
pub fn write_gray16_png(path: &Path, width: u32, height: u32, values: &[u16]) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    let mut w = enc
        .write_header()
        .with_context(|| format!("writing {}", path.display()))?;
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    w.write_image_data(&bytes)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Maps depth (metres, NaN invalid) to a readable colour image: near is
/// yellow, far is dark blue (viridis-like), invalid is black.
pub fn depth_to_rgb(depth: &[f32]) -> Vec<u8> {
    let valid = depth.iter().copied().filter(|d| d.is_finite());
    let (lo, hi) = valid.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), d| {
        (a.min(d), b.max(d))
    });
    let span = (hi - lo).max(1e-6);
    let mut out = Vec::with_capacity(depth.len() * 3);
    for &d in depth {
        if d.is_finite() {
            out.extend_from_slice(&viridis(1.0 - (d - lo) / span));
        } else {
            out.extend_from_slice(&[0, 0, 0]);
        }
    }
    out
}

/// A compact viridis approximation for `t` in `[0, 1]`.
pub fn viridis(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let mut c = [0u8; 3];
    for ch in 0..3 {
        c[ch] = (STOPS[i][ch] * (1.0 - f) + STOPS[i + 1][ch] * f).round() as u8;
    }
    c
}

/// Distinct colours for segmentation labels (0 = black).
pub fn label_to_rgb(labels: &[u32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(labels.len() * 3);
    for &l in labels {
        if l == 0 {
            out.extend_from_slice(&[0, 0, 0]);
        } else {
            // Golden-angle hues, full saturation.
            let h = (l as f32 * 0.618_034).fract() * 6.0;
            let x = 1.0 - (h % 2.0 - 1.0).abs();
            let (r, g, b) = match h as u32 {
                0 => (1.0, x, 0.0),
                1 => (x, 1.0, 0.0),
                2 => (0.0, 1.0, x),
                3 => (0.0, x, 1.0),
                4 => (x, 0.0, 1.0),
                _ => (1.0, 0.0, x),
            };
            out.extend_from_slice(&[
                (r * 230.0) as u8 + 25,
                (g * 230.0) as u8 + 25,
                (b * 230.0) as u8 + 25,
            ]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_maps() {
        let d = depth_to_rgb(&[0.5, 1.0, f32::NAN]);
        assert_eq!(&d[6..9], &[0, 0, 0]);
        assert_ne!(&d[0..3], &d[3..6]);
        let l = label_to_rgb(&[0, 17, 18]);
        assert_eq!(&l[0..3], &[0, 0, 0]);
        assert_ne!(&l[3..6], &l[6..9]);
    }
}
