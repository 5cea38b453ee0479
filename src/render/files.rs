//! Frames on disk: the `frame_NNNN.png` names, listing a directory's frames in order, and
//! writing one PNG.

use std::path::{Path, PathBuf};

use image::RgbaImage;

use crate::error::{Error, Result};

/// `frame_NNNN.png` in `dir`.
pub fn frame_path(dir: &Path, index: u32) -> PathBuf {
    dir.join(format!("frame_{index:04}.png"))
}

/// The frame index of a `frame_NNNN.png` name.
pub fn frame_index(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?;
    let digits = name.strip_prefix("frame_")?.strip_suffix(".png")?;
    (digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}

/// The `frame_NNNN.png` files in `dir`, in frame order.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let read = std::fs::read_dir(dir).map_err(|e| Error::Read {
        path: dir.to_path_buf(),
        reason: e,
    })?;
    let mut frames: Vec<(u64, PathBuf)> = read
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter_map(|p| frame_index(&p).map(|i| (i, p)))
        .collect();
    frames.sort();
    Ok(frames.into_iter().map(|(_, p)| p).collect())
}

/// Writes `image` to `path` as PNG.
pub fn save_png(path: &Path, image: &RgbaImage) -> Result<()> {
    image.save(path).map_err(|e| match e {
        image::ImageError::IoError(reason) => Error::Write {
            path: path.to_path_buf(),
            reason,
        },
        e => Error::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        },
    })
}
