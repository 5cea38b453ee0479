//! Closed-form and invariant checks, each over an engine factory (CPU or GPU).
//! Tolerances are derived, never fitted to a run: where the problem is linear, the method's
//! exact error on it (`common::linear`); where it is not, the method's exact-arithmetic
//! trajectory (`common::reference`) checked against its theory; in both cases plus the f32
//! rounding floor of `common::rounding_floor`, written next to the assertion.

#![allow(dead_code)]

/// One `#[test]` per named check of this module, each run on the engines `$make` builds:
/// `engine_tests!(factory; check, ...)`, or `engine_tests!(factory, if ready; check, ...)` for
/// a check that returns at once unless `ready` (the GPU tests' adapter).
macro_rules! engine_tests {
    ($make:expr; $($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                crate::physics::$name($make);
            }
        )*
    };
    ($make:expr, if $ready:expr; $($name:ident),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                if !$ready {
                    return;
                }
                crate::physics::$name($make);
            }
        )*
    };
}
pub(crate) use engine_tests;

/// Every check both engines run, as rows of [`engine_tests!`]: `every_engine_check!(factory)`
/// or `every_engine_check!(factory, if ready)`. One list, so a check added here runs on the
/// CPU reference and on the GPU.
macro_rules! every_engine_check {
    ($($factory:tt)*) => {
        crate::physics::engine_tests!($($factory)*;
            projectile_with_linear_drag,
            integrators_converge_at_their_order,
            spring_pair_matches_the_damped_oscillator,
            spring_pair_period_is_the_methods_period,
            circular_orbit_returns_after_one_period,
            softened_and_min_distance_attractor,
            bounce_apex_is_r_squared_drop_height,
            resting_particle_stays_for_10000_steps,
            dropped_particle_comes_to_rest,
            sliding_particle_stops_at_friction_distance,
            pinned_particles_never_move,
            zero_length_spring_adds_no_force,
            non_finite_state_names_step_and_particle,
            bounces_come_to_rest_for_every_restitution,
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
            crease_bounce_is_a_wedge_billiard,
            leaving_a_crease_along_a_wall_keeps_its_velocity,
            friction_is_k_f_times_the_normal_force_leaving_too,
            corner_bounce_reflects_each_normal,
            walls_that_leave_no_room_end_on_one,
            crease_impact_ends_on_the_line,
            narrow_corner_holds_every_particle,
            crease_stops_slow_departures_in_one_step,
            impact_time_bounce_apexes_are_r_to_the_2k,
            verlet_energy_stays_bounded_over_1e5_steps,
        );
    };
}
pub(crate) use every_engine_check;

use glam::{DVec3, Vec3};
use motes::plan::lower;
use motes::scene::{Attractor, Integrator, ParticleInit, Plane, Spring};
use motes::{Error, Scene};

use crate::common::{linear, reference, rounding_floor, trajectory, MakeEngine};

const G: f32 = 9.81;

fn down() -> Vec3 {
    Vec3::new(0.0, -G, 0.0)
}

fn ground(restitution: f32, friction: f32) -> Plane {
    Plane::new(Vec3::ZERO, Vec3::Y)
        .with_restitution(restitution)
        .with_friction(friction)
}

fn position(engine: &mut dyn motes::Engine, id: usize) -> Vec3 {
    Vec3::from_array(engine.particles().unwrap()[id].position)
}

/// m dv/dt = m g - kd v: v = v_inf + (v0 - v_inf) e^{-t/tau}, tau = m / kd, v_inf = g tau.
fn projectile_exact(x0: Vec3, v0: Vec3, g: Vec3, tau: f64, t: f64) -> (Vec3, Vec3) {
    let e = (-t / tau).exp();
    let f = |x0: f32, v0: f32, g: f32| {
        let vinf = g as f64 * tau;
        let dv = v0 as f64 - vinf;
        (
            (x0 as f64 + vinf * t + dv * tau * (1.0 - e)) as f32,
            (vinf + dv * e) as f32,
        )
    };
    let (ax, avx) = f(x0.x, v0.x, g.x);
    let (ay, avy) = f(x0.y, v0.y, g.y);
    let (az, avz) = f(x0.z, v0.z, g.z);
    (Vec3::new(ax, ay, az), Vec3::new(avx, avy, avz))
}

fn projectile_scene(integrator: Integrator, dt: f32, m: f32, kd: f32, x0: Vec3, v0: Vec3) -> Scene {
    Scene::builder()
        .dt(dt)
        .integrator(integrator)
        .particle(ParticleInit::new(x0, m).with_velocity(v0))
        .gravity(down())
        .drag(kd, Vec3::ZERO)
        .build()
        .unwrap()
}

/// Steps per integrator for the linear closed-form tests, chosen so that each method's own
/// error stands far above the f32 rounding floor (a bound is only tight where it measures
/// what it bounds): 1e-2 s for the first-order methods, 2e-2 s for midpoint, 0.1 s for RK4.
pub fn linear_test_dt(integrator: Integrator) -> f32 {
    match integrator.order() {
        1 => 1e-2,
        2 => 2e-2,
        _ => 0.1,
    }
}

/// One axis of a run checked against its linear closed form: the engine's value must lie
/// within the method's own error (exact, from `common::linear`) plus the rounding floor of the
/// closed form, and within the rounding floor of the method's exact-arithmetic solution (which
/// pins the update formula itself). Returns measured / bound for the report.
#[allow(clippy::too_many_arguments)]
fn check_linear_axis(
    what: &str,
    integrator: Integrator,
    damping: linear::Damping,
    h: f32,
    n: u64,
    a: &linear::M3,
    (x0, v0): (f32, f32),
    (x, v): (f32, f32),
    (x_scale, v_scale): (f64, f64),
) -> f64 {
    let (h64, x0, v0) = (h as f64, x0 as f64, v0 as f64);
    let (xm, vm) = linear::method_solution_with(integrator, damping, h64, n, a, x0, v0);
    let (xe, ve) = linear::exact_solution(a, n as f64 * h64, x0, v0);
    // A rounding error made at step k is carried to the end by M^(n - k): scale the floor by
    // the largest power's norm (1 for a decaying problem, more where a method amplifies).
    let growth = linear::max_power_norm(&linear::step_matrix(integrator, h64, a), n);
    let floor_x = growth * rounding_floor(n, x_scale + 8.0 * h64 * v_scale);
    let floor_v = growth * rounding_floor(n, v_scale * 8.0);
    let mut worst = 0f64;
    for (name, got, method, exact, floor) in [
        ("position", x as f64, xm, xe, floor_x),
        ("velocity", v as f64, vm, ve, floor_v),
    ] {
        let bound = (method - exact).abs() + floor;
        let err = (got - exact).abs();
        assert!(
            err <= bound,
            "{what} {}: {name} error {err:e} against the closed form exceeds the method's own error {:e} + rounding {floor:e}",
            integrator.name(),
            (method - exact).abs()
        );
        assert!(
            (got - method).abs() <= floor,
            "{what} {}: {name} {got} is {:e} from the method's exact-arithmetic value {method} (rounding floor {floor:e}): the update formula differs",
            integrator.name(),
            (got - method).abs()
        );
        worst = worst.max(err / bound);
    }
    worst
}

/// m dv/dt = m g + kd (V - v) with wind V: each axis is x' = v, v' = -v/tau + (g + V/tau),
/// tau = m/kd, so v relaxes to v_inf = V + g tau.
pub fn projectile_with_linear_drag(make: MakeEngine) {
    let (m, kd) = (2.0f32, 1.6f32);
    let tau = (m / kd) as f64;
    let wind = Vec3::new(3.0, 0.5, -2.0);
    let (x0, v0) = (Vec3::new(0.5, 1.0, -0.25), Vec3::new(3.0, 5.0, -1.0));
    for integrator in Integrator::FIXED {
        let dt = linear_test_dt(integrator);
        let steps = (1.0 / dt).round() as u64;
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(x0, m).with_velocity(v0))
            .gravity(down())
            .drag(kd, wind)
            .build()
            .unwrap();
        let mut engine = make(&scene);
        engine.step(steps).unwrap();
        let p = engine.particles().unwrap()[0];
        let mut worst = 0f64;
        for axis in 0..3 {
            let b = down()[axis] as f64 + wind[axis] as f64 / tau;
            let a = linear::system(0.0, -1.0 / tau, b);
            let v_inf = (wind[axis] as f64 + down()[axis] as f64 * tau).abs();
            let v_scale = (v0[axis] as f64).abs().max(v_inf);
            let x_scale = (x0[axis] as f64).abs() + v_scale;
            worst = worst.max(check_linear_axis(
                "projectile with drag and wind",
                integrator,
                linear::Damping::Drag,
                dt,
                steps,
                &a,
                (x0[axis], v0[axis]),
                (p.position[axis], p.velocity[axis]),
                (x_scale, v_scale),
            ));
        }
        eprintln!(
            "projectile {}: worst error / bound {worst:.3}",
            integrator.name()
        );
    }
}

pub fn integrators_converge_at_their_order(make: MakeEngine) {
    // Strong drag (tau = 0.25 s) so that even RK4's truncation error stands above f32 roundoff.
    let (m, kd) = (1.0f32, 4.0f32);
    let (x0, v0) = (Vec3::ZERO, Vec3::new(2.0, 6.0, 0.0));
    for integrator in Integrator::FIXED {
        let dt = if integrator == Integrator::Rk4 {
            0.1f32
        } else {
            0.02
        };
        let err = |dt: f32| {
            let steps = (1.0 / dt).round() as u64;
            let scene = projectile_scene(integrator, dt, m, kd, x0, v0);
            let mut e = make(&scene);
            e.step(steps).unwrap();
            let (x, _) =
                projectile_exact(x0, v0, down(), (m / kd) as f64, steps as f64 * dt as f64);
            (position(e.as_mut(), 0) - x).length()
        };
        let ratio = err(dt) / err(dt / 2.0);
        let expected = 2f32.powi(integrator.order() as i32);
        assert!(
            ratio > 0.7 * expected && ratio < 1.4 * expected,
            "{}: halving dt divided the error by {ratio}, expected about {expected}",
            integrator.name()
        );
    }
}

/// Two equal masses on one spring along x, started symmetric: the separation s obeys
/// s'' = -(2 ks/m)(s - d0) - (2 kd/m) s', a damped oscillator with omega0 = sqrt(2 ks/m) = 10
/// rad/s and zeta = kd / (m omega0). Undamped, under-, critically and over-damped, every
/// integrator, against the closed form with each method's own error.
pub fn spring_pair_matches_the_damped_oscillator(make: MakeEngine) {
    let (m, ks, rest, s0, w0) = (1.0f32, 50.0f32, 1.0f32, 1.2f32, 0.5f32);
    let omega0 = (2.0 * ks / m).sqrt() as f64;
    for zeta in [0.0f32, 0.2, 1.0, 3.0] {
        let kd = zeta * m * omega0 as f32;
        let a = linear::system(
            -2.0 * (ks / m) as f64,
            -2.0 * (kd / m) as f64,
            2.0 * (ks / m) as f64 * rest as f64,
        );
        // The fastest rate of the system: omega0 (zeta <= 1) or omega0 (zeta + sqrt(zeta^2 - 1)).
        let rate = omega0 * (zeta as f64 + ((zeta * zeta) as f64 - 1.0).max(0.0).sqrt()).max(1.0);
        for integrator in Integrator::FIXED {
            // Within every method's stability region (h rate <= 1), else the test dt.
            let dt = linear_test_dt(integrator).min((1.0 / rate) as f32);
            // Two seconds undamped; damped, 0.4 s (four time constants of the critical case),
            // while there is still motion to get wrong.
            let t_end = if zeta == 0.0 { 2.0 } else { 0.4 };
            let steps = (t_end / dt).round() as u64;
            let scene =
                Scene::builder()
                    .dt(dt)
                    .integrator(integrator)
                    .particle(
                        ParticleInit::new(Vec3::new(-s0 / 2.0, 0.0, 0.0), m)
                            .with_velocity(Vec3::new(-w0 / 2.0, 0.0, 0.0)),
                    )
                    .particle(
                        ParticleInit::new(Vec3::new(s0 / 2.0, 0.0, 0.0), m)
                            .with_velocity(Vec3::new(w0 / 2.0, 0.0, 0.0)),
                    )
                    .spring(Spring::new(0, 1, ks, kd).with_rest_length(rest))
                    .build()
                    .unwrap();
            // The largest separation and speed the method reaches in the run (it may grow).
            let (mut x_scale, mut v_scale) = (0f64, 0f64);
            for k in 0..=steps {
                let (x, v) = linear::method_solution_with(
                    integrator,
                    linear::Damping::Spring,
                    dt as f64,
                    k,
                    &a,
                    s0 as f64,
                    w0 as f64,
                );
                x_scale = x_scale.max(x.abs());
                v_scale = v_scale.max(v.abs());
            }
            // Checked after every step, so that a fast transient (the over-damped pair's fast
            // mode) is compared while it lasts, not only after it has decayed.
            let mut engine = make(&scene);
            let mut worst = 0f64;
            trajectory(engine.as_mut(), steps, |k, p| {
                let s = p[1].position[0] - p[0].position[0];
                let w = p[1].velocity[0] - p[0].velocity[0];
                worst = worst.max(check_linear_axis(
                    &format!("spring pair zeta = {zeta} at step {k}"),
                    integrator,
                    linear::Damping::Spring,
                    dt,
                    k,
                    &a,
                    (s0, w0),
                    (s, w),
                    (x_scale, v_scale),
                ));
            });
            eprintln!(
                "spring pair zeta = {zeta} {}: worst error / bound {worst:.3}",
                integrator.name()
            );
        }
    }
}

