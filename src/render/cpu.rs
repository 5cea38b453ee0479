//! The CPU splatter: the render shader's drawing done on the CPU, for `--backend cpu` and
//! machines without an adapter. Same projection, colours, disc shape, opacities and draw order
//! (grid, markers, springs, particles); lines are one-pixel-wide rectangles (the rasterisation
//! of Vulkan's strict lines, which lavapipe and most GPUs use), blending is in 8-bit sRGB like
//! an `Rgba8Unorm` target.

use glam::{Vec3, Vec4};
use image::RgbaImage;

use super::{particle_color, project_clip, Geometry, View, BACKGROUND};
use super::{GRID_COLOR, MARKER_COLOR, POINT_ALPHA, SPRING_ALPHA};
use crate::layout::Particle;
use crate::scene::Scene;

/// One image of `particles` (the scene's current state) as [`render_gpu`](super::render_gpu)
/// would draw it.
pub fn render_image_cpu(particles: &[Particle], scene: &Scene, view: &View) -> RgbaImage {
    splat(particles, &Geometry::new(scene, view), view)
}

struct Canvas {
    width: u32,
    height: u32,
    rgb: Vec<[u8; 3]>,
}

impl Canvas {
    /// `src` over the pixel with opacity `alpha`, rounded to 8 bits like a unorm target.
    fn blend(&mut self, x: i64, y: i64, src: [f32; 3], alpha: f32) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 || alpha <= 0.0 {
            return;
        }
        let px = &mut self.rgb[(y as u64 * self.width as u64 + x as u64) as usize];
        // Source colour and alpha are quantised to 8 bits first, as an 8-bit blender does.
        let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round();
        let a = q(alpha) / 255.0;
        for c in 0..3 {
            let dst = px[c] as f32;
            let v = q(src[c]) * a + dst * (1.0 - a);
            px[c] = v.round().clamp(0.0, 255.0) as u8;
        }
    }
}

pub(super) fn splat(particles: &[Particle], geometry: &Geometry, view: &View) -> RgbaImage {
    let (w, h) = (view.width, view.height);
    let mut canvas = Canvas {
        width: w,
        height: h,
        rgb: vec![BACKGROUND; w as usize * h as usize],
    };
    let vp = view.view_proj();
    let n = particles.len();
    let grid_rgb = [GRID_COLOR[0], GRID_COLOR[1], GRID_COLOR[2]];
    let layers = view.layers;
    let grid: &[[f32; 4]] = if layers.grid { &geometry.grid } else { &[] };
    for pair in grid.chunks_exact(2) {
        let a = Vec4::from(pair[0]);
        let b = Vec4::from(pair[1]);
        line(
            &mut canvas,
            vp * a.truncate().extend(1.0),
            vp * b.truncate().extend(1.0),
            (grid_rgb, GRID_COLOR[3] * a.w),
            (grid_rgb, GRID_COLOR[3] * b.w),
        );
    }
    let marker_rgb = [MARKER_COLOR[0], MARKER_COLOR[1], MARKER_COLOR[2]];
    let mr = view.marker_radius();
    let markers: &[[f32; 4]] = if layers.markers {
        &geometry.markers
    } else {
        &[]
    };
    for m in markers {
        let Some((cx, cy)) = project_clip(vp * Vec4::from(*m), w as f32, h as f32) else {
            continue;
        };
        disc(&mut canvas, cx, cy, mr + 2.0, |d, _| {
            let ring = (1.25 - (d - mr).abs()).clamp(0.0, 1.0);
            let dot = (1.5 - d).clamp(0.0, 1.0);
            (marker_rgb, MARKER_COLOR[3] * ring.max(dot))
        });
    }
    let colors: Vec<[f32; 3]> = particles
        .iter()
        .enumerate()
        .map(|(id, p)| particle_color(view, n, id, p))
        .collect();
    let springs: &[[u32; 2]] = if layers.springs {
        &geometry.springs
    } else {
        &[]
    };
    for &[a, b] in springs {
        let (a, b) = (a as usize, b as usize);
        if a >= n || b >= n {
            continue;
        }
        let pa = Vec3::from(particles[a].position);
        let pb = Vec3::from(particles[b].position);
        if !(pa.is_finite() && pb.is_finite()) {
            continue;
        }
        line(
            &mut canvas,
            vp * pa.extend(1.0),
            vp * pb.extend(1.0),
            (colors[a], SPRING_ALPHA),
            (colors[b], SPRING_ALPHA),
        );
    }
    let discs = if layers.particles { particles } else { &[] };
    for (p, color) in discs.iter().zip(&colors) {
        let r = view.point_radius(p.mass);
        let rr = r.max(0.5);
        let pos = Vec3::from(p.position);
        if !pos.is_finite() {
            continue;
        }
        let Some((cx, cy)) = project_clip(vp * pos.extend(1.0), w as f32, h as f32) else {
            continue;
        };
        disc(&mut canvas, cx, cy, r + 1.0, |d, d2| {
            let coverage = (r + 0.5 - d).clamp(0.0, 1.0);
            let shade = 1.0 - 0.3 * (d2 / (rr * rr)).min(1.0);
            (
                [color[0] * shade, color[1] * shade, color[2] * shade],
                POINT_ALPHA * coverage,
            )
        });
    }
    let mut image = RgbaImage::new(w, h);
    for (dst, src) in image.pixels_mut().zip(&canvas.rgb) {
        *dst = image::Rgba([src[0], src[1], src[2], 255]);
    }
    image
}

type Ink = ([f32; 3], f32);

