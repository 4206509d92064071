//! Per-foot contact timelines of several clips, one above another (for instance content,
//! contact clip and output): a title, for each clip two labelled rows (left foot red, right
//! blue, filled where the foot is in contact), a time axis in seconds and frames at 30 fps,
//! and a legend. Written as PNG ([`write_png`]) and as SVG ([`write_svg`]) from one layout.
use std::path::Path;

use image::{Rgb, RgbImage};

use super::{text, Mark, FLOOR, INK, LEFT, RIGHT};
use crate::error::{Error, Result};

pub const ROW: u32 = 16;
pub const GAP: u32 = 12;
pub const PX_PER_FRAME: u32 = 3;
const LABEL_WIDTH: u32 = 300;
const TITLE_HEIGHT: u32 = 36;
const AXIS_HEIGHT: u32 = 40;
const LEGEND_HEIGHT: u32 = 26;
const FPS: f64 = 30.0;

/// One clip's timeline: its name and per frame (left, right) contact at 30 fps.
pub struct Timeline {
    pub name: String,
    pub contacts: Vec<[bool; 2]>,
}

fn layout(title: &str, timelines: &[Timeline]) -> (u32, u32, Vec<Mark>) {
    let frames = timelines.iter().map(|t| t.contacts.len()).max().unwrap_or(0) as u32;
    let plot_w = (frames * PX_PER_FRAME).max(300);
    let legend_w: i64 = LEGEND.iter().map(|(l, _)| 28 + text::width(l, 13.0)).sum();
    let width = (LABEL_WIDTH + plot_w + 2 * GAP)
        .max(text::width(title, 18.0) as u32 + 2 * GAP)
        .max(LABEL_WIDTH + GAP + legend_w as u32 + GAP);
    let rows_h = timelines.len() as u32 * (2 * ROW + GAP);
    let height = TITLE_HEIGHT + rows_h + AXIS_HEIGHT + LEGEND_HEIGHT;
    let mut marks = vec![Mark::Text {
        x: (GAP) as f64,
        y: (8) as f64,
        px: 18.0,
        text: title.to_string(),
        colour: INK,
    }];
    let x0 = LABEL_WIDTH + GAP;
    for (i, t) in timelines.iter().enumerate() {
        let y0 = TITLE_HEIGHT + i as u32 * (2 * ROW + GAP);
        for (k, (side, colour)) in [("left", LEFT), ("right", RIGHT)].into_iter().enumerate() {
            let y = y0 + k as u32 * ROW;
            let name = if t.name.chars().count() > 30 {
                format!(
                    "…{}",
                    t.name
                        .chars()
                        .rev()
                        .take(29)
                        .collect::<Vec<_>>()
                        .into_iter()
                        .rev()
                        .collect::<String>()
                )
            } else {
                t.name.clone()
            };
            marks.push(Mark::Text {
                x: (GAP) as f64,
                y: (y + 1) as f64,
                px: 13.0,
                text: format!("{name} · {side}"),
                colour: INK,
            });
            marks.push(Mark::Box {
                x: x0,
                y,
                w: t.contacts.len() as u32 * PX_PER_FRAME,
                h: ROW - 3,
                colour: FLOOR,
            });
            // runs of contact as single boxes
            let mut f = 0;
            while f < t.contacts.len() {
                if t.contacts[f][k] {
                    let start = f;
                    while f < t.contacts.len() && t.contacts[f][k] {
                        f += 1;
                    }
                    marks.push(Mark::Box {
                        x: x0 + start as u32 * PX_PER_FRAME,
                        y,
                        w: (f - start) as u32 * PX_PER_FRAME,
                        h: ROW - 3,
                        colour,
                    });
                } else {
                    f += 1;
                }
            }
        }
    }
    // the time axis: a tick each second (each half second for short clips)
    let axis_y = TITLE_HEIGHT + rows_h;
    marks.push(Mark::Box { x: x0, y: axis_y, w: frames * PX_PER_FRAME, h: 1, colour: INK });
    let step = if frames as f64 / FPS < 3.0 { 0.5 } else { 1.0 };
    let mut s = 0.0;
    while s * FPS <= frames as f64 {
        let x = x0 + (s * FPS) as u32 * PX_PER_FRAME;
        marks.push(Mark::Box { x, y: axis_y, w: 1, h: 6, colour: INK });
        marks.push(Mark::Text {
            x: (x.saturating_sub(8)) as f64,
            y: (axis_y + 8) as f64,
            px: 12.0,
            text: format!("{s} s"),
            colour: INK,
        });
        marks.push(Mark::Text {
            x: (x.saturating_sub(8)) as f64,
            y: (axis_y + 22) as f64,
            px: 10.0,
            text: format!("{}", (s * FPS) as u32),
            colour: FLOOR_TEXT,
        });
        s += step;
    }
    marks.push(Mark::Text {
        x: (GAP) as f64,
        y: (axis_y + 8) as f64,
        px: 12.0,
        text: "time (s), frame at 30 fps".into(),
        colour: INK,
    });
    // the legend
    let ly = axis_y + AXIS_HEIGHT;
    let mut x = x0;
    for (label, colour) in LEGEND {
        marks.push(Mark::Box { x, y: ly + 3, w: 14, h: 12, colour });
        marks.push(Mark::Text {
            x: (x + 20) as f64,
            y: (ly + 1) as f64,
            px: 13.0,
            text: label.into(),
            colour: INK,
        });
        x += 28 + text::width(label, 13.0) as u32;
    }
    (width, height, marks)
}

const FLOOR_TEXT: Rgb<u8> = Rgb([120, 120, 130]);

const LEGEND: [(&str, Rgb<u8>); 3] =
    [("left foot in contact", LEFT), ("right foot in contact", RIGHT), ("not in contact", FLOOR)];

pub fn render(title: &str, timelines: &[Timeline]) -> RgbImage {
    let (w, h, marks) = layout(title, timelines);
    super::rasterise(w, h, &marks)
}

/// The same plot as SVG text.
pub fn svg(title: &str, timelines: &[Timeline]) -> String {
    let (w, h, marks) = layout(title, timelines);
    super::svg_of(w, h, &marks)
}

fn check(timelines: &[Timeline]) -> Result<()> {
    if timelines.is_empty() {
        return Err(Error::Invalid("no clips to plot".into()));
    }
    Ok(())
}

pub fn write_png(title: &str, timelines: &[Timeline], path: &Path) -> Result<()> {
    check(timelines)?;
    crate::fsio::write_png(&render(title, timelines), path)
}

pub fn write_svg(title: &str, timelines: &[Timeline], path: &Path) -> Result<()> {
    check(timelines)?;
    crate::fsio::write_atomic(path, svg(title, timelines).as_bytes())
}
