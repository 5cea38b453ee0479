//! `motes accuracy`: what accuracy costs in time, for any scene ([`motes::study::accuracy`]):
//! the sweep on the chosen engines, then `DIR/accuracy.csv`, `DIR/accuracy.md` and
//! `DIR/accuracy.png` (error against time and against force evaluations).

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::{GpuContext, GpuEngine};
use motes::figure::{footer, Chart, Figure, Series, PALETTE};
use motes::plan::{lower, Kernels};
use motes::study::accuracy::{self, Report, Run, Summary, Sweep, TARGETS};
use motes::{Engine, Integrator};

use super::{emit, load, BenchBackend};

/// The command's options, as parsed.
pub struct Options {
    pub scene: PathBuf,
    pub integrators: Option<Vec<String>>,
    pub dt: Option<String>,
    pub points: u32,
    pub tolerances: Option<Vec<f64>>,
    /// Block descent's sweep counts (`none`: no block descent runs).
    pub descent: Option<String>,
    pub backend: BenchBackend,
    pub repeats: u32,
    pub out: PathBuf,
    pub size: (u32, u32),
}

fn bad(option: &str, value: impl std::fmt::Display, allowed: &str) -> motes::Error {
    motes::Error::Option {
        option: option.into(),
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

/// `MIN..MAX` in seconds.
pub fn parse_range(s: &str) -> motes::Result<(f64, f64)> {
    let allowed = "MIN..MAX in seconds with 0 < MIN < MAX, e.g. 1e-4..1e-2";
    let (a, b) = s.split_once("..").ok_or_else(|| bad("--dt", s, allowed))?;
    let parse = |t: &str| t.trim().parse::<f64>().map_err(|_| bad("--dt", s, allowed));
    let (lo, hi) = (parse(a)?, parse(b)?);
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi) {
        return Err(bad("--dt", s, allowed));
    }
    Ok((lo, hi))
}

/// `--descent-iterations`: comma-separated sweep counts, or `none` (their range is
/// [`Sweep::validate`]'s).
pub fn parse_descent(s: &str) -> motes::Result<Vec<u32>> {
    if s.trim() == "none" {
        return Ok(Vec::new());
    }
    s.split(',')
        .map(|t| {
            t.trim().parse::<u32>().map_err(|_| {
                bad(
                    "--descent-iterations",
                    t.trim(),
                    &accuracy::descent_allowed(),
                )
            })
        })
        .collect()
}

/// The sweep the options ask for, validated.
pub fn sweep(scene: &motes::Scene, o: &Options) -> motes::Result<Sweep> {
    let mut sweep = Sweep::default_for(scene);
    if let Some(names) = &o.integrators {
        sweep.integrators = names
            .iter()
            .map(|n| {
                n.trim().parse::<Integrator>().map_err(|_| {
                    let all: Vec<&str> = Integrator::ALL.iter().map(|i| i.name()).collect();
                    bad(
                        "--integrators",
                        n,
                        &format!("a comma-separated list of {}", all.join(", ")),
                    )
                })
            })
            .collect::<motes::Result<_>>()?;
    }
    if let Some(range) = &o.dt {
        sweep.dt = parse_range(range)?;
    }
    if let Some(list) = &o.descent {
        sweep.descent = parse_descent(list)?;
    }
    sweep.points = o.points;
    sweep.repeats = o.repeats;
    if let Some(tols) = &o.tolerances {
        if let Some(t) = tols.iter().find(|t| !(**t > 0.0 && t.is_finite())) {
            return Err(bad("--tolerances", t, "relative tolerances > 0"));
        }
        sweep.tolerances = tols.clone();
    }
    if o.size.0 < 400 || o.size.1 < 200 {
        return Err(bad(
            "--size",
            format!("{}x{}", o.size.0, o.size.1),
            "at least 400x200",
        ));
    }
    sweep.validate()?;
    Ok(sweep)
}

pub fn accuracy(o: &Options) -> Result<()> {
    let scene = load(&o.scene)?;
    let sweep = sweep(&scene, o)?;
    if o.tolerances.is_some() && !sweep.integrators.contains(&Integrator::Rk45) {
        eprintln!("motes: --tolerances apply to rk45, which this sweep does not run");
    }
    if o.descent.is_some()
        && !sweep.descent.is_empty()
        && !sweep.integrators.contains(&Integrator::ImplicitEuler)
    {
        eprintln!(
            "motes: --descent-iterations apply to implicit_euler, which this sweep does not run"
        );
    }
    if sweep.integrators.contains(&Integrator::Rk45) {
        for t in sweep
            .tolerances
            .iter()
            .filter(|t| (**t as f32) < motes::scene::RK45_MIN_RTOL)
        {
            eprintln!(
                "motes: note: tolerance {t:e} raised to {:e}: below it an f32 error estimate is rounding noise and only burns steps",
                motes::scene::RK45_MIN_RTOL
            );
        }
    }
    let end = accuracy::end_time(&scene);
    let steps = sweep.steps(end);
    let backends: Vec<&str> = match o.backend {
        BenchBackend::Cpu => vec!["cpu"],
        BenchBackend::Gpu => vec!["gpu"],
        BenchBackend::Both => vec!["cpu", "gpu"],
    };
    let per_backend: usize = sweep
        .methods()
        .iter()
        .map(|m| {
            if m.integrator.adaptive() {
                sweep.tolerances.len()
            } else {
                steps.len()
            }
        })
        .sum();
    let total = (per_backend * backends.len()) as u64;
    let bar = if std::io::stderr().is_terminal() {
        let bar = indicatif::ProgressBar::with_draw_target(
            Some(total + 1),
            indicatif::ProgressDrawTarget::stderr(),
        );
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "accuracy [{bar:32}] {pos}/{len} runs, {elapsed} elapsed, {eta} left",
        ) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    let smallest = steps.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
    let ref_dt = reference_step(&scene, smallest);
    let (reference, scales) = accuracy::reference(&scene, ref_dt)
        .with_context(|| format!("the f64 reference (rk4 at dt {ref_dt:.3e} s)"))?;
    bar.inc(1);
    let mut runs: Vec<Run> = Vec::new();
    for b in &backends {
        let mut tick = || bar.inc(1);
        if *b == "cpu" {
            let mut make = |s: &motes::Scene| -> motes::Result<Box<CpuEngine>> {
                Ok(Box::new(CpuEngine::with_kernels(&lower(s), Kernels::Fused)))
            };
            let mut time = |e: &mut CpuEngine, n: u64| -> motes::Result<(f64, &'static str)> {
                let start = std::time::Instant::now();
                e.step(n)?;
                Ok((start.elapsed().as_secs_f64(), "wall clock"))
            };
            runs.extend(accuracy::measure(
                &scene, &sweep, "cpu", &reference, &scales, &mut make, &mut time, &mut tick,
            )?);
        } else {
            let ctx = GpuContext::new()?;
            let name = format!("gpu: {}", ctx.describe());
            let mut make = |s: &motes::Scene| -> motes::Result<Box<GpuEngine>> {
                Ok(Box::new(GpuEngine::with_kernels(
                    &ctx,
                    &lower(s),
                    Kernels::Fused,
                )?))
            };
            let mut time = |e: &mut GpuEngine, n: u64| e.timed_steps(n);
            runs.extend(accuracy::measure(
                &scene, &sweep, &name, &reference, &scales, &mut make, &mut time, &mut tick,
            )?);
        }
    }
    bar.finish_and_clear();
    let mut names: Vec<String> = Vec::new();
    for r in &runs {
        if !names.contains(&r.backend) {
            names.push(r.backend.clone());
        }
    }
    let summaries: Vec<Summary> = names
        .iter()
        .flat_map(|b| {
            sweep
                .methods()
                .into_iter()
                .map(|m| accuracy::summarise(b, m, &runs))
                .collect::<Vec<_>>()
        })
        .collect();
    let report = Report {
        scene: o.scene.display().to_string(),
        end_time: end,
        scales,
        reference,
        runs,
        summaries,
    };
    std::fs::create_dir_all(&o.out).map_err(|e| motes::Error::Write {
        path: o.out.clone(),
        reason: e,
    })?;
    write(&o.out.join("accuracy.csv"), &csv(&report))?;
    let md = markdown(&report);
    write(&o.out.join("accuracy.md"), &md)?;
    figure(&report, o.size, &o.out.join("accuracy.png"))?;
    emit(md)?;
    emit(format!(
        "wrote {}/accuracy.csv, accuracy.md and accuracy.png\n",
        o.out.display()
    ))
}

/// The reference's step: 4 times below the sweep's smallest, and within half RK4's stable
/// step where the stability advisor bounds it.
fn reference_step(scene: &motes::Scene, smallest: f64) -> f64 {
    let advice = motes::scene::stability::advise(scene);
    let mut dt = smallest / 4.0;
    if let motes::scene::stability::Limit::Dt(h) = advice.limit(Integrator::Rk4) {
        dt = dt.min(0.5 * h);
    }
    dt
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| {
        motes::Error::Write {
            path: path.to_path_buf(),
            reason: e,
        }
        .into()
    })
}

