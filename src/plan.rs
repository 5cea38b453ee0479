//! The plan: the ordered passes of one simulation step, decided from the scene and nothing
//! else. Both engines walk it, the GPU engine builds pipelines only for the passes in it, and
//! `motes plan` prints it. A pass's `name()` is its shader's file stem and its CPU function.

use std::fmt;

use crate::scene::{Integrator, Scene, Solver, Substeps};

/// Threads per workgroup of every compute pass (`@workgroup_size` in the shaders), except the
/// single-workgroup reductions.
pub const WORKGROUP_SIZE: u32 = 64;
/// Threads of the single workgroup that reduces partial sums (`REDUCE_SIZE` in WGSL).
pub const REDUCE_SIZE: u32 = 256;
/// The most particles `implicit_euler` solves in one workgroup (`cg_solve_small`; 256 groups of
/// 64, the size of its shared partial sums).
pub const SMALL_SOLVE_PARTICLES: u32 = 16_384;
/// The most workgroups per dispatch dimension that every wgpu backend allows.
pub const MAX_GROUPS_PER_DIM: u32 = 65_535;

/// Steps recorded into one GPU submission (one 256-byte step-index slot each). Longer runs are
/// split into submissions queued back to back, with no wait or readback between them.
pub const STEPS_PER_SUBMIT: u32 = 256;

/// Workgroups (x, y) of a dispatch over `particles`: one thread per particle, split over y
/// when x would exceed the per-dimension limit.
pub fn dispatch_groups(particles: u32) -> (u32, u32) {
    let groups = particles.div_ceil(WORKGROUP_SIZE).max(1);
    if groups <= MAX_GROUPS_PER_DIM {
        (groups, 1)
    } else {
        let y = groups.div_ceil(MAX_GROUPS_PER_DIM);
        (groups.div_ceil(y), y)
    }
}

/// One stage of an integrator: the force passes before it evaluate f(y) at the stage's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Stage {
    pub integrator: Integrator,
    /// 0-based stage within the step, < `integrator.stages()`.
    pub index: u32,
}

impl Stage {
    /// The WGSL entry point in `shaders/integrate.wgsl`.
    pub fn entry_point(self) -> String {
        if self.integrator.stages() == 1 {
            format!("integrate_{}", self.integrator.name())
        } else {
            format!("integrate_{}_{}", self.integrator.name(), self.index)
        }
    }
}

/// The force terms of a stage, as a set (in the plan's order when evaluated).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Terms(u8);

impl Terms {
    pub const GRAVITY: Terms = Terms(1);
    pub const ATTRACTORS: Terms = Terms(2);
    pub const DRAG: Terms = Terms(4);
    pub const SPRINGS: Terms = Terms(8);
    pub const CONTACT: Terms = Terms(16);
    pub const INTERACTION: Terms = Terms(32);
    /// Every term, in the order a stage evaluates them.
    pub const ORDER: [(Terms, Pass); 6] = [
        (Terms::GRAVITY, Pass::AccumulateGravity),
        (Terms::ATTRACTORS, Pass::AccumulateAttractors),
        (Terms::DRAG, Pass::AccumulateDrag),
        (Terms::SPRINGS, Pass::AccumulateSprings),
        (Terms::INTERACTION, Pass::AccumulateInteraction),
        (Terms::CONTACT, Pass::ApplyPlaneContact),
    ];
    /// The terms that read other particles' state of the same stage.
    pub const READS_OTHERS: Terms = Terms(8 | 32);
    pub fn contains(self, t: Terms) -> bool {
        self.0 & t.0 == t.0
    }
    pub fn with(self, t: Terms) -> Terms {
        Terms(self.0 | t.0)
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// Every term of `self` is one of `set`'s.
    pub fn within(self, set: Terms) -> bool {
        self.0 & !set.0 == 0
    }
    /// The term a force pass evaluates.
    pub fn of(pass: Pass) -> Option<Terms> {
        Terms::ORDER
            .iter()
            .find(|(_, p)| *p == pass)
            .map(|(t, _)| *t)
    }
    /// The passes of these terms, in order.
    pub fn passes(self) -> Vec<Pass> {
        Terms::ORDER
            .iter()
            .filter(|(t, _)| self.contains(*t))
            .map(|(_, p)| *p)
            .collect()
    }
}

/// One generated kernel doing several passes of a stage in one sweep over the particles: the
/// stage's force terms (summed in a register, from zero), the stage's update, and after the last
/// stage of a sub-step the collision response and after the last of a step the finite check.
/// A kernel whose terms read other particles (springs) reads the stage's input from
/// `particles` and writes `particles_out`, so no particle sees a neighbour's updated state; one
/// without such terms updates in place. With no stage (`implicit_euler`) it writes the forces
/// for the solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Fused {
    pub terms: Terms,
    pub stage: Option<Stage>,
    pub resolve: bool,
    pub check: bool,
    /// The force starts from the one stored in `base` (verlet's kick-drift), not from zero.
    pub load: bool,
    /// The force of the additive terms (before the plane contact) is stored into `base` for
    /// the next step (verlet's kick, and its prologue).
    pub store: bool,
}

impl Fused {
    /// Reads the stage's input from `particles` and writes `particles_out`.
    pub fn ping_pong(self) -> bool {
        self.stage.is_some() && self.terms.0 & Terms::READS_OTHERS.0 != 0
    }

    /// `fused_<stage>[_resolve][_check]`, or `fused_forces[_store]`.
    pub fn entry_point(self) -> String {
        let mut name = match self.stage {
            Some(s) => format!("fused_{}", s.entry_point().trim_start_matches("integrate_")),
            None if self.store => "fused_forces_store".into(),
            None => "fused_forces".into(),
        };
        if self.resolve {
            name.push_str("_resolve");
        }
        if self.check {
            name.push_str("_check");
        }
        name
    }

