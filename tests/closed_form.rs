//! The CPU reference engine against closed-form solutions. Each check is a function of an
//! engine factory so that `tests/gpu_closed_form.rs` runs the same checks on the GPU engine.

mod common;
mod physics;

/// Every closed-form check of `physics` on the serial CPU reference, one test each
/// (`tests/gpu_closed_form.rs` runs the same list on the GPU).
mod cpu {
    crate::physics::every_engine_check!(crate::common::cpu);
}

/// The same checks on the CPU engine `motes run` uses (fused kernels over every core), whose
/// fast paths (free flight, the finite check inside the last stage, springs by lanes) stand in
/// for the general per-particle code wherever no plane is near.
mod cpu_fused {
    crate::physics::engine_tests!(crate::common::cpu_fused;
        projectile_with_linear_drag,
        bounce_apex_is_r_squared_drop_height,
        resting_particle_stays_for_10000_steps,
        dropped_particle_comes_to_rest,
        sliding_particle_stops_at_friction_distance,
        pinned_particles_never_move,
        non_finite_state_names_step_and_particle,
        non_finite_report_shows_the_failing_steps_state,
        non_finite_detected_after_the_first_submission,
        non_finite_first_step_then_lowest_id,
        incline_slide_accelerates_at_g_sin_minus_kf_cos,
        incline_resting_particle_stays_put,
        spring_network_conserves_momentum,
        crease_holds_or_slides_along_its_line,
        corner_bounce_reflects_each_normal,
        impact_time_bounce_apexes_are_r_to_the_2k,
    );
}

/// The resting, sliding and tilted-plane contacts hold under `contact = "impact_time"` too
/// (none of them crosses a plane faster than the rest speed, so the response is the after-step
/// one wherever they touch).
mod impact_time {
    crate::physics::engine_tests!(crate::common::cpu_impact;
        resting_particle_stays_for_10000_steps,
        dropped_particle_comes_to_rest,
        sliding_particle_stops_at_friction_distance,
        incline_slide_accelerates_at_g_sin_minus_kf_cos,
        incline_launch_stops_at_friction_distance,
        incline_resting_particle_stays_put,
        crease_holds_or_slides_along_its_line,
        bounces_come_to_rest_for_every_restitution,
        crease_drops_never_gain_energy,
        restitution_cap_keeps_real_bounces,
        friction_is_k_f_times_the_normal_force_leaving_too,
        narrow_corner_holds_every_particle,
    );
}

/// The contact band covers what putting a particle back onto a plane leaves behind: over many
/// random planes (normals of every orientation, offsets near and far) and points a step's
/// travel from them (up to 1% of their scale, in and out), N.x - c after x -= (N.x - c) N stays
/// within half of `CONTACT_BAND` EPSILON (|x|_1 + |c|). The band is that formula, and for a
/// particle moving at v, `CONTACT_BAND` EPSILON (|x|_1 + dt |v|_1 + |c|).
#[test]
fn contact_band_covers_the_projection_residual() {
    use motes::layout::{Plane, CONTACT_BAND};
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let mut worst = 0f32;
    for k in 0..200_000 {
        let n = glam::Vec3::new(next(), next(), next()).normalize();
        let scale = [1.0f32, 10.0, 1000.0][k % 3];
        let plane = Plane {
            normal: n.to_array(),
            offset: next() * scale,
            ..Default::default()
        };
        let p = glam::Vec3::new(next(), next(), next()) * scale;
        let p = p - plane.depth(p.to_array()) * n;
        let x = p + n * (0.01 * scale * next());
        let on = x - plane.depth(x.to_array()) * n;
        let unit = f32::EPSILON * (on.x.abs() + on.y.abs() + on.z.abs() + plane.offset.abs());
        worst = worst.max(plane.depth(on.to_array()).abs() / unit);
        // The engine's band is that formula, to its rounding: the residual is inside it.
        let band = plane.band(on.to_array(), 0.0);
        assert!(
            (band - CONTACT_BAND * unit).abs() <= 4.0 * f32::EPSILON * band,
            "band {band} at {on}, expected {}",
            CONTACT_BAND * unit
        );
        assert!(plane.touches(on.to_array(), 0.0) && plane.in_contact(on.to_array(), 0.0));
        // A moving particle's band adds the step's reach in the same 1-norm, dt |v|_1.
        let v = glam::Vec3::new(next(), next(), next()) * 10.0;
        let dt = 1e-3f32;
        let reach = motes::layout::reach(dt, v.to_array());
        let unit_moving = unit + f32::EPSILON * dt * (v.x.abs() + v.y.abs() + v.z.abs());
        let band = plane.band(on.to_array(), reach);
        assert!(
            (band - CONTACT_BAND * unit_moving).abs() <= 4.0 * f32::EPSILON * band,
            "band {band} at {on} moving at {v}, expected {}",
            CONTACT_BAND * unit_moving
        );
    }
    eprintln!("worst residual after projection: {worst} EPSILON (|x|_1 + |c|)");
    assert!(
        worst <= CONTACT_BAND / 2.0,
        "projection leaves {worst} EPSILON, the band is {CONTACT_BAND}"
    );
}