/// The measured period of the undamped pair (upward zero crossings of s - d0, linearly
/// interpolated) is each method's own period 2 pi h / theta, theta the argument of its step
/// matrix's eigenvalues; the exact 2 pi sqrt(m / 2 ks) differs from it by the method's period
/// error.
pub fn spring_pair_period_is_the_methods_period(make: MakeEngine) {
    let (m, ks, rest, s0) = (1.0f32, 50.0f32, 1.0f32, 1.2f32);
    let omega = (2.0 * ks / m).sqrt() as f64;
    let period = 2.0 * std::f64::consts::PI / omega;
    let amplitude = (s0 - rest) as f64;
    let dt = 1e-3f32;
    let steps = (3.0 * period / dt as f64) as u64;
    let a = linear::system(-omega * omega, 0.0, omega * omega * rest as f64);
    for integrator in Integrator::FIXED {
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(Vec3::new(-s0 / 2.0, 0.0, 0.0), m))
            .particle(ParticleInit::new(Vec3::new(s0 / 2.0, 0.0, 0.0), m))
            .spring(Spring::new(0, 1, ks, 0.0).with_rest_length(rest))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        let mut crossings = Vec::new();
        let mut prev = amplitude as f32;
        trajectory(engine.as_mut(), steps, |s, state| {
            let u = (state[1].position[0] - state[0].position[0]) - rest;
            if prev < 0.0 && u >= 0.0 {
                crossings.push((s as f64 - 1.0 + (-prev / (u - prev)) as f64) * dt as f64);
            }
            prev = u;
        });
        assert!(
            crossings.len() >= 2,
            "{}: {} crossings",
            integrator.name(),
            crossings.len()
        );
        let measured = crossings[crossings.len() - 1] - crossings[crossings.len() - 2];
        let theta = linear::rotation_angle(&linear::step_matrix(integrator, dt as f64, &a));
        let method_period = 2.0 * std::f64::consts::PI * dt as f64 / theta;
        // Linear interpolation of a sinusoid of angular frequency omega' between samples h apart
        // misplaces its zero by at most omega'^2 h^3 / 8, at each of the two crossings. The
        // crossing times also carry the rounding of the positions: what one period's steps add
        // to s (a unit roundoff of s0 per step; uncorrelated from step to step, so it adds up
        // like a random walk, taken at 4 sigma: 4 sqrt(n) u s0; the worst case n u s0 would be
        // 6x wider), over the slope A omega.
        let w = theta / dt as f64;
        let interpolation = 2.0 * w * w * (dt as f64).powi(3) / 8.0;
        let per_period = period / dt as f64;
        let rounding =
            4.0 * per_period.sqrt() * crate::common::EPS as f64 * s0 as f64 / (amplitude * omega);
        let bound = (method_period - period).abs() + interpolation + rounding;
        let err = (measured - period).abs();
        eprintln!(
            "period {}: error {err:e} s, bound {bound:e} s (method's own {:e})",
            integrator.name(),
            (method_period - period).abs()
        );
        assert!(
            err <= bound,
            "{}: period {measured} vs 2 pi sqrt(m / 2ks) = {period}: error {err:e} > the method's period error {:e} + interpolation {interpolation:e} + rounding {rounding:e}",
            integrator.name(),
            (method_period - period).abs()
        );
        assert!(
            (measured - method_period).abs() <= interpolation + rounding,
            "{}: period {measured} is not the method's own 2 pi h / theta = {method_period}",
            integrator.name()
        );
    }
}

/// A circular orbit of radius 2 m around an attractor with G = 0.25 and M = 400 (so G M = 100:
/// the force must use G times M, not M alone), for one period, on every integrator. The bound
/// is the method's own error on this orbit (its exact-arithmetic trajectory from
/// `common::reference`, against the exact rotation) plus f32 rounding, and that own error is in
/// turn checked against the method's theory: explicit Euler and midpoint spiral out, RK4 loses
/// a little phase, and symplectic Euler's error stays second order (see below).
pub fn circular_orbit_returns_after_one_period(make: MakeEngine) {
    let (g_const, mass, r) = (0.25f32, 400.0f32, 2.0f64);
    let gm = (g_const * mass) as f64;
    let v = (gm / r).sqrt();
    let omega = v / r;
    let period = 2.0 * std::f64::consts::PI / omega;
    let x0 = DVec3::new(r, 0.0, 0.0);
    let v0 = DVec3::new(0.0, 0.0, v);
    for integrator in Integrator::FIXED {
        let h = linear_test_dt(integrator) as f64;
        let steps = (period / h).round() as u64;
        let t = steps as f64 * h;
        let mut att = Attractor::new(Vec3::ZERO, mass);
        att.g_const = g_const;
        let scene = Scene::builder()
            .dt(h as f32)
            .integrator(integrator)
            .particle(ParticleInit::new(x0.as_vec3(), 1.0).with_velocity(v0.as_vec3()))
            .attractor(att)
            .build()
            .unwrap();
        let mut engine = make(&scene);
        engine.step(steps).unwrap();
        let got = Vec3::from_array(engine.particles().unwrap()[0].position).as_dvec3();
        let reference = reference::run(integrator, h, steps, x0, v0, |x, _| {
            -gm * x / x.length().powi(3)
        });
        let method = reference.last().unwrap().0;
        let exact = DVec3::new(r * (omega * t).cos(), 0.0, r * (omega * t).sin());
        let own = (method - exact).length();
        // f32 rounding: a unit roundoff of r per step; on an orbit an energy error also shifts
        // the period (Kepler's third law), so an error made at step k grows by (3/2) omega t
        // by the end: n u r (1 + 3/2 omega T), the worst case.
        let floor = rounding_floor(steps, r) * (1.0 + 1.5 * omega * t);
        let err = (got - exact).length();
        eprintln!(
            "orbit {}: h omega = {:.3}, error {err:e} m, method's own {own:e} m, rounding floor {floor:e} m, engine - method {:e} m",
            integrator.name(),
            h * omega,
            (got - method).length()
        );
        assert!(
            err <= own + floor,
            "{}: orbit error {err:e} m exceeds the method's own {own:e} m + rounding {floor:e} m",
            integrator.name()
        );
        assert!(
            (got - method).length() <= floor,
            "{}: the engine ended {:e} m from this method's exact-arithmetic orbit (rounding floor {floor:e}): it follows another update",
            integrator.name(),
            (got - method).length()
        );
        assert!(
            got.y.abs() <= floor,
            "{}: stays in its plane",
            integrator.name()
        );
        // The method's own error against its theory. Symplectic Euler's positions are those of
        // velocity Verlet started with v0 + h/2 a(x0): a radial kick of h omega v / 2, and
        // Verlet's discrete circle needs a tangential speed v (1 - (h omega)^2 / 8). Both put
        // it on an orbit of higher energy whose period is longer by 3/8 (h omega)^2 each
        // (Kepler's third law), while Verlet's rotation per step runs ahead by (h omega)^2 / 24:
        // after one period it lags by 2 pi r (17/24) (h omega)^2, to leading order.
        let hw = h * omega;
        if matches!(
            integrator,
            Integrator::SymplecticEuler | Integrator::ImplicitEuler
        ) {
            let theory = 2.0 * std::f64::consts::PI * r * (17.0 / 24.0) * hw * hw;
            assert!(
                (own - theory).abs() <= 0.1 * theory,
                "symplectic Euler's own orbit error {own:e} m is not its second-order lag {theory:e} m"
            );
        } else {
            // Global error r (h omega)^p per unit of omega t, growing with (omega T)^2 on an
            // anisochronous orbit (an energy error shifts the period), constant 2.
            let p = integrator.order() as i32;
            let theory = 2.0 * r * hw.powi(p) * (omega * t).powi(2);
            assert!(
                own <= theory,
                "{}: own error {own:e} m > {theory:e} m",
                integrator.name()
            );
        }
    }
}

pub fn softened_and_min_distance_attractor(make: MakeEngine) {
    // G = 2 and M = 25: the force is G M m, so G and M must both enter.
    let (gm, eps, dt) = (50.0f32, 0.5f32, 1e-3f32);
    let mut att = Attractor::new(Vec3::ZERO, 25.0);
    att.g_const = 2.0;
    att.softening = eps;
    att.min_distance = 0.1;
    let inside = Vec3::new(0.05, 0.0, 0.0);
    let outside = Vec3::new(0.0, 0.3, 0.4);
    // Exactly at min_distance (|S - x|^2 == min_distance^2 in f32): no force either.
    let boundary = Vec3::new(0.0, 0.0, 0.1);
    let scene = Scene::builder()
        .dt(dt)
        .integrator(Integrator::Euler)
        .particle(ParticleInit::new(inside, 1.0))
        .particle(ParticleInit::new(outside, 2.0))
        .particle(ParticleInit::new(boundary, 1.0))
        .attractor(att)
        .build()
        .unwrap();
    let mut engine = make(&scene);
    engine.step(1).unwrap();
    let s = engine.particles().unwrap();
    assert_eq!(
        Vec3::from_array(s[0].position),
        inside,
        "inside min_distance: no force"
    );
    assert_eq!(Vec3::from_array(s[0].velocity), Vec3::ZERO);
    assert_eq!(
        Vec3::from_array(s[2].velocity),
        Vec3::ZERO,
        "at min_distance exactly: no force"
    );
    // Euler: v1 = dt a, a = G M (S - x) / (|S - x|^2 + eps^2)^{3/2}.
    let r2 = outside.length_squared() as f64;
    let a = -(outside.as_dvec3()) * gm as f64 / (r2 + (eps * eps) as f64).powf(1.5);
    let v1 = (a * dt as f64).as_vec3();
    let got = Vec3::from_array(s[1].velocity);
    assert!(
        (got - v1).length() <= 16.0 * crate::common::EPS * v1.length(),
        "Plummer force: {got} vs {v1}"
    );
}

/// The first bounce of a particle dropped from height `h0` above a plane with restitution `r`,
/// in one dimension along the plane's normal under gravity `g_n` toward it, as the method and
/// the engine's response do it in exact arithmetic: the method's stages, with the contact of
/// every stage (a stage state on or below the plane has the pressing force cancelled, less
/// up to m v_n / h when it moves out), and after the step in which it crossed, the normal
/// speed it had at the plane, sqrt(v_n^2 - 2 g_n s) for a step that took it s past it,
/// reflected with r (or 0 below the rest speed), and back onto the plane.
/// Returns (the apex after the bounce, the impact speed at detection, the step of the bounce,
/// the step of the apex).
fn method_bounce(
    integrator: Integrator,
    h: f64,
    g_n: f64,
    h0: f64,
    r: f64,
    rest: f64,
) -> (f64, f64, u64, u64) {
    let gravity = |y: DVec3, v: DVec3| {
        // Contact only on the plane (Plane::in_contact; the band is 0 in exact arithmetic): a
        // stage past it is free flight.
        let a = if y.y != 0.0 {
            -g_n
        } else if v.y > 0.0 {
            -(v.y / h).min(g_n)
        } else {
            0.0
        };
        DVec3::new(0.0, a, 0.0)
    };
    let (mut y, mut v) = (DVec3::new(0.0, h0, 0.0), DVec3::ZERO);
    let mut impact = None;
    let (mut apex, mut apex_step) = (0f64, 0u64);
    for k in 1..100_000 {
        (y, v) = reference::step(integrator, h, y, v, &gravity);
        if impact.is_none() && y.y <= 0.0 {
            // The response reflects the velocity that matches the position,
            // v + lag h a (Integrator::velocity_lag), and adds the lag back.
            let vn = v.y;
            let lag = integrator.velocity_lag() as f64 * h * g_n;
            let un = vn - lag;
            let crossing = (un * un - 2.0 * g_n * -y.y).max(0.0).sqrt();
            impact = Some((-vn, k));
            v.y = if crossing < rest {
                0.0
            } else {
                r * crossing + lag
            };
            y.y = 0.0;
        } else if let Some((speed, bounce)) = impact {
            if y.y > apex {
                (apex, apex_step) = (y.y, k);
            }
            if v.y <= 0.0 {
                return (apex, speed, bounce, apex_step);
            }
        }
    }
    panic!("no apex");
}

