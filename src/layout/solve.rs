//! The implicit solve's constants, which both engines and the shaders share (each has a twin
//! of the same name in `shaders/solve/`): when the solve runs in one workgroup and in chunks
//! of how many iterations, how often CG replaces its residual, the accept cap, and the
//! multigrid smoother's damping and sweeps.

use super::dispatch::{LOOP_BUDGET, REDUCE_SIZE, WORKGROUP_SIZE};

/// The most particles `implicit_euler` solves in one workgroup (`cg_small_start` and
/// `cg_small_iterate`; 256 groups of 64, the size of its shared partial sums).
pub const SMALL_SOLVE_PARTICLES: u32 = 16_384;
/// Iterations between CG's recomputations of the true residual r = b - A dv (residual
/// replacement, `REPLACE_EVERY` in WGSL): the recurrence r -= alpha q drifts from it in f32,
/// and a drifted r can fake convergence. Each replacement is also where the solve checks for
/// stagnation. The GPU dispatches its replacement kernel at these iterations.
pub const CG_REPLACE_EVERY: u32 = 32;
/// The largest relative residual a CG solve that stopped short is ever taken at, and the
/// tolerance a Newton correction is solved to (`ACCEPT_CAP` in WGSL; `engine::cpu::solve`).
pub const ACCEPT_CAP: f32 = 1e-2;
/// The damping of the multigrid preconditioner's block-Jacobi smoother (`MG_OMEGA` in
/// WGSL; `engine::cpu::solve::multigrid`): below 1, so that it damps the highest modes (omega D^-1 A
/// reaches 2 omega), and measured best on W3 among 0.6-1.0.
pub const MG_OMEGA: f32 = 0.8;
/// Jacobi sweeps on the multigrid's coarsest level (`MG_SWEEPS` in WGSL).
pub const MG_SWEEPS: u32 = 32;
/// CG iterations one `cg_small_iterate` dispatch runs for `particles` particles whose longest
/// spring row (`plan::Springs`, both ends of a spring) has `row` entries, so that its loops stay
/// within [`LOOP_BUDGET`] per thread: every trip of every loop and every exit test counted,
/// as the kernel runs them (`shaders/solve/implicit_euler.wgsl`). Each of the chunk's
/// iterations runs two of `small_pass`'s reductions (the product q = A p over the particle's
/// spring row, and the update), the direction over the thread's particles, and at most
/// K / [`CG_REPLACE_EVERY`] + 1 of K iterations a third reduction, the true residual, with
/// its spring rows again; with the multigrid preconditioner, its coarse cycle
/// (`multigrid_trips`, `Hierarchy::cycle_trips`) and a fourth reduction. 0 where not one iteration fits (a spring row of thousands): such a
/// scene runs its solve as one kernel per CG step.
pub fn small_solve_chunk(particles: u32, row: u32, multigrid_trips: u32) -> u32 {
    let groups = particles.max(1).div_ceil(WORKGROUP_SIZE);
    // A halving tree over n values: log2 n strides and the exit test.
    let tree = |n: u32| n.ilog2() + 1;
    // small_pass: four 64-wide groups a round, each round its tree; the groups' sums strided
    // over 256 threads; the 256-wide tree; the rounds' own exit test.
    let rounds = groups.div_ceil(4);
    let reduction = rounds * (1 + tree(WORKGROUP_SIZE))
        + groups.div_ceil(REDUCE_SIZE)
        + 1
        + tree(REDUCE_SIZE)
        + 1;
    // One particle a round, each its spring row and its exit test.
    let springs = rounds * (row + 1);
    let direction = particles.div_ceil(REDUCE_SIZE) + 1;
    // With multigrid: the coarse cycle, and z's own reduction.
    let multigrid = if multigrid_trips > 0 {
        multigrid_trips + reduction + 1
    } else {
        0
    };
    let iteration = 2 * reduction + springs + direction + 1 + multigrid;
    let replacement = reduction + springs;
    LOOP_BUDGET.saturating_sub(replacement) / (iteration + replacement.div_ceil(CG_REPLACE_EVERY))
}
