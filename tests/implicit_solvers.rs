//! `implicit_euler`'s two solvers against closed forms and each other, on both engines: the
//! block-Jacobi CG with its warm start, replacement and accept bound, and vertex block
//! descent with its colouring and line search.

mod common;

use glam::Vec3;
use motes::engine::cpu::CpuEngine;
use motes::layout::Particle;
use motes::plan::lower;
use motes::plan::Kernels;
use motes::scene::file::load;
use motes::scene::{ImplicitSolver, ParticleInit, Spring};
use motes::study::parity::{self, POLICY};
use motes::{Engine, Error, Integrator, Scene};

use common::{cpu, gpu, gpu_context, MakeEngine};

fn hard(name: &str) -> Scene {
    let path = format!("{}/examples/hard/{name}", env!("CARGO_MANIFEST_DIR"));
    load(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn with_solver(mut scene: Scene, method: ImplicitSolver) -> Scene {
    scene.solver.method = method;
    scene
}

/// A particle on a spring to a pinned anchor, moving along the spring's axis, with spring
/// damping, drag and gravity along it: there the spring is linear in x and backward Euler's
/// step has a closed form (below), and both solvers must reach it: CG's linearised system is the exact one, and block descent's
/// potential is a quadratic whose one Newton step is its minimum. Soft (k h^2 / m = 0.1) and
/// stiff (1e4) alike, each to a few ulps of the velocity's scale.
fn axial_spring_steps_as_backward_euler(make: MakeEngine) {
    for method in ImplicitSolver::ALL {
        for (k, kd) in [(10.0f32, 0.5f32), (1.0e6, 20.0)] {
            let (m, h, drag, d0) = (1.0f32, 0.01f32, 0.3f32, 1.0f32);
            let (x0, v0) = (-1.2f32, 0.7f32);
            let mut scene = Scene::builder()
                .dt(h)
                .integrator(Integrator::ImplicitEuler)
                .particle(ParticleInit::new(Vec3::ZERO, 1.0).pinned())
                .particle(
                    ParticleInit::new(Vec3::new(0.0, x0, 0.0), m)
                        .with_velocity(Vec3::new(0.0, v0, 0.0)),
                )
                .spring(Spring::new(0, 1, k, kd).with_rest_length(d0))
                .gravity(Vec3::new(0.0, -9.81, 0.0))
                .drag(drag, Vec3::ZERO)
                .build()
                .unwrap();
            scene.solver.method = method;
            scene.solver.iterations = 1;
            let mut engine = make(&scene);
            engine.step(1).unwrap();
            let p = engine.particles().unwrap()[1];
            // m (v1 - v0) = h (m g - k (|x1| - d0) s - kd v1 - drag v1), x1 = x0 + h v1, with
            // the spring along y below the anchor: |x1| = -x1, its force +k (-x1 - d0).
            let (m, h, k, kd, drag) = (m as f64, h as f64, k as f64, kd as f64, drag as f64);
            let (x0, v0, d0) = (x0 as f64, v0 as f64, d0 as f64);
            let v1 =
                (m * v0 + h * (-9.81 * m + k * (-x0 - d0))) / (m + h * kd + h * drag + h * h * k);
            let scale = v0.abs() + v1.abs() + h * 9.81;
            let err = (p.velocity[1] as f64 - v1).abs();
            assert!(
                err <= 64.0 * f32::EPSILON as f64 * scale * (1.0 + h * h * k / m),
                "{} k {k}: v1 {} against backward Euler's {v1} ({err:e})",
                method.name(),
                p.velocity[1]
            );
            assert_eq!(p.velocity[0], 0.0);
            assert_eq!(p.velocity[2], 0.0);
        }
    }
}

/// Kinetic + gravitational + spring energy, in f64.
fn energy(scene: &Scene, state: &[Particle]) -> f64 {
    let g = scene.gravity.unwrap_or(Vec3::ZERO).as_dvec3();
    let x = |p: &Particle| Vec3::from_array(p.position).as_dvec3();
    let mut e = 0.0;
    for (p, init) in state.iter().zip(&scene.particles) {
        let m = init.mass as f64;
        if !init.pinned {
            e += 0.5 * m * Vec3::from_array(p.velocity).as_dvec3().length_squared();
        }
        e -= m * g.dot(x(p));
    }
    for s in &scene.springs {
        let len = x(&state[s.a as usize]).distance(x(&state[s.b as usize]));
        e += 0.5 * s.ks as f64 * (len - s.rest_length as f64).powi(2);
    }
    e
}

/// The largest |L - d0| / d0 over the springs.
fn strain(scene: &Scene, state: &[Particle]) -> f64 {
    let x = |i: u32| Vec3::from_array(state[i as usize].position).as_dvec3();
    scene
        .springs
        .iter()
        .map(|s| ((x(s.a).distance(x(s.b)) - s.rest_length as f64) / s.rest_length as f64).abs())
        .fold(0.0, f64::max)
}

/// Block descent's every step lowers the incremental potential from the state it starts at,
/// so on the light cloth (10 g, k = 1e6, dt = 1/60, k h^2 / m = 2.8e4) it never gains
/// energy, stays finite for the 10 s, and its strain stays under 1%. (Its sweeps lag the fall
/// at this stiffness: docs/numerics.md, "Block descent".)
fn block_descent_never_gains_energy_on_the_light_cloth(make: MakeEngine) {
    let scene = with_solver(hard("light_cloth.toml"), ImplicitSolver::BlockDescent);
    let e0 = energy(&scene, &lower(&scene).particles);
    let mut engine = make(&scene);
    let (mut worst, mut worst_strain) = (f64::NEG_INFINITY, 0.0f64);
    for _ in 0..scene.steps / 20 {
        engine.step(20).unwrap();
        let state = engine.particles().unwrap();
        worst = worst.max(energy(&scene, &state) - e0);
        worst_strain = worst_strain.max(strain(&scene, &state));
    }
    // Rounding: the energy's terms are about m g y ~ 28 J in all; f32 positions carry
    // 1.2e-7 of that.
    assert!(
        worst <= 1e-6 * e0.abs(),
        "block descent raised the energy by {worst:e} J"
    );
    assert!(worst_strain <= 0.01, "strain {worst_strain}");
}

/// The light cloth at the defaults (CG with one Newton correction) runs its 10 s: its solves
/// stop short of the 1e-5 tolerance, which f32 cannot reach at this conditioning, and are
/// taken under the accept bound with a counted warning instead of stopping the run; its
/// energy never rises above its start (1e-6 relative: the start's 28 J carry f32's 1.2e-7),
/// and its strain stays under 1% throughout and at the end. Without the correction
/// (`newton_iterations = 0`, the linearised step alone) the same run gains energy, which is
/// what the correction is for: 3.0 J, measured, of the fall's 7.8 J.
fn cg_holds_the_light_cloth_at_its_defaults(make: MakeEngine) {
    let scene = hard("light_cloth.toml");
    assert_eq!(scene.solver.method, ImplicitSolver::Cg);
    assert_eq!(scene.solver.newton, 1);
    let e0 = energy(&scene, &lower(&scene).particles);
    let mut engine = make(&scene);
    let (mut worst, mut worst_strain) = (f64::NEG_INFINITY, 0.0f64);
    for _ in 0..scene.steps / 10 {
        engine.step(10).unwrap();
        let state = engine.particles().unwrap();
        worst = worst.max(energy(&scene, &state) - e0);
        worst_strain = worst_strain.max(strain(&scene, &state));
    }
    assert!(
        worst <= 1e-6 * e0.abs(),
        "the energy rose {worst:e} J above its start"
    );
    assert!(worst_strain <= 0.01, "strain {worst_strain}");
    let mut linear = scene.clone();
    linear.solver.newton = 0;
    let mut engine0 = make(&linear);
    let mut gained = f64::NEG_INFINITY;
    for _ in 0..3 {
        engine0.step(10).unwrap();
        gained = gained.max(energy(&linear, &engine0.particles().unwrap()) - e0);
    }
    assert!(
        gained > 1.0,
        "the linearised step alone gained only {gained:e} J: the correction is not shown to matter"
    );
    let state = engine.particles().unwrap();
    assert!(state
        .iter()
        .all(|p| p.position.iter().chain(&p.velocity).all(|c| c.is_finite())));
    let s = strain(&scene, &state);
    assert!(s <= 0.01, "strain at the end {s}");
    let stats = engine.solve_stats().unwrap().expect("an implicit solve");
    // The linearised step and its Newton corrections, each a solve.
    assert_eq!(stats.solves, scene.steps * (1 + scene.solver.newton as u64));
    eprintln!(
        "light cloth (cg): {:.1} iterations on average, {} at most, {} solves taken under the accept bound",
        stats.mean_iterations(),
        stats.max_iterations,
        stats.accepted
    );
}

/// A solve that stays above the accept bound stops the run at its step, with the residual,
/// the bound and what to change in the message.
fn a_useless_solve_stops_the_run_and_says_what_to_change(make: MakeEngine) {
    let mut scene = hard("w3_cloth.toml");
    scene.solver.cg_max_iterations = 2;
    let mut engine = make(&scene);
    match engine.step(5) {
        Err(e @ Error::Solve { .. }) => {
            let Error::Solve {
                step,
                residual,
                bound,
                ..
            } = e
            else {
                unreachable!()
            };
            assert!((1..=5).contains(&step), "{e}");
            assert!(residual > bound && bound > 0.0, "{e}");
            let text = e.to_string();
            assert!(
                text.contains("accept bound") && text.contains("block_descent"),
                "{text}"
            );
        }
        other => panic!("two CG iterations cannot hold W3: {other:?}"),
    }
}

/// The heavy-light chain (masses 1 kg and 1e-4 kg, k = 1e4, dt = 1/60) hangs at the defaults
/// with each spring stretched by the weight below it over k.
fn mass_ratio_chain_hangs_by_its_weights(make: MakeEngine) {
    let scene = hard("heavy_light_chain.toml");
    let mut engine = make(&scene);
    engine.step(scene.steps).unwrap();
    let state = engine.particles().unwrap();
    let masses: Vec<f64> = scene.particles.iter().map(|p| p.mass as f64).collect();
    for (j, s) in scene.springs.iter().enumerate() {
        let a = Vec3::from_array(state[s.a as usize].position).as_dvec3();
        let b = Vec3::from_array(state[s.b as usize].position).as_dvec3();
        let stretch = a.distance(b) - s.rest_length as f64;
        let load: f64 = masses[j + 1..].iter().sum::<f64>() * 9.81 / s.ks as f64;
        // f32 positions near 1 m resolve 6e-8 m; the lightest load is 1e-7 m.
        assert!(
            (stretch - load).abs() <= 0.02 * load + 2e-7,
            "spring {j}: stretched {stretch:e} m, the load below over k is {load:e} m"
        );
    }
}

/// The multigrid preconditioner takes W3's slow modes: over its first 10 steps at the
/// defaults (`preconditioner = "auto"`, multigrid at W3's kappa of 4.4e5) the solves take at
/// most a fifth of block Jacobi's iterations (measured: 30 a solve against 220), every
/// solve converges (none is taken under the accept bound), and the two end within the
/// solves' slack of each other: both stop at relative residuals near 1e-2 of an impulse that
/// moves the cloth about h |v| = 0.03 m a step, so 10 steps differ by well under 1 cm
/// (measured: 2.8 mm on the CPU, 3.5 mm on llvmpipe).
fn multigrid_cuts_w3s_iterations(make: MakeEngine) {
    let scene = hard("w3_cloth.toml");
    assert_eq!(
        scene.solver.preconditioner,
        motes::scene::Preconditioner::Auto
    );
    let plan = motes::plan::lower(&scene).plan;
    assert_eq!(plan.multigrid, vec![484, 64, 9]);
    let mut jacobi = scene.clone();
    jacobi.solver.preconditioner = motes::scene::Preconditioner::BlockJacobi;
    assert!(motes::plan::lower(&jacobi).plan.multigrid.is_empty());
    let run = |s: &Scene| {
        let mut e = make(s);
        e.step(10).unwrap();
        (e.solve_stats().unwrap().unwrap(), e.particles().unwrap())
    };
    let (mg, mg_state) = run(&scene);
    let (bj, bj_state) = run(&jacobi);
    assert_eq!(mg.solves, 20);
    assert_eq!((mg.accepted, bj.accepted), (0, 0), "{mg:?} {bj:?}");
    assert!(
        5 * mg.total_iterations <= bj.total_iterations,
        "multigrid {mg:?} against block Jacobi {bj:?}"
    );
    let apart = mg_state
        .iter()
        .zip(&bj_state)
        .map(|(a, b)| (Vec3::from_array(a.position) - Vec3::from_array(b.position)).length())
        .fold(0.0f32, f32::max);
    assert!(
        apart < 0.01,
        "the two preconditioners' cloths {apart} m apart"
    );
    eprintln!(
        "W3, 10 steps: multigrid {:.1} iterations a solve, block Jacobi {:.1}; {apart:e} m apart",
        mg.mean_iterations(),
        bj.mean_iterations()
    );
}

/// `motes check` (the advisor) says which preconditioner the scene's solve takes.
#[test]
fn the_advisor_names_the_preconditioner() {
    let w3 = hard("w3_cloth.toml");
    let report = motes::scene::stability::advise(&w3).report(&w3, 1, &lower(&w3).plan.multigrid);
    assert!(
        report.contains("with multigrid over 4096 -> 484 -> 64 -> 9 nodes"),
        "{report}"
    );
    let stiff = hard("stiff_cloth.toml");
    let report =
        motes::scene::stability::advise(&stiff).report(&stiff, 1, &lower(&stiff).plan.multigrid);
    assert!(
        report.contains("with block Jacobi takes at most about"),
        "{report}"
    );
}

mod on_cpu {
    #[test]
    fn multigrid_cuts_w3s_iterations() {
        super::multigrid_cuts_w3s_iterations(super::cpu);
    }
    #[test]
    fn axial_spring_steps_as_backward_euler() {
        super::axial_spring_steps_as_backward_euler(super::cpu);
    }
    #[test]
    fn block_descent_never_gains_energy_on_the_light_cloth() {
        super::block_descent_never_gains_energy_on_the_light_cloth(super::cpu);
    }
    #[test]
    fn cg_holds_the_light_cloth_at_its_defaults() {
        super::cg_holds_the_light_cloth_at_its_defaults(super::cpu);
    }
    #[test]
    fn a_useless_solve_stops_the_run_and_says_what_to_change() {
        super::a_useless_solve_stops_the_run_and_says_what_to_change(super::cpu);
    }
    #[test]
    fn mass_ratio_chain_hangs_by_its_weights() {
        super::mass_ratio_chain_hangs_by_its_weights(super::cpu);
    }
}

mod on_gpu {
    macro_rules! on_gpu {
        ($($name:ident),*) => {
            $(
                #[test]
                fn $name() {
                    if super::gpu_context().is_none() {
                        return;
                    }
                    super::$name(super::gpu);
                }
            )*
        };
    }
    on_gpu!(
        multigrid_cuts_w3s_iterations,
        axial_spring_steps_as_backward_euler,
        block_descent_never_gains_energy_on_the_light_cloth,
        cg_holds_the_light_cloth_at_its_defaults,
        a_useless_solve_stops_the_run_and_says_what_to_change,
        mass_ratio_chain_hangs_by_its_weights
    );
}

/// Block descent in lockstep with the CPU on the example cloth (32 x 32, bend springs: eight
/// colours), fused and per pass: within the parity policy and block descent's slack on every
/// adapter (not bit for bit: lavapipe and llvmpipe contract multiply-adds into fma, which
/// the CPU does not, and the displacement iterate makes that visible; docs/numerics.md); and
/// two GPU runs of the same steps are bit-identical (no atomics: each colour writes its own
/// particles).
#[test]
fn gpu_block_descent_keeps_lockstep_and_repeats_bit_for_bit() {
    let Some(ctx) = gpu_context() else {
        return;
    };
    let path = format!("{}/examples/scenes/cloth.toml", env!("CARGO_MANIFEST_DIR"));
    let mut scene = load(std::path::Path::new(&path)).unwrap();
    scene.integrator = Integrator::ImplicitEuler;
    scene.solver.method = ImplicitSolver::BlockDescent;
    scene.solver.iterations = 10;
    let setup = lower(&scene);
    assert!(setup.colouring.colours() >= 4);
    for kernels in [Kernels::Fused, Kernels::PerPass] {
        let mut cpu_engine = CpuEngine::with_kernels(&setup, kernels);
        let report = parity::lockstep(
            &ctx,
            &setup,
            0,
            &mut cpu_engine,
            20,
            POLICY,
            kernels,
            |_, _| {},
        )
        .unwrap();
        assert!(report.passed(), "{kernels:?}: {report}");
    }
    let run = || {
        let mut g = motes::engine::gpu::GpuEngine::new(&ctx, &setup).unwrap();
        g.step(30).unwrap();
        g.particles().unwrap()
    };
    let (a, b) = (run(), run());
    assert!(
        a.iter()
            .zip(&b)
            .all(|(p, q)| p.position == q.position && p.velocity == q.velocity),
        "two GPU runs differ"
    );
}

/// W3 (64 x 64, 0.1 g, k = 1e4, dt = 1/60) on the GPU through its release, where the
/// one-workgroup solve runs its multigrid-preconditioned CG in chunks of iterations, each
/// with the coarse cycle (`layout::dispatch::small_solve_chunk`): its first step in lockstep
/// with the CPU, from the same state, within the parity policy and the solve's slack; and
/// two steps run straight on, the warm start carried, take the CPU's solves, more
/// iterations than one chunk holds, and within 1% of the CPU's iterations (lavapipe
/// contracts multiply-adds into fma, so the two round apart in the last bits and the
/// iteration counts may differ by a few). One dispatch running the whole solve stopped on
/// llvmpipe, which ends an invocation's loops past 65,535 trips, and the run stopped at its
/// first step as "did not converge after 0 iterations" (`layout::dispatch::LOOP_BUDGET`).
#[test]
fn gpu_holds_w3_through_its_release() {
    let Some(ctx) = gpu_context() else {
        return;
    };
    let setup = lower(&hard("w3_cloth.toml"));
    let mut cpu_engine = CpuEngine::with_kernels(&setup, Kernels::Fused);
    let report = parity::lockstep(
        &ctx,
        &setup,
        0,
        &mut cpu_engine,
        1,
        POLICY,
        Kernels::Fused,
        |_, _| {},
    )
    .unwrap();
    assert!(report.passed(), "{report}");
    let stats = |e: &mut dyn Engine| {
        e.step(2).unwrap();
        e.solve_stats()
            .unwrap()
            .expect("an implicit scene has solve statistics")
    };
    let on_cpu = stats(&mut CpuEngine::new(&setup));
    let on_gpu = stats(&mut motes::engine::gpu::GpuEngine::new(&ctx, &setup).unwrap());
    assert_eq!(on_gpu.solves, on_cpu.solves);
    let plan = &setup.plan;
    assert!(
        !plan.multigrid.is_empty(),
        "W3 takes multigrid at its defaults"
    );
    let chunk = motes::layout::solve::small_solve_chunk(4096, 8, plan.fixed.multigrid_trips);
    assert!(
        on_cpu.max_iterations > chunk,
        "W3's solves must run past one chunk of {chunk}: {on_cpu:?}"
    );
    let (c, g) = (
        on_cpu.total_iterations as f64,
        on_gpu.total_iterations as f64,
    );
    assert!(
        (g - c).abs() <= 0.01 * c,
        "GPU {on_gpu:?} against CPU {on_cpu:?}"
    );
}

/// A 256 x 256 cloth (65,536 particles) at dt = 1/60 under CG at its defaults on the GPU,
/// multigrid run as kernels per CG step (past the one-workgroup solve's size): its first two
/// steps, the release, stay finite, take the CPU's solves and within 1% of its iterations, and its far edge,
/// 5 m from the pins, falls as backward Euler's free fall does, v = -2 h g after two steps
/// (the springs there are still at rest length): the mean within 0.5%, each particle within
/// 1% (the solves are taken at relative residuals up to 1e-2). The whole 10 s is no CI test
/// at seconds a step on llvmpipe.
#[test]
fn gpu_holds_a_256_square_cloth_through_its_release() {
    let Some(ctx) = gpu_context() else {
        return;
    };
    let w3 = std::fs::read_to_string(format!(
        "{}/examples/hard/w3_cloth.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let text = w3
        .replace("nu = 64, nv = 64", "nu = 256, nv = 256")
        .replace("pinned = [[0, 0], [63, 0]]", "pinned = [[0, 0], [255, 0]]");
    assert_ne!(text, w3);
    let scene = motes::scene::file::parse(&text, "w3 at 256 x 256").unwrap();
    assert_eq!(scene.particle_count(), 65_536);
    let plan = motes::plan::lower(&scene).plan;
    assert_eq!(
        plan.multigrid.len(),
        4,
        "multigrid, as kernels: {:?}",
        plan.multigrid
    );
    let mut g = motes::engine::gpu::GpuEngine::new(&ctx, &lower(&scene)).unwrap();
    g.step(2).unwrap();
    let mut c = CpuEngine::new(&lower(&scene));
    c.step(2).unwrap();
    let (on_gpu, on_cpu) = (
        g.solve_stats().unwrap().unwrap(),
        motes::engine::cpu::CpuEngine::solve_stats(&c),
    );
    assert_eq!(on_gpu.solves, on_cpu.solves);
    let (gi, ci) = (
        on_gpu.total_iterations as f64,
        on_cpu.total_iterations as f64,
    );
    assert!(
        (gi - ci).abs() <= 0.01 * ci,
        "GPU {on_gpu:?} against CPU {on_cpu:?}"
    );
    let state = g.particles().unwrap();
    assert!(state
        .iter()
        .all(|p| p.position.iter().chain(&p.velocity).all(|c| c.is_finite())));
    let free_fall = -2.0 * scene.dt as f64 * 9.81;
    let edge = &state[255 * 256..];
    let mean = edge.iter().map(|p| p.velocity[1] as f64).sum::<f64>() / 256.0;
    assert!(
        (mean / free_fall - 1.0).abs() <= 5e-3,
        "far edge falls at {mean} m/s, free fall {free_fall}"
    );
    for (i, p) in edge.iter().enumerate() {
        let v = p.velocity[1] as f64;
        assert!(
            (v / free_fall - 1.0).abs() <= 1e-2,
            "far edge particle {i}: {v} m/s, free fall {free_fall}"
        );
    }
}