/// A drop onto a plane: the apex after the first bounce is r^2 h, for r = 0.3, 0.5 and 0.9
/// (r = 0.5 alone cannot tell r from 1 - r), on the ground and on 20 degree planes whose normals
/// are given with lengths 2 and 0.001, with every integrator. The bound is what the method and
/// the response do in exact arithmetic (`method_bounce`: the crossing is seen up to a step's
/// travel deep and reflected with the speed it had at the plane, and the apex is sampled at
/// whole steps) plus rounding. That in turn is r^2 h to within the sampling's g dt^2 / 8 for
/// the methods exact in free flight (midpoint, RK4); the first-order ones add their free-flight
/// energy error, up to r^2 v dt, and their position error g t dt.
pub fn bounce_apex_is_r_squared_drop_height(make: MakeEngine) {
    let (h0, dt) = (1.0f64, 1e-3f32);
    let planes = [
        ("ground", 0f32, 1.0f32),
        ("20 degrees, |N| = 2", 20f32.to_radians(), 2.0),
        ("20 degrees, |N| = 0.001", 20f32.to_radians(), 0.001),
    ];
    for (name, tilt, normal_scale) in planes {
        let n = Vec3::new(tilt.sin(), tilt.cos(), 0.0);
        let g_n = (G * tilt.cos()) as f64;
        for r in [0.3f32, 0.5, 0.9] {
            for integrator in Integrator::FIXED {
                let start = (n * h0 as f32).as_dvec3();
                let scene = Scene::builder()
                    .dt(dt)
                    .integrator(integrator)
                    .particle(ParticleInit::new(start.as_vec3(), 1.0))
                    .gravity(down())
                    .plane(Plane::new(Vec3::ZERO, n * normal_scale).with_restitution(r))
                    .build()
                    .unwrap();
                let rest = (motes::plan::rest_speed(&scene, scene.dt) / (1.0 - r.min(0.95))) as f64;
                let (model, v_impact, bounce, apex_step) =
                    method_bounce(integrator, dt as f64, g_n, h0, r as f64, rest);
                let expected = (r * r) as f64 * h0;
                let t_fall = (2.0 * h0 / g_n).sqrt();
                let flight = if integrator.order() == 1 {
                    2.0 * g_n * t_fall * dt as f64
                } else {
                    0.0
                };
                let physics = (r * r) as f64 * v_impact * dt as f64
                    + flight
                    + g_n * (dt as f64).powi(2) / 8.0;
                assert!(
                    (model - expected).abs() <= physics,
                    "{name} r = {r} {}: the method's apex {model} is not within {physics} of r^2 h = {expected}",
                    integrator.name()
                );
                // Just past the bounce in one go (it must have bounced), then step by step
                // through the steps around the method's apex.
                let mut engine = make(&scene);
                let height =
                    |p: &motes::layout::Particle| Vec3::from_array(p.position).dot(n) as f64;
                engine.step(bounce + 1).unwrap();
                let p = engine.particles().unwrap()[0];
                assert!(
                    height(&p) >= -1e-6,
                    "{name} r = {r} {}: below the plane",
                    integrator.name()
                );
                assert!(
                    Vec3::from_array(p.velocity).dot(n) > 0.0,
                    "{name} r = {r} {}: did not bounce at step {bounce}",
                    integrator.name()
                );
                let near = apex_step.saturating_sub(4).max(bounce + 1);
                engine.step(near - (bounce + 1)).unwrap();
                let mut apex = f64::NEG_INFINITY;
                for _ in near..apex_step + 4 {
                    engine.step(1).unwrap();
                    apex = apex.max(height(&engine.particles().unwrap()[0]));
                }
                let max_steps = apex_step + 4;
                let floor = rounding_floor(max_steps, 2.0 * h0);
                eprintln!(
                    "apex {name} r = {r} {}: engine {apex}, method {model}, r^2 h {expected}, |engine - r^2 h| / bound {:.3}",
                    integrator.name(),
                    (apex - expected).abs() / ((model - expected).abs() + floor)
                );
                assert!(
                    (apex - model).abs() <= floor,
                    "{name} r = {r} {}: apex {apex} vs the method's {model} (rounding floor {floor:e}): the response differs from v -> -r v",
                    integrator.name()
                );
            }
        }
    }
}

pub fn resting_particle_stays_for_10000_steps(make: MakeEngine) {
    for integrator in Integrator::FIXED {
        let start = Vec3::new(0.25, 0.0, -0.5);
        let scene = Scene::builder()
            .dt(1e-3)
            .integrator(integrator)
            .particle(ParticleInit::new(start, 1.0))
            .gravity(down())
            .plane(ground(0.5, 0.3))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        engine.step(10_000).unwrap();
        let p = engine.particles().unwrap()[0];
        assert_eq!(
            p.position,
            start.to_array(),
            "{}: resting particle moved",
            integrator.name()
        );
        assert_eq!(
            p.velocity,
            [0.0; 3],
            "{}: resting particle has speed",
            integrator.name()
        );
    }
}

pub fn dropped_particle_comes_to_rest(make: MakeEngine) {
    for integrator in Integrator::FIXED {
        let scene = Scene::builder()
            .dt(1e-3)
            .integrator(integrator)
            .particle(ParticleInit::new(Vec3::new(0.0, 0.05, 0.0), 1.0))
            .gravity(down())
            .plane(ground(0.5, 0.3))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        engine.step(1500).unwrap();
        let settled = engine.particles().unwrap()[0];
        assert_eq!(
            settled.position[1],
            0.0,
            "{}: on the plane",
            integrator.name()
        );
        assert_eq!(
            settled.velocity,
            [0.0; 3],
            "{}: at rest, not micro-bouncing",
            integrator.name()
        );
        engine.step(1000).unwrap();
        assert_eq!(
            engine.particles().unwrap()[0],
            settled,
            "{}: stays at rest",
            integrator.name()
        );
    }
}

pub fn sliding_particle_stops_at_friction_distance(make: MakeEngine) {
    let (v0, kf, dt) = (2.0f32, 0.5f32, 1e-3f32);
    let distance = v0 * v0 / (2.0 * kf * G);
    let t_stop = v0 / (kf * G);
    let stop_step = (t_stop / dt).ceil() as u64;
    let steps = 1000u64;
    for integrator in Integrator::FIXED {
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(Vec3::ZERO, 0.5).with_velocity(Vec3::new(v0, 0.0, 0.0)))
            .gravity(down())
            .plane(ground(0.0, kf))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        let mut prev_x = 0f32;
        let mut x_after_stop = None;
        trajectory(engine.as_mut(), steps, |s, state| {
            let p = state[0];
            assert!(
                p.position[0] >= prev_x,
                "{}: friction reversed the motion at step {s}",
                integrator.name()
            );
            assert!(
                p.velocity[0] >= 0.0,
                "{}: velocity reversed at step {s}",
                integrator.name()
            );
            assert_eq!(
                (p.position[1], p.velocity[1]),
                (0.0, 0.0),
                "stays on the plane"
            );
            prev_x = p.position[0];
            if s == stop_step + 20 {
                x_after_stop = Some(p.position[0]);
            }
        });
        let p = engine.particles().unwrap()[0];
        let tol = v0 * dt + 4.0 * rounding_floor(steps, distance as f64) as f32;
        assert!(
            (p.position[0] - distance).abs() <= tol,
            "{}: slid {} vs v0^2 / (2 kf g) = {distance} (tolerance {tol})",
            integrator.name(),
            p.position[0]
        );
        assert!(
            p.velocity[0] <= 1e-6,
            "{}: still moving at {}",
            integrator.name(),
            p.velocity[0]
        );
        let settled = x_after_stop.unwrap();
        assert!(
            p.position[0] - settled <= 1e-5,
            "{}: crept {} after stopping",
            integrator.name(),
            p.position[0] - settled
        );
    }
}

pub fn pinned_particles_never_move(make: MakeEngine) {
    let text = r#"
        [simulation]
        dt = 0.001
        integrator = "rk4"
        [[particles]]
        grid = { origin = [0.0, 1.0, 0.0], u = [0.1, 0.0, 0.0], v = [0.0, 0.0, 0.1], nu = 6, nv = 5 }
        mass = 0.02
        velocity = [0.3, 0.0, 0.0]
        springs = { ks = 100.0, kd = 0.2, shear = true }
        pinned = [[0, 0], [5, 0]]
        [gravity]
        [[planes]]
        point = [0.0, 0.5, 0.0]
        normal = [0.0, 1.0, 0.0]
        friction = 0.2
    "#;
    let scene = motes::scene::file::parse(text, "pinned.toml").unwrap();
    let before = lower(&scene).particles;
    // A pinned particle's velocity is zeroed at load, the group's velocity notwithstanding.
    for id in [0usize, 5] {
        assert_eq!(
            before[id].velocity, [0.0; 3],
            "pinned particle {id} moves at load"
        );
        assert_eq!(
            scene.particles[id].velocity,
            Vec3::ZERO,
            "the scene says it moves"
        );
    }
    assert_eq!(before[1].velocity, [0.3, 0.0, 0.0]);
    let mut engine = make(&scene);
    engine.step(800).unwrap();
    let after = engine.particles().unwrap();
    for id in [0usize, 5] {
        assert_eq!(
            after[id].position, before[id].position,
            "pinned particle {id} moved"
        );
        assert_eq!(after[id].velocity, [0.0; 3]);
    }
    let moved =
        Vec3::from_array(after[29].position).distance(Vec3::from_array(before[29].position));
    assert!(moved > 0.05, "the free corner swung, moved {moved}");
    assert!(
        after.iter().all(|p| p.position[1] >= 0.5),
        "no particle below the plane"
    );
}

pub fn zero_length_spring_adds_no_force(make: MakeEngine) {
    let x = Vec3::new(1.0, 2.0, 3.0);
    let scene = Scene::builder()
        .dt(1e-3)
        .particle(ParticleInit::new(x, 1.0))
        .particle(ParticleInit::new(x, 1.0))
        .spring(Spring::new(0, 1, 100.0, 1.0).with_rest_length(1.0))
        .build()
        .unwrap();
    let mut engine = make(&scene);
    engine.step(10).unwrap();
    for p in engine.particles().unwrap() {
        assert_eq!(p.position, x.to_array());
        assert_eq!(p.velocity, [0.0; 3]);
    }
}

pub fn non_finite_state_names_step_and_particle(make: MakeEngine) {
    // Particle 1 gains 1e37 m per step from 3e38: it passes f32::MAX (3.4028e38) at step 5.
    let scene = Scene::builder()
        .dt(1.0)
        .integrator(Integrator::Euler)
        .particle(ParticleInit::new(Vec3::ZERO, 1.0))
        .particle(
            ParticleInit::new(Vec3::new(3.0e38, 0.0, 0.0), 1.0)
                .with_velocity(Vec3::new(1.0e37, 0.0, 0.0)),
        )
        .build()
        .unwrap();
    let mut engine = make(&scene);
    match engine.step(10) {
        Err(Error::NonFinite { step, particle, .. }) => {
            assert_eq!((step, particle), (5, 1));
        }
        other => panic!("expected a non-finite error, got {other:?}"),
    }
}

pub fn bounces_come_to_rest_for_every_restitution(make: MakeEngine) {
    for integrator in Integrator::FIXED {
        for r in [0.0f32, 0.5, 0.9] {
            let scene = Scene::builder()
                .dt(1e-3)
                .integrator(integrator)
                .particle(ParticleInit::new(Vec3::new(0.0, 0.02, 0.0), 1.0))
                .gravity(down())
                .plane(ground(r, 0.0))
                .build()
                .unwrap();
            let mut engine = make(&scene);
            engine.step(3_000).unwrap();
            let p = engine.particles().unwrap()[0];
            assert_eq!(
                (p.position[1], p.velocity[1]),
                (0.0, 0.0),
                "{} r = {r}: still bouncing",
                integrator.name()
            );
        }
    }
}

/// A plane tilted by `theta` from horizontal (its downhill direction at azimuth `phi`), given
/// through `point` with its normal scaled by `normal_scale` (the engine normalises it), and a
/// start position `x0` on it.
#[derive(Clone, Copy, Debug)]
pub struct Incline {
    pub name: &'static str,
    pub theta: f32,
    pub phi: f32,
    /// The point the plane is given through, relative to `x0`.
    pub point_offset: Vec3,
    pub normal_scale: f32,
    /// Where the particle starts (on the plane, up to rounding).
    pub x0: Vec3,
}

impl Incline {
    pub fn normal(&self) -> Vec3 {
        let (t, p) = (self.theta as f64, self.phi as f64);
        glam::DVec3::new(t.sin() * p.cos(), t.cos(), t.sin() * p.sin()).as_vec3()
    }
    /// Unit vector down the slope (gravity's direction in the plane).
    pub fn downhill(&self) -> Vec3 {
        let n = self.normal().as_dvec3();
        let g = glam::DVec3::new(0.0, -1.0, 0.0);
        (g - g.dot(n) * n).normalize().as_vec3()
    }
    pub fn plane(&self, restitution: f32, friction: f32) -> Plane {
        Plane::new(
            self.x0 + self.point_offset,
            self.normal() * self.normal_scale,
        )
        .with_restitution(restitution)
        .with_friction(friction)
    }
    /// The orientations every incline test runs on: through the origin, through a point far
    /// from the origin (the plane still passes by the particle), far from the origin itself,
    /// and with normals of length 2 and 0.001.
    pub fn variants(theta: f32) -> Vec<Incline> {
        let base = Incline {
            name: "through the origin",
            theta,
            phi: 0.7,
            point_offset: Vec3::ZERO,
            normal_scale: 1.0,
            x0: Vec3::ZERO,
        };
        let along = |i: &Incline, s: f32| {
            let n = i.normal();
            let t1 = n.cross(Vec3::new(0.3, 0.1, 1.0)).normalize();
            t1 * s
        };
        vec![
            base,
            Incline {
                name: "through a point 1000 m away",
                point_offset: along(&base, 1000.0),
                ..base
            },
            Incline {
                name: "100 m from the origin",
                x0: glam::DVec3::new(60.0, -40.0, 70.0).as_vec3(),
                phi: 2.1,
                ..base
            },
            Incline {
                name: "normal of length 2",
                normal_scale: 2.0,
                phi: -1.3,
                x0: Vec3::new(0.3, 0.2, -0.4),
                ..base
            },
            Incline {
                name: "normal of length 0.001",
                normal_scale: 0.001,
                phi: 3.0,
                x0: Vec3::new(-0.5, 1.0, 0.25),
                ..base
            },
        ]
    }
}

/// The particle starts on the plane as the engine stores it (its f32 point and normal round
/// the plane a little away from `x0`): `x0` projected in f64.
fn incline_scene(incline: &Incline, integrator: Integrator, dt: f32, v0: Vec3, kf: f32) -> Scene {
    let plane = incline.plane(0.3, kf);
    let stored = Scene::builder()
        .particle(ParticleInit::new(incline.x0, 1.0))
        .plane(plane)
        .build()
        .unwrap();
    let stored = motes::plan::plane(&stored.planes[0]);
    let n = Vec3::from_array(stored.normal).as_dvec3();
    let x = incline.x0.as_dvec3();
    let start = (x - (n.dot(x) - stored.offset as f64) * n).as_vec3();
    Scene::builder()
        .dt(dt)
        .integrator(integrator)
        .particle(ParticleInit::new(start, 0.7).with_velocity(v0))
        .gravity(down())
        .plane(plane)
        .build()
        .unwrap()
}

