//! `rk45`, the adaptive Dormand-Prince 5(4) integrator, on both engines: it meets its
//! tolerance on an eccentric orbit, its error follows the tolerance, the GPU run is
//! bit-identical run to run and to the CPU's, and it needs no readback per step.

mod common;

use glam::{DVec3, Vec3};
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::GpuEngine;
use motes::plan::lower;
use motes::scene::{Attractor, Integrator, ParticleInit, Tolerance};
use motes::{Engine, Scene};

use common::gpu_context;

/// The orbit of `tests/accuracy.rs`: e = 0.5, G M = 1, a = 1, period 2 pi, started at a true
/// anomaly of 1 rad. `intervals` output steps of dt = period / intervals make one period, so
/// the exact end state is the start.
fn orbit(intervals: u64, rtol: f32) -> (Scene, DVec3, DVec3) {
    let (x, v) = common::eccentric_orbit_start();
    let period = 2.0 * std::f64::consts::PI;
    let (x0, v0) = (x.as_vec3(), v.as_vec3());
    let scene = Scene::builder()
        .dt((period / intervals as f64) as f32)
        .steps(intervals)
        .integrator(Integrator::Rk45)
        .tolerance(Tolerance { rtol, atol: 1e-9 })
        .particle(ParticleInit::new(x0, 1.0).with_velocity(v0))
        .attractor(Attractor::new(Vec3::ZERO, 1.0))
        .build()
        .unwrap();
    (scene, x0.as_dvec3(), v0.as_dvec3())
}

/// The orbit's length scale: the largest extent of its bounding box, 2a (from perihelion
/// a (1 - e) to aphelion a (1 + e) on the far side).
const L: f64 = 2.0;

/// The end error of one period over L, and the run's accepted and rejected steps.
fn end_error(engine: &mut dyn Engine, scene: &Scene, x0: DVec3) -> (f64, u32, u32) {
    engine.step(scene.steps).unwrap();
    let p = engine.particles().unwrap()[0];
    let c = engine
        .adaptive_stats()
        .unwrap()
        .expect("rk45 reports its steps");
    (
        (Vec3::from_array(p.position).as_dvec3() - x0).length() / L,
        c.accepted,
        c.rejected,
    )
}

/// Output intervals of a tenth of the period, so that the controller, not the output
/// interval, sets the step. The f32 floor of this measure (the start state rounded to f32,
/// the end time to f32 sums of steps) is 3e-6 to 1.2e-5 of L, measured with RK4 and rk45 at
/// fixed steps of T/400 to T/1600; so rtol from 1e-3 to 1e-5 is above it (at 1e-6 the error,
/// 3.8e-6, is at it).
///
/// The end error is within 10 rtol (measured: 3.3, 2.7 and 4.7 rtol), with the controller's
/// safety factor 0.5 (`rk45::SAFETY`; with 0.9 it was 34 to 60 rtol, docs/physics.md, rk45). Tolerance
/// proportionality is checked too: each tenfold cut in rtol cuts the error at least fivefold.
fn tolerance_is_met(make: fn(&Scene) -> Box<dyn Engine>) {
    let mut last: Option<f64> = None;
    for rtol in [1e-3f32, 1e-4, 1e-5] {
        let (scene, x0, _) = orbit(10, rtol);
        let mut engine = make(&scene);
        let (err, accepted, rejected) = end_error(engine.as_mut(), &scene, x0);
        eprintln!(
            "rk45 orbit rtol {rtol:e} on {}: end error {err:.3e} of L = {:.1} rtol, {accepted} accepted, {rejected} rejected",
            engine.backend(),
            err / rtol as f64
        );
        assert!(
            err > 1e-5,
            "rtol {rtol:e}: error {err:e} is at the f32 floor"
        );
        assert!(
            err <= 10.0 * rtol as f64,
            "rtol {rtol:e}: end error {err:e} of L is more than 10 rtol"
        );
        assert!(
            accepted > scene.steps as u32,
            "the controller never cut a step ({accepted} accepted, {rejected} rejected)"
        );
        if let Some(prev) = last {
            assert!(
                err * 5.0 <= prev,
                "rtol {rtol:e}: error {err:e} after {prev:e} at ten times the tolerance"
            );
        }
        last = Some(err);
    }
}

#[test]
fn rk45_meets_its_tolerance_on_the_orbit_cpu() {
    tolerance_is_met(common::cpu);
}

