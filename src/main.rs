//! The `motes` command line: run, check (and, as they land, plan, parity, bench, render).

use std::fmt::Write as _;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};

use motes::cpu::CpuEngine;
use motes::gpu::{GpuContext, GpuEngine};
use motes::plan::Counts;
use motes::render::{self, Camera, ColorMode, RenderOptions};
use motes::{output, scene_file, Engine, Plan, Scene};

#[derive(Parser)]
#[command(name = "motes", version, about = "A headless GPU particle-dynamics engine with a CPU reference", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BackendChoice {
    /// The GPU when an adapter is available and the scene fits, else the CPU (said on stderr).
    Auto,
    /// The CPU reference engine.
    Cpu,
    /// The GPU engine; an error when no adapter is available.
    Gpu,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and optionally write its final state or trajectory as CSV.
    Run {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Steps to run [default: the scene's simulation.steps].
        #[arg(long)]
        steps: Option<u64>,
        /// Which engine runs the scene.
        #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
        /// Write CSV here: the final state (id,x,y,z,vx,vy,vz), or with --every the trajectory.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the trajectory every K steps and at the end (step,t,id,x,y,z,vx,vy,vz); needs --out.
        #[arg(long, value_name = "K")]
        every: Option<u64>,
    },
    /// Validate a scene and print what it contains.
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
    },
    /// Print the plan: each pass of one step, its workgroups and the buffers it binds.
    Plan {
        /// Scene file (TOML).
        scene: PathBuf,
    },
    /// Compare the GPU engine with the CPU reference in lockstep; non-zero exit on disagreement.
    Parity {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Lockstep steps to compare (also the free-running drift length).
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Run the CPU alone this many steps first, to compare mid-run (contacts, friction).
        #[arg(long, default_value_t = 0)]
        from: u64,
    },
    /// Time the stepping alone (no pipeline creation, upload or readback) in particle-steps/s.
    Bench {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Timed steps [default: the scene's simulation.steps].
        #[arg(long)]
        steps: Option<u64>,
        /// Untimed steps first (shader compilation, caches).
        #[arg(long, default_value_t = 10)]
        warmup: u64,
        /// Which engines to time.
        #[arg(long, value_enum, default_value_t = BenchBackend::Both)]
        backend: BenchBackend,
    },
    /// Render the running scene to PNG frames DIR/frame_0000.png, ... (headless).
    Render {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Directory for the frames (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Frames to write; frame 0 is the initial state.
        #[arg(long, default_value_t = render::DEFAULT_FRAMES)]
        frames: u32,
        /// Steps between frames [default: the scene's simulation.steps spread over the frames].
        #[arg(long, value_name = "K")]
        steps_per_frame: Option<u64>,
        /// Image size [default: 1280x720].
        #[arg(long, value_name = "WxH", value_parser = size_arg)]
        size: Option<(u32, u32)>,
        /// Camera as "eye=x,y,z;target=x,y,z[;up=x,y,z][;fov=degrees]" [default: a three-quarter
        /// view from above framing the scene's motion].
        #[arg(long, value_parser = camera_arg)]
        camera: Option<Camera>,
        /// What particle colour shows.
        #[arg(long, value_enum, default_value_t = ColorMode::Speed)]
        color: ColorMode,
        /// Top of the colour map: m/s for speed, metres for height [default: from a preview run].
        #[arg(long)]
        color_max: Option<f32>,
        /// Particle disc diameter in pixels [default: from the particle count and image size].
        #[arg(long, value_name = "P")]
        point_size: Option<f32>,
        /// Also write DIR/sheet.png, a contact sheet of a few frames.
        #[arg(long)]
        sheet: bool,
        /// Which engine runs and draws the scene (cpu: the CPU splatter).
        #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
    },
    /// Lay a few frames of DIR side by side into DIR/sheet.png.
    Sheet {
        /// A directory of frame_NNNN.png files from `motes render`.
        dir: PathBuf,
    },
}

/// `--size WxH`.
fn size_arg(s: &str) -> motes::Result<(u32, u32)> {
    render::parse_size(s)
}

/// `--camera "eye=x,y,z;target=x,y,z[;up=x,y,z][;fov=degrees]"`.
fn camera_arg(s: &str) -> motes::Result<Camera> {
    s.parse()
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BenchBackend {
    Cpu,
    Gpu,
    Both,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            scene,
            steps,
            backend,
            out,
            every,
        } => run(&scene, steps, backend, out.as_deref(), every),
        Command::Check { scene } => check(&scene),
        Command::Plan { scene } => plan(&scene),
        Command::Parity { scene, steps, from } => parity(&scene, from, steps),
        Command::Bench {
            scene,
            steps,
            warmup,
            backend,
        } => bench(&scene, steps, warmup, backend),
        Command::Render {
            scene,
            out,
            frames,
            steps_per_frame,
            size,
            camera,
            color,
            color_max,
            point_size,
            sheet,
            backend,
        } => {
            let defaults = RenderOptions::default();
            let (width, height) = size.unwrap_or((defaults.width, defaults.height));
            let opts = RenderOptions {
                frames,
                steps_per_frame,
                width,
                height,
                camera,
                color,
                color_max,
                point_size,
                sheet,
                ..defaults
            };
            render_frames(&scene, &out, &opts, backend)
        }
        Command::Sheet { dir } => {
            let sheet = render::sheet_from_dir(&dir)?;
            eprintln!("motes: wrote {}", sheet.display());
            Ok(())
        }
    }
}

