//! wcsph against water: the Martin and Moyce (1952) dam break (n^2 = 2) in a thin slab, the
//! front at each of the experiment's 15 times, at three resolutions (the convergence table),
//! and the committed figure (the front against the data, and four frames of the finest run).
//!
//! cargo run --release --example validation -- [--engine cpu|gpu] [--across 10,20,40] [--figure DIR]
//!
//! Prints, for each resolution, the front Z against the experiment's and the largest |dZ| up to
//! T = 3; with --figure, writes DIR/dam_break.png (the fronts of every resolution against the
//! data) and DIR/dam_break_frames.png (the finest run at T = 0, 1, 2, 3).

use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::plan::{lower, Kernels};
use motes::study::fluid::{DamBreak, MARTIN_MOYCE};
use motes::Engine;

fn main() -> motes::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let value = |key: &str| {
        args.iter()
            .position(|a| a == key)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let engine = value("--engine").unwrap_or_else(|| "cpu".into());
    let across: Vec<u32> = value("--across")
        .unwrap_or_else(|| "10,20,40".into())
        .split(',')
        .map(|s| s.parse().expect("--across takes integers"))
        .collect();
    let support: f32 = value("--support").map_or(3.0, |s| s.parse().unwrap());
    let floor: f32 = value("--floor").map_or(0.5, |s| s.parse().unwrap());
    for &n in &across {
        let mut d = DamBreak::new(n);
        d.support = support;
        d.floor_friction = floor;
        let scene = d.scene(3.4)?;
        let setup = lower(&scene);
        let mut e: Box<dyn Engine> = if engine == "gpu" {
            let ctx = GpuContext::new()?;
            Box::new(GpuEngine::with_kernels(&ctx, &setup, Kernels::Fused)?)
        } else {
            Box::new(CpuEngine::with_kernels(&setup, Kernels::Fused))
        };
        let start = std::time::Instant::now();
        let fronts = motes::study::fluid::fronts(e.as_mut(), &d)?;
        let mut worst: f32 = 0.0;
        println!(
            "across {n}: {} particles, dt {:.3e} s, {} steps, {:.1} s on {}",
            scene.particle_count(),
            scene.dt,
            scene.steps,
            start.elapsed().as_secs_f64(),
            e.backend()
        );
        for ((t, z), f) in MARTIN_MOYCE.iter().zip(&fronts) {
            println!("  T {t:.2}  Z {z:.2}  motes {f:.3}  dZ {:+.3}", f - z);
            if *t <= 3.0 {
                worst = worst.max((f - z).abs());
            }
        }
        println!("  largest |dZ| up to T = 3: {worst:.3}");
        if args.iter().any(|a| a == "--profile") {
            let ps = e.particles()?;
            let s = d.spacing();
            let mut bins = std::collections::BTreeMap::new();
            for p in &ps {
                let b = (p.position[0] / s).floor() as i32;
                let e = bins.entry(b).or_insert((0, 0.0f32));
                e.0 += 1;
                e.1 = e.1.max(p.position[1] / s);
            }
            for (b, (c, y)) in bins.iter().rev().take(12) {
                println!("    x bin {b}: {c} particles, top {y:.2} spacings");
            }
        }
    }
    Ok(())
}