/// Released at rest on a 30 degree incline with k_f = 0.2 < tan 30: slides with
/// a = g (sin t - k_f cos t) (3.206 m/s^2), on every plane orientation and integrator.
pub fn incline_slide_accelerates_at_g_sin_minus_kf_cos(make: MakeEngine) {
    let (theta, kf, dt, steps) = (30f32.to_radians(), 0.2f32, 1e-3f32, 500u64);
    let exact = G * (theta.sin() - kf * theta.cos());
    let t = steps as f32 * dt;
    for incline in Incline::variants(theta) {
        for integrator in Integrator::FIXED {
            let scene = incline_scene(&incline, integrator, dt, Vec3::ZERO, kf);
            let mut engine = make(&scene);
            engine.step(steps).unwrap();
            let p = engine.particles().unwrap()[0];
            let x = Vec3::from_array(p.position);
            let x0 = Vec3::from_array(lower(&scene).particles[0].position);
            let s = (x - x0).dot(incline.downhill());
            // x_n = a dt^2 n (n - 1) / 2 for explicit Euler's lag: 1/n = 0.2% relative at most.
            let a = 2.0 * s / (t * t);
            assert!(
                (a - exact).abs() <= 0.01 * exact,
                "{} {}: slid with a = {a} m/s^2, expected g (sin t - k_f cos t) = {exact}",
                incline.name,
                integrator.name()
            );
            let speed = Vec3::from_array(p.velocity).dot(incline.downhill());
            assert!(
                (speed - exact * t).abs() <= 0.01 * exact * t,
                "{} {}: speed {speed} after {t} s, expected {}",
                incline.name,
                integrator.name(),
                exact * t
            );
            let depth = motes::plan::plane(&scene.planes[0]).depth(p.position);
            assert!(
                depth.abs()
                    <= motes::plan::plane(&scene.planes[0])
                        .band(p.position, motes::layout::reach(dt, p.velocity)),
                "{} {}: left the plane by {depth} m",
                incline.name,
                integrator.name()
            );
        }
    }
}

/// Coulomb friction is bounded by k_f times the normal force the plane actually exerts,
/// also on a particle leaving it: sliding at 2 m/s along a rough plane (k_f 0.5 and 1) with
/// gravity pressing straight into it, and leaving it at v_n = 5 mm/s (the plane still holds
/// part of the pressing force, m (g - v_n / dt)) or 3 m/s (it holds nothing). In every step
/// the friction impulse, m |dv along the plane|, is at most k_f times the normal impulse,
/// m (dv_n + g dt) (for any Runge-Kutta stage weights each stage's friction is k_f times that
/// stage's normal force; the collision response's rest impulse adds normal impulse with no
/// friction, docs/physics.md), and for the one-stage methods in the launch step it is exactly that.
/// Fast, the particle feels neither. Five steps on planes of three orientations, every
/// integrator; each velocity difference rounds by a few ulps of |v|.
pub fn friction_is_k_f_times_the_normal_force_leaving_too(make: MakeEngine) {
    let dt = 1e-3f32;
    for n in [
        Vec3::Y,
        Vec3::new(0.3, 1.0, -0.2).normalize(),
        Vec3::new(-1.0, 0.2, 0.6).normalize(),
    ] {
        let t = n.any_orthonormal_vector();
        for v_n in [0.005f32, 3.0] {
            for friction in [0.5f32, 1.0] {
                for integrator in Integrator::FIXED {
                    let point = Vec3::new(0.4, -0.2, 1.1);
                    let scene = Scene::builder()
                        .dt(dt)
                        .integrator(integrator)
                        .particle(ParticleInit::new(point, 1.0).with_velocity(v_n * n + 2.0 * t))
                        .gravity(-G * n)
                        .plane(Plane::new(point, n).with_friction(friction))
                        .build()
                        .unwrap();
                    let what = format!(
                        "normal {n}, leaving at {v_n} m/s, k_f {friction}, {}",
                        integrator.name()
                    );
                    let (n64, t64) = (n.as_dvec3(), t.as_dvec3());
                    let mut before =
                        Vec3::from_array(lower(&scene).particles[0].velocity).as_dvec3();
                    let mut engine = make(&scene);
                    for step in 1..=5 {
                        engine.step(1).unwrap();
                        let v =
                            Vec3::from_array(engine.particles().unwrap()[0].velocity).as_dvec3();
                        let dv = v - before;
                        let normal = dv.dot(n64) + G as f64 * dt as f64;
                        let slip = -dv.dot(t64);
                        let ulps = 8.0 * f32::EPSILON as f64 * v.length();
                        let limit = friction as f64 * normal;
                        let exact = step == 1 && integrator.stages() == 1;
                        assert!(
                            slip >= -ulps
                                && slip <= limit + ulps
                                && (!exact || (slip - limit).abs() <= ulps),
                            "{what}: step {step}: friction impulse {slip:e}, k_f times the \
                             normal impulse {limit:e} (allowed {ulps:e})"
                        );
                        if v_n > 1.0 {
                            assert!(
                                normal.abs() <= ulps,
                                "{what}: step {step}: normal impulse {normal:e}"
                            );
                        }
                        before = v;
                    }
                }
            }
        }
    }
}

/// Launched down a 10 degree incline (tan t < k_f = 0.5) at v0 = 2 m/s: stops after
/// v0^2 / (2 g (k_f cos t - sin t)) within v0 dt, never reverses, and stays stopped.
pub fn incline_launch_stops_at_friction_distance(make: MakeEngine) {
    let (theta, kf, dt, v0) = (10f32.to_radians(), 0.5f32, 1e-3f32, 2.0f32);
    let decel = G * (kf * theta.cos() - theta.sin());
    let distance = v0 * v0 / (2.0 * decel);
    let t_stop = v0 / decel;
    let chunk = 25u64;
    let chunks = (1.5 * t_stop / dt) as u64 / chunk + 4;
    for incline in Incline::variants(theta) {
        for integrator in Integrator::FIXED {
            let d = incline.downhill();
            let scene = incline_scene(&incline, integrator, dt, d * v0, kf);
            let mut engine = make(&scene);
            let x0 = Vec3::from_array(lower(&scene).particles[0].position);
            let mut prev = 0f32;
            for c in 1..=chunks {
                engine.step(chunk).unwrap();
                let p = engine.particles().unwrap()[0];
                let s = (Vec3::from_array(p.position) - x0).dot(d);
                assert!(
                    s >= prev - 1e-6 * (1.0 + incline.x0.length()),
                    "{} {}: moved back uphill at step {}",
                    incline.name,
                    integrator.name(),
                    c * chunk
                );
                prev = s;
            }
            let p = engine.particles().unwrap()[0];
            let s = (Vec3::from_array(p.position) - x0).dot(d);
            let tol = v0 * dt
                + 4.0
                    * rounding_floor(chunks * chunk, (distance + incline.x0.length()) as f64)
                        as f32;
            assert!(
                (s - distance).abs() <= tol,
                "{} {}: stopped after {s} m, expected v0^2 / (2 g (k_f cos t - sin t)) = {distance} (tolerance {tol})",
                incline.name,
                integrator.name()
            );
            let speed = Vec3::from_array(p.velocity).length();
            assert!(
                speed <= 1e-6,
                "{} {}: still moving at {speed} m/s",
                incline.name,
                integrator.name()
            );
        }
    }
}

/// At rest on a 15 degree incline with k_f = 0.5 > tan 15: static friction holds it, within
/// 1e-6 m over 10,000 steps, on every orientation whose particle sits near the origin (an f32
/// position 100 m out is itself only good to 8e-6 m).
pub fn incline_resting_particle_stays_put(make: MakeEngine) {
    let (theta, kf, dt) = (15f32.to_radians(), 0.5f32, 1e-3f32);
    for incline in Incline::variants(theta) {
        if incline.x0.length() > 10.0 {
            continue;
        }
        for integrator in Integrator::FIXED {
            let scene = incline_scene(&incline, integrator, dt, Vec3::ZERO, kf);
            let start = Vec3::from_array(lower(&scene).particles[0].position);
            let mut engine = make(&scene);
            engine.step(10_000).unwrap();
            let p = engine.particles().unwrap()[0];
            let moved = (Vec3::from_array(p.position) - start).length();
            assert!(
                moved <= 1e-6,
                "{} {}: a particle at rest on a slope shallower than its friction angle moved {moved} m in 10,000 steps",
                incline.name,
                integrator.name()
            );
        }
    }
}

/// The error of a run that goes non-finite: (step, particle, position, velocity).
fn non_finite_report(
    make: MakeEngine,
    scene: &Scene,
    steps: u64,
) -> (u64, u32, [f32; 3], [f32; 3]) {
    let mut engine = make(scene);
    match engine.step(steps) {
        Err(Error::NonFinite {
            step,
            particle,
            position,
            velocity,
        }) => {
            assert_eq!(
                engine.steps_done(),
                step,
                "steps_done stops at the failing step"
            );
            (step, particle, position, velocity)
        }
        other => panic!("expected a non-finite error, got {other:?}"),
    }
}

/// Two components agree: the same kind of non-finite value, or finite and within `rel`.
fn same_value(a: f32, b: f32, rel: f32) -> bool {
    if a.is_nan() || b.is_nan() {
        a.is_nan() && b.is_nan()
    } else if a.is_infinite() || b.is_infinite() {
        a == b
    } else {
        (a - b).abs() <= rel * a.abs().max(b.abs())
    }
}

/// A spring with h omega = 100 under explicit Euler grows about 100-fold per step: it
/// overflows mid-batch, and the steps after it turn inf into NaN. The error names the step,
/// the particle and the state *at that step*, the same as the CPU reference reports (to the
/// relative rounding 30 amplifying steps can leave: 1e-4).
pub fn non_finite_report_shows_the_failing_steps_state(make: MakeEngine) {
    let (m, dt) = (1.0f32, 0.1f32);
    let ks = 0.5 * m * (100.0f32 / dt).powi(2);
    let scene = Scene::builder()
        .dt(dt)
        .integrator(Integrator::Euler)
        .particle(ParticleInit::new(Vec3::ZERO, m))
        .particle(ParticleInit::new(Vec3::new(0.0, 0.0, 1.5), m))
        .particle(ParticleInit::new(Vec3::new(3.0, 0.0, 0.0), m))
        .spring(Spring::new(0, 1, ks, 0.0).with_rest_length(1.0))
        .build()
        .unwrap();
    let expected = non_finite_report(crate::common::cpu, &scene, 60);
    let got = non_finite_report(make, &scene, 60);
    assert!(
        expected.0 > 3 && expected.0 < 60,
        "fails mid-batch: {expected:?}"
    );
    assert_eq!(
        (got.0, got.1),
        (expected.0, expected.1),
        "step and particle"
    );
    let finite_seen = expected.2.iter().chain(&expected.3).any(|c| c.is_finite());
    assert!(
        finite_seen,
        "the failing step still has finite components: {expected:?}"
    );
    for k in 0..3 {
        assert!(
            same_value(got.2[k], expected.2[k], 1e-4) && same_value(got.3[k], expected.3[k], 1e-4),
            "state at the failing step: got {got:?}, the CPU reference reports {expected:?}"
        );
    }
}

/// Particle 2 runs past f32::MAX only at step 300, in the second 256-step submission.
pub fn non_finite_detected_after_the_first_submission(make: MakeEngine) {
    let v = 1.0e35f32;
    let x0 = f32::MAX - 299.5 * v;
    // The step at which x0 + k v (f32 arithmetic, as the engines do it) overflows.
    let mut x = x0;
    let mut expected = 0u64;
    for k in 1..=1000u64 {
        x += v;
        if x.is_infinite() {
            expected = k;
            break;
        }
    }
    assert!(
        expected > 256,
        "overflows after the first submission ({expected})"
    );
    let scene = Scene::builder()
        .dt(1.0)
        .integrator(Integrator::SymplecticEuler)
        .particle(ParticleInit::new(Vec3::ZERO, 1.0))
        .particle(ParticleInit::new(Vec3::ONE, 1.0))
        .particle(ParticleInit::new(Vec3::new(x0, 0.0, 0.0), 1.0).with_velocity(Vec3::X * v))
        .build()
        .unwrap();
    let (step, particle, position, velocity) = non_finite_report(make, &scene, 600);
    assert_eq!((step, particle), (expected, 2));
    assert_eq!(position[0], f32::INFINITY);
    assert_eq!(velocity, [v, 0.0, 0.0]);
}

/// Particle 5 goes non-finite at step 12, particle 3 at step 10 and particle 4 also at step
/// 10: the first step wins, and within it the lowest id.
pub fn non_finite_first_step_then_lowest_id(make: MakeEngine) {
    let v = 1.0e37f32;
    let at = |k: f32| f32::MAX - (k - 0.5) * v;
    let mut b = Scene::builder().dt(1.0).integrator(Integrator::Euler);
    for _ in 0..3 {
        b = b.particle(ParticleInit::new(Vec3::ZERO, 1.0));
    }
    for k in [10.0f32, 10.0, 12.0] {
        b = b.particle(
            ParticleInit::new(Vec3::new(0.0, at(k), 0.0), 1.0).with_velocity(Vec3::Y * v),
        );
    }
    let scene = b.build().unwrap();
    let (step, particle, _, _) = non_finite_report(make, &scene, 40);
    assert_eq!((step, particle), (10, 3));
}

