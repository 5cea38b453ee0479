//! `motes bench SCENE --particles 1e3,1e4,... --out DIR`: the scene resampled to each
//! particle count (`scene::file::load_resampled`: its `box` and `grid` groups at the same
//! extent, or with `--scale-at density` at the same spacing), each engine asked for timed on
//! it as `motes bench` times one scene, and held against its copy ceiling; written to
//! DIR/scaling.csv and DIR/scaling.png (particle-steps/s and ms/step against N, a line per
//! engine, its copy ceiling dashed beside it).

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::figure::{footer, Chart, Figure, Series, PALETTE};
use motes::plan::lower;
use motes::scene::file::{load_resampled, Resample};

use super::bench::Timed;
use super::{cpu_engine, stability_gate, BenchBackend, KernelsChoice};

/// Timed seconds a point aims for when `--steps` is not given: the step count is this over
/// one warm step's time, within [`MIN_STEPS`]..=[`MAX_STEPS`].
pub const TARGET_SECS: f64 = 1.0;
pub const MIN_STEPS: u64 = 3;
pub const MAX_STEPS: u64 = 100_000;

/// The header of scaling.csv.
pub const HEADER: &str = "scene,target_particles,particles,springs,engine,adapter,steps,seconds,ms_per_step,particle_steps_per_s,model_gb_per_s,copy_gb_per_s,copy_ms_per_step,copy_particle_steps_per_s,fraction_of_copy,error";

/// What `--particles` takes: counts such as `1000`, `1e4` or `2.5e5`, each a whole number in
/// 1..=2^30.
pub fn parse_counts(list: &[String]) -> motes::Result<Vec<u64>> {
    let bad = |v: &str| {
        motes::Error::Option {
        option: "--particles".into(),
        value: v.to_string(),
        allowed: "a comma-separated list of particle counts, each a whole number in 1..=1073741824 (1e3, 25000, 1e6)".into(),
    }
    };
    if list.is_empty() {
        return Err(bad(""));
    }
    list.iter()
        .map(|s| {
            let v: f64 = s.trim().parse().map_err(|_| bad(s))?;
            if !(v.is_finite() && v >= 1.0 && v <= (1u64 << 30) as f64 && v.fract() == 0.0) {
                return Err(bad(s));
            }
            Ok(v as u64)
        })
        .collect()
}

/// One engine at one particle count.
struct Point {
    target: u64,
    particles: usize,
    springs: usize,
    engine: &'static str,
    adapter: String,
    measured: std::result::Result<Measured, String>,
}

struct Measured {
    steps: u64,
    secs: f64,
    model_bytes: f64,
    copy: Option<motes::engine::roofline::Ceiling>,
}

