//! Figures explain themselves: every label area of a chart (figure title, chart titles, both
//! axis labels, tick labels, legend, footer) and of a contact sheet (title, each tile's
//! caption, the colour bar, footer) is drawn, inside the image, with ink in it; the same
//! figure with its words left out leaves those areas blank (so the check can fail). Then the
//! pieces the labels are made of: 10ⁿ tick labels and the footer's date.

use std::path::PathBuf;

use image::{Rgb, RgbImage, RgbaImage};
use motes::figure::{civil_from_days, decade_label, footer, Chart, Figure, Rect, Series, PALETTE};
use motes::render::{draw_sheet, Captions, ColorBar};

/// Pixels of `rect` in `img` at least 64 levels (summed over channels) from `background`.
fn ink(img: &RgbImage, rect: Rect, background: [u8; 3]) -> usize {
    let mut n = 0;
    for y in rect.y.max(0)..(rect.y + rect.h).min(img.height() as i64) {
        for x in rect.x.max(0)..(rect.x + rect.w).min(img.width() as i64) {
            let p = img.get_pixel(x as u32, y as u32).0;
            let d: i32 = (0..3)
                .map(|k| (p[k] as i32 - background[k] as i32).abs())
                .sum();
            if d >= 64 {
                n += 1;
            }
        }
    }
    n
}

fn inside(rect: Rect, w: u32, h: u32) -> bool {
    rect.w > 0
        && rect.h > 0
        && rect.x >= 0
        && rect.y >= 0
        && rect.x + rect.w <= w as i64
        && rect.y + rect.h <= h as i64
}

fn figure(words: bool) -> Figure {
    let w = |s: &str| if words { s.to_string() } else { String::new() };
    let line = |k: usize, scale: f64| {
        Series::new(
            w(&format!("engine {k}")),
            PALETTE[k],
            (0..5)
                .map(|i| (10f64.powi(i + 2), scale * 10f64.powi(i)))
                .collect(),
        )
    };
    Figure {
        title: w("Scaling: rain.toml"),
        footer: if words {
            footer("CPU: test, 2 threads")
        } else {
            String::new()
        },
        charts: vec![
            Chart {
                title: w("throughput"),
                x_label: w("particles N"),
                y_label: w("particle-steps per second"),
                series: vec![line(0, 1.0), line(1, 3.0), line(2, 0.5).dashed()],
                hline: Some((2.0, w("a reference"))),
            },
            Chart {
                title: w("time per step"),
                x_label: w("particles N"),
                y_label: w("ms per step"),
                series: vec![line(3, 1e-3)],
                hline: None,
            },
        ],
    }
}

/// Each label area of a two-chart figure holds ink, lies inside the image, and the y label
/// runs upwards; with the words left out each of those areas is blank.
#[test]
fn every_label_area_of_a_chart_is_drawn() {
    let (w, h) = (1200, 480);
    let (img, layout) = figure(true).draw(w, h);
    let white = [255, 255, 255];
    for (k, c) in layout.charts.iter().enumerate() {
        for (name, r) in [
            ("chart title", c.title),
            ("x label", c.x_label),
            ("y label", c.y_label),
            ("x ticks", c.x_ticks),
            ("y ticks", c.y_ticks),
            ("legend", c.legend),
        ] {
            assert!(inside(r, w, h), "chart {k} {name}: {r:?}");
            assert!(
                ink(&img, r, white) >= 20,
                "chart {k} {name} is blank: {r:?}"
            );
        }
        assert!(
            c.y_label.h > 3 * c.y_label.w,
            "the y label reads upwards: {:?}",
            c.y_label
        );
        assert!(ink(&img, c.plot, white) > 500, "chart {k}'s axes are empty");
    }
    for (name, r) in [("title", layout.title), ("footer", layout.footer)] {
        assert!(inside(r, w, h), "{name}: {r:?}");
        assert!(ink(&img, r, white) >= 20, "{name} is blank");
    }
    // The footer names the version and the date.
    assert!(figure(true).footer.contains(env!("CARGO_PKG_VERSION")));
    assert!(figure(true).footer.contains(&motes::figure::today()));
    // No words: no label rectangles, and where the words were is white.
    let (bare, empty) = figure(false).draw(w, h);
    assert_eq!(empty.title, Rect::default());
    assert_eq!(empty.footer, Rect::default());
    for (k, (c, e)) in layout.charts.iter().zip(&empty.charts).enumerate() {
        assert_eq!(
            (e.title, e.x_label, e.y_label, e.legend),
            Default::default(),
            "chart {k}"
        );
        for r in [c.title, c.x_label, c.y_label] {
            assert_eq!(ink(&bare, r, white), 0, "chart {k}: {r:?} is not blank");
        }
    }
    assert_eq!(ink(&bare, layout.title, white), 0);
    assert_eq!(ink(&bare, layout.footer, white), 0);
}

