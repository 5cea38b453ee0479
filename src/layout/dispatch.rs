//! Dispatch geometry both engines and the shaders share: workgroup sizes, the one-workgroup
//! solve's size, how a dispatch over the particles folds into two dimensions, and the steps
//! one GPU submission records. The CPU engine mirrors the GPU's reductions with these numbers.

/// Threads per workgroup of every compute pass (`@workgroup_size` in the shaders), except the
/// single-workgroup reductions.
pub const WORKGROUP_SIZE: u32 = 64;
/// Threads of the single workgroup that reduces partial sums (`REDUCE_SIZE` in WGSL).
pub const REDUCE_SIZE: u32 = 256;
/// The most particles `implicit_euler` solves in one workgroup (`cg_small_start` and
/// `cg_small_iterate`; 256 groups of 64, the size of its shared partial sums).
pub const SMALL_SOLVE_PARTICLES: u32 = 16_384;
/// The loop iterations one dispatch of the one-workgroup solve may run per thread, all its
/// loops together: half of llvmpipe's limit. llvmpipe (Mesa's software GPU, on GL and as
/// lavapipe through Vulkan) counts every loop iteration of a shader invocation in one counter
/// (`LP_MAX_TGSI_LOOP_ITERATIONS`, 65,535, "shared between every loop"), and past it ends the
/// loops and skips the rest of the invocation, silently. A whole solve in one dispatch ran
/// into it: W3 (4,096 particles) stopped after 143 of its CG iterations with nothing written,
/// and the run stopped as "did not converge after 0 iterations". So the one-workgroup solve
/// runs as chunks of [`small_solve_chunk`] iterations, one dispatch each, its state carried
/// in the solve's scalars; the count is an upper bound, so half the limit leaves room for
/// what it rounds.
pub const LOOP_BUDGET: u32 = 32_768;
/// Iterations between CG's recomputations of the true residual r = b - A dv (residual
/// replacement, `REPLACE_EVERY` in WGSL): the recurrence r -= alpha q drifts from it in f32,
/// and a drifted r can fake convergence. Each replacement is also where the solve checks for
/// stagnation. The GPU dispatches its replacement kernel at these iterations.
pub const CG_REPLACE_EVERY: u32 = 32;
/// The largest relative residual a CG solve that stopped short is ever taken at, and the
/// tolerance a Newton correction is solved to (`ACCEPT_CAP` in WGSL; `engine::cpu::solve`).
pub const ACCEPT_CAP: f32 = 1e-2;
/// The damping of the multigrid preconditioner's block-Jacobi smoother (`MG_OMEGA` in
/// WGSL; `engine::cpu::multigrid`): below 1, so that it damps the highest modes (omega D^-1 A
/// reaches 2 omega), and measured best on W3 among 0.6-1.0.
pub const MG_OMEGA: f32 = 0.8;
/// Jacobi sweeps on the multigrid's coarsest level (`MG_SWEEPS` in WGSL).
pub const MG_SWEEPS: u32 = 32;
/// The fewest particles for which the GPU runs a fused stage kernel with plane contact as a
/// free sweep and a kernel over the particles near a plane (`engine::gpu::Kernel::Free`).
/// Below it the two more dispatches cost more than the contact code they spare: on
/// llvmpipe a dispatch costs about 27 us and the contact code about 0.09 us a particle
/// (docs/performance.md).
pub const SPLIT_PARTICLES: u32 = 4096;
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

/// CG iterations one `cg_small_iterate` dispatch runs for `particles` particles whose longest
/// spring row (`layout::csr`, both ends of a spring) has `row` entries, so that its loops stay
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
