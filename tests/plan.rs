//! The plan holds exactly the passes a scene's effects need, in order.

use glam::Vec3;
use motes::plan::kernel::{dispatches, distinct, Kernel};
use motes::plan::lower;
use motes::plan::{Buffer, Fused, Kernels, Pass, Stage, Terms};
use motes::scene::{Attractor, Integrator, ParticleInit, Plane, Spring};
use motes::{Plan, Scene, SceneBuilder};

fn two() -> SceneBuilder {
    Scene::builder()
        .particle(ParticleInit::new(Vec3::ZERO, 1.0))
        .particle(ParticleInit::new(Vec3::X, 1.0))
}

fn integrate(integrator: Integrator, index: u32) -> Pass {
    Pass::Integrate(Stage { integrator, index })
}

#[test]
fn gravity_only_is_clear_gravity_integrate() {
    let scene = two()
        .integrator(Integrator::SymplecticEuler)
        .gravity(Vec3::NEG_Y)
        .build()
        .unwrap();
    let plan = lower(&scene).plan;
    assert_eq!(
        plan.passes,
        vec![
            Pass::ClearForces,
            Pass::Term(Terms::GRAVITY),
            integrate(Integrator::SymplecticEuler, 0),
            Pass::CheckFinite,
        ]
    );
    for absent in [
        Pass::Term(Terms::SPRINGS),
        Pass::Term(Terms::DRAG),
        Pass::Term(Terms::CONTACT),
        Pass::ResolvePlaneCollisions,
        Pass::Term(Terms::ATTRACTORS),
    ] {
        assert!(!plan.passes.contains(&absent), "{absent} dispatched");
    }
    // One kernel per pass needs the force buffer between them; the fused kernel sums the
    // force in a register and needs none.
    assert_eq!(
        plan.clone().with_kernels(Kernels::PerPass).buffers(),
        vec![
            Buffer::Params,
            Buffer::Particles,
            Buffer::Forces,
            Buffer::Status,
            Buffer::StepIndex,
            Buffer::Halt
        ]
    );
    assert_eq!(
        plan.buffers(),
        vec![
            Buffer::Params,
            Buffer::Particles,
            Buffer::Status,
            Buffer::StepIndex,
            Buffer::Halt
        ]
    );
    assert_eq!(
        step_kernels(&plan),
        vec![Kernel::Pass(Pass::Fused(Fused {
            terms: Terms::GRAVITY,
            stage: Some(Stage {
                integrator: Integrator::SymplecticEuler,
                index: 0
            }),
            resolve: false,
            check: true,
            load: false,
            store: false,
        }))]
    );
}

#[test]
fn every_effect_adds_its_pass_in_order() {
    let scene = two()
        .integrator(Integrator::Euler)
        .gravity(Vec3::NEG_Y)
        .attractor(Attractor::new(Vec3::ONE, 1.0))
        .drag(0.1, Vec3::ZERO)
        .spring(Spring::new(0, 1, 10.0, 0.1))
        .plane(Plane::new(Vec3::ZERO, Vec3::Y))
        .build()
        .unwrap();
    assert_eq!(
        lower(&scene).plan.passes,
        vec![
            Pass::ClearForces,
            Pass::Term(Terms::GRAVITY),
            Pass::Term(Terms::ATTRACTORS),
            Pass::Term(Terms::DRAG),
            Pass::Term(Terms::SPRINGS),
            Pass::Term(Terms::CONTACT),
            integrate(Integrator::Euler, 0),
            Pass::ResolvePlaneCollisions,
            Pass::CheckFinite,
        ]
    );
}

