//! Hard cases stay numerically stable: each case is a scene in `examples/hard/`, run on the
//! CPU and on the GPU engine, and what is asserted is physics (docs/numerics.md's hard-case table lists
//! each case with the measured result).

mod common;

use glam::{DVec3, Vec3};
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::GpuEngine;
use motes::layout::Particle;
use motes::plan::lower;
use motes::plan::Kernels;
use motes::scene::file::load;
use motes::scene::stability::{advise, Limit};
use motes::study::parity::{self, POLICY};
use motes::{Engine, Error, Integrator, Scene};

use common::{cpu, expected, gpu, gpu_context, rounding_floor, MakeEngine};

fn scene(name: &str) -> Scene {
    let path = format!("{}/examples/hard/{name}", env!("CARGO_MANIFEST_DIR"));
    load(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn x(p: &Particle) -> DVec3 {
    Vec3::from_array(p.position).as_dvec3()
}

fn v(p: &Particle) -> DVec3 {
    Vec3::from_array(p.velocity).as_dvec3()
}

/// Kinetic + gravitational + spring energy of a state, in f64.
fn energy(scene: &Scene, state: &[Particle]) -> f64 {
    let g = scene.gravity.unwrap_or(Vec3::ZERO).as_dvec3();
    let mut e = 0.0;
    for (p, init) in state.iter().zip(&scene.particles) {
        let m = init.mass as f64;
        if !init.pinned {
            e += 0.5 * m * v(p).length_squared();
        }
        e -= m * g.dot(x(p));
    }
    for s in &scene.springs {
        let len = x(&state[s.a as usize]).distance(x(&state[s.b as usize]));
        e += 0.5 * s.ks as f64 * (len - s.rest_length as f64).powi(2);
    }
    e
}

/// Stiff springs: the curtain of k_s = 1e6 at dt = 1/60 under implicit Euler runs 10 s,
/// stays finite, never gains energy beyond 1e-6 of its own, and hangs with each vertical
/// spring stretched by the weight below it over k to within 2x. The advisor flags the same
/// scene under symplectic Euler before stepping, and run anyway it goes non-finite, naming
/// the step and particle.
pub fn stiff_cloth(make: MakeEngine) {
    let scene = scene("stiff_cloth.toml");
    let e0 = energy(&scene, &lower(&scene).particles);
    let mut engine = make(&scene);
    let mut worst = f64::NEG_INFINITY;
    for _ in 0..scene.steps / 20 {
        engine.step(20).unwrap();
        let state = engine.particles().unwrap();
        assert!(
            state.iter().all(|p| x(p).is_finite() && v(p).is_finite()),
            "non-finite"
        );
        worst = worst.max((energy(&scene, &state) - e0) / e0.abs());
    }
    assert!(
        worst <= 1e-6,
        "the energy rose {worst:e} of its initial value"
    );
    let stats = engine.solve_stats().unwrap().expect("an implicit solve");
    eprintln!(
        "stiff cloth: energy at most {worst:+e} relative, CG {:.1} iterations on average, {} at most",
        stats.mean_iterations(),
        stats.max_iterations
    );
    // Static stretch: the vertical spring below row j carries the 11 - j rows under it.
    let state = engine.particles().unwrap();
    let (nu, nv) = (12usize, 12usize);
    let (m, g, k) = (1.0f64, 9.81f64, 1.0e6f64);
    for j in 0..nv - 1 {
        for i in [0usize, 5, 11] {
            let (a, b) = (j * nu + i, (j + 1) * nu + i);
            let stretch = x(&state[a]).distance(x(&state[b])) - 0.1;
            let expected = (nv - 1 - j) as f64 * m * g / k;
            assert!(
                stretch > 0.5 * expected && stretch < 2.0 * expected,
                "row {j} column {i}: stretched {stretch:e} m, m g / k times the load is {expected:e} m"
            );
        }
    }
    // Under symplectic Euler: flagged, then non-finite with step and particle.
    let mut explicit = scene.clone();
    explicit.integrator = Integrator::SymplecticEuler;
    let warning = advise(&explicit).warning(&explicit, 1).expect("flagged");
    assert!(
        warning.contains("implicit_euler") && warning.contains("substeps"),
        "{warning}"
    );
    match make(&explicit).step(explicit.steps) {
        Err(Error::NonFinite { step, particle, .. }) => {
            assert!(step < 200 && (particle as usize) < explicit.particle_count())
        }
        other => panic!("symplectic Euler at h omega = 33 should blow up: {other:?}"),
    }
}

/// A particle at 1e4 m/s into a tilted plane at dt = 1/60: after the step it is on the right
/// side, its normal velocity is -r times the incoming one to a few ulps, its tangential
/// velocity is unchanged, and its kinetic energy did not grow; for every integrator.
pub fn high_speed_impact(make: MakeEngine) {
    let base = scene("impact.toml");
    let plane = lower(&base).planes[0];
    let n = Vec3::from_array(plane.normal).as_dvec3();
    let mut worst_ulps = 0f64;
    for integrator in Integrator::FIXED {
        let mut scene = base.clone();
        scene.integrator = integrator;
        let mut engine = make(&scene);
        let before = engine.particles().unwrap()[0];
        engine.step(1).unwrap();
        let after = engine.particles().unwrap()[0];
        let depth = plane.depth(after.position) as f64;
        assert!(
            depth
                >= -(plane.band(
                    after.position,
                    motes::layout::reach(scene.dt, after.velocity)
                ) as f64),
            "{}: {depth} m inside the plane",
            integrator.name()
        );
        let r = scene.planes[0].restitution as f64;
        let (vn0, vn1) = (v(&before).dot(n), v(&after).dot(n));
        assert!(vn0 < -1e3, "it was heading in");
        let ulps = 8.0 * f32::EPSILON as f64 * v(&before).length();
        worst_ulps =
            worst_ulps.max((vn1 + r * vn0).abs() / (f32::EPSILON as f64 * v(&before).length()));
        assert!(
            (vn1 + r * vn0).abs() <= ulps,
            "{}: normal velocity {vn1} after {vn0}, expected -r times it ({})",
            integrator.name(),
            -r * vn0
        );
        let (t0, t1) = (v(&before) - vn0 * n, v(&after) - vn1 * n);
        assert!(
            (t1 - t0).length() <= ulps,
            "{}: tangential velocity changed",
            integrator.name()
        );
        assert!(
            v(&after).length() <= v(&before).length(),
            "kinetic energy grew"
        );
    }
    eprintln!("high-speed impact: normal velocity off -r v_n by at most {worst_ulps:.2} f32 epsilons of |v|");
}

/// A wedge: particles dropped and thrown into a 30 degree crease under gravity. None ever ends
/// a step outside either wall (beyond the contact band), and the total energy never grows
/// beyond the integrator's free-flight energy error (symplectic Euler: half g h |v| a
/// particle, up and down, without drift).
pub fn wedge(make: MakeEngine) {
    let scene = scene("wedge.toml");
    let planes = lower(&scene).planes;
    let mut engine = make(&scene);
    let g = 9.81f64;
    let h = scene.dt as f64;
    let mut e_prev = energy(&scene, &lower(&scene).particles);
    let vmax = 10.0f64;
    let slack = scene.particle_count() as f64 * 0.5 * g * h * vmax;
    let (mut deepest, mut rise) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..scene.steps / 10 {
        engine.step(10).unwrap();
        let state = engine.particles().unwrap();
        for (i, p) in state.iter().enumerate() {
            for (w, plane) in planes.iter().enumerate() {
                let depth = plane.depth(p.position);
                deepest = deepest.min(depth as f64);
                assert!(
                    depth >= -plane.band(p.position, motes::layout::reach(scene.dt, p.velocity)),
                    "step {}: particle {i} is {depth} m outside wall {w}",
                    10 * (k + 1)
                );
            }
        }
        let e = energy(&scene, &state);
        rise = rise.max(e - e_prev);
        assert!(
            e <= e_prev + slack,
            "step {}: the energy rose from {e_prev} to {e} J",
            10 * (k + 1)
        );
        e_prev = e_prev.min(e);
    }
    // They end in the crease, nearly at rest.
    let state = engine.particles().unwrap();
    let ke: f64 = state.iter().map(|p| 0.5 * v(p).length_squared()).sum();
    eprintln!(
        "wedge: deepest {deepest:e} m, largest energy rise over 10 steps {rise:e} J (allowed {slack:e}), final kinetic energy {ke:e} J"
    );
    assert!(
        ke < 1e-3 * scene.particle_count() as f64,
        "still moving: {ke} J"
    );
}

/// A closed box at speed: 100,000 particles at up to 50 m/s for 10,000 steps; none escapes
/// the box, none goes non-finite. The CPU reference runs all of it, checked every 1,000 steps;
/// the GPU takes lockstep windows from the reference's states ([`gpu_windows`]), each of its
/// steps checked the same way and compared with the reference's.
fn closed_box_at_speed(on: On) {
    let scene = scene("box_at_speed.toml");
    let planes = lower(&scene).planes;
    let mut deepest = f64::INFINITY;
    let mut check = |step: u64, state: &[Particle]| {
        for (i, p) in state.iter().enumerate() {
            assert!(
                x(p).is_finite() && v(p).is_finite(),
                "step {step}: particle {i} is not finite"
            );
            for plane in &planes {
                deepest = deepest.min(plane.depth(p.position) as f64);
                assert!(
                    plane.depth(p.position)
                        >= -plane.band(p.position, motes::layout::reach(scene.dt, p.velocity)),
                    "step {step}: particle {i} escaped: {:?}",
                    p.position
                );
            }
        }
    };
    let run = box_run(&scene);
    match on {
        On::Cpu => {
            for (step, state) in run.iter().filter(|(step, _)| step % 1000 == 0 && *step > 0) {
                check(*step, state);
            }
        }
        On::Gpu => {
            // Symplectic Euler carries nothing from step to step: a state is all a window needs.
            assert!(!scene.integrator.carries_force() && !scene.integrator.adaptive());
            let Some(ctx) = gpu_context() else { return };
            let setup = lower(&scene);
            for (from, state) in run.iter().filter(|(step, _)| BOX_WINDOWS.contains(step)) {
                let mut reference = CpuEngine::new(&setup);
                reference.set_particles(state).unwrap();
                gpu_window(&ctx, &setup, *from, &mut reference, BOX_WINDOW, &mut check);
            }
        }
    }
    eprintln!(
        "closed box ({on:?}): {} particles, deepest {deepest:e} m",
        scene.particle_count()
    );
}

/// The closed box's GPU windows: 20 lockstep steps each, from the start, the middle and the
/// last 20 steps of the run.
const BOX_WINDOW: u64 = 20;
const BOX_WINDOWS: [u64; 3] = [0, 5000, 10_000 - BOX_WINDOW];

/// The closed box on the CPU reference, once per test binary: its state every 1,000 steps
/// (which the CPU case checks) and at the starts of the GPU's windows.
fn box_run(scene: &Scene) -> &'static [(u64, Vec<Particle>)] {
    static RUN: std::sync::OnceLock<Vec<(u64, Vec<Particle>)>> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        assert_eq!(scene.steps, 10_000);
        states_at(scene, (0..=10).map(|k| k * 1000).chain(BOX_WINDOWS))
    })
}

