//! Offscreen PNG frames of a running simulation (`motes render`) and contact sheets
//! (`motes sheet`).
//!
//! A render resolves its [`RenderOptions`] against the scene once, into a [`View`]: the
//! camera, the image size, the point size and the colour map's fixed range. Then, frame by
//! frame, the engine advances `steps_per_frame` steps and the current state is drawn:
//!
//! * on the GPU ([`render_gpu`]) by a wgpu render pass into an offscreen texture that reads the
//!   engine's particle storage buffer directly; the steps between two frames are submitted
//!   without waiting and only the finished image is copied back (rows padded to 256 bytes);
//! * on the CPU ([`render_cpu`]) by a small splatter ([`render_image_cpu`]) with the same
//!   camera, colours, disc shape and draw order; the two agree pixel for pixel except at the
//!   edges of lines and discs.
//!
//! Draw order (no depth buffer, everything alpha-blended over a dark background): the scene's
//! planes as a faint grid, a small ring at each attractor's centre, then springs as thin lines
//! coloured by their end particles, then the particles as round anti-aliased discs, in id
//! order.
//!
//! **Default camera.** A three-quarter view from above ([`Camera::framing_points`]: 35 degrees
//! around, 28 degrees down, 40 degree field of view) of the scene's *motion envelope*: its
//! initial positions together with where the particles go during the render, found by a short
//! CPU preview ([`preview`]) of the same steps, bounded to about a second of work (a large
//! scene without springs previews a sample of its particles, one with springs a prefix of the
//! steps). Framing only the initial bounding box would lose the fountain's jet and the cloth's
//! swing, which start inside a box a fraction of their size.
//!
//! **Point size.** `point_size` is the disc diameter in pixels of a particle of median mass;
//! others scale with the cube root of their mass (their size at equal density), within 0.5x and
//! 3x, so the fountain's heavy particles stand out. By default it follows the particle count
//! and image size ([`auto_point_size`]).
//!
//! **Colour range.** Fixed for the whole render so that colours mean the same on every frame:
//! for [`ColorMode::Speed`] from 0 to the 99th percentile of the speeds seen in the preview
//! (or `--color-max` m/s); for [`ColorMode::Height`] the envelope's extent along "up" (minus
//! gravity, else +y), or from its bottom to `--color-max` metres above it.

mod camera;
mod cpu;
mod gpu;
mod sheet;

use std::path::{Path, PathBuf};

use glam::{Mat4, Vec3};
use image::RgbaImage;

use crate::engine::cpu::CpuEngine;
use crate::engine::gpu::GpuEngine;
use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::layout::Particle;
use crate::scene::Scene;

pub use camera::{Camera, DEFAULT_FOV_Y, FRAMING_AZIMUTH, FRAMING_ELEVATION, FRAMING_FILL};
pub use cpu::render_image_cpu;
pub use sheet::{
    contact_sheet, sheet_frames, sheet_from_dir, SHEET_COLUMNS, SHEET_FRAMES, SHEET_TILE_WIDTH,
};

use camera::project_clip;

/// The render shader, composed after `common.wgsl` like every compute pass.
pub const SHADER: &str = include_str!("../shaders/render/render_scene.wgsl");

/// Frames rendered when `--frames` is not given.
pub const DEFAULT_FRAMES: u32 = 60;
/// Image size when `--size` is not given (16:9).
pub const DEFAULT_SIZE: (u32, u32) = (1280, 720);
/// Largest width or height accepted (the GPU path is also bound by the device's limit).
pub const MAX_SIZE: u32 = 16384;

