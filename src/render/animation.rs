//! Animated previews of a render: `DIR/animation.gif` (`--gif`) and `DIR/animation.apng`
//! (`--apng`), encoded frame by frame as the frames are drawn, beside the PNG frames.
//!
//! * **APNG** (the `png` crate's animation support): every frame losslessly, 8-bit RGBA, so
//!   each decoded frame is the PNG frame bit for bit. Browsers, and most image viewers, play it.
//! * **GIF** (the `image` crate's encoder): at most 256 colours a frame, so each frame gets
//!   its own palette, chosen by NeuQuant (`color_quant`) at sampling factor
//!   [`GIF_SPEED`]. A frame is the dark background, the faint grid, and discs and lines
//!   in a few hundred viridis colours: a palette of its own keeps the map's steps apart
//!   (`tests/render.rs` measures how far a GIF frame is from its PNG).
//!
//! Both play at [`RenderOptions::fps`], by default the simulation's own speed (one frame's
//! steps x dt of simulated time per frame), held within 1 to 50 frames a second; GIF counts
//! delays in hundredths of a second, so 50 is its fastest (browsers slow delays under 2/100 s
//! down to 1/10 s).
//!
//! Each goes to a temporary file renamed onto its target when the last frame is in
//! (`output::AtomicFile`): a render that fails part way leaves no half animation.

use std::path::{Path, PathBuf};

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};

use super::options::{RenderOptions, MAX_FPS, MIN_FPS};
use crate::error::{Error, Result};
use crate::output::AtomicFile;

/// NeuQuant's sampling factor (1 best, 30 fastest; `image`'s default is 10).
pub const GIF_SPEED: i32 = 10;

/// `DIR/animation.gif`.
pub fn gif_path(dir: &Path) -> PathBuf {
    dir.join("animation.gif")
}
/// `DIR/animation.apng`.
pub fn apng_path(dir: &Path) -> PathBuf {
    dir.join("animation.apng")
}

/// Frames a second: `fps`, or one frame's simulated time per frame (`frame_seconds`) held
/// within `MIN_FPS..=MAX_FPS` (`render::options`).
pub fn playback_fps(fps: Option<f64>, frame_seconds: f64) -> f64 {
    fps.unwrap_or_else(|| {
        if frame_seconds > 0.0 && frame_seconds.is_finite() {
            (1.0 / frame_seconds).clamp(MIN_FPS, MAX_FPS)
        } else {
            MAX_FPS
        }
    })
}

/// One frame's delay in milliseconds, a whole number of GIF's hundredths of a second (at
/// least 2), so that both animations play at the same speed.
pub fn frame_delay_ms(fps: f64) -> u32 {
    ((100.0 / fps).round().max(2.0) as u32) * 10
}

fn image_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Runs `body` with the animations `opts` asks for open in `dir` (`frames` frames of
/// `opts.width` x `opts.height`, `delay_ms` each), handing it the function that adds a frame
/// to each; they are completed (renamed into place) only if it succeeds and every frame came.
pub fn with_animations<T>(
    opts: &RenderOptions,
    dir: &Path,
    frames: u32,
    delay_ms: u32,
    body: impl FnOnce(&mut dyn FnMut(&RgbaImage) -> Result<()>) -> Result<T>,
) -> Result<T> {
    let mut gif_file = opts
        .gif
        .then(|| AtomicFile::create(&gif_path(dir)))
        .transpose()?;
    let mut apng_file = opts
        .apng
        .then(|| AtomicFile::create(&apng_path(dir)))
        .transpose()?;
    let gif_target = gif_path(dir);
    let apng_target = apng_path(dir);
    let mut gif = match gif_file.as_mut() {
        Some(f) => {
            let mut e = GifEncoder::new_with_speed(f.writer(), GIF_SPEED);
            e.set_repeat(Repeat::Infinite)
                .map_err(|e| image_error(&gif_target, e))?;
            Some(e)
        }
        None => None,
    };
    let mut apng = match apng_file.as_mut() {
        Some(f) => {
            let mut e = png::Encoder::new(f.writer(), opts.width, opts.height);
            e.set_color(png::ColorType::Rgba);
            e.set_depth(png::BitDepth::Eight);
            e.set_animated(frames, 0)
                .and_then(|_| e.set_frame_delay(delay_ms as u16, 1000))
                .map_err(|e| image_error(&apng_target, e))?;
            Some(e.write_header().map_err(|e| image_error(&apng_target, e))?)
        }
        None => None,
    };
    let mut added = 0u32;
    let result = body(&mut |image: &RgbaImage| {
        if let Some(e) = gif.as_mut() {
            let frame =
                Frame::from_parts(image.clone(), 0, 0, Delay::from_numer_denom_ms(delay_ms, 1));
            e.encode_frame(frame)
                .map_err(|e| image_error(&gif_target, e))?;
        }
        if let Some(w) = apng.as_mut() {
            w.write_image_data(image.as_raw())
                .map_err(|e| image_error(&apng_target, e))?;
        }
        added += 1;
        Ok(())
    })?;
    if added != frames {
        return Err(image_error(
            dir,
            format!("{added} of {frames} animation frames were drawn"),
        ));
    }
    drop(gif);
    apng.map(|w| w.finish())
        .transpose()
        .map_err(|e| image_error(&apng_target, e))?;
    if let Some(f) = gif_file {
        f.commit()?;
    }
    if let Some(f) = apng_file {
        f.commit()?;
    }
    Ok(result)
}