/// The CPU reference's states at `stops` (sorted, each once), for a long case's checks and
/// GPU windows.
fn states_at(scene: &Scene, stops: impl Iterator<Item = u64>) -> Vec<(u64, Vec<Particle>)> {
    let mut stops: Vec<u64> = stops.collect();
    stops.sort_unstable();
    stops.dedup();
    let mut engine = CpuEngine::new(&lower(scene));
    stops
        .into_iter()
        .map(|stop| {
            engine.step(stop - engine.steps_done()).unwrap();
            (stop, engine.state().to_vec())
        })
        .collect()
}

/// W3 of `../shared/peers` at real densities (`w3_cloth.toml`: 64 x 64, 0.1 g particles,
/// k = 1e4 N/m, k h^2 / m = 2.8e4, dt = 1/60 s) at motes' defaults, 10 s. The CPU reference
/// runs all of it: finite every 20 steps, the energy (kinetic, gravitational, spring) never
/// above its start by more than 1e-6 of the fall's 5.06 J (f32 positions near 1 m carry
/// 6e-8 of theirs), and at rest at the end the largest structural strain 1% or less
/// (measured 0.55%). The GPU takes lockstep windows from the reference's states: the
/// release, the first swing's whip at the free edge (steps 88-93) and the last steps.
fn w3_cloth(on: On) {
    let scene = scene("w3_cloth.toml");
    assert_eq!(scene.steps, W3_STEPS);
    let e0 = energy(&scene, &lower(&scene).particles);
    let fall: f64 = scene
        .particles
        .iter()
        .filter(|p| !p.pinned)
        .map(|p| p.mass as f64 * 9.81 * 1.26)
        .sum();
    let structural: Vec<&motes::scene::ResolvedSpring> = scene
        .springs
        .iter()
        .filter(|s| (s.rest_length - 0.02).abs() < 1e-6)
        .collect();
    assert_eq!(structural.len(), 2 * 64 * 63);
    let check = |step: u64, state: &[Particle]| {
        for (i, p) in state.iter().enumerate() {
            assert!(
                x(p).is_finite() && v(p).is_finite(),
                "step {step}: particle {i} is not finite"
            );
        }
        let rise = energy(&scene, state) - e0;
        assert!(
            rise <= 1e-6 * fall,
            "step {step}: the energy rose {rise:e} J above its start"
        );
    };
    let run = w3_run(&scene);
    match on {
        On::Cpu => {
            for (step, state) in run.iter().filter(|(step, _)| step % 20 == 0) {
                check(*step, state);
            }
            let (_, last) = run.last().unwrap();
            let strain = structural
                .iter()
                .map(|s| {
                    let len = x(&last[s.a as usize]).distance(x(&last[s.b as usize]));
                    (len - s.rest_length as f64).abs() / s.rest_length as f64
                })
                .fold(0.0f64, f64::max);
            eprintln!("W3 at 10 s: largest structural strain {strain:.4}");
            assert!(strain <= 0.01, "W3 at rest: strain {strain}");
        }
        On::Gpu => {
            let Some(ctx) = gpu_context() else { return };
            let mut check = check;
            let setup = lower(&scene);
            for (from, state) in run.iter().filter(|(step, _)| W3_WINDOWS.contains(step)) {
                let mut reference = CpuEngine::new(&setup);
                reference.set_particles(state).unwrap();
                gpu_window(&ctx, &setup, *from, &mut reference, W3_WINDOW, &mut check);
            }
        }
    }
}