/// sRGB background colour.
pub const BACKGROUND: [u8; 3] = [13, 14, 18];
/// sRGB colour of [`ColorMode::Uniform`].
pub const UNIFORM_COLOR: [f32; 3] = [0.93, 0.86, 0.70];
/// sRGB colour and opacity of the plane grid.
pub const GRID_COLOR: [f32; 4] = [0.55, 0.62, 0.75, 0.28];
/// Opacity of a particle disc's interior.
pub const POINT_ALPHA: f32 = 0.9;
/// Opacity of a spring line.
pub const SPRING_ALPHA: f32 = 0.45;
/// sRGB colour and opacity of the ring that marks an attractor's centre.
pub const MARKER_COLOR: [f32; 4] = [0.86, 0.86, 0.92, 0.75];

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
    fn code(self) -> u32 {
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
    /// Disc diameter in pixels of a particle of median mass (see [`View::point_size`]);
    /// `None`: [`auto_point_size`].
    pub point_size: Option<f32>,
    /// Also write `sheet.png`, a contact sheet of a few frames.
    pub sheet: bool,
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

/// Everything one image needs, fixed for a whole render.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub color: ColorMode,
    /// The colour map's [lo, hi] (m/s for speed, metres along `up` for height).
    pub color_range: (f32, f32),
    /// Unit "up" of the height map.
    pub up: Vec3,
    /// Disc diameter in pixels of a particle of mass `mass_ref`; a particle of mass m gets
    /// `point_size * cbrt(m / mass_ref)`, within 0.5x and 3x.
    pub point_size: f32,
    /// The median particle mass.
    pub mass_ref: f32,
    /// The box the plane grids are sized to.
    pub extent: (Vec3, Vec3),
}

impl View {
    /// Resolves `opts` against `scene`, running the preview only when the camera or colour
    /// range needs it.
    pub fn resolve(scene: &Scene, opts: &RenderOptions) -> Result<View> {
        opts.validate()?;
        let up = scene_up(scene);
        let (bmin, bmax) = finite_bounds(scene);
        let needs_preview = opts.camera.is_none()
            || (opts.color == ColorMode::Speed && opts.color_max.is_none())
            || opts.color == ColorMode::Height;
        let envelope = if needs_preview {
            preview(scene, opts.total_steps(scene))
        } else {
            Envelope {
                min: bmin,
                max: bmax,
                points: vec![bmin, bmax],
                speed: 0.0,
                steps: 0,
            }
        };
        let aspect = opts.width as f32 / opts.height as f32;
        let camera = opts
            .camera
            .unwrap_or_else(|| Camera::framing_points(&envelope.points, aspect, up));
        let color_range = match opts.color {
            ColorMode::Speed => (
                0.0,
                opts.color_max.unwrap_or(if envelope.speed > 1e-6 {
                    envelope.speed
                } else {
                    1.0
                }),
            ),
            ColorMode::Height => {
                let (lo, hi) = along(envelope.min, envelope.max, up);
                match opts.color_max {
                    Some(m) => (lo, lo + m),
                    None if hi - lo > 1e-3 => (lo, hi),
                    None => (lo, lo + 1.0),
                }
            }
            ColorMode::Id | ColorMode::Uniform => (0.0, 1.0),
        };
        Ok(View {
            camera,
            width: opts.width,
            height: opts.height,
            color: opts.color,
            color_range,
            up,
            point_size: opts.point_size.unwrap_or_else(|| {
                auto_point_size(scene.particle_count(), opts.width, opts.height)
            }),
            mass_ref: median_mass(scene),
            extent: (envelope.min, envelope.max),
        })
    }

    /// A view of a fixed camera with the defaults for the rest (no preview): for tests and
    /// single images.
    pub fn with_camera(scene: &Scene, camera: Camera, width: u32, height: u32) -> View {
        let (min, max) = finite_bounds(scene);
        View {
            camera,
            width,
            height,
            color: ColorMode::Speed,
            color_range: (0.0, 1.0),
            up: scene_up(scene),
            point_size: auto_point_size(scene.particle_count(), width, height),
            mass_ref: median_mass(scene),
            extent: (min, max),
        }
    }

    pub fn view_proj(&self) -> Mat4 {
        self.camera
            .view_proj(self.width as f32 / self.height as f32)
    }

    /// Disc radius in pixels of a particle of this mass (twin of the shader's
    /// `point_radius`).
    pub fn point_radius(&self, mass: f32) -> f32 {
        let ratio = mass.max(0.0) / self.mass_ref.max(1e-30);
        self.point_size * 0.5 * ratio.powf(1.0 / 3.0).clamp(0.5, 3.0)
    }

