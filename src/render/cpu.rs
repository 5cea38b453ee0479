//! The CPU splatter: the render shader's drawing done on the CPU, for `--backend cpu` and
//! machines without an adapter. Same projection, colours, disc shape, opacities and draw order
//! (grid, markers, springs, particles), blending in 8-bit sRGB like an `Rgba8Unorm` target.
//! Lines are the GPU's line quads, rasterised as the GPU rasterises triangles (corners snapped
//! to 1/256 pixel, pixel centres inside, top-left rule), so the two agree by construction on
//! every backend rather than imitating one backend's line rule.

use glam::{Vec2, Vec3, Vec4};
use image::RgbaImage;

use super::camera::project_clip;
use super::color::particle_color;
use super::geometry::Geometry;
use super::{View, BACKGROUND};
use super::{GRID_COLOR, LINE_WIDTH, MARKER_COLOR, POINT_ALPHA, SPRING_ALPHA};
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

/// `a` to `b` at t, as the shader writes it: `a (1 - t) + b t` (exact at both ends).
fn mix_ink(a: Ink, b: Ink, t: f32) -> Ink {
    let c = |i: usize| a.0[i] * (1.0 - t) + b.0[i] * t;
    ([c(0), c(1), c(2)], a.1 * (1.0 - t) + b.1 * t)
}

/// Sub-pixel precision of the rasteriser imitated: vertex positions snap to 1/256 pixel before
/// the coverage test (llvmpipe and lavapipe use 8 bits, as most GPUs do).
const SUBPIXEL: f32 = 256.0;

/// The quad of one line, built as the shader's `line_vertex` builds it, formula for formula.
struct LineQuad {
    /// Corners in pixels, in the shader's order: a-, a+, b+, b- (a, b: the clipped ends; -, +:
    /// the side of the segment). Its two triangles are (a-, a+, b+) and (a-, b+, b-).
    corners: [Vec2; 4],
    /// The clipped ends in pixels.
    a: Vec2,
    b: Vec2,
    /// 1 / w at the clipped ends.
    inv_w: [f32; 2],
    /// Colour and opacity at the clipped ends.
    ink: [Ink; 2],
}

impl LineQuad {
    /// The quad of the segment from clip-space `a` to `b` in a `width` x `height` image:
    /// clipped to the depth range 0 <= z <= w in clip space, projected to pixels, each end
    /// offset by half of [`LINE_WIDTH`] along the screen-space normal. `None` where the shader
    /// culls: wholly outside the depth range, or of zero (or non-finite) length on screen.
    fn new(a: Vec4, b: Vec4, ink_a: Ink, ink_b: Ink, width: f32, height: f32) -> Option<Self> {
        // z >= 0, then w - z >= 0: f(t) = f(a) + t (f(b) - f(a)).
        let (mut t0, mut t1) = (0.0f32, 1.0f32);
        for (fa, fb) in [(a.z, b.z), (a.w - a.z, b.w - b.z)] {
            if fa < 0.0 && fb < 0.0 {
                return None;
            }
            if fa < 0.0 {
                t0 = t0.max(fa / (fa - fb));
            } else if fb < 0.0 {
                t1 = t1.min(fa / (fa - fb));
            }
        }
        // Culls unless t1 > t0 (so also for NaN), as the shader's `!(t1 > t0)` does.
        if t1.partial_cmp(&t0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let ca = a * (1.0 - t0) + b * t0;
        let cb = a * (1.0 - t1) + b * t1;
        if !(ca.w > 0.0 && cb.w > 0.0) {
            return None;
        }
        let to_px = |c: Vec4| {
            Vec2::new(
                (c.x / c.w + 1.0) * 0.5 * width,
                (1.0 - c.y / c.w) * 0.5 * height,
            )
        };
        let (pa, pb) = (to_px(ca), to_px(cb));
        let d = pb - pa;
        let len = (d.x * d.x + d.y * d.y).sqrt();
        if !(len > 0.0 && len < 3.0e38) {
            return None;
        }
        let normal = Vec2::new(-d.y, d.x) * (0.5 * LINE_WIDTH / len);
        Some(LineQuad {
            corners: [pa - normal, pa + normal, pb + normal, pb - normal],
            a: pa,
            b: pb,
            inv_w: [ca.w.recip(), cb.w.recip()],
            ink: [mix_ink(ink_a, ink_b, t0), mix_ink(ink_a, ink_b, t1)],
        })
    }

    /// The colour and opacity at pixel centre `p`: perspective-correct along the segment, as
    /// the GPU interpolates the corners' outputs (across the quad they vary along it only).
    fn ink_at(&self, p: Vec2) -> Ink {
        let d = self.b - self.a;
        let s = ((p - self.a).dot(d) / d.length_squared()).clamp(0.0, 1.0);
        let [inv_wa, inv_wb] = self.inv_w;
        let t = s * inv_wb / ((1.0 - s) * inv_wa + s * inv_wb);
        mix_ink(self.ink[0], self.ink[1], t)
    }
}

/// A triangle in snapped sub-pixel coordinates, wound so that its inside is where every edge
/// function is positive.
struct Triangle {
    v: [[i64; 2]; 3],
}

impl Triangle {
    /// `None` for a triangle of zero area (the GPU draws nothing of it).
    fn new(v: [[i64; 2]; 3]) -> Option<Triangle> {
        let area = edge(v[0], v[1], v[2]);
        match area.cmp(&0) {
            std::cmp::Ordering::Equal => None,
            std::cmp::Ordering::Greater => Some(Triangle { v }),
            std::cmp::Ordering::Less => Some(Triangle {
                v: [v[0], v[2], v[1]],
            }),
        }
    }

