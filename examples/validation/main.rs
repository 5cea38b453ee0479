//! wcsph against water: the Martin and Moyce (1952) dam break (n^2 = 2) in a thin slab, the
//! front at each of the experiment's 15 times, at three resolutions (the convergence table),
//! and the committed figure (the front against the data, and four frames of the finest run).
//!
//! cargo run --release --example validation -- [--engine cpu|gpu] [--across 10,15,20] [--figure DIR]
//!
//! The committed figures: `cargo run --release --example validation -- --figure examples/validation`.
//!
//! Prints, for each resolution, the front Z against the experiment's and the largest |dZ| up to
//! T = 3; with --figure, writes DIR/dam_break.png (the fronts of every resolution against the
//! data) and DIR/dam_break_frames.png (the finest run at T = 0, 1, 2, 3).

use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::plan::{lower, Kernels};
use motes::study::fluid::{fronts, DamBreak, Frame, MARTIN_MOYCE};

// Frames: T = 0, 1, 2, 3 left to right, 0.5 m wide each, blue (0 Pa) to red (rho0 g 2a).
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
        .unwrap_or_else(|| "10,15,20".into())
        .split(',')
        .map(|s| s.parse().expect("--across takes integers"))
        .collect();
    let support: f32 = value("--support").map_or(3.0, |s| s.parse().unwrap());
    let floor: f32 = value("--floor").map_or(0.5, |s| s.parse().unwrap());
    let figure = value("--figure");
    let mut series = Vec::new();
    let mut frames = Vec::new();
    for &n in &across {
        let mut d = DamBreak::new(n);
        d.support = support;
        d.floor_friction = floor;
        if let Some(a) = value("--alpha") {
            d.water.artificial_viscosity = a.parse().unwrap();
        }
        if let Some(a) = value("--delta") {
            d.water.density_diffusion = a.parse().unwrap();
        }
        let scene = d.scene(3.4)?;
        let setup = lower(&scene);
        let mut e: Box<dyn Engine> = if engine == "gpu" {
            let ctx = GpuContext::new()?;
            Box::new(GpuEngine::with_kernels(&ctx, &setup, Kernels::Fused)?)
        } else {
            Box::new(CpuEngine::with_kernels(&setup, Kernels::Fused))
        };
        let start = std::time::Instant::now();
        let last = n == *across.iter().max().unwrap();
        // The frames at T = 0, 1, 2, 3 of the finest run, on the way.
        let wanted: &[f32] = if last && figure.is_some() {
            &[0.0, 1.0, 2.0, 3.0]
        } else {
            &[]
        };
        let (fronts, states) = fronts(e.as_mut(), &d, &MARTIN_MOYCE, wanted)?;
        frames.extend(states);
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
        series.push((n, e.backend(), fronts));
    }
    if let Some(dir) = figure {
        let dir = std::path::Path::new(&dir);
        draw_fronts(&series, &dir.join("dam_break.png"))?;
        draw_frames(
            &frames,
            across.iter().copied().max().unwrap(),
            &dir.join("dam_break_frames.png"),
        )?;
        println!("wrote {}", dir.join("dam_break.png").display());
    }
    Ok(())
}

/// The fronts of each resolution against the experiment's points.
fn draw_fronts(series: &[(u32, String, Vec<f32>)], path: &std::path::Path) -> motes::Result<()> {
    use motes::figure::chart::{footer, Chart, Figure, Series, PALETTE};
    let mut lines = vec![Series::new(
        "Martin & Moyce 1952 (n^2 = 2)",
        [0, 0, 0],
        MARTIN_MOYCE
            .iter()
            .map(|&(t, z)| (t as f64, z as f64))
            .collect(),
    )];
    lines.push(
        Series::new(
            "Ritter (ideal shallow water), Z = 1 + 2T",
            [150, 150, 150],
            (1..=34)
                .map(|k| (k as f64 / 10.0, 1.0 + 2.0 * k as f64 / 10.0))
                .collect(),
        )
        .dashed(),
    );
    for (k, (n, _, f)) in series.iter().enumerate() {
        lines.push(Series::new(
            format!("wcsph, {n} particles across a"),
            PALETTE[(k + 1) % PALETTE.len()],
            MARTIN_MOYCE
                .iter()
                .zip(f)
                .map(|(&(t, _), &z)| (t as f64, z as f64))
                .collect(),
        ));
    }
    Figure {
        title: "Dam break: front Z = x / a against T = t sqrt(2 g / a)".into(),
        footer: footer(&motes::engine::machine_label(&series[0].1)),
        charts: vec![Chart {
            title: "a = 0.1 m, column 2a, 4-spacing slab, no-slip floor".into(),
            x_label: "T".into(),
            y_label: "Z".into(),
            series: lines,
            hline: None,
        }],
    }
    .save(900, 600, path)?;
    Ok(())
}

/// Four frames side by side: each particle's (x, y) as a dot coloured by pressure.
fn draw_frames(frames: &[Frame], across: u32, path: &std::path::Path) -> motes::Result<()> {
    let (w, h) = (480u32, 240u32);
    let mut img =
        image::RgbImage::from_pixel(w * frames.len() as u32, h, image::Rgb([255, 255, 255]));
    let scale = w as f32 / 0.5;
    let pmax = 1000.0 * 9.81 * 0.2;
    let dot = ((scale * 0.1 / across as f32) * 0.5).max(1.0) as i32;
    for (k, (_, ps, d)) in frames.iter().enumerate() {
        for (p, d) in ps.iter().zip(d) {
            let x = k as i32 * w as i32 + (p.position[0] * scale) as i32;
            let y = h as i32 - 1 - (p.position[1] * scale) as i32;
            let s = (d[1] / pmax).clamp(0.0, 1.0);
            let c = image::Rgb([(255.0 * s) as u8, 60, (255.0 * (1.0 - s)) as u8]);
            for dx in -dot..=dot {
                for dy in -dot..=dot {
                    let (px, py) = (x + dx, y + dy);
                    if px >= k as i32 * w as i32
                        && px < (k as i32 + 1) * w as i32
                        && py >= 0
                        && py < h as i32
                    {
                        img.put_pixel(px as u32, py as u32, c);
                    }
                }
            }
        }
        for y in 0..h {
            img.put_pixel(k as u32 * w, y, image::Rgb([0, 0, 0]));
        }
    }
    img.save(path).map_err(|e| motes::Error::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(())
}