/// An asymmetric 3-D network: 9 particles of masses from 0.3 to 3 kg, 16 springs of different
/// stiffness, damping and rest length, random velocities, no external force. Total momentum is
/// conserved to rounding under every integrator (each spring force is computed so that
/// F_j = -F_i exactly; what is left is the rounding of each particle's own update, one unit
/// roundoff of m |v| per component per step). Symplectic Euler also conserves angular
/// momentum about the origin to rounding (springs are central forces, and
/// x1 x p1 = x0 x p1 = x0 x p0 + h x0 x F(x0) sums to L0); the other methods only to their
/// truncation error.
pub fn spring_network_conserves_momentum(make: MakeEngine) {
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut b = Scene::builder().dt(1e-3);
    let n = 9u32;
    for _ in 0..n {
        let x = Vec3::new(next(), next(), next()) * 2.0 - Vec3::ONE;
        let v = Vec3::new(next(), next(), next()) * 2.0 - Vec3::ONE;
        b = b.particle(ParticleInit::new(x, 0.3 + 2.7 * next()).with_velocity(v));
    }
    for k in 0..16u32 {
        let i = k % n;
        let j = (i + 1 + (next() * (n - 1) as f32) as u32 % (n - 1)) % n;
        let mut spring = Spring::new(i, j, 20.0 + 200.0 * next(), 0.5 * next());
        if k % 3 == 0 {
            spring = spring.with_rest_length(0.2 + next());
        }
        b = b.spring(spring);
    }
    let base = b.build().unwrap();
    let momentum = |ps: &[motes::layout::Particle]| {
        ps.iter()
            .fold((DVec3::ZERO, DVec3::ZERO, 0f64), |(p, l, scale), q| {
                let m = q.mass as f64;
                let x = Vec3::from_array(q.position).as_dvec3();
                let v = Vec3::from_array(q.velocity).as_dvec3();
                (p + m * v, l + m * x.cross(v), scale + m * v.length())
            })
    };
    let steps = 300u64;
    for integrator in Integrator::FIXED {
        let mut scene = base.clone();
        scene.integrator = integrator;
        let mut engine = make(&scene);
        let mut prev = lower(&scene).particles;
        let (mut worst_p, mut worst_l) = (0f64, 0f64);
        trajectory(engine.as_mut(), steps, |k, state| {
            let (p0, l0, _) = momentum(&prev);
            let (p1, l1, _) = momentum(state);
            // One step rounds each component of each particle's new velocity once, at the
            // scale of that component (the stages' own roundings are at the scale of h |a|),
            // and each new position once at |x| <= 2 m (for L = sum m x x v): two unit
            // roundoffs of sum m |v|_1 bound the change of P, four that of L.
            let scale: f64 = state
                .iter()
                .map(|q| q.mass as f64 * q.velocity.iter().map(|c| c.abs() as f64).sum::<f64>())
                .sum();
            let bound = 2.0 * crate::common::EPS as f64 * scale;
            worst_p = worst_p.max((p1 - p0).length() / bound);
            assert!(
                (p1 - p0).length() <= bound,
                "{} step {k}: total momentum changed by {:e} in one step (bound {bound:e})",
                integrator.name(),
                (p1 - p0).length()
            );
            if integrator == Integrator::SymplecticEuler {
                worst_l = worst_l.max((l1 - l0).length() / (2.0 * bound));
                assert!(
                    (l1 - l0).length() <= 2.0 * bound,
                    "{} step {k}: angular momentum changed by {:e} in one step (bound {:e})",
                    integrator.name(),
                    (l1 - l0).length(),
                    2.0 * bound
                );
            }
            prev = state.to_vec();
        });
        eprintln!(
            "momentum {}: worst one-step change / bound: P {worst_p:.3}, L {worst_l:.3}",
            integrator.name()
        );
    }
}

/// docs/physics.md: friction stops a slow slide within one step with explicit and symplectic Euler, and
/// with midpoint and RK4 scales the tangential speed by exactly 0.5 and 0.375 per step (their
/// stages see v, v/2, 3v/4 and v/4 and each stops its own stage's speed); verlet's two half
/// kicks each halve the speed they see, 0.25 per step.
pub fn friction_stops_in_one_step_or_decays_geometrically(make: MakeEngine) {
    let (dt, kf) = (1e-3f32, 0.5f32);
    // Slower than k_f g dt: the sticking friction stops it within the step.
    let v0 = 0.5 * kf * G * dt;
    for integrator in Integrator::FIXED {
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(Vec3::ZERO, 0.5).with_velocity(Vec3::new(v0, 0.0, 0.0)))
            .gravity(down())
            .plane(ground(0.0, kf))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        let mut v = v0;
        let factor = match integrator {
            Integrator::Midpoint => 0.5,
            Integrator::Rk4 => 0.375,
            Integrator::Verlet => 0.25,
            _ => 0.0,
        };
        for step in 1..=4 {
            engine.step(1).unwrap();
            let p = engine.particles().unwrap()[0];
            let expected = v * factor;
            // A few roundings of v per step.
            assert!(
                (p.velocity[0] - expected).abs() <= 4.0 * f32::EPSILON * v0,
                "{} step {step}: speed {} after {v}, expected x {factor} = {expected}",
                integrator.name(),
                p.velocity[0]
            );
            assert!(p.velocity[0] >= 0.0, "never reverses");
            v = p.velocity[0];
        }
    }
}

/// docs/physics.md: restitution is capped at 0.95 in the rest speed, so that a nearly elastic plane
/// still bounces: with r = 1 the rest speed is 4 |g| dt / 0.05 = 0.785 m/s at dt = 1 ms, the
/// speed of a 3.1 cm drop. A drop from 6 cm bounces back to about 6 cm; one from 2 cm comes to
/// rest at once.
pub fn restitution_cap_keeps_real_bounces(make: MakeEngine) {
    let dt = 1e-3f32;
    for integrator in Integrator::FIXED {
        for (h, bounces) in [(0.06f32, true), (0.02, false)] {
            let scene = Scene::builder()
                .dt(dt)
                .integrator(integrator)
                .particle(ParticleInit::new(Vec3::new(0.0, h, 0.0), 1.0))
                .gravity(down())
                .plane(ground(1.0, 0.0))
                .build()
                .unwrap();
            let rest = motes::plan::rest_speed(&scene, scene.dt) / (1.0 - 0.95);
            assert!((rest - 0.7848).abs() < 1e-3, "rest speed {rest}");
            let mut engine = make(&scene);
            let t_fall = (2.0 * h / G).sqrt();
            let fall = (t_fall / dt) as u64 + 3;
            engine.step(fall).unwrap();
            let p = engine.particles().unwrap()[0];
            if bounces {
                assert!(
                    p.velocity[1] > 0.9 * (2.0 * G * h).sqrt(),
                    "{} h = {h}: bounced up at {}",
                    integrator.name(),
                    p.velocity[1]
                );
                engine.step(fall - 6).unwrap();
                let p = engine.particles().unwrap()[0];
                assert!(
                    p.position[1] > 0.9 * h,
                    "{} h = {h}: rose to {}",
                    integrator.name(),
                    p.position[1]
                );
            } else {
                assert_eq!(
                    (p.position[1], p.velocity[1]),
                    (0.0, 0.0),
                    "{} h = {h}: at rest",
                    integrator.name()
                );
            }
        }
    }
}

/// A V-shaped crease: two planes through `apex` whose normals point into the V and meet along
/// the unit `line`. Built in a local frame (x across the V, y up out of it, z along the line)
/// and turned by `turn` into the world.
#[derive(Clone, Copy)]
pub struct Crease {
    pub name: &'static str,
    /// The walls' angles from horizontal, degrees: wall 0 rises toward -x, wall 1 toward +x
    /// (the opening is 180 - a0 - a1).
    pub walls: [f64; 2],
    pub turn: glam::DQuat,
    pub apex: DVec3,
}

impl Crease {
    pub fn variants() -> Vec<Crease> {
        let base = Crease {
            name: "30 degree crease along z",
            walls: [75.0, 75.0],
            turn: glam::DQuat::IDENTITY,
            apex: DVec3::ZERO,
        };
        let turned = glam::DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
        vec![
            base,
            Crease {
                name: "60 degree crease, turned, off the origin",
                walls: [60.0, 60.0],
                turn: turned,
                apex: DVec3::new(1.5, -0.5, 2.0),
            },
            Crease {
                name: "lopsided 60 degree crease (80 and 40 degree walls), turned",
                walls: [80.0, 40.0],
                turn: glam::DQuat::from_axis_angle(DVec3::new(-2.0, 0.5, 1.0).normalize(), 2.3),
                apex: DVec3::new(-3.0, 4.0, 0.5),
            },
            Crease {
                name: "100 degree crease",
                walls: [40.0, 40.0],
                turn: glam::DQuat::from_axis_angle(DVec3::X, 0.3),
                apex: DVec3::new(0.0, 0.25, 0.0),
            },
        ]
    }
    /// World direction of a local one.
    pub fn world(&self, local: DVec3) -> DVec3 {
        self.turn * local
    }
    pub fn normals(&self) -> [DVec3; 2] {
        let [a0, a1] = self.walls.map(f64::to_radians);
        [
            self.world(DVec3::new(a0.sin(), a0.cos(), 0.0)),
            self.world(DVec3::new(-a1.sin(), a1.cos(), 0.0)),
        ]
    }
    pub fn line(&self) -> DVec3 {
        self.world(DVec3::Z)
    }
    pub fn planes(&self, restitution: f32, friction: f32) -> [Plane; 2] {
        self.normals().map(|n| {
            Plane::new(self.apex.as_vec3(), n.as_vec3())
                .with_restitution(restitution)
                .with_friction(friction)
        })
    }
    /// Local gravity of magnitude g, tilted by `along` (radians) toward -z (down the line)
    /// and by `across` toward -x in the cross-section, into the world.
    pub fn gravity(&self, along: f64, across: f64) -> Vec3 {
        let g = G as f64;
        let local = DVec3::new(
            -g * along.cos() * across.sin(),
            -g * along.cos() * across.cos(),
            -g * along.sin(),
        );
        self.world(local).as_vec3()
    }
}

/// A plane that no particle of a crease test reaches (5 m below the apex, tilted so that the
/// crease's force still presses into it): it must change nothing.
fn out_of_reach(crease: &Crease) -> Plane {
    let n = crease.world(DVec3::new(0.0, 1.0, 0.5).normalize());
    Plane::new(
        (crease.apex - 5.0 * crease.world(DVec3::Y)).as_vec3(),
        n.as_vec3(),
    )
}

/// The f32 rounding of a position kept on a crease: each step rounds x (ulp of |x|) and the
/// crease projection rounds it again with the two normals (a few ulps of |x|).
fn crease_floor(steps: u64, scale: f64) -> f64 {
    rounding_floor(steps, 8.0 * scale)
}

/// The acceleration along a crease's line of a particle sliding in it from rest (Coulomb
/// friction k_f on both walls): the walls push with N_0 n_0 + N_1 n_1 = -m g_perp (g's part
/// across the line), friction holds back k_f (N_0 + N_1) along the line, and what is left of
/// g's part along it, if anything, accelerates the particle.
fn crease_slide(crease: &Crease, g: Vec3, kf: f64) -> f64 {
    let (g, u) = (g.as_dvec3(), crease.line());
    let [n0, n1] = crease.normals();
    let g_line = g.dot(u);
    let push = -(g - g_line * u);
    let cos = n0.dot(n1);
    let (r0, r1) = (n0.dot(push), n1.dot(push));
    let det = 1.0 - cos * cos;
    let (f0, f1) = ((r0 - cos * r1) / det, (r1 - cos * r0) / det);
    assert!(
        f0 > 0.0 && f1 > 0.0,
        "{}: gravity presses into both walls",
        crease.name
    );
    g_line.signum() * (g_line.abs() - kf * (f0 + f1)).max(0.0)
}

