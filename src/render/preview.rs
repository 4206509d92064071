//! Skeleton previews: several clips side by side, each in its own panel, from one fixed camera
//! per panel (a three-quarter view from the front-right and above, orthographic), framed so that
//! every joint of every frame of the clip is inside it whatever the clip's scale. The floor is
//! drawn as a grid at height 0; a foot in Eq. 2 contact gets a dot in its side's colour (left
//! red, right blue).
use std::path::Path;

use glam::DVec3;
use image::{Frame, RgbImage, RgbaImage};

use super::{disc, line, rect, FLOOR, INK, LEFT, RIGHT, WHITE};
use crate::error::{Error, Result};
use crate::motion::clip::{Clip, Pose};
use crate::motion::contact::foot_contacts;
use crate::motion::skeleton::Role;

pub const PANEL: u32 = 240;

/// A clip ready to draw: global poses in cm with the floor at 0, and its contacts.
pub struct PreviewClip {
    pub title: String,
    pub clip: Clip,
    pub poses: Vec<Pose>,
    pub contacts: Vec<[bool; 2]>,
    /// what every frame shares, worked out once: the camera framing, each bone's colour
    /// (by its joint's side), and the floor grid's extent in 50 cm cells
    framing: Framing,
    bone_colours: Vec<image::Rgb<u8>>,
    floor_cells: (f64, f64, f64, f64),
}

/// Floor grid spacing, cm.
const FLOOR_CELL: f64 = 50.0;

impl PreviewClip {
    /// From a prepared clip (cm, 30 fps, floor at 0; see `features::prepare`).
    pub fn new(title: &str, clip: Clip) -> Self {
        let poses = clip.poses();
        let s = &clip.skeleton;
        let contacts = foot_contacts(s, &poses);
        let framing = Framing::fit(&poses);
        let bone_colours = s
            .body_parts()
            .into_iter()
            .map(|part| match part {
                0 | 3 => soften(LEFT),
                1 | 4 => soften(RIGHT),
                _ => INK,
            })
            .collect();
        // under the clip's travelled area, one cell beyond
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for p in &poses {
            lo = lo.min(p.positions[s.role(Role::Hips)]);
            hi = hi.max(p.positions[s.role(Role::Hips)]);
        }
        let step = FLOOR_CELL;
        let floor_cells = ((lo.x / step).floor() - 1.0, (hi.x / step).ceil() + 1.0, (lo.z / step).floor() - 1.0, (hi.z / step).ceil() + 1.0);
        PreviewClip { title: title.to_string(), clip, poses, contacts, framing, bone_colours, floor_cells }
    }
}

/// A side's colour, lighter, for bones (the contact dots keep the full colour).
fn soften(c: image::Rgb<u8>) -> image::Rgb<u8> {
    image::Rgb(c.0.map(|v| (v as u16 / 2 + 60) as u8))
}

/// The camera: yaw 35°, pitch 20°, orthographic.
fn project(p: DVec3) -> (f64, f64, f64) {
    let (yaw, pitch) = (35f64.to_radians(), 20f64.to_radians());
    let x = p.x * yaw.cos() - p.z * yaw.sin();
    let z = p.x * yaw.sin() + p.z * yaw.cos();
    let y = p.y * pitch.cos() - z * pitch.sin();
    (x, y, z)
}

/// Maps projected (x, y) to a panel's pixels, fitted to every joint of every frame.
struct Framing {
    scale: f64,
    x0: f64,
    y0: f64,
}

impl Framing {
    fn fit(poses: &[Pose]) -> Framing {
        let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
        for p in poses {
            for &q in &p.positions {
                let (x, y, _) = project(q);
                lo = (lo.0.min(x), lo.1.min(y));
                hi = (hi.0.max(x), hi.1.max(y));
            }
        }
        let margin = 0.08 * PANEL as f64;
        let usable = PANEL as f64 - 2.0 * margin;
        let span = (hi.0 - lo.0).max(hi.1 - lo.1).max(1e-9);
        let scale = usable / span;
        // centre the box in the panel
        let x0 = margin + (usable - (hi.0 - lo.0) * scale) / 2.0 - lo.0 * scale;
        let y0 = margin + (usable - (hi.1 - lo.1) * scale) / 2.0 + hi.1 * scale;
        Framing { scale, x0, y0 }
    }
    fn px(&self, p: DVec3) -> (f64, f64) {
        let (x, y, _) = project(p);
        (self.x0 + x * self.scale, self.y0 - y * self.scale)
    }
}

