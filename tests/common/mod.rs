//! Shared test helpers: engine factories and the numerics that tolerances are derived from.
#![allow(dead_code)]

use motes::engine::cpu::CpuEngine;
use motes::layout::Particle;
use motes::{Engine, Scene};

/// f32 unit roundoff.
pub const EPS: f32 = f32::EPSILON / 2.0;

pub type MakeEngine = fn(&Scene) -> Box<dyn Engine>;

pub fn cpu(scene: &Scene) -> Box<dyn Engine> {
    Box::new(CpuEngine::new(scene))
}

/// Global error bound of a p-th order method over a time T: T * dt^p * M, where M bounds the
/// (p+1)-th time derivative of the solution, plus a worst-case f32 roundoff floor of a few
/// ulps of `scale` per step.
pub fn truncation_tolerance(
    order: u32,
    dt: f32,
    t_end: f32,
    derivative_bound: f32,
    steps: u64,
    scale: f32,
) -> f32 {
    t_end * dt.powi(order as i32) * derivative_bound + roundoff_floor(steps, scale)
}

/// Four unit roundoffs of `scale` per step, summed linearly over the run.
pub fn roundoff_floor(steps: u64, scale: f32) -> f32 {
    4.0 * EPS * scale * steps as f32
}

/// Steps one at a time, calling `f` after each step with the step number and state.
pub fn trajectory(engine: &mut dyn Engine, steps: u64, mut f: impl FnMut(u64, &[Particle])) {
    for s in 1..=steps {
        engine.step(1).expect("finite simulation");
        let state = engine.particles().expect("readback");
        f(s, &state);
    }
}

static GPU: std::sync::OnceLock<Option<motes::engine::gpu::GpuContext>> =
    std::sync::OnceLock::new();

/// The shared GPU context of this test binary, or `None` after saying loudly that GPU tests
/// are skipped. With `MOTES_REQUIRE_GPU=1` (CI) a missing adapter fails the test instead.
pub fn gpu_context() -> Option<motes::engine::gpu::GpuContext> {
    GPU.get_or_init(|| match motes::engine::gpu::GpuContext::new() {
        Ok(ctx) => {
            eprintln!("GPU tests run on {}", ctx.describe());
            Some(ctx)
        }
        Err(e) => {
            if std::env::var("MOTES_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("MOTES_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            eprintln!(
                "SKIPPED GPU TEST: no GPU adapter ({e}); set MOTES_REQUIRE_GPU=1 to fail instead"
            );
            None
        }
    })
    .clone()
}

/// A GPU engine factory (call only after `gpu_context()` returned `Some`).
pub fn gpu(scene: &Scene) -> Box<dyn Engine> {
    let ctx = gpu_context().expect("gpu_context() checked first");
    Box::new(motes::engine::gpu::GpuEngine::new(&ctx, scene).expect("GPU engine"))
}
