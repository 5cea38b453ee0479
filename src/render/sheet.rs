//! Contact sheets: a few frames side by side in one PNG, each tile captioned with its frame
//! and time, under a title naming the scene, over the colour map's bar (what the colours
//! mean, with its unit) and a footer saying what drew it (motes' version, the adapter, the
//! date). `motes render` writes what the captions need beside the frames
//! ([`RenderRecord`], `DIR/render.toml`), so `motes sheet DIR` captions a sheet made later.

use std::path::{Path, PathBuf};

use image::RgbaImage;
use serde::{Deserialize, Serialize};

use super::colormap;
use super::files::{frame_index, list_frames, save_png};
use crate::error::{Error, Result};
use crate::figure::{draw_text, line_height, Align, Canvas, Rect};

/// Frames a contact sheet picks (evenly spaced, first and last included).
pub const SHEET_FRAMES: usize = 8;
/// Columns of a contact sheet.
pub const SHEET_COLUMNS: u32 = 4;
/// Widest tile of a contact sheet; larger frames are scaled down to it.
pub const SHEET_TILE_WIDTH: u32 = 480;
/// Pixels between and around the tiles.
pub const GUTTER: u32 = 4;
/// `DIR/render.toml`.
pub const RECORD_FILE: &str = "render.toml";

const TITLE_SIZE: f32 = 15.0;
const CAPTION_SIZE: f32 = 11.0;
const FOOTER_SIZE: f32 = 10.0;
const TEXT: [u8; 3] = [225, 225, 230];
const DIM: [u8; 3] = [160, 160, 170];

/// Up to `count` of `frames`, evenly spaced, first and last included.
pub fn sheet_frames(frames: &[PathBuf], count: usize) -> Vec<PathBuf> {
    let n = frames.len();
    if n <= count || count == 0 {
        return frames.to_vec();
    }
    if count == 1 {
        return vec![frames[0].clone()];
    }
    (0..count)
        .map(|i| frames[(i * (n - 1) + (count - 1) / 2) / (count - 1)].clone())
        .collect()
}

/// What a render was, for the captions of its sheet: written by `motes render` as
/// `DIR/render.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderRecord {
    /// The scene's name (its file's).
    pub scene: String,
    /// What drew the frames: the GPU adapter, or the CPU.
    pub adapter: String,
    /// YYYY-MM-DD.
    pub date: String,
    /// Seconds a step.
    pub dt: f64,
    pub steps_per_frame: u64,
    /// The colour mode's name (`speed`, `height`, `id`, `uniform`).
    pub color: String,
    /// The colour map's range, in the mode's unit.
    pub color_range: [f32; 2],
}

impl RenderRecord {
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(RECORD_FILE);
        let text = toml::to_string(self).map_err(|e| Error::Write {
            path: path.clone(),
            reason: std::io::Error::other(e.to_string()),
        })?;
        std::fs::write(&path, text).map_err(|e| Error::Write { path, reason: e })
    }

    /// `DIR/render.toml`, or `None` where there is none.
    pub fn read(dir: &Path) -> Result<Option<RenderRecord>> {
        let path = dir.join(RECORD_FILE);
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Ok(None);
        };
        toml::from_str(&text).map(Some).map_err(|e| Error::Syntax {
            path: path.display().to_string(),
            line: 1,
            column: 1,
            message: e.message().trim().to_string(),
        })
    }

    /// The captions of a sheet of `frames` (frame files of this render).
    pub fn captions(&self, frames: &[PathBuf]) -> Captions {
        let tiles = frames
            .iter()
            .map(|f| match frame_index(f) {
                Some(i) => {
                    let t = (i * self.steps_per_frame) as f64 * self.dt;
                    format!(
                        "frame {i} · step {} · t = {t:.3} s",
                        i * self.steps_per_frame
                    )
                }
                None => f
                    .file_name()
                    .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
            })
            .collect();
        let (label, unit) = match self.color.as_str() {
            "speed" => ("speed", "m/s"),
            "height" => ("height", "m"),
            "id" => ("particle id", ""),
            _ => ("", ""),
        };
        Captions {
            title: format!(
                "{}: {} steps a frame of {} s",
                self.scene, self.steps_per_frame, self.dt
            ),
            tiles,
            color_bar: (!label.is_empty()).then(|| ColorBar {
                label: if unit.is_empty() {
                    label.to_string()
                } else {
                    format!("{label} ({unit})")
                },
                lo: self.color_range[0],
                hi: self.color_range[1],
            }),
            footer: format!(
                "motes {} · {} · {}",
                env!("CARGO_PKG_VERSION"),
                self.adapter,
                self.date
            ),
        }
    }
}

