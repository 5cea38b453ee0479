//! Offscreen rendering: frames of the asked size and count that decode, particles land where
//! the camera projects them, rows survive the 256-byte copy alignment, and the GPU render and
//! the CPU splatter light the same pixels. GPU tests print `SKIPPED GPU TEST` without an
//! adapter (and fail with `MOTES_REQUIRE_GPU=1`).

mod common;

use std::path::PathBuf;

use glam::Vec3;
use image::RgbaImage;
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::GpuEngine;
use motes::render::{
    contact_sheet, list_frames, parse_size, render_cpu, render_gpu, render_image_cpu,
    render_image_gpu, sheet_from_dir, Camera, ColorMode, RenderOptions, View, BACKGROUND,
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
    let lit_count = lit(image, 24).iter().filter(|l| **l).count();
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
            lit(&image, 24).iter().any(|l| *l),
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
        let image = render_image_cpu(&scene.initial_particles(), &scene, &view);
        check_projection(&image, &view);
    }
}

#[test]
fn gpu_image_lights_projected_points() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let scene = points_scene();
    let engine = GpuEngine::new(&ctx, &scene).unwrap();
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
    let engine = GpuEngine::new(&ctx, &scene).unwrap();
    for (w, h) in [(333, 200), (1, 1), (67, 9)] {
        let view = View::with_camera(&scene, camera(), w, h);
        let image = render_image_gpu(&engine, &scene, &view).unwrap();
        assert_eq!(image.dimensions(), (w, h));
        if w > 100 {
            check_projection(&image, &view);
            // And it matches the CPU splatter row for row.
            let cpu = render_image_cpu(&scene.initial_particles(), &scene, &view);
            assert_lit_agree(&image, &cpu, "333 px wide");
        }
    }
}

fn assert_lit_agree(gpu: &RgbaImage, cpu: &RgbaImage, what: &str) {
    let a = lit(gpu, 24);
    let b = lit(cpu, 24);
    let lit_gpu = a.iter().filter(|l| **l).count();
    let lit_cpu = b.iter().filter(|l| **l).count();
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    let allowed = (lit_gpu.max(lit_cpu) / 50).max(30);
    eprintln!("{what}: gpu {lit_gpu} lit, cpu {lit_cpu} lit, {differ} differ (allowed {allowed})");
    assert!(lit_gpu > 0 && lit_cpu > 0, "{what}: blank image");
    assert!(
        differ <= allowed,
        "{what}: {differ} pixels lit in only one of the GPU ({lit_gpu} lit) and CPU ({lit_cpu} lit) renders, allowed {allowed}"
    );
}

/// The same state drawn by the GPU and by the CPU splatter, with springs, a plane grid and
/// every colour mode.
#[test]
fn gpu_and_cpu_light_the_same_pixels() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let scene = sheet_scene();
    let mut gpu = GpuEngine::new(&ctx, &scene).unwrap();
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
        assert_lit_agree(&g, &c, color.name());
        // Colours agree too where both are lit well inside a disc.
        let mut close = 0;
        let mut total = 0;
        for (pg, pc) in g.pixels().zip(c.pixels()) {
            let d: i32 = (0..3).map(|k| (pg[k] as i32 - pc[k] as i32).abs()).sum();
            total += 1;
            if d <= 12 {
                close += 1;
            }
        }
        assert!(
            close as f64 >= 0.97 * total as f64,
            "{color}: only {close} of {total} pixels within 12 of each other"
        );
    }
}

#[test]
fn cpu_render_writes_frames_and_sheet() {
    let scene = sheet_scene();
    let dir = temp_dir("cpu");
    let mut engine = CpuEngine::new(&scene);
    let rendered = render_cpu(&mut engine, &scene, &small_opts(), &dir).unwrap();
    check_frames(&rendered.frames, 3, (160, 120));
    assert_eq!(engine.steps_done(), 4);
    assert_eq!(rendered.steps, 4);
    let sheet = image::open(rendered.sheet.as_ref().unwrap()).unwrap();
    // Three 160 x 120 tiles in one row with 4 px gutters.
    assert_eq!(
        (sheet.width(), sheet.height()),
        (3 * 160 + 4 * 4, 120 + 2 * 4)
    );
    // A shorter render into the same directory leaves only its own frames.
    let opts = RenderOptions {
        frames: 2,
        sheet: false,
        ..small_opts()
    };
    let rendered = render_cpu(&mut CpuEngine::new(&scene), &scene, &opts, &dir).unwrap();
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
    let mut engine = GpuEngine::new(&ctx, &scene).unwrap();
    let opts = RenderOptions {
        width: 333,
        height: 100,
        ..small_opts()
    };
    let rendered = render_gpu(&mut engine, &scene, &opts, &dir).unwrap();
    check_frames(&rendered.frames, 3, (333, 100));
    assert_eq!(engine.steps_done(), 4);
    assert!(rendered.sheet.is_some());
    // The last frame is the engine's final state, as the CPU splatter draws it.
    let last = image::open(&rendered.frames[2]).unwrap().to_rgba8();
    let cpu = render_image_cpu(&engine.particles().unwrap(), &scene, &rendered.view);
    assert_lit_agree(&last, &cpu, "last frame");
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
    let mut engine = GpuEngine::new(&ctx, &scene).unwrap();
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
    // Eight frames, four columns, two rows.
    assert_eq!(image.dimensions(), (4 * 64 + 5 * 4, 2 * 48 + 3 * 4));
    // First tile is frame 0 and the last tile frame 10.
    assert_eq!(image.get_pixel(4 + 32, 4 + 24).0[0], 0);
    assert_eq!(image.get_pixel(4 + 3 * 68 + 32, 4 + 52 + 24).0[0], 200);
    let two = contact_sheet(&frames[..2], &dir.join("two.png"), 4).unwrap();
    let two = image::open(two).unwrap();
    assert_eq!((two.width(), two.height()), (2 * 64 + 3 * 4, 48 + 2 * 4));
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
    let mut engine = CpuEngine::new(&scene);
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