    /// Radius in pixels of the ring marking an attractor.
    pub fn marker_radius(&self) -> f32 {
        (self.point_size * 1.25).max(6.0)
    }
}

/// The fixed geometry of a render besides the particles, built once.
pub(crate) struct Geometry {
    /// Spring endpoints as pairs of particle ids.
    pub springs: Vec<[u32; 2]>,
    /// Plane grids as a line list, `[x, y, z, fade]` per vertex.
    pub grid: Vec<[f32; 4]>,
    /// Attractor centres, `[x, y, z, 1]` each.
    pub markers: Vec<[f32; 4]>,
}

impl Geometry {
    pub fn new(scene: &Scene, view: &View) -> Geometry {
        Geometry {
            springs: scene.springs.iter().map(|s| [s.a, s.b]).collect(),
            grid: grid_lines(scene, view),
            markers: scene
                .attractors
                .iter()
                .map(|a| a.center.extend(1.0).to_array())
                .collect(),
        }
    }
}

/// Disc diameter for `n` particles in a `width` x `height` image: 0.15 of the spacing they
/// would have spread evenly over the image, within 2..=14 pixels, scaled with the image
/// height (so 2 px at 720 lines is 4 px at 1440). At 1280 x 720: rain (20000) 2 px, fountain
/// (2008) 3.2 px, cloth (1024) 4.5 px, orbit (5) 14 px.
pub fn auto_point_size(n: usize, width: u32, height: u32) -> f32 {
    let spacing = ((width as f32 * height as f32) / n.max(1) as f32).sqrt();
    let scale = (height as f32 / 720.0).max(0.5);
    (spacing * 0.15).clamp(2.0 * scale, 14.0 * scale)
}

/// The median particle mass (1 for an empty scene).
fn median_mass(scene: &Scene) -> f32 {
    let mut masses: Vec<f32> = scene
        .particles
        .iter()
        .map(|p| p.mass)
        .filter(|m| m.is_finite() && *m > 0.0)
        .collect();
    if masses.is_empty() {
        1.0
    } else {
        quantile(&mut masses, 0.5)
    }
}

/// Minus gravity's direction, or +y in a scene without gravity.
fn scene_up(scene: &Scene) -> Vec3 {
    scene
        .gravity
        .and_then(|g| (-g).try_normalize())
        .unwrap_or(Vec3::Y)
}

fn finite_bounds(scene: &Scene) -> (Vec3, Vec3) {
    let (min, max) = scene.bounds();
    if min.is_finite() && max.is_finite() {
        (min, max)
    } else {
        (Vec3::ZERO, Vec3::ZERO)
    }
}

/// The extent of the box `[min, max]` along the unit vector `dir`.
fn along(min: Vec3, max: Vec3, dir: Vec3) -> (f32, f32) {
    let c = (min + max) * 0.5;
    let h = (max - min) * 0.5;
    let r = h.x * dir.x.abs() + h.y * dir.y.abs() + h.z * dir.z.abs();
    (c.dot(dir) - r, c.dot(dir) + r)
}

/// Where a scene's particles go: the box they stay in and how fast they move.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    /// The bounding box of the initial positions and of every position the preview saw.
    pub min: Vec3,
    pub max: Vec3,
    /// Up to [`PREVIEW_FRAMING_POINTS`] of the positions seen (an even sample plus the
    /// extremes along each axis of every sampled state), for the camera to frame.
    pub points: Vec<Vec3>,
    /// The 99th percentile of the speeds seen, m/s.
    pub speed: f32,
    /// Steps the preview ran.
    pub steps: u64,
}

/// Work (particle-or-spring-entry x stage x step) a preview may spend: about a second or two
/// on one core.
const PREVIEW_BUDGET: f64 = 1.6e8;
/// States sampled during a preview.
const PREVIEW_SAMPLES: u64 = 24;
/// Positions an [`Envelope`] keeps for framing.
pub const PREVIEW_FRAMING_POINTS: usize = 20_000;