    /// The passes it does, in order.
    pub fn passes(self) -> Vec<Pass> {
        let mut out = Vec::new();
        if self.load {
            out.push(Pass::LoadForces);
        } else if self
            .stage
            .is_none_or(|s| s.integrator != Integrator::ImplicitEuler)
        {
            out.push(Pass::ClearForces);
        }
        for p in self.terms.passes() {
            if self.store && p == Pass::ApplyPlaneContact {
                out.push(Pass::StoreForces);
            }
            out.push(p);
        }
        if self.store && !self.terms.contains(Terms::CONTACT) {
            out.push(Pass::StoreForces);
        }
        if let Some(s) = self.stage {
            out.push(Pass::Integrate(s));
        }
        if self.resolve {
            out.push(Pass::ResolvePlaneCollisions);
        }
        if self.check {
            out.push(Pass::CheckFinite);
        }
        out
    }

    fn buffers(self) -> Vec<Buffer> {
        use Buffer::*;
        let mut out = vec![Params, Particles];
        for p in self.passes() {
            for b in p.fixed_buffers() {
                if !out.contains(b) && *b != Forces {
                    out.push(*b);
                }
            }
        }
        if self.stage.is_none() && !self.store {
            out.push(Forces);
        }
        if self.ping_pong() {
            out.push(ParticlesOut);
        }
        out.sort();
        out
    }
}

/// A compute pass over all particles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Pass {
    ClearForces,
    AccumulateGravity,
    AccumulateAttractors,
    AccumulateDrag,
    AccumulateSprings,
    /// `[interaction]`: each particle's pair forces from its neighbours on the grid, in the
    /// grid's fixed order (`engine::cpu::interaction`).
    AccumulateInteraction,
    /// `[interaction]`: the neighbour grid of the current positions (`engine::cpu::grid`).
    BuildGrid,
    /// `sph`: every particle's density and pressure, before the force pass.
    SphDensity,
    /// The GPU kernels of `BuildGrid` (`shaders/grid/build_grid.wgsl`): cursors to zero,
    /// cells and counts, the prefix sum, the scatter, each slot sorted by id.
    GridClear,
    GridCount,
    GridScan,
    GridScatter,
    GridSort,
    /// Friction, then cancelling the pressing force, for particles touching a plane.
    ApplyPlaneContact,
    /// The force the last step stored (verlet): forces = base's stored force, in place of
    /// `ClearForces` before verlet's kick-drift.
    LoadForces,
    /// The force so far (the additive terms, before the plane contact) into `base`, for the
    /// next step's kick-drift (verlet).
    StoreForces,
    Integrate(Stage),
    /// Restitution response and putting penetrating particles back on the plane.
    ResolvePlaneCollisions,
    /// Flags the first non-finite position or velocity.
    CheckFinite,
    /// `implicit_euler`'s solve for dv, (M - h df/dv - h^2 df/dx) dv = h (f0 + h df/dx v0), by
    /// Jacobi-preconditioned conjugate gradients. One entry in the plan; on the GPU it is the
    /// kernels of [`Pass::solve_kernels`] (`shaders/solve/implicit_euler.wgsl`).
    SolveImplicit,
    /// r = b = h (f0 + h df/dx v0), the preconditioner 1 / diag(A), and each workgroup's
    /// partial sums of b.b and r.z.
    ImplicitRhs,
    /// |b|^2 and r.z from the partial sums; the iteration count and flags reset.
    CgStart,
    /// q = A p, and each workgroup's partial sum of p.q.
    CgApply,
    /// alpha = (r.z) / (p.q), the partial sums reduced in a fixed order.
    CgAlpha,
    /// dv += alpha p, r -= alpha q, z = r / diag(A), and partial sums of r.r and r.z.
    CgUpdate,
    /// beta = (r.z)' / (r.z), the convergence test |r| <= tol |b|, the iteration count.
    CgBeta,
    /// p = z + beta p (p = z and dv = 0 before the first iteration).
    CgDirection,
    /// The step's iteration count into the run's totals; a solve that did not converge stops
    /// the run with its step and residual.
    CgFinish,
    /// One generated kernel for several passes of a stage ([`Fused`]).
    Fused(Fused),
    /// `rk45`: the attempt's error norm (its particles' error sums reduced in a fixed order),
    /// accept or reject, and the next step size (`engine::cpu::rk45`); one workgroup.
    Rk45Control,
    /// `rk45`: keep the accepted attempt (k_1 = k_7; with planes, the collision response) and
    /// check it, or restore the state before a rejected one.
    Rk45Finish {
        resolve: bool,
    },
    /// The whole of CG (cg_start, then every iteration) in one workgroup, for scenes of up to
    /// [`SMALL_SOLVE_PARTICLES`] particles: the same arithmetic and reduction order as the
    /// kernels it replaces, without a dispatch per iteration.
    CgSolveSmall,
}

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
    /// One partial sum per workgroup (vec4), reduced by the single-workgroup passes.
    Partials,
    /// The solve's scalars and the run's iteration totals (`layout::SolveState`).
    Solve,
    /// The particles a fused stage kernel writes while it reads the stage's input from
    /// `particles` (a second particle buffer; the two swap roles kernel by kernel).
    ParticlesOut,
    /// `rk45`'s stage derivatives k_1 .. k_7, seven `State`s per particle, slot-major
    /// (`engine::cpu::rk45::slot`); the last slot's `pad0` holds the particle's error sum.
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
    /// `sph`: each particle's density and pressure (vec2).
    Density,
    /// The GPU grid build's per-slot counters (atomic), table size entries.
    GridCursor,
    /// The indirect dispatch arguments of the CG loop's kernels over the particles
    /// ([`Pass::until_converged`]): their workgroups (x, y, 1) at 0..3 while the solve runs,
    /// zeros once it has converged; the counts kept at 3..6 (u32 each).
    CgArgs,
}

