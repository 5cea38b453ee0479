//! Dispatch geometry both engines and the shaders share: workgroup sizes, the one-workgroup
//! solve's size, how a dispatch over the particles folds into two dimensions, and the steps
//! one GPU submission records. The CPU engine mirrors the GPU's reductions with these numbers.

/// Threads per workgroup of every compute pass (`@workgroup_size` in the shaders), except the
/// single-workgroup reductions.
pub const WORKGROUP_SIZE: u32 = 64;
/// Threads of the single workgroup that reduces partial sums (`REDUCE_SIZE` in WGSL).
pub const REDUCE_SIZE: u32 = 256;
/// The most particles `implicit_euler` solves in one workgroup (`cg_solve_small`; 256 groups of
/// 64, the size of its shared partial sums).
pub const SMALL_SOLVE_PARTICLES: u32 = 16_384;
/// Iterations between CG's recomputations of the true residual r = b - A dv (residual
/// replacement, `REPLACE_EVERY` in WGSL): the recurrence r -= alpha q drifts from it in f32,
/// and a drifted r can fake convergence. Each replacement is also where the solve checks for
/// stagnation. The GPU dispatches its replacement kernel at these iterations.
pub const CG_REPLACE_EVERY: u32 = 32;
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
