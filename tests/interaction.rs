//! `[interaction]` against closed forms and invariants: a head-on soft-sphere pair's
//! restitution and contact time, momentum of a colliding cloud, a pile settling in a box,
//! sph densities against the kernel sum, a resting column and a dam break; and the grid of a
//! running scene against brute force.

mod common;

use common::scenes::{boxed, cloud, sph_column};

use glam::Vec3;
use motes::engine::cpu::grid::distance2;
use motes::engine::cpu::interaction::brute_force_neighbours;
use motes::engine::cpu::CpuEngine;
use motes::layout::Particle;
use motes::plan::Pass;
use motes::scene::file::SplitMix64;
use motes::scene::{Integrator, Interaction, ParticleInit};
use motes::{Engine, Scene};

/// A head-on pair of equal masses m closing at 2 u along x, soft spheres of diameter h.
fn head_on(zeta: f64, integrator: Integrator) -> (Scene, f64, f64) {
    let (m, k, h, u) = (0.01f32, 2000.0f32, 0.05f32, 0.5f32);
    let c = zeta * 2.0 * (k as f64 * m as f64 / 2.0).sqrt();
    let omega = (2.0 * k as f64 / m as f64).sqrt();
    let damped = omega * (1.0 - zeta * zeta).sqrt();
    let e = (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
    let contact = std::f64::consts::PI / damped;
    let scene = Scene::builder()
        .dt(1e-5)
        .integrator(integrator)
        .particle(ParticleInit::new(Vec3::new(-0.03, 0.0, 0.0), m).with_velocity(Vec3::X * u))
        .particle(ParticleInit::new(Vec3::new(0.03, 0.0, 0.0), m).with_velocity(-Vec3::X * u))
        .interaction(Interaction::soft_sphere(h, k, c as f32))
        .build()
        .unwrap();
    (scene, e, contact)
}

#[test]
fn head_on_pair_restitution_and_contact_time() {
    for integrator in Integrator::FIXED {
        for zeta in [0.0, 0.1, 0.5] {
            let (scene, e, contact) = head_on(zeta, integrator);
            let h = scene.interaction.unwrap().range as f64;
            let mut cpu = CpuEngine::new(&scene);
            let gap = |p: &[Particle]| (p[1].position[0] - p[0].position[0]) as f64;
            let closing = |p: &[Particle]| (p[0].velocity[0] - p[1].velocity[0]) as f64;
            let v_in = closing(cpu.state());
            let dt = scene.dt as f64;
            let (mut t_in, mut t_out) = (None, None);
            let mut last = gap(cpu.state());
            let mut t = 0.0;
            for _ in 0..40_000 {
                cpu.step(1).unwrap();
                t += dt;
                let g = gap(cpu.state());
                // The crossing times of d = h, interpolated within the step.
                if t_in.is_none() && g < h {
                    t_in = Some(t - dt * (h - g) / (last - g));
                }
                if t_in.is_some() && t_out.is_none() && g >= h {
                    t_out = Some(t - dt * (g - h) / (g - last));
                }
                last = g;
                if t_out.is_some() && t > t_out.unwrap() + 1e-3 {
                    break;
                }
            }
            let name = format!("{} zeta {zeta}", integrator.name());
            let (t_in, t_out) = (t_in.expect(&name), t_out.expect(&name));
            let v_out = -closing(cpu.state());
            let measured_e = v_out / v_in;
            let measured_t = t_out - t_in;
            assert!(
                (measured_e - e).abs() <= 0.02 * e,
                "{name}: restitution {measured_e} against {e}"
            );
            assert!(
                (measured_t - contact).abs() <= 0.02 * contact,
                "{name}: contact time {measured_t} s against {contact} s"
            );
        }
    }
}

/// Sum of m v in f64, and sum of m |v| (the scale its rounding is relative to).
fn momentum(p: &[Particle]) -> ([f64; 3], f64) {
    let mut total = [0.0f64; 3];
    let mut scale = 0.0;
    for q in p {
        for (t, v) in total.iter_mut().zip(q.velocity) {
            *t += q.mass as f64 * v as f64;
        }
        scale += q.mass as f64 * Vec3::from_array(q.velocity).length() as f64;
    }
    (total, scale)
}

#[test]
fn colliding_cloud_conserves_momentum() {
    // 10,000 soft spheres in a cube of side 1 m at 0.05 m diameter: about 5 neighbours each.
    let mut b = Scene::builder()
        .dt(2e-4)
        .integrator(Integrator::SymplecticEuler)
        .interaction(Interaction::soft_sphere(0.05, 2000.0, 0.2));
    for p in cloud(10_000, 1.0, 2.0, 21) {
        b = b.particle(p);
    }
    let scene = b.build().unwrap();
    let mut cpu = CpuEngine::new(&scene);
    let (p0, _) = momentum(cpu.state());
    let ip = scene.interaction_params().unwrap();
    // Rounding: each pair force is exactly opposite, so only the sums round: each particle's
    // force sum by up to (n_i + 1) eps times the sum of its pair-force magnitudes, and each
    // velocity update by eps |v| (twice: the increment and the sum). The bound adds the
    // worst case of every step.
    let eps = f32::EPSILON as f64;
    let mut bound = 0.0;
    let mut pairs_seen = 0usize;
    for _ in 0..100 {
        cpu.run_pass(Pass::BuildGrid).unwrap();
        let state = cpu.state().to_vec();
        let mut force_rounding = 0.0;
        for i in 0..state.len() {
            let (mut count, mut sum) = (0usize, 0.0f64);
            cpu.grid().for_each_candidate(i, |j| {
                let f = motes::engine::cpu::interaction::pair_force(&ip, &state, &[], i, j);
                if f.length() > 0.0 {
                    count += 1;
                    sum += f.length() as f64;
                }
            });
            pairs_seen += count;
            force_rounding += 2.0 * (count as f64 + 1.0) * eps * sum;
        }
        let (_, scale) = momentum(&state);
        cpu.step(1).unwrap();
        let (_, scale1) = momentum(cpu.state());
        bound += scene.dt as f64 * force_rounding + 2.0 * eps * (scale + scale1);
    }
    let (p1, scale) = momentum(cpu.state());
    let drift =
        ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2) + (p1[2] - p0[2]).powi(2)).sqrt();
    eprintln!(
        "momentum drift {drift:e}, bound {bound:e}, scale {scale:e}, {pairs_seen} pair forces"
    );
    assert!(
        pairs_seen > 100 * 10_000,
        "{pairs_seen} pair forces over 100 steps"
    );
    assert!(
        drift <= bound,
        "momentum drift {drift:e} against rounding bound {bound:e} (scale {scale:e})"
    );
    assert!(
        bound < 1e-4 * scale,
        "the bound {bound:e} is small against {scale:e}"
    );
}

