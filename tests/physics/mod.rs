//! Closed-form and invariant checks, each over an engine factory (CPU or GPU).
//! Tolerances are global error bounds of the integrator's order (see
//! `common::truncation_tolerance`), never fitted to a run.
#![allow(dead_code)]

use glam::Vec3;
use motes::scene::{Attractor, Integrator, ParticleInit, Plane, Spring};
use motes::{Error, Scene};

use crate::common::{roundoff_floor, trajectory, truncation_tolerance, MakeEngine};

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

pub fn projectile_with_linear_drag(make: MakeEngine) {
    let (m, kd) = (2.0f32, 1.0f32);
    let tau = m / kd;
    let (x0, v0) = (Vec3::new(0.0, 1.0, 0.0), Vec3::new(3.0, 5.0, -1.0));
    let (dt, steps) = (1e-3f32, 1000u64);
    let t_end = dt * steps as f32;
    for integrator in Integrator::ALL {
        let scene = projectile_scene(integrator, dt, m, kd, x0, v0);
        let mut engine = make(&scene);
        engine.step(steps).unwrap();
        let p = engine.particles().unwrap()[0];
        let (x, v) = projectile_exact(x0, v0, down(), tau as f64, t_end as f64);
        // |d^{p+1} x / dt^{p+1}| <= |v0 - v_inf| / tau^p; errors grow at most like e^{T/tau}.
        let p_ord = integrator.order() as i32;
        let dv = (v0 - down() * tau).length();
        let growth = (t_end / tau).exp();
        let tol_x = growth
            * truncation_tolerance(
                integrator.order(),
                dt,
                t_end,
                dv / tau.powi(p_ord),
                steps,
                5.0,
            );
        let tol_v = growth
            * truncation_tolerance(
                integrator.order(),
                dt,
                t_end,
                dv / tau.powi(p_ord + 1),
                steps,
                20.0,
            );
        let ex = (Vec3::from_array(p.position) - x).length();
        let ev = (Vec3::from_array(p.velocity) - v).length();
        assert!(
            ex <= tol_x,
            "{}: position error {ex} > {tol_x}",
            integrator.name()
        );
        assert!(
            ev <= tol_v,
            "{}: velocity error {ev} > {tol_v}",
            integrator.name()
        );
    }
}