const W3_STEPS: u64 = 600;
/// W3's GPU windows: 5 lockstep steps each.
const W3_WINDOW: u64 = 5;
const W3_WINDOWS: [u64; 3] = [0, 88, W3_STEPS - W3_WINDOW];

/// W3 on the CPU reference at its defaults, once per test binary: its state every 20 steps
/// and at the starts of the GPU's windows.
fn w3_run(scene: &Scene) -> &'static [(u64, Vec<Particle>)] {
    static RUN: std::sync::OnceLock<Vec<(u64, Vec<Particle>)>> = std::sync::OnceLock::new();
    RUN.get_or_init(|| states_at(scene, (0..=W3_STEPS / 20).map(|k| k * 20).chain(W3_WINDOWS)))
}

/// Through the attractor's centre: radial infall from rest at r = 1 (G M = 1, dt = 1e-3).
/// With softening of at least (100 G M dt^2)^(1/3), the energy after passing the centre is
/// within 1% of the start, for every integrator but explicit Euler (which gains about
/// (h omega)^2 / 2 of the energy per step near the centre, 0.5% a step at h omega = 0.1). With
/// the lecture's skip rule alone the advisor warns before stepping.
pub fn through_the_attractors_centre(make: MakeEngine) {
    let scene = scene("through_the_centre.toml");
    let a = &scene.attractors[0];
    let gm = (a.g_const * a.mass) as f64;
    let eps = a.softening as f64;
    assert!(eps >= (100.0 * gm * (scene.dt as f64).powi(2)).cbrt());
    let plummer = |p: &Particle| {
        0.5 * v(p).length_squared() - gm / (x(p).length_squared() + eps * eps).sqrt()
    };
    let e0 = plummer(&lower(&scene).particles[0]);
    for integrator in Integrator::FIXED {
        if integrator == Integrator::Euler {
            continue;
        }
        let mut s = scene.clone();
        s.integrator = integrator;
        let mut engine = make(&s);
        engine.step(s.steps).unwrap();
        let p = engine.particles().unwrap()[0];
        assert!(
            p.position[0] < -0.5,
            "{}: passed the centre",
            integrator.name()
        );
        let e = plummer(&p);
        eprintln!(
            "through the centre, {}: energy {:+.3e} relative",
            integrator.name(),
            (e - e0) / e0.abs()
        );
        assert!(
            (e - e0).abs() <= 0.01 * e0.abs(),
            "{}: energy {e} after the pass, {e0} before",
            integrator.name()
        );
    }
    let skip = self::scene("through_the_centre_skip.toml");
    let warning = advise(&skip)
        .warning(&skip, 1)
        .expect("the skip rule alone is flagged");
    assert!(warning.contains("exceeds"), "{warning}");
}

