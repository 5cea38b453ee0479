//! Contact sheets: a few frames side by side in one PNG.

use std::path::{Path, PathBuf};

use image::RgbaImage;

use super::{list_frames, save_png};
use crate::error::{Error, Result};

/// Frames a contact sheet picks (evenly spaced, first and last included).
pub const SHEET_FRAMES: usize = 8;
/// Columns of a contact sheet.
pub const SHEET_COLUMNS: u32 = 4;
/// Widest tile of a contact sheet; larger frames are scaled down to it.
pub const SHEET_TILE_WIDTH: u32 = 480;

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

/// Lays `frames` out left to right, top to bottom, `columns` per row, into one PNG at `out`.
/// Tiles keep the first frame's aspect ratio, at most [`SHEET_TILE_WIDTH`] wide, with a
/// 4-pixel gutter.
pub fn contact_sheet(frames: &[PathBuf], out: &Path, columns: u32) -> Result<PathBuf> {
    if frames.is_empty() {
        return Err(Error::Option {
            option: "--sheet".into(),
            value: out.display().to_string(),
            allowed: "needs at least one frame".into(),
        });
    }
    let open = |p: &PathBuf| {
        image::open(p)
            .map(|i| i.to_rgba8())
            .map_err(|e| Error::Image {
                path: p.clone(),
                message: e.to_string(),
            })
    };
    let first = open(&frames[0])?;
    let tile_w = first.width().clamp(1, SHEET_TILE_WIDTH);
    let tile_h = ((first.height() as u64 * tile_w as u64) / first.width() as u64).max(1) as u32;
    let columns = columns.clamp(1, frames.len() as u32);
    let rows = (frames.len() as u32).div_ceil(columns);
    const GUTTER: u32 = 4;
    let mut sheet = RgbaImage::from_pixel(
        columns * tile_w + (columns + 1) * GUTTER,
        rows * tile_h + (rows + 1) * GUTTER,
        image::Rgba([0, 0, 0, 255]),
    );
    for (i, path) in frames.iter().enumerate() {
        let frame = if i == 0 { first.clone() } else { open(path)? };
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
        image::imageops::replace(
            &mut sheet,
            &tile,
            (GUTTER + col * (tile_w + GUTTER)) as i64,
            (GUTTER + row * (tile_h + GUTTER)) as i64,
        );
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::Write {
            path: dir.to_path_buf(),
            reason: e,
        })?;
    }
    save_png(out, &sheet)?;
    Ok(out.to_path_buf())
}

/// `motes sheet DIR`: a contact sheet of [`SHEET_FRAMES`] evenly spaced frames of `dir`,
/// written to `dir/sheet.png`.
pub fn sheet_from_dir(dir: &Path) -> Result<PathBuf> {
    let frames = list_frames(dir)?;
    if frames.is_empty() {
        return Err(Error::Option {
            option: "DIR".into(),
            value: dir.display().to_string(),
            allowed: "holds no frame_NNNN.png files (write some with `motes render`)".into(),
        });
    }
    contact_sheet(
        &sheet_frames(&frames, SHEET_FRAMES),
        &dir.join("sheet.png"),
        SHEET_COLUMNS,
    )
}
