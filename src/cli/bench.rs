//! `motes bench`: time the stepping alone, in particle-steps/s, and hold it against the
//! roofline's ceilings (`engine::gpu::roofline`, `engine::roofline`): a copy of the
//! step's particle bytes on the same adapter (over every core for the CPU), and for scenes
//! with springs or `[interaction]` a gather over the same rows or cells. Each engine's step
//! is printed as a fraction of each ceiling's GB/s, both by the traffic model's count of
//! bytes; `--profile` gives each kernel's fraction of the copy's.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use motes::engine::gpu::roofline;
use motes::engine::roofline::{self as cpu_roofline, Ceiling};
use motes::engine::Profile;
use motes::plan::{lower, Counts, Pass, Setup, Traffic};
use motes::{Engine, Plan};

use super::{cpu_engine, emit, gpu_engine, load, stability_gate, BenchBackend, KernelsChoice};

/// An engine to time, and how to profile it.
pub(super) enum Timed {
    Cpu(Box<motes::engine::cpu::CpuEngine>),
    Gpu(Box<motes::engine::gpu::GpuEngine>),
}

impl Timed {
    pub(super) fn engine(&mut self) -> &mut dyn Engine {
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

    /// The ceilings of this engine's machine for `scene`: the copy, then the gather (if the
    /// scene has one), each with what it stands in for; an error in place of one that could
    /// not be measured.
    pub(super) fn ceilings(
        &self,
        setup: &Setup,
        traffic: Traffic,
        counts: &Counts,
        steps: u64,
    ) -> Vec<(&'static str, String, motes::Result<Ceiling>)> {
        let mut out = Vec::new();
        match self {
            Timed::Cpu(_) => {
                let cores = rayon::current_num_threads();
                out.push((
                    "copy",
                    format!("a copy over all {cores} cores"),
                    Ok(cpu_roofline::cpu_copy(counts.particles, traffic, steps)),
                ));
                if counts.springs > 0 {
                    out.push((
                        "gather",
                        format!("a gather over the springs' CSR rows over all {cores} cores"),
                        Ok(cpu_roofline::cpu_gather_springs(setup, steps)),
                    ));
                }
            }
            Timed::Gpu(e) => {
                out.push((
                    "copy",
                    "this adapter's copy speed".to_string(),
                    roofline::gpu_copy(e.context(), counts.particles as u32, traffic, steps),
                ));
                match roofline::GpuGather::new(e, counts) {
                    Ok(Some(g)) => out.push((
                        "gather",
                        format!("this adapter's gather over {}", g.gather().name()),
                        g.time(steps),
                    )),
                    Ok(None) => {}
                    Err(err) => out.push(("gather", "this adapter's gather".to_string(), Err(err))),
                }
            }
        }
        out
    }

    /// Each kernel's bytes per step by the traffic model, by its profile name: the GPU's
    /// kernels ([`motes::plan::Kernel::traffic`]), the CPU's passes and fused passes
    /// ([`Pass::traffic`]). The CPU profile's `check_finite` row after a fused kernel that
    /// checked (one of `profiled`) only takes that kernel's finding: it has no bytes.
    fn kernel_bytes(
        &self,
        plan: &Plan,
        counts: &Counts,
        profiled: &[String],
    ) -> Vec<(String, u64)> {
        match self {
            // Kernels with no per-particle traffic by the count (the gate, the deferred
            // list's arguments, the kernel over a varying number of deferred particles) get
            // no fraction.
            Timed::Gpu(e) => motes::plan::kernel::distinct(e.plan())
                .into_iter()
                .map(|k| (k.entry_point(), k.traffic().bytes(counts)))
                .filter(|(_, b)| *b > 0)
                .collect(),
            Timed::Cpu(_) => {
                let passes: Vec<Pass> = plan
                    .passes
                    .iter()
                    .chain(&plan.prologue)
                    .copied()
                    .chain(plan.fused_passes())
                    .chain(plan.prologue_listed())
                    .collect();
                let checked = passes.iter().any(|p| {
                    matches!(p, Pass::Fused(f) if f.passes().contains(&Pass::CheckFinite))
                        && profiled.contains(&p.entry_point())
                });
                passes
                    .into_iter()
                    .filter(|p| !(checked && *p == Pass::CheckFinite))
                    .map(|p| (p.entry_point(), p.traffic().bytes(counts)))
                    .collect()
            }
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
    let setup = lower(&scene).with_kernels(kernels.kernels());
    stability_gate(&scene, &setup, strict)?;
    let steps = steps.unwrap_or(scene.steps).max(1);
    let mut engines: Vec<Timed> = Vec::new();
    if backend != BenchBackend::Gpu {
        engines.push(Timed::Cpu(Box::new(cpu_engine(&setup, kernels))));
    }
    if backend != BenchBackend::Cpu {
        engines.push(Timed::Gpu(Box::new(gpu_engine(&setup, kernels)?)));
    }
    let (plan, counts) = (&setup.plan, &setup.counts);
    let bytes_per_step = plan.traffic().bytes(counts) as f64;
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
        let backend = engine.backend();
        emit(format!(
            "  {:<60} {:>9.3} s  {:>12.4e} particle-steps/s  {:>9.3} ms/step  {:>7.2} GB/s\n",
            backend,
            secs,
            scene.particle_count() as f64 * steps as f64 / secs,
            1e3 * secs / steps as f64,
            bytes_per_step * steps as f64 / secs / 1e9
        ))?;
        // The ceilings after the engine's steps (the GPU's grid gather reads the grid they
        // built), their kernels and buffers made before their timing starts.
        let ceilings = timed.ceilings(&setup, plan.traffic(), counts, steps);
        let mut o = String::new();
        for (kind, what, c) in &ceilings {
            match c {
                Ok(c) => o.push_str(&format!(
                    "    ceiling: {kind} of {:.1} B/particle-step at {:.2} GB/s ({:.3} ms/step); this step at {} of {what}\n",
                    c.bytes_per_step / counts.particles.max(1) as f64,
                    c.gbps,
                    1e3 * c.secs_per_step,
                    percent(c.fraction(bytes_per_step, secs / steps as f64)),
                )),
                Err(e) => o.push_str(&format!("    ceiling: {kind} not measured: {e}\n")),
            }
        }
        emit(o)?;
        let copy = ceilings
            .first()
            .and_then(|(_, _, c)| c.as_ref().ok())
            .copied();
        if profile {
            let p = timed.profile(steps)?;
            let names: Vec<String> = p.kernels.iter().map(|(n, _)| n.clone()).collect();
            let kernel_bytes = timed.kernel_bytes(plan, counts, &names);
            let total: f64 = p.kernels.iter().map(|(_, t)| t).sum();
            let mut o = format!(
                "  profile of {backend} over {steps} steps ({}):\n",
                p.source
            );
            // Each kernel's GB/s by the traffic model and its fraction of the copy's, before
            // its share of the step (the row's last column).
            let of_copy = |bytes: Option<u64>, t: f64| match (bytes, copy) {
                (Some(b), Some(c)) => format!(
                    "  {:>8.2} GB/s {:>6} of copy",
                    b as f64 * steps as f64 / t.max(f64::MIN_POSITIVE) / 1e9,
                    percent(c.fraction(b as f64 * steps as f64, t))
                ),
                _ => String::new(),
            };
            for (name, t) in &p.kernels {
                let bytes = kernel_bytes
                    .iter()
                    .find(|(n, _)| n == name)
                    .map(|(_, b)| *b);
                o.push_str(&format!(
                    "    {:<40} {:>10.4} ms/step{}  {:>5.1}%\n",
                    name,
                    1e3 * t / steps as f64,
                    of_copy(bytes, *t),
                    100.0 * t / total.max(f64::MIN_POSITIVE),
                ));
            }
            o.push_str(&format!(
                "    {:<40} {:>10.4} ms/step{}\n",
                "sum",
                1e3 * total / steps as f64,
                of_copy(Some(bytes_per_step as u64), total)
            ));
            emit(o)?;
        }
    }
    Ok(())
}

/// A fraction as a percentage with two significant digits at least: 41%, 4.1%, 0.41%.
fn percent(f: f64) -> String {
    let p = 100.0 * f;
    if p >= 10.0 {
        format!("{p:.0}%")
    } else if p >= 1.0 {
        format!("{p:.1}%")
    } else {
        format!("{p:.2}%")
    }
}