#[test]
fn multi_stage_integrators_rerun_the_force_passes_at_each_stage() {
    for integrator in Integrator::FIXED {
        let scene = two()
            .integrator(integrator)
            .drag(0.5, Vec3::X)
            .plane(Plane::new(Vec3::ZERO, Vec3::Y))
            .build()
            .unwrap();
        let mut expected = Vec::new();
        let mut prologue = Vec::new();
        if integrator == Integrator::Verlet {
            // One evaluation a step: the kick-drift starts from the stored force (with the
            // contact at its own state), the closing kick's force is stored before the
            // contact; the prologue evaluates the first one.
            expected.extend([
                Pass::LoadForces,
                Pass::Term(Terms::CONTACT),
                integrate(integrator, 0),
                Pass::ClearForces,
                Pass::Term(Terms::DRAG),
                Pass::StoreForces,
                Pass::Term(Terms::CONTACT),
                integrate(integrator, 1),
            ]);
            prologue = vec![
                Pass::ClearForces,
                Pass::Term(Terms::DRAG),
                Pass::StoreForces,
            ];
        } else {
            for index in 0..integrator.stages() {
                expected.extend([
                    Pass::ClearForces,
                    Pass::Term(Terms::DRAG),
                    Pass::Term(Terms::CONTACT),
                ]);
                if integrator == Integrator::ImplicitEuler {
                    expected.push(Pass::SolveImplicit);
                }
                expected.push(integrate(integrator, index));
            }
        }
        expected.extend([Pass::ResolvePlaneCollisions, Pass::CheckFinite]);
        let plan = lower(&scene).plan;
        assert_eq!(plan.passes, expected, "{}", integrator.name());
        assert_eq!(plan.prologue, prologue, "{}", integrator.name());
        let evaluations = plan
            .passes
            .iter()
            .filter(|p| **p == Pass::ClearForces)
            .count();
        assert_eq!(evaluations as u32, integrator.evaluations());
        assert_eq!(plan.uses(Buffer::Base), integrator.stages() > 1);
        assert_eq!(plan.uses(Buffer::Accum), integrator == Integrator::Rk4);
    }
}

#[test]
fn no_springs_no_spring_buffers_no_planes_no_plane_buffer() {
    let scene = two().gravity(Vec3::NEG_Y).build().unwrap();
    let plan = lower(&scene).plan;
    for b in [
        Buffer::SpringOffsets,
        Buffer::SpringEntries,
        Buffer::Planes,
        Buffer::Attractors,
    ] {
        assert!(!plan.uses(b), "{} bound without its effect", b.name());
    }
    let springs = two().spring(Spring::new(0, 1, 1.0, 0.0)).build().unwrap();
    let plan = lower(&springs).plan;
    assert!(plan.uses(Buffer::SpringOffsets) && plan.uses(Buffer::SpringEntries));
}

#[test]
fn example_scene_plans() {
    let load = |name: &str| {
        let path = format!("{}/examples/scenes/{name}", env!("CARGO_MANIFEST_DIR"));
        lower(&motes::scene::file::load(std::path::Path::new(&path)).unwrap()).plan
    };
    let rain = load("rain.toml");
    assert_eq!(
        rain.passes,
        vec![
            Pass::ClearForces,
            Pass::Term(Terms::GRAVITY),
            Pass::Term(Terms::DRAG),
            Pass::Term(Terms::CONTACT),
            integrate(Integrator::SymplecticEuler, 0),
            Pass::ResolvePlaneCollisions,
            Pass::CheckFinite,
        ]
    );
    let orbit = load("orbit.toml");
    assert_eq!(
        orbit
            .clone()
            .with_kernels(Kernels::PerPass)
            .distinct_listed()
            .len(),
        2 + 4 + 1,
        "clear, attractors, 4 rk4 stages, check"
    );
    assert_eq!(
        orbit.distinct_listed().len(),
        4,
        "one fused kernel per rk4 stage"
    );
    assert!(!orbit.passes.contains(&Pass::Term(Terms::GRAVITY)));
    let cloth = load("cloth.toml");
    assert_eq!(
        cloth
            .passes
            .iter()
            .filter(|p| **p == Pass::Term(Terms::SPRINGS))
            .count(),
        4
    );
}

