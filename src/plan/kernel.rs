//! The GPU's kernels: what the GPU engine expands a plan into (and `motes plan` lists). A plan pass runs as one
//! kernel (`Kernel::Pass`, per pass or a fused stage), except the two whose work the GPU
//! splits: the neighbour grid's build (`BuildGrid`: five kernels) and `implicit_euler`'s solve
//! (`SolveImplicit`: the right-hand side, CG's kernels, the bookkeeping). The CPU runs each of
//! those two as one pass, so these kernels are the GPU's alone.

use super::bindings;
use super::buffer::{Access, Buffer};
use super::fusion::Fused;
use super::pass::Pass;
use super::term::Terms;
use super::traffic::{self, Traffic};
use super::Plan;
use crate::layout::dispatch::{dispatch_groups, SPLIT_PARTICLES};
use crate::layout::solve::{small_solve_chunk, CG_REPLACE_EVERY, SMALL_SOLVE_PARTICLES};
use crate::scene::Integrator;

/// One GPU kernel: a compute entry point with its bindings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// A plan pass as one kernel.
    Pass(Pass),
    /// `BuildGrid` (`shaders/grid/build_grid.wgsl`): cursors to zero, cells and counts, the
    /// prefix sum, the scatter, each slot sorted by id.
    GridClear,
    GridCount,
    GridScan,
    GridScatter,
    GridSort,
    /// r = b = h (f0 + h df/dx v0), the preconditioner 1 / diag(A), and each workgroup's
    /// partial sums of b.b and r.z.
    ImplicitRhs,
    /// A Newton correction's right-hand side, b = h f(x_k, v_k) - M (v_k - v0), the
    /// preconditioner at x_k, dv = 0, r = b, p = z, and the partial sums as `ImplicitRhs`'s.
    NewtonRhs,
    /// |b|^2 and r.z from the partial sums; the iteration count and flags reset.
    CgStart,
    /// After cg_start: dv = 0, r = b, p = P b where cg_start chose a cold start.
    CgCold,
    /// q = A p, and each workgroup's partial sum of p.q.
    CgApply,
    /// alpha = (r.z) / (p.q), the partial sums reduced in a fixed order.
    CgAlpha,
    /// dv += alpha p, r -= alpha q, z = r / diag(A), and partial sums of r.r and r.z.
    CgUpdate,
    /// Every [`CG_REPLACE_EVERY`] iterations, after the update: the true residual r = b - A dv
    /// and its partial sums of r.r and r.z, in place of the update's.
    CgReplace,
    /// beta = (r.z)' / (r.z), the convergence test |r| <= tol |b|, the stagnation test at a
    /// replacement, the iteration count.
    CgBeta,
    /// p = z + beta p (p = z and dv = 0 before the first iteration).
    CgDirection,
    /// The step's iteration count into the run's totals; a solve that did not converge stops
    /// the run with its step and residual.
    CgFinish,
    /// The one-workgroup solve's start, for scenes of up to [`SMALL_SOLVE_PARTICLES`]
    /// particles: `CgStart` and `CgCold` in one dispatch.
    CgSmallStart,
    /// `chunk` iterations of CG in one workgroup, from the state the last dispatch left in
    /// the solve's scalars (nothing once the solve has stopped): the same arithmetic and
    /// reduction order as the kernels per CG step, with a dispatch per chunk, not five per
    /// iteration. The chunk keeps each dispatch's loops within llvmpipe's limit
    /// (`layout::dispatch::LOOP_BUDGET`).
    CgSmallIterate {
        chunk: u32,
    },
    /// The multigrid's coarse operators at the solve's state, level by level, in one
    /// workgroup (`solve/multigrid.wgsl`'s `mg_build_all`).
    MgBuild,
    /// The multigrid's coarse cycle from the residual, in one workgroup (`mg_cycle`).
    MgCoarse,
    /// The multigrid's fine level: z = S(r) + the aggregate's correction, and each
    /// workgroup's partial sums of r.r and r.z in place of the update's.
    MgPost,
    /// With multigrid, after the first z: r.z from `MgPost`'s partial sums, beta = 0 (the
    /// first direction p = z is `CgDirection`'s).
    CgFirst,
    /// One thread, first in every step: copies `status.step` into the halt word
    /// ([`Buffer::Halt`]) that the step's kernels read, so that every kernel of a step sees
    /// the steps before it flagged (and none of the step's own finite-check flags, which a
    /// later invocation of the same dispatch used to see or not by its timing).
    Gate,
    /// A fused stage kernel with plane contact, first of its three ([`Kernel::splits`]): the
    /// sweep over every particle. A particle that no plane holds at the start of the stage and
    /// that touches none after the update is done here, by the same functions, the contact
    /// force and the response being identities for it; any other is left as it is and its id
    /// appended to the deferred list ([`Buffer::Deferred`]).
    Free(Fused),
    /// One thread: the deferred list's length into the indirect dispatch arguments of
    /// [`Kernel::Deferred`], and the append counter back to zero.
    DeferArgs,
    /// The fused kernel itself over the deferred particles only (dispatched indirectly).
    Deferred(Fused),
    /// Block descent's first guess x = x0 + h (v0 + dv_last) (`solve/descent_start.wgsl`).
    DescentStart,
    /// One colour of a block descent sweep: the `count` particles at `first` of the colour
    /// order (`solve/descent_sweep.wgsl`, with the range compiled in).
    DescentSweep {
        first: u32,
        count: u32,
    },
    /// Block descent's dv = (x - x0) / h - v0 (`solve/descent_finish.wgsl`).
    DescentFinish,
}