pub fn integrators_converge_at_their_order(make: MakeEngine) {
    // Strong drag (tau = 0.25 s) so that even RK4's truncation error stands above f32 roundoff.
    let (m, kd) = (1.0f32, 4.0f32);
    let (x0, v0) = (Vec3::ZERO, Vec3::new(2.0, 6.0, 0.0));
    for integrator in Integrator::ALL {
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

pub fn two_mass_spring_oscillates_at_its_period(make: MakeEngine) {
    let (m, ks, rest, s0) = (1.0f32, 50.0f32, 1.0f32, 1.2f32);
    let omega = (2.0 * ks / m).sqrt();
    let period = 2.0 * std::f32::consts::PI * (m / (2.0 * ks)).sqrt();
    let amplitude = s0 - rest;
    let dt = 1e-3f32;
    let steps = (3.0 * period / dt) as u64;
    for integrator in Integrator::ALL {
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(Vec3::new(-s0 / 2.0, 0.0, 0.0), m))
            .particle(ParticleInit::new(Vec3::new(s0 / 2.0, 0.0, 0.0), m))
            .spring(Spring::new(0, 1, ks, 0.0).with_rest_length(rest))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        let t_end = steps as f32 * dt;
        // The separation's (p+1)-th derivative is bounded by A omega^{p+1}.
        let p = integrator.order() as i32;
        let tol = truncation_tolerance(
            integrator.order(),
            dt,
            t_end,
            amplitude * omega.powi(p + 1),
            steps,
            s0,
        );
        let mut worst = 0f32;
        let mut crossings = Vec::new();
        let mut prev = amplitude;
        let mut worst_momentum = 0f32;
        trajectory(engine.as_mut(), steps, |s, state| {
            let sep = state[1].position[0] - state[0].position[0];
            let t = s as f64 * dt as f64;
            let exact = rest as f64 + amplitude as f64 * (omega as f64 * t).cos();
            worst = worst.max((sep as f64 - exact).abs() as f32);
            let u = sep - rest;
            if prev < 0.0 && u >= 0.0 {
                // Upward zero crossing, linearly interpolated within the step.
                crossings.push((s as f32 - 1.0 + (-prev / (u - prev))) * dt);
            }
            prev = u;
            worst_momentum =
                worst_momentum.max((state[0].velocity[0] + state[1].velocity[0]).abs());
        });
        assert!(
            worst <= tol,
            "{}: separation error {worst} > {tol}",
            integrator.name()
        );
        assert!(
            crossings.len() >= 2,
            "{}: only {} crossings",
            integrator.name(),
            crossings.len()
        );
        let measured = crossings[crossings.len() - 1] - crossings[crossings.len() - 2];
        // Interpolation error is O(dt^2 omega); the method's period error is (omega dt)^p / omega.
        let period_tol = dt + period * (omega * dt).powi(p);
        assert!(
            (measured - period).abs() <= period_tol,
            "{}: period {measured} vs 2 pi sqrt(m / 2ks) = {period} (tolerance {period_tol})",
            integrator.name()
        );
        assert_eq!(
            worst_momentum,
            0.0,
            "{}: F_j = -F_i keeps momentum exactly zero",
            integrator.name()
        );
    }
}

pub fn circular_orbit_returns_after_one_period(make: MakeEngine) {
    let (gm, r) = (100.0f32, 2.0f32);
    let v = (gm / r).sqrt();
    let omega = v / r;
    let period = 2.0 * std::f32::consts::PI / omega;
    let dt = 1e-3f32;
    let steps = (period / dt).round() as u64;
    let t = steps as f64 * dt as f64;
    let x0 = Vec3::new(r, 0.0, 0.0);
    for integrator in Integrator::ALL {
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(x0, 1.0).with_velocity(Vec3::new(0.0, 0.0, v)))
            .attractor(Attractor::new(Vec3::ZERO, gm))
            .build()
            .unwrap();
        let mut engine = make(&scene);
        engine.step(steps).unwrap();
        let x = position(engine.as_mut(), 0);
        let w = omega as f64 * t;
        let exact = Vec3::new(
            (r as f64 * w.cos()) as f32,
            0.0,
            (r as f64 * w.sin()) as f32,
        );
        // Kepler orbits are anisochronous: an O((omega dt)^p) energy error per revolution turns
        // into a phase error that grows with (omega T)^2, so the bound is r (omega dt)^p (omega T)^2,
        // with a factor 2 for the method's constant.
        let p = integrator.order() as i32;
        let wt = omega * period;
        let tol = 2.0 * r * (omega * dt).powi(p) * wt * wt + roundoff_floor(steps, r);
        let err = (x - exact).length();
        assert!(
            err <= tol,
            "{}: orbit error {err} > {tol}",
            integrator.name()
        );
        // Back at the start: within one step's travel of x0, plus the method's error.
        assert!(
            (x - x0).length() <= v * dt + tol,
            "{}: ended at {x}",
            integrator.name()
        );
        assert!(x.y.abs() <= roundoff_floor(steps, r), "stays in its plane");
    }
}