#[test]
fn workgroups_cover_every_particle_within_dimension_limits() {
    use motes::layout::dispatch::{MAX_GROUPS_PER_DIM, WORKGROUP_SIZE};
    for n in [1u32, 63, 64, 65, 1_000_000, 10_000_000, 100_000_000] {
        let plan = Plan::with_passes(vec![], n);
        let (x, y) = plan.workgroups();
        assert!(
            x <= MAX_GROUPS_PER_DIM && y <= MAX_GROUPS_PER_DIM,
            "n = {n}: {x} x {y}"
        );
        assert!(
            x as u64 * y as u64 * WORKGROUP_SIZE as u64 >= n as u64,
            "n = {n} covered"
        );
        assert!(
            (x as u64 * (y as u64 - 1)) * (WORKGROUP_SIZE as u64) < n as u64,
            "no empty row"
        );
    }
}

/// A step's kernels after the gate, which comes first (it copies the finite check's flag for
/// the step's kernels to read).
fn step_kernels(plan: &Plan) -> Vec<Kernel> {
    let kernels = dispatches(plan);
    assert_eq!(kernels[0], Kernel::Gate, "{kernels:?}");
    kernels[1..].to_vec()
}

/// Fused kernels: one per stage, the collision response and the finite check joining the last;
/// in place where no term reads another particle, from one particle buffer into the other
/// where springs do; `implicit_euler`'s forces and update on either side of its solve.
#[test]
fn fused_kernels_group_each_stage() {
    let load = |name: &str| {
        let path = format!("{}/examples/scenes/{name}", env!("CARGO_MANIFEST_DIR"));
        lower(&motes::scene::file::load(std::path::Path::new(&path)).unwrap()).plan
    };
    let rain = load("rain.toml");
    // On the GPU one fused kernel, run as a free sweep, the deferred list's arguments and
    // the fused kernel over the particles near the plane.
    let kernels = step_kernels(&rain);
    assert_eq!(kernels.len(), 3, "{kernels:?}");
    let Kernel::Free(f) = kernels[0] else {
        panic!("{kernels:?}")
    };
    assert_eq!(kernels[1..], [Kernel::DeferArgs, Kernel::Deferred(f)]);
    assert!(f.resolve && f.check && !f.ping_pong());
    assert_eq!(
        f.terms,
        Terms::GRAVITY.with(Terms::DRAG).with(Terms::CONTACT)
    );
    assert!(!rain.uses(Buffer::Forces) && !rain.uses(Buffer::ParticlesOut));

    let cloth = load("cloth.toml");
    // The example cloth's 1024 particles are below SPLIT_PARTICLES: four kernels, whole.
    assert_eq!(step_kernels(&cloth).len(), 4);
    // Past it, rk4's first and last stages split (their stage functions write nothing they
    // read); the middle two add to `accum`, and run whole.
    let mut cloth = cloth;
    cloth.particle_count = motes::layout::dispatch::SPLIT_PARTICLES;
    let kernels = step_kernels(&cloth);
    let fused: Vec<Fused> = kernels
        .iter()
        .filter_map(|k| match *k {
            Kernel::Pass(Pass::Fused(f)) | Kernel::Deferred(f) => Some(f),
            _ => None,
        })
        .collect();
    assert_eq!(fused.len(), 4, "{kernels:?}");
    assert_eq!(kernels.len(), 8, "{kernels:?}");
    for (k, f) in fused.iter().enumerate() {
        assert!(f.ping_pong(), "springs read the stage's input");
        assert_eq!((f.resolve, f.check), (k == 3, k == 3));
        assert_eq!(f.stage.unwrap().index, k as u32);
        assert_eq!(Kernel::splits(*f, cloth.particle_count), k == 0 || k == 3);
    }
    assert!(cloth.uses(Buffer::ParticlesOut) && !cloth.uses(Buffer::Forces));

    let implicit = implicit_spring_on_a_plane();
    let plan = lower(&implicit).plan;
    let kernels = step_kernels(&plan);
    let Kernel::Pass(Pass::Fused(forces)) = kernels[0] else {
        panic!()
    };
    assert!(forces.stage.is_none() && forces.terms.contains(Terms::SPRINGS));
    assert_eq!(kernels[1], Kernel::ImplicitRhs);
    let Kernel::Pass(Pass::Fused(update)) = *kernels.last().unwrap() else {
        panic!("{kernels:?}")
    };
    assert!(update.resolve && update.check && update.terms.is_empty() && !update.ping_pong());
    // The linearised step's update keeps (x0, v0) (stage 1), then the Newton correction's
    // forces, solve and update (stage 2) with the response and the check.
    assert_eq!(implicit.solver.newton, 1);
    let first = Fused {
        terms: Terms::default(),
        stage: Some(Stage {
            integrator: Integrator::ImplicitEuler,
            index: 1,
        }),
        resolve: false,
        check: false,
        load: false,
        store: false,
    };
    assert_eq!(update.stage.unwrap().index, 2);
    assert_eq!(
        plan.fused_passes(),
        vec![
            Pass::Fused(forces),
            Pass::SolveImplicit,
            Pass::Fused(first),
            Pass::Fused(forces),
            Pass::SolveNewton,
            Pass::Fused(update)
        ]
    );
}

