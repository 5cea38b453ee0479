//! CPU against GPU: lockstep parity of every example scene under every integrator, each pass
//! alone on identical input (so a wrong term points at its pass), determinism, and a
//! self-test that the comparator fails on a result perturbed beyond its tolerance.

mod common;

use glam::Vec3;
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::GpuEngine;
use motes::layout::{Particle, State};
use motes::plan::lower;
use motes::plan::{Buffer, Kernels, Pass, Stage, Terms};
use motes::scene::{Attractor, Integrator, ParticleInit, Plane, Spring};
use motes::study::parity::{self, compare_step, force_scale, Slack, POLICY};
use motes::{Engine, Scene, SceneBuilder};

use common::scenes::example_scenes;
use common::{expected, gpu_context};

/// A small deterministic generator for test states.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
    fn vec(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }
}

const N: usize = 300;

/// Particles around the ground plane: some above, some on it (y = 0 exactly), some inside;
/// every tenth pinned.
fn particles(rng: &mut Lcg) -> SceneBuilder {
    cloud(rng, N)
}

/// `n` particles in the cube of side 2 about the origin, every 7th on y = 0, every 3rd slow,
/// every 10th pinned.
fn cloud(rng: &mut Lcg, n: usize) -> SceneBuilder {
    let mut b = Scene::builder().dt(2e-3);
    for i in 0..n {
        let mut x = rng.vec(-1.0, 1.0);
        if i % 7 == 0 {
            x.y = 0.0;
        }
        let mut p = ParticleInit::new(x, rng.range(0.2, 2.0)).with_velocity(rng.vec(-3.0, 3.0));
        if i % 3 == 0 {
            p.velocity *= 0.002;
        }
        p.pinned = i % 10 == 9;
        b = b.particle(p);
    }
    b
}

fn planes(b: SceneBuilder) -> SceneBuilder {
    b.gravity(Vec3::new(0.0, -9.81, 0.0))
        .plane(
            Plane::new(Vec3::ZERO, Vec3::Y)
                .with_restitution(0.6)
                .with_friction(0.4),
        )
        .plane(
            Plane::new(Vec3::new(0.5, 0.0, 0.0), Vec3::new(-1.0, 0.3, 0.1))
                .with_restitution(0.2)
                .with_friction(1.5),
        )
}

fn random_forces(rng: &mut Lcg) -> Vec<[f32; 4]> {
    (0..N)
        .map(|_| {
            let f = rng.vec(-5.0, 5.0) + Vec3::new(0.0, -4.0, 0.0);
            [f.x, f.y, f.z, 0.0]
        })
        .collect()
}

fn random_states(rng: &mut Lcg) -> Vec<State> {
    (0..N)
        .map(|_| State {
            position: rng.vec(-1.0, 1.0).to_array(),
            pad0: 0.0,
            velocity: rng.vec(-2.0, 2.0).to_array(),
            pad1: 0.0,
        })
        .collect()
}

fn mag(v: &[f32]) -> f32 {
    v.iter().map(|c| c * c).sum::<f32>().sqrt()
}

/// Every component within `atol + rtol * scale[i]` of the CPU's, or a message naming the
/// worst particle and component.
fn compare(
    label: &str,
    stride: usize,
    cpu: &[f32],
    gpu: &[f32],
    scale: &[f32],
) -> Result<(), String> {
    assert_eq!(cpu.len(), gpu.len());
    let mut worst = (0f32, 0usize);
    for (k, (c, g)) in cpu.iter().zip(gpu).enumerate() {
        let allowed = POLICY.atol + POLICY.rtol * scale[k / stride];
        let diff = if c == g { 0.0 } else { (g - c).abs() };
        let ratio = if diff.is_nan() {
            f32::INFINITY
        } else {
            diff / allowed
        };
        if ratio > worst.0 {
            worst = (ratio, k);
        }
    }
    let (ratio, k) = worst;
    if ratio > 1.0 {
        Err(format!(
            "{label}: particle {} component {}: cpu {} gpu {} ({ratio:.1} x the tolerance)",
            k / stride,
            k % stride,
            cpu[k],
            gpu[k]
        ))
    } else {
        Ok(())
    }
}

fn flat_forces(f: &[[f32; 4]]) -> Vec<f32> {
    f.iter().flat_map(|v| v[..3].to_vec()).collect()
}

fn flat_particles(p: &[Particle]) -> Vec<f32> {
    p.iter()
        .flat_map(|p| [p.position.as_slice(), p.velocity.as_slice()].concat())
        .collect()
}

fn flat_states(s: &[State]) -> Vec<f32> {
    s.iter()
        .flat_map(|s| [s.position.as_slice(), s.velocity.as_slice()].concat())
        .collect()
}

/// Runs one force pass on both engines from the same particles and input forces and compares
/// the force buffers; scale = |F_in| + the magnitudes the scene's terms add, times the
/// re-adding factor of cancelled contact forces.
fn force_pass_parity(scene: &Scene, pass: Pass, rng: &mut Lcg) {
    let Some(ctx) = gpu_context() else { return };
    let setup = lower(scene);
    assert!(setup.plan.passes.contains(&pass), "{pass} is in the plan");
    let state = setup.particles.clone();
    let forces = random_forces(rng);
    let mut cpu = CpuEngine::new(&setup);
    let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
    if scene.interaction.is_some() {
        // The pair forces read the grid and (sph) the densities: built on both, the CPU's
        // densities given to the GPU, so the pass alone sees identical input.
        cpu.run_pass(Pass::BuildGrid).unwrap();
        gpu.run_pass(Pass::BuildGrid).unwrap();
        if setup.plan.passes.contains(&Pass::SphDensity) {
            cpu.run_pass(Pass::SphDensity).unwrap();
            gpu.write(Buffer::Density, cpu.density()).unwrap();
        }
    }
    cpu.set_forces(&forces);
    gpu.write(Buffer::Forces, &forces).unwrap();
    cpu.run_pass(pass).unwrap();
    gpu.run_pass(pass).unwrap();
    let gpu_forces: Vec<[f32; 4]> = gpu.read(Buffer::Forces).unwrap();
    let terms = force_scale(&setup, &state);
    let scale: Vec<f32> = (0..N)
        .map(|i| {
            let x = Vec3::from_array(state[i].position);
            let touching: f32 = setup
                .planes
                .iter()
                .filter(|p| {
                    p.touches(
                        x.to_array(),
                        motes::layout::reach(scene.dt, state[i].velocity),
                    )
                })
                .map(|p| 1.0 + p.friction)
                .sum();
            (mag(&forces[i][..3]) + terms[i]) * (1.0 + touching)
        })
        .collect();
    compare(
        pass.name(),
        3,
        &flat_forces(cpu.forces()),
        &flat_forces(&gpu_forces[..N]),
        &scale,
    )
    .unwrap();
}

#[test]
fn parity_clear_forces() {
    let mut rng = Lcg(1);
    let scene = particles(&mut rng).build().unwrap();
    force_pass_parity(&scene, Pass::ClearForces, &mut rng);
}

#[test]
fn parity_accumulate_gravity() {
    let mut rng = Lcg(2);
    let scene = particles(&mut rng)
        .gravity(Vec3::new(0.3, -9.81, 0.1))
        .build()
        .unwrap();
    force_pass_parity(&scene, Pass::Term(Terms::GRAVITY), &mut rng);
}

