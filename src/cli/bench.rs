//! `motes bench`: time the stepping alone, in particle-steps/s.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use motes::Engine;

use super::{cpu_engine, emit, gpu_engine, load, stability_gate, BenchBackend, KernelsChoice};

pub fn bench(
    path: &Path,
    steps: Option<u64>,
    warmup: u64,
    backend: BenchBackend,
    strict: bool,
    kernels: KernelsChoice,
) -> Result<()> {
    let scene = load(path)?;
    stability_gate(&scene, strict)?;
    let steps = steps.unwrap_or(scene.steps).max(1);
    let mut engines: Vec<Box<dyn Engine>> = Vec::new();
    if backend != BenchBackend::Gpu {
        engines.push(Box::new(cpu_engine(&scene, kernels)));
    }
    if backend != BenchBackend::Cpu {
        engines.push(Box::new(gpu_engine(&scene, kernels)?));
    }
    emit(format!(
        "bench: {}, {} particles, {} springs, {} integrator, {} steps after {} warm-up\n",
        path.display(),
        scene.particle_count(),
        scene.springs.len(),
        scene.integrator.name(),
        steps,
        warmup
    ))?;
    for mut engine in engines {
        engine.step(warmup)?;
        // `step` returns only once the GPU has finished (it reads the finite-check status).
        let start = Instant::now();
        engine.step(steps)?;
        let secs = start.elapsed().as_secs_f64();
        emit(format!(
            "  {:<60} {:>9.3} s  {:>12.4e} particle-steps/s  {:>9.3} ms/step\n",
            engine.backend(),
            secs,
            scene.particle_count() as f64 * steps as f64 / secs,
            1e3 * secs / steps as f64
        ))?;
    }
    Ok(())
}