/// Draws into its own panel-sized image, so nothing spills into a neighbour.
fn draw_panel(img: &mut RgbImage, c: &PreviewClip, frame: usize) {
    let f = frame.min(c.poses.len() - 1);
    let pose = &c.poses[f];
    let s = &c.clip.skeleton;
    let framing = &c.framing;
    let step = FLOOR_CELL;
    let (x_lo, x_hi, z_lo, z_hi) = c.floor_cells;
    for i in x_lo as i64..=x_hi as i64 {
        let (a, b) = (DVec3::new(i as f64 * step, 0.0, z_lo * step), DVec3::new(i as f64 * step, 0.0, z_hi * step));
        line(img, framing.px(a), framing.px(b), 1.0, FLOOR);
    }
    for k in z_lo as i64..=z_hi as i64 {
        let (a, b) = (DVec3::new(x_lo * step, 0.0, k as f64 * step), DVec3::new(x_hi * step, 0.0, k as f64 * step));
        line(img, framing.px(a), framing.px(b), 1.0, FLOOR);
    }
    let width = (framing.scale * 3.0).clamp(1.5, 4.0);
    for (j, parent) in s.parents.iter().enumerate() {
        if let Some(p) = parent {
            line(img, framing.px(pose.positions[*p]), framing.px(pose.positions[j]), width, c.bone_colours[j]);
        }
    }
    for (k, (role, colour)) in [(Role::LeftToe, LEFT), (Role::RightToe, RIGHT)].into_iter().enumerate() {
        if c.contacts[f][k] {
            let mut at = pose.positions[s.role(role)];
            at.y = 0.0;
            disc(img, framing.px(at), width * 1.8, colour);
        }
    }
    // a progress bar along the top of the panel
    let done = ((f + 1) as f64 / c.poses.len() as f64 * (PANEL - 8) as f64) as u32;
    rect(img, 4, 4, done, 3, FLOOR);
}

/// One frame of all panels side by side.
pub fn render_frame(clips: &[PreviewClip], frame: usize) -> RgbImage {
    let mut img = RgbImage::from_pixel(PANEL * clips.len() as u32, PANEL, WHITE);
    for (i, c) in clips.iter().enumerate() {
        let mut panel = RgbImage::from_pixel(PANEL, PANEL, WHITE);
        draw_panel(&mut panel, c, frame);
        image::imageops::replace(&mut img, &panel, (i as u32 * PANEL) as i64, 0);
    }
    img
}

/// An animated GIF of all clips side by side at `fps` (every `stride`-th frame of 30 fps).
pub fn write_gif(clips: &[PreviewClip], path: &Path, stride: usize) -> Result<()> {
    if clips.is_empty() {
        return Err(Error::Invalid("nothing to preview".into()));
    }
    let frames = clips.iter().map(|c| c.poses.len()).max().unwrap_or(0);
    let mut bytes = Vec::new();
    let mut enc = image::codecs::gif::GifEncoder::new_with_speed(&mut bytes, 10);
    enc.set_repeat(image::codecs::gif::Repeat::Infinite).map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    let delay = image::Delay::from_numer_denom_ms(1000 * stride as u32, 30);
    for f in (0..frames).step_by(stride.max(1)) {
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(render_frame(clips, f)).to_rgba8();
        enc.encode_frame(Frame::from_parts(rgba, 0, 0, delay)).map_err(|e| Error::Invalid(format!("{}: writing the GIF ({e})", path.display())))?;
    }
    drop(enc);
    crate::fsio::write_atomic(path, &bytes)
}

/// A PNG contact sheet: `rows` frames spread over the clip, one row each, clips side by side.
pub fn write_sheet(clips: &[PreviewClip], path: &Path, rows: usize) -> Result<()> {
    if clips.is_empty() {
        return Err(Error::Invalid("nothing to preview".into()));
    }
    let frames = clips.iter().map(|c| c.poses.len()).max().unwrap_or(1);
    let rows = rows.max(1);
    let mut sheet = RgbImage::from_pixel(PANEL * clips.len() as u32, PANEL * rows as u32, WHITE);
    for r in 0..rows {
        let f = if rows == 1 { 0 } else { r * (frames - 1) / (rows - 1) };
        let img = render_frame(clips, f);
        image::imageops::replace(&mut sheet, &img, 0, (r as u32 * PANEL) as i64);
    }
    crate::fsio::write_png(&sheet, path)
}

/// Where each joint of `frame` lands in its panel, in pixels (for the framing test).
pub fn joint_pixels(c: &PreviewClip, frame: usize) -> Vec<(f64, f64)> {
    c.poses[frame].positions.iter().map(|&p| c.framing.px(p)).collect()
}
