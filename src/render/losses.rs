//! Training losses: the log a run writes beside its checkpoint (`<name>.losses.csv`, one row per
//! logged step) and its plot (`gpu-style plot training`, and `<name>.losses.png` / `.svg` beside
//! the checkpoint at every save). The plot has a title, a log-scale loss axis labelled at every
//! power of ten, a step axis, and a legend naming each series. PNG and SVG come from one layout,
//! as in `render::timeline`.
use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};

use super::{Mark, INK};
use crate::error::{Error, Result};

/// Series colours, in the order the log's columns come.
pub const COLOURS: [Rgb<u8>; 6] = [
    Rgb([200, 60, 40]),
    Rgb([40, 90, 200]),
    Rgb([40, 150, 70]),
    Rgb([200, 140, 20]),
    Rgb([130, 60, 170]),
    Rgb([90, 90, 90]),
];

/// A run's losses: the series' names and, per logged step, one value per series (NaN where a
/// series was not computed at that step).
#[derive(Clone, Debug, PartialEq)]
pub struct LossLog {
    pub names: Vec<String>,
    pub rows: Vec<(u64, Vec<f32>)>,
}

impl LossLog {
    pub fn new(names: &[&str]) -> LossLog {
        LossLog { names: names.iter().map(|n| n.to_string()).collect(), rows: Vec::new() }
    }

    /// The log of a run that resumes: the rows already in `path` before `first_step`, when the
    /// file exists and has the same series; a fresh log otherwise.
    pub fn resume(path: &Path, names: &[&str], first_step: u64) -> LossLog {
        match std::fs::read_to_string(path).ok().and_then(|t| LossLog::parse(&t).ok()) {
            Some(mut old) if old.names.iter().map(String::as_str).eq(names.iter().copied()) => {
                old.rows.retain(|(s, _)| *s < first_step);
                old
            }
            _ => LossLog::new(names),
        }
    }

    pub fn push(&mut self, step: u64, values: Vec<f32>) {
        self.rows.push((step, values));
    }

    /// CSV: a header `step,<name>,...`, then one row per logged step.
    pub fn to_csv(&self) -> String {
        let mut out = format!("step,{}\n", self.names.join(","));
        for (step, values) in &self.rows {
            let cells: Vec<String> = values
                .iter()
                .map(|v| if v.is_finite() { format!("{v}") } else { String::new() })
                .collect();
            out.push_str(&format!("{step},{}\n", cells.join(",")));
        }
        out
    }

    pub fn parse(text: &str) -> Result<LossLog> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header = lines.next().ok_or_else(|| Error::Invalid("the loss log is empty".into()))?;
        let mut columns = header.split(',').map(str::trim);
        if columns.next() != Some("step") {
            return Err(Error::Invalid(format!(
                "the loss log's header should start with 'step', not {header:?}"
            )));
        }
        let names: Vec<String> = columns.map(String::from).collect();
        if names.is_empty() {
            return Err(Error::Invalid("the loss log names no series".into()));
        }
        let mut rows = Vec::new();
        for (i, l) in lines.enumerate() {
            let mut cells = l.split(',').map(str::trim);
            let bad = || Error::Invalid(format!("line {} of the loss log: {l:?}", i + 2));
            let step = cells.next().and_then(|s| s.parse::<u64>().ok()).ok_or_else(bad)?;
            let values: Vec<f32> =
                cells
                    .map(|c| {
                        if c.is_empty() {
                            Ok(f32::NAN)
                        } else {
                            c.parse::<f32>().map_err(|_| bad())
                        }
                    })
                    .collect::<Result<_>>()?;
            if values.len() != names.len() {
                return Err(bad());
            }
            rows.push((step, values));
        }
        Ok(LossLog { names, rows })
    }

    pub fn read(path: &Path) -> Result<LossLog> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        LossLog::parse(&text).map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))
    }

    /// Writes the log (atomically) and its plot as PNG and SVG beside it.
    pub fn save(&self, csv: &Path, title: &str) -> Result<()> {
        crate::fsio::write_atomic(csv, self.to_csv().as_bytes())?;
        if self.rows.is_empty() {
            return Ok(());
        }
        write(title, self, &csv.with_extension("png")).map(|_| ())
    }
}

/// Where a checkpoint's loss log goes: beside it, `<name>.losses.csv` (the plots take the same
/// name with `.png` and `.svg`).
pub fn log_beside(checkpoint: &Path) -> PathBuf {
    let mut p = checkpoint.to_path_buf();
    let name =
        p.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "model".into());
    p.set_file_name(format!("{name}.losses.csv"));
    p
}

const WIDTH: u32 = 760;
const PLOT_H: u32 = 360;
const LEFT_MARGIN: f64 = 70.0;
const RIGHT_MARGIN: f64 = 20.0;
const TOP: f64 = 44.0;
const AXIS_H: u32 = 52;
const LEGEND_ROW: u32 = 22;
const GRID: Rgb<u8> = Rgb([225, 225, 230]);

/// A step count as the axis writes it: 1500 → "1.5k".
fn steps_label(s: f64) -> String {
    if s >= 1000.0 {
        format!("{}k", (s / 100.0).round() / 10.0)
    } else {
        format!("{s:.0}")
    }
}

