//! The buffers passes bind: binding numbers, element sizes and counts, and how a pass binds one.

use crate::layout::dispatch::{dispatch_groups, STEPS_PER_SUBMIT};

/// A buffer a pass binds; the binding number is the same in every shader.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Buffer {
    Params,
    Particles,
    Forces,
    Attractors,
    Planes,
    SpringOffsets,
    SpringEntries,
    Base,
    Accum,
    Status,
    StepIndex,
    /// CG's per-particle vectors: the solution dv, residual r, direction p, product q = A p
    /// and the Jacobi preconditioner 1 / diag(A) (`layout::CgRow`).
    Cg,
    /// Partial sums per workgroup (vec4; two for the solve's right-hand side, the second set
    /// after the first), reduced by the single-workgroup passes.
    Partials,
    /// The solve's scalars and the run's iteration totals (`layout::SolveState`).
    Solve,
    /// The particles a fused stage kernel writes while it reads the stage's input from
    /// `particles` (a second particle buffer; the two swap roles kernel by kernel).
    ParticlesOut,
    /// `rk45`'s stage derivatives k_1 .. k_7, seven `State`s per particle, slot-major
    /// (`engine::cpu::integrators::rk45::slot`); the last slot's `pad0` holds the particle's error sum.
    Stages,
    /// `rk45`'s controller (`layout::Control`).
    Control,
    /// `[interaction]`'s constants (`layout::InteractionParams`).
    Interaction,
    /// Each particle's grid cell (`vec4<i32>`, w unused).
    GridCells,
    /// The start of each hash slot's run of ids, table size + 1 entries (the counts before
    /// the prefix sum).
    GridStarts,
    /// The particle ids, slot by slot, ascending within a slot.
    GridIds,
    /// `sph` and `wcsph`: each particle's density and pressure (vec2).
    Density,
    /// `wcsph`: each particle's density rate d rho / dt (f32), from `wcsph_rate`.
    DensityRate,
    /// The GPU grid build's per-slot counters (atomic), table size entries.
    GridCursor,
    /// The indirect dispatch arguments of the CG loop's kernels over the particles
    /// (`plan::Kernel::until_converged`): their workgroups (x, y, 1) at 0..3 while the solve runs,
    /// zeros once it has converged; the counts kept at 3..6 (u32 each).
    CgArgs,
    /// The halt word the kernels that write particles read (`halted()`): a plain copy of
    /// `status.step`, taken by the gate kernel at the start of each step (and by `cg_finish`
    /// after a failed solve), 4 u32 with the copy at 0. Read as a plain load, where reading
    /// `status.step` itself is an atomic load, which naga's GLSL writes as `atomicOr(x, 0)`:
    /// one read-modify-write of the same word by every invocation (14 ms of a 1M-particle W1
    /// step on GL llvmpipe).
    Halt,
    /// The particles a split fused kernel's free sweep left for its contact kernel
    /// (`plan::Kernel::Free`): the indirect dispatch arguments (x, y, z) at 0..3, the
    /// append counter at 3, the list's length at 4, then the ids (u32 each).
    Deferred,
    /// `block_descent`'s particle ids in colour order (`layout::colour::Colouring::order`).
    Colours,
    /// The multigrid preconditioner's hierarchy (`layout::multigrid::Hierarchy::gpu_index`,
    /// u32 each; the header alone without multigrid).
    MgIndex,
    /// The multigrid's operators and vectors (vec4 each; `Hierarchy::gpu_data_len`).
    Mg,
}

impl Buffer {
    /// Every buffer, in binding order.
    pub const ALL: [Buffer; 30] = [
        Buffer::Params,
        Buffer::Particles,
        Buffer::Forces,
        Buffer::Attractors,
        Buffer::Planes,
        Buffer::SpringOffsets,
        Buffer::SpringEntries,
        Buffer::Base,
        Buffer::Accum,
        Buffer::Status,
        Buffer::StepIndex,
        Buffer::Cg,
        Buffer::Partials,
        Buffer::Solve,
        Buffer::ParticlesOut,
        Buffer::Stages,
        Buffer::Control,
        Buffer::Interaction,
        Buffer::GridCells,
        Buffer::GridStarts,
        Buffer::GridIds,
        Buffer::Density,
        Buffer::DensityRate,
        Buffer::GridCursor,
        Buffer::CgArgs,
        Buffer::Halt,
        Buffer::Deferred,
        Buffer::Colours,
        Buffer::MgIndex,
        Buffer::Mg,
    ];