pub fn softened_and_min_distance_attractor(make: MakeEngine) {
    let (gm, eps, dt) = (50.0f32, 0.5f32, 1e-3f32);
    let mut att = Attractor::new(Vec3::ZERO, gm);
    att.softening = eps;
    att.min_distance = 0.1;
    let inside = Vec3::new(0.05, 0.0, 0.0);
    let outside = Vec3::new(0.0, 0.3, 0.4);
    let scene = Scene::builder()
        .dt(dt)
        .integrator(Integrator::Euler)
        .particle(ParticleInit::new(inside, 1.0))
        .particle(ParticleInit::new(outside, 2.0))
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

/// Drops from `h`, returns the apex height after the first bounce.
fn apex_after_first_bounce(
    make: MakeEngine,
    integrator: Integrator,
    h: f32,
    r: f32,
    dt: f32,
) -> f32 {
    let scene = Scene::builder()
        .dt(dt)
        .integrator(integrator)
        .particle(ParticleInit::new(Vec3::new(0.0, h, 0.0), 1.0))
        .gravity(down())
        .plane(ground(r, 0.0))
        .build()
        .unwrap();
    let mut engine = make(&scene);
    let mut bounced = false;
    let mut apex = 0f32;
    let max_steps = (3.0 * (2.0 * h / G).sqrt() / dt) as u64;
    for _ in 0..max_steps {
        engine.step(1).unwrap();
        let p = engine.particles().unwrap()[0];
        assert!(p.position[1] >= 0.0, "never below the plane");
        if !bounced && p.velocity[1] > 0.0 {
            bounced = true;
        }
        if bounced {
            apex = apex.max(p.position[1]);
            if p.velocity[1] <= 0.0 {
                return apex;
            }
        }
    }
    panic!("{}: no apex after the first bounce", integrator.name());
}

pub fn bounce_apex_is_r_squared_drop_height(make: MakeEngine) {
    let (h, r, dt) = (1.0f32, 0.5f32, 1e-3f32);
    let v_impact = (2.0 * G * h).sqrt();
    let t_fall = v_impact / G;
    for integrator in Integrator::ALL {
        let apex = apex_after_first_bounce(make, integrator, h, r, dt);
        // Detected up to one step's travel deep (and put back): r^2 v dt. First-order methods
        // also misplace the free flight by O(g t dt) on the way down and up.
        let flight = if integrator.order() == 1 {
            2.0 * G * t_fall * dt
        } else {
            0.0
        };
        let tol = r * r * v_impact * dt + flight + G * dt * dt + roundoff_floor(2000, h);
        assert!(
            (apex - r * r * h).abs() <= tol,
            "{}: apex {apex} vs r^2 h = {} (tolerance {tol})",
            integrator.name(),
            r * r * h
        );
    }
}

pub fn resting_particle_stays_for_10000_steps(make: MakeEngine) {
    for integrator in Integrator::ALL {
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
    for integrator in Integrator::ALL {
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
    for integrator in Integrator::ALL {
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
        let tol = v0 * dt + roundoff_floor(steps, distance);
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
        springs = { ks = 100.0, kd = 0.2, shear = true }
        pinned = [[0, 0], [5, 0]]
        [gravity]
        [[planes]]
        point = [0.0, 0.5, 0.0]
        normal = [0.0, 1.0, 0.0]
        friction = 0.2
    "#;
    let scene = motes::scene::file::parse(text, "pinned.toml").unwrap();
    let before = scene.initial_particles();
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
    for integrator in Integrator::ALL {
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
        .unwrap()
        .layout_planes()[0];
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
        for integrator in Integrator::ALL {
            let scene = incline_scene(&incline, integrator, dt, Vec3::ZERO, kf);
            let mut engine = make(&scene);
            engine.step(steps).unwrap();
            let p = engine.particles().unwrap()[0];
            let x = Vec3::from_array(p.position);
            let x0 = Vec3::from_array(scene.initial_particles()[0].position);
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
            let depth = scene.planes[0].layout().depth(p.position);
            assert!(
                depth.abs() <= scene.planes[0].layout().band(p.position),
                "{} {}: left the plane by {depth} m",
                incline.name,
                integrator.name()
            );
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
        for integrator in Integrator::ALL {
            let d = incline.downhill();
            let scene = incline_scene(&incline, integrator, dt, d * v0, kf);
            let mut engine = make(&scene);
            let x0 = Vec3::from_array(scene.initial_particles()[0].position);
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
            let tol = v0 * dt + roundoff_floor(chunks * chunk, distance + incline.x0.length());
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
        for integrator in Integrator::ALL {
            let scene = incline_scene(&incline, integrator, dt, Vec3::ZERO, kf);
            let start = Vec3::from_array(scene.initial_particles()[0].position);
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
