//! The frame loop of `motes render` on either engine.

use std::path::{Path, PathBuf};

use image::RgbaImage;

use super::files::{frame_index, frame_path, list_frames, save_png};
use super::geometry::Geometry;
use super::{animation, contact_sheet, cpu, gpu, sheet_frames, RenderOptions, View};
use super::{RenderRecord, SHEET_COLUMNS, SHEET_FRAMES};
use crate::engine::cpu::CpuEngine;
use crate::engine::gpu::GpuEngine;
use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::scene::Scene;

/// What a render wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Rendered {
    /// `frame_0000.png`, `frame_0001.png`, ... in order.
    pub frames: Vec<PathBuf>,
    /// `sheet.png` when asked for.
    pub sheet: Option<PathBuf>,
    /// `animation.gif` when asked for.
    pub gif: Option<PathBuf>,
    /// `animation.apng` when asked for.
    pub apng: Option<PathBuf>,
    /// The animations' frames a second (whole hundredths of a second a frame).
    pub fps: f64,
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
    let adapter = crate::engine::machine_label(&engine.backend());
    run_frames(
        opts,
        out_dir,
        view,
        spf,
        decimal(scene.dt),
        adapter,
        |first| {
            if !first {
                engine.submit_steps(spf)?;
            }
            let image = renderer.frame(engine)?;
            engine.finish()?;
            Ok(image)
        },
    )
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
    let adapter = crate::engine::machine_label(&engine.backend());
    run_frames(
        opts,
        out_dir,
        view,
        spf,
        decimal(scene.dt),
        adapter,
        |first| {
            if !first {
                engine.step(spf)?;
            }
            Ok(cpu::splat(engine.state(), &geometry, &v))
        },
    )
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
/// a writer thread encodes the PNGs, and the animations asked for, meanwhile.
fn run_frames(
    opts: &RenderOptions,
    out_dir: &Path,
    view: View,
    steps_per_frame: u64,
    dt: f64,
    adapter: String,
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
    let fps = animation::playback_fps(opts.fps, steps_per_frame as f64 * dt);
    let delay = animation::frame_delay_ms(fps);
    let (aopts, adir, count) = (opts.clone(), out_dir.to_path_buf(), opts.frames);
    let writer = std::thread::spawn(move || -> Result<()> {
        animation::with_animations(&aopts, &adir, count, delay, |add| {
            for (path, image) in rx {
                save_png(&path, &image)?;
                add(&image)?;
            }
            Ok(())
        })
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
    let record = RenderRecord {
        scene: opts.scene_name.clone(),
        adapter,
        date: crate::figure::today(),
        dt,
        steps_per_frame,
        color: view.color.name().to_string(),
        color_range: [view.color_range.0, view.color_range.1],
    };
    record.write(out_dir)?;
    let sheet = if opts.sheet {
        let picked = sheet_frames(&frames, SHEET_FRAMES);
        Some(contact_sheet(
            &picked,
            &out_dir.join("sheet.png"),
            SHEET_COLUMNS,
            &record.captions(&picked),
        )?)
    } else {
        None
    };
    Ok(Rendered {
        steps: steps_per_frame * (frames.len().max(1) as u64 - 1),
        frames,
        sheet,
        gif: opts.gif.then(|| animation::gif_path(out_dir)),
        apng: opts.apng.then(|| animation::apng_path(out_dir)),
        fps,
        steps_per_frame,
        view,
    })
}

/// `dt` as written in the scene (0.001, not 0.0010000000474974513).
fn decimal(dt: f32) -> f64 {
    dt.to_string().parse().unwrap_or(dt as f64)
}
