//! Pictures for people who would rather look than read: skeleton previews (animated GIF or a
//! PNG contact sheet) and per-foot contact timelines. Encoding is the `image` crate's; this
//! module only rasterises lines and dots.
pub mod losses;
pub mod paths;
pub mod preview;
pub mod text;
pub mod timeline;
pub mod viewer;

use image::{Rgb, RgbImage};

pub const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
pub const INK: Rgb<u8> = Rgb([40, 40, 48]);
pub const FLOOR: Rgb<u8> = Rgb([205, 205, 210]);
pub const LEFT: Rgb<u8> = Rgb([200, 60, 40]);
pub const RIGHT: Rgb<u8> = Rgb([40, 90, 200]);

/// A line of the given width, by stamping discs along it (anti-aliasing is not worth it here).
pub fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb<u8>) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    let steps = (len.ceil() as usize).max(1);
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        disc(img, (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t), width / 2.0, c);
    }
}

pub fn disc(img: &mut RgbImage, p: (f64, f64), r: f64, c: Rgb<u8>) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let r2 = r.max(0.5).powi(2);
    for y in (p.1 - r).floor() as i64..=(p.1 + r).ceil() as i64 {
        for x in (p.0 - r).floor() as i64..=(p.0 + r).ceil() as i64 {
            if x >= 0
                && y >= 0
                && x < w
                && y < h
                && ((x as f64 - p.0).powi(2) + (y as f64 - p.1).powi(2)) <= r2
            {
                img.put_pixel(x as u32, y as u32, c);
            }
        }
    }
}

pub fn rect(img: &mut RgbImage, x0: u32, y0: u32, w: u32, h: u32, c: Rgb<u8>) {
    for y in y0..(y0 + h).min(img.height()) {
        for x in x0..(x0 + w).min(img.width()) {
            img.put_pixel(x, y, c);
        }
    }
}

/// What a plot draws, in pixels: every plot lays itself out once as marks, and [`rasterise`]
/// and [`svg_of`] turn the same marks into PNG pixels and SVG text.
pub enum Mark {
    /// A filled, pixel-aligned box.
    Box {
        x: u32,
        y: u32,
        w: u32,
        h: u32,
        colour: Rgb<u8>,
    },
    Line {
        a: (f64, f64),
        b: (f64, f64),
        w: f64,
        colour: Rgb<u8>,
    },
    Dot {
        at: (f64, f64),
        r: f64,
        colour: Rgb<u8>,
    },
    /// Text with its top-left corner at (x, y), `px` pixels high.
    Text {
        x: f64,
        y: f64,
        px: f32,
        text: String,
        colour: Rgb<u8>,
    },
}

/// The marks on a white picture of `w` × `h` pixels.
pub fn rasterise(w: u32, h: u32, marks: &[Mark]) -> RgbImage {
    let mut img = RgbImage::from_pixel(w, h, WHITE);
    for m in marks {
        match m {
            Mark::Box { x, y, w, h, colour } => rect(&mut img, *x, *y, *w, *h, *colour),
            Mark::Line { a, b, w, colour } => line(&mut img, *a, *b, *w, *colour),
            Mark::Dot { at, r, colour } => disc(&mut img, *at, *r, *colour),
            Mark::Text { x, y, px, text: t, colour } => {
                text::draw(&mut img, *x as i64, *y as i64, *px, t, *colour);
            }
        }
    }
    img
}

/// The marks as an SVG picture of `w` × `h` pixels.
pub fn svg_of(w: u32, h: u32, marks: &[Mark]) -> String {
    let mut out = svg_open(w, h);
    for m in marks {
        out.push_str(&match m {
            Mark::Box { x, y, w, h, colour } => format!("<rect x=\"{x}\" y=\"{y}\" width=\"{w}\" height=\"{h}\" fill=\"{}\"/>\n", svg_colour(*colour)),
            Mark::Line { a, b, w, colour } => format!("<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{}\" stroke-width=\"{w}\"/>\n", a.0, a.1, b.0, b.1, svg_colour(*colour)),
            Mark::Dot { at, r, colour } => format!("<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{r}\" fill=\"{}\"/>\n", at.0, at.1, svg_colour(*colour)),
            Mark::Text { x, y, px, text: t, colour } => format!("<text x=\"{x:.1}\" y=\"{:.1}\" font-size=\"{px}\" fill=\"{}\">{}</text>\n", y + *px as f64 * 0.8, svg_colour(*colour), svg_text(t)),
        });
    }
    out.push_str("</svg>\n");
    out
}

/// The opening of an SVG picture of `w` × `h` pixels on white, in the previews' font.
pub fn svg_open(w: u32, h: u32) -> String {
    format!("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"DejaVu Sans Mono, monospace\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"#ffffff\"/>\n")
}

/// A colour as SVG writes it.
pub fn svg_colour(c: Rgb<u8>) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0[0], c.0[1], c.0[2])
}

/// Text made safe inside an SVG element.
pub fn svg_text(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
