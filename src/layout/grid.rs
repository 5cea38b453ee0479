//! The neighbour grid's sizes that the scene's parameters, the plan's buffers and both
//! engines share: how wide a cell is for a range h, the hash, and the table's slots
//! (`engine::cpu::grid` for the grid itself and why the cells are wider than h;
//! shaders/grid/grid_cells.wgsl has the same constants).

/// How much wider than the interaction range a cell is (`engine::cpu::grid`'s module doc says why).
pub const CELL_MARGIN: f64 = 1.0 / 64.0;

/// Hash multipliers (Teschner et al., "Optimized Spatial Hashing for Collision Detection of
/// Deformable Objects", 2003), applied to the cell coordinates' bits with wrapping u32
/// arithmetic, as WGSL's u32 arithmetic wraps.
pub const HASH_PRIMES: [u32; 3] = [73_856_093, 19_349_663, 83_492_791];

/// 1 / cell width, for range `h`: the same f32 on both engines (the GPU gets it as a
/// parameter).
pub fn cell_scale(h: f32) -> f32 {
    (1.0 / (h as f64 * (1.0 + CELL_MARGIN))) as f32
}

/// Cells per block edge, as a power of two: a block of 8 x 8 x 8 cells takes 512 consecutive
/// slots (see `engine::cpu::grid::slot_of`; shaders/grid/grid_cells.wgsl has the same constants).
pub const BLOCK_BITS: u32 = 3;

/// Slots per block: 8^3.
pub const BLOCK_SLOTS: usize = 1 << (3 * BLOCK_BITS);

/// Slots in the hash table for `n` particles: the power of two at or above 2n, and at least
/// one block, so a slot is the hash masked.
pub fn table_size(n: usize) -> usize {
    (2 * n).max(BLOCK_SLOTS).next_power_of_two()
}
