//! Log-log charts that explain themselves: a figure title (the scene), one or more charts
//! side by side, each with its own title, both axes labelled with their quantity and unit,
//! decade ticks reading 10ⁿ, a legend naming every series, and a footer saying what made the
//! figure (motes' version, the adapter or CPU, the date). [`Figure::draw`] returns where each
//! of those went ([`Layout`]), so a test can check that every label area was drawn.

use std::path::Path;

use image::{Rgb, RgbImage};

use super::text::{draw_text, draw_text_up, line_height, text_width, Align, Canvas, Rect};
use crate::error::{Error, Result};

/// The default colours, in order (matplotlib's tab10): blue, orange, green, red, purple,
/// brown, pink, grey, olive, cyan.
pub const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// One series: its legend name, colour and (x, y) points (those not > 0 and finite are
/// left out on log axes). Dashed, without markers, for ceilings and references.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub name: String,
    pub color: [u8; 3],
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

impl Series {
    pub fn new(name: impl Into<String>, color: [u8; 3], points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            color,
            points,
            dashed: false,
        }
    }
    pub fn dashed(mut self) -> Series {
        self.dashed = true;
        self
    }
}

/// One chart: its title, axis labels (quantity and unit, e.g. "time step (s)"), series and an
/// optional horizontal reference line with its legend name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub hline: Option<(f64, String)>,
}

/// Charts side by side under a title, over a footer.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figure {
    pub title: String,
    pub footer: String,
    pub charts: Vec<Chart>,
}

/// Where each part of one chart was drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ChartLayout {
    /// The axes' box.
    pub plot: Rect,
    pub title: Rect,
    pub x_label: Rect,
    pub y_label: Rect,
    pub x_ticks: Rect,
    pub y_ticks: Rect,
    pub legend: Rect,
}

/// Where each part of a figure was drawn.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Layout {
    pub title: Rect,
    pub footer: Rect,
    pub charts: Vec<ChartLayout>,
}

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];
const GREY: [u8; 3] = [90, 90, 90];
const GRID: [u8; 3] = [225, 225, 225];
const TITLE_SIZE: f32 = 18.0;
const CHART_TITLE_SIZE: f32 = 14.0;
const LABEL_SIZE: f32 = 13.0;
const TICK_SIZE: f32 = 13.0;
const LEGEND_SIZE: f32 = 11.0;
const FOOTER_SIZE: f32 = 10.0;

/// `motes <version> · <what ran> · <date>`, for a figure's footer.
pub fn footer(what_ran: &str) -> String {
    format!(
        "motes {} · {what_ran} · {}",
        env!("CARGO_PKG_VERSION"),
        today()
    )
}

/// Today's date (UTC) as YYYY-MM-DD, from the system clock.
pub fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (y, m, d) = civil_from_days((secs / 86_400) as i64);
    format!("{y:04}-{m:02}-{d:02}")
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (Howard Hinnant's
/// `civil_from_days`).
pub fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// `10` with `e` as a superscript exponent: 10³, 10⁻².
pub fn decade_label(e: i32) -> String {
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::from("10");
    if e < 0 {
        s.push('⁻');
    }
    for d in e.unsigned_abs().to_string().bytes() {
        s.push(SUP[(d - b'0') as usize]);
    }
    s
}

impl Figure {
    /// The figure at `width` x `height` pixels, and where each part went.
    pub fn draw(&self, width: u32, height: u32) -> (RgbImage, Layout) {
        let mut img = RgbImage::from_pixel(width, height, Rgb(WHITE));
        let mut layout = Layout {
            title: draw_text(
                &mut img,
                width as f32 / 2.0,
                6.0,
                &self.title,
                TITLE_SIZE,
                BLACK,
                Align::Center,
            ),
            ..Layout::default()
        };
        let top = 6 + line_height(TITLE_SIZE).ceil() as i64 + 4;
        let foot_h = line_height(FOOTER_SIZE).ceil() as i64 + 6;
        layout.footer = draw_text(
            &mut img,
            width as f32 - 8.0,
            (height as i64 - foot_h + 2) as f32,
            &self.footer,
            FOOTER_SIZE,
            GREY,
            Align::End,
        );
        let n = self.charts.len().max(1) as i64;
        let w = width as i64 / n;
        for (k, chart) in self.charts.iter().enumerate() {
            let rect = Rect::new(k as i64 * w, top, w, height as i64 - top - foot_h);
            layout.charts.push(chart.draw(&mut img, rect));
        }
        (img, layout)
    }

    /// [`Figure::draw`] written as a PNG.
    pub fn save(&self, width: u32, height: u32, path: &Path) -> Result<Layout> {
        let (img, layout) = self.draw(width, height);
        img.save(path).map_err(|e| Error::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(layout)
    }
}

/// The whole decades around `values` (at least one).
fn decades(values: impl Iterator<Item = f64>) -> Option<(i32, i32)> {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return None;
    }
    let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    Some((a, if b > a { b } else { a + 1 }))
}

/// A chart's log-log axes: its plot rectangle and the decades it spans.
#[derive(Clone, Copy)]
struct Axes {
    plot: Rect,
    x: (i32, i32),
    y: (i32, i32),
}

impl Axes {
    fn px(&self, x: f64) -> f64 {
        self.plot.x as f64
            + (x.log10() - self.x.0 as f64) / (self.x.1 - self.x.0) as f64
                * (self.plot.w - 1) as f64
    }
    fn py(&self, y: f64) -> f64 {
        (self.plot.y + self.plot.h - 1) as f64
            - (y.log10() - self.y.0 as f64) / (self.y.1 - self.y.0) as f64
                * (self.plot.h - 1) as f64
    }
}

/// A legend's rows: name, colour, dashed.
type Rows<'a> = Vec<(&'a str, [u8; 3], bool)>;

