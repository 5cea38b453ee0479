//! Figures for the studies: a log-log chart of a few series, written as a PNG with the `image`
//! crate (no font dependency: decade ticks, titles and legends are drawn with a built-in 3 x 5
//! font of digits and capitals; decade ticks read `1e3`, `1e-2`, ...).

use std::path::Path;

use image::{Rgb, RgbImage};

/// One series: its colour and its (x, y) points, both > 0.
pub struct Series {
    pub color: [u8; 3],
    pub points: Vec<(f64, f64)>,
}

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

const W: u32 = 720;
const H: u32 = 480;
const LEFT: i64 = 70;
const RIGHT: i64 = 20;
const TOP: i64 = 20;
const BOTTOM: i64 = 50;

/// One panel of a figure: its series, an optional horizontal marker line (drawn dashed in
/// grey, as the f32 floor of `motes accuracy`), a title above and an x-axis label below
/// (both drawn in the built-in capitals), and a legend of the series' names.
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub series: Vec<Series>,
    pub names: Vec<String>,
    pub marker: Option<f64>,
}

/// Draws `series` on log-log axes spanning whole decades around the data and writes the PNG.
pub fn log_log(series: &[Series], path: &Path) -> image::ImageResult<()> {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    draw(&mut img, (0, 0, W as i64, H as i64), series, None);
    img.save(path)
}

/// Panels side by side in one `width` x `height` PNG.
pub fn log_log_panels(
    panels: &[Panel],
    width: u32,
    height: u32,
    path: &Path,
) -> image::ImageResult<()> {
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    let n = panels.len().max(1) as i64;
    let w = width as i64 / n;
    let black = Rgb([0, 0, 0]);
    for (k, panel) in panels.iter().enumerate() {
        let x = k as i64 * w;
        let rect = (x, 16, w, height as i64 - 16);
        draw(&mut img, rect, &panel.series, panel.marker);
        text(&mut img, x + LEFT, 4, &panel.title.to_uppercase(), black);
        let label = panel.x_label.to_uppercase();
        text(
            &mut img,
            x + LEFT + (w - LEFT - RIGHT) / 2 - 4 * label.len() as i64,
            height as i64 - 16,
            &label,
            black,
        );
        // The legend, top right inside the axes.
        let longest = panel.names.iter().map(|s| s.len()).max().unwrap_or(0) as i64;
        let lx = x + w - RIGHT - 8 * longest - 24;
        for (j, (name, s)) in panel.names.iter().zip(&panel.series).enumerate() {
            let ly = 16 + TOP + 6 + 14 * j as i64;
            for dy in 0..8 {
                for dx in 0..14 {
                    put(&mut img, lx + dx, ly + dy, Rgb(s.color));
                }
            }
            text(&mut img, lx + 20, ly - 1, &name.to_uppercase(), black);
        }
    }
    img.save(path)
}

