//! The fixed geometry of a render besides the particles: spring pairs, plane grid lines and
//! attractor markers.

use glam::Vec3;

use super::{View, FRAMING_ELEVATION};
use crate::scene::Scene;

/// Width in pixels of spring and plane grid lines. Both renderers draw a line as a quad this
/// wide around the projected segment, ends cut square at the endpoints (no caps, so the
/// segments of a grid line join without overlapping); a pixel is drawn when its centre is
/// inside. One pixel reads as a thin line at every image size and lights about one pixel per
/// pixel of length, like the one-pixel lines it replaces.
pub const LINE_WIDTH: f32 = 1.0;

/// The fixed geometry of a render besides the particles, built once.
pub(crate) struct Geometry {
    /// Spring endpoints as pairs of particle ids.
    pub springs: Vec<[u32; 2]>,
    /// Plane grids as a line list, `[x, y, z, fade]` per vertex: vertices 2k and 2k + 1 are
    /// the ends of segment k (one quad instance on the GPU).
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
