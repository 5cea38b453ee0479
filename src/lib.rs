//! motes: a headless particle-dynamics engine. A [`Scene`] describes particles, forces and
//! colliders; [`plan::lower()`] makes it a plan and the data the plan runs on, once; the CPU reference engine
//! ([`engine::cpu::CpuEngine`]) and the GPU engine ([`engine::gpu::GpuEngine`]) are built
//! from that alone and walk the plan.
//!
//! * [`scene`]: the one validated description of a simulation, and its TOML file format;
//! * [`plan`]: the passes of a step (the one place that decides what runs);
//! * [`layout`]: the Pod structs shared with WGSL;
//! * [`engine`]: the [`Engine`] trait and its CPU and GPU implementations;
//! * [`study`]: what motes measures about a run (parity);
//! * [`render`]: offscreen PNG frames and contact sheets.

pub mod engine;
pub mod error;
pub mod figure;
pub mod layout;
pub mod output;
pub mod plan;
pub mod real;
pub mod render;
pub mod scene;
pub mod study;

pub use engine::Engine;
pub use error::{Error, Result};
pub use plan::{Pass, Plan};
pub use scene::{Integrator, Scene, SceneBuilder};