/// Writes results to stdout; a closed pipe (`motes plan x | head`) is not an error.
fn emit(text: String) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

fn load(path: &Path) -> Result<Scene> {
    scene_file::load(path).map_err(|e| match e {
        // These two already name the file.
        motes::Error::Read { .. } | motes::Error::Syntax { .. } => e.into(),
        e => anyhow::Error::new(e).context(path.display().to_string()),
    })
}

fn gpu_engine(scene: &Scene) -> motes::Result<GpuEngine> {
    GpuEngine::new(&GpuContext::new()?, scene)
}

fn make_engine(scene: &Scene, backend: BackendChoice) -> Result<Box<dyn Engine>> {
    match backend {
        BackendChoice::Cpu => Ok(Box::new(CpuEngine::new(scene))),
        BackendChoice::Gpu => Ok(Box::new(gpu_engine(scene)?)),
        BackendChoice::Auto => match gpu_engine(scene) {
            Ok(engine) => Ok(Box::new(engine)),
            Err(e) => {
                eprintln!("motes: {e}\nmotes: falling back to the CPU engine");
                Ok(Box::new(CpuEngine::new(scene)))
            }
        },
    }
}

fn render_frames(
    path: &Path,
    out: &Path,
    opts: &RenderOptions,
    backend: BackendChoice,
) -> Result<()> {
    let scene = load(path)?;
    opts.validate()?;
    let start = Instant::now();
    let gpu = match backend {
        BackendChoice::Cpu => None,
        BackendChoice::Gpu => Some(gpu_engine(&scene)?),
        BackendChoice::Auto => match gpu_engine(&scene) {
            Ok(engine) => Some(engine),
            Err(e) => {
                eprintln!("motes: {e}\nmotes: falling back to the CPU engine and splatter");
                None
            }
        },
    };
    let (rendered, name) = match gpu {
        Some(mut engine) => {
            let name = engine.backend();
            (render::render_gpu(&mut engine, &scene, opts, out)?, name)
        }
        None => {
            let mut engine = CpuEngine::new(&scene);
            (
                render::render_cpu(&mut engine, &scene, opts, out)?,
                "cpu".to_string(),
            )
        }
    };
    let (first, last) = (rendered.frames.first(), rendered.frames.last());
    eprintln!(
        "motes: wrote {} frames of {}x{} to {} ({} .. {}), {} steps per frame, {:.3} s wall, backend {}",
        rendered.frames.len(),
        opts.width,
        opts.height,
        out.display(),
        first.map_or(String::new(), |p| p.display().to_string()),
        last.map_or(String::new(), |p| p.display().to_string()),
        rendered.steps_per_frame,
        start.elapsed().as_secs_f64(),
        name
    );
    if let Some(sheet) = rendered.sheet {
        eprintln!("motes: contact sheet {}", sheet.display());
    }
    eprintln!("motes: camera \"{}\"", rendered.view.camera);
    Ok(())
}

fn plan(path: &Path) -> Result<()> {
    let mut o = String::new();
    let scene = load(path)?;
    let plan = Plan::for_scene(&scene);
    write!(o, "{plan}")?;
    writeln!(o, "buffers:")?;
    let counts = Counts::of(&scene);
    for b in plan.buffers() {
        writeln!(
            o,
            "  {:>2} {:<16} {} x {} bytes",
            b.binding(),
            b.name(),
            b.element_count(&counts),
            b.element_size()
        )?;
    }
    emit(o)
}

fn parity(path: &Path, from: u64, steps: u64) -> Result<()> {
    let scene = load(path)?;
    let ctx = GpuContext::new()?;
    let report = motes::parity::run(&ctx, &scene, from, steps, motes::parity::POLICY)?;
    emit(format!("{}: {report}\n", path.display()))?;
    if report.passed() {
        Ok(())
    } else {
        anyhow::bail!(
            "{}: the GPU disagrees with the CPU reference in {} components beyond the tolerance",
            path.display(),
            report.failures
        )
    }
}