impl Chart {
    /// Each series' drawable points in pixels.
    fn projected(&self, axes: &Axes) -> Vec<Vec<(f64, f64)>> {
        self.series
            .iter()
            .map(|s| {
                s.points
                    .iter()
                    .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
                    .map(|&(x, y)| (axes.px(x), axes.py(y)))
                    .collect()
            })
            .collect()
    }

    /// The points and lines a legend should not cover: every point, and its lines every 4 px.
    fn samples(&self, axes: &Axes) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for pts in self.projected(axes) {
            for seg in pts.windows(2) {
                let (a, b) = (seg[0], seg[1]);
                let n = ((b.0 - a.0).hypot(b.1 - a.1) / 4.0).ceil().max(1.0) as usize;
                out.extend((0..n).map(|k| {
                    let t = k as f64 / n as f64;
                    (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)
                }));
            }
            out.extend(pts);
        }
        if let Some((v, _)) = &self.hline {
            if *v > 0.0 && v.is_finite() {
                let y = axes.py(*v);
                let (x0, x1) = (axes.plot.x, axes.plot.x + axes.plot.w);
                out.extend((x0..x1).step_by(4).map(|x| (x as f64, y)));
            }
        }
        out
    }

    fn rows(&self) -> Rows<'_> {
        let mut rows: Rows<'_> = self
            .series
            .iter()
            .filter(|s| !s.name.is_empty())
            .map(|s| (s.name.as_str(), s.color, s.dashed))
            .collect();
        if let Some((_, name)) = &self.hline {
            if !name.is_empty() {
                rows.push((name.as_str(), GREY, true));
            }
        }
        rows
    }

    fn draw(&self, img: &mut RgbImage, area: Rect) -> ChartLayout {
        let mut out = ChartLayout {
            title: draw_text(
                img,
                (area.x + area.w / 2) as f32,
                area.y as f32,
                &self.title,
                CHART_TITLE_SIZE,
                BLACK,
                Align::Center,
            ),
            ..ChartLayout::default()
        };
        let xs = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0));
        let ys = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(self.hline.as_ref().map(|h| h.0));
        let (Some(dx), Some(dy)) = (decades(xs), decades(ys)) else {
            return out;
        };
        let tick_w = (dy.0..=dy.1)
            .map(|d| text_width(&decade_label(d), TICK_SIZE))
            .fold(0.0, f32::max)
            .ceil() as i64;
        let label_h = line_height(LABEL_SIZE).ceil() as i64;
        let tick_h = line_height(TICK_SIZE).ceil() as i64;
        let left = 8 + label_h + 6 + tick_w + 6;
        let top = line_height(CHART_TITLE_SIZE).ceil() as i64 + 8;
        let bottom = tick_h + 6 + label_h + 8;
        let axes_for = |right: i64| Axes {
            plot: Rect::new(
                area.x + left,
                area.y + top,
                (area.w - left - right).max(1),
                (area.h - top - bottom).max(1),
            ),
            x: dx,
            y: dy,
        };
        // The legend inside the axes, in the corner that covers the least of the data; where
        // every corner covers some, beside the axes on the right (the axes narrowed for it).
        let rows = self.rows();
        let row_h = line_height(LEGEND_SIZE).ceil() as i64 + 2;
        let text_w = rows
            .iter()
            .map(|r| text_width(r.0, LEGEND_SIZE))
            .fold(0.0, f32::max)
            .ceil() as i64;
        let (lw, lh) = (6 + 24 + 6 + text_w + 6, 4 + row_h * rows.len() as i64 + 2);
        let mut axes = axes_for(16);
        let mut legend_at = None;
        if !rows.is_empty() {
            let samples = self.samples(&axes);
            let p = axes.plot;
            let corners = [
                (p.x + p.w - lw - 6, p.y + 6),
                (p.x + 6, p.y + 6),
                (p.x + 6, p.y + p.h - lh - 6),
                (p.x + p.w - lw - 6, p.y + p.h - lh - 6),
            ];
            let covered = |&(x, y): &(i64, i64)| {
                samples
                    .iter()
                    .filter(|q| {
                        q.0 >= (x - 4) as f64
                            && q.0 <= (x + lw + 4) as f64
                            && q.1 >= (y - 4) as f64
                            && q.1 <= (y + lh + 4) as f64
                    })
                    .count()
            };
            let best = corners
                .iter()
                .min_by_key(|c| covered(c))
                .copied()
                .expect("four corners");
            if covered(&best) > 0 && area.w - left - (lw + 24) >= 240 {
                axes = axes_for(lw + 24);
                legend_at = Some((axes.plot.x + axes.plot.w + 10, axes.plot.y));
            } else {
                legend_at = Some(best);
            }
        }
        let plot = axes.plot;
        out.plot = plot;
        // Grid at the decades, minor ticks at 2..9 of each, tick labels.
        for d in dx.0..=dx.1 {
            let x = axes.px(10f64.powi(d)).round() as i64;
            vline(img, x, plot.y, plot.y + plot.h, GRID);
            out.x_ticks = out.x_ticks.union(draw_text(
                img,
                x as f32,
                (plot.y + plot.h + 4) as f32,
                &decade_label(d),
                TICK_SIZE,
                BLACK,
                Align::Center,
            ));
            if d < dx.1 {
                for m in 2..10 {
                    let x = axes.px(m as f64 * 10f64.powi(d)).round() as i64;
                    vline(img, x, plot.y + plot.h - 4, plot.y + plot.h, BLACK);
                }
            }
        }
        let every = if (plot.h / (dy.1 - dy.0).max(1) as i64) >= tick_h + 2 {
            1
        } else {
            2
        };
        for d in dy.0..=dy.1 {
            let y = axes.py(10f64.powi(d)).round() as i64;
            hline(img, plot.x, plot.x + plot.w, y, GRID);
            if (d - dy.0) % every == 0 {
                out.y_ticks = out.y_ticks.union(draw_text(
                    img,
                    (plot.x - 6) as f32,
                    (y - tick_h / 2) as f32,
                    &decade_label(d),
                    TICK_SIZE,
                    BLACK,
                    Align::End,
                ));
            }
            if d < dy.1 {
                for m in 2..10 {
                    let y = axes.py(m as f64 * 10f64.powi(d)).round() as i64;
                    hline(img, plot.x, plot.x + 4, y, BLACK);
                }
            }
        }
        // The axes' box.
        hline(img, plot.x, plot.x + plot.w, plot.y, BLACK);
        hline(img, plot.x, plot.x + plot.w, plot.y + plot.h, BLACK);
        vline(img, plot.x, plot.y, plot.y + plot.h, BLACK);
        vline(img, plot.x + plot.w, plot.y, plot.y + plot.h, BLACK);
        out.x_label = draw_text(
            img,
            (plot.x + plot.w / 2) as f32,
            (plot.y + plot.h + 4 + tick_h + 4) as f32,
            &self.x_label,
            LABEL_SIZE,
            BLACK,
            Align::Center,
        );
        out.y_label = draw_text_up(
            img,
            (area.x + 8) as f32,
            (plot.y + plot.h / 2) as f32,
            &self.y_label,
            LABEL_SIZE,
            BLACK,
            Align::Center,
        );
        // The reference line, then the series.
        if let Some((v, _)) = &self.hline {
            if *v > 0.0 && v.is_finite() {
                let y = axes.py(*v);
                dashed(
                    img,
                    (plot.x as f64, y),
                    ((plot.x + plot.w) as f64, y),
                    GREY,
                    1.5,
                );
            }
        }
        for (s, pts) in self.series.iter().zip(self.projected(&axes)) {
            for seg in pts.windows(2) {
                if s.dashed {
                    dashed(img, seg[0], seg[1], s.color, 2.0);
                } else {
                    line(img, seg[0], seg[1], s.color, 2.0);
                }
            }
            if !s.dashed {
                for &(x, y) in &pts {
                    disc(img, x, y, 3.5, s.color);
                }
            }
        }
        if let Some((x, y)) = legend_at {
            out.legend = legend(img, Rect::new(x, y, lw, lh), &rows, row_h);
        }
        out
    }
}