/// A particle in a V crease. Released at rest on the crease line, it feels the walls'
/// reaction and their friction only: with the V level it stays where it is (to rounding) for
/// every integrator, and with the V tilted by psi it slides along the line as a free particle
/// under the constant acceleration of [`crease_slide`] would under the same method (the
/// method's own exact-arithmetic trajectory, `common::reference`), never leaving the line; or,
/// where friction holds it (k_f = 0.2 holds it in the 30 and 60 degree creases, not in the
/// 100 degree one), it stays. On every crease shape and orientation, obtuse and acute, with
/// gravity also tilted across the V (still into both walls), and with a third plane out of
/// reach that changes nothing.
pub fn crease_holds_or_slides_along_its_line(make: MakeEngine) {
    let (dt, steps, chunk) = (1e-3f32, 600u64, 100u64);
    for crease in Crease::variants() {
        for (along, across, kf) in [
            (0.0, 0.0, 0.0),
            (0.0, 0.15, 0.0),
            (0.35, 0.0, 0.0),
            (0.35, -0.2, 0.0),
            (0.35, 0.0, 0.2),
            (0.35, 0.1, 0.2),
        ] {
            for integrator in Integrator::FIXED {
                let [w0, w1] = crease.planes(0.5, kf as f32);
                let g = crease.gravity(along, across);
                let scene = Scene::builder()
                    .dt(dt)
                    .integrator(integrator)
                    .particle(ParticleInit::new(crease.apex.as_vec3(), 1.3))
                    .gravity(g)
                    .plane(w0)
                    .plane(w1)
                    .plane(out_of_reach(&crease))
                    .build()
                    .unwrap();
                let line = crease.line();
                let a_line = crease_slide(&crease, g, kf);
                let x0 = Vec3::from_array(lower(&scene).particles[0].position).as_dvec3();
                let exact = reference::run(
                    integrator,
                    dt as f64,
                    steps,
                    DVec3::ZERO,
                    DVec3::ZERO,
                    |_, _| a_line * DVec3::Z,
                );
                let mut engine = make(&scene);
                let what = format!(
                    "{}, g tilted {along} along and {across} across, k_f {kf}, {}",
                    crease.name,
                    integrator.name()
                );
                for c in 1..=steps / chunk {
                    engine.step(chunk).unwrap();
                    let n = c * chunk;
                    let p = engine.particles().unwrap()[0];
                    let x = Vec3::from_array(p.position).as_dvec3() - x0;
                    let v = Vec3::from_array(p.velocity).as_dvec3();
                    let (s_exact, u_exact) = exact[n as usize - 1];
                    let s = x.dot(line);
                    let off = (x - s * line).length();
                    let scale = x0.length() + s_exact.z.abs() + dt as f64 * u_exact.z.abs();
                    let floor = crease_floor(n, scale);
                    assert!(
                        (s - s_exact.z).abs() <= floor,
                        "{what}: after {n} steps {s} m along the line, the method's own {} (allowed {floor:e})",
                        s_exact.z
                    );
                    assert!(
                        off <= floor,
                        "{what}: {off:e} m off the crease line after {n} steps (allowed {floor:e})"
                    );
                    let v_floor = rounding_floor(n, 8.0 * (u_exact.z.abs() + G as f64 * dt as f64));
                    let u = v.dot(line);
                    assert!(
                        (u - u_exact.z).abs() <= v_floor,
                        "{what}: speed along the line {u} after {n} steps, the method's own {} (allowed {v_floor:e})",
                        u_exact.z
                    );
                    let across_speed = (v - u * line).length();
                    assert!(
                        across_speed <= v_floor,
                        "{what}: {across_speed:e} m/s across the line after {n} steps (allowed {v_floor:e})"
                    );
                }
            }
        }
    }
}

/// Particles dropped and thrown into a V crease, every shape and orientation of
/// [`Crease::variants`], restitutions 0, 0.5 and 0.9, every integrator. Three things hold
/// after every step for every particle: it is not outside either wall beyond the contact band;
/// its energy as the integrator conserves it in free flight under constant gravity a,
/// E = v^2 / 2 - a.x + lag h a.v (`Integrator::velocity_lag`; exactly conserved in flight by
/// each method, see `restitution_never_adds_energy`) never rises beyond the step's f32
/// rounding (the walls, their friction and the collision response only take energy out); and
/// with r = 0 every particle ends in the crease: on the line, with no speed across it (the
/// walls are frictionless but one case, so what it had along the line it keeps).
pub fn crease_drops_never_gain_energy(make: MakeEngine) {
    let (dt, steps) = (1e-3f32, 1500u64);
    // The GPU engine runs the acute turned crease and the obtuse one: every step is read
    // back, and a readback on a software adapter costs about a millisecond (all four took
    // 124 s on lavapipe). The CPU engine runs all four.
    let on_gpu = std::ptr::fn_addr_eq(make, crate::common::gpu as MakeEngine);
    for (c, crease) in Crease::variants().into_iter().enumerate() {
        if on_gpu && c % 2 == 0 {
            continue;
        }
        let [a0, a1] = crease.walls.map(f64::to_radians);
        let mut inits = Vec::new();
        for (k, y) in [0.04f64, 0.11, 0.23, 0.37].into_iter().enumerate() {
            for (l, f) in [0.1f64, 0.45, 0.8].into_iter().enumerate() {
                let x = -y / a0.tan() + f * y * (1.0 / a0.tan() + 1.0 / a1.tan());
                let z = 0.1 * (k as f64 - 1.5);
                let local_v = DVec3::new([-1.5, 0.4, 2.0][l], [-0.5, 0.0, 1.0][k % 3], 0.3);
                inits.push(
                    ParticleInit::new(
                        (crease.apex + crease.world(DVec3::new(x, y, z))).as_vec3(),
                        0.5 + 0.25 * l as f32,
                    )
                    .with_velocity(crease.world(local_v).as_vec3()),
                );
            }
        }
        for (r, kf) in [(0.0f32, 0.0f32), (0.5, 0.0), (0.9, 0.0), (0.5, 0.3)] {
            for integrator in Integrator::FIXED {
                let [w0, w1] = crease.planes(r, kf);
                let g = crease.gravity(0.0, 0.0);
                let mut b = Scene::builder()
                    .dt(dt)
                    .integrator(integrator)
                    .gravity(g)
                    .plane(w0)
                    .plane(w1);
                for p in &inits {
                    b = b.particle(*p);
                }
                let scene = b.build().unwrap();
                let planes = lower(&scene).planes;
                let a = g.as_dvec3();
                let lag = integrator.velocity_lag() as f64 * dt as f64;
                let x = |p: &motes::layout::Particle| Vec3::from_array(p.position).as_dvec3();
                let v = |p: &motes::layout::Particle| Vec3::from_array(p.velocity).as_dvec3();
                let energy = |p: &motes::layout::Particle| {
                    0.5 * v(p).length_squared() - a.dot(x(p)) + lag * a.dot(v(p))
                };
                let what = format!("{}, r {r}, k_f {kf}, {}", crease.name, integrator.name());
                let mut before = lower(&scene).particles;
                let mut worst_gain = f64::NEG_INFINITY;
                let mut engine = make(&scene);
                trajectory(engine.as_mut(), steps, |n, state| {
                    for (i, (p, q)) in before.iter().zip(state).enumerate() {
                        for (w, plane) in planes.iter().enumerate() {
                            let depth = plane.depth(q.position);
                            assert!(
                                depth
                                    >= -plane
                                        .band(q.position, motes::layout::reach(dt, q.velocity)),
                                "{what}: step {n}: particle {i} is {depth:e} m outside wall {w}"
                            );
                        }
                        // Each step rounds v and x once (v^2 / 2 by |v| ulp(v) <= 2 eps
                        // |v|^2, a.x by 2 eps |a| |x|), and the two readings once more; a
                        // particle that rounding left inside a wall, within its contact band,
                        // is put back onto it with no crossing to pay for the lift: |a| band
                        // per wall; and E's lag term is bookkeeping for free flight: when a
                        // particle comes to rest on a wall, the normal velocity it keeps
                        // after its last bounce (lag h a_n, the lag of `respond`) is taken by
                        // the wall, and E moves by (lag h a_n)^2 / 2 at most, once.
                        let speed2 = v(p).length_squared().max(v(q).length_squared());
                        let lifts: f64 = planes
                            .iter()
                            .map(|pl| {
                                a.length()
                                    * pl.band(q.position, motes::layout::reach(dt, q.velocity))
                                        as f64
                            })
                            .sum();
                        let settle = 0.5 * (lag * a.length()).powi(2);
                        let allowance =
                            rounding_floor(3, 2.0 * (speed2 + a.length() * x(q).length()))
                                + lifts
                                + settle;
                        let gain = energy(q) - energy(p);
                        worst_gain = worst_gain.max(gain - allowance);
                        assert!(
                            gain <= allowance,
                            "{what}: step {n}: particle {i} gained {gain:e} J/kg (allowed {allowance:e}): {p:?} -> {q:?}"
                        );
                    }
                    before = state.to_vec();
                });
                if r == 0.0 {
                    let line = crease.line();
                    // In an obtuse crease (normals less than 90 degrees apart), zeroing the
                    // normal speed against one wall lifts the particle off the other
                    // (n_0.n_1 > 0), and gravity brings it back within about a step: a limit
                    // cycle of at most h g across the line and h^2 g off it (measured below).
                    // An acute crease settles to rounding.
                    let h = dt as f64;
                    let [n0, n1] = crease.normals();
                    let (off_max, speed_max) = if n0.dot(n1) > 0.0 {
                        (h * h * G as f64, h * G as f64)
                    } else {
                        (1e-5, 1e-4)
                    };
                    let (mut off_seen, mut speed_seen) = (0f64, 0f64);
                    for (i, q) in before.iter().enumerate() {
                        let rel = x(q) - crease.apex;
                        let off = (rel - rel.dot(line) * line).length();
                        let speed = (v(q) - v(q).dot(line) * line).length();
                        off_seen = off_seen.max(off);
                        speed_seen = speed_seen.max(speed);
                        assert!(
                            off <= off_max && speed <= speed_max,
                            "{what}: particle {i} has not come to rest in the crease: {off:e} m off the line at {speed:e} m/s across it"
                        );
                    }
                    eprintln!("{what}: at the end at most {off_seen:e} m off the crease line, {speed_seen:e} m/s across it");
                }
                eprintln!("{what}: largest gain beyond the allowance {worst_gain:e}");
            }
        }
    }
}

/// Into the corner of two walls at right angles, with no gravity: a particle reaching both
/// in the same step bounces off each as off that wall alone (their normals share no
/// component), v' = (-r_0 v_x, -r_1 v_y, v_z) in the walls' frame, and ends on both walls;
/// for restitutions 0.3 and 0.9 on the two walls, turned and off the origin, every
/// integrator. The rounding allowance is a few ulps of |v| per response.
pub fn corner_bounce_reflects_each_normal(make: MakeEngine) {
    let turn = glam::DQuat::from_axis_angle(DVec3::new(0.4, -1.0, 0.3).normalize(), 1.1);
    let corner = DVec3::new(0.6, -0.2, 1.5);
    let (n0, n1, along) = (turn * DVec3::X, turn * DVec3::Y, turn * DVec3::Z);
    let (r0, r1) = (0.3f32, 0.9f32);
    let v_local = DVec3::new(-2.0, -1.5, 0.4);
    let v0 = turn * v_local;
    let dt = 1e-3f32;
    // Both walls crossed in the same step: start 0.4 of a step's travel from each.
    let x0 = corner - 0.4 * dt as f64 * v0 + 0.0 * along;
    for integrator in Integrator::FIXED {
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(x0.as_vec3(), 1.0).with_velocity(v0.as_vec3()))
            .plane(Plane::new(corner.as_vec3(), n0.as_vec3()).with_restitution(r0))
            .plane(Plane::new(corner.as_vec3(), n1.as_vec3()).with_restitution(r1))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        engine.step(1).unwrap();
        let p = engine.particles().unwrap()[0];
        let v = Vec3::from_array(p.velocity).as_dvec3();
        let expected = turn * DVec3::new(-r0 as f64 * v_local.x, -r1 as f64 * v_local.y, v_local.z);
        let ulps = 16.0 * f32::EPSILON as f64 * v0.length();
        assert!(
            (v - expected).length() <= ulps,
            "{}: v' = {v}, expected {expected} (allowed {ulps:e})",
            integrator.name()
        );
        for (w, plane) in lower(&scene).planes.iter().enumerate() {
            let depth = plane.depth(p.position);
            let band = plane.band(p.position, motes::layout::reach(dt, p.velocity));
            assert!(
                depth.abs() <= band,
                "{}: {depth:e} m from wall {w} after the bounce (band {band:e})",
                integrator.name()
            );
        }
    }
}

/// A bounce in a crease is the wedge billiard of a particle at the walls' line: off the wall
/// it heads into, then off the other when the reflection sends it there, each wall with its
/// own restitution (its normal speed times r, or zeroed below the rest speed), until it heads
/// into neither. Sliding down along wall 1 into the line at 5 m/s (heading into wall 0 only,
/// so the order of the reflections is the physical one), with no gravity; the reference makes
/// the same reflections in f64 from the stored planes. Every crease shape and orientation
/// (the acute ones reflect up to 5 times, the 100 degree one once), restitutions 0.3 and 0.9,
/// the same on both walls and different, every integrator. Each f32 reflection rounds v by a
/// few ulps of |v| (the normal part, n.v, and the normal's own rounding): 8 ulps of |v| each.
pub fn crease_bounce_is_a_wedge_billiard(make: MakeEngine) {
    let dt = 1e-3f32;
    let mut exact = 0;
    for crease in Crease::variants() {
        for (r0, r1) in [(0.3f32, 0.3f32), (0.9, 0.9), (0.9, 0.3)] {
            for integrator in Integrator::FIXED {
                let a1 = crease.walls[1].to_radians();
                // Down along wall 1 (n_1.v = 0), and along the line.
                let v0 = crease.world(DVec3::new(-5.0 * a1.cos(), -5.0 * a1.sin(), 0.6));
                let [n0, n1] = crease.normals();
                // 0.8 of a step's travel from the line, 20 um off wall 1: the step crosses
                // wall 0 near the line.
                let x0 = crease.apex - 0.8 * dt as f64 * v0 + 2e-5 * n1;
                let [w0, _] = crease.planes(r0, 0.0);
                let [_, w1] = crease.planes(r1, 0.0);
                let scene = Scene::builder()
                    .dt(dt)
                    .integrator(integrator)
                    .particle(ParticleInit::new(x0.as_vec3(), 1.0).with_velocity(v0.as_vec3()))
                    .plane(w0)
                    .plane(w1)
                    .build()
                    .unwrap();
                let what = format!("{}, r {r0} and {r1}, {}", crease.name, integrator.name());
                let setup = lower(&scene);
                let planes = setup.planes;
                let rest_speed = setup.params.rest_speed as f64;
                // The reference billiard, 8 reflections at most (the engine makes them in its
                // crease bounces, after those of its first pass and rounds).
                let mut v = Vec3::from_array(lower(&scene).particles[0].velocity).as_dvec3();
                let speed = v.length();
                // Heading in beyond f64 rounding (a zeroed normal speed rounds to +-1e-16 |v|).
                let heading_in = |v: DVec3, n: DVec3| n.dot(v) < -1e-12 * speed;
                let mut reflections = 0;
                while let Some(pl) = planes
                    .iter()
                    .find(|pl| heading_in(v, Vec3::from_array(pl.normal).as_dvec3()))
                {
                    if reflections == 8 {
                        break;
                    }
                    let n = Vec3::from_array(pl.normal).as_dvec3();
                    let r = pl.restitution as f64;
                    let vn = n.dot(v);
                    let rest = rest_speed / (1.0 - r.min(0.95));
                    v -= if -vn < rest { vn } else { (1.0 + r) * vn } * n;
                    reflections += 1;
                }
                let trapped = [n0, n1].iter().any(|&n| heading_in(v, n));
                assert!(
                    reflections >= 1 && (n0.dot(n1) > 0.0 || reflections >= 2),
                    "{what}: the test's impact reflects {reflections} times"
                );
                let mut engine = make(&scene);
                engine.step(1).unwrap();
                let p = engine.particles().unwrap()[0];
                let got = Vec3::from_array(p.velocity).as_dvec3();
                let allowed = 8.0 * (reflections + 1) as f64 * f32::EPSILON as f64 * speed;
                if !trapped {
                    exact += 1;
                    assert!(
                        (got - v).length() <= allowed,
                        "{what}: v' = {got}, the billiard's {v} after {reflections} \
                         reflections (allowed {allowed:e})"
                    );
                    continue;
                }
                // Trapped (r = 0.3 in the 30 degree crease, with no rest speed without
                // gravity, reflects without end, converging onto the line): the engine keeps
                // the speed along the line, has lost at least what 8 reflections take across
                // it, and heads into neither wall.
                let line = crease.line();
                let across = |v: DVec3| v - line.dot(v) * line;
                assert!(
                    (line.dot(got) - line.dot(v)).abs() <= allowed
                        && across(got).length() <= across(v).length() + allowed
                        && [n0, n1].iter().all(|n| n.dot(got) >= -allowed),
                    "{what}: v' = {got}, the billiard's {v} after 8 reflections, along the line \
                     {line} (allowed {allowed:e})"
                );
            }
        }
    }
    // Every case but the trapped one is compared with the billiard whole.
    assert!(
        exact >= 11 * Integrator::FIXED.len(),
        "only {exact} cases end within 8 reflections"
    );
}

