//! `motes run`: step a scene and write its final state or its trajectory, in the format of
//! the extension of `--out` (`motes::output`), through temporary files renamed when complete.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use motes::output::{self, Format, Frame, Sink};
use motes::Engine;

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
    let setup = motes::plan::lower(&scene);
    stability_gate(&scene, &setup, strict)?;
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
                return Err(output::not_a_trajectory(p).into());
            }
        }
    }
    for note in scene.notes() {
        eprintln!("motes: {note}");
    }
    let mut engine = make_engine(&setup, backend, kernels)?;
    let frames = output::frame_count(steps, every);
    // A fluid's frames carry each particle's density and pressure.
    // A fluid (`sph` or `wcsph`): its files hold each particle's density and pressure.
    let fluid = matches!(
        scene.interaction.as_ref().map(|i| i.law.kind()),
        Some("sph" | "wcsph")
    );
    let mut sink = match (out, format) {
        (Some(p), Some(f)) => Some(output::create(
            p,
            f,
            scene.particle_count(),
            frames,
            every.is_some(),
            fluid,
        )?),
        _ => None,
    };
    // dt as written (0.005, not 0.004999999888241291), so that t reads as the user wrote it.
    let dt_decimal: f64 = scene
        .dt
        .to_string()
        .parse()
        .expect("an f32 prints as a valid f64");
    let start = Instant::now();
    match (every, sink.as_mut()) {
        (Some(k), Some(s)) if fluid => {
            // `record`'s callback is handed the particles alone, so a fluid steps to each
            // sample and reads its density and pressure there, as `record_by_steps` does
            // (on the GPU, a readback a sample instead of `record`'s batches).
            write_frame(engine.as_mut(), s.as_mut(), 0, 0.0, fluid)?;
            let mut done = 0;
            while done < steps {
                let n = k.min(steps - done);
                engine.step(n)?;
                done += n;
                write_frame(
                    engine.as_mut(),
                    s.as_mut(),
                    done,
                    done as f64 * dt_decimal,
                    fluid,
                )?;
            }
        }
        (Some(k), Some(s)) => {
            write_frame(engine.as_mut(), s.as_mut(), 0, 0.0, fluid)?;
            engine.record(steps, k, &mut |done, particles| {
                s.frame(Frame {
                    step: done,
                    t: done as f64 * dt_decimal,
                    particles,
                    fluid: None,
                })
            })?;
        }
        _ => engine.step(steps)?,
    }
    let wall = start.elapsed();
    if let (Some(mut s), Some(p)) = (sink, out) {
        let written = Instant::now();
        if every.is_none() {
            let t = steps as f64 * dt_decimal;
            write_frame(engine.as_mut(), s.as_mut(), steps, t, fluid)?;
        }
        s.finish()?;
        let bytes = std::fs::metadata(p).map_or(0, |m| m.len())
            + match format {
                Some(Format::Pvd) => dir_bytes(&p.with_extension("")),
                _ => 0,
            };
        eprintln!(
            "motes: wrote {} ({} frame{}, {:.1} MB){}",
            p.display(),
            frames,
            if frames == 1 { "" } else { "s" },
            bytes as f64 / 1e6,
            if every.is_none() {
                format!(" in {:.3} s", written.elapsed().as_secs_f64())
            } else {
                String::new()
            }
        );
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

/// Hands `sink` the engine's current state as the frame after `step` steps, at `t` seconds,
/// with each particle's density and pressure where the scene is a `fluid`.
fn write_frame(
    engine: &mut dyn Engine,
    sink: &mut dyn Sink,
    step: u64,
    t: f64,
    fluid: bool,
) -> motes::Result<()> {
    let densities = if fluid { engine.fluid()? } else { None };
    engine.with_particles(&mut |particles| {
        sink.frame(Frame {
            step,
            t,
            particles,
            fluid: densities.as_deref(),
        })
    })
}

/// The bytes of the files directly in `dir` (a `.pvd`'s frames).
fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(|e| e.ok()?.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}