/// Sections present at zero strength are left out: `[gravity] g = 0`, `[drag] kd = 0` (with
/// wind: kd (V - v) is still zero), springs with ks = kd = 0. Their passes and buffers go, and
/// the run is bit for bit the run of the scene without them.
#[test]
fn inert_sections_are_pruned() {
    let inert = two()
        .particle(ParticleInit::new(Vec3::Y, 1.0).with_velocity(Vec3::new(0.3, 0.2, 0.1)))
        .gravity(Vec3::ZERO)
        .drag(0.0, Vec3::new(5.0, 0.0, 0.0))
        .spring(Spring::new(0, 1, 0.0, 0.0))
        .spring(Spring::new(1, 2, 0.0, 0.0))
        .build()
        .unwrap();
    assert_eq!(
        inert.inert_sections(),
        vec![
            "[gravity] g = 0",
            "[drag] kd = 0",
            "springs, all with ks = kd = 0"
        ]
    );
    let plan = lower(&inert).plan;
    assert_eq!(
        plan.passes,
        vec![
            Pass::ClearForces,
            integrate(Integrator::Rk4, 0),
            Pass::ClearForces,
            integrate(Integrator::Rk4, 1),
            Pass::ClearForces,
            integrate(Integrator::Rk4, 2),
            Pass::ClearForces,
            integrate(Integrator::Rk4, 3),
            Pass::CheckFinite,
        ]
    );
    for b in [Buffer::SpringOffsets, Buffer::SpringEntries] {
        assert!(!plan.buffers().contains(&b), "{b:?} allocated");
    }
    // One spring that acts keeps the spring pass; so does drag with kd > 0 and no wind.
    let acting = two()
        .drag(0.1, Vec3::ZERO)
        .spring(Spring::new(0, 1, 0.0, 0.5))
        .build()
        .unwrap();
    assert!(acting.inert_sections().is_empty());
    let plan = lower(&acting).plan;
    assert!(plan.passes.contains(&Pass::Term(Terms::SPRINGS)));
    assert!(plan.passes.contains(&Pass::Term(Terms::DRAG)));
    // The pruned run equals the run of the bare scene, bit for bit.
    let bare = two()
        .particle(ParticleInit::new(Vec3::Y, 1.0).with_velocity(Vec3::new(0.3, 0.2, 0.1)))
        .build()
        .unwrap();
    use motes::Engine;
    let run = |s: &Scene| {
        let mut e = motes::engine::cpu::CpuEngine::new(&lower(s));
        e.step(100).unwrap();
        e.particles().unwrap()
    };
    let (a, b) = (run(&inert), run(&bare));
    assert_eq!(
        bytemuck::cast_slice::<_, u8>(&a),
        bytemuck::cast_slice::<_, u8>(&b)
    );
}

