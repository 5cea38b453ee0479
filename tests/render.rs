//! Offscreen rendering: frames of the asked size and count that decode, particles land where
//! the camera projects them, rows survive the 256-byte copy alignment, and the GPU render and
//! the CPU splatter light the same pixels in the same colours: discs, spring lines and plane
//! grid lines each alone (they rasterise differently) and all together. The comparators are
//! tested too: a colour-rotated or one-pixel-shifted image must fail them. GPU tests print
//! `SKIPPED GPU TEST` without an adapter (and fail with `MOTES_REQUIRE_GPU=1`).

mod common;

use std::path::PathBuf;

use glam::Vec3;
use image::RgbaImage;
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::GpuEngine;
use motes::plan::lower;
use motes::render::{
    captions_for, contact_sheet, draw_sheet, list_frames, parse_size, render_cpu, render_gpu,
    render_image_cpu, render_image_gpu, sheet_frames, sheet_from_dir, Camera, Captions, ColorMode,
    Layers, RenderOptions, View, BACKGROUND, GUTTER, POINT_ALPHA,
};
use motes::scene::{ParticleInit, Plane, Spring};
use motes::{Engine, Scene};

/// A few particles at known points, no forces (so they stay put), seen from a fixed camera.
fn known_points() -> Vec<Vec3> {
    vec![
        Vec3::ZERO,
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(-1.0, 0.5, -1.0),
        Vec3::new(1.2, -0.6, 0.4),
    ]
}

fn points_scene() -> Scene {
    Scene::builder()
        .dt(0.01)
        .steps(4)
        .particles(
            known_points()
                .into_iter()
                .map(|p| ParticleInit::new(p, 1.0)),
        )
        .build()
        .expect("valid scene")
}