/// One step under a constant force pins each update formula bit for bit on the reference
/// engine (the GPU engine is held to it by the parity tests): the values below are the
/// textbook formulas written out in f32 in the engine's order of operations, with
/// a = (m g) (1/m) as the engine forms it.
#[test]
fn one_step_updates_are_the_integrator_formulas_bit_for_bit() {
    use glam::Vec3;
    use motes::scene::ParticleInit;
    use motes::{Engine, Integrator, Scene};
    let (x0, v0, m, dt) = (
        Vec3::new(0.25, 1.5, -0.75),
        Vec3::new(1.25, 0.5, -2.0),
        0.7f32,
        1.0f32 / 64.0 + 1e-4,
    );
    let g = Vec3::new(0.3, -9.81, 0.2);
    let a = (m * g) * (1.0 / m);
    let (half, sixth) = (0.5 * dt, dt / 6.0);
    for integrator in Integrator::FIXED {
        let (x1, v1) = match integrator {
            Integrator::Euler => (x0 + dt * v0, v0 + dt * a),
            Integrator::SymplecticEuler => {
                let v1 = v0 + dt * a;
                (x0 + dt * v1, v1)
            }
            Integrator::Midpoint => {
                let vh = v0 + half * a;
                (x0 + dt * vh, v0 + dt * a)
            }
            Integrator::Rk4 => {
                let (mut acc_x, mut acc_v) = (v0, a);
                let v_1 = v0 + half * a;
                acc_x += 2.0 * v_1;
                acc_v += 2.0 * a;
                let v_2 = v0 + half * a;
                acc_x += 2.0 * v_2;
                acc_v += 2.0 * a;
                let v_3 = v0 + dt * a;
                (x0 + sixth * (acc_x + v_3), v0 + sixth * (acc_v + a))
            }
            Integrator::Rk45 => unreachable!("Integrator::FIXED has no adaptive integrator"),
            // Kick-drift with the force evaluated before the first step, then the closing
            // kick (no drag: the implicit drag terms are exact zeros).
            Integrator::Verlet => {
                let vh = v0 + half * a;
                (x0 + dt * vh, vh + half * a)
            }
            // With no springs or drag the system is M dv = h f0 (f0 = m g), and one CG
            // iteration from dv = 0 solves it: z = p = b / m, q = m p, alpha = (b.z) / (p.q),
            // dv = alpha p (the tree sums of a single particle are its own values).
            Integrator::ImplicitEuler => {
                let b = dt * (m * g);
                let pinv = 1.0 / m;
                let p = b * pinv;
                let q = m * p;
                let alpha = b.dot(b * pinv) / p.dot(q);
                let v1 = v0 + alpha * p;
                (x0 + dt * v1, v1)
            }
        };
        let scene = Scene::builder()
            .dt(dt)
            .integrator(integrator)
            .particle(ParticleInit::new(x0, m).with_velocity(v0))
            .gravity(g)
            .build()
            .unwrap();
        let mut engine = motes::engine::cpu::CpuEngine::new(&motes::plan::lower(&scene));
        engine.step(1).unwrap();
        let p = engine.state()[0];
        assert_eq!(
            (p.position, p.velocity),
            (x1.to_array(), v1.to_array()),
            "{}: one step is not the method's formula",
            integrator.name()
        );
    }
}

