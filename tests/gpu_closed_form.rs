//! The closed-form and invariant checks of `tests/closed_form.rs`, on the GPU engine.

mod common;
mod physics;

use common::{gpu, gpu_context};

macro_rules! gpu_test {
    ($($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                if gpu_context().is_none() {
                    return;
                }
                physics::$name(gpu);
            }
        )*
    };
}

gpu_test!(
    projectile_with_linear_drag,
    integrators_converge_at_their_order,
    two_mass_spring_oscillates_at_its_period,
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
);