fn camera() -> Camera {
    Camera {
        eye: Vec3::new(3.0, 2.0, 4.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_degrees: 45.0,
    }
}

/// A 6 x 6 sheet with structural springs over a floor, falling: points, springs and a grid.
fn sheet_scene() -> Scene {
    let n = 6u32;
    let mut b = Scene::builder()
        .dt(0.002)
        .steps(10)
        .gravity(Vec3::new(0.0, -9.81, 0.0))
        .plane(Plane::new(Vec3::new(0.0, -0.5, 0.0), Vec3::Y));
    for j in 0..n {
        for i in 0..n {
            let p = Vec3::new(i as f32 * 0.3 - 0.75, 0.3, j as f32 * 0.3 - 0.75);
            let init = ParticleInit::new(p, 0.01);
            b = b.particle(if j == 0 { init.pinned() } else { init });
        }
    }
    for j in 0..n {
        for i in 0..n {
            let id = j * n + i;
            if i + 1 < n {
                b = b.spring(Spring::new(id, id + 1, 50.0, 0.01));
            }
            if j + 1 < n {
                b = b.spring(Spring::new(id, id + n, 50.0, 0.01));
            }
        }
    }
    b.build().expect("valid scene")
}

/// An 8 x 8 sheet with structural and shear springs, particles of seven masses (discs of
/// several sizes), over a floor and beside a tilted wall (two grids, each cut away where it
/// passes behind the other): every part of an image, several ways.
fn parts_scene() -> Scene {
    let n = 8u32;
    let mut b = Scene::builder()
        .dt(0.002)
        .steps(10)
        .gravity(Vec3::new(0.0, -9.81, 0.0))
        .plane(Plane::new(Vec3::new(0.0, -0.5, 0.0), Vec3::Y))
        .plane(Plane::new(
            Vec3::new(1.1, 0.0, 0.0),
            Vec3::new(-1.0, 0.4, 0.2),
        ));
    let step = 1.5 / (n - 1) as f32;
    for j in 0..n {
        for i in 0..n {
            let lift = 0.04 * ((i * 7 + j * 3) % 5) as f32;
            let p = Vec3::new(i as f32 * step - 0.75, 0.3 + lift, j as f32 * step - 0.75);
            let init = ParticleInit::new(p, 0.01 * (1 + (i * 13 + j * 5) % 7) as f32);
            b = b.particle(if j == 0 { init.pinned() } else { init });
        }
    }
    for j in 0..n {
        for i in 0..n {
            let id = j * n + i;
            if i + 1 < n {
                b = b.spring(Spring::new(id, id + 1, 50.0, 0.01));
            }
            if j + 1 < n {
                b = b.spring(Spring::new(id, id + n, 50.0, 0.01));
            }
            if i + 1 < n && j + 1 < n {
                b = b.spring(Spring::new(id, id + n + 1, 50.0, 0.01));
            }
        }
    }
    b.build().expect("valid scene")
}

/// Cameras for the part-by-part comparisons: the default three-quarter framing of the scene's
/// box; a low one close to the floor, where the grid's lines crowd toward the horizon and the
/// springs cross at grazing angles; and one among the particles, so that springs pass behind
/// it and are clipped at the near plane.
fn part_cameras() -> [Camera; 3] {
    let framed = Camera::framing(
        Vec3::new(-1.0, -0.5, -1.0),
        Vec3::new(1.0, 0.5, 1.0),
        4.0 / 3.0,
    );
    let low = Camera {
        eye: Vec3::new(-1.6, -0.2, 2.0),
        target: Vec3::new(0.2, -0.1, 0.0),
        up: Vec3::Y,
        fov_y_degrees: 50.0,
    };
    let inside = Camera {
        eye: Vec3::new(0.05, 0.33, 0.1),
        target: Vec3::new(-0.3, 0.1, -1.0),
        up: Vec3::Y,
        fov_y_degrees: 60.0,
    };
    [framed, low, inside]
}

fn background() -> [u8; 3] {
    BACKGROUND
}

/// How far a pixel is from the background (sum of channel differences).
fn ink(image: &RgbaImage, x: u32, y: u32) -> u32 {
    let p = image.get_pixel(x, y).0;
    let bg = background();
    (0..3)
        .map(|c| (p[c] as i32 - bg[c] as i32).unsigned_abs())
        .sum()
}

fn lit(image: &RgbaImage, threshold: u32) -> Vec<bool> {
    let mut out = Vec::with_capacity((image.width() * image.height()) as usize);
    for y in 0..image.height() {
        for x in 0..image.width() {
            out.push(ink(image, x, y) > threshold);
        }
    }
    out
}

/// The known points land where `Camera::project` says; a pixel far from all of them is
/// exactly the background.
fn check_projection(image: &RgbaImage, view: &View) {
    let (w, h) = (view.width, view.height);
    assert_eq!(image.dimensions(), (w, h));
    let mut projected = Vec::new();
    for p in known_points() {
        let (x, y) = view
            .camera
            .project(p, w, h)
            .expect("in front of the camera");
        assert!(
            x >= 0.0 && y >= 0.0 && x < w as f32 && y < h as f32,
            "{p} projects outside the image"
        );
        let (px, py) = (x as u32, y as u32);
        assert!(
            ink(image, px, py) > 60,
            "{w}x{h}: pixel ({px}, {py}) where {p} projects is not lit: {:?}",
            image.get_pixel(px, py)
        );
        projected.push((x, y));
    }
    // The pixel farthest from every projected point.
    let mut far = (0, 0, 0.0f32);
    for y in 0..h {
        for x in 0..w {
            let d = projected
                .iter()
                .map(|(px, py)| (px - x as f32 - 0.5).hypot(py - y as f32 - 0.5))
                .fold(f32::MAX, f32::min);
            if d > far.2 {
                far = (x, y, d);
            }
        }
    }
    assert!(
        far.2 > 3.0 * view.point_size,
        "no pixel far from every point"
    );
    let bg = background();
    assert_eq!(
        image.get_pixel(far.0, far.1).0,
        [bg[0], bg[1], bg[2], 255],
        "pixel ({}, {}), {} px from every particle, is not background",
        far.0,
        far.1,
        far.2
    );
    // Lit pixels are few and near the points: nothing smeared across the image.
    let lit_count = lit(image, LIT).iter().filter(|l| **l).count();
    let disc = std::f32::consts::PI * (view.point_size * 0.5 + 1.0).powi(2);
    assert!(
        lit_count as f32 <= projected.len() as f32 * disc,
        "{lit_count} lit pixels for {} discs of {disc} px",
        projected.len()
    );
    assert!(lit_count >= projected.len(), "only {lit_count} lit pixels");
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("motes-render-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn small_opts() -> RenderOptions {
    RenderOptions {
        frames: 3,
        steps_per_frame: Some(2),
        width: 160,
        height: 120,
        sheet: true,
        progress: false,
        ..Default::default()
    }
}

fn check_frames(frames: &[PathBuf], count: usize, size: (u32, u32)) {
    assert_eq!(frames.len(), count);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.file_name().unwrap(), format!("frame_{i:04}.png").as_str());
        let image = image::open(f).expect("a decodable PNG").to_rgba8();
        assert_eq!(image.dimensions(), size, "{}", f.display());
        assert!(
            lit(&image, LIT).iter().any(|l| *l),
            "{} is blank",
            f.display()
        );
    }
}

#[test]
fn cpu_image_lights_projected_points() {
    let scene = points_scene();
    for (w, h) in [(160, 120), (333, 200)] {
        let view = View::with_camera(&scene, camera(), w, h);
        let image = render_image_cpu(&lower(&scene).particles, &scene, &view);
        check_projection(&image, &view);
    }
}

#[test]
fn gpu_image_lights_projected_points() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let scene = points_scene();
    let engine = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
    let view = View::with_camera(&scene, camera(), 160, 120);
    check_projection(&render_image_gpu(&engine, &scene, &view).unwrap(), &view);
}

/// 333 px is 1332 bytes a row, padded to 1536 in the copy: a wrong pitch would shear the
/// image and move every point off its pixel.
#[test]
fn gpu_image_with_unaligned_rows() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    assert_ne!((333 * 4) % wgpu::COPY_BYTES_PER_ROW_ALIGNMENT, 0);
    let scene = points_scene();
    let engine = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
    for (w, h) in [(333, 200), (1, 1), (67, 9)] {
        let view = View::with_camera(&scene, camera(), w, h);
        let image = render_image_gpu(&engine, &scene, &view).unwrap();
        assert_eq!(image.dimensions(), (w, h));
        if w > 100 {
            check_projection(&image, &view);
            // And it matches the CPU splatter row for row.
            let cpu = render_image_cpu(&lower(&scene).particles, &scene, &view);
            assert_agree(&image, &cpu, DISCS, "333 px wide");
        }
    }
}

