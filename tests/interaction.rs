//! `[interaction]` against closed forms and invariants: a head-on soft-sphere pair's
//! restitution and contact time, momentum of a colliding cloud, a pile settling in a box,
//! sph densities against the kernel sum, a resting column and a dam break; and the grid of a
//! running scene against brute force. Each force law value by value on a small cluster
//! against the published formulas in f64 (poly6, spiky, viscosity, the spring-dashpot, the
//! range against the grid's cells), and a settled sph layer held up by its pressure.

mod common;

use common::scenes::{boxed, cloud, sph_column};

use glam::{DVec3, Vec3};
use motes::engine::cpu::grid::distance2;
use motes::engine::cpu::terms::interaction::brute_force_neighbours;
use motes::engine::cpu::CpuEngine;
use motes::layout::Particle;
use motes::plan::lower;
use motes::plan::{Kernels, Pass, Terms};
use motes::scene::file::SplitMix64;
use motes::scene::{Integrator, Interaction, InteractionLaw, ParticleInit};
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
            let mut cpu = CpuEngine::new(&lower(&scene));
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
    let mut cpu = CpuEngine::new(&lower(&scene));
    let (p0, _) = momentum(cpu.state());
    let ip = lower(&scene).interaction.unwrap();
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
                let f = motes::engine::cpu::terms::interaction::pair_force(&ip, &state, &[], i, j);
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
    let mut cpu = CpuEngine::new(&lower(&scene));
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
    let mut cpu = CpuEngine::new(&lower(&scene));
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
    let ip = lower(&scene).interaction.unwrap();
    let mut cpu = CpuEngine::new(&lower(&scene));
    for _ in 0..5 {
        cpu.step(200).unwrap();
        cpu.run_pass(Pass::BuildGrid).unwrap();
        let brute = brute_force_neighbours(&ip, cpu.state());
        assert_eq!(brute.len(), cpu.state().len());
        let pairs: usize = brute.iter().map(Vec::len).sum();
        assert!(pairs > 0, "{pairs} neighbour entries");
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
/// tenth of h / c (an upper bound: Mueller's pressure term pushes with about half of grad p, so
/// the fluid's sound speed is lower); the hydrostatic compression at the bottom is about
/// 1.6 rho0 g H / k, 0.5% (see `a_settled_sph_layer_is_held_up_by_its_pressure`).
#[test]
fn an_sph_column_at_rest_stays_at_rest() {
    let scene = sph_column(10, 12, 10, 0.1, 0.1);
    let mut cpu = CpuEngine::new(&lower(&scene));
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
    let mut cpu = CpuEngine::new(&lower(&scene));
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
/// the edge cases: boundaries, one cell, negative and far coordinates, colliding cells, and a
/// table of 2^23 slots.
#[test]
fn gpu_grid_is_the_cpu_grid() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let h = 0.05f32;
    let w = 1.0 / motes::layout::grid::cell_scale(h);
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
    // 2^21 + 1 particles: a table of 2^23 slots, 32,768 a scan thread, walked twice. One
    // slot a loop trip went past llvmpipe's 65,535 loop trips an invocation
    // (`layout::dispatch::LOOP_BUDGET`), which skips the rest of the scan silently.
    let big = (1 << 21) + 1;
    assert_eq!(motes::layout::grid::table_size(big), 1 << 23);
    cases.push(("2^23 slots", cloud(big, 8.0, 0.0, 55)));
    for (name, particles) in cases {
        let mut b = Scene::builder().interaction(Interaction::soft_sphere(h, 100.0, 0.0));
        for p in particles {
            b = b.particle(p);
        }
        let scene = b.build().unwrap();
        let mut cpu = CpuEngine::new(&lower(&scene));
        cpu.run_pass(Pass::BuildGrid).unwrap();
        let mut gpu = motes::engine::gpu::GpuEngine::new(&ctx, &lower(&scene)).unwrap();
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
            let setup = lower(&scene);
            let mut reference = CpuEngine::new(&setup);
            for from in [0u64, 300] {
                reference.step(from - reference.steps_done()).unwrap();
                for kernels in [motes::plan::Kernels::Fused, motes::plan::Kernels::PerPass] {
                    let mut cpu = CpuEngine::new(&setup);
                    cpu.set_particles(reference.state()).unwrap();
                    let report = motes::study::parity::lockstep(
                        &ctx,
                        &setup,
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
    let advice = motes::scene::stability::advise(&scene);
    let omega = (2.0 * 12.0 * k as f64 / m as f64).sqrt();
    let (o, rate) = advice.contact.unwrap();
    assert!((o - omega).abs() <= 1e-12 * omega, "{o} against {omega}");
    assert!((rate - c as f64 / k as f64 * omega * omega).abs() <= 1e-9 * rate);
    let want = (-rate + (rate * rate + 4.0 * omega * omega).sqrt()) / (omega * omega);
    for integrator in [Integrator::SymplecticEuler, Integrator::ImplicitEuler] {
        match advice.limit(integrator) {
            motes::scene::stability::Limit::Dt(h) => {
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
    let packed: Vec<Particle> = CpuEngine::new(&lower(&granular))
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
            let setup = lower(&scene);
            let mut cpu = CpuEngine::new(&setup);
            if let Some(state) = state {
                cpu.set_particles(state).unwrap();
            }
            let started = std::time::Instant::now();
            let report = motes::study::parity::lockstep(
                &ctx,
                &setup,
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
    let mut cpu = CpuEngine::new(&lower(&granular));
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
            let setup = lower(&scene);
            let mut serial = CpuEngine::new(&setup);
            let mut parallel = CpuEngine::with_kernels(&setup, motes::plan::Kernels::Fused);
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
                .zip(CpuEngine::new(&lower(&scene)).state())
                .any(|(a, b)| a.velocity != b.velocity));
        }
    }
}

// The force laws value by value (issue 26): each law of `[interaction]` on a small cluster,
// the CPU engine's f32 values against an f64 evaluation written here from the published
// formulas (not from motes' constants or helpers), within a bound on f32 rounding; then a
// settled layer whose pressure force must carry its weight. The GPU's kernels are held to the
// same passes by tests/parity.rs (parity_accumulate_interaction_*, parity_sph_density), so a
// wrong constant, which both engines read from the same parameters, is caught here.

/// The unit roundoff of f32: a correctly rounded operation is within U of its exact result,
/// relative (and a conversion of an f64 constant to f32 too).
const U: f64 = f32::EPSILON as f64 / 2.0;

/// The kernels of Mueller, Charypar and Gross, "Particle-Based Fluid Simulation for
/// Interactive Applications", SCA 2003, section 3.5 (eqs. 20 to 22), in f64, for support h:
/// - W_poly6(r) = 315 / (64 pi h^9) (h^2 - r^2)^3, the density kernel (eq. 20);
/// - W_spiky(r) = 15 / (pi h^6) (h - r)^3 (eq. 21), whose gradient the pressure force uses:
///   grad W_spiky = d/dr W_spiky r-hat = -3 * 15 / (pi h^6) (h - r)^2 r-hat;
/// - W_viscosity(r) = 15 / (2 pi h^3) (-r^3 / (2 h^3) + r^2 / h^2 + h / (2 r) - 1) (eq. 22),
///   whose Laplacian the viscosity force uses: lap W = 45 / (pi h^6) (h - r).
///
/// All for 0 <= r <= h, zero beyond. `published_kernels_have_the_constants_the_tests_use`
/// checks the derivatives against the kernels themselves.
struct Published {
    h: f64,
}

impl Published {
    fn poly6(&self, r2: f64) -> f64 {
        let h = self.h;
        if r2 >= h * h {
            return 0.0;
        }
        315.0 / (64.0 * std::f64::consts::PI * h.powi(9)) * (h * h - r2).powi(3)
    }
    fn spiky(&self, r: f64) -> f64 {
        let h = self.h;
        15.0 / (std::f64::consts::PI * h.powi(6)) * (h - r).max(0.0).powi(3)
    }
    /// d/dr W_spiky (negative: the kernel falls with r).
    fn spiky_slope(&self, r: f64) -> f64 {
        let h = self.h;
        -3.0 * 15.0 / (std::f64::consts::PI * h.powi(6)) * (h - r).max(0.0).powi(2)
    }
    fn viscosity(&self, r: f64) -> f64 {
        let h = self.h;
        15.0 / (2.0 * std::f64::consts::PI * h.powi(3))
            * (-r.powi(3) / (2.0 * h.powi(3)) + r * r / (h * h) + h / (2.0 * r) - 1.0)
    }
    fn viscosity_laplacian(&self, r: f64) -> f64 {
        let h = self.h;
        45.0 / (std::f64::consts::PI * h.powi(6)) * (h - r).max(0.0)
    }
}

/// The constants of the published kernels' derivatives, derived from the kernels: d/dr of
/// W_spiky and the Laplacian W'' + 2 W' / r of W_viscosity by central differences, and
/// poly6's normalisation (its integral over the ball is 1), by Simpson's rule.
#[test]
fn published_kernels_have_the_constants_the_tests_use() {
    let k = Published { h: 0.1 };
    for x in [0.2, 0.45, 0.7, 0.9] {
        let r = x * k.h;
        // Central differences with step e: truncation error e^2 / 6 |W'''| (W' ) and
        // e^2 / 12 |W''''| (W''), about 1e-7 of the value at e = 1e-4 h; their f64 rounding
        // is 1e-16 |W| / e^2, 1e-8 of it.
        let e = 1e-4 * k.h;
        let slope = (k.spiky(r + e) - k.spiky(r - e)) / (2.0 * e);
        assert!(
            (slope / k.spiky_slope(r) - 1.0).abs() < 1e-6,
            "W_spiky' at {x} h: {slope} against {}",
            k.spiky_slope(r)
        );
        let w1 = (k.viscosity(r + e) - k.viscosity(r - e)) / (2.0 * e);
        let w2 = (k.viscosity(r + e) - 2.0 * k.viscosity(r) + k.viscosity(r - e)) / (e * e);
        let lap = w2 + 2.0 * w1 / r;
        assert!(
            (lap / k.viscosity_laplacian(r) - 1.0).abs() < 1e-5,
            "lap W_viscosity at {x} h: {lap} against {}",
            k.viscosity_laplacian(r)
        );
    }
    let n = 2000;
    let f = |i: usize| {
        let r = k.h * i as f64 / n as f64;
        4.0 * std::f64::consts::PI * r * r * k.poly6(r * r)
    };
    let integral = (1..n)
        .map(|i| if i % 2 == 1 { 4.0 * f(i) } else { 2.0 * f(i) })
        .sum::<f64>()
        * (k.h / n as f64)
        / 3.0;
    assert!(
        (integral - 1.0).abs() < 1e-9,
        "poly6 integrates to {integral}"
    );
}

/// One run of the interaction passes: the kernels' name, the forces and the densities.
type PassOutput = (&'static str, Vec<[f32; 4]>, Vec<[f32; 2]>);

/// The interaction passes alone on `scene`'s particles (clear_forces, build_grid, sph_density
/// for sph, accumulate_interaction), on the serial reference and on the parallel passes of the
/// fused kernels: each one's forces and densities, by name.
fn interaction_passes(scene: &Scene) -> Vec<PassOutput> {
    let sph = lower(scene).plan.passes.contains(&Pass::SphDensity);
    [Kernels::PerPass, Kernels::Fused]
        .into_iter()
        .map(|kernels| {
            let mut cpu = CpuEngine::with_kernels(&lower(scene), kernels);
            cpu.run_pass(Pass::ClearForces).unwrap();
            cpu.run_pass(Pass::BuildGrid).unwrap();
            if sph {
                cpu.run_pass(Pass::SphDensity).unwrap();
            }
            cpu.run_pass(Pass::Term(Terms::INTERACTION)).unwrap();
            let density = if sph {
                cpu.density().to_vec()
            } else {
                Vec::new()
            };
            (kernels.name(), cpu.forces().to_vec(), density)
        })
        .collect()
}

fn f64s(x: [f32; 3]) -> DVec3 {
    Vec3::from_array(x).as_dvec3()
}

/// Each component of `got` within `tol` of `want`.
fn assert_close(what: &str, got: [f32; 4], want: DVec3, tol: f64) {
    for c in 0..3 {
        let diff = (got[c] as f64 - want[c]).abs();
        assert!(
            diff <= tol,
            "{what} component {c}: {} against {} (diff {diff:e}, bound {tol:e})",
            got[c],
            want[c]
        );
    }
}

/// The relative rounding of q = h - d as the engine computes it from f32 positions: r (3
/// subtractions, u each), d^2 = r.r (3 u more, and twice r's), d = sqrt (half of d^2's, plus
/// u), so |d - fl(d)| <= 3.5 u d, and the subtraction u q: |dq| / q.
fn spiky_q_rounding(h: f64, d: f64) -> f64 {
    (3.5 * U * d + U * (h - d)) / (h - d)
}

/// A cluster of sph particles at known distances (h = 0.1 m): pairs at 0.3 h to 0.8 h in
/// every direction, a coincident pair, a particle 1.05 h from one and 0.75 h from another, and
/// one farther than h from every other; unequal masses and velocities.
fn sph_cluster(rest_density: f32, stiffness: f32, viscosity: f32, negative: bool) -> Scene {
    let h = 0.1f32;
    let mut interaction = Interaction::sph(h, rest_density, stiffness, viscosity);
    if let InteractionLaw::Sph {
        negative_pressure, ..
    } = &mut interaction.law
    {
        *negative_pressure = negative;
    }
    let at = |x: f32, y: f32, z: f32| Vec3::new(x, y, z) * h;
    let particles = [
        (at(0.0, 0.0, 0.0), 1.0, Vec3::new(0.4, -0.2, 0.1)),
        (at(0.3, 0.0, 0.0), 0.7, Vec3::new(-0.5, 0.3, 0.0)),
        (at(0.2, 0.5, 0.0), 1.3, Vec3::new(0.1, 0.6, -0.3)),
        (at(-0.4, 0.1, 0.6), 0.9, Vec3::new(0.0, 0.0, 0.8)),
        (at(-0.4, 0.1, 0.6), 0.5, Vec3::new(-0.7, 0.2, 0.2)),
        (at(1.05, 0.0, 0.0), 1.1, Vec3::new(-0.3, -0.4, 0.5)),
        (at(3.0, 3.0, 3.0), 0.8, Vec3::new(0.2, 0.2, 0.2)),
    ];
    let mut b = Scene::builder().dt(1e-4).interaction(interaction);
    for (x, m, v) in particles {
        b = b.particle(ParticleInit::new(x, m).with_velocity(v));
    }
    b.build().unwrap()
}

/// poly6 density and the equation of state p = k (rho - rho0) (its positive part unless
/// `negative_pressure`) on the cluster: every particle's density and pressure against the
/// published kernel summed in f64 over the f32 positions, with the rest density, the
/// stiffness and the range all at work (densities on both sides of rest, a coincident pair
/// and a pair just farther than h).
#[test]
fn sph_density_is_the_published_poly6_sum() {
    let k = Published { h: 0.1 };
    for (rest_density, stiffness, negative) in [(2500.0f32, 3.0f32, false), (2500.0, 7.0, true)] {
        let scene = sph_cluster(rest_density, stiffness, 0.0, negative);
        let state = lower(&scene).particles;
        let h2 = k.h * k.h;
        let passes = interaction_passes(&scene);
        // `density_of` (one particle's density, which the GPU parity tolerance reads) is the
        // pass's, bit for bit.
        let ip = lower(&scene).interaction.unwrap();
        let mut cpu = CpuEngine::new(&lower(&scene));
        cpu.run_pass(Pass::BuildGrid).unwrap();
        for i in 0..state.len() {
            let one =
                motes::engine::cpu::terms::interaction::density_of(&ip, cpu.grid(), &state, i);
            assert_eq!(
                one.map(f32::to_bits),
                passes[0].2[i].map(f32::to_bits),
                "particle {i}"
            );
        }
        for (name, _, density) in passes {
            let (mut below, mut above) = (0, 0);
            for (i, pi) in state.iter().enumerate() {
                // rho_i = sum_j m_j W(|x_i - x_j|), i itself at r = 0 (Mueller et al. eq. 3).
                let (mut rho, mut tol, mut terms) = (0.0f64, 0.0f64, 0usize);
                for pj in &state {
                    let d2 = (f64s(pi.position) - f64s(pj.position)).length_squared();
                    if d2 >= h2 {
                        continue;
                    }
                    let t = pj.mass as f64 * k.poly6(d2);
                    // Rounding of one term: the f32 coefficient (u), three products for
                    // c q^3 and one for m (4 u), and 3 |dq| / q with q = h^2 - d^2 computed
                    // from fl(h h) (u h^2), d^2 (5 u d^2: r's subtractions and the dot
                    // product) and the subtraction (u q).
                    let q = h2 - d2;
                    tol += t * U * (5.0 + 3.0 * (h2 + 5.0 * d2 + q) / q);
                    rho += t;
                    terms += 1;
                }
                // The sum of `terms` positive terms: (terms - 1) u of their sum.
                tol += (terms - 1) as f64 * U * rho;
                let got = density[i][0] as f64;
                assert!(
                    (got - rho).abs() <= tol,
                    "{name}: particle {i}'s density {got} against {rho} (bound {tol:e})"
                );
                let excess = rho - rest_density as f64;
                let p = if negative { excess } else { excess.max(0.0) };
                let p = stiffness as f64 * p;
                // The engine's p is k fl(rho - rho0): the density's error times k, and two
                // roundings of p.
                let p_tol = stiffness as f64 * tol + 2.0 * U * p.abs();
                let got_p = density[i][1] as f64;
                assert!(
                    (got_p - p).abs() <= p_tol,
                    "{name}: particle {i}'s pressure {got_p} against {p} (bound {p_tol:e})"
                );
                if excess < 0.0 {
                    below += 1;
                } else {
                    above += 1;
                }
            }
            assert!(
                below >= 2 && above >= 2,
                "{below} below rest, {above} above"
            );
        }
    }
}

/// sph's pair forces on the cluster, against Mueller et al.'s eqs. 10 and 14 as forces on
/// particles (their force densities f_i times the particle's volume m_i / rho_i, eq. 8):
/// F_i = -sum_j m_i m_j (p_i + p_j) / (2 rho_i rho_j) grad W_spiky(x_i - x_j)
///       + mu sum_j m_i m_j (v_j - v_i) / (rho_i rho_j) lap W_viscosity(|x_i - x_j|),
/// at the engine's own densities and pressures (their values are the test above's): the
/// pressure alone, the viscosity alone, and both with negative pressures.
#[test]
fn sph_forces_are_the_published_spiky_and_viscosity_terms() {
    let k = Published { h: 0.1 };
    let cases = [
        // (name, rho0, k, mu, negative pressure)
        ("pressure", 2500.0f32, 3.0f32, 0.0f32, false),
        // Every density is below 1e5: p = 0, only viscosity acts.
        ("viscosity", 1e5, 3.0, 40.0, false),
        ("both, negative pressure", 2500.0, 3.0, 40.0, true),
    ];
    for (case, rest_density, stiffness, viscosity, negative) in cases {
        let scene = sph_cluster(rest_density, stiffness, viscosity, negative);
        let state = lower(&scene).particles;
        for (name, forces, density) in interaction_passes(&scene) {
            let mut seen = [0.0f64; 2];
            for (i, pi) in state.iter().enumerate() {
                let (mut f, mut tol, mut scale) = (DVec3::ZERO, 0.0f64, 0.0f64);
                let (mut pressure_part, mut viscous_part) = (DVec3::ZERO, DVec3::ZERO);
                let (rho_i, p_i) = (density[i][0] as f64, density[i][1] as f64);
                for (j, pj) in state.iter().enumerate() {
                    let r = f64s(pi.position) - f64s(pj.position);
                    let d = r.length();
                    if j == i || d == 0.0 || d >= k.h {
                        continue;
                    }
                    let (rho_j, p_j) = (density[j][0] as f64, density[j][1] as f64);
                    let mm = pi.mass as f64 * pj.mass as f64;
                    let grad = k.spiky_slope(d) * r / d;
                    let pressure = -mm * (p_i + p_j) / (2.0 * rho_i * rho_j) * grad;
                    let dv = f64s(pj.velocity) - f64s(pi.velocity);
                    let viscous =
                        viscosity as f64 * mm / (rho_i * rho_j) * k.viscosity_laplacian(d) * dv;
                    f += pressure + viscous;
                    pressure_part += pressure;
                    viscous_part += viscous;
                    // Rounding of one pair's force, from f32 positions, velocities, masses,
                    // densities and pressures: the pressure scalar takes 8 roundings
                    // (m m, rho rho, p + p, the product, the quotient, the f32 gradient
                    // constant, c q q) and 2 |dq| / q, and 7.5 u more as a vector (n = r / d
                    // to 5.5 u, the product); the viscous scalar 7 roundings and |dq| / q,
                    // and 3 u more with v_j - v_i; the sum of the two, u of both.
                    let dq = spiky_q_rounding(k.h, d);
                    let pair = pressure.length() * (17.0 * U + 2.0 * dq)
                        + viscous.length() * (11.0 * U + dq);
                    tol += pair;
                    scale += pressure.length() + viscous.length();
                }
                // The particle's sum over its pairs, from zero: u of the sum of magnitudes
                // per addition.
                let pairs = state
                    .iter()
                    .filter(|pj| {
                        let d = (f64s(pi.position) - f64s(pj.position)).length();
                        d > 0.0 && d < k.h
                    })
                    .count();
                tol += pairs as f64 * U * scale;
                assert_close(&format!("{case}, {name}: particle {i}"), forces[i], f, tol);
                // Each term is visible: leaving it out would miss by over 1000 bounds.
                for (s, part) in seen.iter_mut().zip([pressure_part, viscous_part]) {
                    if tol > 0.0 {
                        *s = s.max((part.abs().max_element()) / tol);
                    }
                }
            }
            let want = match case {
                "pressure" => [true, false],
                "viscosity" => [false, true],
                _ => [true, true],
            };
            for ((s, on), term) in seen.iter().zip(want).zip(["pressure", "viscosity"]) {
                if on {
                    assert!(*s > 1000.0, "{case}, {name}: the {term} term is {s} bounds");
                } else {
                    assert_eq!(*s, 0.0, "{case}, {name}: the {term} term acts");
                }
            }
        }
    }
}

/// soft_sphere's contact force on a cluster (h = 0.25 m): the linear spring-dashpot
/// F_i = sum_j (k (h - d) - c (v_i - v_j) . n) n, n = (x_i - x_j) / d, for d < h (the
/// Cundall and Strack 1979 normal contact, "A discrete numerical model for granular
/// assemblies", Geotechnique 29, with the overlap h - d of spheres of diameter h), in f64
/// from the f32 state: pairs closing and opening, a pair at exactly d = h closing (no contact
/// yet, so no damping force either), one just over h apart, a coincident pair (no direction:
/// no force), and one particle alone.
#[test]
fn soft_sphere_forces_are_the_published_spring_dashpot() {
    let (h, stiffness, damping) = (0.25f32, 200.0f32, 20.0f32);
    let particles = [
        (Vec3::new(0.0, 0.0, 0.0), 0.1, Vec3::new(0.5, 0.0, 0.1)),
        (
            Vec3::new(0.125, 0.0625, 0.0),
            0.2,
            Vec3::new(-0.3, 0.1, 0.0),
        ),
        (
            Vec3::new(-0.075, 0.125, 0.05),
            0.15,
            Vec3::new(0.0, -0.4, 0.2),
        ),
        // Exactly h from particle 1 in f32 (d^2 = h^2), closing at 0.9 m/s.
        (
            Vec3::new(0.375, 0.0625, 0.0),
            0.3,
            Vec3::new(-1.2, 0.0, 0.0),
        ),
        // Just over h from particle 0.
        (
            Vec3::new(0.0, 0.0, -(0.25 + 0.25 / 1024.0)),
            0.1,
            Vec3::new(0.0, 0.0, 0.6),
        ),
        // Just under h above particle 2, opening.
        (
            Vec3::new(-0.075, 0.125 + 0.25 * (1.0 - 1.0 / 1024.0), 0.05),
            0.12,
            Vec3::new(0.1, 0.3, 0.0),
        ),
        // A coincident pair, far from the rest, and one alone.
        (Vec3::new(2.0, 2.0, 2.0), 0.1, Vec3::new(0.3, 0.0, 0.0)),
        (Vec3::new(2.0, 2.0, 2.0), 0.2, Vec3::new(-0.3, 0.0, 0.0)),
        (Vec3::new(-2.0, 2.0, 2.0), 0.2, Vec3::new(-0.3, 0.0, 0.0)),
    ];
    let mut b = Scene::builder()
        .dt(1e-4)
        .interaction(Interaction::soft_sphere(h, stiffness, damping));
    for (x, m, v) in particles {
        b = b.particle(ParticleInit::new(x, m).with_velocity(v));
    }
    let scene = b.build().unwrap();
    let state = lower(&scene).particles;
    let (hf, k, c) = (h as f64, stiffness as f64, damping as f64);
    let ip = lower(&scene).interaction.unwrap();
    let at_h = f64s(state[3].position) - f64s(state[1].position);
    assert_eq!(
        at_h.length_squared(),
        hf * hf,
        "particle 3 is exactly h from 1"
    );
    for (name, forces, _) in interaction_passes(&scene) {
        let mut damping_seen = 0.0f64;
        let mut contacts = 0;
        for (i, pi) in state.iter().enumerate() {
            let (mut f, mut spring_only, mut tol, mut scale, mut pairs) =
                (DVec3::ZERO, DVec3::ZERO, 0.0f64, 0.0f64, 0usize);
            for (j, pj) in state.iter().enumerate() {
                let r = f64s(pi.position) - f64s(pj.position);
                let d = r.length();
                if j == i || d == 0.0 || d >= hf {
                    continue;
                }
                let n = r / d;
                let closing = (f64s(pi.velocity) - f64s(pj.velocity)).dot(n);
                let spring = k * (hf - d);
                let dashpot = c * closing;
                f += (spring - dashpot) * n;
                spring_only += spring * n;
                // Rounding of one pair: k (h - d) to u and |dq| / q; c (v_i - v_j) . n to
                // 10.5 u of c |v_i - v_j| (the differences, the dot product, n's 5.5 u, the
                // product); their difference u; times n, 6.5 u of both.
                let dv = (f64s(pi.velocity) - f64s(pj.velocity)).length();
                let pair_tol = spring * (8.5 * U + spiky_q_rounding(hf, d)) + c * dv * 18.0 * U;
                // `pair_force` (one pair's force, which the momentum test's bound reads) too.
                let one =
                    motes::engine::cpu::terms::interaction::pair_force(&ip, &state, &[], i, j);
                let one = [one.x, one.y, one.z, 0.0];
                assert_close(
                    &format!("pair {i} {j}"),
                    one,
                    (spring - dashpot) * n,
                    pair_tol,
                );
                tol += pair_tol;
                scale += spring + c * dv;
                pairs += 1;
                contacts += 1;
            }
            tol += pairs as f64 * U * scale;
            assert_close(&format!("{name}: particle {i}"), forces[i], f, tol);
            if tol > 0.0 {
                damping_seen = damping_seen.max((f - spring_only).abs().max_element() / tol);
            }
        }
        // Pairs 0-1, 0-2, 1-2 and 2-5, each seen from both sides.
        assert_eq!(contacts, 8, "four pairs in contact");
        assert!(
            damping_seen > 1000.0,
            "{name}: damping is {damping_seen} bounds"
        );
        // No force at d = h, nor on the coincident pair or the lone particle.
        for i in [3, 4, 6, 7, 8] {
            assert_eq!(forces[i][..3], [0.0; 3], "{name}: particle {i}");
        }
    }
}

/// The grid's cells against the range: a pair just inside h interacts and a pair just outside
/// does not, wherever the pair lies against the cell boundaries (its first particle at 512
/// offsets over two cell widths, each pair along x, y or z), at h = 2 cm and at h = 3 m (so
/// cells of a fixed width below h would show too). Soft spheres at rest, so each pair's force
/// is k (h - d). And the grid parameters the GPU builds its grid from are the CPU grid's.
#[test]
fn pairs_just_inside_the_range_interact_and_just_outside_do_not() {
    for h in [0.02f32, 3.0] {
        let (inside, outside) = (h * (1.0 - 1.0 / 4096.0), h * (1.0 + 1.0 / 4096.0));
        let stiffness = 1000.0f32;
        let mut b = Scene::builder()
            .dt(1e-4)
            .interaction(Interaction::soft_sphere(h, stiffness, 0.0));
        let offsets = 512;
        let mut pairs = Vec::new();
        for k in 0..offsets {
            let axis = k % 3;
            let mut dir = Vec3::ZERO;
            dir[axis] = 1.0;
            for (d, site) in [(inside, k), (outside, k + offsets)] {
                // Each pair at its own site of a lattice 5 h apart, so no two pairs meet.
                let mut a = Vec3::new((site % 8) as f32, (site / 8 % 8) as f32, (site / 64) as f32)
                    * (5.0 * h);
                a[axis] += 2.0 * h * k as f32 / offsets as f32;
                pairs.push((2 * pairs.len(), d));
                b = b
                    .particle(ParticleInit::new(a, 0.01))
                    .particle(ParticleInit::new(a + dir * d, 0.01));
            }
        }
        let scene = b.build().unwrap();
        let state = lower(&scene).particles;
        let hf = h as f64;
        // The GPU builds its grid from the parameters' cell scale and slot count: the same
        // cells and table as the CPU's grid (which takes them from the range and the count).
        let ip = lower(&scene).interaction.unwrap();
        let mut cpu = CpuEngine::new(&lower(&scene));
        cpu.run_pass(Pass::BuildGrid).unwrap();
        assert_eq!(ip.cell_scale.to_bits(), cpu.grid().scale.to_bits(), "h {h}");
        assert_eq!(ip.slots, cpu.grid().mask + 1, "h {h}");
        // Cells (1 + 1/64) h wide (engine::cpu::grid says why), to the f32 rounding of the
        // scale (u; 1 / scale here is in f64).
        let cell = 1.0 / cpu.grid().scale as f64;
        assert!(
            (cell / (hf * (1.0 + 1.0 / 64.0)) - 1.0).abs() <= 2.0 * U,
            "h {h}: cells {cell} m wide"
        );
        for (name, forces, _) in interaction_passes(&scene) {
            for &(a, d) in &pairs {
                let r = f64s(state[a].position) - f64s(state[a + 1].position);
                let dist = r.length();
                assert!((dist / d as f64 - 1.0).abs() < 1e-5, "pair {a} at {dist}");
                if d < h {
                    // k (h - d) n, q = h - d to |dq| / q and 8.5 u more.
                    let f = stiffness as f64 * (hf - dist) * r / dist;
                    let tol = f.length() * (9.0 * U + spiky_q_rounding(hf, dist));
                    assert_close(&format!("h {h} {name}: pair {a} inside"), forces[a], f, tol);
                    assert_close(
                        &format!("h {h} {name}: pair {a}'s other"),
                        forces[a + 1],
                        -f,
                        tol,
                    );
                } else {
                    assert_eq!(forces[a][..3], [0.0; 3], "h {h} {name}: pair {a} outside");
                    assert_eq!(
                        forces[a + 1][..3],
                        [0.0; 3],
                        "h {h} {name}: pair {a} outside"
                    );
                }
            }
        }
    }
}

/// Hydrostatics of sph's pressure: a layer of fluid in a box, settled, must be held up by its
/// pressure. For every level y, the fluid above it (set A) is pushed up by the pair forces
/// from the fluid below, and at rest that force is A's weight, rho g depth per unit area of
/// the level. Here that force is computed in f64 from the published pressure force (Mueller
/// et al. eq. 10 with the spiky gradient, as in the test above) with p = k (rho - rho0)+ at
/// the engine's own densities, so it measures how strong the engine's pressure force is
/// against its equation of state: a gradient constant or a stiffness 20% off settles the
/// fluid at pressures 1/1.2 of what the published force needs, and the balance misses by
/// 17%.
///
/// The layer is one particle thick (every particle at z = 0, so no force has a z part and the
/// kernel sums are over a plane: a 2-D fluid with 3-D kernels), 20 wide and 12 deep on a
/// triangular lattice (spacing s = 1 cm, h = 2 s) between frictionless walls, the mass set so
/// that the lattice starts at rest density. k = 100 m^2/s^2; linear drag (kd = 0.15 N s/m,
/// about twice the column's sound frequency over its mass) settles it in 0.6 s (3,000 steps
/// of 0.2 ms, a tenth of h over the sound speed). Newton for A over one step then reads
/// T + D_A - W_A = dP_A/dt, with D_A the drag on A; the test asserts that A has settled
/// (|dP_A/dt| under 0.2% of W_A, measured from one more step) and that the balance holds to
/// |dP_A/dt| plus the rounding of T (the engine's densities to 64 u each, as
/// `sph_density_is_the_kernel_sum` bounds them, times k).
#[test]
fn a_settled_sph_layer_is_held_up_by_its_pressure() {
    let (nx, ny, s) = (20usize, 12usize, 0.01f32);
    let (h, k, rho0, kd, dt, g) = (2.0 * s, 100.0f32, 1000.0f32, 0.15f32, 2e-4f32, 9.81f32);
    let kernel = Published { h: h as f64 };
    let row = s as f64 * 3f64.sqrt() / 2.0;
    // The lattice's poly6 sum, for the mass that puts it at rest density.
    let mut sum = 0.0;
    for j in -3i32..=3 {
        for i in -3i32..=3 {
            let x = (i as f64 + 0.5 * j.rem_euclid(2) as f64) * s as f64;
            sum += kernel.poly6(x * x + (j as f64 * row).powi(2));
        }
    }
    let m = (rho0 as f64 / sum) as f32;
    let width = (nx as f32 + 0.5) * s;
    let mut b = Scene::builder()
        .dt(dt)
        .integrator(Integrator::SymplecticEuler)
        .gravity(Vec3::new(0.0, -g, 0.0))
        .drag(kd, Vec3::ZERO)
        .interaction(Interaction::sph(h, rho0, k, 0.0));
    for (point, normal) in [
        (Vec3::ZERO, Vec3::Y),
        (Vec3::ZERO, Vec3::X),
        (Vec3::new(width, 0.0, 0.0), -Vec3::X),
    ] {
        b = b.plane(
            motes::scene::Plane::new(point, normal)
                .with_restitution(0.0)
                .with_friction(0.0),
        );
    }
    for j in 0..ny {
        for i in 0..nx {
            let x = (i as f32 + 0.5 + 0.5 * (j % 2) as f32) * s;
            b = b.particle(ParticleInit::new(
                Vec3::new(x, j as f32 * row as f32, 0.0),
                m,
            ));
        }
    }
    let scene = b.build().unwrap();
    let mut cpu = CpuEngine::new(&lower(&scene));
    cpu.step(3000).unwrap();
    // The densities at this state (the last step's were its start's).
    cpu.run_pass(Pass::BuildGrid).unwrap();
    cpu.run_pass(Pass::SphDensity).unwrap();
    let state = cpu.state().to_vec();
    let density = cpu.density().to_vec();
    let mut next = CpuEngine::new(&lower(&scene));
    next.set_particles(&state).unwrap();
    next.step(1).unwrap();
    let top = state.iter().map(|p| p.position[1]).fold(0.0f32, f32::max);
    let (hf, kf, m64) = (h as f64, k as f64, m as f64);
    for level in [0.2f32, 0.4, 0.6] {
        let cut = level * top;
        let above: Vec<bool> = state.iter().map(|p| p.position[1] > cut).collect();
        let pressure = |i: usize| kf * (density[i][0] as f64 - rho0 as f64).max(0.0);
        let (mut lift, mut rounding) = (0.0f64, 0.0f64);
        for (i, pi) in state.iter().enumerate().filter(|(i, _)| above[*i]) {
            let (mut pairs, mut magnitudes) = (0usize, 0.0f64);
            for (j, pj) in state.iter().enumerate() {
                let r = f64s(pi.position) - f64s(pj.position);
                let d = r.length();
                if j == i || d >= hf {
                    continue;
                }
                let (rho_i, rho_j) = (density[i][0] as f64, density[j][0] as f64);
                let per_pressure =
                    -m64 * m64 / (2.0 * rho_i * rho_j) * kernel.spiky_slope(d) * r / d;
                let force = per_pressure * (pressure(i) + pressure(j));
                if !above[j] {
                    lift += force.y;
                    // The engine's densities are within 128 u of theirs (the bound of
                    // sph_density_is_the_kernel_sum), so each pressure is within k 128 u rho
                    // and 1 / (rho_i rho_j) within 256 u.
                    rounding += per_pressure.y.abs()
                        * (kf * 128.0 * U * (rho_i + rho_j)
                            + 256.0 * U * (pressure(i) + pressure(j)));
                }
                pairs += 1;
                magnitudes += force.length();
            }
            // The engine's f32 force on i: each pair to 17 u plus 2 |dq| / q (at most 3.5 u
            // d / (h - d); the spiky force vanishes as (h - d)^2, so its rounding with it),
            // and the sum of its pairs, u of the sum per addition; its internal pairs in A
            // cancel only to that rounding.
            rounding += magnitudes * U * (17.0 + 7.0 + pairs as f64);
        }
        let count = above.iter().filter(|&&a| a).count() as f64;
        let weight = count * m64 * g as f64;
        let (mut drag, mut dp_dt) = (0.0f64, 0.0f64);
        for (i, p) in state.iter().enumerate().filter(|(i, _)| above[*i]) {
            let (v0, v1) = (p.velocity[1] as f64, next.state()[i].velocity[1] as f64);
            drag -= kd as f64 * v0;
            dp_dt += m64 * (v1 - v0) / dt as f64;
            // v1 = v0 + dt F / m rounds to u |v1| and 2 u |v1 - v0|.
            rounding += m64 * U * (v1.abs() + 2.0 * (v1 - v0).abs()) / dt as f64;
        }
        eprintln!(
            "level {cut:.4} m: lift / weight {:.5}, drag / weight {:.5}, dP/dt / weight {:.5}",
            lift / weight,
            drag / weight,
            dp_dt / weight
        );
        assert!(count > 50.0, "{count} particles above {cut} m");
        assert!(
            dp_dt.abs() < 2e-3 * weight,
            "above {cut} m: settled? dP/dt {dp_dt:e} N against the weight {weight:e} N"
        );
        let miss = lift + drag - weight;
        assert!(
            miss.abs() <= dp_dt.abs() + rounding,
            "above {cut} m: the published pressure force lifts {lift:e} N (drag {drag:e} N) \
             against the weight {weight:e} N (dP/dt {dp_dt:e} N, rounding {rounding:e} N)"
        );
    }
}