/// A quick CPU run of `steps` steps of `scene` to see where its particles go. Particles
/// without springs move independently, so a large scene without springs previews an even
/// sample of them; a scene with springs previews as many of the steps as the budget allows.
/// A preview that goes non-finite stops there (the render itself reports it).
pub fn preview(scene: &Scene, steps: u64) -> Envelope {
    let n = scene.particle_count();
    let stages = scene.integrator.stages() as f64;
    let (bmin, bmax) = finite_bounds(scene);
    let mut envelope = Envelope {
        min: bmin,
        max: bmax,
        points: vec![bmin, bmax],
        speed: 0.0,
        steps: 0,
    };
    if n == 0 {
        return envelope;
    }
    // The positions themselves (the initial ones are the first sample) frame tighter than the
    // box's corners.
    envelope.points.clear();
    let (sub, steps) = if scene.springs.is_empty() {
        let work = n as f64 * stages * steps as f64;
        let stride = (work / PREVIEW_BUDGET).ceil().max(1.0) as usize;
        let sub = if stride > 1 {
            Scene {
                particles: scene.particles.iter().step_by(stride).copied().collect(),
                ..scene.clone()
            }
        } else {
            scene.clone()
        };
        (sub, steps)
    } else {
        let per_step = (n + 2 * scene.springs.len()) as f64 * stages;
        let fit = (PREVIEW_BUDGET / per_step) as u64;
        (scene.clone(), steps.min(fit))
    };
    let mut engine = CpuEngine::new(&sub);
    let m = sub.particle_count();
    let samples = PREVIEW_SAMPLES as usize + 1;
    // Each sample keeps an even subset plus the six particles at the extremes of each axis.
    let keep = m.div_ceil((PREVIEW_FRAMING_POINTS / samples).saturating_sub(6).max(1));
    let mut speeds = Vec::new();
    let mut record = |state: &[Particle], envelope: &mut Envelope| {
        let mut extremes = [(f32::MAX, Vec3::ZERO); 3].map(|x| [x, (f32::MIN, Vec3::ZERO)]);
        for (i, p) in state.iter().enumerate() {
            let pos = Vec3::from(p.position);
            let vel = Vec3::from(p.velocity);
            if !(pos.is_finite() && vel.is_finite()) {
                continue;
            }
            envelope.min = envelope.min.min(pos);
            envelope.max = envelope.max.max(pos);
            for (axis, [lo, hi]) in extremes.iter_mut().enumerate() {
                if pos[axis] < lo.0 {
                    *lo = (pos[axis], pos);
                }
                if pos[axis] > hi.0 {
                    *hi = (pos[axis], pos);
                }
            }
            speeds.push(vel.length());
            if i % keep == 0 {
                envelope.points.push(pos);
            }
        }
        for [lo, hi] in extremes {
            if lo.0 <= hi.0 {
                envelope.points.extend([lo.1, hi.1]);
            }
        }
    };
    record(engine.state(), &mut envelope);
    let mut done = 0;
    for k in 1..=PREVIEW_SAMPLES {
        let until = steps * k / PREVIEW_SAMPLES;
        if until > done {
            if engine.step(until - done).is_err() {
                break;
            }
            done = until;
            record(engine.state(), &mut envelope);
        }
    }
    envelope.steps = done;
    if !speeds.is_empty() {
        envelope.speed = quantile(&mut speeds, 0.99);
    }
    envelope
}

/// The value at quantile `q` in [0, 1] (reorders `values`; not empty).
fn quantile(values: &mut [f32], q: f64) -> f32 {
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    *values.select_nth_unstable_by(i, |a, b| a.total_cmp(b)).1
}