/// A pixel is lit when its channels differ from the background by more than this in sum.
const LIT: u32 = 24;

/// How many pixels may be lit in only one of the GPU and CPU images, for a part drawn alone
/// (or for everything at once): a fraction of the lit pixels, at least a few.
#[derive(Clone, Copy, Debug)]
struct Allowance {
    what: &'static str,
    fraction: f64,
    at_least: usize,
}

impl Allowance {
    fn pixels(&self, lit: usize) -> usize {
        ((lit as f64 * self.fraction).ceil() as usize).max(self.at_least)
    }
}

// Measured on llvmpipe (LLVM 15) through GL and through Vulkan (lavapipe), which light the
// same pixels in every image of this file: the largest share of pixels lit in only one of the
// GPU and CPU images, over the scenes, cameras, sizes and colour modes below, was
//   discs      0.21% (3 of 1463 lit; 3 of 412 = 0.73% in the small image of the inside camera)
//   springs    0.04% (1 of 2689; most images 0)
//   grid       0.48% (25 of 5167)
//   everything 0.33% (26 of 7822)
// Each allowance is about twice that share (0.1% for springs), and never fewer pixels than
// twice the most seen in a small image (6 for discs, 2 for springs; 6 for the grid and for
// everything, where the share is larger anyway). Such pixels are faint ones whose ink is at LIT give or take one unit of 8-bit blend rounding (a disc's
// anti-aliased rim; the grid where its faded lines crowd toward the horizon), and now and then
// one whose centre lies within float rounding of a quad's edge, where the GPU's corners and the
// CPU's, equal to a few ulps, fall either side.
const DISCS: Allowance = Allowance {
    what: "discs",
    fraction: 0.004,
    at_least: 6,
};
const SPRINGS: Allowance = Allowance {
    what: "springs",
    fraction: 0.001,
    at_least: 2,
};
const GRID: Allowance = Allowance {
    what: "grid",
    fraction: 0.01,
    at_least: 6,
};
const EVERYTHING: Allowance = Allowance {
    what: "everything",
    fraction: 0.007,
    at_least: 6,
};

/// Two pixels lit in both images have the same colour when their channels differ by at most
/// this in sum. Measured: 99% of the pixels lit in both are within 3 in every image here (7 in
/// the worst view tried while choosing, ten faint grid lines crossing at the horizon, each
/// rounded by a unit), and all within 5 except where a line's coverage differs as above. 12
/// leaves room for a unit of rounding per channel per layer of three overlapping layers, and
/// stays below what rotating the channels does to the faintest lit pixel (a grid pixel at
/// LIT changes by about 15; discs and springs by far more).
const SAME_COLOR: i32 = 12;
/// The share of the pixels lit in both that must have the same colour.
const SAME_COLOR_SHARE: f64 = 0.99;

/// How a GPU image and a CPU image of the same state compare.
#[derive(Clone, Debug)]
struct Agreement {
    lit_gpu: usize,
    lit_cpu: usize,
    /// Pixels lit in only one of the two.
    only_one: usize,
    /// Pixels lit in both.
    both: usize,
    /// Pixels lit in both whose colours are within SAME_COLOR.
    same_color: usize,
    /// The largest colour difference among the pixels lit in both.
    worst_color: i32,
    /// The colour difference that 99% of the pixels lit in both are within.
    color_p99: i32,
}

fn agreement(gpu: &RgbaImage, cpu: &RgbaImage) -> Agreement {
    assert_eq!(gpu.dimensions(), cpu.dimensions());
    let mut a = Agreement {
        lit_gpu: 0,
        lit_cpu: 0,
        only_one: 0,
        both: 0,
        same_color: 0,
        worst_color: 0,
        color_p99: 0,
    };
    // Colour differences (sums over three channels) of the pixels lit in both, counted.
    let mut histogram = vec![0usize; 3 * 255 + 1];
    for (y, row) in gpu.rows().enumerate() {
        for (x, pg) in row.enumerate() {
            let (g, c) = (
                ink(gpu, x as u32, y as u32) > LIT,
                ink(cpu, x as u32, y as u32) > LIT,
            );
            a.lit_gpu += g as usize;
            a.lit_cpu += c as usize;
            a.only_one += (g != c) as usize;
            if g && c {
                let pc = cpu.get_pixel(x as u32, y as u32);
                let d: i32 = (0..3).map(|k| (pg[k] as i32 - pc[k] as i32).abs()).sum();
                a.both += 1;
                a.same_color += (d <= SAME_COLOR) as usize;
                a.worst_color = a.worst_color.max(d);
                histogram[d as usize] += 1;
            }
        }
    }
    let mut seen = 0;
    for (d, count) in histogram.iter().enumerate() {
        seen += count;
        if seen as f64 >= 0.99 * a.both as f64 {
            a.color_p99 = d as i32;
            break;
        }
    }
    a
}