impl Kernel {
    /// The kernels a plan pass runs as: the grid's five, the solve's for a scene of
    /// `particles` with at most `max_iterations` CG iterations, or the pass itself.
    pub fn of(pass: Pass, plan: &Plan) -> Vec<Kernel> {
        let particles = plan.particle_count;
        match pass {
            Pass::BuildGrid => Kernel::GRID.to_vec(),
            Pass::SolveImplicit => Kernel::solve(Kernel::ImplicitRhs, plan),
            Pass::SolveNewton => Kernel::solve(Kernel::NewtonRhs, plan),
            Pass::SolveDescent => Kernel::descent(plan.solver.iterations, &plan.colours),
            Pass::Fused(f) if Kernel::splits(f, particles) => {
                vec![Kernel::Free(f), Kernel::DeferArgs, Kernel::Deferred(f)]
            }
            other => vec![Kernel::Pass(other)],
        }
    }

    /// Whether the GPU runs a fused kernel as three ([`Kernel::Free`], [`Kernel::DeferArgs`],
    /// [`Kernel::Deferred`]), so that the contact code runs only for the particles near a
    /// plane: a stage kernel with the plane contact or the response, whose stage function
    /// writes nothing it reads (so a deferred particle's stage can be done again from its
    /// input), and which does not store verlet's force. A GPU without divergent
    /// branches (llvmpipe runs every branch of a SIMD group, taken or not) otherwise pays for
    /// the contact code on every particle; a real one, for every warp that has one particle
    /// near a plane. Only past [`SPLIT_PARTICLES`] particles: below, the two more dispatches
    /// cost more than the contact code they save.
    pub fn splits(f: Fused, particles: u32) -> bool {
        let Some(stage) = f.stage else {
            return false;
        };
        if particles < SPLIT_PARTICLES {
            return false;
        }
        let idempotent = match stage.integrator {
            Integrator::Euler
            | Integrator::SymplecticEuler
            | Integrator::Midpoint
            | Integrator::ImplicitEuler => true,
            // rk4's middle stages add to `accum`; verlet's closing kick corrects `base`.
            Integrator::Rk4 => stage.index == 0 || stage.index == 3,
            Integrator::Verlet => stage.index == 0,
            Integrator::Rk45 => false,
        };
        (f.terms.contains(Terms::CONTACT) || f.resolve) && idempotent && !f.store
    }

    /// The kernels `BuildGrid` runs.
    pub const GRID: [Kernel; 5] = [
        Kernel::GridClear,
        Kernel::GridCount,
        Kernel::GridScan,
        Kernel::GridScatter,
        Kernel::GridSort,
    ];

    /// The multigrid kernels of one CG iteration over many particles (after the update and
    /// the replacement, before `CgBeta`): the coarse cycle, then z and the sums.
    pub const MG_PRECONDITION: [Kernel; 2] = [Kernel::MgCoarse, Kernel::MgPost];