impl Buffer {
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
            Buffer::CgArgs => size_of::<u32>(),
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
            Buffer::GridCells | Buffer::GridIds | Buffer::Density => counts.particles,
            Buffer::GridStarts => {
                crate::engine::cpu::grid::table_size(counts.particles as usize) as u64 + 1
            }
            Buffer::GridCursor => {
                crate::engine::cpu::grid::table_size(counts.particles as usize) as u64
            }
            Buffer::Stages => crate::scene::RK45_STAGES as u64 * counts.particles,
            Buffer::Particles
            | Buffer::ParticlesOut
            | Buffer::Forces
            | Buffer::Base
            | Buffer::Accum
            | Buffer::Cg => counts.particles,
            Buffer::Partials => {
                let (x, y) = dispatch_groups(counts.particles.min(u32::MAX as u64) as u32);
                x as u64 * y as u64
            }
            Buffer::Attractors => counts.attractors,
            Buffer::Planes => counts.planes,
            Buffer::SpringOffsets => counts.particles + 1,
            Buffer::SpringEntries => 2 * counts.springs,
            Buffer::StepIndex => STEPS_PER_SUBMIT as u64,
            Buffer::CgArgs => 6,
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
            Buffer::GridCursor => "grid_cursor",
            Buffer::CgArgs => "cg_args",
        }
    }
}

/// The sizes of a scene that buffer sizes depend on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub particles: u64,
    pub springs: u64,
    pub attractors: u64,
    pub planes: u64,
}

impl Counts {
    pub fn of(scene: &Scene) -> Counts {
        Counts {
            particles: scene.particle_count() as u64,
            springs: scene.springs.len() as u64,
            attractors: scene.attractors.len() as u64,
            planes: scene.planes.len() as u64,
        }
    }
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

impl Pass {
    /// This kernel's memory traffic by a simple count (see [`Traffic`]).
    pub fn traffic(self) -> Traffic {
        let mut t = Traffic::default();
        for b in self.buffers() {
            let per_particle = matches!(
                b,
                Buffer::Particles
                    | Buffer::ParticlesOut
                    | Buffer::Forces
                    | Buffer::Base
                    | Buffer::Accum
                    | Buffer::Cg
                    | Buffer::SpringOffsets
                    | Buffer::Stages
            );
            let access = self.access(b);
            if per_particle {
                let size = b.element_size();
                match access {
                    Access::Read => t.particle_read += size,
                    Access::ReadWrite => {
                        // particles_out and the forces a fused kernel hands on are written
                        // without being read first.
                        if b == Buffer::ParticlesOut
                            || (b == Buffer::Forces
                                && matches!(self, Pass::Fused(_) | Pass::ClearForces))
                        {
                            t.particle_written += size;
                        } else {
                            t.particle_read += size;
                            t.particle_written += size;
                        }
                    }
                    _ => {}
                }
            } else if b == Buffer::SpringEntries {
                // Two CSR entries per spring, and the particle at the other end of each.
                t.spring_read += 2 * (b.element_size() + Buffer::Particles.element_size());
            }
        }
        t
    }

    /// How this pass binds `buffer` (one of `self.buffers()`).
    pub fn access(self, buffer: Buffer) -> Access {
        match (self, buffer) {
            // Read-only storage, not a uniform: Mesa 22's lavapipe inlines uniform values that
            // bound loops (the plane and attractor loops, the CG iterations) and recompiles
            // such a kernel at every dispatch (about 2 ms for a small kernel, 100 ms without a
            // shader cache); storage loads are never inlined. Real GPUs read both from cache.
            (_, Buffer::Params) => Access::Read,
            (_, Buffer::StepIndex) => Access::DynamicUniform,
            (Pass::Fused(f), Buffer::Particles) if f.stage.is_some() && !f.ping_pong() => {
                Access::ReadWrite
            }
            (_, Buffer::ParticlesOut) => Access::ReadWrite,
            (
                Pass::Integrate(_) | Pass::ResolvePlaneCollisions | Pass::Rk45Finish { .. },
                Buffer::Particles,
            ) => Access::ReadWrite,
            (_, Buffer::Particles) => Access::Read,
            (Pass::Integrate(_) | Pass::StoreForces, Buffer::Forces) => Access::Read,
            (Pass::ImplicitRhs, Buffer::Forces) => Access::Read,
            (Pass::Integrate(_), Buffer::Cg) => Access::Read,
            (
                _,
                Buffer::Forces
                | Buffer::Base
                | Buffer::Accum
                | Buffer::Status
                | Buffer::Cg
                | Buffer::Partials
                | Buffer::Solve
                | Buffer::Stages
                | Buffer::Control
                | Buffer::CgArgs,
            ) => Access::ReadWrite,
            (
                Pass::BuildGrid
                | Pass::GridClear
                | Pass::GridCount
                | Pass::GridScan
                | Pass::GridScatter
                | Pass::GridSort,
                Buffer::GridCells | Buffer::GridStarts | Buffer::GridIds | Buffer::GridCursor,
            ) => Access::ReadWrite,
            (Pass::SphDensity, Buffer::Density) => Access::ReadWrite,
            (
                _,
                Buffer::Attractors
                | Buffer::Planes
                | Buffer::SpringOffsets
                | Buffer::SpringEntries
                | Buffer::Interaction
                | Buffer::GridCells
                | Buffer::GridStarts
                | Buffer::GridIds
                | Buffer::Density,
            ) => Access::Read,
            (_, Buffer::GridCursor) => Access::ReadWrite,
        }
    }

