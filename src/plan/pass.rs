//! The passes of a step: each one's name (its shader's file stem and its CPU function), its
//! shader, the buffers it binds and how, and the GPU kernels one plan entry expands into.

use std::fmt;

use super::SMALL_SOLVE_PARTICLES;
use super::{Access, Buffer, Fused, Stage};
use crate::scene::Integrator;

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

impl Pass {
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

    pub(super) fn fixed_buffers(self) -> &'static [Buffer] {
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