fn kinetic(p: &[Particle]) -> f64 {
    p.iter()
        .map(|q| 0.5 * q.mass as f64 * Vec3::from_array(q.velocity).length_squared() as f64)
        .sum()
}

fn inside_box(p: &[Particle], band: f32) -> bool {
    p.iter().all(|q| {
        let x = q.position;
        x.iter().all(|v| v.is_finite())
            && x[0] >= -band
            && x[0] <= 0.4 + band
            && x[2] >= -band
            && x[2] <= 0.4 + band
            && x[1] >= -band
    })
}

#[test]
fn a_poured_pile_settles_in_its_box() {
    let mut b = boxed(
        Scene::builder()
            .dt(2e-4)
            .integrator(Integrator::SymplecticEuler)
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .interaction(Interaction::soft_sphere(0.04, 2000.0, 0.3)),
    );
    for (k, mut p) in cloud(400, 0.3, 0.5, 31).into_iter().enumerate() {
        p.position += Vec3::new(0.05, 0.05 + 0.001 * k as f32, 0.05);
        b = b.particle(p);
    }
    let scene = b.build().unwrap();
    let mut cpu = CpuEngine::new(&scene);
    let mut peak = 0.0f64;
    let mut windows = Vec::new();
    for _ in 0..30 {
        cpu.step(500).unwrap();
        assert!(inside_box(cpu.state(), 1e-3), "a particle left the box");
        let ke = kinetic(cpu.state());
        peak = peak.max(ke);
        windows.push(ke);
    }
    let last = *windows.last().unwrap();
    assert!(
        last < 1e-3 * peak,
        "kinetic energy {last:e} J at the end, peak {peak:e} J"
    );
    assert!(
        windows[25..].iter().all(|&k| k < 1e-2 * peak),
        "{windows:?}"
    );
}

