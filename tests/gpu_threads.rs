//! The GPU with its workgroups running concurrently: Mesa's software rasterisers with their
//! worker threads on ([`common::gpu_context_threaded`]; the other test binaries run them
//! inline, which cannot show a race between workgroups), and engines on two threads.

mod common;

use glam::Vec3;
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::layout::Particle;
use motes::plan::lower;
use motes::scene::{Integrator, Interaction, ParticleInit, Plane, Spring};
use motes::{Engine, Scene};

use common::gpu_context_threaded;
use common::scenes::{boxed, cloud, example_scenes, sph_column};

/// Two GPU engines on two threads of one process share its device, and on GL its one EGL
/// context, whose lock wgpu holds for the whole of a submission and of a wait and gives up
/// on after 6 s ("Could not lock adapter context. This is most-likely a deadlock.", a panic).
/// One thread runs 256 steps of a scene that takes longer than that on llvmpipe (before the
/// engine paced its submissions these were one submission); the other steps a small scene a
/// step at a time and reads it back after each, as a render or a parity check does, until
/// the first is done. Neither may panic, and both end where the CPU engine does: free fall
/// above a plane, rounded alike step by step (within the f32 rounding of the run).
#[test]
fn two_engines_on_two_threads_share_one_gl_context() {
    let Some(ctx) = gpu_context_threaded() else {
        return;
    };
    // 2^18 particles 10 m above a plane, falling 0.3 m in the 256 steps: 256 steps of the
    // fused kernel take about 13 s on GL llvmpipe on 2 cores.
    let n = 1u32 << 18;
    let big = falling(n, 1e-3);
    let small = falling(1, 1e-3);
    let steps = 256;
    let done = std::sync::atomic::AtomicBool::new(false);
    let (big_run, small_run) = std::thread::scope(|s| {
        let big = s.spawn(|| {
            let mut engine = GpuEngine::new(&ctx, &lower(&big)).unwrap();
            let started = std::time::Instant::now();
            engine.step(steps).unwrap();
            let secs = started.elapsed().as_secs_f64();
            done.store(true, std::sync::atomic::Ordering::SeqCst);
            (engine.particles().unwrap(), secs, engine.pacing())
        });
        let small = s.spawn(|| {
            let mut engine = GpuEngine::new(&ctx, &lower(&small)).unwrap();
            let mut steps = 0u64;
            while !done.load(std::sync::atomic::Ordering::SeqCst) {
                engine.step(1).unwrap();
                engine.particles().unwrap();
                steps += 1;
            }
            (engine.particles().unwrap(), steps)
        });
        (big.join().unwrap(), small.join().unwrap())
    });
    let ((big_state, secs, pacing), (small_state, small_steps)) = (big_run, small_run);
    eprintln!(
        "{}: 256 steps of {n} particles took {secs:.1} s in {} submissions (longest {:.2} s, paced: {}); the other thread took {small_steps} steps, each read back",
        ctx.describe(),
        pacing.submissions,
        pacing.longest_secs,
        pacing.paced
    );
    if ctx.info.backend == wgpu::Backend::Gl {
        assert!(pacing.paced, "GL submissions are paced");
        if secs > 6.0 {
            assert!(
                pacing.submissions >= 2,
                "{secs} s of steps in one submission"
            );
        }
    }
    for (scene, state, steps) in [
        (&big, &big_state, steps),
        (&small, &small_state, small_steps),
    ] {
        let mut cpu = CpuEngine::new(&lower(scene));
        cpu.step(steps).unwrap();
        let scale = 11.0 + steps as f64 * 1e-3 * 9.81;
        let allowed = common::rounding_floor(steps, 2.0 * scale);
        for (i, (c, g)) in cpu.state().iter().zip(state).enumerate() {
            for k in 0..3 {
                assert!(
                    ((c.position[k] - g.position[k]) as f64).abs() <= allowed
                        && ((c.velocity[k] - g.velocity[k]) as f64).abs() <= allowed,
                    "particle {i} after {steps} steps: GPU {g:?}, CPU {c:?} (allowed {allowed:e})"
                );
            }
        }
    }
}

/// `n` particles on a 256-wide sheet 10 m above a ground plane, under gravity.
fn falling(n: u32, dt: f32) -> Scene {
    Scene::builder()
        .dt(dt)
        .integrator(Integrator::SymplecticEuler)
        .particles((0..n).map(|i| {
            ParticleInit::new(
                Vec3::new((i % 256) as f32 * 0.01, 10.0, (i / 256) as f32 * 0.001),
                1.0,
            )
        }))
        .gravity(Vec3::new(0.0, -9.81, 0.0))
        .plane(Plane::new(Vec3::ZERO, Vec3::Y))
        .build()
        .unwrap()
}