#[test]
fn parity_accumulate_attractors() {
    let mut rng = Lcg(3);
    let mut soft = Attractor::new(Vec3::new(0.2, 0.1, -0.3), 40.0);
    soft.softening = 0.2;
    let mut hard = Attractor::new(Vec3::new(-0.5, 0.5, 0.5), 5.0);
    hard.g_const = 2.0;
    hard.min_distance = 0.3;
    let scene = particles(&mut rng)
        .attractor(soft)
        .attractor(hard)
        .build()
        .unwrap();
    force_pass_parity(&scene, Pass::Term(Terms::ATTRACTORS), &mut rng);
}

/// [`particles`] with a pair interaction of range 0.4 m (about 10 neighbours each).
fn interacting(rng: &mut Lcg, interaction: motes::scene::Interaction) -> Scene {
    particles(rng).interaction(interaction).build().unwrap()
}

#[test]
fn parity_accumulate_interaction_soft_sphere() {
    let mut rng = Lcg(11);
    let scene = interacting(
        &mut rng,
        motes::scene::Interaction::soft_sphere(0.4, 300.0, 2.0),
    );
    force_pass_parity(&scene, Pass::Term(Terms::INTERACTION), &mut rng);
}

#[test]
fn parity_accumulate_interaction_sph() {
    let mut rng = Lcg(12);
    // Rest density 60 kg/m^3 puts these particles (0.2 to 2 kg, about 10 within h) on both
    // sides of rest: some pressures zero, some positive.
    let scene = interacting(
        &mut rng,
        motes::scene::Interaction::sph(0.4, 60.0, 5.0, 0.5),
    );
    force_pass_parity(&scene, Pass::Term(Terms::INTERACTION), &mut rng);
}

/// sph_density alone: every particle's density and pressure, CPU against GPU, within the
/// policy of the kernel sum's scale (the sum itself: its terms are all positive).
#[test]
fn parity_sph_density() {
    let Some(ctx) = gpu_context() else { return };
    let mut rng = Lcg(13);
    for negative_pressure in [false, true] {
        let mut interaction = motes::scene::Interaction::sph(0.4, 60.0, 5.0, 0.5);
        if let motes::scene::InteractionLaw::Sph {
            negative_pressure: n,
            ..
        } = &mut interaction.law
        {
            *n = negative_pressure;
        }
        let scene = interacting(&mut rng, interaction);
        let setup = lower(&scene);
        let mut cpu = CpuEngine::new(&setup);
        let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
        for pass in [Pass::BuildGrid, Pass::SphDensity] {
            cpu.run_pass(pass).unwrap();
            gpu.run_pass(pass).unwrap();
        }
        let g: Vec<[f32; 2]> = gpu.read(Buffer::Density).unwrap();
        let c = cpu.density();
        let rho = |d: &[[f32; 2]]| d.iter().map(|d| d[0]).collect::<Vec<f32>>();
        let p = |d: &[[f32; 2]]| d.iter().map(|d| d[1]).collect::<Vec<f32>>();
        let rho_scale = rho(c);
        compare("density", 1, &rho(c), &rho(&g[..N]), &rho_scale).unwrap();
        // p = k (rho - rho0): its rounding is the density's, times k.
        let p_scale: Vec<f32> = rho_scale.iter().map(|r| 5.0 * (r + 60.0)).collect();
        compare("pressure", 1, &p(c), &p(&g[..N]), &p_scale).unwrap();
        let (below, above) = (
            c.iter().filter(|d| d[0] < 60.0).count(),
            c.iter().filter(|d| d[0] > 60.0).count(),
        );
        assert!(
            below > 10 && above > 10,
            "{below} below rest, {above} above"
        );
        if !negative_pressure {
            assert!(c.iter().all(|d| d[1] >= 0.0));
        } else {
            assert!(c.iter().any(|d| d[1] < 0.0));
        }
    }
}

#[test]
fn parity_accumulate_drag() {
    let mut rng = Lcg(4);
    let scene = particles(&mut rng)
        .drag(0.7, Vec3::new(1.0, 0.0, -2.0))
        .build()
        .unwrap();
    force_pass_parity(&scene, Pass::Term(Terms::DRAG), &mut rng);
}

#[test]
fn parity_accumulate_springs() {
    let mut rng = Lcg(5);
    let mut b = particles(&mut rng);
    for k in 0..600u32 {
        let a = k % N as u32;
        let c = (a + 1 + (rng.next() * (N as f32 - 2.0)) as u32) % N as u32;
        let mut s = Spring::new(a, c, rng.range(10.0, 500.0), rng.range(0.0, 2.0));
        if k % 5 == 0 {
            s = s.with_rest_length(rng.range(0.0, 1.5));
        }
        b = b.spring(s);
    }
    // A coincident pair: zero length, no force.
    b = b
        .particle(ParticleInit::new(Vec3::splat(0.25), 1.0))
        .particle(ParticleInit::new(Vec3::splat(0.25), 1.0));
    let scene = b.spring(Spring::new(N as u32, N as u32 + 1, 100.0, 1.0).with_rest_length(0.5));
    let scene = scene.build().unwrap();
    // The pass must cover the extra two particles too.
    let Some(ctx) = gpu_context() else { return };
    let setup = lower(&scene);
    let mut cpu = CpuEngine::new(&setup);
    let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
    cpu.run_pass(Pass::ClearForces).unwrap();
    cpu.run_pass(Pass::Term(Terms::SPRINGS)).unwrap();
    gpu.run_pass(Pass::ClearForces).unwrap();
    gpu.run_pass(Pass::Term(Terms::SPRINGS)).unwrap();
    let g: Vec<[f32; 4]> = gpu.read(Buffer::Forces).unwrap();
    let scale = force_scale(&setup, &setup.particles);
    compare(
        "accumulate_springs",
        3,
        &flat_forces(cpu.forces()),
        &flat_forces(&g),
        &scale,
    )
    .unwrap();
    assert_eq!(g[N], [0.0; 4], "coincident particles get no force");
    // Newton's third law: the spring forces sum to zero (up to roundoff of their magnitudes).
    let total: Vec3 = g.iter().map(|f| Vec3::new(f[0], f[1], f[2])).sum();
    let magnitudes: f32 = scale.iter().sum();
    assert!(
        total.length() <= 8.0 * f32::EPSILON * magnitudes,
        "net spring force {total}"
    );
}

#[test]
fn parity_apply_plane_contact() {
    let mut rng = Lcg(6);
    let scene = planes(particles(&mut rng)).build().unwrap();
    force_pass_parity(&scene, Pass::Term(Terms::CONTACT), &mut rng);
}