fn layout(title: &str, log: &LossLog) -> (u32, u32, Vec<Mark>) {
    let legend_rows = log.names.len().div_ceil(3) as u32;
    let height = TOP as u32 + PLOT_H + AXIS_H + legend_rows * LEGEND_ROW + 8;
    let mut marks =
        vec![Mark::Text { x: 12.0, y: 6.0, px: 17.0, text: title.to_string(), colour: INK }];
    let (x0, x1, y0, y1) = (LEFT_MARGIN, WIDTH as f64 - RIGHT_MARGIN, TOP, TOP + PLOT_H as f64);
    let positive =
        log.rows.iter().flat_map(|(_, v)| v.iter().copied()).filter(|v| v.is_finite() && *v > 0.0);
    let (lo, hi) = positive.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min((v as f64).log10()), b.max((v as f64).log10()))
    });
    let (lo, hi) =
        if lo.is_finite() { (lo.floor(), hi.ceil().max(lo.floor() + 1.0)) } else { (-1.0, 0.0) };
    let (s0, s1) = match (log.rows.first(), log.rows.last()) {
        (Some(a), Some(b)) => (a.0 as f64, (b.0.max(a.0 + 1)) as f64),
        _ => (0.0, 1.0),
    };
    let px = |step: f64, v: f64| {
        (x0 + (step - s0) / (s1 - s0) * (x1 - x0), y0 + (hi - v.log10()) / (hi - lo) * (y1 - y0))
    };
    // the loss axis: a grid line and a label at every power of ten
    for decade in lo as i64..=hi as i64 {
        let y = y0 + (hi - decade as f64) / (hi - lo) * (y1 - y0);
        marks.push(Mark::Line { a: (x0, y), b: (x1, y), w: 1.0, colour: GRID });
        marks.push(Mark::Text {
            x: 8.0,
            y: y - 7.0,
            px: 12.0,
            text: format!("1e{decade}"),
            colour: INK,
        });
    }
    // the step axis: about 6 ticks at 1, 2 or 5 × 10^k steps
    let raw = (s1 - s0) / 6.0;
    let p10 = 10f64.powf(raw.max(1.0).log10().floor());
    let tick =
        [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * p10).find(|t| *t >= raw).unwrap_or(p10 * 10.0);
    let mut s = (s0 / tick).ceil() * tick;
    while s <= s1 {
        let (x, _) = px(s, 10f64.powf(lo));
        marks.push(Mark::Line { a: (x, y1), b: (x, y1 + 5.0), w: 1.0, colour: INK });
        marks.push(Mark::Text {
            x: x - 12.0,
            y: y1 + 8.0,
            px: 12.0,
            text: steps_label(s),
            colour: INK,
        });
        s += tick;
    }
    marks.push(Mark::Line { a: (x0, y0), b: (x0, y1), w: 1.5, colour: INK });
    marks.push(Mark::Line { a: (x0, y1), b: (x1, y1), w: 1.5, colour: INK });
    marks.push(Mark::Text {
        x: (x0 + x1) / 2.0 - 40.0,
        y: y1 + 26.0,
        px: 12.0,
        text: "training step".into(),
        colour: INK,
    });
    marks.push(Mark::Text {
        x: x0 + 8.0,
        y: y0 - 16.0,
        px: 12.0,
        text: "loss (log scale)".into(),
        colour: INK,
    });
    for k in 0..log.names.len() {
        let colour = COLOURS[k % COLOURS.len()];
        let mut last: Option<(f64, f64)> = None;
        let mut drawn = 0;
        for (step, v) in &log.rows {
            match v.get(k).copied().filter(|x| x.is_finite() && *x > 0.0) {
                Some(x) => {
                    let p = px(*step as f64, x as f64);
                    if let Some(q) = last {
                        marks.push(Mark::Line { a: q, b: p, w: 1.5, colour });
                    }
                    last = Some(p);
                    drawn += 1;
                }
                None => last = None,
            }
        }
        // a single logged value still shows, as a dot
        if drawn == 1 {
            if let Some(p) = last {
                marks.push(Mark::Dot { at: p, r: 3.0, colour });
            }
        }
        let (row, col) = ((k / 3) as u32, (k % 3) as f64);
        let (lx, ly) = (x0 + col * 220.0, (TOP as u32 + PLOT_H + AXIS_H + row * LEGEND_ROW) as f64);
        marks.push(Mark::Line { a: (lx, ly + 8.0), b: (lx + 24.0, ly + 8.0), w: 3.0, colour });
        let name = if drawn == 0 {
            format!("{} (not logged)", log.names[k])
        } else {
            log.names[k].clone()
        };
        marks.push(Mark::Text { x: lx + 32.0, y: ly, px: 13.0, text: name, colour: INK });
    }
    (WIDTH, height, marks)
}

pub fn render(title: &str, log: &LossLog) -> RgbImage {
    let (w, h, marks) = layout(title, log);
    super::rasterise(w, h, &marks)
}

pub fn svg(title: &str, log: &LossLog) -> String {
    let (w, h, marks) = layout(title, log);
    super::svg_of(w, h, &marks)
}

/// Writes the plot as PNG to `png` and as SVG beside it; returns the SVG's path.
pub fn write(title: &str, log: &LossLog, png: &Path) -> Result<PathBuf> {
    if log.rows.is_empty() {
        return Err(Error::Invalid("the loss log has no rows to plot".into()));
    }
    crate::fsio::write_png(&render(title, log), png)?;
    let svg_path = png.with_extension("svg");
    crate::fsio::write_atomic(&svg_path, svg(title, log).as_bytes())?;
    Ok(svg_path)
}