/// Coulomb friction's direction, one symplectic Euler step on a 30 degree incline (k_f = 0.2,
/// below tan 30 = 0.577, so it slides), both of the friction clamp's sliding cases:
/// * from rest, the friction opposes the tangential force: a = g (sin t - k_f cos t) down the
///   fall line;
/// * moving across the slope at 0.1 m/s (velocity at right angles to the fall line), it
///   opposes the velocity, whatever the tangential force: a = g sin t down the fall line and
///   -k_f g cos t along the velocity.
///
/// The expected v1 = v0 + h a is formed in f64; the engine's f32 arithmetic is a dozen
/// operations on values of size g, so 1e-5 m/s at h = 0.01 s bounds its rounding by far
/// (the alternatives these exclude differ by 1e-3 m/s or more).
#[test]
fn friction_opposes_the_tangential_force_at_rest_and_the_velocity_when_sliding() {
    use glam::{DVec3, Vec3};
    use motes::scene::{Integrator, ParticleInit, Plane};
    use motes::Engine;
    let (t, kf, g, h) = (30f64.to_radians(), 0.2f64, 9.81f64, 0.01f64);
    let n = DVec3::new(-t.sin(), t.cos(), 0.0);
    let down = DVec3::new(-t.cos(), -t.sin(), 0.0); // the fall line, in the plane
    for (v0, name) in [
        (DVec3::ZERO, "from rest"),
        (DVec3::new(0.0, 0.0, 0.1), "across"),
    ] {
        let scene = motes::Scene::builder()
            .dt(h as f32)
            .integrator(Integrator::SymplecticEuler)
            .particle(ParticleInit::new(Vec3::ZERO, 1.0).with_velocity(v0.as_vec3()))
            .gravity(Vec3::new(0.0, -g as f32, 0.0))
            .plane(
                Plane::new(Vec3::ZERO, n.as_vec3())
                    .with_friction(kf as f32)
                    .with_restitution(0.0),
            )
            .build()
            .unwrap();
        let mut engine = motes::engine::cpu::CpuEngine::new(&motes::plan::lower(&scene));
        engine.step(1).unwrap();
        let v1 = Vec3::from_array(engine.particles().unwrap()[0].velocity).as_dvec3();
        let a = if v0 == DVec3::ZERO {
            g * (t.sin() - kf * t.cos()) * down
        } else {
            g * t.sin() * down - kf * g * t.cos() * v0.normalize()
        };
        let expected = v0 + h * a;
        assert!(
            (v1 - expected).length() <= 1e-5,
            "{name}: v1 = {v1}, expected {expected}"
        );
    }
}

/// Restitution without gravity (nothing lifts the particle, so the crossing speed is the
/// normal speed itself): a particle at 2 m/s into a tilted plane with r = 0.5 leaves at
/// 1 m/s along the normal, its tangential velocity untouched, for every integrator. f32
/// rounding of the reflection is a few ulps of 2 m/s.
#[test]
fn restitution_without_gravity_reflects_r_times_the_normal_speed() {
    use glam::Vec3;
    use motes::scene::{Integrator, ParticleInit, Plane};
    use motes::Engine;
    let n = Vec3::new(0.3, 1.0, -0.2).normalize();
    let t = n.cross(Vec3::X).normalize();
    let v0 = -2.0 * n + 0.7 * t;
    for integrator in Integrator::FIXED {
        let scene = motes::Scene::builder()
            .dt(1e-3)
            .integrator(integrator)
            .particle(ParticleInit::new(0.0005 * n, 1.0).with_velocity(v0))
            .plane(Plane::new(Vec3::ZERO, n).with_restitution(0.5))
            .build()
            .unwrap();
        let mut engine = motes::engine::cpu::CpuEngine::new(&motes::plan::lower(&scene));
        engine.step(1).unwrap();
        let v1 = Vec3::from_array(engine.particles().unwrap()[0].velocity);
        let (vn, vt) = (v1.dot(n), v1 - v1.dot(n) * n);
        let ulps = 8.0 * f32::EPSILON * 2.0;
        assert!(
            (vn - 1.0).abs() <= ulps && (vt - 0.7 * t).length() <= ulps,
            "{}: v1 = {v1}, normal {vn}, expected 1 and the tangential 0.7 t",
            integrator.name()
        );
    }
}

