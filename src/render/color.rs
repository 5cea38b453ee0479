//! Colours and opacities of everything drawn, and the colour map (twins of the shader's).

use glam::Vec3;

use super::{ColorMode, View};
use crate::layout::Particle;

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

/// The colour (sRGB, 0..1) of a particle, twin of `particle_color` in the shader.
pub(super) fn particle_color(view: &View, n: usize, id: usize, p: &Particle) -> [f32; 3] {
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