/// Coincident particles joined by a spring with d0 > 0 stay finite, after 1 and 100 steps,
/// under every integrator.
pub fn coincident_particles(make: MakeEngine) {
    let base = scene("coincident.toml");
    for integrator in Integrator::FIXED {
        let mut s = base.clone();
        s.integrator = integrator;
        let mut engine = make(&s);
        engine.step(1).unwrap();
        engine.step(99).unwrap();
        for p in engine.particles().unwrap() {
            assert!(
                x(&p).is_finite() && v(&p).is_finite(),
                "{}",
                integrator.name()
            );
        }
    }
}

/// Mass ratios: the chain of 1 kg and 1e-6 kg particles is flagged at its 1 ms step, and at
/// 0.9 of the step the advisor names it is stable: 20,000 steps stay finite with the energy in
/// symplectic Euler's band. Each normal mode of frequency w keeps the modified energy
/// I = E (1 + (h w / 2) sin 2phi) exactly, so E / E0 lies within
/// [(1 - T/2)/(1 + T/2), (1 + T/2)/(1 - T/2)] for T = h Omega, Omega the advisor's bound on w.
pub fn mass_ratios(make: MakeEngine) {
    let mut scene = scene("mass_ratio.toml");
    let advice = advise(&scene);
    assert!(advice.warning(&scene, 1).is_some(), "flagged");
    let Limit::Dt(h) = advice.limit(scene.integrator) else {
        panic!("a finite limit")
    };
    scene.dt = (0.9 * h) as f32;
    assert!(advice.warning(&scene, 1).is_none());
    let theta = scene.dt as f64 * advice.stiffest.as_ref().expect("springs").omega;
    let band = (1.0 - theta / 2.0) / (1.0 + theta / 2.0);
    let e0 = energy(&scene, &lower(&scene).particles);
    let mut engine = make(&scene);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..20 {
        engine.step(1000).unwrap();
        let e = energy(&scene, &engine.particles().unwrap());
        (lo, hi) = (lo.min(e / e0), hi.max(e / e0));
        assert!(
            e >= band * e0 && e <= e0 / band,
            "after {} steps: energy {e} from {e0}, band {band}",
            (k + 1) * 1000
        );
    }
    eprintln!(
        "mass ratios: advised {h:.3e} s, E/E0 in [{lo:.6}, {hi:.6}], band [{band:.6}, {:.6}]",
        1.0 / band
    );
}