/// Blends `ink(d, d^2)` into every pixel whose centre lies in the square of half-size `reach`
/// around (cx, cy) (the GPU's quad), `d` being the centre's distance from (cx, cy).
fn disc(canvas: &mut Canvas, cx: f32, cy: f32, reach: f32, ink: impl Fn(f32, f32) -> Ink) {
    let (w, h) = (canvas.width as f32, canvas.height as f32);
    let x0 = (cx - reach).floor().max(0.0) as i64;
    let x1 = (cx + reach).ceil().min(w) as i64;
    let y0 = (cy - reach).floor().max(0.0) as i64;
    let y1 = (cy + reach).ceil().min(h) as i64;
    for y in y0..y1 {
        for x in x0..x1 {
            let dx = x as f32 + 0.5 - cx;
            let dy = y as f32 + 0.5 - cy;
            if dx.abs() > reach || dy.abs() > reach {
                continue;
            }
            let d2 = dx * dx + dy * dy;
            let (rgb, alpha) = ink(d2.sqrt(), d2);
            canvas.blend(x, y, rgb, alpha);
        }
    }
}

fn mix_ink(a: Ink, b: Ink, t: f32) -> Ink {
    let c = |i: usize| a.0[i] + (b.0[i] - a.0[i]) * t;
    ([c(0), c(1), c(2)], a.1 + (b.1 - a.1) * t)
}

/// A one-pixel-wide line between two clip-space points, clipped to the depth range [0, w] like
/// the GPU's clipper, colour and opacity interpolated along it.
fn line(canvas: &mut Canvas, a: Vec4, b: Vec4, ink_a: Ink, ink_b: Ink) {
    // Clip against z >= 0 and z <= w: f(t) = f(a) + t (f(b) - f(a)) >= 0.
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for (fa, fb) in [(a.z, b.z), (a.w - a.z, b.w - b.z)] {
        if fa < 0.0 && fb < 0.0 {
            return;
        }
        if fa < 0.0 {
            t0 = t0.max(fa / (fa - fb));
        } else if fb < 0.0 {
            t1 = t1.min(fa / (fa - fb));
        }
    }
    if t1 <= t0 {
        return;
    }
    let (clip_a, clip_b) = (a.lerp(b, t0), a.lerp(b, t1));
    let (ink_a, ink_b) = (mix_ink(ink_a, ink_b, t0), mix_ink(ink_a, ink_b, t1));
    let (w, h) = (canvas.width as f32, canvas.height as f32);
    let to_px = |c: Vec4| ((c.x / c.w + 1.0) * 0.5 * w, (1.0 - c.y / c.w) * 0.5 * h);
    if clip_a.w <= 0.0 || clip_b.w <= 0.0 {
        return;
    }
    let (inv_wa, inv_wb) = (clip_a.w.recip(), clip_b.w.recip());
    let (x0, y0) = to_px(clip_a);
    let (x1, y1) = to_px(clip_b);
    let (dx, dy) = (x1 - x0, y1 - y0);
    if !(dx.is_finite() && dy.is_finite()) {
        return;
    }
    let len = dx.hypot(dy);
    if len == 0.0 {
        return;
    }
    // Rasterised like the GPU's (strict) lines: a rectangle one pixel wide centred on the
    // segment, ends square at the endpoints; a pixel is drawn when its centre is inside.
    // Walk the major axis one pixel centre at a time and fill the minor-axis interval there.
    let x_major = dx.abs() >= dy.abs();
    // Swap to (major, minor) coordinates.
    let (a0, b0, da, db, limit_a, limit_b) = if x_major {
        (x0, y0, dx, dy, w, h)
    } else {
        (y0, x0, dy, dx, h, w)
    };
    let (ua, ub) = (da / len, db / len);
    // The rectangle's corners along the major axis bound the centres to visit.
    let reach_a = 0.5 * ub.abs();
    let lo = (a0.min(a0 + da) - reach_a - 0.5).ceil().max(0.0);
    let hi = (a0.max(a0 + da) + reach_a - 0.5).floor().min(limit_a - 1.0);
    let mut i = lo;
    while i <= hi {
        let ca = i + 0.5 - a0;
        // Minor offsets q (from b0) with 0 <= ca ua + q ub <= len and |q ua - ca ub| <= 1/2;
        // |ua| >= 1/sqrt 2, so the second always bounds q.
        let mid = ca * ub / ua;
        let half = 0.5 / ua.abs();
        let (mut q0, mut q1) = (mid - half, mid + half);
        if ub != 0.0 {
            let (e0, e1) = ((-ca * ua) / ub, (len - ca * ua) / ub);
            q0 = q0.max(e0.min(e1));
            q1 = q1.min(e0.max(e1));
        } else if !(0.0..=len).contains(&(ca * ua)) {
            i += 1.0;
            continue;
        }
        // Half-open, [q0, q1): a centre exactly on the far edge is left out (the top-left rule).
        let first = (b0 + q0 - 0.5).ceil().max(0.0);
        let last = ((b0 + q1 - 0.5).ceil() - 1.0).min(limit_b - 1.0);
        let mut j = first;
        while j <= last {
            let cb = j + 0.5 - b0;
            let t = ((ca * ua + cb * ub) / len).clamp(0.0, 1.0);
            // Perspective-correct, like the GPU's interpolation of vertex outputs.
            let t = t * inv_wb / ((1.0 - t) * inv_wa + t * inv_wb);
            let (rgb, alpha) = mix_ink(ink_a, ink_b, t);
            let (x, y) = if x_major { (i, j) } else { (j, i) };
            canvas.blend(x as i64, y as i64, rgb, alpha);
            j += 1.0;
        }
        i += 1.0;
    }
}
