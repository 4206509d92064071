//! Per-foot contact timelines of several clips, one above another (for instance input against
//! output): for each clip two rows of frames, left foot (red) then right (blue), filled where
//! the foot is in contact.
use std::path::Path;

use image::RgbImage;

use super::{rect, FLOOR, LEFT, RIGHT, WHITE};
use crate::error::{Error, Result};

pub const ROW: u32 = 14;
pub const GAP: u32 = 10;
pub const PX_PER_FRAME: u32 = 3;

pub fn render(timelines: &[Vec<[bool; 2]>]) -> RgbImage {
    let frames = timelines.iter().map(|t| t.len()).max().unwrap_or(0) as u32;
    let h = timelines.len() as u32 * (2 * ROW + GAP) + GAP;
    let mut img = RgbImage::from_pixel(frames * PX_PER_FRAME + 2 * GAP, h, WHITE);
    for (i, t) in timelines.iter().enumerate() {
        let y0 = GAP + i as u32 * (2 * ROW + GAP);
        for k in 0..2u32 {
            rect(&mut img, GAP, y0 + k * ROW, t.len() as u32 * PX_PER_FRAME, ROW - 2, FLOOR);
            for (f, c) in t.iter().enumerate() {
                if c[k as usize] {
                    rect(&mut img, GAP + f as u32 * PX_PER_FRAME, y0 + k * ROW, PX_PER_FRAME, ROW - 2, if k == 0 { LEFT } else { RIGHT });
                }
            }
        }
    }
    img
}

pub fn write_png(timelines: &[Vec<[bool; 2]>], path: &Path) -> Result<()> {
    if timelines.is_empty() {
        return Err(Error::Invalid("no clips to plot".into()));
    }
    crate::fsio::write_png(&render(timelines), path)
}
