//! What `motes render` is asked for: [`RenderOptions`], the [`ColorMode`] and `--size`.

use super::Camera;
use crate::error::{Error, Result};
use crate::scene::Scene;

/// Fastest playback (`--fps`): GIF's 2/100 s delay.
pub const MAX_FPS: f64 = 50.0;
/// Slowest default playback.
pub const MIN_FPS: f64 = 1.0;

/// Frames rendered when `--frames` is not given.
pub const DEFAULT_FRAMES: u32 = 60;
/// Image size when `--size` is not given (16:9).
pub const DEFAULT_SIZE: (u32, u32) = (1280, 720);
/// Largest width or height accepted (the GPU path is also bound by the device's limit).
pub const MAX_SIZE: u32 = 16384;

/// What a particle's colour shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorMode {
    /// |v| through viridis, from 0 to a fixed top speed.
    #[default]
    Speed,
    /// Height along "up" through viridis, over the scene's motion envelope.
    Height,
    /// Particle id through viridis (0 to n - 1).
    Id,
    /// One colour for every particle.
    Uniform,
}

impl ColorMode {
    pub fn name(self) -> &'static str {
        match self {
            ColorMode::Speed => "speed",
            ColorMode::Height => "height",
            ColorMode::Id => "id",
            ColorMode::Uniform => "uniform",
        }
    }

    /// The shader's `color_mode` code.
    pub(super) fn code(self) -> u32 {
        match self {
            ColorMode::Speed => 0,
            ColorMode::Height => 1,
            ColorMode::Id => 2,
            ColorMode::Uniform => 3,
        }
    }
}

impl std::fmt::Display for ColorMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Parses `WxH` (e.g. `1280x720`), each side in 1..=16384.
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let bad = || Error::Option {
        option: "--size".into(),
        value: s.into(),
        allowed: format!("expected WIDTHxHEIGHT in pixels, each 1..={MAX_SIZE}, e.g. 1280x720"),
    };
    let (w, h) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > MAX_SIZE || h > MAX_SIZE {
        return Err(bad());
    }
    Ok((w, h))
}

/// What `motes render` was asked for; `Default` gives a good picture of any scene.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Images written; frame 0 is the initial state, frame f the state after f x
    /// `steps_per_frame` steps.
    pub frames: u32,
    /// Steps between two frames; `None` spreads the scene's `steps` over the frames.
    pub steps_per_frame: Option<u64>,
    pub width: u32,
    pub height: u32,
    /// `None`: [`Camera::framing`] of the scene's motion envelope.
    pub camera: Option<Camera>,
    pub color: ColorMode,
    /// Top of the colour map: m/s for speed, metres above the envelope's bottom for height;
    /// `None` derives it from the preview.
    pub color_max: Option<f32>,
    /// Disc diameter in pixels of a particle of median mass (see [`View::point_size`](super::View::point_size));
    /// `None`: [`auto_point_size`](super::auto_point_size).
    pub point_size: Option<f32>,
    /// Also write `sheet.png`, a contact sheet of a few frames.
    pub sheet: bool,
    /// Also write `animation.gif` (256 colours a frame).
    pub gif: bool,
    /// Also write `animation.apng` (lossless).
    pub apng: bool,
    /// The animations' frames a second; `None`: the simulation's own speed, within 1 to 50.
    pub fps: Option<f64>,
    /// The scene's name, for the contact sheet's title and `render.toml`.
    pub scene_name: String,
    /// A progress bar on stderr (drawn only when stderr is a terminal).
    pub progress: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            frames: DEFAULT_FRAMES,
            steps_per_frame: None,
            width: DEFAULT_SIZE.0,
            height: DEFAULT_SIZE.1,
            camera: None,
            color: ColorMode::Speed,
            color_max: None,
            point_size: None,
            sheet: false,
            gif: false,
            apng: false,
            fps: None,
            scene_name: "scene".into(),
            progress: true,
        }
    }
}

impl RenderOptions {
    /// Checks the ranges of frames, size, point size and colour max.
    pub fn validate(&self) -> Result<()> {
        let bad = |option: &str, value: String, allowed: &str| {
            Err(Error::Option {
                option: option.into(),
                value,
                allowed: allowed.into(),
            })
        };
        if self.frames == 0 {
            return bad("--frames", "0".into(), "must be >= 1");
        }
        if self.steps_per_frame == Some(0) && self.frames > 1 {
            return bad("--steps-per-frame", "0".into(), "must be >= 1");
        }
        if self.width == 0 || self.height == 0 || self.width > MAX_SIZE || self.height > MAX_SIZE {
            return bad(
                "--size",
                format!("{}x{}", self.width, self.height),
                &format!("each side must be in 1..={MAX_SIZE}"),
            );
        }
        if let Some(p) = self.point_size {
            if !(p.is_finite() && p > 0.0 && p <= 256.0) {
                return bad("--point-size", p.to_string(), "must be in (0, 256] pixels");
            }
        }
        if let Some(f) = self.fps {
            if !(1.0..=MAX_FPS).contains(&f) {
                return bad(
                    "--fps",
                    f.to_string(),
                    "must be in 1..=50 frames a second (GIF counts delays in hundredths of a second)",
                );
            }
        }
        if let Some(m) = self.color_max {
            if !(m.is_finite() && m > 0.0) {
                return bad("--color-max", m.to_string(), "must be a finite number > 0");
            }
        }
        Ok(())
    }

    /// Steps between two frames: the option, or the scene's steps over `frames - 1` gaps.
    pub fn steps_per_frame_for(&self, scene: &Scene) -> u64 {
        match self.steps_per_frame {
            Some(k) => k,
            None if self.frames <= 1 => 0,
            None => scene.steps.div_ceil(self.frames as u64 - 1).max(1),
        }
    }

    /// Steps the whole render takes.
    pub fn total_steps(&self, scene: &Scene) -> u64 {
        self.steps_per_frame_for(scene) * (self.frames.max(1) as u64 - 1)
    }
}
