//! Text in pictures: the embedded DejaVu Sans Mono (`assets/fonts/`, licence beside it),
//! rasterised by fontdue and blended onto the image, so previews and plots carry their own
//! titles and counters.
use std::sync::OnceLock;

use image::{Rgb, RgbImage};

static FONT: OnceLock<Option<fontdue::Font>> = OnceLock::new();

fn font() -> Option<&'static fontdue::Font> {
    FONT.get_or_init(|| {
        fontdue::Font::from_bytes(
            include_bytes!("../../assets/fonts/DejaVuSansMono.ttf") as &[u8],
            fontdue::FontSettings::default(),
        )
        .ok()
    })
    .as_ref()
}

/// Draws `text` with its top-left corner at (x, y), `px` pixels high, in `colour`; returns the
/// width drawn. Pixels outside the image are skipped.
pub fn draw(img: &mut RgbImage, x: i64, y: i64, px: f32, text: &str, colour: Rgb<u8>) -> i64 {
    let Some(font) = font() else { return 0 };
    let baseline = y as f32 + px * 0.8;
    let mut pen = x as f32;
    for ch in text.chars() {
        let (m, bitmap) = font.rasterize(ch, px);
        let left = pen as i64 + m.xmin as i64;
        let top = (baseline - m.ymin as f32 - m.height as f32) as i64;
        for row in 0..m.height {
            for col in 0..m.width {
                let a = bitmap[row * m.width + col] as u32;
                let (px_x, px_y) = (left + col as i64, top + row as i64);
                if a == 0
                    || px_x < 0
                    || px_y < 0
                    || px_x >= img.width() as i64
                    || px_y >= img.height() as i64
                {
                    continue;
                }
                let under = img.get_pixel(px_x as u32, px_y as u32).0;
                let blended = std::array::from_fn(|i| {
                    ((colour.0[i] as u32 * a + under[i] as u32 * (255 - a)) / 255) as u8
                });
                img.put_pixel(px_x as u32, px_y as u32, Rgb(blended));
            }
        }
        pen += m.advance_width;
    }
    pen as i64 - x
}

/// The width `text` takes at `px` pixels high.
pub fn width(text: &str, px: f32) -> i64 {
    font().map_or(0, |f| text.chars().map(|c| f.metrics(c, px).advance_width).sum::<f32>() as i64)
}
