//! `motes bench`: time the stepping alone, in particle-steps/s.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use motes::engine::gpu::Profile;
use motes::plan::Counts;
use motes::{Engine, Plan};

use super::{cpu_engine, emit, gpu_engine, load, stability_gate, BenchBackend, KernelsChoice};

/// An engine to time, and how to profile it.
enum Timed {
    Cpu(Box<motes::engine::cpu::CpuEngine>),
    Gpu(Box<motes::engine::gpu::GpuEngine>),
}

impl Timed {
    fn engine(&mut self) -> &mut dyn Engine {
        match self {
            Timed::Cpu(e) => e.as_mut(),
            Timed::Gpu(e) => e.as_mut(),
        }
    }

    fn profile(&mut self, steps: u64) -> motes::Result<Profile> {
        match self {
            Timed::Cpu(e) => e.profile(steps),
            Timed::Gpu(e) => e.profile(steps),
        }
    }
}

pub fn bench(
    path: &Path,
    steps: Option<u64>,
    warmup: u64,
    backend: BenchBackend,
    strict: bool,
    kernels: KernelsChoice,
    profile: bool,
) -> Result<()> {
    let scene = load(path)?;
    stability_gate(&scene, strict)?;
    let steps = steps.unwrap_or(scene.steps).max(1);
    let mut engines: Vec<Timed> = Vec::new();
    if backend != BenchBackend::Gpu {
        engines.push(Timed::Cpu(Box::new(cpu_engine(&scene, kernels))));
    }
    if backend != BenchBackend::Cpu {
        engines.push(Timed::Gpu(Box::new(gpu_engine(&scene, kernels)?)));
    }
    let plan = Plan::for_scene(&scene).with_kernels(kernels.kernels());
    let counts = Counts::of(&scene);
    let bytes_per_step = plan.traffic().bytes(&counts) as f64;
    emit(format!(
        "bench: {}, {} particles, {} springs, {} integrator, {} steps after {} warm-up\n",
        path.display(),
        scene.particle_count(),
        scene.springs.len(),
        scene.integrator.name(),
        steps,
        warmup
    ))?;
    emit(format!(
        "  GB/s from the traffic model of `motes plan`: {:.1} B per particle-step, a simple count\n",
        bytes_per_step / counts.particles.max(1) as f64
    ))?;
    for mut timed in engines {
        let engine = timed.engine();
        engine.step(warmup)?;
        // `step` returns only once the GPU has finished (it reads the finite-check status).
        let start = Instant::now();
        engine.step(steps)?;
        let secs = start.elapsed().as_secs_f64();
        emit(format!(
            "  {:<60} {:>9.3} s  {:>12.4e} particle-steps/s  {:>9.3} ms/step  {:>7.2} GB/s\n",
            engine.backend(),
            secs,
            scene.particle_count() as f64 * steps as f64 / secs,
            1e3 * secs / steps as f64,
            bytes_per_step * steps as f64 / secs / 1e9
        ))?;
        if profile {
            let backend = engine.backend();
            let p = timed.profile(steps)?;
            let total: f64 = p.kernels.iter().map(|(_, t)| t).sum();
            let mut o = format!(
                "  profile of {backend} over {steps} steps ({}):\n",
                p.source
            );
            for (name, t) in &p.kernels {
                o.push_str(&format!(
                    "    {:<40} {:>10.4} ms/step  {:>5.1}%\n",
                    name,
                    1e3 * t / steps as f64,
                    100.0 * t / total.max(f64::MIN_POSITIVE)
                ));
            }
            o.push_str(&format!(
                "    {:<40} {:>10.4} ms/step\n",
                "sum",
                1e3 * total / steps as f64
            ));
            emit(o)?;
        }
    }
    Ok(())
}