/// The contact force of a particle resting against several frictionless planes is the
/// closest force to F that the planes admit (each plane k it rests on admits n_k.F' >= -b_k,
/// b_k = max(n_k.(m v / dt), 0)): checked against the closest point found by brute force in
/// f64 over every face of that set (F itself, each plane's face, each pair's line, the
/// corner point of each triple), on 3,000 random creases and corners with random forces and
/// velocities; a candidate admissible within the engine's slack (`CONE_SLACK` of
/// |F| + |m v / dt|) counts as admissible. The allowance is the candidates' f32 rounding, a few ulps of |F| + |m v / dt|
/// over the conditioning of the crease's 2 x 2 solve.
#[test]
fn contact_force_is_the_closest_admissible_force() {
    use glam::{DMat3, DVec3, Vec3};
    use motes::engine::cpu::terms::contact_force;
    use motes::scene::{ParticleInit, Plane};
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut worst = 0f64;
    for case in 0..3000 {
        let count = 2 + case % 2;
        let apex = DVec3::new(rnd(), rnd(), rnd());
        let normals: Vec<DVec3> = (0..count)
            .map(|_| DVec3::new(rnd(), rnd(), rnd()).normalize())
            .collect();
        if (0..count).any(|i| (0..i).any(|j| normals[i].cross(normals[j]).length() < 0.05)) {
            continue;
        }
        let dt = 1e-3f32;
        let m = 0.5 + rnd().abs();
        let total = DVec3::new(rnd(), rnd(), rnd()) * 10.0;
        // Corners are checked without release (the engine cancels F there); creases with.
        let v = if count == 2 {
            DVec3::new(rnd(), rnd(), rnd()) * 0.005
        } else {
            DVec3::ZERO
        };
        let mut b = motes::Scene::builder()
            .dt(dt)
            .particle(ParticleInit::new(apex.as_vec3(), m as f32).with_velocity(v.as_vec3()));
        for n in &normals {
            b = b.plane(Plane::new(apex.as_vec3(), n.as_vec3()));
        }
        let scene = b.build().unwrap();
        let setup = motes::plan::lower(&scene);
        let planes = setup.planes.clone();
        let p = setup.particles[0];
        let reach = motes::layout::reach(dt, p.velocity);
        if !planes.iter().all(|pl| pl.in_contact(p.position, reach)) {
            continue;
        }
        let got = contact_force(
            &setup.params,
            &planes,
            &p,
            motes::real::V3::from_array(total.as_vec3().to_array()),
        );
        let got = Vec3::from_array(got.to_array()).as_dvec3();
        // The reference, in f64 from the stored f32 planes and state (the normals
        // renormalised: unit to 1e-7 in f32, and the reference's projections need exactly
        // unit normals to land on the faces).
        let ns: Vec<DVec3> = planes
            .iter()
            .map(|pl| Vec3::from_array(pl.normal).as_dvec3().normalize())
            .collect();
        let lead = (p.mass as f64 / dt as f64) * Vec3::from_array(p.velocity).as_dvec3();
        let bs: Vec<f64> = ns.iter().map(|n| n.dot(lead).max(0.0)).collect();
        let f = Vec3::from_array(total.as_vec3().to_array()).as_dvec3();
        let scale = f.length() + lead.length();
        let feasible = |g: DVec3| {
            ns.iter().zip(&bs).all(|(n, b)| {
                n.dot(g) >= -b - motes::engine::cpu::collide::CONE_SLACK as f64 * scale
            })
        };
        let mut candidates = vec![f];
        for (n, b) in ns.iter().zip(&bs) {
            candidates.push(f - (n.dot(f) + b) * *n);
        }
        for i in 0..count {
            for j in i + 1..count {
                let (ni, nj) = (ns[i], ns[j]);
                let u = ni.cross(nj).normalize();
                let c = ni.dot(nj);
                let det = 1.0 - c * c;
                let a = (c * bs[j] - bs[i]) / det;
                let bb = (c * bs[i] - bs[j]) / det;
                candidates.push(u.dot(f) * u + a * ni + bb * nj);
            }
        }
        if count == 3 {
            let g = DMat3::from_cols(ns[0], ns[1], ns[2]).transpose();
            candidates.push(g.inverse() * DVec3::new(-bs[0], -bs[1], -bs[2]));
        }
        let admissible: Vec<DVec3> = candidates.into_iter().filter(|g| feasible(*g)).collect();
        let dist = |g: &DVec3| (f - *g).length_squared();
        let nearest = admissible.iter().map(dist).fold(f64::INFINITY, f64::min);
        // The engine compares squared distances in f32: candidates within 8 eps of the
        // nearest are tied there, and it may keep any of them.
        let tied: Vec<DVec3> = admissible
            .into_iter()
            .filter(|g| dist(g) <= nearest * (1.0 + 8.0 * f32::EPSILON as f64))
            .collect();
        // The 2 x 2 solve of a crease amplifies the f32 rounding by 1 / det, det =
        // |n_i x n_j|^2 (at least 0.0025 here).
        let det_min = (0..count)
            .flat_map(|i| (0..i).map(move |j| (i, j)))
            .map(|(i, j)| ns[i].cross(ns[j]).length_squared())
            .fold(1.0f64, f64::min);
        let allowed = 16.0 * f32::EPSILON as f64 / det_min;
        let err = tied
            .iter()
            .map(|g| (got - *g).length() / scale)
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(err / allowed);
        assert!(
            err <= allowed,
            "case {case} ({count} planes): contact force {got}, the closest admissible {tied:?} (F {f}, lead {lead}, allowed {allowed:e} of |F| + |lead|)"
        );
    }
    eprintln!("closest admissible force: worst difference {worst:.3} of its allowance");
}