pub fn csv(r: &Report) -> String {
    let mut s = String::from(
        "backend,integrator,tolerance,dt,steps,substeps,evaluations,rejected,cg_iterations,seconds,time_source,x_rms,x_max,v_rms,v_max,solver,descent_iterations\n",
    );
    for run in &r.runs {
        let e = |f: fn(&accuracy::Errors) -> f64| run.error.as_ref().map_or(f64::NAN, f);
        let _ = writeln!(
            s,
            "{},{},{},{:e},{},{},{},{},{},{:e},{},{:e},{:e},{:e},{:e},{},{}",
            run.backend.replace(',', ";"),
            run.integrator.name(),
            run.tolerance.map_or(String::new(), |t| format!("{t:e}")),
            run.dt,
            run.steps,
            run.substeps,
            run.evaluations,
            run.rejected,
            run.cg_iterations,
            run.seconds,
            run.time_source,
            e(|e| e.x_rms),
            e(|e| e.x_max),
            e(|e| e.v_rms),
            e(|e| e.v_max),
            run.method().solver(),
            run.descent.map_or(String::new(), |n| n.to_string()),
        );
    }
    s
}

fn sci(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.2e}")
    } else {
        "-".into()
    }
}

/// The smallest position RMS error any run reached (infinite when none did).
fn smallest_error(r: &Report) -> f64 {
    r.runs
        .iter()
        .filter_map(|run| run.error.map(|e| e.x_rms))
        .filter(|e| *e > 0.0)
        .fold(f64::INFINITY, f64::min)
}

