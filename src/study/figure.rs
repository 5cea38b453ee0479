//! Figures for the studies: a log-log chart of a few series, written as a PNG with the `image`
//! crate (no font dependency: decade ticks are labelled with a built-in 3 x 5 digit font as
//! `1e3`, `1e-2`, ...; axis titles and the legend go in the caption that shows the figure).

use std::path::Path;

use image::{Rgb, RgbImage};

/// One series: its colour and its (x, y) points, both > 0.
pub struct Series {
    pub color: [u8; 3],
    pub points: Vec<(f64, f64)>,
}

/// The default colours, in order: blue, orange, green, red, purple.
pub const PALETTE: [[u8; 3]; 5] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
];

const W: u32 = 720;
const H: u32 = 480;
const LEFT: i64 = 70;
const RIGHT: i64 = 20;
const TOP: i64 = 20;
const BOTTOM: i64 = 50;

/// Draws `series` on log-log axes spanning whole decades around the data and writes the PNG.
pub fn log_log(series: &[Series], path: &Path) -> image::ImageResult<()> {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
        .collect();
    if all.is_empty() {
        return img.save(path);
    }
    let decades = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
        let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (a, if b > a { b } else { a + 1 })
    };
    let (x0, x1) = decades(&mut all.iter().map(|p| p.0));
    let (y0, y1) = decades(&mut all.iter().map(|p| p.1));
    let px = |x: f64| {
        LEFT + ((x.log10() - x0 as f64) / (x1 - x0) as f64 * (W as i64 - LEFT - RIGHT) as f64)
            .round() as i64
    };
    let py = |y: f64| {
        H as i64
            - BOTTOM
            - ((y.log10() - y0 as f64) / (y1 - y0) as f64 * (H as i64 - TOP - BOTTOM) as f64)
                .round() as i64
    };
    let grey = Rgb([220, 220, 220]);
    let black = Rgb([0, 0, 0]);
    for d in x0..=x1 {
        let x = px(10f64.powi(d));
        line(&mut img, (x, TOP), (x, H as i64 - BOTTOM), grey, 1);
        let label = format!("1e{d}");
        text(
            &mut img,
            x - 4 * label.len() as i64,
            H as i64 - BOTTOM + 10,
            &label,
            black,
        );
    }
    for d in y0..=y1 {
        let y = py(10f64.powi(d));
        line(&mut img, (LEFT, y), (W as i64 - RIGHT, y), grey, 1);
        let label = format!("1e{d}");
        text(
            &mut img,
            LEFT - 10 - 8 * label.len() as i64,
            y - 5,
            &label,
            black,
        );
    }
    line(&mut img, (LEFT, TOP), (LEFT, H as i64 - BOTTOM), black, 1);
    line(
        &mut img,
        (LEFT, H as i64 - BOTTOM),
        (W as i64 - RIGHT, H as i64 - BOTTOM),
        black,
        1,
    );
    for s in series {
        let c = Rgb(s.color);
        let pts: Vec<(i64, i64)> = s
            .points
            .iter()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
            .map(|&(x, y)| (px(x), py(y)))
            .collect();
        for w in pts.windows(2) {
            line(&mut img, w[0], w[1], c, 2);
        }
        for &(x, y) in &pts {
            for dy in -3..=3 {
                for dx in -3..=3 {
                    put(&mut img, x + dx, y + dy, c);
                }
            }
        }
    }
    img.save(path)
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

/// 3 x 5 glyphs for `0-9`, `e`, `-` and `.`, drawn at twice their size.
fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, c: Rgb<u8>) {
    const GLYPHS: [(char, [u8; 5]); 13] = [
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