/// The crease settling's rest hold acts only below the rest speed, as the rest rule does
/// against one plane: on the line of a floor (normal exactly +y) and a 60 degree wall,
/// (1) a particle sliding along the floor away from the wall at 1 m/s (leaving it far above
/// its rest speed, and exactly along the floor) keeps its velocity whole, where holding it
/// on the line would stop it dead; (2) one leaving the wall at 1 mm/s (below the rest speed)
/// keeps only its velocity along the line; (3) at a corner (a third wall, normal +z), that
/// creeping particle (leaving the third wall slowly too) is stopped, where a line hold would
/// keep it moving along the first two walls' line. Exact: each result is a copy of v, its projection onto a line or zero.
#[test]
fn crease_rest_hold_acts_below_the_rest_speed_only() {
    use motes::engine::cpu::collide::settle_velocity;
    use motes::layout::Plane;
    use motes::real::V3;
    let plane = |n: [f32; 3]| {
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        Plane {
            normal: n.map(|c| c / l),
            offset: 0.0,
            restitution: 0.5,
            friction: 0.0,
            pad0: 0.0,
            pad1: 0.0,
        }
    };
    let (floor, wall) = (plane([0.0, 1.0, 0.0]), plane([-(3f32.sqrt()), 1.0, 0.0]));
    let rest = 4.0 * 9.81 * 1e-3;
    let x = [0.0f32, 0.0, 0.3];
    // (1) Along the floor, away from the wall (-x), and along the line (z).
    let v = V3::from_array([-1.0f32, 0.0, 0.25]);
    let got = settle_velocity(&[floor, wall], x, 0.0, v, Some(rest));
    assert_eq!(
        got.to_array(),
        v.to_array(),
        "a fast departure along the floor"
    );
    // (2) Leaving the wall at 1 mm/s along its normal, and along the line.
    let n = wall.normal;
    let v = V3::from_array([1e-3 * n[0], 1e-3 * n[1], 0.25]);
    let got = settle_velocity(&[floor, wall], x, 0.0, v, Some(rest));
    assert!(
        got.to_array()[0].abs() <= 1e-9
            && got.to_array()[1].abs() <= 1e-9
            && (got.to_array()[2] - 0.25).abs() <= 1e-7,
        "a creeping departure: {got:?}"
    );
    // (3) The same at a corner with a third wall (normal +z): stopped.
    let back = plane([0.0, 0.0, 1.0]);
    let v = V3::from_array([1e-3 * n[0], 1e-3 * n[1], 5e-4]);
    let got = settle_velocity(&[floor, wall, back], [0.0, 0.0, 0.0], 0.0, v, Some(rest));
    assert_eq!(got.to_array(), [0.0; 3], "a creeping departure at a corner");
}