/// The legend's box at `rect`: a sample line (with a marker for solid series) and the name
/// of each row.
fn legend(img: &mut RgbImage, rect: Rect, rows: &Rows<'_>, row_h: i64) -> Rect {
    let (x, y, w, h) = (rect.x, rect.y, rect.w, rect.h);
    for yy in y..y + h {
        for xx in x..x + w {
            img.blend(xx, yy, WHITE, 0.9);
        }
    }
    hline(img, x, x + w, y, GRID);
    hline(img, x, x + w, y + h, GRID);
    vline(img, x, y, y + h, GRID);
    vline(img, x + w, y, y + h, GRID);
    for (k, (name, color, is_dashed)) in rows.iter().enumerate() {
        let ry = y + 4 + k as i64 * row_h;
        let mid = (ry + row_h / 2) as f64;
        let (a, b) = (((x + 6) as f64, mid), ((x + 30) as f64, mid));
        if *is_dashed {
            dashed(img, a, b, *color, 2.0);
        } else {
            line(img, a, b, *color, 2.0);
            disc(img, (x + 18) as f64, mid, 3.5, *color);
        }
        draw_text(
            img,
            (x + 36) as f32,
            ry as f32,
            name,
            LEGEND_SIZE,
            BLACK,
            Align::Start,
        );
    }
    rect
}

