//! The [`View`] a render resolves its options into, and the CPU [`preview`] that finds the
//! scene's motion envelope for the default camera and colour range.

use glam::{Mat4, Vec3};

use super::{Camera, ColorMode, RenderOptions};
use crate::engine::cpu::CpuEngine;
use crate::engine::Engine;
use crate::error::Result;
use crate::layout::Particle;
use crate::scene::Scene;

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
    /// What is drawn (everything, unless a test looks at one part alone).
    pub layers: Layers,
}

/// The parts of an image, each drawn by its own pipeline and rasterised its own way (discs
/// and markers as screen-aligned squares, lines as thin quads): all on by default; tests turn
/// parts off to compare one at a time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layers {
    /// The planes' grid lines.
    pub grid: bool,
    /// The rings at attractor centres.
    pub markers: bool,
    /// One line per spring.
    pub springs: bool,
    /// The particles' discs.
    pub particles: bool,
}

impl Layers {
    pub const ALL: Layers = Layers {
        grid: true,
        markers: true,
        springs: true,
        particles: true,
    };
    pub const NONE: Layers = Layers {
        grid: false,
        markers: false,
        springs: false,
        particles: false,
    };
}

impl Default for Layers {
    fn default() -> Self {
        Layers::ALL
    }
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
                interaction_point_size(scene, &camera, opts.height).unwrap_or_else(|| {
                    auto_point_size(scene.particle_count(), opts.width, opts.height)
                })
            }),
            mass_ref: median_mass(scene),
            extent: (envelope.min, envelope.max),
            layers: Layers::ALL,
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
            layers: Layers::ALL,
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

/// Disc diameter for `n` particles in a `width` x `height` image: 0.15 of the spacing they
/// would have spread evenly over the image, within 2..=14 pixels, scaled with the image
/// height (so 2 px at 720 lines is 4 px at 1440). At 1280 x 720: rain (20000) 2 px, fountain
/// (2008) 3.2 px, cloth (1024) 4.5 px, orbit (5) 14 px.
pub fn auto_point_size(n: usize, width: u32, height: u32) -> f32 {
    let spacing = ((width as f32 * height as f32) / n.max(1) as f32).sqrt();
    let scale = (height as f32 / 720.0).max(0.5);
    (spacing * 0.15).clamp(2.0 * scale, 14.0 * scale)
}

/// The size a particle of `[interaction]` has in the world: the sphere's diameter for
/// `soft_sphere` (its range), and for `sph` the side of the cube of fluid a particle of median
/// mass stands for, (m / rho0)^(1/3) (the kernel's support is wider than the particle).
pub fn interaction_diameter(scene: &Scene) -> Option<f32> {
    let i = scene.interaction?;
    Some(match i.law {
        crate::scene::InteractionLaw::SoftSphere { .. } => i.range,
        crate::scene::InteractionLaw::Sph { rest_density, .. } => {
            (median_mass(scene) / rest_density).cbrt()
        }
        crate::scene::InteractionLaw::Wcsph(w) => (median_mass(scene) / w.rest_density).cbrt(),
    })
}

/// The disc diameter in pixels that draws a scene's particles at their interaction size
/// ([`interaction_diameter`]) at the camera's target distance: d / (2 D tan(fov / 2)) of the
/// image height. Particles nearer or farther than the target are drawn at that same size.
/// `None` for a scene without `[interaction]`.
pub fn interaction_point_size(scene: &Scene, camera: &Camera, height: u32) -> Option<f32> {
    let d = interaction_diameter(scene)?;
    let distance = (camera.eye - camera.target).length();
    let half_fov = (camera.fov_y_degrees.to_radians() * 0.5).tan();
    let px = d / (2.0 * distance * half_fov) * height as f32;
    (px.is_finite() && px > 0.0).then(|| px.clamp(1.0, 64.0))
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
    let stages = scene.integrator.evaluations() as f64;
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
    let mut engine = CpuEngine::new(&crate::plan::lower(&sub));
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