/// A crease bounce reflects the wall the velocity heads into even when it slides exactly
/// along the other (a normal speed of exactly 0, which is not heading in): the floor's
/// normal is +y and v has no y part, so only the wall (+x) reflects, v_x -> -r v_x.
#[test]
fn crease_bounce_skips_a_wall_it_slides_along() {
    use motes::engine::cpu::collide::crease_bounces;
    use motes::layout::Plane;
    use motes::real::V3;
    let plane = |n: [f32; 3]| Plane {
        normal: n,
        offset: 0.0,
        restitution: 0.5,
        friction: 0.0,
        pad0: 0.0,
        pad1: 0.0,
    };
    let planes = [plane([0.0, 1.0, 0.0]), plane([1.0, 0.0, 0.0])];
    let v = V3::from_array([-2.0f32, 0.0, 0.3]);
    let got = crease_bounces(0.01, 0.0, &planes, [0.0; 3], 0.0, v);
    assert_eq!(got.to_array(), [1.0, 0.0, 0.3]);
}

/// The collision response's projections land where they say, from any point: `onto_crease`
/// on both planes (within the rounding of |x| and the offsets, over the conditioning
/// 1 - (n_i.n_j)^2 of its 2 x 2 solve) and at the nearest such point (x' - x has no part
/// along the planes' line), and `corner_point` on all three planes (over the conditioning
/// det G of its 3 x 3 Gram system). 20,000 random creases and corners, points up to 1 m from
/// where the planes meet, planes up to 10 m from the origin.
#[test]
fn crease_and_corner_points_lie_on_their_planes() {
    use glam::DVec3;
    use motes::engine::cpu::collide::{corner_point, onto_crease};
    use motes::layout::Plane;
    use motes::real::V3;
    let mut seed = 0x51f1_5eed_0bad_cafeu64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let eps = f32::EPSILON as f64;
    let (mut creases, mut corners) = (0, 0);
    for _ in 0..20_000 {
        let apex = DVec3::new(rnd(), rnd(), rnd()) * 10.0;
        let normals: Vec<DVec3> = (0..3)
            .map(|_| DVec3::new(rnd(), rnd(), rnd()).normalize())
            .collect();
        let planes: Vec<Plane> = normals
            .iter()
            .map(|n| {
                let n = n.as_vec3();
                Plane {
                    normal: n.to_array(),
                    offset: n.dot(apex.as_vec3()),
                    ..Default::default()
                }
            })
            .collect();
        let x = (apex + DVec3::new(rnd(), rnd(), rnd())).as_vec3();
        let scale = |p: &glam::Vec3| {
            (p.x.abs() + p.y.abs() + p.z.abs()) as f64
                + planes
                    .iter()
                    .map(|pl| pl.offset.abs() as f64)
                    .fold(0.0, f64::max)
        };
        let n = |k: usize| glam::Vec3::from_array(planes[k].normal).as_dvec3();
        let cos = n(0).dot(n(1));
        let det = 1.0 - cos * cos;
        if det > 0.1 {
            creases += 1;
            let got = onto_crease(&planes[0], &planes[1], V3::from_array(x.to_array()));
            let p = glam::Vec3::from_array(got.to_array());
            let allowed = 16.0 * eps * (scale(&x) + scale(&p)) / det;
            for (k, plane) in planes.iter().enumerate().take(2) {
                let depth = plane.depth(p.to_array()) as f64;
                assert!(
                    depth.abs() <= allowed,
                    "onto_crease: {depth:e} m from plane {k} (allowed {allowed:e})"
                );
            }
            let line = n(0).cross(n(1)).normalize();
            let along = line.dot(p.as_dvec3() - x.as_dvec3());
            assert!(
                along.abs() <= allowed,
                "onto_crease moved {along:e} m along the line"
            );
        }
        let (g01, g02, g12) = (n(0).dot(n(1)), n(0).dot(n(2)), n(1).dot(n(2)));
        let gram = 1.0 + 2.0 * g01 * g02 * g12 - g01 * g01 - g02 * g02 - g12 * g12;
        if gram > 0.1 {
            corners += 1;
            let got = corner_point(
                &planes[0],
                &planes[1],
                &planes[2],
                V3::from_array(x.to_array()),
            )
            .expect("a well-conditioned corner");
            let p = glam::Vec3::from_array(got.to_array());
            let allowed = 32.0 * eps * (scale(&x) + scale(&p)) / gram;
            for (k, plane) in planes.iter().enumerate() {
                let depth = plane.depth(p.to_array()) as f64;
                assert!(
                    depth.abs() <= allowed,
                    "corner_point: {depth:e} m from plane {k} (allowed {allowed:e})"
                );
            }
        }
    }
    assert!(
        creases > 10_000 && corners > 5_000,
        "{creases} creases, {corners} corners"
    );
}
