//! The passes of a step, which both engines run: each one's name (its shader's file stem and
//! its CPU function), its shader, and the buffers it binds and how. Where the GPU runs a pass
//! as several kernels (the grid build, the implicit solve), those are `plan::Kernel`s.

use std::fmt;

use super::bindings;
use super::buffer::{Access, Buffer};
use super::fusion::{Fused, Stage};
use super::term::{Term, Terms};
use crate::scene::Integrator;

/// A compute pass over all particles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Pass {
    ClearForces,
    /// One force term (a set of one [`Terms`] bit): gravity, attractors, drag, springs, the
    /// pair forces of `[interaction]` from the neighbours on the grid, or the plane contact
    /// (friction, then cancelling the pressing force, for particles touching a plane). Its
    /// name, files and buffers are its row in `plan::TERMS` ([`Term`]).
    Term(Terms),
    /// `[interaction]`: the neighbour grid of the current positions (`engine::cpu::grid`).
    BuildGrid,
    /// `sph`: every particle's density and pressure, before the force pass.
    SphDensity,
    /// `wcsph`: every particle's density rate (the continuity equation with density
    /// diffusion, walls included), at the first grid of a sub-step.
    WcsphRate,
    /// `wcsph`: rho += dt D and the Tait pressure of each particle, after `WcsphRate`.
    WcsphAdvance,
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
    /// kernels of `plan::Kernel::solve` (`shaders/solve/implicit_euler.wgsl`).
    SolveImplicit,
    /// A Newton correction of `implicit_euler`'s CG step at the state the step reached:
    /// (M - h df/dv - h^2 df/dx) delta = h f(x_k, v_k) - M (v_k - v0), with (x0, v0) in `base`,
    /// by the same CG (the kernels of `plan::Kernel::solve` from `newton_rhs`).
    SolveNewton,
    /// `implicit_euler`'s other solver, vertex block descent: the warm start, then
    /// `iterations` Gauss-Seidel sweeps colour by colour, each particle's 3 x 3 Newton step on
    /// the incremental potential, then dv (`engine::cpu::solve::descent`; on the GPU the kernels of
    /// `plan::Kernel::descent`, `shaders/solve/descent_*.wgsl`).
    SolveDescent,
    /// One generated kernel for several passes of a stage ([`Fused`]).
    Fused(Fused),
    /// `rk45`: the attempt's error norm (its particles' error sums reduced in a fixed order),
    /// accept or reject, and the next step size (`engine::cpu::integrators::rk45`); one workgroup.
    Rk45Control,
    /// `rk45`: keep the accepted attempt (k_1 = k_7; with planes, the collision response) and
    /// check it, or restore the state before a rejected one.
    Rk45Finish {
        resolve: bool,
    },
}