/// The traffic model counts what each kernel binds: the rain step (gravity, drag, a plane,
/// symplectic Euler) moves 384 B per particle as seven passes and 64 B fused, which is the
/// least a step can move (a 32-byte particle read and written once). A spring costs two CSR
/// entries and the particle at each other end. The largest scene for a 128 MiB binding is
/// decided by the 32-byte particle buffer: 4,194,304 particles.
#[test]
fn traffic_model_and_largest_scene() {
    let rain = motes::scene::file::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/scenes/rain.toml"
    )))
    .unwrap();
    let counts = lower(&rain).counts;
    let fused = lower(&rain).plan;
    let per_pass = fused.clone().with_kernels(Kernels::PerPass);
    // clear 16 (write), gravity, drag, contact 32 + 2 x 16 each, integrate 32 x 2 + 16,
    // resolve 32 x 2, check 32.
    assert_eq!(per_pass.traffic().per_particle(&counts), 384.0);
    assert_eq!(fused.traffic().per_particle(&counts), 64.0);
    assert_eq!(fused.minimum_traffic().per_particle(&counts), 64.0);
    assert_eq!(
        fused.max_particles(&counts, 128 << 20),
        (4_194_304, Buffer::Particles)
    );
    // Springs: a chain of 3 particles and 2 springs, fused symplectic Euler: read 32 + 4
    // (the row offset), write 32 (to particles_out) per particle, and per spring 2 x (16 + 32).
    let chain = two()
        .particle(ParticleInit::new(Vec3::Y, 1.0))
        .integrator(Integrator::SymplecticEuler)
        .spring(Spring::new(0, 1, 10.0, 0.0))
        .spring(Spring::new(1, 2, 10.0, 0.0))
        .build()
        .unwrap();
    let t = lower(&chain).plan.traffic();
    assert_eq!(
        (t.particle_read, t.particle_written, t.spring_read),
        (36, 32, 96)
    );
    let counts = lower(&chain).counts;
    assert_eq!(t.bytes(&counts), 3 * 68 + 2 * 96);
    // Four CSR entries of 16 B for 3 particles are 22 B per particle, under the particles'
    // 32: the particle buffers decide.
    assert_eq!(
        lower(&chain).plan.max_particles(&counts, 1 << 20),
        ((1 << 20) / 32, Buffer::Particles)
    );
    // The W2 cloth's lattice (structural + shear, about 4 springs a particle, 8 CSR entries of
    // 16 B) is decided by its spring entries.
    let cloth = motes::scene::file::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/scenes/cloth.toml"
    )))
    .unwrap();
    let counts = lower(&cloth).counts;
    let per_particle = (2 * counts.springs * 16).div_ceil(counts.particles);
    assert!(per_particle > 32);
    assert_eq!(
        lower(&cloth).plan.max_particles(&counts, 128 << 20),
        ((128 << 20) / per_particle, Buffer::SpringEntries)
    );
}