    /// Shader file stem, CPU function name and pipeline label suffix.
    pub fn name(self) -> &'static str {
        match self {
            Pass::ClearForces => "clear_forces",
            Pass::AccumulateGravity => "accumulate_gravity",
            Pass::AccumulateAttractors => "accumulate_attractors",
            Pass::AccumulateDrag => "accumulate_drag",
            Pass::AccumulateSprings => "accumulate_springs",
            Pass::AccumulateInteraction => "accumulate_interaction",
            Pass::BuildGrid => "build_grid",
            Pass::SphDensity => "sph_density",
            Pass::GridClear => "grid_clear",
            Pass::GridCount => "grid_count",
            Pass::GridScan => "grid_scan",
            Pass::GridScatter => "grid_scatter",
            Pass::GridSort => "grid_sort",
            Pass::ApplyPlaneContact => "apply_plane_contact",
            Pass::LoadForces => "load_forces",
            Pass::StoreForces => "store_forces",
            Pass::Integrate(_) => "integrate",
            Pass::ResolvePlaneCollisions => "resolve_plane_collisions",
            Pass::CheckFinite => "check_finite",
            Pass::SolveImplicit => "solve_implicit",
            Pass::ImplicitRhs => "implicit_rhs",
            Pass::CgStart => "cg_start",
            Pass::CgApply => "cg_apply",
            Pass::CgAlpha => "cg_alpha",
            Pass::CgUpdate => "cg_update",
            Pass::CgBeta => "cg_beta",
            Pass::CgDirection => "cg_direction",
            Pass::CgFinish => "cg_finish",
            Pass::CgSolveSmall => "cg_solve_small",
            Pass::Fused(_) => "fused",
            Pass::Rk45Control => "rk45_control",
            Pass::Rk45Finish { .. } => "rk45_finish",
        }
    }

    /// The shader file the pass's entry point lives in (its stem): one file per pass, except
    /// the solve's kernels, which share `solve/implicit_euler.wgsl`.
    pub fn shader(self) -> &'static str {
        match self {
            Pass::SolveImplicit
            | Pass::ImplicitRhs
            | Pass::CgStart
            | Pass::CgApply
            | Pass::CgAlpha
            | Pass::CgUpdate
            | Pass::CgBeta
            | Pass::CgDirection
            | Pass::CgFinish
            | Pass::CgSolveSmall => "implicit_euler",
            Pass::LoadForces | Pass::StoreForces => "stored_force",
            Pass::Rk45Control | Pass::Rk45Finish { .. } => "rk45",
            Pass::BuildGrid
            | Pass::GridClear
            | Pass::GridCount
            | Pass::GridScan
            | Pass::GridScatter
            | Pass::GridSort => "build_grid",
            Pass::Fused(_) => "fused",
            other => other.name(),
        }
    }

    /// The kernels `SolveImplicit` runs: the right-hand side (and the first direction),
    /// then CG whole in one workgroup for a small scene; else CG's start, up to
    /// `max_iterations` rounds of CG kernels (dispatched with no workgroups once converged,
    /// [`Pass::until_converged`]); then the bookkeeping.
    pub fn solve_kernels(max_iterations: u32, particles: u32) -> Vec<Pass> {
        if particles <= SMALL_SOLVE_PARTICLES {
            return vec![Pass::ImplicitRhs, Pass::CgSolveSmall, Pass::CgFinish];
        }
        let mut out = vec![Pass::ImplicitRhs, Pass::CgStart];
        for _ in 0..max_iterations {
            out.extend([
                Pass::CgApply,
                Pass::CgAlpha,
                Pass::CgUpdate,
                Pass::CgBeta,
                Pass::CgDirection,
            ]);
        }
        out.push(Pass::CgFinish);
        out
    }

    /// A kernel of the CG loop over the particles: the GPU dispatches it indirectly from
    /// [`Buffer::CgArgs`], which hold no workgroups once the solve has converged (the
    /// one-workgroup kernels of the loop, which write those arguments, return at once).
    pub fn until_converged(self) -> bool {
        matches!(self, Pass::CgApply | Pass::CgUpdate | Pass::CgDirection)
    }

    /// A reduction over the partial sums, run by one workgroup.
    pub fn single_workgroup(self) -> bool {
        matches!(
            self,
            Pass::CgStart
                | Pass::CgAlpha
                | Pass::CgBeta
                | Pass::CgFinish
                | Pass::CgSolveSmall
                | Pass::Rk45Control
                | Pass::GridScan
        )
    }

    /// A dispatch over the grid's hash slots rather than over the particles.
    pub fn over_slots(self) -> bool {
        matches!(self, Pass::GridClear | Pass::GridSort)
    }

    /// The kernels `BuildGrid` runs on the GPU.
    pub fn grid_kernels() -> [Pass; 5] {
        [
            Pass::GridClear,
            Pass::GridCount,
            Pass::GridScan,
            Pass::GridScatter,
            Pass::GridSort,
        ]
    }

    /// The WGSL entry point.
    pub fn entry_point(self) -> String {
        match self {
            Pass::Integrate(stage) => stage.entry_point(),
            Pass::Fused(f) => f.entry_point(),
            other => other.name().to_string(),
        }
    }

    /// Pipeline label, `motes.<entry point>`.
    pub fn label(self) -> String {
        format!("motes.{}", self.entry_point())
    }

    /// The buffers this pass binds, in binding order.
    pub fn buffers(self) -> Vec<Buffer> {
        if let Pass::Fused(f) = self {
            return f.buffers();
        }
        self.fixed_buffers().to_vec()
    }

    fn fixed_buffers(self) -> &'static [Buffer] {
        use Buffer::*;
        match self {
            Pass::Fused(_) => unreachable!("a fused kernel's buffers depend on its terms"),
            Pass::ClearForces => &[Params, Forces],
            Pass::AccumulateGravity | Pass::AccumulateDrag => &[Params, Particles, Forces],
            Pass::AccumulateAttractors => &[Params, Particles, Forces, Attractors],
            Pass::AccumulateSprings => &[Params, Particles, Forces, SpringOffsets, SpringEntries],
            Pass::AccumulateInteraction => &[
                Params,
                Particles,
                Forces,
                Interaction,
                GridCells,
                GridStarts,
                GridIds,
                Density,
            ],
            Pass::BuildGrid => &[
                Params,
                Particles,
                Interaction,
                GridCells,
                GridStarts,
                GridIds,
                GridCursor,
            ],
            Pass::GridClear => &[Interaction, GridCursor],
            Pass::GridCount => &[Params, Particles, Interaction, GridCells, GridCursor],
            Pass::GridScan => &[Params, Interaction, GridStarts, GridCursor],
            Pass::GridScatter => &[
                Params,
                Interaction,
                GridCells,
                GridStarts,
                GridIds,
                GridCursor,
            ],
            Pass::GridSort => &[Interaction, GridStarts, GridIds],
            Pass::SphDensity => &[
                Params,
                Particles,
                Interaction,
                GridCells,
                GridStarts,
                GridIds,
                Density,
            ],
            Pass::ApplyPlaneContact => &[Params, Particles, Forces, Planes],
            Pass::LoadForces | Pass::StoreForces => &[Params, Forces, Base],
            // The passes that write particles read `status` and do nothing once a step has gone
            // non-finite, so the state stays at that step (as the CPU engine's does).
            Pass::Integrate(s) => match (s.integrator, s.index) {
                (Integrator::Euler | Integrator::SymplecticEuler, _) => {
                    &[Params, Particles, Forces, Status]
                }
                (Integrator::Midpoint, _) => &[Params, Particles, Forces, Base, Status],
                (Integrator::Rk4, _) => &[Params, Particles, Forces, Base, Accum, Status],
                (Integrator::Rk45, _) => {
                    &[Params, Particles, Forces, Base, Status, Stages, Control]
                }
                (Integrator::Verlet, 0) => &[Params, Particles, Forces, Status],
                (Integrator::Verlet, _) => &[Params, Particles, Forces, Base, Status],
                (Integrator::ImplicitEuler, _) => &[Params, Particles, Status, Cg],
            },
            Pass::ResolvePlaneCollisions => &[Params, Particles, Planes, Status],
            Pass::CheckFinite => &[Params, Particles, Status, StepIndex],
            Pass::Rk45Control => &[Params, Stages, Control],
            Pass::Rk45Finish { resolve: false } => {
                &[Params, Particles, Base, Status, Stages, Control]
            }
            Pass::Rk45Finish { resolve: true } => {
                &[Params, Particles, Planes, Base, Status, Stages, Control]
            }
            Pass::SolveImplicit => &[],
            Pass::ImplicitRhs => &[
                Params,
                Particles,
                Forces,
                SpringOffsets,
                SpringEntries,
                Cg,
                Partials,
            ],
            Pass::CgStart => &[Params, Partials, Solve, CgArgs],
            Pass::CgApply => &[
                Params,
                Particles,
                SpringOffsets,
                SpringEntries,
                Cg,
                Partials,
                Solve,
            ],
            Pass::CgAlpha => &[Params, Partials, Solve, CgArgs],
            Pass::CgUpdate => &[Params, Cg, Partials, Solve],
            Pass::CgBeta => &[Params, Partials, Solve, CgArgs],
            Pass::CgDirection => &[Params, Cg, Solve],
            Pass::CgFinish => &[Status, StepIndex, Solve],
            Pass::CgSolveSmall => &[
                Params,
                Particles,
                SpringOffsets,
                SpringEntries,
                Cg,
                Partials,
                Solve,
            ],
        }
    }
}