impl Agreement {
    /// The lit comparator: few pixels lit in only one image.
    fn lit_check(&self, allowance: Allowance) -> Result<(), String> {
        let allowed = allowance.pixels(self.lit_gpu.max(self.lit_cpu));
        if self.lit_gpu == 0 || self.lit_cpu == 0 {
            return Err(format!(
                "a blank image: GPU {} lit, CPU {} lit",
                self.lit_gpu, self.lit_cpu
            ));
        }
        if self.only_one > allowed {
            return Err(format!(
                "{} pixels lit in only one of the GPU ({} lit) and CPU ({} lit) renders, allowed {allowed} for {}",
                self.only_one, self.lit_gpu, self.lit_cpu, allowance.what
            ));
        }
        Ok(())
    }

    /// The colour comparator: the pixels lit in both images have the same colour.
    fn color_check(&self) -> Result<(), String> {
        if self.both == 0 {
            return Err("no pixel lit in both images".into());
        }
        if (self.same_color as f64) < SAME_COLOR_SHARE * self.both as f64 {
            return Err(format!(
                "only {} of the {} pixels lit in both images are within {SAME_COLOR} of each other (worst {})",
                self.same_color, self.both, self.worst_color
            ));
        }
        Ok(())
    }
}

/// The GPU and CPU images light the same pixels, in the same colours.
fn assert_agree(gpu: &RgbaImage, cpu: &RgbaImage, allowance: Allowance, what: &str) {
    let a = agreement(gpu, cpu);
    let share = |n: usize, of: usize| 100.0 * n as f64 / of.max(1) as f64;
    eprintln!(
        "{what}: GPU {} lit, CPU {} lit, {} in only one ({:.3}%, allowed {}); {} lit in both, {:.2}% within {SAME_COLOR} (99% within {}, worst {})",
        a.lit_gpu,
        a.lit_cpu,
        a.only_one,
        share(a.only_one, a.lit_gpu.max(a.lit_cpu)),
        allowance.pixels(a.lit_gpu.max(a.lit_cpu)),
        a.both,
        share(a.same_color, a.both),
        a.color_p99,
        a.worst_color
    );
    if let Err(e) = a.lit_check(allowance).and_then(|_| a.color_check()) {
        panic!("{what}: {e}");
    }
}

/// `image` with its channels rotated (R <- G <- B <- R).
fn rotate_channels(image: &RgbaImage) -> RgbaImage {
    let mut out = image.clone();
    for p in out.pixels_mut() {
        p.0 = [p[1], p[2], p[0], p[3]];
    }
    out
}

/// `image` moved by (dx, dy) pixels, background coming in at the edge.
fn shift(image: &RgbaImage, dx: i64, dy: i64) -> RgbaImage {
    let bg = background();
    let mut out = RgbaImage::from_pixel(
        image.width(),
        image.height(),
        image::Rgba([bg[0], bg[1], bg[2], 255]),
    );
    for (x, y, p) in image.enumerate_pixels() {
        let (tx, ty) = (x as i64 + dx, y as i64 + dy);
        if tx >= 0 && ty >= 0 && tx < image.width() as i64 && ty < image.height() as i64 {
            out.put_pixel(tx as u32, ty as u32, *p);
        }
    }
    out
}

/// The comparators reject `image` with its colours rotated (colour check) and moved by one
/// pixel either way (lit check) when compared with `reference`.
fn assert_comparators_reject(image: &RgbaImage, reference: &RgbaImage, allowance: Allowance) {
    let rotated = agreement(&rotate_channels(image), reference);
    assert!(
        rotated.color_check().is_err(),
        "{}: rotated colours pass the colour check: {rotated:?}",
        allowance.what
    );
    for (dx, dy) in [(1, 0), (0, 1), (-1, 0), (0, -1)] {
        let moved = agreement(&shift(image, dx, dy), reference);
        assert!(
            moved.lit_check(allowance).is_err(),
            "{}: an image moved by ({dx}, {dy}) passes the lit check: {moved:?}",
            allowance.what
        );
    }
}

/// Each part alone (and all together): the parts scene after a few steps from both cameras at
/// two sizes, one odd, drawn by the GPU and by the CPU splatter.
fn compare_part(layers: Layers, allowance: Allowance) {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let scene = parts_scene();
    let mut gpu = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
    gpu.step(10).unwrap();
    let state = gpu.particles().unwrap();
    for (c, camera) in part_cameras().into_iter().enumerate() {
        for (w, h) in [(320, 240), (333, 211)] {
            let mut view = View::with_camera(&scene, camera, w, h);
            if c == 2 {
                let vp = view.view_proj();
                let depth = |id: u32| (vp * Vec3::from(state[id as usize].position).extend(1.0)).z;
                assert!(
                    scene
                        .springs
                        .iter()
                        .any(|s| (depth(s.a) < 0.0) != (depth(s.b) < 0.0)),
                    "the inside camera clips no spring at the near plane"
                );
            }
            view.layers = layers;
            view.extent = (Vec3::new(-1.0, -0.5, -1.0), Vec3::new(1.0, 0.5, 1.0));
            let g = render_image_gpu(&gpu, &scene, &view).unwrap();
            let cpu = render_image_cpu(&state, &scene, &view);
            let what = format!("{} camera {c} {w}x{h}", allowance.what);
            assert_agree(&g, &cpu, allowance, &what);
            assert_comparators_reject(&g, &cpu, allowance);
        }
    }
}