/// A long run: the undamped oscillator at h omega = 0.1 for a million steps. Symplectic Euler's
/// relative energy error stays within 1.1 h omega / 2, with no trend (the last tenth no worse
/// than the first); RK4 loses N (h omega)^6 / 72 of it, to 10%. The CPU reference runs the
/// million steps; the GPU takes lockstep windows from its states at the start, the middle and
/// the end ([`gpu_windows`]), every GPU state within symplectic Euler's bound, and RK4's at
/// the millionth step losing what the CPU's does.
fn long_run(on: On) {
    let base = scene("long_oscillator.toml");
    let hw = 0.1f64;
    for integrator in [Integrator::SymplecticEuler, Integrator::Rk4] {
        let mut s = base.clone();
        s.integrator = integrator;
        let e0 = energy(&s, &lower(&s).particles);
        let error = |state: &[Particle]| (energy(&s, state) - e0) / e0;
        let rk4_loss = -(s.steps as f64) * hw.powi(6) / 72.0;
        let check_rk4 = |got: f64| {
            assert!(
                (got - rk4_loss).abs() <= 0.1 * rk4_loss.abs(),
                "RK4 lost {got} of the energy, expected {rk4_loss}"
            );
        };
        if let On::Gpu = on {
            let window = 25;
            let last = s.steps - window;
            let (mut worst, mut end) = (0f64, None);
            let Some(ctx) = gpu_context() else { return };
            let setup = lower(&s);
            let mut reference = CpuEngine::new(&setup);
            for from in [0, last / 2, last] {
                reference.step(from - reference.steps_done()).unwrap();
                gpu_window(&ctx, &setup, from, &mut reference, window, |step, state| {
                    let e = error(state);
                    worst = worst.max(e.abs());
                    if step == s.steps {
                        end = Some(e);
                    }
                });
            }
            eprintln!(
                "long run on the GPU, {}: worst energy error in the windows {worst:.4e}, at step {} {:+.4e}",
                integrator.name(),
                s.steps,
                end.unwrap()
            );
            match integrator {
                Integrator::SymplecticEuler => assert!(worst <= 1.1 * hw / 2.0, "{worst}"),
                _ => check_rk4(end.unwrap()),
            }
            continue;
        }
        let mut engine = cpu(&s);
        let chunk = 10_000u64;
        let chunks = s.steps / chunk;
        let mut errors = Vec::new();
        for _ in 0..chunks {
            engine.step(chunk).unwrap();
            errors.push(error(&engine.particles().unwrap()));
        }
        match integrator {
            Integrator::SymplecticEuler => {
                let worst = errors.iter().fold(0f64, |w, e| w.max(e.abs()));
                assert!(worst <= 1.1 * hw / 2.0, "symplectic Euler: {worst}");
                let tenth = errors.len() / 10;
                let first = errors[..tenth].iter().fold(0f64, |w, e| w.max(e.abs()));
                let last = errors[errors.len() - tenth..]
                    .iter()
                    .fold(0f64, |w, e| w.max(e.abs()));
                eprintln!("long run, symplectic Euler: worst {worst:.4e} (bound {:.4e}), first tenth {first:.4e}, last {last:.4e}", 1.1 * hw / 2.0);
                assert!(last <= first * 1.05, "a trend: {first} then {last}");
            }
            _ => {
                let got = *errors.last().unwrap();
                eprintln!("long run, RK4: energy {got:.4e}, predicted {rk4_loss:.4e}");
                check_rk4(got);
            }
        }
    }
}