fn bench(path: &Path, steps: Option<u64>, warmup: u64, backend: BenchBackend) -> Result<()> {
    let scene = load(path)?;
    let steps = steps.unwrap_or(scene.steps).max(1);
    let mut engines: Vec<Box<dyn Engine>> = Vec::new();
    if backend != BenchBackend::Gpu {
        engines.push(Box::new(CpuEngine::new(&scene)));
    }
    if backend != BenchBackend::Cpu {
        engines.push(Box::new(gpu_engine(&scene)?));
    }
    emit(format!(
        "bench: {}, {} particles, {} springs, {} integrator, {} steps after {} warm-up\n",
        path.display(),
        scene.particle_count(),
        scene.springs.len(),
        scene.integrator.name(),
        steps,
        warmup
    ))?;
    for mut engine in engines {
        engine.step(warmup)?;
        // `step` returns only once the GPU has finished (it reads the finite-check status).
        let start = Instant::now();
        engine.step(steps)?;
        let secs = start.elapsed().as_secs_f64();
        emit(format!(
            "  {:<60} {:>9.3} s  {:>12.4e} particle-steps/s  {:>9.3} ms/step\n",
            engine.backend(),
            secs,
            scene.particle_count() as f64 * steps as f64 / secs,
            1e3 * secs / steps as f64
        ))?;
    }
    Ok(())
}

fn run(
    path: &Path,
    steps: Option<u64>,
    backend: BackendChoice,
    out: Option<&Path>,
    every: Option<u64>,
) -> Result<()> {
    let scene = load(path)?;
    let steps = steps.unwrap_or(scene.steps);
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
    }
    let mut engine = make_engine(&scene, backend)?;
    let mut writer = match out {
        Some(p) => Some((
            p,
            BufWriter::new(
                std::fs::File::create(p)
                    .with_context(|| format!("cannot create {}", p.display()))?,
            ),
        )),
        None => None,
    };
    let start = Instant::now();
    match (every, writer.as_mut()) {
        (Some(k), Some((p, w))) => {
            let io = |e| motes::Error::Write {
                path: p.to_path_buf(),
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
            let mut done = 0;
            while done < steps {
                let n = k.min(steps - done);
                engine.step(n)?;
                done += n;
                let t = done as f64 * dt_decimal;
                output::write_trajectory_rows(w, done, t, &engine.particles()?).map_err(io)?;
            }
        }
        _ => engine.step(steps)?,
    }
    let wall = start.elapsed();
    if let Some((p, mut w)) = writer {
        if every.is_none() {
            output::write_state(&mut w, &engine.particles()?)
                .and_then(|_| w.flush())
                .map_err(|e| motes::Error::Write {
                    path: p.to_path_buf(),
                    reason: e,
                })?;
        } else {
            w.flush().map_err(|e| motes::Error::Write {
                path: p.to_path_buf(),
                reason: e,
            })?;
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
    Ok(())
}

fn check(path: &Path) -> Result<()> {
    let mut o = String::new();
    let scene = load(path)?;
    let pinned = scene.particles.iter().filter(|p| p.pinned).count();
    writeln!(o, "{}: ok", path.display())?;
    writeln!(
        o,
        "  simulation: dt = {} s, steps = {}, integrator = {}, seed = {}",
        scene.dt,
        scene.steps,
        scene.integrator.name(),
        scene.seed
    )?;
    writeln!(
        o,
        "  particles: {} ({} pinned)",
        scene.particle_count(),
        pinned
    )?;
    writeln!(o, "  springs: {}", scene.springs.len())?;
    let mut forces = Vec::new();
    if let Some(g) = scene.gravity {
        forces.push(format!("gravity g = {:?}", g.to_array()));
    }
    for a in &scene.attractors {
        forces.push(format!(
            "attractor at {:?} (G M = {})",
            a.center.to_array(),
            a.g_const * a.mass
        ));
    }
    if let Some(d) = scene.drag {
        forces.push(format!(
            "drag kd = {}, wind = {:?}",
            d.kd,
            d.wind.to_array()
        ));
    }
    if !scene.springs.is_empty() {
        forces.push(format!("{} damped springs", scene.springs.len()));
    }
    writeln!(
        o,
        "  forces: {}",
        if forces.is_empty() {
            "none".to_string()
        } else {
            forces.join("; ")
        }
    )?;
    if scene.planes.is_empty() {
        writeln!(o, "  colliders: none")?;
    }
    for (k, p) in scene.planes.iter().enumerate() {
        writeln!(
            o,
            "  plane {k}: point {:?}, normal {:?}, restitution {}, friction {}",
            p.point.to_array(),
            p.normal.to_array(),
            p.restitution,
            p.friction
        )?;
    }
    writeln!(
        o,
        "  passes per step: {}",
        Plan::for_scene(&scene).passes.len()
    )?;
    emit(o)
}
