//! `motes run`: step a scene and write its final state (CSV or `.npy`) or its trajectory
//! (CSV), by the extension of `--out`, through a temporary file renamed when complete.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use motes::output::{self, AtomicFile, Format};

use super::{load, make_engine, stability_gate, BackendChoice, KernelsChoice};

pub fn run(
    path: &Path,
    steps: Option<u64>,
    backend: BackendChoice,
    out: Option<&Path>,
    every: Option<u64>,
    strict: bool,
    kernels: KernelsChoice,
) -> Result<()> {
    let scene = load(path)?;
    stability_gate(&scene, strict)?;
    let steps = steps.unwrap_or(scene.steps);
    let format = out.map(Format::of).transpose()?;
    if let Some(k) = every {
        if k == 0 {
            return Err(motes::Error::Option {
                option: "--every".into(),
                value: "0".into(),
                allowed: "must be >= 1".into(),
            }
            .into());
        }
        if out.is_none() {
            return Err(motes::Error::Option {
                option: "--every".into(),
                value: k.to_string(),
                allowed: "needs --out FILE to write the trajectory to".into(),
            }
            .into());
        }
        if let (Some(p), Some(f)) = (out, format) {
            if !f.trajectory() {
                return Err(motes::Error::Option {
                    option: "--out".into(),
                    value: p.display().to_string(),
                    allowed:
                        "a trajectory (--every) goes to a .csv file; .npy holds the final state"
                            .into(),
                }
                .into());
            }
        }
    }
    for note in scene.notes() {
        eprintln!("motes: {note}");
    }
    let mut engine = make_engine(&scene, backend, kernels)?;
    let mut file = out.map(AtomicFile::create).transpose()?;
    let start = Instant::now();
    match (every, file.as_mut()) {
        (Some(k), Some(f)) => {
            let p = f.target().to_path_buf();
            let w = f.writer();
            let io = |e| motes::Error::Write {
                path: p.clone(),
                reason: e,
            };
            // dt as written (0.005, not 0.004999999888241291), so that t reads as the user wrote it.
            let dt_decimal: f64 = scene
                .dt
                .to_string()
                .parse()
                .expect("an f32 prints as a valid f64");
            writeln!(w, "{}", output::TRAJECTORY_HEADER).map_err(io)?;
            output::write_trajectory_rows(w, 0, 0.0, &engine.particles()?).map_err(io)?;
            engine.record(steps, k, &mut |done, state| {
                let t = done as f64 * dt_decimal;
                output::write_trajectory_rows(w, done, t, state).map_err(io)
            })?;
        }
        _ => engine.step(steps)?,
    }
    let wall = start.elapsed();
    if let Some(mut f) = file {
        let written = Instant::now();
        if every.is_none() {
            let state = engine.particles()?;
            let w = f.writer();
            match format {
                Some(Format::Npy) => output::write_npy_state(w, &state),
                _ => output::write_state(w, &state),
            }
            .and_then(|_| w.flush())
            .map_err(|e| motes::Error::Write {
                path: f.target().to_path_buf(),
                reason: e,
            })?;
        }
        let p = f.target().to_path_buf();
        f.commit()?;
        if every.is_none() {
            eprintln!(
                "motes: wrote {} ({:.1} MB) in {:.3} s",
                p.display(),
                std::fs::metadata(&p).map_or(0.0, |m| m.len() as f64 / 1e6),
                written.elapsed().as_secs_f64()
            );
        }
    }
    eprintln!(
        "motes: {} particles, {} steps, {:.6} s simulated, {:.3} s wall, backend {}",
        scene.particle_count(),
        steps,
        steps as f64 * scene.dt as f64,
        wall.as_secs_f64(),
        engine.backend()
    );
    if let Some(stats) = engine.solve_stats()? {
        match scene.solver.method {
            motes::scene::ImplicitSolver::Cg => eprintln!(
                "motes: implicit solve (cg): {} solves, {:.1} CG iterations on average, {} at most (tolerance {:e})",
                stats.solves,
                stats.mean_iterations(),
                stats.max_iterations,
                scene.solver.cg_tolerance
            ),
            motes::scene::ImplicitSolver::BlockDescent => eprintln!(
                "motes: implicit solve (block_descent): {} solves, {} sweeps each",
                stats.solves, stats.max_iterations
            ),
        }
        if stats.accepted > 0 {
            let worst = if stats.worst_accepted > 0.0 {
                format!(
                    ", the worst at a relative residual of {:.2e}",
                    stats.worst_accepted
                )
            } else {
                String::new()
            };
            eprintln!(
                "motes: warning: {} of {} implicit solves stopped short of cg_tolerance {:e} (stagnated in f32, or at cg_max_iterations) and were taken under the accept bound{worst} (docs/numerics.md, \"The accept bound\")",
                stats.accepted, stats.solves, scene.solver.cg_tolerance
            );
        }
    }
    if let Some(c) = engine.adaptive_stats()? {
        eprintln!(
            "motes: rk45 (rtol {:e}, atol {:e}): {} steps accepted, {} rejected, step {:.3e} s to {:.3e} s",
            scene.tolerance.rtol, scene.tolerance.atol, c.accepted, c.rejected, c.h_min, c.h_max
        );
    }
    Ok(())
}