impl Pass {
    /// The force term this pass evaluates, if it is one.
    pub fn term(self) -> Option<Terms> {
        match self {
            Pass::Term(t) => Some(t),
            _ => None,
        }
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
            (Pass::Integrate(_), Buffer::Cg) => Access::Read,
            (Pass::SolveNewton, Buffer::Base) => Access::Read,
            (Pass::Integrate(s), Buffer::Base)
                if s.integrator == Integrator::ImplicitEuler && s.index == 2 =>
            {
                Access::Read
            }
            (_, Buffer::Colours | Buffer::MgIndex) => Access::Read,
            (_, Buffer::Mg) => Access::ReadWrite,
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
                Pass::BuildGrid,
                Buffer::GridCells | Buffer::GridStarts | Buffer::GridIds | Buffer::GridCursor,
            ) => Access::ReadWrite,
            (Pass::SphDensity | Pass::WcsphAdvance, Buffer::Density) => Access::ReadWrite,
            (Pass::WcsphRate, Buffer::DensityRate) => Access::ReadWrite,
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
                | Buffer::Density
                | Buffer::DensityRate,
            ) => Access::Read,
            (_, Buffer::GridCursor) => Access::ReadWrite,
            // Written by the gate and cg_finish (`plan::Kernel`), read by the passes.
            (Pass::SolveImplicit | Pass::SolveNewton, Buffer::Halt) => Access::ReadWrite,
            (_, Buffer::Halt) => Access::Read,
            (_, Buffer::Deferred) => Access::ReadWrite,
        }
    }

    /// Shader file stem, CPU function name and pipeline label suffix.
    pub fn name(self) -> &'static str {
        match self {
            Pass::ClearForces => "clear_forces",
            Pass::Term(t) => Term::row(t).name,
            Pass::BuildGrid => "build_grid",
            Pass::SphDensity => "sph_density",
            Pass::WcsphRate => "wcsph_rate",
            Pass::WcsphAdvance => "wcsph_advance",
            Pass::LoadForces => "load_forces",
            Pass::StoreForces => "store_forces",
            Pass::Integrate(_) => "integrate",
            Pass::ResolvePlaneCollisions => "resolve_plane_collisions",
            Pass::CheckFinite => "check_finite",
            Pass::SolveImplicit => "solve_implicit",
            Pass::SolveDescent => "solve_descent",
            Pass::SolveNewton => "solve_newton",
            Pass::Fused(_) => "fused",
            Pass::Rk45Control => "rk45_control",
            Pass::Rk45Finish { .. } => "rk45_finish",
        }
    }

    /// The shader file the pass's functions live in (its stem): one file per pass, except
    /// the stored force's two passes and rk45's, which share theirs.
    pub fn shader(self) -> &'static str {
        match self {
            Pass::SolveImplicit | Pass::SolveNewton => "implicit_euler",
            Pass::SolveDescent => "block_descent",
            Pass::LoadForces | Pass::StoreForces => "stored_force",
            Pass::Rk45Control | Pass::Rk45Finish { .. } => "rk45",
            Pass::Fused(_) => "fused",
            other => other.name(),
        }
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

    /// The buffers this pass binds, in binding order (for the grid build and the solve, every
    /// buffer their GPU kernels bind).
    pub fn buffers(self) -> Vec<Buffer> {
        if let Pass::Fused(f) = self {
            return f.buffers();
        }
        match self {
            Pass::Term(t) => Term::row(t).buffers(),
            // The union of its kernels' rows.
            Pass::BuildGrid => bindings::union(&bindings::GRID, &[]),
            Pass::SolveImplicit => bindings::union(&bindings::SOLVE, &["newton_rhs"]),
            Pass::SolveNewton => bindings::union(&bindings::SOLVE, &["implicit_rhs"]),
            Pass::SolveDescent => bindings::union(&bindings::DESCENT, &[]),
            _ => self.fixed_buffers().to_vec(),
        }
    }

    fn fixed_buffers(self) -> &'static [Buffer] {
        use Buffer::*;
        match self {
            Pass::Fused(_) => unreachable!("a fused kernel's buffers depend on its terms"),
            Pass::ClearForces => &[Params, Forces],
            Pass::Term(_) => unreachable!("a force term's buffers are its row's"),
            Pass::BuildGrid | Pass::SolveImplicit | Pass::SolveNewton | Pass::SolveDescent => {
                unreachable!("a split pass's buffers are its kernels'")
            }
            Pass::SphDensity => &[
                Params,
                Particles,
                Interaction,
                GridCells,
                GridStarts,
                GridIds,
                Density,
            ],
            Pass::WcsphRate => &[
                Params,
                Particles,
                Planes,
                Interaction,
                GridCells,
                GridStarts,
                GridIds,
                Density,
                DensityRate,
            ],
            Pass::WcsphAdvance => &[Params, Interaction, Density, DensityRate],
            Pass::LoadForces | Pass::StoreForces => &[Params, Forces, Base],
            // The passes that write particles read the halt word and do nothing once a step
            // has gone non-finite, so the state stays at that step (as the CPU engine's does).
            Pass::Integrate(s) => match (s.integrator, s.index) {
                (Integrator::Euler | Integrator::SymplecticEuler, _) => {
                    &[Params, Particles, Forces, Halt]
                }
                (Integrator::Midpoint, _) => &[Params, Particles, Forces, Base, Halt],
                (Integrator::Rk4, _) => &[Params, Particles, Forces, Base, Accum, Halt],
                (Integrator::Rk45, _) => &[Params, Particles, Forces, Base, Stages, Control, Halt],
                (Integrator::Verlet, 0) => &[Params, Particles, Forces, Halt],
                (Integrator::Verlet, _) => &[Params, Particles, Forces, Base, Halt],
                (Integrator::ImplicitEuler, 0) => &[Params, Particles, Cg, Halt],
                (Integrator::ImplicitEuler, _) => &[Params, Particles, Base, Cg, Halt],
            },
            Pass::ResolvePlaneCollisions => &[Params, Particles, Planes, Halt],
            Pass::CheckFinite => &[Params, Particles, Status, StepIndex],
            Pass::Rk45Control => &[Params, Stages, Control],
            Pass::Rk45Finish { resolve: false } => {
                &[Params, Particles, Base, Status, Stages, Control, Halt]
            }
            Pass::Rk45Finish { resolve: true } => &[
                Params, Particles, Planes, Base, Status, Stages, Control, Halt,
            ],
        }
    }
}

impl fmt::Display for Pass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.entry_point())
    }
}

/// What a fused kernel does, as passes.
impl Fused {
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
        for t in self.terms.each() {
            if self.store && t == Terms::CONTACT {
                out.push(Pass::StoreForces);
            }
            out.push(Pass::Term(t));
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

    pub(super) fn buffers(self) -> Vec<Buffer> {
        use Buffer::*;
        let mut out = vec![Params, Particles];
        for p in self.passes() {
            for b in p.buffers() {
                if !out.contains(&b) && b != Forces {
                    out.push(b);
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

/// Passes grouped into [`Fused`] kernels: each stage's force terms and update in one, the
/// collision response and the finite check joining the stage that precedes them;
/// `SolveImplicit` (or `SolveDescent`) stays between its stage's forces and update; forces with no stage after
/// them (verlet's prologue) become one forces kernel.
pub(super) fn fuse(passes: &[Pass]) -> Vec<Pass> {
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
            Pass::SolveImplicit | Pass::SolveNewton | Pass::SolveDescent => {
                out.push(kernel(terms, None, load, store));
                out.push(*p);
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
            Pass::Term(t) => terms = terms.with(t),
            other => out.push(other),
        }
    }
    if open {
        out.push(kernel(terms, None, load, store));
    }
    out
}
