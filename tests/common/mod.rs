//! Shared test helpers: engine factories and the numerics that tolerances are derived from.
#![allow(dead_code)]

pub mod linear;
pub mod reference;

use motes::engine::cpu::CpuEngine;
use motes::layout::Particle;
use motes::{Engine, Scene};

/// f32 unit roundoff.
pub const EPS: f32 = f32::EPSILON / 2.0;

pub type MakeEngine = fn(&Scene) -> Box<dyn Engine>;

pub fn cpu(scene: &Scene) -> Box<dyn Engine> {
    Box::new(CpuEngine::new(scene))
}

/// The CPU engine as `motes run` makes it: fused kernels over every core, with the free-flight
/// and lane-gathered spring paths.
pub fn cpu_fused(scene: &Scene) -> Box<dyn Engine> {
    Box::new(CpuEngine::with_kernels(scene, motes::plan::Kernels::Fused))
}

/// The worst-case f32 rounding of a run of a stable problem: each step rounds every updated
/// component once at the scale of its value (one unit roundoff of `scale`, which the caller
/// makes the largest |x| the run reaches plus a few h |v| for the increments), and the errors
/// add up linearly (they do not grow on a stable problem; on average they would add like a
/// random walk, sqrt(steps) times smaller).
pub fn rounding_floor(steps: u64, scale: f64) -> f64 {
    steps as f64 * EPS as f64 * scale
}

/// Steps one at a time, calling `f` after each step with the step number and state.
pub fn trajectory(engine: &mut dyn Engine, steps: u64, mut f: impl FnMut(u64, &[Particle])) {
    for s in 1..=steps {
        engine.step(1).expect("finite simulation");
        let state = engine.particles().expect("readback");
        f(s, &state);
    }
}

static GPU: std::sync::OnceLock<Result<motes::engine::gpu::GpuContext, String>> =
    std::sync::OnceLock::new();

/// `MOTES_REQUIRE_GPU` set to anything but an empty string, `0`, `false`, `no` or `off`
/// (case-insensitive) makes a missing adapter a failure.
pub fn gpu_required() -> bool {
    std::env::var("MOTES_REQUIRE_GPU").is_ok_and(|v| {
        !matches!(
            v.trim().to_ascii_lowercase().as_str(),
            "" | "0" | "false" | "no" | "off"
        )
    })
}

/// The shared GPU context of this test binary, or `None` after saying that this test is
/// skipped. With `MOTES_REQUIRE_GPU=1` (CI) a missing adapter fails the test instead.
///
/// The skip is written straight to the process's stderr, past the test harness's capture, so
/// that `cargo test` shows one `SKIPPED GPU TEST <name>` line per skipped test (it reports
/// them as passed, which is all a stable test harness allows).
pub fn gpu_context() -> Option<motes::engine::gpu::GpuContext> {
    let ctx = GPU.get_or_init(|| {
        motes::engine::gpu::GpuContext::new()
            .inspect(|ctx| eprintln!("GPU tests run on {}", ctx.describe()))
            .map_err(|e| e.to_string())
    });
    match ctx {
        Ok(ctx) => Some(ctx.clone()),
        Err(e) => {
            if gpu_required() {
                panic!("MOTES_REQUIRE_GPU is set but there is no GPU adapter: {e}");
            }
            static SAID: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
            let name = std::thread::current()
                .name()
                .unwrap_or("(unnamed test)")
                .to_string();
            let mut said = SAID.lock().unwrap();
            if !said.contains(&name) {
                use std::io::Write;
                let mut err = std::io::stderr().lock();
                if said.is_empty() {
                    let _ = writeln!(err, "no GPU adapter: {e}");
                }
                let _ = writeln!(
                    err,
                    "SKIPPED GPU TEST {name} (no GPU adapter; MOTES_REQUIRE_GPU=1 fails instead)"
                );
                said.push(name);
            }
            None
        }
    }
}

/// A GPU engine factory (call only after `gpu_context()` returned `Some`).
pub fn gpu(scene: &Scene) -> Box<dyn Engine> {
    let ctx = gpu_context().expect("gpu_context() checked first");
    Box::new(motes::engine::gpu::GpuEngine::new(&ctx, scene).expect("GPU engine"))
}

/// The CPU engine on the scene with `contact = "impact_time"` (for the contact tests that must
/// hold under both contact modes).
pub fn cpu_impact(scene: &Scene) -> Box<dyn Engine> {
    let mut scene = scene.clone();
    scene.contact = motes::scene::Contact::ImpactTime;
    Box::new(CpuEngine::new(&scene))
}

/// The GPU engine with `contact = "impact_time"` (call only after `gpu_context()` returned
/// `Some`).
pub fn gpu_impact(scene: &Scene) -> Box<dyn Engine> {
    let mut scene = scene.clone();
    scene.contact = motes::scene::Contact::ImpactTime;
    gpu(&scene)
}

/// The start of the e = 0.5 orbit the accuracy and rk45 tests share (G M = 1, a = 1, period
/// 2 pi), at a true anomaly of 1 rad (not at perihelion, whose symmetry hides errors): the
/// position and velocity, from the conic r = p / (1 + e cos theta), p = a (1 - e^2).
pub fn eccentric_orbit_start() -> (glam::DVec3, glam::DVec3) {
    use glam::DVec3;
    let (a, e, theta) = (1.0f64, 0.5f64, 1.0f64);
    let p = a * (1.0 - e * e);
    let r = p / (1.0 + e * theta.cos());
    let (radial, across) = (
        DVec3::new(theta.cos(), theta.sin(), 0.0),
        DVec3::new(-theta.sin(), theta.cos(), 0.0),
    );
    let k = (1.0 / p).sqrt();
    let v = k * e * theta.sin() * radial + k * (1.0 + e * theta.cos()) * across;
    (r * radial, v)
}