/// `[interaction]` adds the grid build before every stage's forces, sph's density pass after
/// it, and the pair-force term among the additive terms; soft spheres have no density pass;
/// a scene without `[interaction]` has none of these passes and none of their buffers.
#[test]
fn interaction_adds_the_grid_and_its_passes_at_every_stage() {
    use motes::scene::Interaction;
    let grid_buffers = [
        Buffer::Interaction,
        Buffer::GridCells,
        Buffer::GridStarts,
        Buffer::GridIds,
        Buffer::GridCursor,
    ];
    for (sph, interaction) in [
        (false, Interaction::soft_sphere(0.02, 100.0, 0.1)),
        (true, Interaction::sph(0.02, 1000.0, 10.0, 0.1)),
    ] {
        let scene = two()
            .integrator(Integrator::Midpoint)
            .gravity(Vec3::NEG_Y)
            .interaction(interaction)
            .plane(Plane::new(Vec3::new(0.0, -1.0, 0.0), Vec3::Y))
            .build()
            .unwrap();
        let plan = lower(&scene).plan.with_kernels(Kernels::PerPass);
        let mut expected = Vec::new();
        for index in 0..2 {
            expected.push(Pass::BuildGrid);
            if sph {
                expected.push(Pass::SphDensity);
            }
            expected.extend([
                Pass::ClearForces,
                Pass::Term(Terms::GRAVITY),
                Pass::Term(Terms::INTERACTION),
                Pass::Term(Terms::CONTACT),
                integrate(Integrator::Midpoint, index),
            ]);
        }
        expected.extend([Pass::ResolvePlaneCollisions, Pass::CheckFinite]);
        assert_eq!(plan.passes, expected, "sph {sph}");
        let buffers = plan.buffers();
        for b in grid_buffers {
            assert!(buffers.contains(&b), "{b:?} missing (sph {sph})");
        }
        // (The one interaction kernel binds the density buffer for both kinds; soft spheres
        // leave it unread.)
        assert!(buffers.contains(&Buffer::Density));
    }
    let bare = two()
        .integrator(Integrator::Midpoint)
        .gravity(Vec3::NEG_Y)
        .build()
        .unwrap();
    let plan = lower(&bare).plan.with_kernels(Kernels::PerPass);
    for pass in [
        Pass::BuildGrid,
        Pass::SphDensity,
        Pass::Term(Terms::INTERACTION),
    ] {
        assert!(!plan.passes.contains(&pass), "{pass} without [interaction]");
    }
    for b in grid_buffers.into_iter().chain([Buffer::Density]) {
        assert!(!plan.buffers().contains(&b), "{b:?} without [interaction]");
    }
}

/// The GPU's kernels of a plan pass bind the buffers the pass names, and no other: all of
/// them for the grid build's five kernels and the large solve's (the small solve's one
/// workgroup has no indirect dispatch arguments), as for a pass that is one kernel; and what
/// the GPU allocates for a plan is what its kernels bind.
#[test]
fn a_passs_kernels_bind_what_the_pass_names() {
    use std::collections::BTreeSet;
    for particles in [10u32, 100_000] {
        for pass in [
            Pass::BuildGrid,
            Pass::SolveImplicit,
            Pass::SolveDescent,
            Pass::Term(Terms::SPRINGS),
        ] {
            let named: BTreeSet<Buffer> = pass.buffers().into_iter().collect();
            let mut plan = Plan::with_passes(vec![pass], particles);
            // Two colours, for block descent's sweeps.
            plan.colours = vec![0, particles / 2, particles];
            let bound: BTreeSet<Buffer> = Kernel::of(pass, &plan)
                .iter()
                .flat_map(|k| k.buffers())
                .collect();
            let mut expected = named.clone();
            if pass == Pass::SolveImplicit
                && particles <= motes::layout::solve::SMALL_SOLVE_PARTICLES
            {
                expected.remove(&Buffer::CgArgs);
            }
            assert_eq!(bound, expected, "{pass} with {particles} particles");
        }
    }
    let implicit = implicit_spring_on_a_plane();
    for kernels in [Kernels::Fused, Kernels::PerPass] {
        let plan = lower(&implicit).plan.with_kernels(kernels);
        let mut bound: Vec<Buffer> = distinct(&plan).iter().flat_map(|k| k.buffers()).collect();
        bound.sort();
        bound.dedup();
        assert_eq!(bound, motes::plan::kernel::buffers(&plan));
        let mut planned = plan.buffers();
        planned.retain(|b| *b != Buffer::CgArgs);
        // The deferred list is the GPU's, for the fused kernels it splits.
        bound.retain(|b| *b != Buffer::Deferred);
        assert_eq!(bound, planned, "{}", kernels.name());
    }
}