#[test]
fn gpu_runs_are_bit_identical() {
    let Some(ctx) = gpu_context_threaded() else {
        return;
    };
    for (name, scene) in example_scenes() {
        let run = || {
            let mut e = GpuEngine::new(&ctx, &lower(&scene)).unwrap();
            e.step(150).unwrap();
            bytemuck::cast_slice::<Particle, u8>(&e.particles().unwrap()).to_vec()
        };
        assert!(run() == run(), "{name}: two GPU runs differ");
    }
}

/// `implicit_euler` runs are bit-identical run to run on both engines: the stiff curtain of
/// `examples/hard/` (one-workgroup CG), and a chain beyond `SMALL_SOLVE_PARTICLES` (one
/// kernel per CG step, partial sums reduced in a second fixed tree). The reductions have a
/// fixed order and no atomics, so nothing may vary.
#[test]
fn implicit_runs_are_bit_identical() {
    let cloth = motes::scene::file::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/hard/stiff_cloth.toml"
    )))
    .unwrap();
    let n = motes::layout::solve::SMALL_SOLVE_PARTICLES + 300;
    let mut b = Scene::builder()
        .dt(1.0 / 60.0)
        .integrator(Integrator::ImplicitEuler)
        .gravity(Vec3::new(0.0, -9.81, 0.0));
    // Conditioned for CG at 1/60 s (h^2 k / m = 0.03), with velocities to solve for.
    for i in 0..n {
        let wobble = Vec3::new(0.0, ((i * 7919) % 13) as f32 * 0.1, 0.0);
        let mut p =
            ParticleInit::new(Vec3::new(i as f32 * 0.1, 0.0, 0.0), 1.0).with_velocity(wobble);
        p.pinned = i == 0;
        b = b.particle(p);
    }
    for i in 1..n {
        b = b.spring(Spring::new(i - 1, i, 100.0, 0.5));
    }
    let chain = b.build().unwrap();
    let bytes = |e: &mut dyn Engine, steps: u64| {
        e.step(steps).unwrap();
        bytemuck::cast_slice::<Particle, u8>(&e.particles().unwrap()).to_vec()
    };
    for (name, scene, steps) in [("stiff cloth", &cloth, 60), ("long chain", &chain, 3)] {
        let first = bytes(&mut CpuEngine::new(&lower(scene)), steps);
        assert!(
            first == bytes(&mut CpuEngine::new(&lower(scene)), steps),
            "{name}: two CPU runs differ"
        );
        if let Some(ctx) = gpu_context_threaded() {
            let setup = lower(scene);
            let first = bytes(&mut GpuEngine::new(&ctx, &setup).unwrap(), steps);
            let second = bytes(&mut GpuEngine::new(&ctx, &setup).unwrap(), steps);
            assert!(first == second, "{name}: two GPU runs differ");
        }
    }
}

/// Soft spheres and sph in a box (the scenes of `tests/interaction.rs`
/// `gpu_interaction_parity`), every integrator: two GPU runs of 50 steps bit-identical. The
/// grid is built with atomics whose order varies between runs when workgroups run
/// concurrently; the per-slot sort must make the result not depend on it.
#[test]
fn gpu_interaction_runs_are_bit_identical() {
    let Some(ctx) = gpu_context_threaded() else {
        return;
    };
    for (name, scene) in interaction_scenes() {
        for integrator in Integrator::ALL {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            scene.tolerance = motes::scene::Tolerance {
                rtol: 1e-4,
                atol: 1e-6,
            };
            let run = || bits(&ctx, &scene, 50);
            assert!(
                run() == run(),
                "{name} {}: two GPU runs differ",
                integrator.name()
            );
        }
    }
}

fn bits(ctx: &GpuContext, scene: &Scene, steps: u64) -> Vec<u8> {
    let mut e = GpuEngine::new(ctx, &lower(scene)).unwrap();
    e.step(steps).unwrap();
    bytemuck::cast_slice::<Particle, u8>(&e.particles().unwrap()).to_vec()
}

/// The interaction scenes of `tests/interaction.rs` `gpu_interaction_parity`.
fn interaction_scenes() -> [(&'static str, Scene); 2] {
    let mut soft = boxed(
        Scene::builder()
            .dt(2e-4)
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .interaction(Interaction::soft_sphere(0.04, 2000.0, 0.3)),
    );
    for p in cloud(500, 0.3, 1.0, 61) {
        soft = soft.particle(p);
    }
    [
        ("soft_sphere", soft.build().unwrap()),
        ("sph", sph_column(6, 8, 6, 0.15, 0.06)),
    ]
}