/// Particles on a cubic lattice of spacing s, n per side, from the origin.
fn lattice(n: usize, s: f32, m: f32) -> Vec<ParticleInit> {
    let mut out = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                out.push(ParticleInit::new(
                    Vec3::new(i as f32, j as f32, k as f32) * s,
                    m,
                ));
            }
        }
    }
    out
}

#[test]
fn sph_density_is_the_kernel_sum() {
    let (n, s, h) = (9usize, 0.01f32, 0.021f32);
    let m = 1000.0 * s * s * s;
    let mut b = Scene::builder()
        .dt(1e-4)
        .interaction(Interaction::sph(h, 1000.0, 100.0, 0.0));
    for p in lattice(n, s, m) {
        b = b.particle(p);
    }
    let scene = b.build().unwrap();
    let mut cpu = CpuEngine::new(&scene);
    cpu.run_pass(Pass::BuildGrid).unwrap();
    cpu.run_pass(Pass::SphDensity).unwrap();
    let state = cpu.state();
    let w = |d2: f64| {
        let h = h as f64;
        315.0 / (64.0 * std::f64::consts::PI * h.powi(9)) * (h * h - d2).powi(3)
    };
    let centre = (n / 2) * (n * n + n + 1);
    for i in [centre, centre + 1, centre + n] {
        let xi = Vec3::from_array(state[i].position).as_dvec3();
        let direct: f64 = state
            .iter()
            .map(|q| (Vec3::from_array(q.position).as_dvec3() - xi).length_squared())
            .filter(|&d2| d2 < (h as f64).powi(2))
            .map(|d2| m as f64 * w(d2))
            .sum();
        let rho = cpu.density()[i][0] as f64;
        // Some 33 terms, each rounded to a few ulps of itself.
        assert!(
            (rho - direct).abs() <= 64.0 * f32::EPSILON as f64 * direct,
            "particle {i}: {rho} against {direct}"
        );
        // The interior's kernel sum is near the rest density it was set up at.
        assert!((rho / 1000.0 - 1.0).abs() < 0.1, "{rho}");
        let p = cpu.density()[i][1] as f64;
        assert_eq!(p, (100.0 * (rho as f32 - 1000.0)).max(0.0) as f64);
    }
}

#[test]
fn the_grid_of_a_running_scene_matches_brute_force() {
    let mut b = boxed(
        Scene::builder()
            .dt(2e-4)
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .interaction(Interaction::soft_sphere(0.04, 2000.0, 0.3)),
    );
    for p in cloud(600, 0.3, 1.0, 41) {
        b = b.particle(p);
    }
    let scene = b.build().unwrap();
    let ip = scene.interaction_params().unwrap();
    let mut cpu = CpuEngine::new(&scene);
    for _ in 0..5 {
        cpu.step(200).unwrap();
        cpu.run_pass(Pass::BuildGrid).unwrap();
        let brute = brute_force_neighbours(&ip, cpu.state());
        for (i, want) in brute.iter().enumerate() {
            let mut got = Vec::new();
            let x = cpu.state()[i].position;
            cpu.grid().for_each_candidate(i, |j| {
                if distance2(cpu.state()[j].position, x) < ip.range2 {
                    got.push(j as u32);
                }
            });
            got.sort_unstable();
            assert_eq!(&got, want, "particle {i}");
        }
    }
}

/// The column starts on a simple cubic lattice, which is not its rest state: the surface
/// layers (whose kernels are cut off) fall in and the lattice packs down, then viscosity
/// settles it. sph's k = 400 m^2/s^2 makes the sound speed 20 m/s, so dt = 1e-4 s is a
/// tenth of h / c; the hydrostatic compression at the bottom is rho0 g H / k, 0.3%.
#[test]
fn an_sph_column_at_rest_stays_at_rest() {
    let scene = sph_column(10, 12, 10, 0.1, 0.1);
    let mut cpu = CpuEngine::new(&scene);
    let mut means = Vec::new();
    for _ in 0..10 {
        cpu.step(500).unwrap();
        assert!(inside_box(cpu.state(), 1e-3), "a particle left the tank");
        let d = cpu.density();
        means.push(d.iter().map(|r| r[0] as f64).sum::<f64>() / d.len() as f64);
    }
    eprintln!("mean density every 0.05 s: {means:?}");
    // From 0.3 s on, settled: the mean density over every particle (the surface's and the
    // walls' included) within 3% of rest.
    for (k, m) in means.iter().enumerate().skip(6) {
        assert!(
            (m / 1000.0 - 1.0).abs() < 0.03,
            "at {} s the mean density is {m}",
            0.05 * (k + 1) as f64
        );
    }
    let fastest = cpu
        .state()
        .iter()
        .map(|p| Vec3::from_array(p.velocity).length())
        .fold(0.0f32, f32::max);
    assert!(fastest < 0.5, "fastest particle {fastest} m/s");
}

