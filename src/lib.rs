//! motes: a headless particle-dynamics engine. A [`Scene`] describes particles, forces and
//! colliders; [`Plan::for_scene`] decides the passes of one step; the CPU reference engine
//! ([`cpu::CpuEngine`]) and the GPU engine walk that plan.

pub mod cpu;
pub mod engine;
pub mod error;
pub mod gpu;
pub mod layout;
pub mod output;
pub mod parity;
pub mod plan;
pub mod render;
pub mod scene;
pub mod scene_file;
pub mod shaders;

pub use engine::Engine;
pub use error::{Error, Result};
pub use plan::{Pass, Plan};
pub use scene::{Integrator, Scene, SceneBuilder};
