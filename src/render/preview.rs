//! Skeleton previews: several clips side by side, each in its own panel, titled with its role
//! and file, from a camera that follows the character (a three-quarter view from the
//! front-right and above, orthographic, at one scale for the whole clip fitted to the body's
//! reach around its hips). The floor is a 50 cm grid under the character; a foot in contact
//! (the contact labels) gets a dot in its side's colour (left red, right blue), and each panel
//! counts frames and seconds. Joints above the hips (a root that stays at the origin while the
//! hips carry the motion, as Bandai's does) are not drawn.
use std::path::Path;

use glam::DVec3;
use image::{Frame, RgbImage, RgbaImage};

use super::{disc, line, rect, text, FLOOR, INK, LEFT, RIGHT, WHITE};
use crate::error::{Error, Result};
use crate::motion::clip::{Clip, Pose};
use crate::motion::contact::foot_contacts;
use crate::motion::skeleton::Role;

/// A panel's side, pixels: three panels make a 1440×480 picture.
pub const PANEL: u32 = 480;

/// The title band above the drawing and the counter band below it, pixels.
const TITLE_BAND: u32 = 34;
const COUNTER_BAND: u32 = 28;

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
    /// joints above the hips, left undrawn
    above_hips: Vec<bool>,
}

/// Floor grid spacing, cm.
const FLOOR_CELL: f64 = 50.0;