#[test]
fn an_sph_dam_break_stays_in_its_tank() {
    let scene = sph_column(8, 12, 8, 0.3, 0.08);
    let mut cpu = CpuEngine::new(&scene);
    let mut front = 0.0f32;
    for _ in 0..10 {
        cpu.step(500).unwrap();
        let state = cpu.state();
        assert!(
            state.iter().all(|p| p.position[0] <= 0.3 + 1e-3) && inside_box(state, 1e-3),
            "a particle left the tank"
        );
        front = state.iter().map(|p| p.position[0]).fold(front, f32::max);
    }
    eprintln!("front reached {front} m");
    // The column collapses: its front runs out well past the column's 0.08 m.
    assert!(front > 0.2, "the front reached only {front} m");
}

/// The GPU's grid (cells, slot starts, ids) is the CPU's, integer for integer, on clouds with
/// the edge cases: boundaries, one cell, negative and far coordinates.
#[test]
fn gpu_grid_is_the_cpu_grid() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let h = 0.05f32;
    let w = 1.0 / motes::engine::cpu::grid::cell_scale(h);
    let mut cases: Vec<(&str, Vec<ParticleInit>)> = vec![
        ("cloud", cloud(3000, 0.6, 1.0, 51)),
        ("one cell", cloud(200, 0.01, 0.0, 52)),
    ];
    let mut boundaries = Vec::new();
    for i in -5..5 {
        for j in -5..5 {
            boundaries.push(ParticleInit::new(
                Vec3::new(i as f32 * w, j as f32 * w, 0.5 * h),
                0.01,
            ));
        }
    }
    cases.push(("boundaries", boundaries));
    let far: Vec<ParticleInit> = cloud(1000, 0.5, 0.0, 53)
        .into_iter()
        .map(|mut p| {
            p.position += Vec3::new(-800.0, 700.0, -600.0);
            p
        })
        .collect();
    cases.push(("far and negative", far));
    // 40 particles spread over 40 m: the table is one block of 512 slots, so every block
    // lands on the same slots and cells collide.
    let mut rng = SplitMix64(54);
    let spread: Vec<ParticleInit> = (0..40)
        .map(|_| {
            let x = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 40.0 - 20.0;
            ParticleInit::new(x, 0.01)
        })
        .collect();
    cases.push(("colliding cells", spread));
    for (name, particles) in cases {
        let mut b = Scene::builder().interaction(Interaction::soft_sphere(h, 100.0, 0.0));
        for p in particles {
            b = b.particle(p);
        }
        let scene = b.build().unwrap();
        let mut cpu = CpuEngine::new(&scene);
        cpu.run_pass(Pass::BuildGrid).unwrap();
        let mut gpu = motes::engine::gpu::GpuEngine::new(&ctx, &scene).unwrap();
        gpu.run_pass(Pass::BuildGrid).unwrap();
        let grid = cpu.grid();
        let cells: Vec<[i32; 4]> = gpu.read(motes::plan::Buffer::GridCells).unwrap();
        let starts: Vec<u32> = gpu.read(motes::plan::Buffer::GridStarts).unwrap();
        let ids: Vec<u32> = gpu.read(motes::plan::Buffer::GridIds).unwrap();
        let cells: Vec<[i32; 3]> = cells.iter().map(|c| [c[0], c[1], c[2]]).collect();
        assert_eq!(cells, grid.cells, "{name}: cells");
        assert_eq!(starts, grid.starts, "{name}: slot starts");
        assert_eq!(ids, grid.ids, "{name}: ids");
    }
}