/// Draws one log-log chart into the rectangle (x, y, width, height) of `img`.
fn draw(img: &mut RgbImage, rect: (i64, i64, i64, i64), series: &[Series], marker: Option<f64>) {
    let (ox, oy, w, h) = rect;
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .chain(marker.map(|m| (f64::NAN, m)))
        .filter(|(_, y)| *y > 0.0 && y.is_finite())
        .collect();
    let xs: Vec<f64> = all
        .iter()
        .map(|p| p.0)
        .filter(|x| *x > 0.0 && x.is_finite())
        .collect();
    if xs.is_empty() {
        return;
    }
    let decades = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
        let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (a, if b > a { b } else { a + 1 })
    };
    let (x0, x1) = decades(&mut xs.iter().copied());
    let (y0, y1) = decades(&mut all.iter().map(|p| p.1));
    let px = |x: f64| {
        ox + LEFT
            + ((x.log10() - x0 as f64) / (x1 - x0) as f64 * (w - LEFT - RIGHT) as f64).round()
                as i64
    };
    let py = |y: f64| {
        oy + h
            - BOTTOM
            - ((y.log10() - y0 as f64) / (y1 - y0) as f64 * (h - TOP - BOTTOM) as f64).round()
                as i64
    };
    let grey = Rgb([220, 220, 220]);
    let black = Rgb([0, 0, 0]);
    for d in x0..=x1 {
        let x = px(10f64.powi(d));
        line(img, (x, oy + TOP), (x, oy + h - BOTTOM), grey, 1);
        let label = format!("1e{d}");
        text(
            img,
            x - 4 * label.len() as i64,
            oy + h - BOTTOM + 10,
            &label,
            black,
        );
    }
    // Every decade labelled while they fit (10 px a label), else every other one.
    let every = if (h - TOP - BOTTOM) / (y1 - y0).max(1) as i64 >= 14 {
        1
    } else {
        2
    };
    for d in y0..=y1 {
        let y = py(10f64.powi(d));
        line(img, (ox + LEFT, y), (ox + w - RIGHT, y), grey, 1);
        if (d - y0) % every == 0 {
            let label = format!("1e{d}");
            text(
                img,
                ox + LEFT - 10 - 8 * label.len() as i64,
                y - 5,
                &label,
                black,
            );
        }
    }
    line(
        img,
        (ox + LEFT, oy + TOP),
        (ox + LEFT, oy + h - BOTTOM),
        black,
        1,
    );
    line(
        img,
        (ox + LEFT, oy + h - BOTTOM),
        (ox + w - RIGHT, oy + h - BOTTOM),
        black,
        1,
    );
    if let Some(m) = marker.filter(|m| *m > 0.0 && m.is_finite()) {
        let y = py(m);
        let mut x = ox + LEFT;
        while x < ox + w - RIGHT {
            line(
                img,
                (x, y),
                ((x + 8).min(ox + w - RIGHT), y),
                Rgb([120, 120, 120]),
                2,
            );
            x += 14;
        }
    }
    for s in series {
        let c = Rgb(s.color);
        let pts: Vec<(i64, i64)> = s
            .points
            .iter()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
            .map(|&(x, y)| (px(x), py(y)))
            .collect();
        for seg in pts.windows(2) {
            line(img, seg[0], seg[1], c, 2);
        }
        for &(x, y) in &pts {
            for dy in -3..=3 {
                for dx in -3..=3 {
                    put(img, x + dx, y + dy, c);
                }
            }
        }
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A line `width` pixels thick (DDA).
fn line(img: &mut RgbImage, a: (i64, i64), b: (i64, i64), c: Rgb<u8>, width: i64) {
    let n = (b.0 - a.0).abs().max((b.1 - a.1).abs()).max(1);
    for k in 0..=n {
        let x = a.0 + (b.0 - a.0) * k / n;
        let y = a.1 + (b.1 - a.1) * k / n;
        for d in 0..width {
            put(img, x + d, y, c);
            put(img, x, y + d, c);
        }
    }
}

/// 3 x 5 glyphs for `0-9`, `e` (of `1e3`), capitals, `-`, `.`, `_`, `/`, `(`, `)` and
/// space, drawn at twice their size.
fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, c: Rgb<u8>) {
    const GLYPHS: [(char, [u8; 5]); 45] = [
        ('0', [0b111, 0b101, 0b101, 0b101, 0b111]),
        ('1', [0b010, 0b110, 0b010, 0b010, 0b111]),
        ('2', [0b111, 0b001, 0b111, 0b100, 0b111]),
        ('3', [0b111, 0b001, 0b111, 0b001, 0b111]),
        ('4', [0b101, 0b101, 0b111, 0b001, 0b001]),
        ('5', [0b111, 0b100, 0b111, 0b001, 0b111]),
        ('6', [0b111, 0b100, 0b111, 0b101, 0b111]),
        ('7', [0b111, 0b001, 0b010, 0b010, 0b010]),
        ('8', [0b111, 0b101, 0b111, 0b101, 0b111]),
        ('9', [0b111, 0b101, 0b111, 0b001, 0b111]),
        ('e', [0b000, 0b111, 0b111, 0b100, 0b111]),
        ('-', [0b000, 0b000, 0b111, 0b000, 0b000]),
        ('.', [0b000, 0b000, 0b000, 0b000, 0b010]),
        ('_', [0b000, 0b000, 0b000, 0b000, 0b111]),
        ('/', [0b001, 0b001, 0b010, 0b100, 0b100]),
        ('(', [0b001, 0b010, 0b010, 0b010, 0b001]),
        (')', [0b100, 0b010, 0b010, 0b010, 0b100]),
        (' ', [0, 0, 0, 0, 0]),
        ('A', [0b010, 0b101, 0b111, 0b101, 0b101]),
        ('B', [0b110, 0b101, 0b110, 0b101, 0b110]),
        ('C', [0b011, 0b100, 0b100, 0b100, 0b011]),
        ('D', [0b110, 0b101, 0b101, 0b101, 0b110]),
        ('E', [0b111, 0b100, 0b110, 0b100, 0b111]),
        ('F', [0b111, 0b100, 0b110, 0b100, 0b100]),
        ('G', [0b011, 0b100, 0b101, 0b101, 0b011]),
        ('H', [0b101, 0b101, 0b111, 0b101, 0b101]),
        ('I', [0b111, 0b010, 0b010, 0b010, 0b111]),
        ('J', [0b001, 0b001, 0b001, 0b101, 0b010]),
        ('K', [0b101, 0b101, 0b110, 0b101, 0b101]),
        ('L', [0b100, 0b100, 0b100, 0b100, 0b111]),
        ('M', [0b101, 0b111, 0b111, 0b101, 0b101]),
        ('N', [0b110, 0b101, 0b101, 0b101, 0b101]),
        ('O', [0b010, 0b101, 0b101, 0b101, 0b010]),
        ('P', [0b110, 0b101, 0b110, 0b100, 0b100]),
        ('Q', [0b010, 0b101, 0b101, 0b110, 0b011]),
        ('R', [0b110, 0b101, 0b110, 0b101, 0b101]),
        ('S', [0b011, 0b100, 0b010, 0b001, 0b110]),
        ('T', [0b111, 0b010, 0b010, 0b010, 0b010]),
        ('U', [0b101, 0b101, 0b101, 0b101, 0b111]),
        ('V', [0b101, 0b101, 0b101, 0b101, 0b010]),
        ('W', [0b101, 0b101, 0b111, 0b111, 0b101]),
        ('X', [0b101, 0b101, 0b010, 0b101, 0b101]),
        ('Y', [0b101, 0b101, 0b010, 0b010, 0b010]),
        ('Z', [0b111, 0b001, 0b010, 0b100, 0b111]),
        ('+', [0b000, 0b010, 0b111, 0b010, 0b000]),
    ];
    for (i, ch) in s.chars().enumerate() {
        let Some((_, rows)) = GLYPHS.iter().find(|(g, _)| *g == ch) else {
            continue;
        };
        for (r, bits) in rows.iter().enumerate() {
            for col in 0..3 {
                if bits & (0b100 >> col) != 0 {
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        put(
                            img,
                            x + 8 * i as i64 + 2 * col + dx,
                            y + 2 * r as i64 + dy,
                            c,
                        );
                    }
                }
            }
        }
    }
}