#[test]
fn gpu_and_cpu_agree_on_discs() {
    compare_part(
        Layers {
            particles: true,
            ..Layers::NONE
        },
        DISCS,
    );
}

#[test]
fn gpu_and_cpu_agree_on_spring_lines() {
    compare_part(
        Layers {
            springs: true,
            ..Layers::NONE
        },
        SPRINGS,
    );
}

#[test]
fn gpu_and_cpu_agree_on_grid_lines() {
    compare_part(
        Layers {
            grid: true,
            ..Layers::NONE
        },
        GRID,
    );
}

#[test]
fn gpu_and_cpu_agree_on_everything() {
    compare_part(Layers::ALL, EVERYTHING);
}

/// The comparators can fail: against the CPU image of each part itself, which they accept, a
/// colour-rotated copy fails the colour check and a copy moved by one pixel the lit check.
#[test]
fn comparators_reject_rotated_colours_and_moved_images() {
    let scene = parts_scene();
    let state = lower(&scene).particles;
    for (layers, allowance) in [
        (
            Layers {
                particles: true,
                ..Layers::NONE
            },
            DISCS,
        ),
        (
            Layers {
                springs: true,
                ..Layers::NONE
            },
            SPRINGS,
        ),
        (
            Layers {
                grid: true,
                ..Layers::NONE
            },
            GRID,
        ),
        (Layers::ALL, EVERYTHING),
    ] {
        for camera in part_cameras() {
            let mut view = View::with_camera(&scene, camera, 320, 240);
            view.layers = layers;
            view.extent = (Vec3::new(-1.0, -0.5, -1.0), Vec3::new(1.0, 0.5, 1.0));
            let image = render_image_cpu(&state, &scene, &view);
            let same = agreement(&image, &image);
            assert!(same.lit_check(allowance).is_ok() && same.color_check().is_ok());
            assert_eq!((same.only_one, same.same_color), (0, same.both));
            assert_comparators_reject(&image, &image, allowance);
        }
    }
}

/// The same state drawn by the GPU and by the CPU splatter, with springs, a plane grid and
/// every colour mode (each colour mode colours the discs and springs differently).
#[test]
fn gpu_and_cpu_light_the_same_pixels() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let scene = sheet_scene();
    let mut gpu = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
    gpu.step(10).unwrap();
    let state = gpu.particles().unwrap();
    let mut cam = Camera::framing(
        Vec3::new(-1.0, -0.5, -1.0),
        Vec3::new(1.0, 0.5, 1.0),
        4.0 / 3.0,
    );
    cam.fov_y_degrees = 40.0;
    for color in [
        ColorMode::Speed,
        ColorMode::Height,
        ColorMode::Id,
        ColorMode::Uniform,
    ] {
        let mut view = View::with_camera(&scene, cam, 200, 150);
        view.color = color;
        view.color_range = if color == ColorMode::Height {
            (-0.5, 0.5)
        } else {
            (0.0, 1.0)
        };
        view.extent = (Vec3::new(-1.0, -0.5, -1.0), Vec3::new(1.0, 0.5, 1.0));
        let g = render_image_gpu(&gpu, &scene, &view).unwrap();
        let c = render_image_cpu(&state, &scene, &view);
        assert_agree(&g, &c, EVERYTHING, color.name());
        assert_comparators_reject(&g, &c, EVERYTHING);
    }
}