#[test]
fn parity_integrate_every_stage() {
    let Some(ctx) = gpu_context() else { return };
    for integrator in Integrator::FIXED {
        for index in 0..integrator.stages() {
            let stage = Stage { integrator, index };
            let mut rng = Lcg(7 + index as u64);
            let scene = particles(&mut rng).integrator(integrator).build().unwrap();
            let setup = lower(&scene);
            let state = setup.particles.clone();
            let forces = random_forces(&mut rng);
            let (base, accum) = (random_states(&mut rng), random_states(&mut rng));
            let mut cpu = CpuEngine::new(&setup);
            let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
            cpu.set_forces(&forces);
            gpu.write(Buffer::Forces, &forces).unwrap();
            if integrator.stages() > 1 {
                cpu.set_scratch(&base, &accum);
                gpu.write(Buffer::Base, &base).unwrap();
                if integrator == Integrator::Rk4 {
                    gpu.write(Buffer::Accum, &accum).unwrap();
                }
            }
            if integrator == Integrator::ImplicitEuler {
                // The solve's dv (random here) is what the implicit stage applies.
                cpu.set_dv(&forces);
                let rows: Vec<motes::layout::CgRow> = forces
                    .iter()
                    .map(|f| motes::layout::CgRow {
                        dv: *f,
                        ..Default::default()
                    })
                    .collect();
                gpu.write(Buffer::Cg, &rows).unwrap();
            }
            cpu.run_pass(Pass::Integrate(stage)).unwrap();
            gpu.run_pass(Pass::Integrate(stage)).unwrap();
            let dt = scene.dt;
            let scale: Vec<f32> = (0..N)
                .map(|i| {
                    let a = mag(&forces[i][..3]) * state[i].inv_mass;
                    mag(&state[i].position)
                        + mag(&state[i].velocity)
                        + mag(&base[i].position)
                        + mag(&base[i].velocity)
                        + mag(&accum[i].position)
                        + mag(&accum[i].velocity)
                        + dt * (a + mag(&state[i].velocity))
                        + 2.0 * a
                        + (1.0 + dt) * mag(&forces[i][..3])
                })
                .collect();
            let label = stage.entry_point();
            let g: Vec<Particle> = gpu.read(Buffer::Particles).unwrap();
            compare(
                &label,
                6,
                &flat_particles(cpu.state()),
                &flat_particles(&g),
                &scale,
            )
            .unwrap();
            for (i, p) in g.iter().enumerate() {
                if p.inv_mass == 0.0 {
                    assert_eq!(*p, state[i], "{label}: pinned particle {i} written");
                }
            }
            if integrator.stages() > 1 {
                let (cb, ca) = cpu.scratch();
                let gb: Vec<State> = gpu.read(Buffer::Base).unwrap();
                compare(&label, 6, &flat_states(cb), &flat_states(&gb), &scale).unwrap();
                if integrator == Integrator::Rk4 {
                    let ga: Vec<State> = gpu.read(Buffer::Accum).unwrap();
                    compare(&label, 6, &flat_states(ca), &flat_states(&ga), &scale).unwrap();
                }
            }
        }
    }
}

#[test]
fn parity_resolve_plane_collisions() {
    let Some(ctx) = gpu_context() else { return };
    let mut rng = Lcg(8);
    let scene = planes(particles(&mut rng)).build().unwrap();
    let setup = lower(&scene);
    let state = setup.particles.clone();
    let mut cpu = CpuEngine::new(&setup);
    let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
    cpu.run_pass(Pass::ResolvePlaneCollisions).unwrap();
    gpu.run_pass(Pass::ResolvePlaneCollisions).unwrap();
    let g: Vec<Particle> = gpu.read(Buffer::Particles).unwrap();
    let reach: f32 = scene.planes.iter().map(|p| p.point.length()).sum();
    let scale: Vec<f32> = state
        .iter()
        .map(|p| 2.0 * (mag(&p.position) + reach) + 4.0 * mag(&p.velocity))
        .collect();
    compare(
        "resolve_plane_collisions",
        6,
        &flat_particles(cpu.state()),
        &flat_particles(&g),
        &scale,
    )
    .unwrap();
    let inside = state
        .iter()
        .filter(|p| p.position[1] < 0.0 && p.inv_mass != 0.0)
        .count();
    assert!(inside > 10, "the case has penetrating particles ({inside})");
    for p in &g {
        if p.inv_mass != 0.0 {
            assert!(p.position[1] >= 0.0, "put back on the ground: {p:?}");
        }
    }
}

#[test]
fn parity_check_finite() {
    let Some(ctx) = gpu_context() else { return };
    let mut rng = Lcg(9);
    let scene = particles(&mut rng).build().unwrap();
    for (id, bad) in [
        (17usize, f32::NAN),
        (200, f32::INFINITY),
        (5, f32::NEG_INFINITY),
    ] {
        let setup = lower(&scene);
        let mut state = setup.particles.clone();
        state[id].velocity[1] = bad;
        state[250].position[2] = f32::NAN;
        let mut cpu = CpuEngine::new(&setup);
        let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
        cpu.set_particles(&state).unwrap();
        gpu.set_particles(&state).unwrap();
        let c = cpu.step(1).unwrap_err();
        let g = gpu.step(1).unwrap_err();
        for e in [c, g] {
            match e {
                motes::Error::NonFinite { step, particle, .. } => {
                    assert_eq!((step, particle), (1, id as u32))
                }
                other => panic!("expected NonFinite, got {other}"),
            }
        }
    }
}

/// The GPU compiles what the scene fixes into its kernels: a scene that pins nothing gets
/// kernels with no test for pinning. Given a state that pins particles (`set_particles`), the
/// engine builds them again with the test: the pinned particles stay where they are, on and
/// off the plane, and the others step as the CPU steps them, bit for bit on every adapter
/// whose lockstep is identical for the integrator.
#[test]
fn gpu_takes_a_pinned_state_into_kernels_built_without_pinning() {
    let Some(ctx) = gpu_context() else { return };
    let mut rng = Lcg(31);
    let mut scene = planes(particles(&mut rng))
        .drag(0.1, Vec3::ZERO)
        .integrator(Integrator::SymplecticEuler)
        .build()
        .unwrap();
    for p in &mut scene.particles {
        p.pinned = false;
    }
    let setup = lower(&scene);
    assert!(setup.particles.iter().all(|p| p.inv_mass != 0.0));
    for kernels in [Kernels::Fused, Kernels::PerPass] {
        let mut gpu = GpuEngine::with_kernels(&ctx, &setup, kernels).unwrap();
        assert!(!gpu.plan().fixed.pinned);
        let mut cpu = CpuEngine::new(&setup);
        let mut state = setup.particles.clone();
        for k in (0..state.len()).step_by(7) {
            state[k].inv_mass = 0.0;
            state[k].velocity = [0.0; 3];
        }
        cpu.set_particles(&state).unwrap();
        gpu.set_particles(&state).unwrap();
        assert!(gpu.plan().fixed.pinned, "rebuilt with the test for pinning");
        cpu.step(20).unwrap();
        gpu.step(20).unwrap();
        let (c, g) = (cpu.particles().unwrap(), gpu.particles().unwrap());
        for k in (0..state.len()).step_by(7) {
            assert_eq!(
                g[k].position, state[k].position,
                "pinned particle {k} moved"
            );
            assert_eq!(g[k].velocity, [0.0; 3], "pinned particle {k}");
        }
        let moved = (0..state.len())
            .filter(|&k| g[k].position != state[k].position)
            .count();
        assert!(moved > state.len() / 2, "only {moved} particles moved");
        if expected(&ctx.info).lockstep_identical(Integrator::SymplecticEuler) {
            let differ = (0..c.len()).filter(|&k| c[k] != g[k]).count();
            assert_eq!(
                differ,
                0,
                "{}: {differ} particles differ from the CPU",
                kernels.name()
            );
        }
    }
}