impl fmt::Display for Pass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.entry_point())
    }
}

/// Which kernels the GPU runs for a plan's passes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Kernels {
    /// One generated kernel per integrator stage ([`Fused`]): the default.
    #[default]
    Fused,
    /// One kernel per pass, the plan's passes one by one (`--kernels per_pass`): a second
    /// reference for the fused kernels.
    PerPass,
}

impl Kernels {
    pub fn name(self) -> &'static str {
        match self {
            Kernels::Fused => "fused",
            Kernels::PerPass => "per_pass",
        }
    }
}

/// The passes of one step, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub passes: Vec<Pass>,
    /// Passes run once before the first step and after the state is replaced: verlet's first
    /// force evaluation, stored for its first kick-drift. Empty for the other integrators.
    pub prologue: Vec<Pass>,
    pub particle_count: u32,
    /// Equal sub-steps each step is split into (`[simulation] substeps`, resolved: `auto`
    /// becomes the smallest count the stability advisor finds stable).
    pub substeps: u32,
    /// The CG settings of `implicit_euler`'s solve.
    pub solver: Solver,
    /// `rk45`: `passes` is one attempt, repeated until each output interval is covered.
    pub adaptive: bool,
    /// How the GPU groups the passes into kernels.
    pub kernels: Kernels,
}