#[test]
fn cpu_render_writes_frames_and_sheet() {
    let scene = sheet_scene();
    let dir = temp_dir("cpu");
    let mut engine = CpuEngine::new(&lower(&scene));
    let rendered = render_cpu(&mut engine, &scene, &small_opts(), &dir).unwrap();
    check_frames(&rendered.frames, 3, (160, 120));
    assert_eq!(engine.steps_done(), 4);
    assert_eq!(rendered.steps, 4);
    let sheet = image::open(rendered.sheet.as_ref().unwrap())
        .unwrap()
        .to_rgba8();
    // Three 160 x 120 tiles in one row, captioned from the render.toml the render wrote:
    // each frame's step and time, the colour map's range in m/s.
    let record = motes::render::RenderRecord::read(&dir).unwrap().unwrap();
    assert_eq!(
        (record.steps_per_frame, record.dt, record.color.as_str()),
        (2, 0.002, "speed")
    );
    assert_eq!(
        record.color_range,
        [rendered.view.color_range.0, rendered.view.color_range.1]
    );
    let captions = record.captions(&rendered.frames);
    assert_eq!(captions.tiles[2], "frame 2 · step 4 · t = 0.008 s");
    assert_eq!(captions.color_bar.as_ref().unwrap().label, "speed (m/s)");
    let (drawn, layout) = draw_sheet(&rendered.frames, 4, &captions).unwrap();
    assert!(drawn == sheet, "sheet.png is not the captioned sheet");
    assert_eq!(layout.tiles.len(), 3);
    assert!(layout.tiles.iter().all(|t| (t.w, t.h) == (160, 120)));
    // A shorter render into the same directory leaves only its own frames.
    let opts = RenderOptions {
        frames: 2,
        sheet: false,
        ..small_opts()
    };
    let rendered = render_cpu(&mut CpuEngine::new(&lower(&scene)), &scene, &opts, &dir).unwrap();
    assert_eq!(list_frames(&dir).unwrap(), rendered.frames);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn gpu_render_writes_frames_and_sheet() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let scene = sheet_scene();
    let dir = temp_dir("gpu");
    let mut engine = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
    let opts = RenderOptions {
        width: 333,
        height: 100,
        gif: true,
        apng: true,
        ..small_opts()
    };
    let rendered = render_gpu(&mut engine, &scene, &opts, &dir).unwrap();
    check_frames(&rendered.frames, 3, (333, 100));
    assert_eq!(engine.steps_done(), 4);
    assert!(rendered.sheet.is_some());
    // The animations of the GPU's frames, decoded by the `image` crate: three frames each,
    // the APNG's the PNG frames themselves (Pillow checks the CPU render's, above).
    use image::AnimationDecoder;
    let open = |p: &PathBuf| std::io::BufReader::new(std::fs::File::open(p).unwrap());
    let gif = image::codecs::gif::GifDecoder::new(open(rendered.gif.as_ref().unwrap())).unwrap();
    assert_eq!(gif.into_frames().count(), 3);
    let apng = image::codecs::png::PngDecoder::new(open(rendered.apng.as_ref().unwrap()))
        .unwrap()
        .apng()
        .unwrap();
    let frames: Vec<RgbaImage> = apng
        .into_frames()
        .map(|f| f.unwrap().into_buffer())
        .collect();
    assert_eq!(frames.len(), 3);
    for (f, png) in frames.iter().zip(&rendered.frames) {
        assert!(
            *f == image::open(png).unwrap().to_rgba8(),
            "{}",
            png.display()
        );
    }
    // The last frame is the engine's final state, as the CPU splatter draws it.
    let last = image::open(&rendered.frames[2]).unwrap().to_rgba8();
    let cpu = render_image_cpu(&engine.particles().unwrap(), &scene, &rendered.view);
    assert_agree(&last, &cpu, EVERYTHING, "last frame");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn gpu_render_reports_a_non_finite_simulation() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    // A spring far too stiff for its dt blows up within a few steps.
    let scene = Scene::builder()
        .dt(0.1)
        .steps(200)
        .particle(ParticleInit::new(Vec3::ZERO, 0.001))
        .particle(ParticleInit::new(Vec3::new(1.0, 0.0, 0.0), 0.001))
        .spring(Spring::new(0, 1, 1e6, 0.0).with_rest_length(0.5))
        .build()
        .unwrap();
    let dir = temp_dir("nonfinite");
    let mut engine = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
    let opts = RenderOptions {
        frames: 5,
        steps_per_frame: Some(50),
        camera: Some(camera()),
        color_max: Some(1.0),
        ..small_opts()
    };
    let err = render_gpu(&mut engine, &scene, &opts, &dir).unwrap_err();
    assert!(
        matches!(err, motes::Error::NonFinite { .. }),
        "expected a non-finite error, got {err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sheet_of_a_directory() {
    let dir = temp_dir("sheet");
    std::fs::create_dir_all(&dir).unwrap();
    let mut frames = Vec::new();
    for i in 0..11u32 {
        let path = dir.join(format!("frame_{i:04}.png"));
        RgbaImage::from_pixel(64, 48, image::Rgba([i as u8 * 20, 0, 0, 255]))
            .save(&path)
            .unwrap();
        frames.push(path);
    }
    std::fs::write(dir.join("notes.png.txt"), "not a frame").unwrap();
    let sheet = sheet_from_dir(&dir).unwrap();
    let image = image::open(&sheet).unwrap().to_rgba8();
    // Eight frames, four columns, two rows, captioned by frame number (no render.toml here):
    // the PNG is the sheet `draw_sheet` lays out.
    let picked = sheet_frames(&list_frames(&dir).unwrap(), 8);
    let captions = captions_for(&dir, &picked).unwrap();
    assert_eq!(captions.tiles[0], "frame 0");
    assert_eq!(captions.tiles[7], "frame 10");
    let (drawn, layout) = draw_sheet(&picked, 4, &captions).unwrap();
    assert!(drawn == image, "sheet.png is not the drawn sheet");
    assert_eq!(layout.tiles.len(), 8);
    let g = GUTTER as i64;
    assert_eq!(
        (layout.tiles[0].x, layout.tiles[0].w, layout.tiles[0].h),
        (g, 64, 48)
    );
    assert_eq!(layout.tiles[3].x, g + 3 * (64 + g));
    assert_eq!(layout.tiles[4].x, g);
    assert!(layout.tiles[4].y >= layout.tiles[0].y + 48 + g);
    // First tile is frame 0 and the last tile frame 10.
    let centre =
        |t: motes::figure::Rect| image.get_pixel((t.x + 32) as u32, (t.y + 24) as u32).0[0];
    assert_eq!(centre(layout.tiles[0]), 0);
    assert_eq!(centre(layout.tiles[7]), 200);
    let two = contact_sheet(&frames[..2], &dir.join("two.png"), 4, &Captions::default()).unwrap();
    let two = image::open(two).unwrap().to_rgba8();
    let (_, two_layout) = draw_sheet(&frames[..2], 4, &Captions::default()).unwrap();
    assert_eq!(two_layout.tiles.len(), 2);
    assert_eq!(two_layout.tiles[1].y, two_layout.tiles[0].y);
    assert!(two.width() >= 2 * 64 + 3 * 4);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(sheet_from_dir(&dir).is_err());
}

#[test]
fn camera_and_size_parse() {
    let cam: Camera = "eye=1,2,3; target=0,0.5,0; fov=30".parse().unwrap();
    assert_eq!(cam.eye, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(cam.target, Vec3::new(0.0, 0.5, 0.0));
    assert_eq!(cam.up, Vec3::Y);
    assert_eq!(cam.fov_y_degrees, 30.0);
    let again: Camera = cam.to_string().parse().unwrap();
    assert_eq!(again, cam);
    for (bad, names) in [
        ("eye=1,2;target=0,0,0", "eye=1,2"),
        ("eye=1,2,3", "target"),
        ("eye=1,2,3;target=0,0,0;fov=200", "fov=200"),
        ("eye=1,2,3;target=0,0,0;zoom=2", "zoom"),
        ("eye=1,2,x;target=0,0,0", "eye=1,2,x"),
        ("eye=0,0,0;target=0,0,0", "differ"),
        ("eye", "key=value"),
    ] {
        let err = bad.parse::<Camera>().unwrap_err().to_string();
        assert!(err.contains("--camera"), "{bad}: {err}");
        assert!(
            err.contains(names),
            "{bad}: `{err}` does not name `{names}`"
        );
    }
    assert_eq!(parse_size("333x200").unwrap(), (333, 200));
    for bad in ["333", "0x10", "10x", "axb", "99999x10"] {
        let err = parse_size(bad).unwrap_err().to_string();
        assert!(err.contains("--size"), "{bad}: {err}");
    }
}

#[test]
fn default_framing_sees_the_whole_motion() {
    // A particle thrown sideways far beyond its initial box: the default camera frames its
    // whole flight, not just the starting point.
    let scene = Scene::builder()
        .dt(0.01)
        .steps(100)
        .gravity(Vec3::new(0.0, -9.81, 0.0))
        .particle(ParticleInit::new(Vec3::ZERO, 1.0).with_velocity(Vec3::new(5.0, 5.0, 0.0)))
        .particle(ParticleInit::new(Vec3::new(0.1, 0.0, 0.0), 1.0))
        .build()
        .unwrap();
    let opts = RenderOptions {
        frames: 11,
        width: 160,
        height: 90,
        progress: false,
        ..Default::default()
    };
    let view = View::resolve(&scene, &opts).unwrap();
    assert_eq!(opts.steps_per_frame_for(&scene), 10);
    let mut engine = CpuEngine::new(&lower(&scene));
    for _ in 0..=10 {
        let p = Vec3::from(engine.state()[0].position);
        let (x, y) = view.camera.project(p, 160, 90).unwrap();
        assert!(
            (0.0..160.0).contains(&x) && (0.0..90.0).contains(&y),
            "{p} leaves the frame at ({x}, {y})"
        );
        engine.step(10).unwrap();
    }
    // The colour range covers the speeds of the run (5 sqrt 2 up to about 10 m/s).
    assert!(
        (6.0..12.0).contains(&view.color_range.1),
        "{:?}",
        view.color_range
    );
}

/// `motes render --gif --apng`: Pillow (an independent decoder) finds one animation frame per
/// PNG frame in each, looping forever, each shown for the same delay; every APNG frame is its
/// PNG frame bit for bit; and each GIF frame, quantised to its own 256 colours, keeps the
/// colour map readable: on the pixels of a PNG frame that lie on the map (a disc's interior,
/// viridis at [`POINT_ALPHA`] over the background), the GIF pixel reads back as a point of the
/// map within [`GIF_MAP_SLACK`] of the PNG's. The same render with the two animations forced to
/// disagree (frame 4 of the GIF against frame 1 of the PNGs) fails that check.
#[test]
fn animations_hold_every_frame_and_keep_the_colour_map() {
    let scene = sheet_scene();
    let dir = temp_dir("animation");
    let opts = RenderOptions {
        frames: 5,
        steps_per_frame: Some(3),
        width: 240,
        height: 160,
        sheet: false,
        gif: true,
        apng: true,
        point_size: Some(12.0),
        ..small_opts()
    };
    let rendered = render_cpu(&mut CpuEngine::new(&lower(&scene)), &scene, &opts, &dir).unwrap();
    check_frames(&rendered.frames, 5, (240, 120 + 40));
    let (gif, apng) = (
        rendered.gif.clone().unwrap(),
        rendered.apng.clone().unwrap(),
    );
    assert_eq!(
        (gif.file_name().unwrap(), apng.file_name().unwrap()),
        ("animation.gif".as_ref(), "animation.apng".as_ref())
    );
    // 3 steps of 2 ms a frame is 167 frames a second of simulated time: held at 50, 20 ms.
    assert_eq!(rendered.fps, 50.0);
    let script = "import sys, os\n\
                  from PIL import Image, ImageSequence\n\
                  d = sys.argv[1]\n\
                  for name in ('animation.gif', 'animation.apng'):\n\
                  \x20   im = Image.open(os.path.join(d, name))\n\
                  \x20   print(name, im.format, im.n_frames, im.info.get('loop'), ' '.join(str(round(f.info['duration'])) for f in ImageSequence.Iterator(im)))\n\
                  \x20   for i, f in enumerate(ImageSequence.Iterator(Image.open(os.path.join(d, name)))):\n\
                  \x20       rgb = f.convert('RGB').tobytes()\n\
                  \x20       if name.endswith('apng'):\n\
                  \x20           print(i, rgb == Image.open(os.path.join(d, 'frame_%04d.png' % i)).convert('RGB').tobytes())\n\
                  \x20       else:\n\
                  \x20           open(os.path.join(d, 'gif_%d.rgb' % i), 'wb').write(rgb)\n";
    let Some(text) = common::readers::python(&["PIL"], script, &[&dir]) else {
        let _ = std::fs::remove_dir_all(&dir);
        return;
    };
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines,
        [
            "animation.gif GIF 5 0 20 20 20 20 20",
            "animation.apng PNG 5 0 20 20 20 20 20",
            "0 True",
            "1 True",
            "2 True",
            "3 True",
            "4 True"
        ]
    );
    let gif_frames: Vec<Vec<u8>> = (0..5)
        .map(|i| std::fs::read(dir.join(format!("gif_{i}.rgb"))).unwrap())
        .collect();
    let png_frames: Vec<RgbaImage> = rendered
        .frames
        .iter()
        .map(|f| image::open(f).unwrap().to_rgba8())
        .collect();
    let mut checked = 0;
    for (i, (png, gif)) in png_frames.iter().zip(&gif_frames).enumerate() {
        let (on_map, worst) = map_readback(png, gif);
        eprintln!("frame {i}: {on_map} pixels on the map, the worst reads {worst:.4} away");
        assert!(
            worst <= GIF_MAP_SLACK,
            "frame {i}: a map colour reads back {worst:.4} of the map away"
        );
        checked += on_map;
    }
    assert!(checked > 500, "only {checked} pixels on the colour map");
    // The check can fail: frame 4's GIF against frame 1's PNG.
    let (_, worst) = map_readback(&png_frames[1], &gif_frames[4]);
    eprintln!("frame 4's GIF against frame 1: {worst:.4}");
    assert!(worst > GIF_MAP_SLACK, "{worst}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// How far a GIF colour may read back along the map from its PNG colour, as a fraction of the
/// map: 1/32, a colour bar read to 3%.
const GIF_MAP_SLACK: f64 = 1.0 / 32.0;

/// The colour map as a disc's interior draws it (viridis at [`POINT_ALPHA`] over the
/// background, 8-bit), sampled at 1,024 points.
fn map_samples() -> Vec<[f64; 3]> {
    let bg = background();
    (0..1024)
        .map(|k| {
            let c = motes::render::colormap(k as f32 / 1023.0);
            let a = POINT_ALPHA as f64;
            [0, 1, 2].map(|j| a * c[j] as f64 * 255.0 + (1.0 - a) * bg[j] as f64)
        })
        .collect()
}

/// The nearest map sample to `rgb` and its distance (largest channel difference, levels).
fn nearest_on_map(map: &[[f64; 3]], rgb: [f64; 3]) -> (usize, f64) {
    map.iter()
        .enumerate()
        .map(|(k, m)| {
            let d = (0..3).map(|j| (m[j] - rgb[j]).abs()).fold(0.0, f64::max);
            (k, d)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap()
}

/// The PNG pixels within 2 levels of the map (`png`), and the largest distance along the
/// map, as a fraction of it, between where each reads and where the GIF's pixel (`gif`, RGB
/// bytes) reads.
fn map_readback(png: &RgbaImage, gif: &[u8]) -> (usize, f64) {
    let map = map_samples();
    let mut on_map = 0;
    let mut worst: f64 = 0.0;
    for (k, p) in png.pixels().enumerate() {
        let rgb = [0, 1, 2].map(|j| p.0[j] as f64);
        let (t, d) = nearest_on_map(&map, rgb);
        if d > 2.0 {
            continue;
        }
        on_map += 1;
        let g = [0, 1, 2].map(|j| gif[3 * k + j] as f64);
        let (tg, _) = nearest_on_map(&map, g);
        worst = worst.max((t as f64 - tg as f64).abs() / 1023.0);
    }
    (on_map, worst)
}