/// Soft spheres and sph in a box, under every integrator, fused and per pass: lockstep
/// parity from the start and mid-run (`tests/gpu_threads.rs` runs the same scenes twice on the
/// GPU, bit for bit).
#[test]
fn gpu_interaction_parity() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let mut soft = boxed(
        Scene::builder()
            .dt(2e-4)
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .interaction(Interaction::soft_sphere(0.04, 2000.0, 0.3)),
    );
    for p in cloud(500, 0.3, 1.0, 61) {
        soft = soft.particle(p);
    }
    let soft = soft.build().unwrap();
    let sph = sph_column(6, 8, 6, 0.15, 0.06);
    for (name, scene) in [("soft_sphere", soft), ("sph", sph)] {
        for integrator in Integrator::ALL {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            // rk45 at the default 1e-6 takes steps of microseconds through the contacts.
            scene.tolerance = motes::scene::Tolerance {
                rtol: 1e-4,
                atol: 1e-6,
            };
            let mut reference = CpuEngine::new(&scene);
            for from in [0u64, 300] {
                reference.step(from - reference.steps_done()).unwrap();
                for kernels in [motes::plan::Kernels::Fused, motes::plan::Kernels::PerPass] {
                    let mut cpu = CpuEngine::new(&scene);
                    cpu.set_particles(reference.state()).unwrap();
                    let report = motes::study::parity::lockstep(
                        &ctx,
                        &scene,
                        from,
                        &mut cpu,
                        10,
                        motes::study::parity::POLICY,
                        kernels,
                        |_, _| {},
                    )
                    .unwrap();
                    assert!(
                        report.passed(),
                        "{name} {} {}: {report}",
                        integrator.name(),
                        kernels.name()
                    );
                }
            }
        }
    }
}

/// The advisor counts soft-sphere contacts: omega = sqrt(2 Z k / m) with Z = 12 on the
/// lightest particle, damped at (c / k) omega^2, and symplectic Euler's limit for it.
#[test]
fn the_advisor_counts_contacts() {
    let (m, k, c) = (0.004f32, 4000.0f32, 1.0f32);
    let scene = Scene::builder()
        .dt(1e-3)
        .integrator(Integrator::SymplecticEuler)
        .particle(ParticleInit::new(Vec3::ZERO, m))
        .particle(ParticleInit::new(Vec3::X, 2.0 * m))
        .interaction(Interaction::soft_sphere(0.02, k, c))
        .build()
        .unwrap();
    let advice = motes::study::stability::advise(&scene);
    let omega = (2.0 * 12.0 * k as f64 / m as f64).sqrt();
    let (o, rate) = advice.contact.unwrap();
    assert!((o - omega).abs() <= 1e-12 * omega, "{o} against {omega}");
    assert!((rate - c as f64 / k as f64 * omega * omega).abs() <= 1e-9 * rate);
    let want = (-rate + (rate * rate + 4.0 * omega * omega).sqrt()) / (omega * omega);
    for integrator in [Integrator::SymplecticEuler, Integrator::ImplicitEuler] {
        match advice.limit(integrator) {
            motes::study::stability::Limit::Dt(h) => {
                assert!(
                    (h - want).abs() <= 1e-12 * want,
                    "{}: {h} against {want}",
                    integrator.name()
                )
            }
            other => panic!("{}: {other:?}", integrator.name()),
        }
    }
    assert!(advice
        .warning(&scene, 1)
        .is_some_and(|w| w.contains("soft-sphere")));
}