/// The plane grids as a line list, `[x, y, z, fade]` per vertex: for each plane a square of
/// lines on a "nice" spacing around the view's extent, faded toward its edge, fainter the more
/// edge-on the camera sees it (where its lines would crowd into a bright streak), and cut away
/// where it passes behind another plane (on the side no particle can reach).
pub fn grid_lines(scene: &Scene, view: &View) -> Vec<[f32; 4]> {
    let (min, max) = view.extent;
    let centre = (min + max) * 0.5;
    let half = ((max - min).length() * 0.6).max(1.0);
    let spacing = nice_step(2.0 * half / 16.0);
    let lines = (half / spacing).floor() as i32;
    let half = lines as f32 * spacing;
    const SEGMENTS: i32 = 8;
    let mut out = Vec::new();
    for (k, plane) in scene.planes.iter().enumerate() {
        let n = plane.normal.normalize_or_zero();
        if n == Vec3::ZERO {
            continue;
        }
        let c = centre - n * n.dot(centre - plane.point);
        let t1 = n.any_orthonormal_vector();
        // Keep grid lines aligned with the world axes where the plane allows.
        let t1 = [Vec3::X, Vec3::Z, Vec3::Y]
            .into_iter()
            .map(|a| a - n * a.dot(n))
            .find(|a| a.length() > 0.5)
            .map(Vec3::normalize)
            .unwrap_or(t1);
        let t2 = n.cross(t1);
        // Snap the centre to the grid so lines sit on round coordinates.
        let snap = |v: f32| (v / spacing).round() * spacing;
        let c = c + t1 * (snap(c.dot(t1)) - c.dot(t1)) + t2 * (snap(c.dot(t2)) - c.dot(t2));
        let facing = n.dot((view.camera.eye - c).normalize_or_zero()).abs()
            / FRAMING_ELEVATION.to_radians().sin();
        let facing = facing.clamp(0.15, 1.0);
        let fade = |p: Vec3| {
            let r = (p - c).length() / (half * 1.05);
            facing * (1.0 - r * r).clamp(0.0, 1.0)
        };
        for i in -lines..=lines {
            let offset = i as f32 * spacing;
            for (across, along_dir) in [(t1, t2), (t2, t1)] {
                let base = c + across * offset;
                for s in 0..SEGMENTS {
                    let a = base + along_dir * (half * (2.0 * s as f32 / SEGMENTS as f32 - 1.0));
                    let b =
                        base + along_dir * (half * (2.0 * (s + 1) as f32 / SEGMENTS as f32 - 1.0));
                    let Some((a, b)) = clip_to_other_planes(scene, k, a, b) else {
                        continue;
                    };
                    out.push([a.x, a.y, a.z, fade(a)]);
                    out.push([b.x, b.y, b.z, fade(b)]);
                }
            }
        }
    }
    out
}

