//! `motes render`: PNG frames of the running scene, on the GPU or the CPU splatter.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use motes::render::{self, RenderOptions};
use motes::Engine;

use super::{
    auto_gpu_engine, cpu_engine, gpu_engine, load, stability_gate, BackendChoice, KernelsChoice,
};

pub fn render_frames(
    path: &Path,
    out: &Path,
    opts: &RenderOptions,
    backend: BackendChoice,
    strict: bool,
    kernels: KernelsChoice,
) -> Result<()> {
    let scene = load(path)?;
    let setup = motes::plan::lower(&scene);
    stability_gate(&scene, &setup, strict)?;
    opts.validate()?;
    let start = Instant::now();
    let gpu = match backend {
        BackendChoice::Cpu => None,
        BackendChoice::Gpu => Some(gpu_engine(&setup, kernels)?),
        BackendChoice::Auto => auto_gpu_engine(&setup, kernels),
    };
    let (rendered, name) = match gpu {
        Some(mut engine) => {
            let name = engine.backend();
            (render::render_gpu(&mut engine, &scene, opts, out)?, name)
        }
        None => {
            let mut engine = cpu_engine(&setup, kernels);
            (
                render::render_cpu(&mut engine, &scene, opts, out)?,
                "cpu".to_string(),
            )
        }
    };
    let (first, last) = (rendered.frames.first(), rendered.frames.last());
    eprintln!(
        "motes: wrote {} frames of {}x{} to {} ({} .. {}), {} steps per frame, {:.3} s wall, backend {}",
        rendered.frames.len(),
        opts.width,
        opts.height,
        out.display(),
        first.map_or(String::new(), |p| p.display().to_string()),
        last.map_or(String::new(), |p| p.display().to_string()),
        rendered.steps_per_frame,
        start.elapsed().as_secs_f64(),
        name
    );
    if let Some(sheet) = &rendered.sheet {
        eprintln!("motes: contact sheet {}", sheet.display());
    }
    for animation in rendered.gif.iter().chain(&rendered.apng) {
        eprintln!(
            "motes: animation {} ({} frames at {:.3} frames a second)",
            animation.display(),
            rendered.frames.len(),
            1000.0 / motes::render::frame_delay_ms(rendered.fps) as f64
        );
    }
    eprintln!("motes: camera \"{}\"", rendered.view.camera);
    Ok(())
}