/// `examples/scenes/granular.toml` and `dam_break.toml` in lockstep, CPU against GPU (the
/// fused kernels a scene runs by default; the per-pass kernels are held to the CPU on the
/// smaller scenes of [`gpu_interaction_parity_and_determinism`]), three steps under every
/// integrator: each from its start (the dam break's densities and pressures act from the
/// first step; the granular column starts with no two spheres touching), and the granular
/// column packed to 1.9 cm on its floor (every sphere pressing on its neighbours and the
/// bottom layer's centres on the floor), which its own run only reaches after about 750
/// steps. rk45 runs at rtol 1e-3, atol 1e-5 (at the default 1e-6 it takes steps of
/// microseconds through the contacts, at 1e-4 still 30 s of attempts on the packed column). The example-scene parity of `tests/parity.rs` leaves
/// these two out: its late windows are reached by running the CPU engine through half of
/// each scene.
#[test]
fn example_interaction_scenes_in_lockstep() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let load = |name: &str| {
        let path = format!("{}/examples/scenes/{name}", env!("CARGO_MANIFEST_DIR"));
        motes::scene::file::load(std::path::Path::new(&path)).unwrap()
    };
    let granular = load("granular.toml");
    let dam = load("dam_break.toml");
    // The granular column packed: the lattice's 2.2 cm shrunk to 1.9 cm about its bottom
    // centre, the bottom layer's centres on the floor (planes meet particle centres).
    let (c, bottom) = (Vec3::new(0.4, 0.1, 0.4), 0.0);
    let packed: Vec<Particle> = CpuEngine::new(&granular)
        .state()
        .iter()
        .map(|p| {
            let x = (Vec3::from_array(p.position) - c) * (0.019 / 0.022) + c;
            Particle {
                position: [x.x, x.y - 0.1 + bottom, x.z],
                ..*p
            }
        })
        .collect();
    let windows: [(&str, &Scene, Option<&[Particle]>); 3] = [
        ("granular from the start", &granular, None),
        ("granular packed", &granular, Some(&packed)),
        ("dam_break from the start", &dam, None),
    ];
    for (name, scene, state) in windows {
        for integrator in Integrator::ALL {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            scene.tolerance = motes::scene::Tolerance {
                rtol: 1e-3,
                atol: 1e-5,
            };
            let mut cpu = CpuEngine::new(&scene);
            if let Some(state) = state {
                cpu.set_particles(state).unwrap();
            }
            let started = std::time::Instant::now();
            let report = motes::study::parity::lockstep(
                &ctx,
                &scene,
                0,
                &mut cpu,
                3,
                motes::study::parity::POLICY,
                motes::plan::Kernels::Fused,
                |_, _| {},
            )
            .unwrap();
            eprintln!(
                "{name} {}: {:.1} s",
                integrator.name(),
                started.elapsed().as_secs_f64()
            );
            assert!(report.passed(), "{name} {}: {report}", integrator.name());
        }
    }
    // The packed column really presses: most spheres overlap a neighbour, the bottom layer
    // touches the floor.
    let mut cpu = CpuEngine::new(&granular);
    cpu.set_particles(&packed).unwrap();
    cpu.run_pass(Pass::BuildGrid).unwrap();
    let pairs = cpu.grid().pairs(0.02, |i| packed[i].position);
    assert!(
        pairs.len() > 2 * packed.len(),
        "{} overlapping pairs",
        pairs.len()
    );
    assert!(packed.iter().filter(|p| p.position[1].abs() < 1e-6).count() == 22 * 22);
}

/// The CPU engine with fused kernels runs the interaction passes over every core; its runs
/// are bit-identical to the serial per-pass reference (scenes of several rayon chunks, one
/// and four stages per step).
#[test]
fn parallel_cpu_interaction_is_the_serial_reference() {
    let mut soft = boxed(
        Scene::builder()
            .dt(2e-4)
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .interaction(Interaction::soft_sphere(0.02, 2000.0, 0.3)),
    );
    for p in cloud(5000, 0.3, 1.0, 71) {
        soft = soft.particle(p);
    }
    let soft = soft.build().unwrap();
    let sph = sph_column(16, 20, 16, 0.3, 0.16);
    for (name, scene) in [("soft_sphere", soft), ("sph", sph)] {
        for integrator in [Integrator::SymplecticEuler, Integrator::Rk4] {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            let mut serial = CpuEngine::new(&scene);
            let mut parallel = CpuEngine::with_kernels(&scene, motes::plan::Kernels::Fused);
            serial.step(10).unwrap();
            parallel.step(10).unwrap();
            let bits = |p: &[Particle]| -> Vec<[u32; 6]> {
                p.iter()
                    .map(|p| {
                        let (x, v) = (p.position, p.velocity);
                        [x[0], x[1], x[2], v[0], v[1], v[2]].map(f32::to_bits)
                    })
                    .collect()
            };
            assert_eq!(
                bits(serial.state()),
                bits(parallel.state()),
                "{name} {}",
                integrator.name()
            );
            // And the run moved: the pair forces acted.
            assert!(serial
                .state()
                .iter()
                .zip(CpuEngine::new(&scene).state())
                .any(|(a, b)| a.velocity != b.velocity));
        }
    }
}
