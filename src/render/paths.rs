//! `gpu-style plot trajectory`: the hips' path on the floor (XZ, seen from above) of several
//! clips in one frame of reference, with a title, axes in cm, a legend, and a dot where each
//! path starts. PNG and SVG from one layout, as `render::timeline`.
use std::path::Path;

use glam::DVec3;
use image::{Rgb, RgbImage};

use super::{Mark, INK};
use crate::error::{Error, Result};

const SIZE: u32 = 560;
const MARGIN: u32 = 60;
const LEGEND: u32 = 24;

/// Path colours, in the order the clips are given.
const COLOURS: [Rgb<u8>; 5] = [
    Rgb([40, 40, 48]),
    Rgb([40, 150, 90]),
    Rgb([200, 60, 40]),
    Rgb([40, 90, 200]),
    Rgb([170, 110, 20]),
];

/// One clip's path: its name and the hips' floor position per frame (cm).
pub struct FloorPath {
    pub name: String,
    pub points: Vec<DVec3>,
}

struct Frame {
    scale: f64,
    x0: f64,
    z0: f64,
    step: f64,
}

fn fit(paths: &[FloorPath]) -> Frame {
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in paths.iter().flat_map(|p| &p.points) {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let span = (hi.x - lo.x).max(hi.z - lo.z).max(10.0) * 1.1;
    let scale = (SIZE - 2 * MARGIN) as f64 / span;
    let (cx, cz) = ((lo.x + hi.x) / 2.0, (lo.z + hi.z) / 2.0);
    // grid lines every 1, 2 or 5 × 10^k cm, about 5 across
    let raw = span / 5.0;
    let p10 = 10f64.powf(raw.log10().floor());
    let step =
        [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * p10).find(|s| *s >= raw).unwrap_or(p10 * 10.0);
    Frame { scale, x0: cx - span / 2.0, z0: cz - span / 2.0, step }
}

impl Frame {
    /// x to the right, z up the picture (seen from above)
    fn px(&self, p: DVec3) -> (f64, f64) {
        (
            MARGIN as f64 + (p.x - self.x0) * self.scale,
            (SIZE - MARGIN) as f64 - (p.z - self.z0) * self.scale,
        )
    }
}

const GRID: Rgb<u8> = Rgb([225, 225, 230]);

fn layout(title: &str, paths: &[FloorPath]) -> (u32, u32, Vec<Mark>) {
    let f = fit(paths);
    let h = SIZE + LEGEND * paths.len() as u32;
    let mut marks =
        vec![Mark::Text { x: 12.0, y: 10.0, px: 16.0, text: title.to_string(), colour: INK }];
    marks.push(Mark::Box { x: MARGIN, y: MARGIN, w: SIZE - 2 * MARGIN, h: 1, colour: GRID });
    let span = (SIZE - 2 * MARGIN) as f64 / f.scale;
    let first = |o: f64| (o / f.step).ceil() * f.step;
    let mut v = first(f.x0);
    while v <= f.x0 + span {
        let (x, _) = f.px(DVec3::new(v, 0.0, f.z0));
        marks.push(Mark::Line {
            a: (x, MARGIN as f64),
            b: (x, (SIZE - MARGIN) as f64),
            w: 1.0,
            colour: GRID,
        });
        marks.push(Mark::Text {
            x: x - 14.0,
            y: (SIZE - MARGIN) as f64 + 6.0,
            px: 11.0,
            text: format!("{v:.0}"),
            colour: INK,
        });
        v += f.step;
    }
    let mut v = first(f.z0);
    while v <= f.z0 + span {
        let (_, y) = f.px(DVec3::new(f.x0, 0.0, v));
        marks.push(Mark::Line {
            a: (MARGIN as f64, y),
            b: ((SIZE - MARGIN) as f64, y),
            w: 1.0,
            colour: GRID,
        });
        marks.push(Mark::Text {
            x: 6.0,
            y: y - 6.0,
            px: 11.0,
            text: format!("{v:.0}"),
            colour: INK,
        });
        v += f.step;
    }
    marks.push(Mark::Text {
        x: (SIZE / 2 - 40) as f64,
        y: (SIZE - MARGIN) as f64 + 24.0,
        px: 12.0,
        text: "x (cm)".into(),
        colour: INK,
    });
    marks.push(Mark::Text {
        x: 6.0,
        y: (MARGIN - 22) as f64,
        px: 12.0,
        text: "z (cm)".into(),
        colour: INK,
    });
    for (i, p) in paths.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        for w in p.points.windows(2) {
            marks.push(Mark::Line { a: f.px(w[0]), b: f.px(w[1]), w: 2.0, colour });
        }
        if let Some(&s) = p.points.first() {
            marks.push(Mark::Dot { at: f.px(s), r: 4.0, colour });
        }
        let y = (SIZE + LEGEND * i as u32) as f64 + 4.0;
        marks.push(Mark::Line { a: (12.0, y + 8.0), b: (36.0, y + 8.0), w: 3.0, colour });
        marks.push(Mark::Text { x: 44.0, y, px: 13.0, text: p.name.clone(), colour: INK });
    }
    (SIZE, h, marks)
}

pub fn render(title: &str, paths: &[FloorPath]) -> RgbImage {
    let (w, h, marks) = layout(title, paths);
    super::rasterise(w, h, &marks)
}

pub fn svg(title: &str, paths: &[FloorPath]) -> String {
    let (w, h, marks) = layout(title, paths);
    super::svg_of(w, h, &marks)
}

pub fn write(title: &str, paths: &[FloorPath], png: &Path) -> Result<std::path::PathBuf> {
    if paths.is_empty() {
        return Err(Error::Invalid("no clips to plot".into()));
    }
    crate::fsio::write_png(&render(title, paths), png)?;
    let svg_path = png.with_extension("svg");
    crate::fsio::write_atomic(&svg_path, svg(title, paths).as_bytes())?;
    Ok(svg_path)
}
