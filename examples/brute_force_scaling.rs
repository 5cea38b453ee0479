//! The O(n^2) neighbour search against the grid, timed on the CPU, at the density of
//! `examples/bench/cloud.toml`: `cargo run --release --example brute_force_scaling
//! -- 1000 3000 10000 30000`. Prints N, the pairs found, and both searches' time per particle.

use std::time::Instant;

use motes::engine::cpu::grid::{brute_force, Grid};
use motes::scene::file::SplitMix64;

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("particle counts"))
        .collect();
    let sizes = if sizes.is_empty() {
        vec![1000, 3000, 10_000, 30_000]
    } else {
        sizes
    };
    let h = 0.02f32;
    println!("N,pairs,grid_ns_per_particle,brute_ns_per_particle");
    for n in sizes {
        let side = (n as f64 / 1.8e5).cbrt() as f32;
        let mut rng = SplitMix64(n as u64);
        let x: Vec<[f32; 3]> = (0..n)
            .map(|_| {
                [
                    rng.next_f32() * side,
                    rng.next_f32() * side,
                    rng.next_f32() * side,
                ]
            })
            .collect();
        let t = Instant::now();
        let grid = Grid::build(n, h, |i| x[i]);
        let pairs = grid.pairs(h, |i| x[i]);
        let grid_ns = t.elapsed().as_nanos() as f64 / n as f64;
        let t = Instant::now();
        let brute = brute_force(n, h, |i| x[i]);
        let brute_ns = t.elapsed().as_nanos() as f64 / n as f64;
        assert_eq!(pairs, brute, "the grid and brute force disagree at N = {n}");
        println!("{n},{},{grid_ns:.1},{brute_ns:.1}", pairs.len());
    }
}
