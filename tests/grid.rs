//! The neighbour grid finds exactly the pairs the O(n^2) search finds: random clouds at
//! several densities, particles exactly on cell boundaries, tables small enough that most
//! cells share a slot, negative and far-from-origin coordinates, everything in one cell.

use motes::engine::cpu::grid::{brute_force, cell_of, slot_of, Grid};
use motes::layout::grid::{cell_scale, table_size, BLOCK_SLOTS};
use motes::scene::file::SplitMix64;

fn cloud(n: usize, lo: f32, hi: f32, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = SplitMix64(seed);
    (0..n)
        .map(|_| {
            [
                lo + (hi - lo) * rng.next_f32(),
                lo + (hi - lo) * rng.next_f32(),
                lo + (hi - lo) * rng.next_f32(),
            ]
        })
        .collect()
}

/// Grid pairs against brute force, with the pair count reported so a case that finds no
/// pairs at all cannot pass silently.
fn same_pairs(name: &str, x: &[[f32; 3]], h: f32) -> usize {
    let grid = Grid::build(x.len(), h, |i| x[i]);
    let from_grid = grid.pairs(h, |i| x[i]);
    let brute = brute_force(x.len(), h, |i| x[i]);
    assert_eq!(
        from_grid.len(),
        brute.len(),
        "{name}: {} grid pairs against {} brute-force pairs",
        from_grid.len(),
        brute.len()
    );
    assert_eq!(from_grid, brute, "{name}");
    brute.len()
}

#[test]
fn random_clouds_at_several_densities() {
    for (n, side, seed) in [
        (200, 0.2f32, 1),
        (2000, 0.5, 2),
        (5000, 2.0, 3),
        (3000, 0.1, 4),
    ] {
        let x = cloud(n, 0.0, side, seed);
        let pairs = same_pairs(&format!("{n} in {side} m"), &x, 0.05);
        assert!(pairs > n / 10, "{n} in {side}: only {pairs} pairs");
    }
}

#[test]
fn particles_on_cell_boundaries() {
    // A lattice whose spacing is the cell width: every particle sits exactly on a cell
    // boundary in x, y and z, and its axis neighbours are one cell width away (just over h,
    // so not pairs) while a second lattice offset by 0.999 h along x makes pairs across each
    // boundary.
    let h = 0.05f32;
    let w = 1.0 / cell_scale(h);
    let mut x = Vec::new();
    for i in -4..4 {
        for j in -4..4 {
            for k in -4..4 {
                let p = [i as f32 * w, j as f32 * w, k as f32 * w];
                x.push(p);
                x.push([p[0] + 0.999 * h, p[1], p[2]]);
                x.push([p[0], p[1] - 0.5 * h, p[2] + 0.9 * h]);
            }
        }
    }
    let pairs = same_pairs("boundaries", &x, h);
    assert!(pairs >= 512, "{pairs}");
}

#[test]
fn hash_collisions_in_a_small_table() {
    // 40 particles spread over 40 m with h = 0.5: the table is one block of 512 slots for
    // ~10^5 occupied and neighbouring cells, so every block lands on the same slots and most
    // of the 27 cells around a particle share slots with others; pairs come from clusters of
    // 4 placed within h.
    let mut x = Vec::new();
    let mut rng = SplitMix64(7);
    for _ in 0..10 {
        let c = [
            40.0 * rng.next_f32() - 20.0,
            40.0 * rng.next_f32() - 20.0,
            40.0 * rng.next_f32() - 20.0,
        ];
        for _ in 0..4 {
            x.push([
                c[0] + 0.3 * rng.next_f32(),
                c[1] + 0.3 * rng.next_f32(),
                c[2] + 0.3 * rng.next_f32(),
            ]);
        }
    }
    let size = table_size(x.len()) as u32;
    let scale = cell_scale(0.5);
    let slots: std::collections::HashSet<u32> = x
        .iter()
        .map(|&p| slot_of(cell_of(p, scale), size - 1))
        .collect();
    let cells: std::collections::HashSet<[i32; 3]> = x.iter().map(|&p| cell_of(p, scale)).collect();
    let pairs = same_pairs("collisions", &x, 0.5);
    assert!(pairs >= 10, "{pairs}");
    // Every particle's 27 cells land in a 512-slot table: collisions between neighbourhoods
    // are certain; check the table really is that small.
    assert_eq!(size as usize, BLOCK_SLOTS);
    assert!(slots.len() <= cells.len());
    // Two distinct cells in one slot: the grid must still find every pair exactly.
    let mut crowded = x.clone();
    let mask = size - 1;
    let target = slot_of(cell_of(x[0], scale), mask);
    let mut found = 0;
    // Cells a whole number of cells from the first particle's, along x and y.
    for a in -40..40 {
        for b in -40..40 {
            let p = [
                x[0][0] + a as f32 / scale,
                x[0][1] + b as f32 / scale,
                x[0][2],
            ];
            let c = cell_of(p, scale);
            if slot_of(c, mask) == target && c != cell_of(x[0], scale) && found < 64 {
                crowded.push(p);
                crowded.push([p[0] + 0.1, p[1], p[2]]);
                found += 1;
            }
        }
    }
    assert!(found > 0, "no cell shares the first particle's slot");
    same_pairs("colliding cells", &crowded, 0.5);
}

#[test]
fn negative_and_far_from_origin_coordinates() {
    let near = cloud(1500, -0.4, 0.4, 11);
    same_pairs("around the origin, negative included", &near, 0.05);
    for offset in [-1000.0f32, 1000.0, 1e4] {
        let h = if offset.abs() > 5000.0 { 1.0 } else { 0.05 };
        let side = 16.0 * h;
        let x: Vec<[f32; 3]> = cloud(1500, 0.0, side, 12)
            .into_iter()
            .map(|p| [p[0] + offset, p[1] - offset, p[2] + 0.5 * offset])
            .collect();
        let pairs = same_pairs(&format!("offset {offset}"), &x, h);
        assert!(pairs > 100, "{offset}: {pairs}");
    }
}

#[test]
fn every_particle_in_one_cell() {
    let h = 0.05f32;
    let x = cloud(300, 0.001, 0.01, 13);
    let scale = cell_scale(h);
    assert!(x.iter().all(|&p| cell_of(p, scale) == [0, 0, 0]));
    let pairs = same_pairs("one cell", &x, h);
    assert_eq!(pairs, 300 * 299 / 2);
}

#[test]
fn coincident_particles_are_neighbours() {
    let x = vec![[0.1, 0.2, 0.3]; 5];
    assert_eq!(same_pairs("coincident", &x, 0.05), 10);
}

#[test]
fn neighbours_come_in_the_fixed_order() {
    // The 27 cells in offset order, then ascending id within a cell: the order the sums of
    // pair forces use on both engines.
    let h = 0.05f32;
    let x = cloud(2000, 0.0, 0.4, 14);
    let grid = Grid::build(x.len(), h, |i| x[i]);
    let scale = cell_scale(h);
    for i in (0..x.len()).step_by(97) {
        let mut seen = Vec::new();
        grid.for_each_candidate(i, |j| seen.push(j));
        let c = cell_of(x[i], scale);
        let key = |j: usize| {
            let cj = cell_of(x[j], scale);
            let o = [cj[0] - c[0], cj[1] - c[1], cj[2] - c[2]];
            ((o[2] + 1) * 9 + (o[1] + 1) * 3 + (o[0] + 1), j)
        };
        let mut sorted = seen.clone();
        sorted.sort_by_key(|&j| key(j));
        assert_eq!(seen, sorted, "particle {i}");
        assert!(!seen.contains(&i));
    }
}