/// Two particles on a spring under gravity above a plane, stepped by implicit Euler.
fn implicit_spring_on_a_plane() -> Scene {
    two()
        .integrator(Integrator::ImplicitEuler)
        .gravity(Vec3::NEG_Y)
        .spring(Spring::new(0, 1, 10.0, 0.1))
        .plane(Plane::new(Vec3::ZERO, Vec3::Y))
        .build()
        .unwrap()
}

/// The one-workgroup solve's chunks (`layout::dispatch::small_solve_chunk`): W3 (4,096
/// particles, eight springs on an interior particle) runs 72 iterations a dispatch under
/// block Jacobi, fewer with its multigrid's coarse cycle in each, and its chunks together
/// reach `cg_max_iterations`; the chunk shrinks as the scene grows or its
/// spring rows lengthen; a spring row too long for one iteration within the loop budget
/// sends the solve to the kernels per CG step.
#[test]
fn the_one_workgroup_solve_runs_in_chunks_that_reach_its_iteration_cap() {
    use motes::layout::dispatch::LOOP_BUDGET;
    use motes::layout::solve::{small_solve_chunk, SMALL_SOLVE_PARTICLES};
    let w3 = motes::scene::file::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/hard/w3_cloth.toml"
    )))
    .unwrap();
    assert_eq!(lower(&w3).springs.longest_row(), 8);
    assert_eq!(small_solve_chunk(4096, 8, 0), 72);
    let plan = lower(&w3).plan;
    assert!(plan.fixed.multigrid_trips > 0, "W3 takes multigrid");
    let chunk = small_solve_chunk(4096, 8, plan.fixed.multigrid_trips);
    assert!((1..72).contains(&chunk), "{chunk}");
    for pass in [Pass::SolveImplicit, Pass::SolveNewton] {
        let kernels = Kernel::of(pass, &plan);
        let chunks: Vec<u32> = kernels
            .iter()
            .filter_map(|k| match k {
                Kernel::CgSmallIterate { chunk } => Some(*chunk),
                _ => None,
            })
            .collect();
        assert!(chunks.iter().all(|&c| c == chunk), "{chunks:?}");
        let reach: u32 = chunks.iter().sum();
        let cap = plan.solver.cg_max_iterations;
        assert!(reach >= cap && reach < cap + chunk, "{reach} against {cap}");
        assert_eq!(kernels[1], Kernel::MgBuild);
        assert_eq!(kernels[2], Kernel::CgSmallStart);
        assert_eq!(kernels.last(), Some(&Kernel::CgFinish));
    }
    assert_eq!(small_solve_chunk(SMALL_SOLVE_PARTICLES, 8, 0), 18);
    let mut last = u32::MAX;
    for n in [64, 1024, 4096, SMALL_SOLVE_PARTICLES] {
        let c = small_solve_chunk(n, 8, 0);
        assert!(c >= 1 && c < last, "{n} particles: {c}");
        assert!(small_solve_chunk(n, 64, 0) < c);
        last = c;
    }
    // A hub of 10,000 springs: not one iteration fits, so CG runs as kernels.
    assert_eq!(small_solve_chunk(1024, LOOP_BUDGET / 2, 0), 0);
    let n = 1024u32;
    let mut b = Scene::builder()
        .dt(1e-3)
        .integrator(Integrator::ImplicitEuler)
        .particles((0..n).map(|i| ParticleInit::new(Vec3::new(i as f32, 0.0, 0.0), 1.0)));
    for i in 1..n {
        for _ in 0..17 {
            b = b.spring(Spring::new(0, i, 1.0, 0.0));
        }
    }
    let hub = b.build().unwrap();
    assert_eq!(lower(&hub).springs.longest_row(), 17 * (n - 1));
    let kernels = Kernel::of(Pass::SolveImplicit, &lower(&hub).plan);
    assert_eq!(kernels[1], Kernel::CgStart, "{:?}", &kernels[..3]);
}