/// Restitution never adds energy: an elastic ball (r = 1) dropped from 0.2 m bouncing a
/// thousand times on the ground and on a plane whose normal is 20 degrees off the axes
/// (gravity along its normal), and 31 times down a 20 degree slope; every integrator. Each
/// bounce is caught between two readbacks a few steps apart (the next crossing is predicted
/// from the state), and the energy after it may not exceed the energy before, up to the
/// rounding of the energy itself. The energy is the one each integrator conserves exactly in
/// free flight under constant gravity a: E + lag h a.v with lag = `Integrator::velocity_lag`
/// (explicit Euler -1/2, symplectic and implicit Euler +1/2, midpoint and RK4 0: they are
/// exact); E itself swings by h |a.v| / 2 about it, and explicit Euler's E grows by
/// h^2 |a|^2 / 2 a step.
///
/// The CPU reference takes every bounce. The GPU takes every 10th and the last from the
/// reference's state 3 or 4 steps before it (its state and what it carries, [`Carried`]) and
/// is held to the same bound: a bounce is 404 steps of one to five dispatches, and 1,000 of
/// them from the start took 284 s on lavapipe.
fn restitution_never_adds_energy(on: On) {
    let base = scene("elastic_bounce.toml");
    let tilt = 20f32.to_radians();
    let oblique = Vec3::new(tilt.sin() * 0.6, tilt.cos(), tilt.sin() * 0.8);
    let slope = Vec3::new(tilt.sin(), tilt.cos(), 0.0);
    let g = base.gravity.unwrap().length();
    // (plane normal, gravity, bounces).
    let cases = [
        ("ground", Vec3::Y, Vec3::new(0.0, -g, 0.0), 1000),
        ("oblique plane", oblique, -g * oblique, 1000),
        ("20 degree slope", slope, Vec3::new(0.0, -g, 0.0), 31),
    ];
    for (name, normal, gravity, bounces) in cases {
        for integrator in Integrator::FIXED {
            let mut s = base.clone();
            s.integrator = integrator;
            s.planes[0].normal = normal;
            s.gravity = Some(gravity);
            let label = format!("{name}, {}, {on:?}", integrator.name());
            let mut reference = CpuEngine::new(&lower(&s));
            let mut gpu = match on {
                On::Cpu => None,
                On::Gpu => {
                    let Some(ctx) = gpu_context() else { return };
                    Some(GpuEngine::new(&ctx, &lower(&s)).unwrap())
                }
            };
            let mut state = lower(&s).particles[0];
            let (mut worst, mut gain, mut windows) = (f64::NEG_INFINITY, f64::NEG_INFINITY, 0);
            for b in 0..bounces {
                let before = lead_to_crossing(&mut reference, &s, state, b)
                    .unwrap_or_else(|e| panic!("{label}: {e}"));
                let sampled = b % 10 == 0 || b + 1 == bounces;
                let carried = (sampled && gpu.is_some()).then(|| Carried::of(&mut reference));
                let on_cpu = through_crossing(&mut reference, &s, before, b)
                    .unwrap_or_else(|e| panic!("{label}: {e}"));
                let checked = match (&mut gpu, carried) {
                    (None, _) => Some(on_cpu),
                    (Some(engine), Some(carried)) => {
                        carried.hand_to(engine);
                        windows += 1;
                        Some(
                            through_crossing(engine, &s, before, b)
                                .unwrap_or_else(|e| panic!("{label}: {e}")),
                        )
                    }
                    (Some(_), None) => None,
                };
                state = on_cpu.after;
                if let Some(bounce) = checked {
                    worst = worst.max(bounce.beyond);
                    gain = gain.max(bounce.gain);
                }
            }
            eprintln!(
                "restitution ({on:?}, {windows} GPU bounces), {name}, {}: largest energy change of a bounce {gain:+.3e} J/kg, {worst:+.3e} beyond its rounding allowance",
                integrator.name()
            );
            assert!(worst <= 0.0, "{name}, {}: {worst}", integrator.name());
        }
    }
}

/// What a step carries into the next besides the particles (verlet's stored force, rk45's
/// k1 and controller), taken from the CPU reference and handed to the GPU engine, as lockstep
/// parity does.
struct Carried {
    particles: Vec<Particle>,
    base: Vec<motes::layout::State>,
    stages: Vec<motes::layout::State>,
    control: motes::layout::Control,
}

impl Carried {
    fn of(cpu: &mut CpuEngine) -> Carried {
        cpu.prime().unwrap();
        Carried {
            particles: cpu.state().to_vec(),
            base: cpu.scratch().0.to_vec(),
            stages: cpu.stages().to_vec(),
            control: cpu.control(),
        }
    }

    fn hand_to(&self, gpu: &mut GpuEngine) {
        gpu.set_particles(&self.particles).unwrap();
        gpu.set_carried(&self.base, &self.stages, &self.control)
            .unwrap();
    }
}

/// One bounce of [`restitution_never_adds_energy`] ([`through_crossing`]): the state after
/// it, the energy it gained, and that gain beyond its rounding allowance (<= 0 when within
/// it).
#[derive(Clone, Copy)]
struct Bounce {
    after: Particle,
    gain: f64,
    beyond: f64,
}