    pub fn binding(self) -> u32 {
        self as u32
    }
    /// Bytes per element (the `layout` struct it holds).
    pub fn element_size(self) -> u64 {
        use crate::layout;
        use std::mem::size_of;
        (match self {
            Buffer::Params => size_of::<layout::Params>(),
            Buffer::Particles | Buffer::ParticlesOut => size_of::<layout::Particle>(),
            Buffer::Forces => size_of::<[f32; 4]>(),
            Buffer::Attractors => size_of::<layout::Attractor>(),
            Buffer::Planes => size_of::<layout::Plane>(),
            Buffer::SpringOffsets => size_of::<u32>(),
            Buffer::SpringEntries => size_of::<layout::SpringEntry>(),
            Buffer::Base | Buffer::Accum => size_of::<layout::State>(),
            Buffer::Status => size_of::<layout::Status>(),
            Buffer::StepIndex => size_of::<layout::StepIndex>(),
            Buffer::Cg => size_of::<layout::CgRow>(),
            Buffer::Partials => size_of::<[f32; 4]>(),
            Buffer::Solve => size_of::<layout::SolveState>(),
            Buffer::Stages => size_of::<layout::State>(),
            Buffer::Control => size_of::<layout::Control>(),
            Buffer::Interaction => size_of::<layout::InteractionParams>(),
            Buffer::GridCells => size_of::<[i32; 4]>(),
            Buffer::GridStarts | Buffer::GridIds | Buffer::GridCursor => size_of::<u32>(),
            Buffer::Density => size_of::<[f32; 2]>(),
            Buffer::DensityRate => size_of::<f32>(),
            Buffer::CgArgs
            | Buffer::Halt
            | Buffer::Deferred
            | Buffer::Colours
            | Buffer::MgIndex => size_of::<u32>(),
            Buffer::Mg => size_of::<[f32; 4]>(),
        }) as u64
    }

    /// Elements this buffer holds for a scene of these sizes.
    pub fn element_count(self, counts: &Counts) -> u64 {
        match self {
            Buffer::Params
            | Buffer::Status
            | Buffer::Solve
            | Buffer::Control
            | Buffer::Interaction => 1,
            Buffer::GridCells | Buffer::GridIds | Buffer::Density | Buffer::DensityRate => {
                counts.particles
            }
            Buffer::GridStarts => {
                crate::layout::grid::table_size(counts.particles as usize) as u64 + 1
            }
            Buffer::GridCursor => crate::layout::grid::table_size(counts.particles as usize) as u64,
            Buffer::Stages => crate::scene::RK45_STAGES as u64 * counts.particles,
            Buffer::Particles
            | Buffer::ParticlesOut
            | Buffer::Forces
            | Buffer::Base
            | Buffer::Accum
            | Buffer::Cg
            | Buffer::Colours => counts.particles,
            // Two per workgroup: the right-hand side's eight sums (the rest use the first).
            Buffer::Partials => {
                let (x, y) = dispatch_groups(counts.particles.min(u32::MAX as u64) as u32);
                2 * x as u64 * y as u64
            }
            Buffer::Attractors => counts.attractors,
            Buffer::Planes => counts.planes,
            Buffer::SpringOffsets => counts.particles + 1,
            Buffer::SpringEntries => 2 * counts.springs,
            Buffer::StepIndex => STEPS_PER_SUBMIT as u64,
            Buffer::CgArgs => 6,
            Buffer::Halt => 4,
            Buffer::Deferred => 5 + counts.particles,
            Buffer::MgIndex => counts.multigrid_index.max(2),
            Buffer::Mg => counts.multigrid_data.max(1),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Buffer::Params => "params",
            Buffer::Particles => "particles",
            Buffer::Forces => "forces",
            Buffer::Attractors => "attractors",
            Buffer::Planes => "planes",
            Buffer::SpringOffsets => "spring_offsets",
            Buffer::SpringEntries => "spring_entries",
            Buffer::Base => "base",
            Buffer::Accum => "accum",
            Buffer::Status => "status",
            Buffer::StepIndex => "step_index",
            Buffer::Cg => "cg",
            Buffer::Partials => "partials",
            Buffer::Solve => "solve",
            Buffer::ParticlesOut => "particles_out",
            Buffer::Stages => "stages",
            Buffer::Control => "control",
            Buffer::Interaction => "interaction",
            Buffer::GridCells => "grid_cells",
            Buffer::GridStarts => "grid_starts",
            Buffer::GridIds => "grid_ids",
            Buffer::Density => "density",
            Buffer::DensityRate => "density_rate",
            Buffer::GridCursor => "grid_cursor",
            Buffer::CgArgs => "cg_args",
            Buffer::Halt => "halt",
            Buffer::Deferred => "deferred",
            Buffer::Colours => "colours",
            Buffer::MgIndex => "mg_index",
            Buffer::Mg => "mg",
        }
    }
}

/// The sizes of a scene that buffer sizes depend on (`Setup::counts`, from the lowering).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub particles: u64,
    pub springs: u64,
    pub attractors: u64,
    pub planes: u64,
    /// The multigrid's `mg_index` and `mg` lengths (0 without multigrid).
    pub multigrid_index: u64,
    pub multigrid_data: u64,
}

/// How a pass binds a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    /// A uniform bound with a dynamic offset (one slot per step of a submission).
    DynamicUniform,
    Read,
    ReadWrite,
}