impl Plan {
    /// Exactly the work the scene's effects need: a force pass per effect present, repeated
    /// before each integrator stage, then the collision response only when there are planes;
    /// all of it once per sub-step, and the finite check once per step.
    pub fn for_scene(scene: &Scene) -> Plan {
        // Only effects that act: a section present at zero strength (g = 0, drag kd = 0,
        // springs all ks = kd = 0) adds nothing, so it gets no pass and no buffer
        // (`Scene::inert_sections`).
        // The neighbour grid (and sph's densities) of the stage's state, before its forces.
        let mut neighbours = Vec::new();
        if let Some(i) = scene.interaction {
            neighbours.push(Pass::BuildGrid);
            if matches!(i.law, crate::scene::InteractionLaw::Sph { .. }) {
                neighbours.push(Pass::SphDensity);
            }
        }
        let mut forces = vec![Pass::ClearForces];
        // The force terms that add (all but the plane contact, which acts on their sum).
        let mut additive = Vec::new();
        if scene.acting_gravity().is_some() {
            forces.push(Pass::AccumulateGravity);
        }
        if !scene.attractors.is_empty() {
            forces.push(Pass::AccumulateAttractors);
        }
        if scene.acting_drag().is_some() {
            forces.push(Pass::AccumulateDrag);
        }
        if scene.springs_act() {
            forces.push(Pass::AccumulateSprings);
        }
        if scene.interaction.is_some() {
            forces.push(Pass::AccumulateInteraction);
        }
        additive.extend(forces[1..].iter().copied());
        if !scene.planes.is_empty() {
            forces.push(Pass::ApplyPlaneContact);
        }
        let forces: Vec<Pass> = neighbours.iter().chain(&forces).copied().collect();
        let contact: &[Pass] = if scene.planes.is_empty() {
            &[]
        } else {
            &[Pass::ApplyPlaneContact]
        };
        let mut substep = Vec::new();
        let mut prologue = Vec::new();
        let rk45 = |index| {
            Pass::Integrate(Stage {
                integrator: Integrator::Rk45,
                index,
            })
        };
        if scene.integrator == Integrator::Rk45 {
            // One attempt: k_1 from the last accepted attempt (first same as last), or
            // evaluated afresh where the collision response may have moved the particle since;
            // six evaluations; the controller; keeping or undoing the attempt.
            let planes = !scene.planes.is_empty();
            if planes {
                substep.extend_from_slice(&forces);
                substep.push(rk45(8));
            } else {
                substep.push(rk45(0));
                prologue.extend_from_slice(&forces);
                prologue.push(rk45(7));
            }
            for index in 1..crate::scene::RK45_STAGES {
                substep.extend_from_slice(&forces);
                substep.push(rk45(index));
            }
            substep.push(Pass::Rk45Control);
            substep.push(Pass::Rk45Finish { resolve: planes });
        }
        if scene.integrator == Integrator::Verlet {
            // Kick-drift with the stored force (the plane contact acts on it at the current
            // state), then the force at the new state, stored before the contact for the
            // next step, and the closing kick.
            let stage = |index| {
                Pass::Integrate(Stage {
                    integrator: Integrator::Verlet,
                    index,
                })
            };
            substep.push(Pass::LoadForces);
            substep.extend_from_slice(contact);
            substep.push(stage(0));
            substep.extend_from_slice(&neighbours);
            substep.push(Pass::ClearForces);
            substep.extend_from_slice(&additive);
            substep.push(Pass::StoreForces);
            substep.extend_from_slice(contact);
            substep.push(stage(1));
            prologue.extend_from_slice(&neighbours);
            prologue.push(Pass::ClearForces);
            prologue.extend_from_slice(&additive);
            prologue.push(Pass::StoreForces);
        }
        for index in 0..scene.integrator.stages() {
            if matches!(scene.integrator, Integrator::Verlet | Integrator::Rk45) {
                break;
            }
            substep.extend_from_slice(&forces);
            if scene.integrator == Integrator::ImplicitEuler {
                substep.push(Pass::SolveImplicit);
            }
            substep.push(Pass::Integrate(Stage {
                integrator: scene.integrator,
                index,
            }));
        }
        if !scene.planes.is_empty() && scene.integrator != Integrator::Rk45 {
            substep.push(Pass::ResolvePlaneCollisions);
        }
        let substeps = match scene.substeps {
            Substeps::Fixed(n) => n.max(1),
            Substeps::Auto => crate::study::stability::advise(scene).auto_substeps(scene),
        };
        let mut passes = Vec::with_capacity(substep.len() * substeps as usize + 1);
        for _ in 0..substeps {
            passes.extend_from_slice(&substep);
        }
        let adaptive = scene.integrator.adaptive();
        // rk45's finish checks the state it keeps (`rk45_finish`).
        if !adaptive {
            passes.push(Pass::CheckFinite);
        }
        Plan {
            adaptive,
            passes,
            prologue,
            particle_count: scene.particle_count() as u32,
            substeps,
            solver: scene.solver,
            kernels: Kernels::Fused,
        }
    }

    /// The same plan with its passes grouped into `kernels` on the GPU.
    pub fn with_kernels(mut self, kernels: Kernels) -> Plan {
        self.kernels = kernels;
        self
    }

    /// A plan of exactly these passes (for tests and tools; scenes use [`Plan::for_scene`]).
    pub fn with_passes(passes: Vec<Pass>, particle_count: u32) -> Plan {
        Plan {
            passes,
            prologue: Vec::new(),
            adaptive: false,
            particle_count,
            substeps: 1,
            solver: Solver::default(),
            kernels: Kernels::PerPass,
        }
    }

    /// The uniform the passes see: the scene's, with the sub-step as `dt`.
    pub fn params(&self, scene: &Scene) -> crate::layout::Params {
        let mut params = scene.params();
        if self.substeps > 1 {
            params.dt = scene.dt / self.substeps as f32;
            params.rest_speed = scene.rest_speed_for(params.dt);
            params.velocity_lag = scene.integrator.velocity_lag() * params.dt;
        }
        params
    }

    /// The GPU's dispatches of one step. Per pass: the passes, with `SolveImplicit` expanded into
    /// its kernels. Fused: [`Plan::fused_passes`], the solve likewise expanded.
    pub fn dispatches(&self) -> Vec<Pass> {
        self.expand(match self.kernels {
            Kernels::PerPass => self.passes.clone(),
            Kernels::Fused => self.fused_passes(),
        })
    }

    /// The GPU's dispatches of the prologue ([`Plan::prologue`]), grouped as the step's are.
    pub fn prologue_dispatches(&self) -> Vec<Pass> {
        self.expand(match self.kernels {
            Kernels::PerPass => self.prologue.clone(),
            Kernels::Fused => fuse(&self.prologue),
        })
    }

    fn expand(&self, passes: Vec<Pass>) -> Vec<Pass> {
        let mut out = Vec::with_capacity(passes.len());
        for p in passes {
            match p {
                Pass::SolveImplicit => out.extend(Pass::solve_kernels(
                    self.solver.cg_max_iterations,
                    self.particle_count,
                )),
                Pass::BuildGrid => out.extend(Pass::grid_kernels()),
                other => out.push(other),
            }
        }
        out
    }