    /// Whether the point `p` (sub-pixel units) is covered: strictly inside, or on a top or left
    /// edge, so that a pixel centre on the edge two triangles share is drawn once. (Top-left is
    /// the convention of D3D and of Vulkan implementations; GL leaves it to the driver. A centre
    /// exactly on an outer edge of a line quad is rare; llvmpipe through GL and through Vulkan
    /// give the same counts of differing pixels in `tests/render.rs`.)
    fn covers(&self, p: [i64; 2]) -> bool {
        (0..3).all(|k| {
            let (a, b) = (self.v[k], self.v[(k + 1) % 3]);
            let e = edge(a, b, p);
            // x right, y down, inside to the left of a -> b in these coordinates: a left edge
            // goes up (its inside is to its right on screen), a top edge goes right.
            let top_left = b[1] < a[1] || (b[1] == a[1] && b[0] > a[0]);
            e > 0 || (e == 0 && top_left)
        })
    }
}

/// Twice the signed area of (a, b, p): positive when p is on the inside of edge a -> b of a
/// positively wound triangle. Exact (i128) for any snapped coordinates.
fn edge(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i128 {
    let d = |u: i64, v: i64| u as i128 - v as i128;
    d(b[0], a[0]) * d(p[1], a[1]) - d(b[1], a[1]) * d(p[0], a[0])
}

/// A line between two clip-space points, colour and opacity interpolated along it, drawn as the
/// GPU draws it: the quad of [`LineQuad::new`], its corners snapped to the sub-pixel grid, its
/// two triangles each filling the pixels whose centres they cover (top-left rule).
fn line(canvas: &mut Canvas, a: Vec4, b: Vec4, ink_a: Ink, ink_b: Ink) {
    let (w, h) = (canvas.width, canvas.height);
    let Some(quad) = LineQuad::new(a, b, ink_a, ink_b, w as f32, h as f32) else {
        return;
    };
    // Clamped (2^42 pixels away) so that differences and products stay exact in i64 and
    // i128; a corner that far off screen is beyond any rasteriser's range anyway.
    const FAR: i64 = 1 << 50;
    let snap = |v: f32| ((v * SUBPIXEL).round_ties_even() as i64).clamp(-FAR, FAR);
    let q = quad.corners.map(|c| [snap(c.x), snap(c.y)]);
    let triangles: Vec<Triangle> = [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        .into_iter()
        .filter_map(Triangle::new)
        .collect();
    if triangles.is_empty() {
        return;
    }
    let unit = SUBPIXEL as i64;
    let half = unit / 2;
    // Pixel j's centre is at j * unit + half.
    let (ymin, ymax) = q.iter().fold((i64::MAX, i64::MIN), |(lo, hi), c| {
        (lo.min(c[1]), hi.max(c[1]))
    });
    let first_row = (ymin - half).div_euclid(unit).max(0);
    let last_row = (ymax - half).div_euclid(unit).min(h as i64 - 1);
    for row in first_row..=last_row {
        let yc = row * unit + half;
        // Where the row's centre line crosses the quad's outline, widened by a pixel each way
        // (the exact test below decides).
        let (mut xmin, mut xmax) = (f64::MAX, f64::MIN);
        for k in 0..4 {
            let (p, r) = (q[k], q[(k + 1) % 4]);
            let (py, ry) = (p[1] - yc, r[1] - yc);
            if (py > 0 && ry > 0) || (py < 0 && ry < 0) {
                continue;
            }
            if py == ry {
                xmin = xmin.min(p[0].min(r[0]) as f64);
                xmax = xmax.max(p[0].max(r[0]) as f64);
            } else {
                let x = p[0] as f64 + (r[0] - p[0]) as f64 * (-py as f64) / (ry - py) as f64;
                xmin = xmin.min(x);
                xmax = xmax.max(x);
            }
        }
        if xmin > xmax {
            continue;
        }
        let unit_f = unit as f64;
        let first = (((xmin - half as f64) / unit_f).floor() - 1.0).max(0.0) as i64;
        let last = (((xmax - half as f64) / unit_f).ceil() + 1.0).min(w as f64 - 1.0) as i64;
        for col in first..=last {
            let centre = [col * unit + half, yc];
            let hits = triangles.iter().filter(|t| t.covers(centre)).count();
            if hits == 0 {
                continue;
            }
            let (rgb, alpha) = quad.ink_at(Vec2::new(col as f32 + 0.5, row as f32 + 0.5));
            for _ in 0..hits {
                canvas.blend(col, row, rgb, alpha);
            }
        }
    }
}