    /// The kernels of one CG iteration over many particles.
    pub const CG_ITERATION: [Kernel; 5] = [
        Kernel::CgApply,
        Kernel::CgAlpha,
        Kernel::CgUpdate,
        Kernel::CgBeta,
        Kernel::CgDirection,
    ];

    /// The kernels `SolveImplicit` (or `SolveNewton`, with its `rhs`) runs: the right-hand
    /// side (and the first direction), then for a small scene CG in one workgroup, its
    /// start and its iterations in chunks ([`Kernel::CgSmallIterate`], each returning at once
    /// after the solve stopped); else CG's start and up to `cg_max_iterations` rounds of CG
    /// kernels (dispatched with no workgroups once converged, [`Kernel::until_converged`]);
    /// then the bookkeeping.
    pub fn solve(rhs: Kernel, plan: &Plan) -> Vec<Kernel> {
        let particles = plan.particle_count;
        let max_iterations = plan.solver.cg_max_iterations.max(1);
        let chunk = small_solve_chunk(
            particles,
            plan.fixed.longest_row,
            plan.fixed.multigrid_trips,
        )
        .min(max_iterations);
        let multigrid = plan.fixed.multigrid();
        let mut out = vec![rhs];
        if multigrid {
            out.push(Kernel::MgBuild);
        }
        if particles <= SMALL_SOLVE_PARTICLES && chunk > 0 {
            out.push(Kernel::CgSmallStart);
            let chunks = max_iterations.div_ceil(chunk) as usize;
            out.extend(std::iter::repeat_n(
                Kernel::CgSmallIterate { chunk },
                chunks,
            ));
            out.push(Kernel::CgFinish);
            return out;
        }
        out.extend([Kernel::CgStart, Kernel::CgCold]);
        if multigrid {
            out.extend(Kernel::MG_PRECONDITION);
            out.extend([Kernel::CgFirst, Kernel::CgDirection]);
        }
        for it in 1..=max_iterations {
            out.extend([Kernel::CgApply, Kernel::CgAlpha, Kernel::CgUpdate]);
            if it.is_multiple_of(CG_REPLACE_EVERY) {
                out.push(Kernel::CgReplace);
            }
            if multigrid {
                out.extend(Kernel::MG_PRECONDITION);
            }
            out.extend([Kernel::CgBeta, Kernel::CgDirection]);
        }
        out.push(Kernel::CgFinish);
        out
    }

    /// The kernels `SolveDescent` runs: the first guess, `iterations` sweeps of one kernel
    /// per colour (`starts` as [`Plan::colours`]), and dv.
    pub fn descent(iterations: u32, starts: &[u32]) -> Vec<Kernel> {
        let mut out = vec![Kernel::DescentStart];
        for _ in 0..iterations {
            out.extend(starts.windows(2).map(|w| Kernel::DescentSweep {
                first: w[0],
                count: w[1] - w[0],
            }));
        }
        out.push(Kernel::DescentFinish);
        out
    }