    /// The step's passes with each stage's passes grouped into one [`Fused`] kernel: its force
    /// terms and its update, the collision response and the finite check joining the stage
    /// that precedes them; `SolveImplicit` stays between its stage's forces and update.
    pub fn fused_passes(&self) -> Vec<Pass> {
        fuse(&self.passes)
    }

    /// The distinct dispatched passes (one pipeline each), in first-use order: the prologue's,
    /// then the step's.
    pub fn distinct_passes(&self) -> Vec<Pass> {
        let mut out: Vec<Pass> = Vec::new();
        for p in self
            .prologue_dispatches()
            .into_iter()
            .chain(self.dispatches())
        {
            if !out.contains(&p) {
                out.push(p);
            }
        }
        out
    }

    /// Every buffer some pass binds.
    pub fn buffers(&self) -> Vec<Buffer> {
        let mut out: Vec<Buffer> = self
            .distinct_passes()
            .iter()
            .flat_map(|p| p.buffers())
            .collect();
        out.sort();
        out.dedup();
        out
    }

    pub fn uses(&self, buffer: Buffer) -> bool {
        self.distinct_passes()
            .iter()
            .any(|p| p.buffers().contains(&buffer))
    }

    /// Workgroups (x, y) of every per-particle dispatch: one thread per particle, split over
    /// y when x would exceed the per-dimension limit.
    pub fn workgroups(&self) -> (u32, u32) {
        dispatch_groups(self.particle_count)
    }

    /// The kernels of one step as listed by `motes plan` (the implicit solve as one entry).
    pub fn listed(&self) -> Vec<Pass> {
        match self.kernels {
            Kernels::PerPass => self.passes.clone(),
            Kernels::Fused => self.fused_passes(),
        }
    }

    /// The memory traffic of one step by a simple count ([`Pass::traffic`]), without the
    /// implicit solve's CG iterations (their number varies; [`Plan::solve_traffic`] gives one).
    pub fn traffic(&self) -> Traffic {
        self.listed()
            .iter()
            .filter(|p| **p != Pass::SolveImplicit)
            .map(|p| p.traffic())
            .fold(Traffic::default(), std::ops::Add::add)
    }

    /// One CG iteration's traffic (`implicit_euler` only).
    pub fn solve_traffic(&self) -> Option<Traffic> {
        self.passes.contains(&Pass::SolveImplicit).then(|| {
            [
                Pass::CgApply,
                Pass::CgAlpha,
                Pass::CgUpdate,
                Pass::CgBeta,
                Pass::CgDirection,
            ]
            .iter()
            .map(|p| p.traffic())
            .fold(Traffic::default(), std::ops::Add::add)
        })
    }

    /// The least a step of this scene must move: every particle's state read and written once,
    /// and every spring read once (one CSR entry, and its CSR row offset per particle).
    pub fn minimum_traffic(&self) -> Traffic {
        let springs = self.uses(Buffer::SpringEntries);
        Traffic {
            particle_read: Buffer::Particles.element_size()
                + if springs {
                    Buffer::SpringOffsets.element_size()
                } else {
                    0
                },
            particle_written: Buffer::Particles.element_size(),
            spring_read: if springs {
                Buffer::SpringEntries.element_size()
            } else {
                0
            },
        }
    }

    /// The most particles a scene like this one (the same springs per particle) could have on
    /// an adapter whose storage bindings hold at most `binding_limit` bytes, and the buffer
    /// that decides it.
    pub fn max_particles(&self, counts: &Counts, binding_limit: u64) -> (u64, Buffer) {
        let mut best = (u64::MAX, Buffer::Particles);
        for b in self.buffers() {
            let per_particle = match b {
                Buffer::SpringEntries if counts.particles > 0 => {
                    (b.element_count(counts) * b.element_size()).div_ceil(counts.particles)
                }
                _ if b.element_count(&Counts {
                    particles: 2,
                    ..*counts
                }) > b.element_count(&Counts {
                    particles: 1,
                    ..*counts
                }) =>
                {
                    // Elements per particle (seven for rk45's stages) times their size.
                    let per = b.element_count(&Counts {
                        particles: 2,
                        ..*counts
                    }) - b.element_count(&Counts {
                        particles: 1,
                        ..*counts
                    });
                    per * b.element_size()
                }
                _ => continue,
            };
            let n = binding_limit / per_particle.max(1);
            if n < best.0 {
                best = (n, b);
            }
        }
        best
    }
}

/// Passes grouped into [`Fused`] kernels: each stage's force terms and update in one, the
/// collision response and the finite check joining the stage that precedes them;
/// `SolveImplicit` stays between its stage's forces and update; forces with no stage after
/// them (verlet's prologue) become one forces kernel.
fn fuse(passes: &[Pass]) -> Vec<Pass> {
    let mut out = Vec::with_capacity(passes.len());
    let mut terms = Terms::default();
    let (mut load, mut store, mut open) = (false, false, false);
    let kernel = |terms, stage, load, store| {
        Pass::Fused(Fused {
            terms,
            stage,
            resolve: false,
            check: false,
            load,
            store,
        })
    };
    for p in passes {
        match *p {
            Pass::ClearForces | Pass::LoadForces => {
                terms = Terms::default();
                load = *p == Pass::LoadForces;
                store = false;
                open = true;
            }
            Pass::StoreForces => store = true,
            Pass::SolveImplicit => {
                out.push(kernel(terms, None, load, store));
                out.push(Pass::SolveImplicit);
                terms = Terms::default();
                (load, store, open) = (false, false, false);
            }
            Pass::Integrate(stage) => {
                out.push(kernel(terms, Some(stage), load, store));
                terms = Terms::default();
                (load, store, open) = (false, false, false);
            }
            Pass::ResolvePlaneCollisions | Pass::CheckFinite => match out.last_mut() {
                Some(Pass::Fused(f)) if f.stage.is_some() => {
                    if *p == Pass::CheckFinite {
                        f.check = true;
                    } else {
                        f.resolve = true;
                    }
                }
                _ => out.push(*p),
            },
            other => match Terms::of(other) {
                Some(t) => terms = terms.with(t),
                None => out.push(other),
            },
        }
    }
    if open {
        out.push(kernel(terms, None, load, store));
    }
    out
}