/// Past SPLIT_PARTICLES the GPU runs a stage kernel with plane contact as a free sweep and a
/// kernel over the particles near a plane. Lockstep against the CPU on a cloud that rests on,
/// penetrates and flies near two planes (a crease between them), for every integrator whose
/// stages split and the ones that stay whole: the same bits where the adapter's lockstep is
/// identical for the integrator, and within the policy everywhere.
#[test]
fn gpu_split_contact_kernels_keep_lockstep() {
    let Some(ctx) = gpu_context() else { return };
    let mut rng = Lcg(77);
    let b = cloud(
        &mut rng,
        motes::layout::dispatch::SPLIT_PARTICLES as usize + 904,
    );
    let base = planes(b).drag(0.1, Vec3::ZERO).build().unwrap();
    for integrator in Integrator::ALL {
        let mut scene = base.clone();
        scene.integrator = integrator;
        let setup = lower(&scene);
        let split = motes::plan::kernel::dispatches(&setup.plan)
            .iter()
            .any(|k| matches!(k, motes::plan::Kernel::Free(_)));
        // rk45 keeps its own kernels (its stages write the attempt's slots).
        let splits = !matches!(integrator, Integrator::Rk45);
        assert_eq!(split, splits, "{} splits", integrator.name());
        let mut cpu = CpuEngine::new(&setup);
        let report = parity::lockstep(
            &ctx,
            &setup,
            0,
            &mut cpu,
            10,
            POLICY,
            Kernels::Fused,
            |_, _| {},
        )
        .unwrap();
        assert!(report.passed(), "{}: {report}", integrator.name());
        if expected(&ctx.info).lockstep_identical(integrator) {
            assert_eq!(
                report.identical,
                report.compared,
                "{}: not bit-identical on {}: {report}",
                integrator.name(),
                ctx.describe()
            );
        }
    }
}

fn touching(scene: &Scene, state: &[Particle]) -> usize {
    state
        .iter()
        .filter(|p| {
            let x = Vec3::from_array(p.position);
            scene.planes.iter().any(|pl| {
                motes::plan::plane(pl)
                    .touches(x.to_array(), motes::layout::reach(scene.dt, p.velocity))
                    || pl.normal.dot(x - pl.point) <= 1e-6
            })
        })
        .count()
}

/// The first step from half the run on at which some particle touches a plane (half the run
/// for a scene without planes), so that the late window compares contact and friction; and
/// the state there. It is reached once per scene, with the scene's own integrator, and every
/// integrator's late window starts from it (an rk45 run to it on the resting cloth would take
/// 300,000 attempts, on every test that needs it).
fn late_window(scene: &Scene) -> (u64, Vec<Particle>) {
    let mut cpu = CpuEngine::new(&lower(scene));
    cpu.step(scene.steps / 2).unwrap();
    if scene.planes.is_empty() {
        return (scene.steps / 2, cpu.state().to_vec());
    }
    for extra in 0..scene.steps {
        if touching(scene, cpu.state()) > 0 {
            return (scene.steps / 2 + extra, cpu.state().to_vec());
        }
        cpu.step(1).unwrap();
    }
    panic!("no particle ever touches a plane");
}

/// An example scene's name, the scene, its late window's first step and the state there.
type Window = (String, Scene, u64, Vec<Particle>);

/// Every example scene with its late window ([`late_window`]), each reached once per run of
/// this test binary.
fn example_windows() -> &'static [Window] {
    static WINDOWS: std::sync::OnceLock<Vec<Window>> = std::sync::OnceLock::new();
    WINDOWS.get_or_init(|| {
        example_scenes()
            .into_iter()
            .map(|(name, scene)| {
                let (from, state) = late_window(&scene);
                (name, scene, from, state)
            })
            .collect()
    })
}

/// A CPU engine for `scene` standing at `state` (the start, or a late window's state).
fn engine_at(setup: &motes::plan::Setup, state: Option<&[Particle]>) -> CpuEngine {
    let mut cpu = CpuEngine::new(setup);
    if let Some(state) = state {
        cpu.set_particles(state).unwrap();
    }
    cpu
}

/// Lockstep steps in a window of `steps`: as many, but for rk45 on a scene with springs
/// (the cloth) a fifth. There its controller takes dozens to hundreds of attempts a step,
/// down to 6.5e-7 s of the cloth's 1e-3 s step, each through every kernel, so a fifth of
/// the steps still runs each kernel hundreds of times; the whole window took 127 s of
/// `fused_and_per_pass_kernels_agree`'s 157 s on lavapipe.
fn window_steps(scene: &Scene, steps: u64) -> u64 {
    if scene.integrator == Integrator::Rk45 && !scene.springs.is_empty() {
        steps / 5
    } else {
        steps
    }
}

#[test]
fn parity_example_scenes_every_integrator_lockstep() {
    let Some(ctx) = gpu_context() else { return };
    for (name, scene, late, state) in example_windows() {
        for integrator in Integrator::ALL {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            let steps = window_steps(&scene, 25);
            let setup = lower(&scene);
            // From the start, and late in the run where particles bounce, slide and rest.
            for (from, at) in [(0, None), (*late, Some(&state[..]))] {
                let mut cpu = engine_at(&setup, at);
                let report = parity::lockstep(
                    &ctx,
                    &setup,
                    from,
                    &mut cpu,
                    steps,
                    POLICY,
                    Kernels::Fused,
                    |_, _| {},
                )
                .unwrap();
                assert!(report.passed(), "{name} {}: {report}", integrator.name());
                assert_eq!(report.compared, steps as usize * 6 * scene.particle_count());
                if expected(&ctx.info).lockstep_identical(integrator) {
                    assert_eq!(
                        report.identical,
                        report.compared,
                        "{name} {} from step {from}: not bit-identical on {}: {report}",
                        integrator.name(),
                        ctx.describe()
                    );
                }
            }
        }
    }
}

/// `contact = "impact_time"` on every example scene with planes, lockstep from the start and
/// late in the run (where particles bounce, slide and rest), for a one-stage, a multi-stage,
/// the force-carrying and the adaptive integrator.
#[test]
fn parity_example_scenes_impact_time_lockstep() {
    let Some(ctx) = gpu_context() else { return };
    for (name, scene, late, state) in example_windows() {
        if scene.planes.is_empty() {
            continue;
        }
        for integrator in [
            Integrator::SymplecticEuler,
            Integrator::Rk4,
            Integrator::Verlet,
            Integrator::Rk45,
        ] {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            scene.contact = motes::scene::Contact::ImpactTime;
            let setup = lower(&scene);
            assert_eq!(
                setup.params.impact_time, 1,
                "the scene asks for impact_time"
            );
            let steps = window_steps(&scene, 25);
            for (from, at) in [(0, None), (*late, Some(&state[..]))] {
                let mut cpu = engine_at(&setup, at);
                let report = parity::lockstep(
                    &ctx,
                    &setup,
                    from,
                    &mut cpu,
                    steps,
                    POLICY,
                    Kernels::Fused,
                    |_, _| {},
                )
                .unwrap();
                assert!(
                    report.passed(),
                    "{name} {} impact_time: {report}",
                    integrator.name()
                );
                if expected(&ctx.info).lockstep_identical(integrator) {
                    assert_eq!(
                        report.identical,
                        report.compared,
                        "{name} {} impact_time from step {from}: not bit-identical on {}: {report}",
                        integrator.name(),
                        ctx.describe()
                    );
                }
            }
        }
    }
}

#[test]
fn late_windows_exercise_contact() {
    for (name, scene, from, state) in example_windows() {
        if scene.planes.is_empty() {
            continue;
        }
        assert!(touching(scene, state) > 0, "{name}: contact at step {from}");
        assert!(
            *from < scene.steps,
            "{name}: contact within the scene's run"
        );
    }
}

