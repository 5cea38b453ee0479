//! The CPU reference engine against closed-form solutions. Each check is a function of an
//! engine factory so that `tests/gpu_closed_form.rs` runs the same checks on the GPU engine.

mod common;
mod physics;

use common::cpu;

#[test]
fn projectile_with_linear_drag_cpu() {
    physics::projectile_with_linear_drag(cpu);
}

#[test]
fn integrators_converge_at_their_order_cpu() {
    physics::integrators_converge_at_their_order(cpu);
}

#[test]
fn two_mass_spring_oscillates_at_its_period_cpu() {
    physics::two_mass_spring_oscillates_at_its_period(cpu);
}

#[test]
fn circular_orbit_returns_after_one_period_cpu() {
    physics::circular_orbit_returns_after_one_period(cpu);
}

#[test]
fn softened_and_min_distance_attractor_cpu() {
    physics::softened_and_min_distance_attractor(cpu);
}

#[test]
fn bounce_apex_is_r_squared_drop_height_cpu() {
    physics::bounce_apex_is_r_squared_drop_height(cpu);
}

#[test]
fn resting_particle_stays_for_10000_steps_cpu() {
    physics::resting_particle_stays_for_10000_steps(cpu);
}

#[test]
fn dropped_particle_comes_to_rest_cpu() {
    physics::dropped_particle_comes_to_rest(cpu);
}

#[test]
fn sliding_particle_stops_at_friction_distance_cpu() {
    physics::sliding_particle_stops_at_friction_distance(cpu);
}

#[test]
fn pinned_particles_never_move_cpu() {
    physics::pinned_particles_never_move(cpu);
}

#[test]
fn zero_length_spring_adds_no_force_cpu() {
    physics::zero_length_spring_adds_no_force(cpu);
}

#[test]
fn non_finite_state_names_step_and_particle_cpu() {
    physics::non_finite_state_names_step_and_particle(cpu);
}

#[test]
fn bounces_come_to_rest_for_every_restitution_cpu() {
    physics::bounces_come_to_rest_for_every_restitution(cpu);
}