fn hline(img: &mut RgbImage, x0: i64, x1: i64, y: i64, c: [u8; 3]) {
    for x in x0..=x1 {
        img.blend(x, y, c, 1.0);
    }
}

fn vline(img: &mut RgbImage, x: i64, y0: i64, y1: i64, c: [u8; 3]) {
    for y in y0..=y1 {
        img.blend(x, y, c, 1.0);
    }
}

/// An anti-aliased line `width` pixels wide: each pixel near the segment is covered by how
/// close its centre lies (a distance-to-segment falloff over one pixel).
fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: [u8; 3], width: f64) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = (dx * dx + dy * dy).max(1e-12);
    let r = width / 2.0;
    let (xa, xb) = (
        (a.0.min(b.0) - r - 1.0) as i64,
        (a.0.max(b.0) + r + 1.0) as i64,
    );
    let (ya, yb) = (
        (a.1.min(b.1) - r - 1.0) as i64,
        (a.1.max(b.1) + r + 1.0) as i64,
    );
    for y in ya..=yb {
        for x in xa..=xb {
            let (qx, qy) = (x as f64 - a.0, y as f64 - a.1);
            let t = ((qx * dx + qy * dy) / len2).clamp(0.0, 1.0);
            let (ex, ey) = (qx - t * dx, qy - t * dy);
            let d = (ex * ex + ey * ey).sqrt();
            let cover = (r + 0.5 - d).clamp(0.0, 1.0);
            if cover > 0.0 {
                img.blend(x, y, c, cover as f32);
            }
        }
    }
}

/// [`line`] in 8-pixel dashes with 5-pixel gaps.
fn dashed(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: [u8; 3], width: f64) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len = (dx * dx + dy * dy).sqrt();
    if len < 1e-9 {
        return;
    }
    let mut s = 0.0;
    while s < len {
        let e = (s + 8.0).min(len);
        let p = |t: f64| (a.0 + dx * t / len, a.1 + dy * t / len);
        line(img, p(s), p(e), c, width);
        s += 13.0;
    }
}

fn disc(img: &mut RgbImage, x: f64, y: f64, r: f64, c: [u8; 3]) {
    for yy in (y - r - 1.0) as i64..=(y + r + 1.0) as i64 {
        for xx in (x - r - 1.0) as i64..=(x + r + 1.0) as i64 {
            let d = ((xx as f64 - x).powi(2) + (yy as f64 - y).powi(2)).sqrt();
            let cover = (r + 0.5 - d).clamp(0.0, 1.0);
            if cover > 0.0 {
                img.blend(xx, yy, c, cover as f32);
            }
        }
    }
}