#[test]
fn comparator_fails_beyond_tolerance() {
    let scene = planes(particles(&mut Lcg(10))).build().unwrap();
    let setup = lower(&scene);
    let start = setup.particles.clone();
    let mut cpu = CpuEngine::new(&setup);
    cpu.step(1).unwrap();
    let end = cpu.state().to_vec();
    let scale = force_scale(&setup, &start);
    let check = |gpu: &[Particle]| {
        compare_step(
            POLICY,
            scene.dt,
            1,
            &start,
            &scale,
            Slack::none(),
            &end,
            gpu,
        )
    };
    let same = check(&end);
    assert_eq!((same.failures, same.identical), (0, same.compared));
    let id = (0..N).find(|i| start[*i].inv_mass != 0.0).unwrap();
    // Find the allowed difference for velocity.y of that particle, then step a few ulps past it.
    let probe = {
        let mut g = end.clone();
        g[id].velocity[1] = f32::INFINITY;
        check(&g).worst.unwrap()
    };
    assert_eq!((probe.particle, probe.field), (id as u32, "velocity.y"));
    let mut just_inside = end.clone();
    just_inside[id].velocity[1] = end[id].velocity[1] + 0.99 * probe.allowed;
    let inside = check(&just_inside);
    assert_eq!(inside.failures, 0, "within tolerance passes");
    let mut beyond = end.clone();
    let mut v = end[id].velocity[1] + probe.allowed;
    for _ in 0..4 {
        v = v.next_up();
    }
    beyond[id].velocity[1] = v;
    let out = check(&beyond);
    assert_eq!(out.failures, 1, "a few ulps beyond the tolerance fails");
    assert_eq!(out.worst.unwrap().particle, id as u32);
    let mut nan = end.clone();
    nan[id].position[0] = f32::NAN;
    assert_eq!(check(&nan).failures, 1, "NaN fails");
    // And the per-pass comparator.
    let c = vec![1.0f32, 2.0, 3.0];
    let mut g = c.clone();
    g[1] = 2.0 + (POLICY.atol + POLICY.rtol * 2.0) * 1.5;
    assert!(compare("self-test", 3, &c, &g, &[2.0]).is_err());
    assert!(compare("self-test", 3, &c, &c, &[2.0]).is_ok());
}

/// `implicit_euler`'s solve alone, CPU against GPU, on a random 3-D spring network with
/// unequal masses, damping, drag and pinned particles, from random velocities and forces: the
/// one-workgroup kernel (300 particles) and the kernel-per-CG-step path (past
/// `SMALL_SOLVE_PARTICLES`) take the same number of iterations and give the same dv, to the
/// parity policy widened by the solve's own tolerance (docs/numerics.md: a CG solution is only fixed to
/// |r| <= tol |b|, so two that round differently may differ by up to 2 tol |b| / m_min per
/// component).
#[test]
fn parity_solve_implicit() {
    let Some(ctx) = gpu_context() else { return };
    for n in [
        N,
        motes::layout::solve::SMALL_SOLVE_PARTICLES as usize + 700,
    ] {
        let mut rng = Lcg(11 + n as u64);
        let mut b = Scene::builder()
            .dt(1.0 / 60.0)
            .integrator(Integrator::ImplicitEuler)
            .drag(0.3, Vec3::ZERO);
        for i in 0..n {
            let mut p =
                ParticleInit::new(rng.vec(-1.0, 1.0) * (n as f32).cbrt(), rng.range(0.2, 2.0))
                    .with_velocity(rng.vec(-1.0, 1.0));
            p.pinned = i % 37 == 5;
            b = b.particle(p);
        }
        for k in 0..2 * n as u32 {
            let a = k % n as u32;
            let c = (a + 1 + (rng.next() * 6.0) as u32) % n as u32;
            let mut s = Spring::new(a, c, rng.range(100.0, 1e4), rng.range(0.0, 2.0));
            if k % 3 == 0 {
                s = s.with_rest_length(rng.range(0.0, 2.0));
            }
            b = b.spring(s);
        }
        let scene = b.build().unwrap();
        let forces: Vec<[f32; 4]> = (0..n)
            .map(|_| {
                let f = rng.vec(-5.0, 5.0);
                [f.x, f.y, f.z, 0.0]
            })
            .collect();
        let setup = lower(&scene);
        let mut cpu = CpuEngine::new(&setup);
        let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
        cpu.set_forces(&forces);
        gpu.write(Buffer::Forces, &forces).unwrap();
        cpu.run_pass(Pass::SolveImplicit).unwrap();
        gpu.run_pass(Pass::SolveImplicit).unwrap();
        let rows: Vec<motes::layout::CgRow> = gpu.read(Buffer::Cg).unwrap();
        let solve: motes::layout::SolveState = gpu.read_one(Buffer::Solve).unwrap();
        let stats = cpu.solve_stats();
        assert!(
            solve.converged == 1 && stats.max_iterations > 3,
            "{n}: a real solve"
        );
        let h = scene.dt;
        let b_norm: f32 = forces
            .iter()
            .map(|f| mag(&f[..3]) * h)
            .map(|x| x * x)
            .sum::<f32>()
            .sqrt();
        let m_min = scene
            .particles
            .iter()
            .map(|p| p.mass)
            .fold(f32::MAX, f32::min);
        let widen = 2.0 * scene.solver.cg_tolerance * b_norm / m_min;
        let cpu_dv: Vec<f32> = cpu.dv().iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        let gpu_dv: Vec<f32> = rows.iter().flat_map(|r| r.dv[..3].to_vec()).collect();
        let scale: Vec<f32> = cpu
            .dv()
            .iter()
            .map(|v| v.length() + widen / POLICY.rtol)
            .collect();
        compare("solve_implicit dv", 3, &cpu_dv, &gpu_dv, &scale).unwrap();
        eprintln!(
            "solve {n}: {} iterations on both (gpu {}), dv bit-identical in {} of {} components",
            stats.max_iterations,
            solve.iterations,
            cpu_dv
                .iter()
                .zip(&gpu_dv)
                .filter(|(a, b)| a.to_bits() == b.to_bits())
                .count(),
            cpu_dv.len()
        );
        assert_eq!(
            solve.iterations, stats.max_iterations,
            "{n}: the same iterations"
        );
    }
}

