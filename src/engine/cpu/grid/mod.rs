//! The neighbour grid of `[interaction]`: a uniform grid of cells a little over the
//! interaction range h wide, hashed into a table of at least 2N slots so that particles
//! anywhere in space work, and the fixed order in which a particle's neighbours are visited.
//! The GPU builds the same table (count, prefix sum, scatter, then each slot sorted by
//! particle id) and visits neighbours in the same order, so the sums of pair forces are the
//! same sums on both engines. [`brute_force`] is the O(n^2) search the grid is tested against.
//!
//! *Why the cells are wider than h.* A particle's cell is floor(x s) per axis, with s a
//! little under 1/h. Two particles closer than h must land in the same or adjacent cells, but
//! x s is rounded: two products 1 apart can round to a difference just over 1 when the
//! coordinates are large. With cells (1 + 1/64) h wide, the rounding would have to reach 1/64
//! of a cell, which f32 only does at 2^17 cells (6.5 km at h = 5 cm) from the origin; by then
//! f32 positions are themselves spaced over 1% of h apart. Multiplication rather than x / h:
//! WGSL's division is only accurate to 2.5 ulp, its multiplication is exact-rounded, so the
//! two engines compute the same cell.

use crate::layout::grid::{cell_scale, table_size, BLOCK_BITS, HASH_PRIMES};

/// The cells visited around a particle's own, in this order: z, then y, then x slowest to
/// fastest, each -1, 0, 1.
pub const NEIGHBOUR_OFFSETS: [[i32; 3]; 27] = {
    let mut out = [[0i32; 3]; 27];
    let mut k = 0;
    while k < 27 {
        out[k] = [
            (k % 3) as i32 - 1,
            ((k / 3) % 3) as i32 - 1,
            (k / 9) as i32 - 1,
        ];
        k += 1;
    }
    out
};

/// The cell of a position: floor(x s) per axis. `as` saturates out-of-range values, as
/// WGSL's f32-to-i32 conversion clamps.
pub fn cell_of(x: [f32; 3], scale: f32) -> [i32; 3] {
    [
        (x[0] * scale).floor() as i32,
        (x[1] * scale).floor() as i32,
        (x[2] * scale).floor() as i32,
    ]
}

/// The slot of a cell in a table of `mask + 1` slots. The cell's block (its coordinates
/// shifted right by [`BLOCK_BITS`], an arithmetic shift, so negative cells floor too) is
/// hashed with the primes; the cell's place in its block (x fastest) is the low nine bits. A
/// block's 512 cells so take 512 consecutive slots, a particle's 27 neighbour cells fall in
/// one to eight blocks (two on average), and particles in slot order are near each other in space: a force pass
/// that walks them in that order finds its neighbours' data in cache (with a plain hash of
/// the cells each of the 27 cells is a random slot, and at 10^6 particles every lookup a
/// miss). Blocks still hash, so a scene of any shape fills the table evenly.
pub fn slot_of(c: [i32; 3], mask: u32) -> u32 {
    let b = [c[0] >> BLOCK_BITS, c[1] >> BLOCK_BITS, c[2] >> BLOCK_BITS];
    let low = (1 << BLOCK_BITS) - 1;
    let local = (c[0] & low) | ((c[1] & low) << BLOCK_BITS) | ((c[2] & low) << (2 * BLOCK_BITS));
    let block = (b[0] as u32).wrapping_mul(HASH_PRIMES[0])
        ^ (b[1] as u32).wrapping_mul(HASH_PRIMES[1])
        ^ (b[2] as u32).wrapping_mul(HASH_PRIMES[2]);
    ((block << (3 * BLOCK_BITS)) | local as u32) & mask
}

/// A built grid: every particle's cell, and the particle ids of each slot, ascending, in
/// `ids[starts[s]..starts[s + 1]]`. `slot_cells[k]` is the cell of particle `ids[k]`, so a
/// walk over a slot reads its cells from consecutive memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    pub scale: f32,
    pub mask: u32,
    pub cells: Vec<[i32; 3]>,
    pub starts: Vec<u32>,
    pub ids: Vec<u32>,
    pub slot_cells: Vec<[i32; 3]>,
}

impl Grid {
    /// Builds the grid of range `h` over `n` particles at `position(i)`: count per slot, an
    /// exclusive prefix sum, and a scatter in ascending id (so each slot is already sorted).
    pub fn build(n: usize, h: f32, position: impl Fn(usize) -> [f32; 3]) -> Grid {
        let scale = cell_scale(h);
        let size = table_size(n);
        let mask = (size - 1) as u32;
        let cells: Vec<[i32; 3]> = (0..n).map(|i| cell_of(position(i), scale)).collect();
        let slots: Vec<u32> = cells.iter().map(|&c| slot_of(c, mask)).collect();
        let mut starts = vec![0u32; size + 1];
        for &s in &slots {
            starts[s as usize + 1] += 1;
        }
        for s in 0..size {
            starts[s + 1] += starts[s];
        }
        let mut cursor = starts.clone();
        let mut ids = vec![0u32; n];
        for (i, &s) in slots.iter().enumerate() {
            ids[cursor[s as usize] as usize] = i as u32;
            cursor[s as usize] += 1;
        }
        let slot_cells = ids.iter().map(|&i| cells[i as usize]).collect();
        Grid {
            scale,
            mask,
            cells,
            starts,
            ids,
            slot_cells,
        }
    }

