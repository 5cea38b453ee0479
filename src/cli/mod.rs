//! The commands of the `motes` binary, one file each; `main.rs` only parses and dispatches.
//! Shared here: loading a scene with its file named in errors, choosing an engine, and
//! writing results to stdout.

pub mod accuracy;
pub mod bench;
pub mod check;
pub mod parity;
pub mod plan;
pub mod render;
pub mod run;
pub mod scaling;

use std::io::Write;
use std::path::Path;

use anyhow::Result;
use clap::ValueEnum;

use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::plan::{Kernels, Setup};
use motes::{Engine, Scene};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendChoice {
    /// The GPU when an adapter is available and the scene fits, else the CPU (said on stderr).
    Auto,
    /// The CPU reference engine.
    Cpu,
    /// The GPU engine; an error when no adapter is available.
    Gpu,
}

/// `motes bench --scale-at`: how `--particles` resamples the scene's generated groups.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ScaleAt {
    /// Each box and grid keeps its extent: more particles, closer together.
    Extent,
    /// Each keeps its spacing: a larger box or grid at the same density.
    Density,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BenchBackend {
    Cpu,
    Gpu,
    Both,
}

/// Writes results to stdout; a closed pipe (`motes plan x | head`) is not an error.
pub fn emit(text: String) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

pub fn load(path: &Path) -> Result<Scene> {
    motes::scene::file::load(path).map_err(|e| match e {
        // These two already name the file.
        motes::Error::Read { .. } | motes::Error::Syntax { .. } => e.into(),
        e => anyhow::Error::new(e).context(path.display().to_string()),
    })
}

/// Before stepping: the stability advisor's one warning line when the scene's dt exceeds its
/// integrator's stable step (an error with `--strict`), and the sub-step count `auto` chose
/// (the lowered plan's).
pub fn stability_gate(scene: &Scene, setup: &Setup, strict: bool) -> Result<()> {
    let plan = &setup.plan;
    let advice = motes::scene::stability::advise(scene);
    if scene.substeps == motes::scene::Substeps::Auto {
        eprintln!(
            "motes: substeps = \"auto\": {} sub-steps of {:.3e} s per step",
            plan.substeps,
            scene.dt as f64 / plan.substeps as f64
        );
    }
    if let Some(warning) = advice.warning(scene, plan.substeps) {
        if strict {
            anyhow::bail!("{warning} (--strict)");
        }
        eprintln!("motes: warning: {warning}");
    }
    Ok(())
}

/// `--kernels`: how the passes of a step are grouped into kernels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum KernelsChoice {
    /// One kernel per integrator stage, the force terms, contact and update in one sweep (and
    /// on the CPU, spread over every core).
    #[default]
    Fused,
    /// One kernel per pass, the plan's passes one by one (on the CPU, the serial reference):
    /// the second reference for the fused kernels.
    #[value(name = "per_pass")]
    PerPass,
}

impl KernelsChoice {
    pub fn kernels(self) -> Kernels {
        match self {
            KernelsChoice::Fused => Kernels::Fused,
            KernelsChoice::PerPass => Kernels::PerPass,
        }
    }
}

pub fn gpu_engine(setup: &Setup, kernels: KernelsChoice) -> motes::Result<GpuEngine> {
    GpuEngine::with_kernels(&GpuContext::new()?, setup, kernels.kernels())
}

/// The CPU engine with its kernels grouped as asked.
pub fn cpu_engine(setup: &Setup, kernels: KernelsChoice) -> CpuEngine {
    CpuEngine::with_kernels(setup, kernels.kernels())
}

pub fn make_engine(
    setup: &Setup,
    backend: BackendChoice,
    kernels: KernelsChoice,
) -> Result<Box<dyn Engine>> {
    match backend {
        BackendChoice::Cpu => Ok(Box::new(cpu_engine(setup, kernels))),
        BackendChoice::Gpu => Ok(Box::new(gpu_engine(setup, kernels)?)),
        BackendChoice::Auto => Ok(match auto_gpu_engine(setup, kernels) {
            Some(engine) => Box::new(engine),
            None => Box::new(cpu_engine(setup, kernels)),
        }),
    }
}

/// `--backend auto`: a GPU engine on a hardware adapter that the scene fits, else `None`
/// (the CPU engine), with one line on stderr saying which adapter was passed over and why.
pub fn auto_gpu_engine(setup: &Setup, kernels: KernelsChoice) -> Option<GpuEngine> {
    let made = GpuContext::auto().and_then(|ctx| match ctx {
        Some(ctx) => GpuEngine::with_kernels(&ctx, setup, kernels.kernels()).map(Some),
        None => Ok(None),
    });
    match made {
        Ok(engine) => engine,
        Err(e) => {
            eprintln!("motes: {e}; falling back to the CPU engine");
            None
        }
    }
}