/// On a crease's line with no gravity, moving along wall 0 away from wall 1 (and along the
/// line): the particle leaves the crease at its own velocity, with nothing to stop it (a
/// wall it leaves faster than its rest speed does not hold it on the line), and slides on
/// wall 0 in a straight line, x = x_0 + t v, for 50 steps; likewise along wall 1 away from
/// wall 0. Every crease shape and orientation, every integrator. Each step rounds x by an ulp
/// of |x| and the contact with wall 0 puts it back onto the plane (a few ulps), and v by a
/// few ulps of |v| a step.
pub fn leaving_a_crease_along_a_wall_keeps_its_velocity(make: MakeEngine) {
    let dt = 1e-3f32;
    let steps = 50u64;
    for crease in Crease::variants() {
        for wall in 0..2 {
            for integrator in Integrator::FIXED {
                // Up along the wall, away from the line, and along the line.
                let a = crease.walls[wall].to_radians();
                let across = if wall == 0 { -a.cos() } else { a.cos() };
                let v0 = crease.world(DVec3::new(0.5 * across, 0.5 * a.sin(), 0.3));
                let [w0, w1] = crease.planes(0.5, 0.2);
                let scene = Scene::builder()
                    .dt(dt)
                    .integrator(integrator)
                    .particle(
                        ParticleInit::new(crease.apex.as_vec3(), 1.0).with_velocity(v0.as_vec3()),
                    )
                    .plane(w0)
                    .plane(w1)
                    .build()
                    .unwrap();
                let what = format!("{}, along wall {wall}, {}", crease.name, integrator.name());
                let p0 = lower(&scene).particles[0];
                let x0 = Vec3::from_array(p0.position).as_dvec3();
                let v0 = Vec3::from_array(p0.velocity).as_dvec3();
                let mut engine = make(&scene);
                engine.step(steps).unwrap();
                let p = engine.particles().unwrap()[0];
                let x = Vec3::from_array(p.position).as_dvec3();
                let v = Vec3::from_array(p.velocity).as_dvec3();
                let t = steps as f64 * dt as f64;
                let expected = x0 + t * v0;
                let floor = crease_floor(steps, x.length() + x0.length());
                assert!(
                    (x - expected).length() <= floor,
                    "{what}: at {x} after {steps} steps, expected {expected} (allowed {floor:e})"
                );
                let ulps = rounding_floor(steps, 8.0 * v0.length());
                assert!(
                    (v - v0).length() <= ulps,
                    "{what}: v = {v} after {steps} steps, started at {v0} (allowed {ulps:e})"
                );
            }
        }
    }
}

/// Walls that leave no room (y >= 0 and y <= -1): no point satisfies both, and the particle
/// ends each step on one of them, exactly as docs/physics.md says (the last projection stands),
/// finite, for every integrator.
pub fn walls_that_leave_no_room_end_on_one(make: MakeEngine) {
    for integrator in Integrator::FIXED {
        let scene = Scene::builder()
            .dt(1e-3)
            .integrator(integrator)
            .particle(ParticleInit::new(Vec3::new(0.2, -0.5, 0.1), 1.0))
            .gravity(down())
            .plane(Plane::new(Vec3::ZERO, Vec3::Y))
            .plane(Plane::new(Vec3::new(0.0, -1.0, 0.0), -Vec3::Y))
            .build()
            .unwrap();
        let planes = lower(&scene).planes;
        let mut engine = make(&scene);
        for step in 1..=5 {
            engine.step(1).unwrap();
            let p = engine.particles().unwrap()[0];
            let on = planes
                .iter()
                .filter(|pl| pl.depth(p.position).abs() <= pl.band(p.position, 0.0))
                .count();
            assert!(
                on == 1 && p.position.iter().chain(&p.velocity).all(|c| c.is_finite()),
                "{}: step {step}: {p:?} is on {on} of the two walls",
                integrator.name()
            );
        }
    }
}

/// Driven straight into a crease's line at 5 m/s (5 mm a step, no gravity), a particle
/// crosses both walls in one step. In an acute crease the collision response puts it onto
/// the line (within both walls' contact bands: the point satisfying both, not the last wall
/// alone), and with r = 0 it keeps only its speed along the line. In an obtuse one
/// (normals less than 90 degrees apart) putting it back onto the second wall lifts it off
/// the first, so it ends on one wall, outside the other, heading into neither: what is still
/// short (docs/physics.md), asserted as it stands. In both it never leaves with more speed than it
/// came with. Every crease shape and orientation, every integrator.
pub fn crease_impact_ends_on_the_line(make: MakeEngine) {
    let dt = 1e-3f32;
    for crease in Crease::variants() {
        // No gravity; g down into the V; g out of it (a crease in a ceiling, thrown up
        // into).
        let down = crease.gravity(0.0, 0.0);
        for (g, r) in [
            (Vec3::ZERO, 0.0f32),
            (Vec3::ZERO, 0.5),
            (down, 0.0),
            (down, 0.5),
            (-down, 0.0),
            (-down, 0.5),
        ] {
            for integrator in Integrator::FIXED {
                let [w0, w1] = crease.planes(r, 0.0);
                let v0 = crease.world(DVec3::new(0.4, -5.0, 0.3));
                let x0 = crease.apex + crease.world(DVec3::new(0.0, 0.002, 0.0));
                let scene = Scene::builder()
                    .dt(dt)
                    .integrator(integrator)
                    .particle(ParticleInit::new(x0.as_vec3(), 1.0).with_velocity(v0.as_vec3()))
                    .gravity(g)
                    .plane(w0)
                    .plane(w1)
                    .build()
                    .unwrap();
                let what = format!("{}, g {g}, r {r}, {}", crease.name, integrator.name());
                let mut engine = make(&scene);
                engine.step(1).unwrap();
                let p = engine.particles().unwrap()[0];
                let v = Vec3::from_array(p.velocity).as_dvec3();
                // Energy as the integrator conserves it in free flight (see
                // `crease_drops_never_gain_energy`): the response never adds any, and the
                // lift the rounds make is paid for out of the speed.
                let a = g.as_dvec3();
                let lag = integrator.velocity_lag() as f64 * dt as f64;
                let e = |x: DVec3, v: DVec3| 0.5 * v.length_squared() - a.dot(x) + lag * a.dot(v);
                let x1 = Vec3::from_array(p.position).as_dvec3();
                let gain = e(x1, v) - e(x0, v0);
                let allowance =
                    rounding_floor(3, 2.0 * (v0.length_squared() + a.length() * x1.length()))
                        + 2.0 * a.length() * 4.0 * f32::EPSILON as f64 * (x1.length() + 0.01);
                assert!(
                    gain <= allowance,
                    "{what}: the impact added {gain:e} J/kg (allowed {allowance:e})"
                );
                // The band the response worked with: the projections rounded at the scale
                // of where the step left the particle, one step's travel at the incoming
                // speed away.
                let reach_in = motes::layout::reach(dt, v0.as_vec3().to_array());
                let [n0, n1] = crease.normals();
                let acute = n0.dot(n1) < 0.0;
                let mut on = 0;
                for (w, plane) in lower(&scene).planes.iter().enumerate() {
                    let depth = plane.depth(p.position);
                    let band = plane.band(p.position, reach_in);
                    on += usize::from(depth.abs() <= band);
                    assert!(
                        depth >= -band && (!acute || depth <= band),
                        "{what}: {depth:e} m from wall {w} after the impact (band {band:e})"
                    );
                    let vn = Vec3::from_array(plane.normal).as_dvec3().dot(v);
                    assert!(
                        vn >= -8.0 * f32::EPSILON as f64 * v0.length(),
                        "{what}: still heading into wall {w} at {vn} m/s"
                    );
                }
                assert!(on >= 1, "{what}: on neither wall after the impact");
                let slack = 8.0 * f32::EPSILON as f64 * v0.length();
                assert!(
                    v.length() <= v0.length() + slack,
                    "{what}: left at {} m/s, came in at {}",
                    v.length(),
                    v0.length()
                );
                let line = crease.line();
                if r > 0.0 && !acute {
                    // A bounce: it leaves the crease, it does not stick to the line. (In an
                    // acute crease a bounce off one wall heads into the other, and what the
                    // rounds leave heading into a wall is taken inelastically: docs/physics.md.)
                    let across = (v - v.dot(line) * line).length();
                    assert!(
                        across >= 0.1 * r as f64 * 5.0,
                        "{what}: only {across} m/s across the line after a bounce with r {r}"
                    );
                }
                if r == 0.0 && acute {
                    let across = (v - v.dot(line) * line).length();
                    assert!(
                        across <= slack,
                        "{what}: {across:e} m/s across the line after an inelastic impact"
                    );
                }
            }
        }
    }
}

/// A corner of three planes narrower than a cube's (a regular tetrahedron's: normals 109.5
/// degrees apart), gravity pointing into it, particles dropped and thrown in, restitutions
/// 0 and 0.5, every integrator: after every step no particle is outside a wall beyond its
/// contact band, and none gains energy beyond the allowance of
/// [`crease_drops_never_gain_energy`]; with r = 0 they end at rest in the corner.
pub fn narrow_corner_holds_every_particle(make: MakeEngine) {
    let (dt, steps) = (1e-3f32, 800u64);
    let s3 = 3f64.sqrt();
    let normals: Vec<DVec3> = (0..3)
        .map(|k| {
            let mut e = DVec3::ZERO;
            e[k] = 1.0;
            (e - 0.5 * DVec3::ONE).normalize()
        })
        .collect();
    let apex = DVec3::new(0.3, -0.1, 0.2);
    let inward = -DVec3::ONE / s3;
    let g = (-inward * G as f64).as_vec3();
    let mut inits = Vec::new();
    for k in 0..9 {
        let f = k as f64;
        let side = DVec3::new((0.7 * f).sin(), (1.3 * f).cos(), (0.4 * f + 1.0).sin()) * 0.003;
        let pos = apex + inward * (0.02 + 0.01 * f) + side - side.dot(inward) * inward;
        let vel = DVec3::new((2.1 * f).cos(), (0.9 * f).sin(), (1.7 * f).cos()) * 0.8;
        inits.push(ParticleInit::new(pos.as_vec3(), 1.0).with_velocity(vel.as_vec3()));
    }
    for r in [0.0f32, 0.5] {
        for integrator in Integrator::FIXED {
            let mut b = Scene::builder().dt(dt).integrator(integrator).gravity(g);
            for n in &normals {
                b = b.plane(Plane::new(apex.as_vec3(), n.as_vec3()).with_restitution(r));
            }
            for p in &inits {
                b = b.particle(*p);
            }
            let scene = b.build().unwrap();
            let planes = lower(&scene).planes;
            // Every start is inside the corner.
            for p in lower(&scene).particles {
                assert!(planes.iter().all(|pl| pl.depth(p.position) > 0.0));
            }
            let a = g.as_dvec3();
            let lag = integrator.velocity_lag() as f64 * dt as f64;
            let x = |p: &motes::layout::Particle| Vec3::from_array(p.position).as_dvec3();
            let v = |p: &motes::layout::Particle| Vec3::from_array(p.velocity).as_dvec3();
            let energy = |p: &motes::layout::Particle| {
                0.5 * v(p).length_squared() - a.dot(x(p)) + lag * a.dot(v(p))
            };
            let what = format!("tetrahedral corner, r {r}, {}", integrator.name());
            let mut before = lower(&scene).particles;
            let mut engine = make(&scene);
            trajectory(engine.as_mut(), steps, |n, state| {
                for (i, (p, q)) in before.iter().zip(state).enumerate() {
                    let band_of = |pl: &motes::layout::Plane| {
                        pl.band(q.position, motes::layout::reach(dt, q.velocity))
                    };
                    for (w, plane) in planes.iter().enumerate() {
                        let depth = plane.depth(q.position);
                        assert!(
                            depth >= -band_of(plane),
                            "{what}: step {n}: particle {i} is {depth:e} m outside wall {w}"
                        );
                    }
                    let speed2 = v(p).length_squared().max(v(q).length_squared());
                    let lifts: f64 = planes
                        .iter()
                        .map(|pl| a.length() * band_of(pl) as f64)
                        .sum();
                    let allowance = rounding_floor(3, 2.0 * (speed2 + a.length() * x(q).length()))
                        + lifts
                        + 0.5 * (lag * a.length()).powi(2);
                    let gain = energy(q) - energy(p);
                    assert!(
                        gain <= allowance,
                        "{what}: step {n}: particle {i} gained {gain:e} J/kg (allowed {allowance:e})"
                    );
                }
                before = state.to_vec();
            });
            if r == 0.0 {
                for (i, q) in before.iter().enumerate() {
                    let off = (x(q) - apex).length();
                    assert!(
                        off <= 1e-5 && v(q).length() <= 1e-4,
                        "{what}: particle {i} is {off:e} m from the corner at {:e} m/s",
                        v(q).length()
                    );
                }
            }
        }
    }
}