/// The part of segment ab on the particles' side of every plane but `skip`.
fn clip_to_other_planes(scene: &Scene, skip: usize, a: Vec3, b: Vec3) -> Option<(Vec3, Vec3)> {
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for (k, p) in scene.planes.iter().enumerate() {
        if k == skip {
            continue;
        }
        let da = p.normal.dot(a - p.point);
        let db = p.normal.dot(b - p.point);
        if da < 0.0 && db < 0.0 {
            return None;
        }
        if da < 0.0 || db < 0.0 {
            let t = da / (da - db);
            if da < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    (t1 > t0).then(|| (a.lerp(b, t0), a.lerp(b, t1)))
}

/// 1, 2 or 5 times a power of ten, near `x`.
fn nice_step(x: f32) -> f32 {
    let x = x.max(1e-6);
    let p = 10f32.powf(x.log10().floor());
    let m = x / p;
    p * if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    }
}

/// The colour (sRGB, 0..1) of a particle, twin of `particle_color` in the shader.
fn particle_color(view: &View, n: usize, id: usize, p: &Particle) -> [f32; 3] {
    let unit = |x: f32| {
        let (lo, hi) = view.color_range;
        (x - lo) / (hi - lo).max(1e-12)
    };
    match view.color {
        ColorMode::Speed => colormap(unit(Vec3::from(p.velocity).length())),
        ColorMode::Height => colormap(unit(Vec3::from(p.position).dot(view.up))),
        ColorMode::Id => colormap(id as f32 / (n.max(2) - 1) as f32),
        ColorMode::Uniform => UNIFORM_COLOR,
    }
}

/// Where the colour map starts (twin of the shader's `COLORMAP_FLOOR`).
const COLORMAP_FLOOR: f32 = 0.12;

/// matplotlib's viridis at t = 0, 0.1, ..., 1 (sRGB).
const VIRIDIS: [[f32; 3]; 11] = [
    [0.267004, 0.004874, 0.329415],
    [0.282623, 0.140926, 0.457517],
    [0.253935, 0.265254, 0.529983],
    [0.206756, 0.371758, 0.553117],
    [0.163625, 0.471133, 0.558148],
    [0.127568, 0.566949, 0.550556],
    [0.134692, 0.658636, 0.517649],
    [0.266941, 0.748751, 0.440573],
    [0.477504, 0.821444, 0.318195],
    [0.741388, 0.873449, 0.149561],
    [0.993248, 0.906157, 0.143936],
];

/// The perceptual colour map (viridis from `COLORMAP_FLOOR` up) at t in [0, 1] (clamped; NaN
/// reads as 0).
pub fn colormap(t: f32) -> [f32; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let t = COLORMAP_FLOOR + (1.0 - COLORMAP_FLOOR) * t;
    let s = t * 10.0;
    let i = (s.floor() as usize).min(9);
    let f = s - i as f32;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    [
        a[0] + (b[0] - a[0]) * f,
        a[1] + (b[1] - a[1]) * f,
        a[2] + (b[2] - a[2]) * f,
    ]
}

/// The uniform block of the render shader (twin of `RenderUniforms`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
struct RenderUniforms {
    view_proj: [[f32; 4]; 4],
    up: [f32; 3],
    point_radius: f32,
    viewport: [f32; 2],
    color_lo: f32,
    color_hi: f32,
    uniform_color: [f32; 4],
    grid_color: [f32; 4],
    color_mode: u32,
    particle_count: u32,
    point_alpha: f32,
    spring_alpha: f32,
    marker_color: [f32; 4],
    marker_radius: f32,
    mass_ref: f32,
    pad: [f32; 2],
}

impl RenderUniforms {
    fn new(view: &View, particle_count: u32) -> RenderUniforms {
        RenderUniforms {
            view_proj: view.view_proj().to_cols_array_2d(),
            up: view.up.to_array(),
            point_radius: view.point_size * 0.5,
            viewport: [view.width as f32, view.height as f32],
            color_lo: view.color_range.0,
            color_hi: view.color_range.1,
            uniform_color: [UNIFORM_COLOR[0], UNIFORM_COLOR[1], UNIFORM_COLOR[2], 1.0],
            grid_color: GRID_COLOR,
            color_mode: view.color.code(),
            particle_count,
            point_alpha: POINT_ALPHA,
            spring_alpha: SPRING_ALPHA,
            marker_color: MARKER_COLOR,
            marker_radius: view.marker_radius(),
            mass_ref: view.mass_ref,
            pad: [0.0; 2],
        }
    }
}

/// One image of the GPU engine's current state (waits for the steps submitted so far).
pub fn render_image_gpu(engine: &GpuEngine, scene: &Scene, view: &View) -> Result<RgbaImage> {
    let renderer = gpu::GpuRenderer::new(engine, scene, view)?;
    renderer.frame()
}

/// What a render wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Rendered {
    /// `frame_0000.png`, `frame_0001.png`, ... in order.
    pub frames: Vec<PathBuf>,
    /// `sheet.png` when asked for.
    pub sheet: Option<PathBuf>,
    /// Steps between two frames.
    pub steps_per_frame: u64,
    /// Steps simulated.
    pub steps: u64,
    /// The view used (camera included, to reuse with `--camera`).
    pub view: View,
}

/// Renders `opts.frames` frames of the GPU engine's scene into `out_dir`. Pipelines, target
/// texture and readback buffer are made once; per frame the steps are submitted without
/// waiting, then a render pass reads the particle buffer in place and only the image comes
/// back. Each frame is checked with [`GpuEngine::finish`], so a simulation that goes
/// non-finite stops with that error.
pub fn render_gpu(
    engine: &mut GpuEngine,
    scene: &Scene,
    opts: &RenderOptions,
    out_dir: &Path,
) -> Result<Rendered> {
    let view = View::resolve(scene, opts)?;
    let renderer = gpu::GpuRenderer::new(engine, scene, &view)?;
    let spf = opts.steps_per_frame_for(scene);
    run_frames(opts, out_dir, view, spf, |first| {
        if !first {
            engine.submit_steps(spf);
        }
        let image = renderer.frame()?;
        engine.finish()?;
        Ok(image)
    })
}

