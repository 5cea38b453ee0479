//! The `motes` command line: parses the arguments and dispatches to one file per command
//! under `src/cli/`.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use cli::{BackendChoice, BenchBackend, KernelsChoice, ScaleAt};
use motes::render::{self, Camera, ColorMode, RenderOptions};

#[derive(Parser)]
#[command(name = "motes", version, about = "A headless GPU particle-dynamics engine with a CPU reference", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and optionally write its final state or trajectory (CSV, NumPy, VTK, PLY).
    Run {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Steps to run [default: the scene's simulation.steps].
        #[arg(long)]
        steps: Option<u64>,
        /// Which engine runs the scene.
        #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
        /// Write the final state, or with --every the trajectory, here; the extension picks the
        /// format: .csv (state or trajectory), .npy (state), .npz (trajectory, NumPy), .vtp
        /// (state, ParaView), .pvd (trajectory, ParaView), .ply (state, Blender/Houdini).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Write the trajectory every K steps and at the end (from step 0); needs --out as .csv,
        /// .npz or .pvd.
        #[arg(long, value_name = "K")]
        every: Option<u64>,
        /// Make the stability advisor's warning (dt beyond the integrator's stable step) an
        /// error instead.
        #[arg(long)]
        strict: bool,
        /// How the passes of a step are grouped into kernels, on either engine.
        #[arg(long, value_enum, default_value_t = KernelsChoice::Fused)]
        kernels: KernelsChoice,
    },
    /// Validate a scene and print what it contains.
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Also measure each integrator's blow-up dt by bisection on the CPU engine (runs of
        /// this many steps), beside the advisor's limit.
        #[arg(long, value_name = "STEPS", value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
        blow_up: Option<u64>,
    },
    /// Print the plan: each pass of one step, its workgroups and the buffers it binds.
    Plan {
        /// Scene file (TOML).
        scene: PathBuf,
        /// How the passes of a step are grouped into kernels, on either engine.
        #[arg(long, value_enum, default_value_t = KernelsChoice::Fused)]
        kernels: KernelsChoice,
        /// Print the generated WGSL module of every kernel instead (what the GPU compiles)
        #[arg(long)]
        wgsl: bool,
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
        /// How the passes of a step are grouped into kernels, on either engine.
        #[arg(long, value_enum, default_value_t = KernelsChoice::Fused)]
        kernels: KernelsChoice,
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
        /// Make the stability advisor's warning (dt beyond the integrator's stable step) an
        /// error instead.
        #[arg(long)]
        strict: bool,
        /// How the passes of a step are grouped into kernels, on either engine.
        #[arg(long, value_enum, default_value_t = KernelsChoice::Fused)]
        kernels: KernelsChoice,
        /// Then run the steps again timing every pass or kernel (GPU timestamp queries where
        /// the adapter has them) and print where a step's time goes.
        #[arg(long)]
        profile: bool,
        /// Time the scene resampled to each of these particle counts (its box and grid
        /// groups), comma-separated, e.g. 1e3,1e4,1e5,1e6; writes DIR/scaling.csv and
        /// DIR/scaling.png (needs --out). Without --steps, each point runs about 1 s.
        #[arg(long, value_delimiter = ',', value_name = "N,N,...", requires = "out")]
        particles: Option<Vec<String>>,
        /// Directory for scaling.csv and scaling.png (with --particles; created if missing).
        #[arg(long, value_name = "DIR", requires = "particles")]
        out: Option<PathBuf>,
        /// How --particles resamples: each box and grid at its extent (closer particles), or
        /// at its spacing (a larger region at the same density).
        #[arg(long, value_enum, default_value_t = ScaleAt::Extent)]
        scale_at: ScaleAt,
    },
    /// What accuracy costs in time: the scene to its end time under each integrator at time
    /// steps spread logarithmically over a range, each run's error against an f64 reference,
    /// its work and its time; writes DIR/accuracy.csv, DIR/accuracy.md and DIR/accuracy.png
    /// (a work-precision figure).
    Accuracy {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Integrators to compare, comma-separated [default: all].
        #[arg(long, value_delimiter = ',')]
        integrators: Option<Vec<String>>,
        /// Time steps MIN..MAX in seconds [default: the scene's dt / 16 .. dt].
        #[arg(long, value_name = "MIN..MAX")]
        dt: Option<String>,
        /// Time steps over the range, spread logarithmically.
        #[arg(long, default_value_t = 5, value_name = "K")]
        points: u32,
        /// Relative tolerances for adaptive integrators, comma-separated (none yet).
        #[arg(long, value_delimiter = ',')]
        tolerances: Option<Vec<f64>>,
        /// implicit_euler by block descent at these sweeps a step, beside its CG runs,
        /// comma-separated, or `none` [default: 5,20,80 for a scene with springs].
        #[arg(long, value_name = "N,N,...")]
        descent_iterations: Option<String>,
        /// Which engines to measure.
        #[arg(long, value_enum, default_value_t = BenchBackend::Cpu)]
        backend: BenchBackend,
        /// Timed runs per point (the median is reported).
        #[arg(long, default_value_t = 3, value_name = "R")]
        repeats: u32,
        /// Directory for accuracy.csv, accuracy.md and accuracy.png (created if missing).
        #[arg(long, value_name = "DIR", default_value = "accuracy")]
        out: PathBuf,
        /// Figure size.
        #[arg(long, value_name = "WxH", value_parser = size_arg, default_value = "1200x480")]
        size: (u32, u32),
    },
    /// Render the running scene to PNG frames DIR/frame_0000.png, ... (headless), and
    /// optionally an animated GIF or APNG of them.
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
        /// Also write DIR/animation.gif, the frames as an animated GIF (256 colours a frame).
        #[arg(long)]
        gif: bool,
        /// Also write DIR/animation.apng, the frames as an animated PNG (lossless).
        #[arg(long)]
        apng: bool,
        /// The animations' frames a second, 1 to 50 [default: the simulation's own speed,
        /// within 1 to 50].
        #[arg(long)]
        fps: Option<f64>,
        /// Which engine runs and draws the scene (cpu: the CPU splatter).
        #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
        backend: BackendChoice,
        /// Make the stability advisor's warning (dt beyond the integrator's stable step) an
        /// error instead.
        #[arg(long)]
        strict: bool,
        /// How the passes of a step are grouped into kernels, on either engine.
        #[arg(long, value_enum, default_value_t = KernelsChoice::Fused)]
        kernels: KernelsChoice,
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

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            scene,
            steps,
            backend,
            out,
            every,
            strict,
            kernels,
        } => cli::run::run(
            &scene,
            steps,
            backend,
            out.as_deref(),
            every,
            strict,
            kernels,
        ),
        Command::Check { scene, blow_up } => cli::check::check(&scene, blow_up),
        Command::Plan {
            scene,
            kernels,
            wgsl,
        } => cli::plan::plan(&scene, kernels, wgsl),
        Command::Parity {
            scene,
            steps,
            from,
            kernels,
        } => cli::parity::parity(&scene, from, steps, kernels),
        Command::Bench {
            scene,
            steps,
            warmup,
            backend,
            strict,
            kernels,
            profile,
            particles,
            out,
            scale_at,
        } => match (particles, out) {
            (Some(list), Some(out)) => {
                let counts = cli::scaling::parse_counts(&list)?;
                let how = match scale_at {
                    ScaleAt::Extent => motes::scene::file::Resample::Extent,
                    ScaleAt::Density => motes::scene::file::Resample::Density,
                };
                cli::scaling::scaling(
                    &scene, &counts, &out, how, steps, warmup, backend, strict, kernels,
                )
            }
            _ => cli::bench::bench(&scene, steps, warmup, backend, strict, kernels, profile),
        },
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
            gif,
            apng,
            fps,
            backend,
            strict,
            kernels,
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
                gif,
                apng,
                fps,
                scene_name: scene.file_name().map_or(scene.display().to_string(), |n| {
                    n.to_string_lossy().into_owned()
                }),
                ..defaults
            };
            cli::render::render_frames(&scene, &out, &opts, backend, strict, kernels)
        }
        Command::Accuracy {
            scene,
            integrators,
            dt,
            points,
            tolerances,
            descent_iterations,
            backend,
            repeats,
            out,
            size,
        } => cli::accuracy::accuracy(&cli::accuracy::Options {
            scene,
            integrators,
            dt,
            points,
            tolerances,
            descent: descent_iterations,
            backend,
            repeats,
            out,
            size,
        }),
        Command::Sheet { dir } => {
            let sheet = render::sheet_from_dir(&dir)?;
            eprintln!("motes: wrote {}", sheet.display());
            Ok(())
        }
    }
}