/// The fused kernels against the per-pass ones (the second reference): every example scene
/// under every integrator, stepped in lockstep from the same state, agrees within the parity
/// policy; the report says how many components were bit-identical (docs/testing.md: on lavapipe all of
/// them, since the fused kernels run the same functions in the same order; a compiler may
/// contract a multiply and an add differently once they sit in one kernel).
#[test]
fn fused_and_per_pass_kernels_agree() {
    let Some(ctx) = gpu_context() else { return };
    for (name, scene, late, late_state) in example_windows() {
        for integrator in Integrator::ALL {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            let setup = lower(&scene);
            let mut fused = GpuEngine::with_kernels(&ctx, &setup, Kernels::Fused).unwrap();
            let mut per_pass = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
            let scales = parity::ForceScale::new(&setup);
            let (mut identical, mut compared) = (0, 0);
            // From the start and mid-run (with contact), 20 lockstep steps each.
            let start = setup.particles.clone();
            let steps = window_steps(&scene, 20);
            for (from, mut state) in [(0u64, start), (*late, late_state.clone())] {
                for step in from..from + steps {
                    fused.set_particles(&state).unwrap();
                    per_pass.set_particles(&state).unwrap();
                    fused.step(1).unwrap();
                    per_pass.step(1).unwrap();
                    let (a, b) = (fused.particles().unwrap(), per_pass.particles().unwrap());
                    let scale = scales.of(&state);
                    let c = compare_step(
                        POLICY,
                        scene.dt,
                        step,
                        &state,
                        &scale,
                        Slack::none(),
                        &b,
                        &a,
                    );
                    assert_eq!(
                        c.failures,
                        0,
                        "{name} {}: fused and per-pass disagree: {:?}",
                        integrator.name(),
                        c.worst
                    );
                    identical += c.identical;
                    compared += c.compared;
                    state = b;
                }
            }
            eprintln!(
                "{name} {}: fused = per-pass in {identical} of {compared} components",
                integrator.name()
            );
            if expected(&ctx.info).bit_identical {
                assert_eq!(
                    identical,
                    compared,
                    "{name} {}: fused and per-pass kernels not bit-identical on {}",
                    integrator.name(),
                    ctx.describe()
                );
            }
        }
    }
}

/// The fused CPU engine's fast paths against the serial per-pass reference, bit for bit.
/// Free flight (Euler and symplectic Euler, in place, forces of gravity and drag only) computes
/// every particle as if no plane were near and redoes the pinned, the ones in contact and the
/// ones touching a plane by the general path; springs are summed by lanes of eight. The
/// clouds here put thousands of particles on each side of every decision: resting on planes
/// of three orientations (y = 0 exactly, a tilted plane, a wall), just inside and just
/// outside them within a step's reach, far away, pinned, at rest, and with every combination
/// of the gravity and drag terms (each a separate build of the free-flight kernel), both
/// contact modes, and a hub particle with 21 springs (rows longer than a lane group). Each run
/// also ends non-finite at a known particle, which both engines must name alike.
#[test]
fn cpu_fast_paths_are_the_general_path_bit_for_bit() {
    use motes::scene::Contact;
    let tilted = Vec3::new(-1.0, 0.3, 0.1).normalize();
    let wall = Vec3::new(0.0, 0.0, 1.0);
    let planes = [
        Plane::new(Vec3::ZERO, Vec3::Y)
            .with_restitution(0.6)
            .with_friction(0.4),
        Plane::new(Vec3::new(0.5, 0.0, 0.0), tilted)
            .with_restitution(0.2)
            .with_friction(1.5),
        Plane::new(Vec3::new(0.0, 0.0, -1.0), wall).with_restitution(0.9),
    ];
    let dt = 1e-3f32;
    let cloud = |rng: &mut Lcg, b: SceneBuilder, n: u32| {
        let mut b = b;
        for i in 0..n {
            let mut x = rng.vec(-1.2, 1.2);
            let mut v = rng.vec(-3.0, 3.0);
            match i % 8 {
                // On a plane exactly, at rest or sliding along it.
                0 => {
                    let pl = &planes[(i / 8 % 3) as usize];
                    x -= (pl.normal.dot(x) - pl.normal.dot(pl.point)) * pl.normal;
                    v = if i % 16 == 0 {
                        Vec3::ZERO
                    } else {
                        v - v.dot(pl.normal) * pl.normal
                    };
                }
                // Within a step's reach of a plane, on either side.
                1 | 2 => {
                    let pl = &planes[(i % 3) as usize];
                    let d = (pl.normal.dot(x) - pl.normal.dot(pl.point)).signum()
                        * rng.range(0.0, 2.0)
                        * dt
                        * (v.x.abs() + v.y.abs() + v.z.abs());
                    x += (d - (pl.normal.dot(x) - pl.normal.dot(pl.point))) * pl.normal;
                }
                3 => v = Vec3::ZERO,
                _ => {}
            }
            let mut p = ParticleInit::new(x, rng.range(0.5, 2.0)).with_velocity(v);
            if i % 37 == 0 {
                p = p.pinned();
            }
            b = b.particle(p);
        }
        b
    };
    let mut rng = Lcg(77);
    let n = 12_000u32;
    let mut runs = 0;
    for contact in [Contact::AfterStep, Contact::ImpactTime] {
        for (gravity, drag) in [(true, true), (true, false), (false, true), (false, false)] {
            for springs in [false, true] {
                let mut b = Scene::builder().dt(dt).contact(contact);
                for pl in &planes {
                    b = b.plane(*pl);
                }
                if gravity {
                    b = b.gravity(Vec3::new(0.0, -9.81, 0.0));
                }
                if drag {
                    b = b.drag(0.3, Vec3::new(0.5, 0.0, -0.2));
                }
                b = cloud(&mut rng, b, n);
                if springs {
                    for k in 0..n {
                        b = b.spring(Spring::new(k, (k + 1 + k % 97) % n, 40.0, 0.2));
                    }
                    // A hub: one row of 21 entries (three lane groups, the last partial).
                    for k in 1..=21 {
                        b = b.spring(Spring::new(5, 5 + 13 * k, 30.0, 0.1));
                    }
                }
                let scene = b.build().unwrap();
                for integrator in Integrator::FIXED {
                    let mut scene = scene.clone();
                    scene.integrator = integrator;
                    let setup = lower(&scene);
                    let mut serial = CpuEngine::with_kernels(&setup, Kernels::PerPass);
                    let mut fused = CpuEngine::with_kernels(&setup, Kernels::Fused);
                    for _ in 0..2 {
                        serial.step(6).unwrap();
                        fused.step(6).unwrap();
                        assert!(
                            bytemuck::cast_slice::<Particle, u8>(serial.state())
                                == bytemuck::cast_slice::<Particle, u8>(fused.state()),
                            "{} gravity {gravity} drag {drag} springs {springs} {contact:?}: \
                             the fused CPU engine differs from the serial reference",
                            integrator.name()
                        );
                    }
                    // Then two particles blown up: both engines name the same step and particle,
                    // the lower id where no spring carries the infinity to a lower one.
                    let mut state = serial.particles().unwrap();
                    let bad = 4_321usize;
                    state[bad].velocity = [f32::INFINITY, 0.0, 0.0];
                    state[bad + 3_000].velocity = [0.0, f32::NAN, 0.0];
                    serial.set_particles(&state).unwrap();
                    fused.set_particles(&state).unwrap();
                    let (a, b) = (serial.step(5), fused.step(5));
                    assert_eq!(format!("{a:?}"), format!("{b:?}"), "{}", integrator.name());
                    match a {
                        Err(motes::Error::NonFinite { particle, .. }) => {
                            assert!(
                                particle as usize == bad || springs,
                                "{} named {particle}",
                                integrator.name()
                            )
                        }
                        // implicit_euler's solve meets the infinities first, alike in both.
                        Err(motes::Error::Solve { .. })
                            if integrator == Integrator::ImplicitEuler => {}
                        a => panic!("{}: expected non-finite, got {a:?}", integrator.name()),
                    }
                    runs += 1;
                }
            }
        }
    }
    assert_eq!(runs, 16 * Integrator::FIXED.len());
}