/// A contact sheet's title, each tile's caption, the colour bar and the footer are drawn in
/// their own areas, outside the tiles; without words those areas stay black.
#[test]
fn every_label_area_of_a_contact_sheet_is_drawn() {
    let dir = std::env::temp_dir().join(format!("motes-figure-sheet-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let frames: Vec<PathBuf> = (0..6)
        .map(|i| {
            let p = dir.join(format!("frame_{i:04}.png"));
            RgbaImage::from_pixel(160, 90, image::Rgba([13, 14, 18, 255]))
                .save(&p)
                .unwrap();
            p
        })
        .collect();
    let captions = Captions {
        title: "fountain.toml: 10 steps a frame of 0.001 s".into(),
        tiles: (0..6)
            .map(|i| format!("frame {i} · t = {:.3} s", i as f64 * 0.01))
            .collect(),
        color_bar: Some(ColorBar {
            label: "speed (m/s)".into(),
            lo: 0.0,
            hi: 7.6,
        }),
        footer: footer("GPU: test (Vulkan)"),
    };
    let to_rgb = |img: &RgbaImage| {
        RgbImage::from_fn(img.width(), img.height(), |x, y| {
            let p = img.get_pixel(x, y).0;
            Rgb([p[0], p[1], p[2]])
        })
    };
    let (sheet, layout) = draw_sheet(&frames, 4, &captions).unwrap();
    let img = to_rgb(&sheet);
    let (w, h) = img.dimensions();
    let black = [0, 0, 0];
    assert_eq!(layout.captions.len(), 6);
    for (name, r) in [
        ("title", layout.title),
        ("colour bar", layout.color_bar),
        ("footer", layout.footer),
    ]
    .into_iter()
    .chain(layout.captions.iter().map(|r| ("caption", *r)))
    {
        assert!(inside(r, w, h), "{name}: {r:?}");
        assert!(ink(&img, r, black) >= 20, "{name} is blank: {r:?}");
        for t in &layout.tiles {
            let overlap = r.x < t.x + t.w && t.x < r.x + r.w && r.y < t.y + t.h && t.y < r.y + r.h;
            assert!(!overlap, "{name} {r:?} covers the tile {t:?}");
        }
    }
    let (bare, _) = draw_sheet(&frames, 4, &Captions::default()).unwrap();
    let bare = to_rgb(&bare);
    for r in std::iter::once(layout.title).chain(layout.captions.iter().copied()) {
        assert_eq!(ink(&bare, r, black), 0, "{r:?} is not blank without words");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tick_labels_and_dates() {
    assert_eq!(decade_label(0), "10⁰");
    assert_eq!(decade_label(3), "10³");
    assert_eq!(decade_label(-12), "10⁻¹²");
    // Day counts since 1970-01-01 (Python's datetime.date gives the same).
    assert_eq!(civil_from_days(0), (1970, 1, 1));
    assert_eq!(civil_from_days(11_016), (2000, 2, 29));
    assert_eq!(civil_from_days(20_811), (2026, 12, 24));
    assert_eq!(civil_from_days(-1), (1969, 12, 31));
}