/// A sheet's words: its title, one caption per tile, the colour bar and the footer.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Captions {
    pub title: String,
    pub tiles: Vec<String>,
    pub color_bar: Option<ColorBar>,
    pub footer: String,
}

/// The colour map from `lo` to `hi`, labelled with what it shows and its unit.
#[derive(Clone, Debug, PartialEq)]
pub struct ColorBar {
    pub label: String,
    pub lo: f32,
    pub hi: f32,
}

/// Where a sheet's words went.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SheetLayout {
    pub title: Rect,
    /// Each tile's caption.
    pub captions: Vec<Rect>,
    /// The bar and its labels.
    pub color_bar: Rect,
    pub footer: Rect,
    /// Each tile's image.
    pub tiles: Vec<Rect>,
}

fn open_frame(p: &PathBuf) -> Result<RgbaImage> {
    image::open(p)
        .map(|i| i.to_rgba8())
        .map_err(|e| Error::Image {
            path: p.clone(),
            message: e.to_string(),
        })
}

/// Lays `frames` out left to right, top to bottom, `columns` per row, each with its caption
/// below it, under the title and over the colour bar and footer. Tiles keep the first
/// frame's aspect ratio, at most [`SHEET_TILE_WIDTH`] wide, [`GUTTER`] pixels apart.
pub fn draw_sheet(
    frames: &[PathBuf],
    columns: u32,
    captions: &Captions,
) -> Result<(RgbaImage, SheetLayout)> {
    if frames.is_empty() {
        return Err(Error::Option {
            option: "--sheet".into(),
            value: "(no frames)".into(),
            allowed: "needs at least one frame".into(),
        });
    }
    let first = open_frame(&frames[0])?;
    let tile_w = first.width().clamp(1, SHEET_TILE_WIDTH);
    let tile_h = ((first.height() as u64 * tile_w as u64) / first.width() as u64).max(1) as u32;
    let columns = columns.clamp(1, frames.len() as u32);
    let rows = (frames.len() as u32).div_ceil(columns);
    let title_h = line_height(TITLE_SIZE).ceil() as u32 + 8;
    let cap_h = line_height(CAPTION_SIZE).ceil() as u32 + 4;
    let bar_h = 12 + line_height(CAPTION_SIZE).ceil() as u32 + 10;
    let width = (columns * tile_w + (columns + 1) * GUTTER).max(360);
    let height = title_h + rows * (tile_h + cap_h + GUTTER) + GUTTER + bar_h;
    let mut sheet = RgbaImage::from_pixel(width, height, image::Rgba([0, 0, 0, 255]));
    let mut layout = SheetLayout {
        title: draw_text(
            &mut sheet,
            GUTTER as f32,
            4.0,
            &captions.title,
            TITLE_SIZE,
            TEXT,
            Align::Start,
        ),
        ..SheetLayout::default()
    };
    for (i, path) in frames.iter().enumerate() {
        let frame = if i == 0 {
            first.clone()
        } else {
            open_frame(path)?
        };
        let tile = if frame.width() == tile_w && frame.height() == tile_h {
            frame
        } else {
            image::imageops::resize(
                &frame,
                tile_w,
                tile_h,
                image::imageops::FilterType::Triangle,
            )
        };
        let (col, row) = (i as u32 % columns, i as u32 / columns);
        let x = GUTTER + col * (tile_w + GUTTER);
        let y = title_h + GUTTER + row * (tile_h + cap_h + GUTTER);
        image::imageops::replace(&mut sheet, &tile, x as i64, y as i64);
        layout
            .tiles
            .push(Rect::new(x as i64, y as i64, tile_w as i64, tile_h as i64));
        let caption = captions.tiles.get(i).map_or("", String::as_str);
        layout.captions.push(draw_text(
            &mut sheet,
            (x + 2) as f32,
            (y + tile_h + 1) as f32,
            caption,
            CAPTION_SIZE,
            DIM,
            Align::Start,
        ));
    }
    let bar_y = (height - bar_h + 4) as i64;
    if let Some(bar) = &captions.color_bar {
        layout.color_bar = color_bar(&mut sheet, GUTTER as i64, bar_y, bar);
    }
    layout.footer = draw_text(
        &mut sheet,
        (width - GUTTER) as f32,
        (bar_y + 8) as f32,
        &captions.footer,
        FOOTER_SIZE,
        DIM,
        Align::End,
    );
    Ok((sheet, layout))
}