/// The free-flight kernel copies a particle it left unchanged on its last run instead of
/// computing it again (`fused::Resting`). That is exact only while nothing else changes the
/// particle or the step, so: particles dropped onto a ground plane and two tilted ones (one
/// rough enough to hold them, one they slide down) until most rest, then kicked, then the step
/// changed, then given back their resting state; after every stretch the fused engine must be
/// the serial reference bit for bit, and it must have found many at rest (or this test would
/// not test the copy).
#[test]
fn cpu_resting_particles_are_copied_bit_for_bit() {
    let holds = Plane::new(
        Vec3::new(-2.0, 0.0, 0.0),
        Vec3::new(0.3, 1.0, 0.0).normalize(),
    )
    .with_restitution(0.3)
    .with_friction(2.0);
    let slides = Plane::new(
        Vec3::new(2.0, 0.0, 0.0),
        Vec3::new(-0.5, 1.0, 0.2).normalize(),
    )
    .with_restitution(0.1)
    .with_friction(0.05);
    let ground = Plane::new(Vec3::ZERO, Vec3::Y)
        .with_restitution(0.5)
        .with_friction(0.3);
    let mut rng = Lcg(5);
    let n = 20_000u32;
    for (drag, wind) in [(false, Vec3::ZERO), (true, Vec3::ZERO), (true, Vec3::X)] {
        let mut b = Scene::builder()
            .dt(1e-3)
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .plane(ground)
            .plane(holds)
            .plane(slides);
        if drag {
            b = b.drag(0.2, wind);
        }
        for i in 0..n {
            let mut x = rng.vec(-3.0, 3.0);
            x.y = rng.range(0.0, 0.02)
                + [ground, holds, slides]
                    .iter()
                    .map(|pl| {
                        (pl.normal.dot(pl.point) - pl.normal.x * x.x - pl.normal.z * x.z)
                            / pl.normal.y
                    })
                    .fold(f32::MIN, f32::max);
            let mut p = ParticleInit::new(x, rng.range(0.5, 2.0));
            if i % 501 == 0 {
                p = p.pinned();
            }
            b = b.particle(p);
        }
        let scene = b.build().unwrap();
        for integrator in [Integrator::Euler, Integrator::SymplecticEuler] {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            let setup = lower(&scene);
            let mut serial = CpuEngine::with_kernels(&setup, Kernels::PerPass);
            let mut fused = CpuEngine::with_kernels(&setup, Kernels::Fused);
            let same = |serial: &CpuEngine, fused: &CpuEngine, what: &str| {
                assert!(
                    bytemuck::cast_slice::<Particle, u8>(serial.state())
                        == bytemuck::cast_slice::<Particle, u8>(fused.state()),
                    "{} drag {drag} wind {wind}, {what}: the fused CPU engine differs from \
                     the serial reference",
                    integrator.name()
                );
            };
            for _ in 0..4 {
                serial.step(100).unwrap();
                fused.step(100).unwrap();
                same(&serial, &fused, "settling");
            }
            let at_rest = fused.resting();
            assert!(
                at_rest > u64::from(n) / 4,
                "{} drag {drag} wind {wind}: only {at_rest} of {n} particles found at rest",
                integrator.name()
            );
            assert_eq!(serial.resting(), 0, "the per-pass reference copies nothing");
            let settled = fused.particles().unwrap();
            // Kicked: a third of them up and sideways.
            let mut kicked = settled.clone();
            for (i, p) in kicked.iter_mut().enumerate() {
                if i % 3 == 0 {
                    p.velocity = [0.3, 0.5, -0.2];
                }
            }
            serial.set_particles(&kicked).unwrap();
            fused.set_particles(&kicked).unwrap();
            for _ in 0..2 {
                serial.step(60).unwrap();
                fused.step(60).unwrap();
                same(&serial, &fused, "kicked");
            }
            // A new step: what rested under the old one is computed again.
            serial.set_step(0.7e-3);
            fused.set_step(0.7e-3);
            serial.step(80).unwrap();
            fused.step(80).unwrap();
            same(&serial, &fused, "dt changed");
            // Back to the settled state: nothing of the last run may be copied into it.
            serial.set_particles(&settled).unwrap();
            fused.set_particles(&settled).unwrap();
            serial.step(30).unwrap();
            fused.step(30).unwrap();
            same(&serial, &fused, "state replaced");
        }
    }
}

/// The CPU engine's fused kernels, spread over every core, against its serial per-pass
/// reference: bit for bit, on every example scene under every fixed-step integrator and on a
/// 50,000 particle spring network (many rayon tasks), since only the distribution over
/// threads differs. (rk45 has no CPU fused kernels: `with_kernels` runs its passes serially.)
#[test]
fn cpu_fused_kernels_are_bit_identical_to_the_serial_reference() {
    let mut scenes = example_scenes();
    let mut rng = Lcg(21);
    let n = 50_000u32;
    let mut b = planes(Scene::builder().dt(1e-3));
    for _ in 0..n {
        b = b.particle(
            ParticleInit::new(rng.vec(-1.0, 1.0) * 20.0, rng.range(0.5, 2.0))
                .with_velocity(rng.vec(-1.0, 1.0)),
        );
    }
    for k in 0..n {
        b = b.spring(Spring::new(
            k,
            (k + 1 + (rng.next() * 50.0) as u32) % n,
            50.0,
            0.1,
        ));
    }
    scenes.push((
        "50,000-particle network".into(),
        b.drag(0.1, Vec3::ZERO).build().unwrap(),
    ));
    for (name, scene) in scenes {
        for integrator in Integrator::FIXED {
            let mut scene = scene.clone();
            scene.integrator = integrator;
            let steps = if scene.particle_count() > 10_000 {
                20
            } else {
                200
            };
            let setup = lower(&scene);
            let mut serial = CpuEngine::with_kernels(&setup, Kernels::PerPass);
            let mut fused = CpuEngine::with_kernels(&setup, Kernels::Fused);
            serial.step(steps).unwrap();
            fused.step(steps).unwrap();
            assert!(
                bytemuck::cast_slice::<Particle, u8>(serial.state())
                    == bytemuck::cast_slice::<Particle, u8>(fused.state()),
                "{name} {}: the fused CPU kernels differ from the serial reference",
                integrator.name()
            );
        }
    }
}

