//! Text for figures: DejaVu Sans (embedded, `fonts/`, under the Bitstream Vera licence beside
//! it) rasterised by `ab_glyph` into a coverage mask, then blended onto an image, upright or
//! turned to read bottom to top (a y-axis label).

use std::sync::OnceLock;

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use image::{Rgb, RgbImage, Rgba, RgbaImage};

const FONT_BYTES: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

fn font() -> &'static FontRef<'static> {
    static FONT: OnceLock<FontRef<'static>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(FONT_BYTES).expect("the embedded font parses"))
}

/// A rectangle of pixels: left, top, width, height.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Rect {
    pub x: i64,
    pub y: i64,
    pub w: i64,
    pub h: i64,
}

impl Rect {
    pub fn new(x: i64, y: i64, w: i64, h: i64) -> Rect {
        Rect { x, y, w, h }
    }
    /// The smallest rectangle holding both (an empty one holds nothing).
    pub fn union(self, other: Rect) -> Rect {
        if self.w <= 0 || self.h <= 0 {
            return other;
        }
        if other.w <= 0 || other.h <= 0 {
            return self;
        }
        let (x0, y0) = (self.x.min(other.x), self.y.min(other.y));
        let x1 = (self.x + self.w).max(other.x + other.w);
        let y1 = (self.y + self.h).max(other.y + other.h);
        Rect::new(x0, y0, x1 - x0, y1 - y0)
    }
}

/// Something text and lines can be blended onto.
pub trait Canvas {
    fn size(&self) -> (u32, u32);
    /// `color` over the pixel at (x, y) with opacity `alpha` in [0, 1]; outside, nothing.
    fn blend(&mut self, x: i64, y: i64, color: [u8; 3], alpha: f32);
}

/// `color` at opacity `alpha` (clamped to [0, 1]) over the first three channels of `under`.
fn over(under: &[u8], color: [u8; 3], alpha: f32) -> [u8; 3] {
    let a = alpha.clamp(0.0, 1.0);
    [0, 1, 2].map(|k| (under[k] as f32 + (color[k] as f32 - under[k] as f32) * a).round() as u8)
}

impl Canvas for RgbImage {
    fn size(&self) -> (u32, u32) {
        self.dimensions()
    }
    fn blend(&mut self, x: i64, y: i64, color: [u8; 3], alpha: f32) {
        if x < 0 || y < 0 || x >= self.width() as i64 || y >= self.height() as i64 {
            return;
        }
        let p = self.get_pixel_mut(x as u32, y as u32);
        *p = Rgb(over(&p.0, color, alpha));
    }
}

impl Canvas for RgbaImage {
    fn size(&self) -> (u32, u32) {
        self.dimensions()
    }
    fn blend(&mut self, x: i64, y: i64, color: [u8; 3], alpha: f32) {
        if x < 0 || y < 0 || x >= self.width() as i64 || y >= self.height() as i64 {
            return;
        }
        let p = self.get_pixel_mut(x as u32, y as u32);
        let [r, g, b] = over(&p.0, color, alpha);
        *p = Rgba([r, g, b, 255]);
    }
}

/// The advance width of `s` at `size` pixels (the em height), kerning included.
pub fn text_width(s: &str, size: f32) -> f32 {
    let f = font().as_scaled(PxScale::from(size));
    let mut w = 0.0;
    let mut prev = None;
    for c in s.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            w += f.kern(p, id);
        }
        w += f.h_advance(id);
        prev = Some(id);
    }
    w
}

/// A line's height at `size`: ascent to descent.
pub fn line_height(size: f32) -> f32 {
    let f = font().as_scaled(PxScale::from(size));
    f.ascent() - f.descent()
}

/// `s` as a coverage mask of `line_height` rows by `text_width` columns, row-major.
fn mask(s: &str, size: f32) -> (usize, usize, Vec<f32>) {
    let f = font().as_scaled(PxScale::from(size));
    let w = text_width(s, size).ceil() as usize + 2;
    let h = line_height(size).ceil() as usize + 1;
    let mut cov = vec![0f32; w * h];
    let mut x = 1.0;
    let mut prev = None;
    for c in s.chars() {
        let id = f.glyph_id(c);
        if let Some(p) = prev {
            x += f.kern(p, id);
        }
        let glyph = id.with_scale_and_position(PxScale::from(size), point(x, f.ascent()));
        x += f.h_advance(id);
        prev = Some(id);
        if let Some(outline) = font().outline_glyph(glyph) {
            let b = outline.px_bounds();
            outline.draw(|gx, gy, c| {
                let (px, py) = (b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64);
                if px >= 0 && py >= 0 && (px as usize) < w && (py as usize) < h {
                    let k = py as usize * w + px as usize;
                    cov[k] = (cov[k] + c).min(1.0);
                }
            });
        }
    }
    (w, h, cov)
}

/// Where text is placed against its anchor point, across its reading direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    Start,
    Center,
    End,
}

/// How a line of text lies: along the image's rows, or turned a quarter left (reading
/// bottom to top).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Turn {
    Upright,
    Up,
}

/// Draws `s` at `size` pixels in `color`, its line's top at `y`, and `x` its left edge,
/// centre or right edge by `align`. Returns the rectangle it covers (empty for "").
pub fn draw_text(
    img: &mut impl Canvas,
    x: f32,
    y: f32,
    s: &str,
    size: f32,
    color: [u8; 3],
    align: Align,
) -> Rect {
    draw(img, x, y, s, size, color, align, Turn::Upright)
}

/// Draws `s` turned a quarter left, reading bottom to top: its line's top towards `x` (the
/// left edge), and `y` its bottom, centre or top by `align`. Returns the rectangle it covers.
pub fn draw_text_up(
    img: &mut impl Canvas,
    x: f32,
    y: f32,
    s: &str,
    size: f32,
    color: [u8; 3],
    align: Align,
) -> Rect {
    draw(img, x, y, s, size, color, align, Turn::Up)
}

/// The mask of `s` blended onto `img`: upright with its top-left at the aligned (x, y), or
/// turned, mask column c (along the text) going up from the aligned bottom y and row r (down
/// the line) going right from x.
#[allow(clippy::too_many_arguments)]
fn draw(
    img: &mut impl Canvas,
    x: f32,
    y: f32,
    s: &str,
    size: f32,
    color: [u8; 3],
    align: Align,
    turn: Turn,
) -> Rect {
    if s.is_empty() {
        return Rect::default();
    }
    let (w, h, cov) = mask(s, size);
    let along = match turn {
        Turn::Upright => x,
        Turn::Up => -y,
    };
    let start = match align {
        Align::Start => along,
        Align::Center => along - w as f32 / 2.0,
        Align::End => along - w as f32,
    }
    .round() as i64;
    let (x0, y0) = match turn {
        Turn::Upright => (start, y.round() as i64),
        Turn::Up => (x.round() as i64, -start),
    };
    for r in 0..h {
        for c in 0..w {
            let a = cov[r * w + c];
            if a > 0.0 {
                let (px, py) = match turn {
                    Turn::Upright => (x0 + c as i64, y0 + r as i64),
                    Turn::Up => (x0 + r as i64, y0 - c as i64),
                };
                img.blend(px, py, color, a);
            }
        }
    }
    match turn {
        Turn::Upright => Rect::new(x0, y0, w as i64, h as i64),
        Turn::Up => Rect::new(x0, y0 - w as i64 + 1, h as i64, w as i64),
    }
}