/// Steps the engine from `state` (its own) to 3 or 4 steps before the plane crossing that the
/// state predicts, and returns the state there.
fn lead_to_crossing(
    engine: &mut dyn Engine,
    scene: &Scene,
    state: Particle,
    b: usize,
) -> Result<Particle, String> {
    let plane = scene.planes[0];
    let n = plane.normal.normalize().as_dvec3();
    let c = n.dot(plane.point.as_dvec3());
    let a_n = n.dot(scene.gravity.unwrap().as_dvec3());
    let h = scene.dt as f64;
    // Time to the crossing: d + v_n t + a_n t^2 / 2 = 0.
    let d = n.dot(x(&state)) - c;
    let v_n = n.dot(v(&state));
    let t = (-v_n - (v_n * v_n - 2.0 * a_n * d).sqrt()) / a_n;
    let lead = ((t / h).floor() as i64 - 3).max(0) as u64;
    if lead > 0 {
        engine.step(lead).map_err(|e| e.to_string())?;
    }
    let before = engine.particles().map_err(|e| e.to_string())?[0];
    if n.dot(v(&before)) >= 0.0 {
        return Err(format!(
            "bounce {b}: moving away from the plane before the crossing"
        ));
    }
    Ok(before)
}

/// Steps the engine from `before` (its state, 3 or 4 steps before a crossing) through the
/// bounce, and checks that the energy did not rise beyond its rounding.
fn through_crossing(
    engine: &mut dyn Engine,
    scene: &Scene,
    before: Particle,
    b: usize,
) -> Result<Bounce, String> {
    let n = scene.planes[0].normal.normalize().as_dvec3();
    let a = scene.gravity.unwrap().as_dvec3();
    let lag = scene.integrator.velocity_lag() as f64 * scene.dt as f64;
    let energy = |p: &Particle| 0.5 * v(p).length_squared() - a.dot(x(p)) + lag * a.dot(v(p));
    // Five steps carry it through the crossing predicted 3 to 4 steps ahead (one readback
    // instead of one a step); then one at a time if it has not bounced yet.
    let mut steps = 0;
    let after = loop {
        let k = if steps == 0 { 5 } else { 1 };
        engine.step(k).map_err(|e| e.to_string())?;
        steps += k;
        let after = engine.particles().map_err(|e| e.to_string())?[0];
        if n.dot(v(&after)) > 0.0 {
            break after;
        }
        if steps > 8 {
            return Err(format!(
                "bounce {b}: no bounce within 8 steps of the predicted crossing"
            ));
        }
    };
    // Rounding: every step (and each of the two readings) rounds v and x to f32, which
    // moves v^2/2 by up to |v| ulp(v) <= 2 eps |v|^2 and a.x by up to 2 eps |a||x|.
    let speed2 = v(&before).length_squared().max(v(&after).length_squared());
    let allowance = rounding_floor(steps + 2, 2.0 * (speed2 + a.length() * x(&before).length()));
    let gain = energy(&after) - energy(&before);
    if gain > allowance {
        return Err(format!(
            "bounce {b}: energy {} after {} (allowed {allowance:e} more)",
            energy(&after),
            energy(&before)
        ));
    }
    Ok(Bounce {
        after,
        gain,
        beyond: gain - allowance,
    })
}

/// A resting stack: a spring chain dropped onto the floor settles with no particle below the
/// plane and its kinetic energy going to 0.
pub fn resting_chain(make: MakeEngine) {
    let scene = scene("resting_chain.toml");
    let mut engine = make(&scene);
    let mut ke = Vec::new();
    for _ in 0..scene.steps / 500 {
        engine.step(500).unwrap();
        let state = engine.particles().unwrap();
        assert!(
            state.iter().all(|p| p.position[1] >= 0.0),
            "below the floor"
        );
        ke.push(
            state
                .iter()
                .map(|p| 0.05 * v(p).length_squared())
                .sum::<f64>(),
        );
    }
    eprintln!(
        "resting chain: kinetic energy {:e} J at the end",
        ke.last().unwrap()
    );
    assert!(*ke.last().unwrap() < 1e-10, "still moving: {ke:?}");
}

