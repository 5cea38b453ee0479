//! Renders every scene under examples/scenes with the default render options (8 frames and a
//! contact sheet each) into DIR/<scene>/ (default /tmp/render_check), on the GPU when there is
//! an adapter, else on the CPU; `--cpu` forces the CPU splatter.
//!
//! cargo run --release --example render_scenes [-- DIR [--cpu] [--frames N]]

use std::path::PathBuf;
use std::time::Instant;

use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::plan::lower;
use motes::render::{render_cpu, render_gpu, RenderOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cpu = args.iter().any(|a| a == "--cpu");
    let frames = args
        .iter()
        .position(|a| a == "--frames")
        .and_then(|i| args.get(i + 1))
        .map(|f| f.parse())
        .transpose()?
        .unwrap_or(8);
    let out = args
        .iter()
        .find(|a| !a.starts_with("--") && a.parse::<u32>().is_err())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/render_check"));
    let ctx = if cpu { None } else { GpuContext::new().ok() };
    let mut paths: Vec<PathBuf> = std::fs::read_dir("examples/scenes")?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    let opts = RenderOptions {
        frames,
        sheet: true,
        ..Default::default()
    };
    for path in paths {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let scene = motes::scene::file::load(&path)?;
        let dir = out.join(&name);
        let start = Instant::now();
        let rendered = match &ctx {
            Some(ctx) => render_gpu(
                &mut GpuEngine::new(ctx, &lower(&scene))?,
                &scene,
                &opts,
                &dir,
            )?,
            None => render_cpu(&mut CpuEngine::new(&lower(&scene)), &scene, &opts, &dir)?,
        };
        println!(
            "{name}: {} frames, {} steps each, in {:.2} s on {}; camera {}; colour range {:?}; point size {}; sheet {:?}",
            rendered.frames.len(),
            rendered.steps_per_frame,
            start.elapsed().as_secs_f64(),
            ctx.as_ref().map_or("cpu".to_string(), |c| c.describe()),
            rendered.view.camera,
            rendered.view.color_range,
            rendered.view.point_size,
            rendered.sheet
        );
    }
    Ok(())
}