/// `Engine::record` on the GPU (samples copied out as the steps run, read back together) hands
/// over exactly the states that a step and a readback per sample give, on the cloth (whose
/// fused kernels swap the particle buffers), sampled every step, every 7 steps over 300 (a
/// submission of 36 intervals, then a cut last one) and every 300 steps (longer than a
/// submission: stepped alone). A run that goes non-finite hands over the samples before the
/// failing step and then the same error as `step`.
#[test]
fn gpu_record_is_step_and_readback() {
    let Some(ctx) = gpu_context() else { return };
    let cloth = example_scenes()
        .into_iter()
        .find(|(name, _)| name.ends_with("cloth.toml"))
        .unwrap()
        .1;
    for (steps, every) in [(40, 1), (300, 7), (610, 300)] {
        let mut stepped = GpuEngine::new(&ctx, &lower(&cloth)).unwrap();
        let mut expected = Vec::new();
        motes::engine::record_by_steps(&mut stepped, steps, every, &mut |s, p| {
            expected.push((s, p.to_vec()));
            Ok(())
        })
        .unwrap();
        let mut recorded = GpuEngine::new(&ctx, &lower(&cloth)).unwrap();
        let mut got = Vec::new();
        recorded
            .record(steps, every, &mut |s, p| {
                got.push((s, p.to_vec()));
                Ok(())
            })
            .unwrap();
        assert_eq!(got.len() as u64, steps.div_ceil(every));
        assert!(got == expected, "record({steps}, {every}) differs");
        assert_eq!(recorded.steps_done(), steps);
        assert!(recorded.particles().unwrap() == stepped.particles().unwrap());
    }
    // Explicit Euler on a spring at h omega = 100 overflows after a few steps.
    let (m, dt) = (1.0f32, 0.1f32);
    let blows_up = Scene::builder()
        .dt(dt)
        .integrator(Integrator::Euler)
        .particle(ParticleInit::new(Vec3::ZERO, m))
        .particle(ParticleInit::new(Vec3::new(0.0, 0.0, 1.5), m))
        .spring(Spring::new(0, 1, 0.5 * m * (100.0f32 / dt).powi(2), 0.0).with_rest_length(1.0))
        .build()
        .unwrap();
    let failing = match GpuEngine::new(&ctx, &lower(&blows_up)).unwrap().step(60) {
        Err(e @ motes::Error::NonFinite { .. }) => e.to_string(),
        other => panic!("expected a non-finite step: {other:?}"),
    };
    let mut seen = Vec::new();
    let mut engine = GpuEngine::new(&ctx, &lower(&blows_up)).unwrap();
    let err = engine
        .record(60, 2, &mut |s, _| {
            seen.push(s);
            Ok(())
        })
        .unwrap_err();
    assert_eq!(err.to_string(), failing);
    let motes::Error::NonFinite { step, .. } = err else {
        unreachable!()
    };
    assert!(step > 4, "fails after a few samples: {step}");
    assert_eq!(
        seen,
        (1..)
            .map(|k| 2 * k)
            .take_while(|s| *s < step)
            .collect::<Vec<_>>()
    );
    assert_eq!(engine.steps_done(), step);
}

/// The force terms are summed in one order on every path: `Terms::ORDER`, which the plan, the
/// per-pass reference, the CPU's fused kernels and the generated WGSL all follow (issue 22).
/// One free particle of unit mass at rest, a step of dt = 1 under symplectic Euler, so its new
/// velocity is exactly the f32 sum of its terms. The terms are read one by one from the
/// reference's passes, and are of such sizes (0.3 to 3e8) that every other order of summing
/// them rounds to a different vector (checked here, so the test can fail: only the first two
/// terms commute, since the sum starts from zero). Run with gravity, attractor, drag and a
/// spring (the general path), and with gravity, drag and the spring (the spring fast path).
#[test]
fn force_terms_sum_in_one_order_on_every_path() {
    let gravity = Vec3::new(1e8, 3e8, 0.7);
    let attraction = Vec3::new(-0.3, 1e4, -3e8);
    let drag = Vec3::new(-1e8, 70.0, -70.0);
    let spring = Vec3::new(-300.0, -10.0, -30.0);
    let ctx = gpu_context();
    for with_attractor in [true, false] {
        let mut b = Scene::builder()
            .dt(1.0)
            .integrator(Integrator::SymplecticEuler)
            .gravity(gravity)
            // Drag -kd (v - wind) on a particle at rest: kd wind.
            .drag(1.0, drag)
            .particle(ParticleInit::new(Vec3::ZERO, 1.0));
        // The spring's far end pinned at |S| + 1 along S, rest length 1: k_s (L - 1) = |S|.
        let mut anchor = ParticleInit::new(spring.normalize() * (spring.length() + 1.0), 1.0);
        anchor.pinned = true;
        b = b.particle(anchor);
        let mut s = Spring::new(0, 1, 1.0, 0.0);
        s.rest_length = Some(1.0);
        b = b.spring(s);
        if with_attractor {
            // G M / r^2 toward a centre at distance 1: |A| along A.
            b = b.attractor(Attractor::new(attraction.normalize(), attraction.length()));
        }
        let scene = b.build().unwrap();
        let setup = lower(&scene);
        let plan = &setup.plan;
        // The plan's force passes are Terms::ORDER's, filtered to what acts.
        let term_passes: Vec<Pass> = plan
            .passes
            .iter()
            .copied()
            .filter(|p| p.term().is_some())
            .collect();
        let order: Vec<Pass> = Terms::ORDER
            .iter()
            .map(|t| Pass::Term(*t))
            .filter(|p| term_passes.contains(p))
            .collect();
        assert_eq!(
            term_passes, order,
            "the plan's force passes out of Terms::ORDER"
        );
        // Each term alone, as the reference's pass computes it for particle 0.
        let mut reference = CpuEngine::with_kernels(&setup, Kernels::PerPass);
        let terms: Vec<Vec3> = order
            .iter()
            .map(|p| {
                reference.run_pass(Pass::ClearForces).unwrap();
                reference.run_pass(*p).unwrap();
                let f = reference.forces()[0];
                Vec3::new(f[0], f[1], f[2])
            })
            .collect();
        let sum_in = |perm: &[usize]| perm.iter().fold(Vec3::ZERO, |acc, k| acc + terms[*k]);
        let identity: Vec<usize> = (0..terms.len()).collect();
        let expected_sum = sum_in(&identity);
        for perm in permutations(terms.len()) {
            let commuted = perm[..2] == [identity[1], identity[0]] && perm[2..] == identity[2..];
            if perm != identity && !commuted {
                assert_ne!(
                    sum_in(&perm),
                    expected_sum,
                    "summing in the order {perm:?} rounds alike: these terms cannot tell orders apart"
                );
            }
        }
        let mut engines: Vec<(String, Box<dyn Engine>)> = vec![
            (
                "the per-pass reference".into(),
                Box::new(CpuEngine::with_kernels(&setup, Kernels::PerPass)),
            ),
            (
                "the fused CPU kernels".into(),
                Box::new(CpuEngine::with_kernels(&setup, Kernels::Fused)),
            ),
        ];
        if let Some(ctx) = &ctx {
            for kernels in [Kernels::PerPass, Kernels::Fused] {
                engines.push((
                    format!("the GPU's {} kernels", kernels.name()),
                    Box::new(GpuEngine::with_kernels(ctx, &setup, kernels).unwrap()),
                ));
            }
        }
        let exact_gpu = ctx
            .as_ref()
            .is_some_and(|c| expected(&c.info).lockstep_identical(Integrator::SymplecticEuler));
        for (name, mut engine) in engines {
            engine.step(1).unwrap();
            let v = Vec3::from_array(engine.particles().unwrap()[0].velocity);
            if name.contains("GPU") && !exact_gpu {
                // Elsewhere the parity policy: each term's rounding, relative to the sum of the
                // terms' magnitudes.
                let scale: Vec3 = terms.iter().map(|t| t.abs()).sum();
                let allowed = scale * (16.0 * f32::EPSILON) + Vec3::splat(1e-9);
                assert!(
                    (v - expected_sum).abs().cmple(allowed).all(),
                    "{name}: {v:?}, the terms in plan order sum to {expected_sum:?}"
                );
            } else {
                assert_eq!(
                    v.to_array().map(f32::to_bits),
                    expected_sum.to_array().map(f32::to_bits),
                    "{name} (attractor: {with_attractor}): v = {v:?}, the terms in plan order sum to {expected_sum:?}"
                );
            }
        }
    }
}

/// Every ordering of 0..n.
fn permutations(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![Vec::new()];
    }
    let mut out = Vec::new();
    for p in permutations(n - 1) {
        for at in 0..=p.len() {
            let mut q = p.clone();
            q.insert(at, n - 1);
            out.push(q);
        }
    }
    out
}
