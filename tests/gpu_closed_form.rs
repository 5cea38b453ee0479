//! The closed-form and invariant checks of `tests/closed_form.rs`, on the GPU engine.

mod common;
mod physics;

use common::{gpu, gpu_context};

physics::engine_tests!(gpu, if gpu_context().is_some();
    projectile_with_linear_drag,
    integrators_converge_at_their_order,
    spring_pair_matches_the_damped_oscillator,
    spring_pair_period_is_the_methods_period,
    circular_orbit_returns_after_one_period,
    softened_and_min_distance_attractor,
    bounce_apex_is_r_squared_drop_height,
    resting_particle_stays_for_10000_steps,
    dropped_particle_comes_to_rest,
    bounces_come_to_rest_for_every_restitution,
    sliding_particle_stops_at_friction_distance,
    pinned_particles_never_move,
    zero_length_spring_adds_no_force,
    non_finite_state_names_step_and_particle,
    incline_slide_accelerates_at_g_sin_minus_kf_cos,
    incline_launch_stops_at_friction_distance,
    incline_resting_particle_stays_put,
    non_finite_report_shows_the_failing_steps_state,
    non_finite_detected_after_the_first_submission,
    non_finite_first_step_then_lowest_id,
    spring_network_conserves_momentum,
    friction_stops_in_one_step_or_decays_geometrically,
    restitution_cap_keeps_real_bounces,
    crease_holds_or_slides_along_its_line,
    crease_drops_never_gain_energy,
    corner_bounce_reflects_each_normal,
    friction_is_k_f_times_the_normal_force_leaving_too,
    crease_bounce_is_a_wedge_billiard,
    leaving_a_crease_along_a_wall_keeps_its_velocity,
    walls_that_leave_no_room_end_on_one,
    crease_impact_ends_on_the_line,
    narrow_corner_holds_every_particle,
    crease_stops_slow_departures_in_one_step,
    impact_time_bounce_apexes_are_r_to_the_2k,
    verlet_energy_stays_bounded_over_1e5_steps,
);

/// More particles than 64 x 65,535 threads fit in one dispatch dimension: the dispatch folds
/// into y (`Plan::workgroups`), and every particle, the last ones included, takes its step.
/// 4,194,304 particles is the most lavapipe's and llvmpipe's 128 MiB storage bindings hold.
#[test]
fn dispatch_folds_above_65535_workgroups() {
    use glam::Vec3;
    use motes::scene::ParticleInit;
    use motes::{Integrator, Plan, Scene};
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
    let (x, y) = Plan::for_scene(&scene).workgroups();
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
