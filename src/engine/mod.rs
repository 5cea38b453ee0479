//! The seam between the two engines: anything that can advance a scene's particles. The CPU
//! reference engine lives in [`cpu`], the GPU engine and its kernel generator in [`gpu`]; the
//! statistics both report ([`SolveStats`], [`Profile`]) are here, so neither imports the
//! other.

pub mod cpu;
pub mod gpu;
pub mod roofline;

use crate::error::Result;
use crate::layout::Particle;

/// `implicit_euler`'s conjugate-gradient work over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveStats {
    /// Solves (one per step or sub-step).
    pub solves: u64,
    pub total_iterations: u64,
    pub max_iterations: u32,
    /// CG solves that stopped short of the tolerance and were taken under the accept bound.
    pub accepted: u64,
    /// The largest relative residual such a solve was taken at (CPU engine; the GPU reports
    /// 0).
    pub worst_accepted: f64,
}

impl SolveStats {
    pub fn mean_iterations(&self) -> f64 {
        if self.solves == 0 {
            0.0
        } else {
            self.total_iterations as f64 / self.solves as f64
        }
    }
}

/// Where a step's time goes: each kernel's total over the profiled steps, in seconds.
#[derive(Clone, Debug)]
pub struct Profile {
    pub kernels: Vec<(String, f64)>,
    /// How the times were taken.
    pub source: &'static str,
}

impl Profile {
    /// Adds `secs` to kernel `name`'s total (a new row, in first-use order).
    pub fn add(&mut self, name: String, secs: f64) {
        match self.kernels.iter_mut().find(|(n, _)| *n == name) {
            Some((_, t)) => *t += secs,
            None => self.kernels.push((name, secs)),
        }
    }
}

/// A simulation engine walking a scene's [`Plan`](crate::plan::Plan).
pub trait Engine {
    /// Which engine (and for the GPU, which adapter and backend) is running.
    fn backend(&self) -> String;
    /// Advances `steps` steps; stops with [`Error::NonFinite`](crate::Error::NonFinite) at the
    /// first step that leaves a non-finite position or velocity.
    fn step(&mut self, steps: u64) -> Result<()>;
    /// The current particle state (a readback on the GPU).
    fn particles(&mut self) -> Result<Vec<Particle>>;
    /// Hands `f` the current particle state: the engine's own on the CPU (no copy), a
    /// readback on the GPU.
    fn with_particles(&mut self, f: &mut dyn FnMut(&[Particle]) -> Result<()>) -> Result<()> {
        f(&self.particles()?)
    }
    /// Each particle's density (kg/m^3) and pressure (Pa) for `sph` and `wcsph` (a readback
    /// on the GPU; sph's are those of the last stage's state), `None` for other scenes.
    fn fluid(&mut self) -> Result<Option<Vec<[f32; 2]>>> {
        Ok(None)
    }
    /// Replaces the particle state (an upload on the GPU); same count as the scene.
    fn set_particles(&mut self, particles: &[Particle]) -> Result<()>;
    /// Steps taken so far.
    fn steps_done(&self) -> u64;
    /// Advances `steps` steps and hands `f` the state every `every` steps and at the end
    /// (`every` > 0): the steps done in this call and the particles then. On the GPU the
    /// samples are copied out as the steps run and read back together (far fewer waits than a
    /// step and a readback each). A non-finite step ends it with the error of
    /// [`Engine::step`], after the samples before it.
    fn record(
        &mut self,
        steps: u64,
        every: u64,
        f: &mut dyn FnMut(u64, &[Particle]) -> Result<()>,
    ) -> Result<()> {
        record_by_steps(self, steps, every, f)
    }
    /// `implicit_euler`'s conjugate-gradient iterations so far (`None` for other integrators).
    fn solve_stats(&mut self) -> Result<Option<SolveStats>> {
        Ok(None)
    }
    /// `rk45`'s controller: accepted and rejected attempts, the smallest and largest accepted
    /// step (`None` for the fixed-step integrators).
    fn adaptive_stats(&mut self) -> Result<Option<crate::layout::Control>> {
        Ok(None)
    }
}

/// What ran, for figures' footers and tables, from [`Engine::backend`]: `GPU: <adapter>` for
/// the GPU engine's `gpu: <adapter>`, the CPU's model and threads for `cpu`
/// ([`roofline::cpu_description`]), anything else as it is.
pub fn machine_label(backend: &str) -> String {
    match backend.strip_prefix("gpu: ") {
        Some(adapter) => format!("GPU: {adapter}"),
        None if backend == "cpu" => roofline::cpu_description(),
        None => backend.to_string(),
    }
}

/// [`Engine::record`] as a step and [`Engine::with_particles`] per sample (the CPU engine's
/// own state, a readback on the GPU).
pub fn record_by_steps<E: Engine + ?Sized>(
    engine: &mut E,
    steps: u64,
    every: u64,
    f: &mut dyn FnMut(u64, &[Particle]) -> Result<()>,
) -> Result<()> {
    let every = every.max(1);
    let mut done = 0;
    while done < steps {
        let n = every.min(steps - done);
        engine.step(n)?;
        done += n;
        engine.with_particles(&mut |state| f(done, state))?;
    }
    Ok(())
}
