//! The seam between the two engines: anything that can advance a scene's particles. The CPU
//! reference engine lives in [`cpu`], the GPU engine and its kernel generator in [`gpu`].

pub mod cpu;
pub mod gpu;

use crate::error::Result;
use crate::layout::Particle;

/// A simulation engine walking a scene's [`Plan`](crate::plan::Plan).
pub trait Engine {
    /// Which engine (and for the GPU, which adapter and backend) is running.
    fn backend(&self) -> String;
    /// Advances `steps` steps; stops with [`Error::NonFinite`](crate::Error::NonFinite) at the
    /// first step that leaves a non-finite position or velocity.
    fn step(&mut self, steps: u64) -> Result<()>;
    /// The current particle state (a readback on the GPU).
    fn particles(&mut self) -> Result<Vec<Particle>>;
    /// Replaces the particle state (an upload on the GPU); same count as the scene.
    fn set_particles(&mut self, particles: &[Particle]) -> Result<()>;
    /// Steps taken so far.
    fn steps_done(&self) -> u64;
    /// `implicit_euler`'s conjugate-gradient iterations so far (`None` for other integrators).
    fn solve_stats(&mut self) -> Result<Option<cpu::SolveStats>> {
        Ok(None)
    }
    /// `rk45`'s controller: accepted and rejected attempts, the smallest and largest accepted
    /// step (`None` for the fixed-step integrators).
    fn adaptive_stats(&mut self) -> Result<Option<crate::layout::Control>> {
        Ok(None)
    }
}