/// [`render_gpu`] on the CPU engine, drawing with the CPU splatter.
pub fn render_cpu(
    engine: &mut CpuEngine,
    scene: &Scene,
    opts: &RenderOptions,
    out_dir: &Path,
) -> Result<Rendered> {
    let view = View::resolve(scene, opts)?;
    let spf = opts.steps_per_frame_for(scene);
    let geometry = Geometry::new(scene, &view);
    let v = view.clone();
    run_frames(opts, out_dir, view, spf, |first| {
        if !first {
            engine.step(spf)?;
        }
        Ok(cpu::splat(engine.state(), &geometry, &v))
    })
}

/// `frame_NNNN.png` in `dir`.
pub fn frame_path(dir: &Path, index: u32) -> PathBuf {
    dir.join(format!("frame_{index:04}.png"))
}

/// The frame index of a `frame_NNNN.png` name.
fn frame_index(path: &Path) -> Option<u64> {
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

fn save_png(path: &Path, image: &RgbaImage) -> Result<()> {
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

fn progress_bar(opts: &RenderOptions) -> indicatif::ProgressBar {
    if !opts.progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(opts.frames as u64),
        indicatif::ProgressDrawTarget::stderr(),
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "rendering [{bar:32}] {pos}/{len} frames, {elapsed} elapsed, {eta} left",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// The frame loop shared by both engines: `frame(first)` advances (unless first) and draws;
/// a writer thread encodes the PNGs meanwhile.
fn run_frames(
    opts: &RenderOptions,
    out_dir: &Path,
    view: View,
    steps_per_frame: u64,
    mut frame: impl FnMut(bool) -> Result<RgbaImage>,
) -> Result<Rendered> {
    std::fs::create_dir_all(out_dir).map_err(|e| Error::Write {
        path: out_dir.to_path_buf(),
        reason: e,
    })?;
    // Frames beyond this render's count would be from an older one: remove them so the
    // directory (and `motes sheet`) shows this render only.
    for old in list_frames(out_dir)? {
        if frame_index(&old).is_some_and(|i| i >= opts.frames as u64) {
            std::fs::remove_file(&old).map_err(|e| Error::Write {
                path: old.clone(),
                reason: e,
            })?;
        }
    }
    let bar = progress_bar(opts);
    let (tx, rx) = std::sync::mpsc::sync_channel::<(PathBuf, RgbaImage)>(2);
    let writer = std::thread::spawn(move || -> Result<()> {
        for (path, image) in rx {
            save_png(&path, &image)?;
        }
        Ok(())
    });
    let mut frames = Vec::with_capacity(opts.frames as usize);
    let mut result = Ok(());
    for f in 0..opts.frames {
        match frame(f == 0) {
            Ok(image) => {
                let path = frame_path(out_dir, f);
                if tx.send((path.clone(), image)).is_err() {
                    // The writer stopped on an error; join reports it.
                    break;
                }
                frames.push(path);
                bar.inc(1);
            }
            Err(e) => {
                result = Err(e);
                break;
            }
        }
    }
    drop(tx);
    let written = writer
        .join()
        .unwrap_or_else(|_| Err(Error::Gpu("the PNG writer thread panicked".into())));
    bar.finish_and_clear();
    result?;
    written?;
    let sheet = if opts.sheet {
        let picked = sheet_frames(&frames, SHEET_FRAMES);
        Some(contact_sheet(
            &picked,
            &out_dir.join("sheet.png"),
            SHEET_COLUMNS,
        )?)
    } else {
        None
    };
    Ok(Rendered {
        steps: steps_per_frame * (frames.len().max(1) as u64 - 1),
        frames,
        sheet,
        steps_per_frame,
        view,
    })
}