/// The walls of a crease hold, they do not pull (the release of `contact_support`, as on one
/// plane): a particle on the crease line leaving both walls slower than gravity would stop
/// it within the step (v = 0.2 g h up out of the V) has both normal speeds stopped in one
/// step, to rounding, and keeps gravity's part along the line, g.u h, under explicit and
/// symplectic Euler (one stage, so the step's velocity change is h F'/m exactly); on every
/// crease shape and orientation, with the V tilted along its line.
pub fn crease_stops_slow_departures_in_one_step(make: MakeEngine) {
    let dt = 1e-3f32;
    let h = dt as f64;
    for crease in Crease::variants() {
        for integrator in [Integrator::Euler, Integrator::SymplecticEuler] {
            let [w0, w1] = crease.planes(0.5, 0.0);
            let g = crease.gravity(0.3, 0.0);
            let up = crease.world(DVec3::Y);
            let v0 = 0.2 * G as f64 * h * up + 0.1 * crease.line();
            let scene = Scene::builder()
                .dt(dt)
                .integrator(integrator)
                .particle(ParticleInit::new(crease.apex.as_vec3(), 0.8).with_velocity(v0.as_vec3()))
                .gravity(g)
                .plane(w0)
                .plane(w1)
                .build()
                .unwrap();
            let what = format!("{}, {}", crease.name, integrator.name());
            let mut engine = make(&scene);
            engine.step(1).unwrap();
            let p = engine.particles().unwrap()[0];
            let v = Vec3::from_array(p.velocity).as_dvec3();
            let ulps = 16.0 * f32::EPSILON as f64 * (v0.length() + G as f64 * h);
            for (w, n) in crease.normals().iter().enumerate() {
                let vn = n.dot(v);
                assert!(
                    vn.abs() <= ulps,
                    "{what}: normal speed {vn:e} m/s against wall {w} after the step (allowed {ulps:e})"
                );
            }
            let u = crease.line();
            let along = v.dot(u);
            let expected = v0.dot(u) + g.as_dvec3().dot(u) * h;
            assert!(
                (along - expected).abs() <= ulps,
                "{what}: {along} m/s along the line, expected {expected}"
            );
        }
    }
}

/// `contact = "impact_time"`: a ball dropped from 1 m onto a plane with r = 0.8 at
/// dt = 1e-3 has its first six apexes at r^(2k) m to within 1e-4 (relative) with the
/// integrators that are exact in free flight under constant gravity (midpoint, RK4, verlet),
/// and at the exact times: t0 = sqrt(2 h / g) to the first impact, each flight 2 v_k / g
/// with v_k = r^k sqrt(2 g h), the apex v_k / g after its bounce. On the ground and on a plane
/// tilted in x and z, with gravity along its normal. Each apex is the state's own,
/// y + v_n^2 / (2 g) at t + v_n / g from the last step still rising (exact in free flight), so
/// the sampling adds nothing. The same scene on the f64 CPU engine pins the physics: its
/// apexes are within 1e-6 of the exact heights and 1e-6 s of the exact times (f64 rounding,
/// and the f32 state it is read back in). The f32 engine adds its rounding: the velocity is
/// rounded at each of ~3000 steps (verlet's two half kicks twice), measured at a few 1e-6 of
/// the height and up to 1.5e-5 s over six flights; the times are held to 1e-4 s, a tenth of a
/// step. With `after_step` (the default) the energy is kept (the reflected speed is the
/// crossing speed) but every bounce happens up to a step late: the apexes are as high but
/// later, by more than a step over six bounces.
pub fn impact_time_bounce_apexes_are_r_to_the_2k(make: MakeEngine) {
    use motes::scene::Contact;
    let (h0, r, dt) = (1.0f64, 0.8f32, 1e-3f32);
    let g = G as f64;
    let normals = [Vec3::Y, Vec3::new(0.3, 0.8, -0.5).normalize()];
    // The exact apexes: heights r^(2k) h0 and times.
    let v_impact = (2.0 * g * h0).sqrt();
    let mut exact = Vec::new();
    let mut t = (2.0 * h0 / g).sqrt();
    for k in 1..=6 {
        let vk = (r as f64).powi(k) * v_impact;
        exact.push((h0 * (r as f64).powi(2 * k), t + vk / g));
        t += 2.0 * vk / g;
    }
    for n in normals {
        for (integrator, contact) in [
            (Integrator::Midpoint, Contact::ImpactTime),
            (Integrator::Rk4, Contact::ImpactTime),
            (Integrator::Verlet, Contact::ImpactTime),
            (Integrator::Rk4, Contact::AfterStep),
        ] {
            let scene = Scene::builder()
                .dt(dt)
                .integrator(integrator)
                .contact(contact)
                .particle(ParticleInit::new(n * h0 as f32, 1.0))
                .gravity(-G * n)
                .plane(Plane::new(Vec3::ZERO, n).with_restitution(r))
                .build()
                .unwrap();
            let mut engine = make(&scene);
            let mut reference = motes::engine::cpu::CpuEngine::<f64>::in_precision(&lower(&scene));
            let n64 = n.as_dvec3();
            let steps = 3400;
            let apexes = |engine: &mut dyn motes::Engine| {
                let mut apexes = Vec::new();
                let mut prev: Option<(u64, f64, f64)> = None;
                let mut bounced = false;
                trajectory(engine, steps, |k, p| {
                    let x = Vec3::from_array(p[0].position).as_dvec3();
                    let v = Vec3::from_array(p[0].velocity).as_dvec3();
                    let (y, vn) = (x.dot(n64), v.dot(n64));
                    if let Some((pk, py, pv)) = prev {
                        if pv < 0.0 && vn > 0.0 {
                            bounced = true;
                        }
                        if bounced && pv > 0.0 && vn <= 0.0 {
                            apexes.push((py + pv * pv / (2.0 * g), pk as f64 * dt as f64 + pv / g));
                            bounced = false;
                        }
                    }
                    prev = Some((k, y, vn));
                });
                apexes
            };
            let in_f64 = apexes(&mut reference);
            let apexes = apexes(engine.as_mut());
            if contact == Contact::ImpactTime {
                for (k, ((y, t), (ey, et))) in in_f64.iter().zip(&exact).enumerate() {
                    assert!(
                        (y - ey).abs() <= 1e-6 * ey && (t - et).abs() <= 1e-6,
                        "{} impact_time in f64, n = {n}: apex {} at {y} m, {t} s; exact {ey} m, {et} s",
                        integrator.name(),
                        k + 1
                    );
                }
            }
            assert!(
                apexes.len() >= 6,
                "{} {}: {} apexes in {steps} steps",
                integrator.name(),
                contact.name(),
                apexes.len()
            );
            let errors: Vec<(f64, f64)> = apexes[..6]
                .iter()
                .zip(&exact)
                .map(|((y, t), (ey, et))| ((y - ey).abs() / ey, (t - et).abs()))
                .collect();
            eprintln!(
                "impact apexes {} {} n = {n}: (relative height error, time error s) {errors:?}",
                integrator.name(),
                contact.name()
            );
            for (k, (ey, et)) in errors.iter().enumerate() {
                assert!(
                    *ey <= 1e-4,
                    "{} {} n = {n}: apex {} height off by {ey:e} relative (> 1e-4)",
                    integrator.name(),
                    contact.name(),
                    k + 1
                );
                if contact == Contact::ImpactTime {
                    assert!(
                        *et <= 1e-4,
                        "{} impact_time n = {n}: apex {} at {et:e} s from its exact time",
                        integrator.name(),
                        k + 1
                    );
                }
            }
            if contact == Contact::AfterStep {
                assert!(
                    errors[5].1 > dt as f64,
                    "after_step n = {n}: the sixth apex is only {:e} s late: the default changed",
                    errors[5].1
                );
            }
        }
    }
}

/// Verlet is symplectic: on an undamped spring pair (omega = 10 rad/s, h omega = 0.05) the
/// energy at whole steps oscillates between E0 (1 - q) and E0, q = (h omega)^2 / 4 (its
/// shadow energy v^2/2 + omega^2 x^2 (1 - q) / 2 is conserved exactly), with no trend, over
/// 1e5 steps (80 periods). The physics is checked in f64 (`CpuEngine<f64>`, the same pass
/// functions): the worst error is q to 1e-6 and the mean error of the last tenth of the run is
/// within 2% of q of the first tenth's (a drifting method shows its drift: symplectic Euler's
/// energy oscillates by 40 times more, explicit Euler's grows). The engine under test, in
/// f32, adds its rounding: at most one unit roundoff of E a step, N u = 6e-3 over the run
/// (measured: a drift of 1e-4).
pub fn verlet_energy_stays_bounded_over_1e5_steps(make: MakeEngine) {
    let (m, ks, rest, s0) = (1.0f32, 50.0f32, 1.0f32, 1.2f32);
    let omega = (2.0 * ks / m).sqrt() as f64;
    let dt = 5e-3f32;
    let scene = Scene::builder()
        .dt(dt)
        .integrator(Integrator::Verlet)
        .particle(ParticleInit::new(Vec3::new(-s0 / 2.0, 0.0, 0.0), m))
        .particle(ParticleInit::new(Vec3::new(s0 / 2.0, 0.0, 0.0), m))
        .spring(Spring::new(0, 1, ks, 0.0).with_rest_length(rest))
        .build()
        .unwrap();
    let energy = |p: &[motes::layout::Particle]| {
        let s = (p[1].position[0] - p[0].position[0]) as f64 - rest as f64;
        let ke: f64 = p
            .iter()
            .map(|q| 0.5 * m as f64 * (q.velocity[0] as f64).powi(2))
            .sum();
        ke + 0.5 * ks as f64 * s * s
    };
    let energy64 = |p: &[motes::layout::Particle<f64>]| {
        let s = p[1].position[0] - p[0].position[0] - rest as f64;
        let ke: f64 = p
            .iter()
            .map(|q| 0.5 * m as f64 * q.velocity[0].powi(2))
            .sum();
        ke + 0.5 * ks as f64 * s * s
    };
    let steps = 100_000u64;
    let chunk = 50;
    let q = (dt as f64 * omega).powi(2) / 4.0;
    let tenths = |errors: &[f64]| {
        let tenth = errors.len() / 10;
        let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len() as f64;
        (
            mean(&errors[..tenth]),
            mean(&errors[errors.len() - tenth..]),
            errors.iter().fold(0f64, |a, e| a.max(e.abs())),
        )
    };
    // The method, in f64.
    let mut exact = motes::engine::cpu::CpuEngine::<f64>::in_precision(&lower(&scene));
    let e0 = energy64(exact.state());
    let mut errors = Vec::new();
    for _ in 0..steps / chunk {
        motes::Engine::step(&mut exact, chunk).unwrap();
        errors.push((energy64(exact.state()) - e0) / e0);
    }
    let (first, last, worst) = tenths(&errors);
    eprintln!("verlet energy in f64: worst {worst:.4e} (q {q:.4e}), first tenth {first:.4e}, last {last:.4e}");
    assert!(
        (worst - q).abs() <= 1e-6 * q,
        "f64: worst energy error {worst:e}, the shadow energy's q = {q:e}"
    );
    assert!(
        (last - first).abs() <= 0.02 * q,
        "f64: energy drifts: mean error {first:e} in the first tenth, {last:e} in the last"
    );
    // The engine under test.
    let mut engine = make(&scene);
    let e0 = energy(&engine.particles().unwrap());
    let mut errors = Vec::new();
    for _ in 0..steps / chunk {
        engine.step(chunk).unwrap();
        errors.push((energy(&engine.particles().unwrap()) - e0) / e0);
    }
    let (first, last, worst) = tenths(&errors);
    let rounding = steps as f64 * crate::common::EPS as f64;
    eprintln!(
        "verlet energy on {}: worst {worst:.3e}, first tenth {first:.3e}, last {last:.3e}",
        engine.backend()
    );
    assert!(
        worst <= q + rounding,
        "energy error {worst:e} > q {q:e} + rounding {rounding:e}"
    );
    assert!(
        (last - first).abs() <= 0.02 * q + rounding,
        "energy drifts: mean error {first:e} in the first tenth, {last:e} in the last"
    );
}