/// The bar (200 x 10 px, the map from lo to hi) with lo at its left end, hi at its right
/// and the label after it.
fn color_bar(img: &mut RgbaImage, x: i64, y: i64, bar: &ColorBar) -> Rect {
    const W: i64 = 200;
    let lo = draw_text(
        img,
        x as f32,
        y as f32,
        &fmt_value(bar.lo),
        CAPTION_SIZE,
        TEXT,
        Align::Start,
    );
    let bx = lo.x + lo.w + 6;
    for k in 0..W {
        let c = colormap(k as f32 / (W - 1) as f32).map(|v| (v * 255.0).round() as u8);
        for dy in 0..10 {
            img.blend(bx + k, y + 3 + dy, c, 1.0);
        }
    }
    let hi = draw_text(
        img,
        (bx + W + 6) as f32,
        y as f32,
        &fmt_value(bar.hi),
        CAPTION_SIZE,
        TEXT,
        Align::Start,
    );
    let label = draw_text(
        img,
        (hi.x + hi.w + 10) as f32,
        y as f32,
        &bar.label,
        CAPTION_SIZE,
        TEXT,
        Align::Start,
    );
    lo.union(Rect::new(bx, y + 3, W, 10)).union(hi).union(label)
}

/// A bar end: three significant digits.
fn fmt_value(v: f32) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&a) {
        let digits = (2 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.digits$}")
    } else {
        format!("{v:.2e}")
    }
}

/// [`draw_sheet`] written to `out` as a PNG.
pub fn contact_sheet(
    frames: &[PathBuf],
    out: &Path,
    columns: u32,
    captions: &Captions,
) -> Result<PathBuf> {
    let (sheet, _) = draw_sheet(frames, columns, captions)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::Write {
            path: dir.to_path_buf(),
            reason: e,
        })?;
    }
    save_png(out, &sheet)?;
    Ok(out.to_path_buf())
}

/// The captions of a sheet of `frames` in `dir`: from `dir/render.toml` where `motes render`
/// left one, else the frame numbers under the directory's name.
pub fn captions_for(dir: &Path, frames: &[PathBuf]) -> Result<Captions> {
    Ok(match RenderRecord::read(dir)? {
        Some(record) => record.captions(frames),
        None => Captions {
            title: dir.file_name().map_or(dir.display().to_string(), |n| {
                n.to_string_lossy().into_owned()
            }),
            tiles: frames
                .iter()
                .map(|f| frame_index(f).map_or(String::new(), |i| format!("frame {i}")))
                .collect(),
            color_bar: None,
            footer: format!(
                "motes {} · {}",
                env!("CARGO_PKG_VERSION"),
                crate::figure::today()
            ),
        },
    })
}

/// `motes sheet DIR`: a contact sheet of [`SHEET_FRAMES`] evenly spaced frames of `dir`,
/// captioned ([`captions_for`]), written to `dir/sheet.png`.
pub fn sheet_from_dir(dir: &Path) -> Result<PathBuf> {
    let frames = list_frames(dir)?;
    if frames.is_empty() {
        return Err(Error::Option {
            option: "DIR".into(),
            value: dir.display().to_string(),
            allowed: "holds no frame_NNNN.png files (write some with `motes render`)".into(),
        });
    }
    let picked = sheet_frames(&frames, SHEET_FRAMES);
    let captions = captions_for(dir, &picked)?;
    contact_sheet(&picked, &dir.join("sheet.png"), SHEET_COLUMNS, &captions)
}
