//! Building a scene in Rust instead of TOML: a chain of ten beads hanging from a pinned bead,
//! swinging down onto a rough floor. Runs on the GPU when an adapter is there, else the CPU.
//!
//! cargo run --release --example builder

use glam::Vec3;
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::plan::lower;
use motes::scene::{Integrator, ParticleInit, Plane, Spring};
use motes::{Engine, Scene};

fn main() -> motes::Result<()> {
    let mut builder = Scene::builder()
        .dt(1e-3)
        .integrator(Integrator::Rk4)
        .gravity(Vec3::new(0.0, -9.81, 0.0))
        .drag(0.01, Vec3::ZERO)
        .plane(
            Plane::new(Vec3::ZERO, Vec3::Y)
                .with_restitution(0.3)
                .with_friction(0.5),
        );
    // A horizontal chain at height 1.5 m, pinned at its first bead.
    for i in 0..11 {
        let bead = ParticleInit::new(Vec3::new(0.15 * i as f32, 1.5, 0.0), 0.05);
        builder = builder.particle(if i == 0 { bead.pinned() } else { bead });
    }
    for i in 0..10 {
        builder = builder.spring(Spring::new(i, i + 1, 400.0, 0.5));
    }
    let scene = builder.build()?;

    let mut engine: Box<dyn Engine> =
        match GpuContext::new().and_then(|ctx| GpuEngine::new(&ctx, &lower(&scene))) {
            Ok(gpu) => Box::new(gpu),
            Err(e) => {
                eprintln!("{e}; using the CPU engine");
                Box::new(CpuEngine::new(&lower(&scene)))
            }
        };
    engine.step(2000)?;
    println!("after 2 s on {}:", engine.backend());
    for (id, p) in engine.particles()?.iter().enumerate() {
        let [x, y, z] = p.position;
        println!("  bead {id:>2}: x = {x:>8.4} m, y = {y:>8.4} m, z = {z:>8.4} m");
    }
    Ok(())
}