/// Far from the origin: the stiff cloth moved 1e4 m and 2.5e4 m along the diagonal (1, 1, 1)
/// hangs the same as at the origin. Its displacements (final minus initial position, each
/// in f32 as the engine holds them) agree with a float64 run at the origin to within 1e-3 m.
/// f32 spaces numbers 2^-10 m = 9.8e-4 m apart below 2^14 m and 1.95e-3 m above, so 1e-3 m
/// holds while every coordinate stays below 16,384 m: |x| up to 28,000 m on the diagonal
/// (measured: 3.9e-4 m at 1e4 m, 8.7e-4 m at 2.5e4 m, whose coordinates are 14,434 m, and
/// 1.7e-3 m at 3e4 m, whose coordinates are 17,320 m). At the origin the same run is within
/// 1e-6 m (5.5e-8 m measured).
pub fn far_from_origin(make: MakeEngine) {
    let base = scene("stiff_cloth.toml");
    let steps = base.steps;
    let mut truth = motes::engine::cpu::CpuEngine::<f64>::in_precision(&lower(&base));
    truth.step(steps).unwrap();
    let x0: Vec<DVec3> = base
        .particles
        .iter()
        .map(|p| p.position.as_dvec3())
        .collect();
    let truth: Vec<DVec3> = truth
        .state()
        .iter()
        .zip(&x0)
        .map(|(p, x0)| DVec3::from_array(p.position) - *x0)
        .collect();
    let diagonal = Vec3::ONE.normalize();
    for (offset, allowed) in [(0.0f32, 1e-6), (1.0e4, 1e-3), (2.5e4, 1e-3)] {
        // The 1e4 m case is the scene file a user can run; the others are moved here.
        let mut s = if offset == 1.0e4 {
            scene("far_from_origin.toml")
        } else {
            base.clone()
        };
        if offset != 1.0e4 {
            for p in &mut s.particles {
                p.position += diagonal * offset;
            }
        }
        let start: Vec<DVec3> = s.particles.iter().map(|p| p.position.as_dvec3()).collect();
        let mut engine = make(&s);
        engine.step(steps).unwrap();
        let worst = engine
            .particles()
            .unwrap()
            .iter()
            .enumerate()
            .map(|(i, p)| (x(p) - start[i] - truth[i]).abs().max_element())
            .fold(0.0, f64::max);
        eprintln!("far from the origin: offset {offset} m, displacement error {worst:e} m");
        assert!(
            worst < allowed,
            "offset {offset} m: displacement error {worst:e} m, allowed {allowed:e} m"
        );
    }
}

/// Which engine a long case runs on: the CPU reference, the whole run; or the GPU, in lockstep
/// windows from the reference's states ([`gpu_window`]).
#[derive(Clone, Copy, Debug)]
enum On {
    Cpu,
    Gpu,
}

/// One lockstep window: from `reference`'s state (step `from`), `len` steps, each taken by the
/// GPU from the reference's state and compared with the reference's step by the parity
/// policy, and `check` run on every GPU state. A window at step 10,000 shows what 10,000 GPU
/// steps would: the GPU's step from the states the reference passes through is the
/// reference's step (bit for bit on lavapipe through Vulkan, within the policy elsewhere), and
/// the reference's whole run is checked by the CPU case.
fn gpu_window(
    ctx: &motes::engine::gpu::GpuContext,
    setup: &motes::plan::Setup,
    from: u64,
    reference: &mut CpuEngine,
    len: u64,
    check: impl FnMut(u64, &[Particle]),
) {
    let report = parity::lockstep(
        ctx,
        setup,
        from,
        reference,
        len,
        POLICY,
        Kernels::Fused,
        check,
    )
    .unwrap();
    assert!(report.passed(), "window from step {from}: {report}");
    if expected(&ctx.info).lockstep_identical(setup.plan.integrator) {
        assert_eq!(
            report.identical,
            report.compared,
            "window from step {from}: not bit-identical on {}: {report}",
            ctx.describe()
        );
    }
    eprintln!(
        "GPU window from step {from}: {len} lockstep steps, {} of {} components bit-identical",
        report.identical, report.compared
    );
}

/// The cases that run whole on both engines.
macro_rules! both {
    ($($name:ident),* $(,)?) => {
        mod on_cpu {
            $( #[test] fn $name() { super::$name(super::cpu); } )*
        }
        mod on_gpu {
            $(
                #[test]
                fn $name() {
                    if super::gpu_context().is_none() {
                        return;
                    }
                    super::$name(super::gpu);
                }
            )*
        }
    };
}

/// The long cases: whole on the CPU reference, in windows on the GPU ([`On`]).
macro_rules! windowed {
    ($($name:ident),* $(,)?) => {
        mod on_cpu_whole {
            $( #[test] fn $name() { super::$name(super::On::Cpu); } )*
        }
        mod on_gpu_windows {
            // Each case takes the GPU context itself, after the CPU work its windows start
            // from (on GL the context comes with the binary's one GPU turn).
            $( #[test] fn $name() { super::$name(super::On::Gpu); } )*
        }
    };
}

both!(
    stiff_cloth,
    high_speed_impact,
    wedge,
    through_the_attractors_centre,
    coincident_particles,
    mass_ratios,
    resting_chain,
    far_from_origin,
);

windowed!(
    closed_box_at_speed,
    long_run,
    restitution_never_adds_energy,
    w3_cloth
);