#[allow(clippy::too_many_arguments)]
pub fn scaling(
    path: &Path,
    counts: &[u64],
    out: &Path,
    how: Resample,
    steps: Option<u64>,
    warmup: u64,
    backend: BenchBackend,
    strict: bool,
    kernels: KernelsChoice,
) -> Result<()> {
    let name = path.file_name().map_or(path.display().to_string(), |n| {
        n.to_string_lossy().into_owned()
    });
    // Each count's scene, checked before any timing, so a bad count fails at once.
    let mut scenes = Vec::new();
    for &n in counts {
        let scene = load_resampled(path, n, how).map_err(|e| {
            anyhow::Error::new(e).context(format!("{} at --particles {n}", path.display()))
        })?;
        let setup = lower(&scene).with_kernels(kernels.kernels());
        stability_gate(&scene, &setup, strict)?;
        scenes.push((n, setup));
    }
    std::fs::create_dir_all(out).map_err(|e| motes::Error::Write {
        path: out.to_path_buf(),
        reason: e,
    })?;
    let gpu = if backend != BenchBackend::Cpu {
        Some(GpuContext::new()?)
    } else {
        None
    };
    let mut points = Vec::new();
    for (target, setup) in &scenes {
        let mut engines: Vec<(&'static str, std::result::Result<Timed, String>)> = Vec::new();
        if backend != BenchBackend::Gpu {
            engines.push(("cpu", Ok(Timed::Cpu(Box::new(cpu_engine(setup, kernels))))));
        }
        if let Some(ctx) = &gpu {
            engines.push((
                "gpu",
                GpuEngine::with_kernels(ctx, setup, kernels.kernels())
                    .map(|e| Timed::Gpu(Box::new(e)))
                    .map_err(|e| e.to_string()),
            ));
        }
        let (plan, c) = (&setup.plan, &setup.counts);
        let model_bytes = plan.traffic().bytes(c) as f64;
        for (engine, mut timed) in engines {
            let adapter = match &mut timed {
                Ok(t) => motes::engine::machine_label(&t.engine().backend()),
                Err(_) => gpu
                    .as_ref()
                    .map_or(String::new(), |g| format!("GPU: {}", g.describe())),
            };
            let measured = timed.and_then(|mut t| {
                let m = time_point(&mut t, steps, warmup).map_err(|e| e.to_string())?;
                let ceilings = t.ceilings(setup, plan.traffic(), c, m.0);
                let copy = ceilings.into_iter().next().and_then(|(_, _, c)| c.ok());
                Ok(Measured {
                    steps: m.0,
                    secs: m.1,
                    model_bytes,
                    copy,
                })
            });
            let p = Point {
                target: *target,
                particles: setup.particles.len(),
                springs: c.springs as usize,
                engine,
                adapter,
                measured,
            };
            eprintln!("{}", describe(&p));
            points.push(p);
        }
    }
    let csv = out.join("scaling.csv");
    let mut file = motes::output::AtomicFile::create(&csv)?;
    std::io::Write::write_all(file.writer(), table(&name, &points).as_bytes()).map_err(|e| {
        motes::Error::Write {
            path: csv.clone(),
            reason: e,
        }
    })?;
    file.commit()?;
    let png = out.join("scaling.png");
    figure(&name, how, &points).save(1200, 520, &png)?;
    eprintln!("motes: wrote {} and {}", csv.display(), png.display());
    Ok(())
}

/// Warm-up, then the timed steps: `steps`, or enough for about [`TARGET_SECS`] by a warm
/// step's time (from runs of 1, 4, 16, ... steps until one takes 50 ms). (steps, seconds).
fn time_point(t: &mut Timed, steps: Option<u64>, warmup: u64) -> motes::Result<(u64, f64)> {
    let engine = t.engine();
    engine.step(warmup)?;
    let steps = match steps {
        Some(s) => s.max(1),
        None => {
            // Steps in fours until a run takes 50 ms, for the time of one.
            let mut k = 1;
            let one = loop {
                let start = Instant::now();
                engine.step(k)?;
                let t = start.elapsed().as_secs_f64();
                if t >= 0.05 || k >= MAX_STEPS {
                    break t / k as f64;
                }
                k *= 4;
            };
            ((TARGET_SECS / one.max(1e-9)).ceil() as u64).clamp(MIN_STEPS, MAX_STEPS)
        }
    };
    let start = Instant::now();
    engine.step(steps)?;
    Ok((steps, start.elapsed().as_secs_f64()))
}

fn describe(p: &Point) -> String {
    match &p.measured {
        Ok(m) => format!(
            "  N = {:>9} {:<4} {:>12.4e} particle-steps/s {:>10.4} ms/step ({} steps){}",
            p.particles,
            p.engine,
            p.particles as f64 * m.steps as f64 / m.secs,
            1e3 * m.secs / m.steps as f64,
            m.steps,
            m.copy.map_or(String::new(), |c| format!(
                ", {:.0}% of the copy ceiling",
                100.0 * c.fraction(m.model_bytes, m.secs / m.steps as f64)
            ))
        ),
        Err(e) => format!("  N = {:>9} {:<4} failed: {e}", p.particles, p.engine),
    }
}

/// scaling.csv: [`HEADER`] and a row per engine and count, numbers in shortest round-trip
/// form (so the columns agree with each other to the last digit).
fn table(scene: &str, points: &[Point]) -> String {
    let mut s = format!("{HEADER}\n");
    let q = |t: &str| format!("\"{}\"", t.replace('"', "\"\""));
    for p in points {
        let _ = write!(
            s,
            "{},{},{},{},{},{},",
            q(scene),
            p.target,
            p.particles,
            p.springs,
            p.engine,
            q(&p.adapter)
        );
        match &p.measured {
            Ok(m) => {
                let per = m.secs / m.steps as f64;
                let _ = write!(
                    s,
                    "{},{},{},{},{}",
                    m.steps,
                    m.secs,
                    1e3 * per,
                    p.particles as f64 / per,
                    m.model_bytes / per / 1e9
                );
                match m.copy {
                    Some(c) => {
                        let _ = write!(
                            s,
                            ",{},{},{},{},",
                            c.gbps,
                            1e3 * c.secs_per_step,
                            p.particles as f64 / c.secs_per_step,
                            c.fraction(m.model_bytes, per)
                        );
                    }
                    None => s.push_str(",,,,,"),
                }
            }
            Err(e) => {
                let _ = write!(s, ",,,,,,,,,{}", q(e));
            }
        }
        s.push('\n');
    }
    s
}

/// Two charts: particle-steps/s and ms/step against N, a solid line per engine and its copy
/// ceiling dashed in the same colour.
fn figure(scene: &str, how: Resample, points: &[Point]) -> Figure {
    let mut engines: Vec<(&str, String)> = Vec::new();
    for p in points {
        if !engines.iter().any(|(e, _)| *e == p.engine) {
            engines.push((p.engine, p.adapter.clone()));
        }
    }
    let series = |y: fn(f64, f64) -> f64| -> Vec<Series> {
        let mut out = Vec::new();
        for (k, (engine, _)) in engines.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let ok = || {
                points
                    .iter()
                    .filter(move |p| p.engine == *engine)
                    .filter_map(|p| p.measured.as_ref().ok().map(|m| (p, m)))
            };
            out.push(Series::new(
                format!("{engine} engine"),
                color,
                ok().map(|(p, m)| {
                    (
                        p.particles as f64,
                        y(p.particles as f64, m.secs / m.steps as f64),
                    )
                })
                .collect(),
            ));
            let ceiling: Vec<(f64, f64)> = ok()
                .filter_map(|(p, m)| {
                    m.copy
                        .map(|c| (p.particles as f64, y(p.particles as f64, c.secs_per_step)))
                })
                .collect();
            if !ceiling.is_empty() {
                out.push(Series::new(format!("{engine}: copy ceiling"), color, ceiling).dashed());
            }
        }
        out
    };
    let at = match how {
        Resample::Extent => "resampled at the same extent",
        Resample::Density => "resampled at the same spacing",
    };
    Figure {
        title: format!("Scaling: {scene}, {at}"),
        footer: footer(
            &engines
                .iter()
                .map(|(_, a)| a.clone())
                .collect::<Vec<_>>()
                .join("; "),
        ),
        charts: vec![
            Chart {
                title: "throughput".into(),
                x_label: "particles N".into(),
                y_label: "particle-steps per second".into(),
                series: series(|n, per| n / per),
                hline: None,
            },
            Chart {
                title: "time per step".into(),
                x_label: "particles N".into(),
                y_label: "ms per step".into(),
                series: series(|_, per| 1e3 * per),
                hline: None,
            },
        ],
    }
}