#[test]
fn rk45_meets_its_tolerance_on_the_orbit_gpu() {
    if gpu_context().is_none() {
        return;
    }
    tolerance_is_met(common::gpu);
}

/// The GPU chooses the same steps as the CPU, bit for bit (the controller is a chain of
/// comparisons of exactly rounded products, and the error norm is reduced in the same fixed
/// order); two GPU runs are bit-identical; and a run of 100 output steps reads the
/// controller back once per batch of attempts, far fewer times than it has steps.
#[test]
fn rk45_gpu_is_deterministic_matches_the_cpu_and_reads_back_per_batch() {
    let Some(ctx) = gpu_context() else { return };
    let (scene, _, _) = orbit(100, 1e-7);
    let mut runs = Vec::new();
    for _ in 0..2 {
        let mut gpu = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
        let before = gpu.readbacks();
        gpu.step(scene.steps).unwrap();
        let readbacks = gpu.readbacks() - before;
        let c = gpu.control().unwrap().unwrap();
        eprintln!(
            "rk45 GPU: {} steps, {} accepted, {} rejected, {readbacks} readbacks",
            scene.steps, c.accepted, c.rejected
        );
        assert!(
            readbacks <= scene.steps / 10,
            "{readbacks} readbacks for {} steps",
            scene.steps
        );
        runs.push((gpu.particles().unwrap(), c));
    }
    assert_eq!(runs[0].0, runs[1].0, "two GPU runs differ");
    assert_eq!(runs[0].1, runs[1].1, "two GPU runs chose different steps");
    let mut cpu = CpuEngine::new(&lower(&scene));
    cpu.step(scene.steps).unwrap();
    assert_eq!(
        cpu.state(),
        &runs[0].0[..],
        "the GPU's run is not the CPU's"
    );
    // The steps chosen (the CPU counts its intervals one output step at a time, the GPU per
    // run of steps; the rest is the same).
    let steps =
        |c: motes::layout::Control| (c.h, c.t, c.msq, c.h_min, c.h_max, c.accepted, c.rejected);
    let (cc, gc) = (cpu.control(), runs[0].1);
    assert_eq!(
        steps(cc),
        steps(gc),
        "the GPU chose other steps than the CPU"
    );
    assert!(
        gc.accepted > scene.steps as u32,
        "the controller never cut a step: {gc:?}"
    );
}

/// Each output step ends exactly on its multiple of dt: a run of 10 steps and one of 5 + 5
/// (a sample in between, as `--every 5` takes it) end in the same state, and the step that
/// ends each interval is cut to the time left.
#[test]
fn rk45_samples_land_on_multiples_of_dt() {
    let (scene, _, _) = orbit(10, 1e-6);
    let mut whole = CpuEngine::new(&lower(&scene));
    whole.step(10).unwrap();
    let mut halves = CpuEngine::new(&lower(&scene));
    halves.step(5).unwrap();
    halves.step(5).unwrap();
    assert_eq!(whole.state(), halves.state());
    let c = whole.control();
    assert!(
        c.h_max <= scene.dt,
        "a step {} beyond the interval",
        c.h_max
    );
    assert_eq!(c.t, 0.0, "the run did not end on an interval boundary");
}

/// A bad tolerance is an error naming the key; one below what f32 can honour is raised to
/// 1e-7 with a note.
#[test]
fn rk45_tolerance_errors_and_clamp() {
    for (rtol, atol, key) in [
        (0.0f32, 1e-9f32, "simulation.tolerance.rtol"),
        (1e-6, -1.0, "simulation.tolerance.atol"),
    ] {
        let err = Scene::builder()
            .integrator(Integrator::Rk45)
            .tolerance(Tolerance { rtol, atol })
            .particle(ParticleInit::new(Vec3::ZERO, 1.0))
            .build()
            .unwrap_err()
            .to_string();
        assert!(err.contains(key), "{err}");
    }
    let scene = Scene::builder()
        .integrator(Integrator::Rk45)
        .tolerance(Tolerance {
            rtol: 1e-9,
            atol: 1e-9,
        })
        .particle(ParticleInit::new(Vec3::ZERO, 1.0))
        .build()
        .unwrap();
    assert_eq!(scene.tolerance.rtol, motes::scene::RK45_MIN_RTOL);
    assert_eq!(scene.notes().len(), 1, "{:?}", scene.notes());
}
