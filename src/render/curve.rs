//! Loss curves: each series against the step, on a log scale (losses span decades), one colour
//! per series in the order given, with the axes and a light grid at every power of ten. The
//! caller says in words which colour is which (there is no text rendering here).
use std::path::Path;

use image::{Rgb, RgbImage};

use super::{line, FLOOR, INK, WHITE};
use crate::error::Result;

pub const COLOURS: [Rgb<u8>; 6] = [Rgb([200, 60, 40]), Rgb([40, 90, 200]), Rgb([40, 150, 70]), Rgb([200, 140, 20]), Rgb([130, 60, 170]), Rgb([90, 90, 90])];
pub const COLOUR_NAMES: [&str; 6] = ["red", "blue", "green", "orange", "purple", "grey"];

/// Which colour is which series, in words: "reconstruction red, KL blue".
pub fn legend(names: &[&str]) -> String {
    names.iter().zip(COLOUR_NAMES).map(|(n, c)| format!("{n} {c}")).collect::<Vec<_>>().join(", ")
}

/// `points`: (step, one value per series). Non-positive or non-finite values are skipped.
pub fn render(points: &[(u64, Vec<f32>)], width: u32, height: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, WHITE);
    let margin = 24.0;
    let (w, h) = (width as f64 - 2.0 * margin, height as f64 - 2.0 * margin);
    let vals = points.iter().flat_map(|(_, v)| v.iter().copied()).filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min((v as f64).log10()), b.max((v as f64).log10())));
    if !lo.is_finite() || points.is_empty() {
        return img;
    }
    let (lo, hi) = (lo.floor(), hi.ceil().max(lo.floor() + 1.0));
    let (s0, s1) = (points[0].0 as f64, points[points.len() - 1].0.max(points[0].0 + 1) as f64);
    let px = |step: u64, v: f64| (margin + (step as f64 - s0) / (s1 - s0) * w, margin + (hi - v.log10()) / (hi - lo) * h);
    for decade in lo as i64..=hi as i64 {
        let y = margin + (hi - decade as f64) / (hi - lo) * h;
        line(&mut img, (margin, y), (margin + w, y), 1.0, FLOOR);
    }
    line(&mut img, (margin, margin), (margin, margin + h), 1.5, INK);
    line(&mut img, (margin, margin + h), (margin + w, margin + h), 1.5, INK);
    let series = points.iter().map(|(_, v)| v.len()).max().unwrap_or(0);
    for k in 0..series {
        let c = COLOURS[k % COLOURS.len()];
        let mut last: Option<(f64, f64)> = None;
        for (step, v) in points {
            match v.get(k).copied().filter(|x| x.is_finite() && *x > 0.0) {
                Some(x) => {
                    let p = px(*step, x as f64);
                    if let Some(q) = last {
                        line(&mut img, q, p, 1.5, c);
                    }
                    last = Some(p);
                }
                None => last = None,
            }
        }
    }
    img
}

pub fn write_png(points: &[(u64, Vec<f32>)], path: &Path) -> Result<()> {
    crate::fsio::write_png(&render(points, 640, 360), path)
}

/// Where a checkpoint's loss curve goes: beside it, `<name>.loss.png`.
pub fn path_beside(checkpoint: &Path) -> std::path::PathBuf {
    let mut p = checkpoint.to_path_buf();
    let name = p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "model".into());
    p.set_file_name(format!("{name}.loss.png"));
    p
}