    /// The entry point's name, and the shader file stem of the pass's functions.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Pass(p) => p.name(),
            Kernel::GridClear => "grid_clear",
            Kernel::GridCount => "grid_count",
            Kernel::GridScan => "grid_scan",
            Kernel::GridScatter => "grid_scatter",
            Kernel::GridSort => "grid_sort",
            Kernel::ImplicitRhs => "implicit_rhs",
            Kernel::NewtonRhs => "newton_rhs",
            Kernel::CgStart => "cg_start",
            Kernel::CgApply => "cg_apply",
            Kernel::CgAlpha => "cg_alpha",
            Kernel::CgUpdate => "cg_update",
            Kernel::CgReplace => "cg_replace",
            Kernel::CgCold => "cg_cold",
            Kernel::DescentStart => "descent_start",
            Kernel::DescentSweep { .. } => "descent_sweep",
            Kernel::DescentFinish => "descent_finish",
            Kernel::CgBeta => "cg_beta",
            Kernel::CgDirection => "cg_direction",
            Kernel::CgFinish => "cg_finish",
            Kernel::CgSmallStart => "cg_small_start",
            Kernel::CgSmallIterate { .. } => "cg_small_iterate",
            Kernel::MgBuild => "mg_build",
            Kernel::MgCoarse => "mg_coarse",
            Kernel::MgPost => "mg_post",
            Kernel::CgFirst => "cg_first",
            Kernel::Gate => "gate",
            Kernel::Free(f) | Kernel::Deferred(f) => Pass::Fused(f).name(),
            Kernel::DeferArgs => "defer_args",
        }
    }

    /// The shader file stem the entry point lives in: the grid's kernels in
    /// `grid/build_grid.wgsl`, the solve's in `solve/implicit_euler.wgsl`.
    pub fn shader(self) -> &'static str {
        match self {
            Kernel::Pass(p) => p.shader(),
            Kernel::Gate => "gate",
            Kernel::Free(f) | Kernel::Deferred(f) => Pass::Fused(f).shader(),
            Kernel::DeferArgs => "defer",
            Kernel::DescentStart | Kernel::DescentSweep { .. } | Kernel::DescentFinish => {
                self.name()
            }
            k if k.is_grid() => "build_grid",
            _ => "implicit_euler",
        }
    }

    pub fn is_grid(self) -> bool {
        Kernel::GRID.contains(&self)
    }

    /// The WGSL entry point.
    pub fn entry_point(self) -> String {
        match self {
            Kernel::Pass(p) => p.entry_point(),
            Kernel::Free(f) => format!("{}_free", f.entry_point()),
            Kernel::Deferred(f) => format!("{}_deferred", f.entry_point()),
            other => other.name().to_string(),
        }
    }

    /// Pipeline label, `motes.<entry point>`.
    pub fn label(self) -> String {
        format!("motes.{}", self.entry_point())
    }

    /// The buffers the kernel binds, in binding order.
    pub fn buffers(self) -> Vec<Buffer> {
        use Buffer::*;
        let fixed: &[Buffer] = match self {
            Kernel::Pass(p) => return p.buffers(),
            Kernel::Free(f) | Kernel::Deferred(f) => {
                let mut out = Pass::Fused(f).buffers();
                out.push(Deferred);
                out.sort();
                return out;
            }
            Kernel::DeferArgs => &[Deferred],
            // The split passes' kernels: their rows in `plan::bindings`.
            split => bindings::of(split.name()),
        };
        fixed.to_vec()
    }

    /// How the kernel binds `buffer` (one of `self.buffers()`): as its pass does, the solve's
    /// right-hand side reading the forces.
    pub fn access(self, buffer: Buffer) -> Access {
        match (self, buffer) {
            (Kernel::Pass(p), b) => p.access(b),
            (Kernel::ImplicitRhs | Kernel::NewtonRhs, Buffer::Forces) => Access::Read,
            (Kernel::NewtonRhs, b) => Pass::SolveNewton.access(b),
            (Kernel::DescentStart | Kernel::DescentSweep { .. } | Kernel::DescentFinish, b) => {
                Pass::SolveDescent.access(b)
            }
            (Kernel::Gate | Kernel::DeferArgs | Kernel::Free(_), Buffer::Deferred) => {
                Access::ReadWrite
            }
            (Kernel::Deferred(_), Buffer::Deferred) => Access::Read,
            (Kernel::Free(f) | Kernel::Deferred(f), b) => Pass::Fused(f).access(b),
            (Kernel::Gate, _) => Access::ReadWrite,
            (k, b) if k.is_grid() => Pass::BuildGrid.access(b),
            (_, b) => Pass::SolveImplicit.access(b),
        }
    }

    /// A reduction or a scan run by one workgroup.
    pub fn single_workgroup(self) -> bool {
        matches!(
            self,
            Kernel::CgStart
                | Kernel::CgAlpha
                | Kernel::CgBeta
                | Kernel::CgFirst
                | Kernel::MgBuild
                | Kernel::MgCoarse
                | Kernel::CgFinish
                | Kernel::CgSmallStart
                | Kernel::CgSmallIterate { .. }
                | Kernel::Pass(Pass::Rk45Control)
                | Kernel::GridScan
                | Kernel::Gate
                | Kernel::DeferArgs
        )
    }

    /// A dispatch over the grid's hash slots rather than over the particles.
    pub fn over_slots(self) -> bool {
        matches!(self, Kernel::GridClear | Kernel::GridSort)
    }

    /// A kernel of the CG loop over the particles: dispatched indirectly from
    /// [`Buffer::CgArgs`], which hold no workgroups once the solve has converged (the
    /// one-workgroup kernels of the loop, which write those arguments, return at once).
    pub fn until_converged(self) -> bool {
        matches!(
            self,
            Kernel::CgApply
                | Kernel::CgUpdate
                | Kernel::CgReplace
                | Kernel::CgDirection
                | Kernel::MgPost
        )
    }

    /// The buffer holding this kernel's indirect dispatch arguments (at offset 0), for one
    /// dispatched indirectly: the CG loop's, and the deferred particles'.
    pub fn indirect(self) -> Option<Buffer> {
        if self.until_converged() {
            Some(Buffer::CgArgs)
        } else if matches!(self, Kernel::Deferred(_)) {
            Some(Buffer::Deferred)
        } else {
            None
        }
    }

    /// This kernel's memory traffic by the plan's simple count ([`Traffic`]).
    pub fn traffic(self) -> Traffic {
        match self {
            Kernel::Pass(p) => p.traffic(),
            Kernel::Free(f) => Pass::Fused(f).traffic(),
            // How many particles are deferred varies step by step; the free sweep's count is
            // the step's.
            Kernel::Deferred(_) | Kernel::DeferArgs => Traffic::default(),
            k => traffic::count(k.buffers().into_iter().map(|b| (b, k.access(b))), false),
        }
    }

    /// Workgroups (x, y) of one dispatch for a plan of `particles` over `slots` hash slots.
    pub fn workgroups(self, particles: u32, slots: u32) -> (u32, u32) {
        if let Kernel::DescentSweep { count, .. } = self {
            dispatch_groups(count)
        } else if self.single_workgroup() {
            (1, 1)
        } else if self.over_slots() {
            dispatch_groups(slots)
        } else {
            dispatch_groups(particles)
        }
    }
}