    /// Calls `f(j)` for every particle j != i in the 27 cells around i's, in the fixed order:
    /// the cells in [`NEIGHBOUR_OFFSETS`] order, each cell's particles by ascending id. A
    /// slot holds every cell that hashes to it, so a particle counts for the cell it is in
    /// only (which also keeps two of the 27 cells that share a slot from visiting it twice).
    /// The caller tests the distance.
    pub fn for_each_candidate(&self, i: usize, mut f: impl FnMut(usize)) {
        self.for_each_candidate_entry(i, |_, j| f(j));
    }

    /// [`Grid::for_each_candidate`], with each candidate's place k in slot order:
    /// `f(k, ids[k])`.
    #[inline(always)]
    pub fn for_each_candidate_entry(&self, i: usize, f: impl FnMut(usize, usize)) {
        self.visit(i, self.cells[i], f);
    }

    /// [`Grid::for_each_candidate_entry`] of the particle at place `k` in slot order (its
    /// cell read from `slot_cells`, next to its neighbours' in memory).
    #[inline(always)]
    pub fn for_each_candidate_at(&self, k: usize, f: impl FnMut(usize, usize)) {
        self.visit(self.ids[k] as usize, self.slot_cells[k], f);
    }

    #[inline(always)]
    fn visit(&self, i: usize, c: [i32; 3], mut f: impl FnMut(usize, usize)) {
        for o in NEIGHBOUR_OFFSETS {
            let cell = [
                c[0].wrapping_add(o[0]),
                c[1].wrapping_add(o[1]),
                c[2].wrapping_add(o[2]),
            ];
            let s = slot_of(cell, self.mask) as usize;
            for k in self.starts[s] as usize..self.starts[s + 1] as usize {
                let j = self.ids[k] as usize;
                if self.slot_cells[k] == cell && j != i {
                    f(k, j);
                }
            }
        }
    }

    /// Every pair (i, j), i < j, closer than `h` (|r|^2 < h^2 in f32), sorted.
    pub fn pairs(&self, h: f32, position: impl Fn(usize) -> [f32; 3]) -> Vec<(u32, u32)> {
        let h2 = h * h;
        let mut out = Vec::new();
        for i in 0..self.cells.len() {
            let xi = position(i);
            self.for_each_candidate(i, |j| {
                if i < j && distance2(xi, position(j)) < h2 {
                    out.push((i as u32, j as u32));
                }
            });
        }
        out.sort_unstable();
        out
    }
}

/// |a - b|^2, in the order both engines compute it.
pub fn distance2(a: [f32; 3], b: [f32; 3]) -> f32 {
    let r = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
}

/// The O(n^2) search: every pair (i, j), i < j, with |r|^2 < h^2, sorted.
pub fn brute_force(n: usize, h: f32, position: impl Fn(usize) -> [f32; 3]) -> Vec<(u32, u32)> {
    let h2 = h * h;
    let mut out = Vec::new();
    for i in 0..n {
        let xi = position(i);
        for j in i + 1..n {
            if distance2(xi, position(j)) < h2 {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::grid::{BLOCK_SLOTS, CELL_MARGIN};

    #[test]
    fn offsets_cover_the_27_cells_once() {
        let mut seen = std::collections::HashSet::new();
        for o in NEIGHBOUR_OFFSETS {
            assert!(o.iter().all(|c| (-1..=1).contains(c)));
            assert!(seen.insert(o));
        }
        assert_eq!(NEIGHBOUR_OFFSETS[0], [-1, -1, -1]);
        assert_eq!(NEIGHBOUR_OFFSETS[1], [0, -1, -1]);
        assert_eq!(NEIGHBOUR_OFFSETS[13], [0, 0, 0]);
    }

    #[test]
    fn table_has_at_least_two_slots_per_particle() {
        for n in [0, 1, 2, 3, 1000, 1024, 1025] {
            let size = table_size(n);
            assert!(
                size >= 2 * n && size >= BLOCK_SLOTS && size.is_power_of_two(),
                "{n}: {size}"
            );
        }
    }

    #[test]
    fn a_block_takes_consecutive_slots_and_every_cell_of_it_its_own() {
        let mask = (table_size(100_000) - 1) as u32;
        let e = 1 << BLOCK_BITS;
        for base in [[0, 0, 0], [-e, 2 * e, -3 * e], [1 << 20, -(1 << 20), e]] {
            let slots: Vec<u32> = (0..BLOCK_SLOTS as i32)
                .map(|k| {
                    slot_of(
                        [
                            base[0] + k % e,
                            base[1] + (k / e) % e,
                            base[2] + k / (e * e),
                        ],
                        mask,
                    )
                })
                .collect();
            for (k, s) in slots.iter().enumerate() {
                assert_eq!(*s, slots[0] + k as u32, "{base:?} {k}");
            }
            assert_eq!(slots[0] % BLOCK_SLOTS as u32, 0);
        }
        // Negative cells floor into their block: -1 is the last cell of block -1.
        assert_eq!(slot_of([-1, 0, 0], mask) % BLOCK_SLOTS as u32, e as u32 - 1);
        assert_eq!(
            slot_of([-1, 0, 0], mask),
            slot_of([-e, 0, 0], mask) + e as u32 - 1
        );
    }

    #[test]
    fn cells_are_wider_than_the_range() {
        for h in [1e-3f32, 0.05, 0.1, 1.0, 37.0] {
            let width = 1.0 / cell_scale(h) as f64;
            assert!(
                width >= h as f64 * (1.0 + CELL_MARGIN) * (1.0 - 1e-7),
                "{h}"
            );
        }
    }
}