/// Bytes a kernel moves per particle and per spring, counted from the buffers it binds and
/// their access: a per-particle buffer it reads costs its element once per particle, one it
/// writes once more; a spring gather reads each CSR entry (two per spring) and the particle at
/// its other end. Uniforms, planes, attractors and the status word are the same for every
/// thread and are left out, and so are caches: this is the count a kernel would move with no
/// reuse, which is what a memory-bound step costs on a GPU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Traffic {
    pub particle_read: u64,
    pub particle_written: u64,
    pub spring_read: u64,
}

impl std::ops::Add for Traffic {
    type Output = Traffic;
    fn add(self, other: Traffic) -> Traffic {
        Traffic {
            particle_read: self.particle_read + other.particle_read,
            particle_written: self.particle_written + other.particle_written,
            spring_read: self.spring_read + other.spring_read,
        }
    }
}

impl Traffic {
    /// Bytes for a scene of these sizes.
    pub fn bytes(self, counts: &Counts) -> u64 {
        (self.particle_read + self.particle_written) * counts.particles
            + self.spring_read * counts.springs
    }

    /// Bytes per particle-step, springs spread over the particles.
    pub fn per_particle(self, counts: &Counts) -> f64 {
        self.bytes(counts) as f64 / counts.particles.max(1) as f64
    }
}

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (x, y) = self.workgroups();
        let listed = match self.kernels {
            Kernels::PerPass => self.passes.clone(),
            Kernels::Fused => self.fused_passes(),
        };
        writeln!(
            f,
            "plan: {} passes per {} over {} particles, workgroups {}x{} of {} threads, {}",
            self.passes.len(),
            if self.adaptive {
                "attempt (rk45 repeats attempts until each output interval dt is covered)"
            } else {
                "step"
            },
            self.particle_count,
            x,
            y,
            WORKGROUP_SIZE,
            match self.kernels {
                Kernels::PerPass => "one kernel per pass (--kernels per_pass)".to_string(),
                Kernels::Fused => {
                    let n = listed
                        .iter()
                        .filter(|p| !matches!(p, Pass::SolveImplicit))
                        .count();
                    format!(
                        "run as {n} kernel{} (--kernels fused)",
                        if n == 1 { "" } else { "s" }
                    )
                }
            }
        )?;
        if self.substeps > 1 {
            writeln!(
                f,
                "  each step is {} sub-steps of dt / {}",
                self.substeps, self.substeps
            )?;
        }
        let line = |f: &mut fmt::Formatter<'_>, i: String, p: Pass| {
            let names: Vec<&str> = p.buffers().iter().map(|b| b.name()).collect();
            let (gx, gy) = if p.single_workgroup() { (1, 1) } else { (x, y) };
            let t = p.traffic();
            let traffic = if p == Pass::SolveImplicit {
                String::new()
            } else {
                format!(
                    "  moves {} B/particle{}",
                    t.particle_read + t.particle_written,
                    if t.spring_read > 0 {
                        format!(" + {} B/spring", t.spring_read)
                    } else {
                        String::new()
                    }
                )
            };
            writeln!(
                f,
                "  {:>4} {:<32} workgroups {}x{}  binds {}{}",
                i,
                p.entry_point(),
                gx,
                gy,
                names.join(", "),
                traffic
            )
        };
        for (i, p) in listed.iter().enumerate() {
            if let Pass::Fused(k) = p {
                line(f, format!("{}.", i + 1), *p)?;
                let does: Vec<String> = k.passes().iter().map(|q| q.entry_point()).collect();
                writeln!(
                    f,
                    "         does {}{}",
                    does.join(", "),
                    if k.ping_pong() {
                        " (reads particles, writes particles_out: springs read the stage's input)"
                    } else {
                        " (in place)"
                    }
                )?;
                continue;
            }
            if *p == Pass::SolveImplicit {
                writeln!(
                    f,
                    "  {:>3}. solve_implicit: conjugate gradients, up to {} iterations to |r| <= {:e} |b|:",
                    i + 1,
                    self.solver.cg_max_iterations,
                    self.solver.cg_tolerance
                )?;
                let kernels =
                    Pass::solve_kernels(self.solver.cg_max_iterations, self.particle_count);
                if kernels.contains(&Pass::CgSolveSmall) {
                    for k in kernels {
                        line(f, "-".into(), k)?;
                    }
                } else {
                    for k in [Pass::ImplicitRhs, Pass::CgStart, Pass::CgDirection] {
                        line(f, "-".into(), k)?;
                    }
                    writeln!(f, "       then each iteration:")?;
                    for k in [
                        Pass::CgApply,
                        Pass::CgAlpha,
                        Pass::CgUpdate,
                        Pass::CgBeta,
                        Pass::CgDirection,
                    ] {
                        line(f, "*".into(), k)?;
                    }
                    line(f, "-".into(), Pass::CgFinish)?;
                }
            } else {
                line(f, format!("{}.", i + 1), *p)?;
            }
        }
        if !self.prologue.is_empty() {
            writeln!(
                f,
                "  once before the first step (and whenever the state is replaced), the force the first step starts from:"
            )?;
            for p in self.prologue_dispatches() {
                line(f, "-".into(), p)?;
                if let Pass::Fused(k) = p {
                    let does: Vec<String> = k.passes().iter().map(|q| q.entry_point()).collect();
                    writeln!(f, "         does {}", does.join(", "))?;
                }
            }
        }
        Ok(())
    }
}
