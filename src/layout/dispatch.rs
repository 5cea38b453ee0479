//! Dispatch geometry both engines and the shaders share: workgroup sizes, how a dispatch over
//! the particles folds into two dimensions, llvmpipe's loop budget, and the steps one GPU
//! submission records. The CPU engine mirrors the GPU's reductions with these numbers. The
//! implicit solve's own constants are in [`super::solve`].

/// Threads per workgroup of every compute pass (`@workgroup_size` in the shaders), except the
/// single-workgroup reductions.
pub const WORKGROUP_SIZE: u32 = 64;
/// Threads of the single workgroup that reduces partial sums (`REDUCE_SIZE` in WGSL).
pub const REDUCE_SIZE: u32 = 256;
/// The loop iterations one dispatch of the one-workgroup solve may run per thread, all its
/// loops together: half of llvmpipe's limit. llvmpipe (Mesa's software GPU, on GL and as
/// lavapipe through Vulkan) counts every loop iteration of a shader invocation in one counter
/// (`LP_MAX_TGSI_LOOP_ITERATIONS`, 65,535, "shared between every loop"), and past it ends the
/// loops and skips the rest of the invocation, silently. A whole solve in one dispatch ran
/// into it: W3 (4,096 particles) stopped after 143 of its CG iterations with nothing written,
/// and the run stopped as "did not converge after 0 iterations". So the one-workgroup solve
/// runs as chunks of [`small_solve_chunk`](super::solve::small_solve_chunk) iterations, one dispatch each, its state carried
/// in the solve's scalars; the count is an upper bound, so half the limit leaves room for
/// what it rounds.
pub const LOOP_BUDGET: u32 = 32_768;
/// The fewest particles for which the GPU runs a fused stage kernel with plane contact as a
/// free sweep and a kernel over the particles near a plane (`plan::Kernel::Free`).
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