impl PreviewClip {
    /// From a prepared clip (cm, 30 fps, floor at 0; see `features::prepare`).
    pub fn new(title: &str, clip: Clip) -> Self {
        let poses = clip.poses();
        let s = &clip.skeleton;
        let contacts = foot_contacts(s, &poses);
        let hips = s.role(Role::Hips);
        let mut above_hips = vec![false; s.len()];
        for j in s.above_hips() {
            above_hips[j] = true;
        }
        let drawn: Vec<bool> = above_hips.iter().map(|a| !a).collect();
        let framing = Framing::fit(&poses, hips, &drawn);
        let bone_colours = s
            .body_parts()
            .into_iter()
            .map(|part| match part {
                0 | 3 => soften(LEFT),
                1 | 4 => soften(RIGHT),
                _ => INK,
            })
            .collect();
        PreviewClip {
            title: title.to_string(),
            clip,
            poses,
            contacts,
            framing,
            bone_colours,
            above_hips,
        }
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

/// Maps projected (x, y) to a panel's pixels: one scale for the clip, fitted to every drawn
/// joint's place around the point on the floor under the hips over all frames, and a centre
/// that follows that point frame by frame.
struct Framing {
    scale: f64,
    /// projected (x, y) of the floor under the hips, per frame
    centre: Vec<(f64, f64)>,
    y0: f64,
}

impl Framing {
    fn fit(poses: &[Pose], hips: usize, drawn: &[bool]) -> Framing {
        let unit = Self::unit(poses);
        let centre: Vec<(f64, f64)> = poses
            .iter()
            .map(|p| {
                let (x, y, _) = project(p.positions[hips] * DVec3::new(1.0, 0.0, 1.0));
                (x, y)
            })
            .collect();
        let (mut reach, mut lo, mut hi) = (0f64, 0f64, 0f64);
        for (p, &(cx, cy)) in poses.iter().zip(&centre) {
            for (j, &q) in p.positions.iter().enumerate().filter(|(j, _)| drawn[*j]) {
                let _ = j;
                let (x, y, _) = project(q);
                reach = reach.max((x - cx).abs());
                lo = lo.min(y - cy);
                hi = hi.max(y - cy);
            }
        }
        // the floor grid's near and far corners, 1 m each way, stay in view too
        for (dx, dz) in [(-100.0, -100.0), (100.0, 100.0), (-100.0, 100.0), (100.0, -100.0)] {
            let (x, y, _) = project(DVec3::new(dx, 0.0, dz) * unit);
            reach = reach.max(x.abs());
            lo = lo.min(y);
            hi = hi.max(y);
        }
        let margin = 0.04 * PANEL as f64;
        let (w, h) = (
            PANEL as f64 - 2.0 * margin,
            (PANEL - TITLE_BAND - COUNTER_BAND) as f64 - 2.0 * margin,
        );
        let scale = (w / (2.0 * reach).max(1e-9)).min(h / (hi - lo).max(1e-9));
        let y0 = TITLE_BAND as f64 + margin + (h - (hi - lo) * scale) / 2.0 + hi * scale;
        Framing { scale, centre, y0 }
    }
    /// scene units per cm, from the body's height (1 for a clip in cm)
    fn unit(poses: &[Pose]) -> f64 {
        let top = poses.iter().flat_map(|p| p.positions.iter().map(|q| q.y)).fold(0f64, f64::max);
        (top / 170.0).clamp(1e-6, 1e6)
    }
    fn px(&self, p: DVec3, frame: usize) -> (f64, f64) {
        let (x, y, _) = project(p);
        let (cx, cy) = self.centre[frame.min(self.centre.len() - 1)];
        (PANEL as f64 / 2.0 + (x - cx) * self.scale, self.y0 - (y - cy) * self.scale)
    }
}

/// Draws into its own panel-sized image, so nothing spills into a neighbour.
fn draw_panel(img: &mut RgbImage, c: &PreviewClip, frame: usize) {
    let f = frame.min(c.poses.len() - 1);
    let pose = &c.poses[f];
    let s = &c.clip.skeleton;
    let framing = &c.framing;
    // the floor: a grid of 50 cm cells (in the clip's own units) around the hips
    let unit = Framing::unit(&c.poses);
    let step = FLOOR_CELL * unit;
    let h = pose.positions[s.role(Role::Hips)];
    let (cx, cz) = ((h.x / step).round(), (h.z / step).round());
    let cells = 2.0;
    let _ = h;
    for i in -cells as i64..=cells as i64 {
        let x = (cx + i as f64) * step;
        line(
            img,
            framing.px(DVec3::new(x, 0.0, (cz - cells) * step), f),
            framing.px(DVec3::new(x, 0.0, (cz + cells) * step), f),
            1.0,
            FLOOR,
        );
        let z = (cz + i as f64) * step;
        line(
            img,
            framing.px(DVec3::new((cx - cells) * step, 0.0, z), f),
            framing.px(DVec3::new((cx + cells) * step, 0.0, z), f),
            1.0,
            FLOOR,
        );
    }
    let width = (framing.scale * 3.0 * unit).clamp(2.0, 6.0);
    for (j, parent) in s.parents.iter().enumerate() {
        if let Some(p) = parent.filter(|&p| !c.above_hips[p]) {
            line(
                img,
                framing.px(pose.positions[p], f),
                framing.px(pose.positions[j], f),
                width,
                c.bone_colours[j],
            );
        }
    }
    for (k, (role, colour)) in
        [(Role::LeftToe, LEFT), (Role::RightToe, RIGHT)].into_iter().enumerate()
    {
        if c.contacts[f][k] {
            let mut at = pose.positions[s.role(role)];
            at.y = 0.0;
            disc(img, framing.px(at, f), width * 1.8, colour);
        }
    }
    // the title band, and the counter band with a progress bar
    rect(img, 0, 0, PANEL, TITLE_BAND, TITLE_BACKGROUND);
    text::draw(img, 10, 8, 18.0, &fit(&c.title, 18.0, PANEL as i64 - 20), INK);
    let y = (PANEL - COUNTER_BAND) as i64;
    let done = ((f + 1) as f64 / c.poses.len() as f64 * (PANEL - 20) as f64) as u32;
    rect(img, 10, y as u32, done, 3, FLOOR);
    text::draw(
        img,
        10,
        y + 7,
        14.0,
        &format!("frame {:>4} / {}   {:6.2} s", f + 1, c.poses.len(), f as f64 / PREVIEW_FPS),
        INK,
    );
    let legend_x = PANEL as i64 - 10 - text::width("● left  ● right contact", 14.0);
    let after_left = legend_x + text::draw(img, legend_x, y + 7, 14.0, "● left  ", LEFT);
    text::draw(img, after_left, y + 7, 14.0, "● right contact", RIGHT);
}

/// The frame rate previews are drawn at (the pipeline's).
const PREVIEW_FPS: f64 = 30.0;

const TITLE_BACKGROUND: image::Rgb<u8> = image::Rgb([238, 238, 242]);

/// `title` cut from the left with "…" so that it fits `room` pixels (file names end in what
/// tells them apart).
fn fit(title: &str, px: f32, room: i64) -> String {
    if text::width(title, px) <= room {
        return title.to_string();
    }
    let chars: Vec<char> = title.chars().collect();
    (1..chars.len())
        .map(|i| format!("…{}", chars[i..].iter().collect::<String>()))
        .find(|t| text::width(t, px) <= room)
        .unwrap_or_default()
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
    enc.set_repeat(image::codecs::gif::Repeat::Infinite)
        .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
    let delay = image::Delay::from_numer_denom_ms(1000 * stride as u32, 30);
    for f in (0..frames).step_by(stride.max(1)) {
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(render_frame(clips, f)).to_rgba8();
        enc.encode_frame(Frame::from_parts(rgba, 0, 0, delay))
            .map_err(|e| Error::Invalid(format!("{}: writing the GIF ({e})", path.display())))?;
    }
    drop(enc);
    crate::fsio::write_atomic(path, &bytes)
}

/// An H.264 MP4 of all clips side by side at 30 fps, through `ffmpeg` (raw frames on its
/// standard input, the file written to a temporary name and moved into place). Without ffmpeg
/// on the PATH, an error that says so.
pub fn write_mp4(clips: &[PreviewClip], path: &Path) -> Result<()> {
    use std::io::Write;
    if clips.is_empty() {
        return Err(Error::Invalid("nothing to preview".into()));
    }
    crate::fsio::check_target(path)?;
    let frames = clips.iter().map(|c| c.poses.len()).max().unwrap_or(0);
    let (w, h) = (PANEL * clips.len() as u32, PANEL);
    let tmp = path.with_extension(format!("partial-{}.mp4", std::process::id()));
    let mut child = std::process::Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", &format!("{w}x{h}"), "-r", "30", "-i", "-", "-c:v", "libx264", "-pix_fmt", "yuv420p"])
        .arg(&tmp)
        .stdin(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| Error::Invalid(format!("{}: --mp4 needs ffmpeg on the PATH ({e}); install it (apt-get install ffmpeg) or write a GIF", path.display())))?;
    let mut written = Ok(());
    if let Some(stdin) = child.stdin.as_mut() {
        for f in 0..frames {
            if let Err(e) = stdin.write_all(render_frame(clips, f).as_raw()) {
                written = Err(e);
                break;
            }
        }
    }
    drop(child.stdin.take());
    let status = child.wait().map_err(|e| Error::io(path, e))?;
    let result = match (written, status.success()) {
        (Ok(()), true) => std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)),
        (w, _) => Err(Error::Invalid(format!(
            "{}: ffmpeg failed ({status}{})",
            path.display(),
            w.err().map(|e| format!(", {e}")).unwrap_or_default()
        ))),
    };
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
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
    c.poses[frame].positions.iter().map(|&p| c.framing.px(p, frame)).collect()
}
