//! The lowering stage (`plan::lower`): a scene becomes its plan and prepared data once, every
//! table is built there once, and both engines hold exactly that data.

mod common;

use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::GpuEngine;
use motes::layout::builds::builds;
use motes::layout::{Params, Particle};
use motes::plan::{lower, Buffer, Kernels, Setup};
use motes::scene::file::load;
use motes::scene::{stability, ImplicitSolver, Integrator, Preconditioner, Substeps};
use motes::{Engine, Scene};

fn example(path: &str) -> Scene {
    let full = format!("{}/examples/{path}", env!("CARGO_MANIFEST_DIR"));
    load(std::path::Path::new(&full)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The cloth under block descent, which takes the colouring.
fn descent_cloth() -> Scene {
    let mut scene = example("scenes/cloth.toml");
    scene.integrator = Integrator::ImplicitEuler;
    scene.solver.method = ImplicitSolver::BlockDescent;
    scene
}

/// Lowering builds the spring graph's CSR, the multigrid hierarchy and the colouring once
/// each, where the scene takes them; building either engine from the setup (both kernel
/// groupings) builds none of them again. W3 takes multigrid (by `auto`), the cloth under
/// block descent the colouring, the rain neither (and no springs: the CSR of no springs is
/// still built once, empty).
#[test]
fn each_table_is_built_once_and_the_engines_build_none() {
    let ctx = common::gpu_context();
    for (name, scene, hierarchy, colouring) in [
        ("w3", example("hard/w3_cloth.toml"), 1, 0),
        ("descent cloth", descent_cloth(), 0, 1),
        ("rain", example("scenes/rain.toml"), 0, 0),
    ] {
        let before = builds();
        let setup = lower(&scene);
        let lowered = builds() - before;
        assert_eq!(
            (lowered.csr, lowered.hierarchy, lowered.colouring),
            (1, hierarchy, colouring),
            "{name}: lowering built {lowered:?}"
        );
        assert_eq!(setup.multigrid.is_empty(), hierarchy == 0, "{name}");
        assert_eq!(setup.colouring.colours() == 0, colouring == 0, "{name}");
        let before = builds();
        for kernels in [Kernels::Fused, Kernels::PerPass] {
            let mut cpu = CpuEngine::with_kernels(&setup, kernels);
            cpu.step(1).unwrap();
            if let Some(ctx) = &ctx {
                let mut gpu = GpuEngine::with_kernels(ctx, &setup, kernels).unwrap();
                gpu.step(1).unwrap();
            }
        }
        let engines = builds() - before;
        assert_eq!(
            (engines.csr, engines.hierarchy, engines.colouring),
            (0, 0, 0),
            "{name}: the engines built {engines:?}"
        );
    }
}

/// Every decision is a plan field: the preconditioner `auto` resolves to multigrid on W3 and
/// to block Jacobi on the stiff cloth, never left as `auto`; the multigrid's levels, the
/// colouring's starts and the sub-step count are the setup's.
#[test]
fn decisions_are_plan_fields() {
    let w3 = lower(&example("hard/w3_cloth.toml"));
    assert_eq!(w3.plan.solver.preconditioner, Preconditioner::Multigrid);
    let levels: Vec<u32> = w3.multigrid.levels.iter().map(|l| l.nodes).collect();
    assert_eq!(w3.plan.multigrid, levels);
    assert_eq!(w3.plan.multigrid, vec![484, 64, 9]);
    let stiff = example("hard/stiff_cloth.toml");
    assert_eq!(stiff.solver.preconditioner, Preconditioner::Auto);
    let stiff = lower(&stiff);
    assert_eq!(
        stiff.plan.solver.preconditioner,
        Preconditioner::BlockJacobi
    );
    assert!(stiff.plan.multigrid.is_empty() && stiff.multigrid.is_empty());
    let descent = lower(&descent_cloth());
    assert_eq!(descent.plan.colours, descent.colouring.starts);
    assert!(descent.colouring.colours() >= 4);
}

/// The uniform is built once, at the sub-step: dt is the scene's step over the sub-steps,
/// and the rest speed, the velocity lag and the CG floor are taken at that dt; rk45's
/// controller starts at the scene's own step.
#[test]
fn the_uniform_is_built_at_the_substep() {
    for integrator in Integrator::ALL {
        let mut scene = example("scenes/cloth.toml");
        scene.integrator = integrator;
        scene.substeps = Substeps::Fixed(4);
        let setup = lower(&scene);
        let h = scene.dt / 4.0;
        assert_eq!(setup.plan.substeps, 4);
        assert_eq!(setup.plan.dt, scene.dt);
        assert_eq!(setup.params.dt, h);
        assert_eq!(setup.params.rest_speed, motes::plan::rest_speed(&scene, h));
        assert_eq!(
            setup.params.velocity_lag,
            integrator.velocity_lag() * h,
            "{}",
            integrator.name()
        );
        assert_eq!(setup.params.cg_floor, stability::solve_floor(&scene, h));
        assert_eq!(setup.control, motes::layout::Control::start(scene.dt));
    }
}

/// Both engines hold the setup's data as it was prepared: the CPU engine's state and the GPU
/// engine's particle, uniform and spring buffers are the setup's, bit for bit, on every
/// example scene.
#[test]
fn both_engines_hold_the_setup() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    for name in [
        "cloth",
        "dam_break",
        "fountain",
        "granular",
        "orbit",
        "rain",
    ] {
        let setup: Setup = lower(&example(&format!("scenes/{name}.toml")));
        let cpu = CpuEngine::new(&setup);
        assert_eq!(
            bits(cpu.state()),
            bits(&setup.particles),
            "{name}: CPU state"
        );
        let gpu = GpuEngine::new(&ctx, &setup).unwrap();
        let particles: Vec<Particle> = gpu.read(Buffer::Particles).unwrap();
        assert_eq!(
            bits(&particles),
            bits(&setup.particles),
            "{name}: GPU state"
        );
        let params: Params = gpu.read_one(Buffer::Params).unwrap();
        assert_eq!(
            bytemuck::bytes_of(&params),
            bytemuck::bytes_of(&setup.params),
            "{name}: GPU uniform"
        );
        if !setup.springs.entries.is_empty() {
            let offsets: Vec<u32> = gpu.read(Buffer::SpringOffsets).unwrap();
            assert_eq!(offsets, setup.springs.offsets, "{name}: GPU spring rows");
        }
    }
}

fn bits(p: &[Particle]) -> Vec<u32> {
    bytemuck::cast_slice::<Particle, u32>(p).to_vec()
}