pub fn markdown(r: &Report) -> String {
    let mut s = String::new();
    let floor = smallest_error(r);
    let _ = writeln!(s, "# Accuracy: {}\n", r.scene);
    let _ = writeln!(
        s,
        "End time T = {:.6} s. Errors at T, relative: positions to L = {:.4e} m ({}), \
         velocities to V = {:.4e} m/s ({}).\n",
        r.end_time, r.scales.length, r.scales.length_from, r.scales.speed, r.scales.speed_from
    );
    let standing = if r.reference.error_bound > 0.0 && floor.is_finite() {
        let ratio = floor / r.reference.error_bound;
        if ratio >= 10.0 {
            format!(
                "{ratio:.1e} times below the smallest error measured ({})",
                sci(floor)
            )
        } else {
            format!(
                "not clearly below the smallest error measured ({}, {ratio:.2} times the \
                 bound): errors near the bound are the reference's as much as the run's, as \
                 where contacts make every method first order in dt",
                sci(floor)
            )
        }
    } else {
        "far below every error measured".to_string()
    };
    let _ = writeln!(
        s,
        "Reference: the same scene on the CPU engine in f64, {} at dt = {:.4e} s ({} steps). \
         Its own position error is at most {} of L (|x(h) - x(2h)|, any order >= 1), \
         {standing}.\n",
        r.reference.integrator.name(),
        r.reference.dt,
        r.reference.steps,
        sci(r.reference.error_bound),
    );
    let _ = writeln!(s, "## Runs\n");
    let _ = writeln!(
        s,
        "| backend | integrator | dt (s) | steps | evaluations | rejected | time (s) | x rms | x max | v rms | v max |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for run in &r.runs {
        let (a, b, c, d) = run.error.map_or(
            ("unstable".to_string(), "-".into(), "-".into(), "-".into()),
            |e| (sci(e.x_rms), sci(e.x_max), sci(e.v_rms), sci(e.v_max)),
        );
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {a} | {b} | {c} | {d} |",
            run.backend,
            match run.tolerance {
                Some(t) => format!("{} (rtol {})", run.integrator.name(), sci(t)),
                None => run.method().name(),
            },
            match run.tolerance {
                Some(_) => format!("{} (mean)", sci(run.dt)),
                None => sci(run.dt),
            },
            run.steps,
            run.evaluations,
            run.rejected,
            sci(run.seconds),
        );
    }
    let sources: Vec<&str> = {
        let mut v: Vec<&str> = r.runs.iter().map(|run| run.time_source).collect();
        v.dedup();
        v
    };
    let _ = writeln!(
        s,
        "\nTimes: the median of the repeats, the stepping alone ({}).\n",
        sources.join("; ")
    );
    let _ = writeln!(s, "## Derived (from the position RMS error)\n");
    let targets: Vec<String> = TARGETS
        .iter()
        .map(|t| format!("to reach {t:.0e}"))
        .collect();
    let _ = writeln!(
        s,
        "| backend | integrator | observed order (dt range) | floor (dt) | {} |",
        targets.join(" | ")
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|");
    for m in &r.summaries {
        let order = m.order.map_or("-".to_string(), |(p, lo, hi)| {
            format!("{p:.2} ({lo:.2e} to {hi:.2e} s)")
        });
        let floor = m
            .floor
            .map_or("-".to_string(), |(e, dt)| format!("{e:.2e} ({dt:.2e} s)"));
        let reach: Vec<String> = m
            .reach
            .iter()
            .map(|x| {
                x.map_or("not reached".to_string(), |(t, n)| {
                    format!("{t:.2e} s, {n} evaluations")
                })
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {order} | {floor} | {} |",
            m.backend,
            m.method.name(),
            reach.join(" | ")
        );
    }
    let _ = writeln!(
        s,
        "\nThe observed order is the least-squares slope over the longest stretch, from the \
         large-dt end, where the error is below 10% and falls with a local slope of at least \
         half the first step's (and at least 0.5); the floor is the smallest error reached; a target's entry is the cheapest run \
         of the sweep that reached it."
    );
    s
}

/// The two-panel figure: error against time and against force evaluations, one line per
/// backend and integrator, the smallest error reached marked dashed.
pub fn figure(r: &Report, size: (u32, u32), path: &Path) -> Result<()> {
    let mut keys: Vec<(String, accuracy::Method)> = Vec::new();
    for run in &r.runs {
        if !keys.contains(&(run.backend.clone(), run.method())) {
            keys.push((run.backend.clone(), run.method()));
        }
    }
    let floor = smallest_error(r);
    let several = keys.iter().any(|k| k.0 != keys[0].0);
    let names: Vec<String> = keys
        .iter()
        .map(|(b, i)| {
            if several {
                format!("{} {}", i.name(), b.split(':').next().unwrap_or(b))
            } else {
                i.name()
            }
        })
        .collect();
    let series = |x: fn(&Run) -> f64| -> Vec<Series> {
        keys.iter()
            .zip(&names)
            .enumerate()
            .map(|(k, ((b, i), name))| {
                Series::new(
                    name.clone(),
                    PALETTE[k % PALETTE.len()],
                    r.runs
                        .iter()
                        .filter(|run| &run.backend == b && run.method() == *i)
                        .filter_map(|run| run.error.map(|e| (x(run), e.x_rms)))
                        .collect(),
                )
            })
            .collect()
    };
    let y_label = "position error at T (RMS, relative to L)";
    let hline = floor
        .is_finite()
        .then(|| (floor, "smallest error reached".to_string()));
    let mut backends: Vec<&str> = Vec::new();
    for (b, _) in &keys {
        if !backends.contains(&b.as_str()) {
            backends.push(b);
        }
    }
    let scene = Path::new(&r.scene)
        .file_name()
        .map_or(r.scene.clone(), |n| n.to_string_lossy().into_owned());
    let fig = Figure {
        title: format!("What accuracy costs: {scene}, to T = {:.4} s", r.end_time),
        footer: footer(
            &backends
                .iter()
                .map(|b| motes::engine::machine_label(b))
                .collect::<Vec<_>>()
                .join("; "),
        ),
        charts: vec![
            Chart {
                title: "error against wall time".into(),
                x_label: "wall time of the run (s)".into(),
                y_label: y_label.into(),
                series: series(|run| run.seconds),
                hline: hline.clone(),
            },
            Chart {
                title: "error against work".into(),
                x_label: "force evaluations".into(),
                y_label: y_label.into(),
                series: series(|run| run.evaluations as f64),
                hline,
            },
        ],
    };
    fig.save(size.0, size.1, path)?;
    Ok(())
}