impl std::fmt::Display for Kernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.entry_point())
    }
}

/// `passes` as the GPU runs them.
fn expand(plan: &Plan, passes: Vec<Pass>) -> Vec<Kernel> {
    passes
        .into_iter()
        .flat_map(|p| Kernel::of(p, plan))
        .collect()
}

/// The GPU's dispatches of one step: the plan's passes, one by one or grouped into fused
/// kernels ([`Plan::listed`]), with the grid build and the solve expanded into theirs.
/// The gate comes first where any of them reads the halt word.
pub fn dispatches(plan: &Plan) -> Vec<Kernel> {
    let kernels = expand(plan, plan.listed());
    let halts = kernels
        .iter()
        .any(|k| k.buffers().contains(&Buffer::Halt) && k.access(Buffer::Halt) == Access::Read);
    if halts {
        std::iter::once(Kernel::Gate).chain(kernels).collect()
    } else {
        kernels
    }
}

/// The GPU's dispatches of the plan's prologue, grouped as the step's are.
pub fn prologue_dispatches(plan: &Plan) -> Vec<Kernel> {
    expand(plan, plan.prologue_listed())
}

/// The distinct kernels (one pipeline each), in first-use order: the prologue's, then the
/// step's.
pub fn distinct(plan: &Plan) -> Vec<Kernel> {
    let mut out: Vec<Kernel> = Vec::new();
    for k in prologue_dispatches(plan)
        .into_iter()
        .chain(dispatches(plan))
    {
        if !out.contains(&k) {
            out.push(k);
        }
    }
    out
}

/// Every buffer the plan's kernels bind, in binding order: what the GPU engine allocates.
/// The plan's own list ([`Plan::buffers`]) less what a kernel variant leaves out (the small
/// solve's one workgroup has no indirect dispatch arguments).
pub fn buffers(plan: &Plan) -> Vec<Buffer> {
    let mut out: Vec<Buffer> = distinct(plan).iter().flat_map(|k| k.buffers()).collect();
    out.sort();
    out.dedup();
    out
}

/// One CG iteration's traffic (`implicit_euler` with more than [`SMALL_SOLVE_PARTICLES`]
/// particles runs it as these kernels; a smaller scene runs the same arithmetic in one).
pub fn solve_traffic(plan: &Plan) -> Option<Traffic> {
    plan.passes.contains(&Pass::SolveImplicit).then(|| {
        Kernel::CG_ITERATION
            .iter()
            .map(|k| k.traffic())
            .fold(Traffic::default(), std::ops::Add::add)
    })
}
