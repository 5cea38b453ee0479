//! The closed-form and invariant checks of `tests/closed_form.rs`, on the GPU engine.

mod common;
mod physics;

use common::{gpu, gpu_context};
use motes::plan::lower;

physics::every_engine_check!(gpu, if gpu_context().is_some());

/// More particles than 64 x 65,535 threads fit in one dispatch dimension: the dispatch folds
/// into y (`Plan::workgroups`), and every particle, the last ones included, takes its step.
/// 4,194,304 particles is the most lavapipe's and llvmpipe's 128 MiB storage bindings hold.
#[test]
fn dispatch_folds_above_65535_workgroups() {
    use glam::Vec3;
    use motes::scene::ParticleInit;
    use motes::{Integrator, Scene};
    let Some(ctx) = gpu_context() else {
        return;
    };
    let n = 4_194_304u32;
    assert!(n > 64 * 65_535);
    let binding = ctx.limits.max_storage_buffer_binding_size;
    assert!(
        n as u64 * 32 <= binding,
        "the adapter's {binding}-byte bindings cannot hold the test's particles"
    );
    let g = Vec3::new(0.0, -9.81, 0.0);
    let dt = 0.01f32;
    let scene =
        Scene::builder()
            .dt(dt)
            .integrator(Integrator::SymplecticEuler)
            .particles((0..n).map(|i| {
                ParticleInit::new(Vec3::new((i % 2048) as f32, (i / 2048) as f32, 0.0), 1.0)
            }))
            .gravity(g)
            .build()
            .unwrap();
    let (x, y) = lower(&scene).plan.workgroups();
    assert!(y > 1 && x <= 65_535, "folded: {x} x {y}");
    let mut engine = gpu(&scene);
    engine.step(1).unwrap();
    let state = engine.particles().unwrap();
    let a = g * 1.0;
    let v1 = dt * a;
    for (i, p) in state.iter().enumerate() {
        let x0 = Vec3::new((i % 2048) as f32, (i / 2048) as f32, 0.0);
        let expected = x0 + dt * v1;
        assert!(
            p.velocity == v1.to_array() && p.position == expected.to_array(),
            "particle {i} of {n} did not take its step: {p:?}"
        );
    }
}

/// The resting, sliding and tilted-plane contacts under `contact = "impact_time"`, on the GPU
/// (`tests/closed_form.rs` runs these and more on the CPU).
mod impact_time {
    use super::common::{gpu_context, gpu_impact};

    crate::physics::engine_tests!(gpu_impact, if gpu_context().is_some();
        resting_particle_stays_for_10000_steps,
        dropped_particle_comes_to_rest,
        sliding_particle_stops_at_friction_distance,
        incline_slide_accelerates_at_g_sin_minus_kf_cos,
        incline_launch_stops_at_friction_distance,
        incline_resting_particle_stays_put,
        crease_holds_or_slides_along_its_line,
    );
}
