//! Shared test helpers: engine factories and the numerics that tolerances are derived from.
#![allow(dead_code)]

pub mod linear;
pub mod readers;
pub mod reference;
pub mod scenes;

use motes::engine::cpu::CpuEngine;
use motes::layout::Particle;
use motes::plan::lower;
use motes::{Engine, Scene};

/// Runs the built `motes` binary: (success, stdout, stderr).
pub fn motes(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_motes"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A directory of its own under the system temp dir (`motes-TAG-PID-N`), removed on drop.
pub struct TempDir(pub std::path::PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        use std::sync::atomic::{AtomicUsize, Ordering};
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("motes-{tag}-{}-{n}", std::process::id()));
        // A leftover from an earlier process with the same id.
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    pub fn path(&self, name: &str) -> std::path::PathBuf {
        self.0.join(name)
    }

    /// Writes `text` to `name` in this directory and returns its path.
    pub fn write(&self, name: &str, text: &str) -> std::path::PathBuf {
        let path = self.path(name);
        std::fs::write(&path, text).expect("write file");
        path
    }

    /// The names in the directory, sorted.
    pub fn entries(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// f32 unit roundoff.
pub const EPS: f32 = f32::EPSILON / 2.0;

pub type MakeEngine = fn(&Scene) -> Box<dyn Engine>;

pub fn cpu(scene: &Scene) -> Box<dyn Engine> {
    Box::new(CpuEngine::new(&lower(scene)))
}

/// The CPU engine as `motes run` makes it: fused kernels over every core, with the free-flight
/// and lane-gathered spring paths.
pub fn cpu_fused(scene: &Scene) -> Box<dyn Engine> {
    Box::new(CpuEngine::with_kernels(
        &lower(scene),
        motes::plan::Kernels::Fused,
    ))
}

/// The worst-case f32 rounding of a run of a stable problem: each step rounds every updated
/// component once at the scale of its value (one unit roundoff of `scale`, which the caller
/// makes the largest |x| the run reaches plus a few h |v| for the increments), and the errors
/// add up linearly (they do not grow on a stable problem; on average they would add like a
/// random walk, sqrt(steps) times smaller).
pub fn rounding_floor(steps: u64, scale: f64) -> f64 {
    steps as f64 * EPS as f64 * scale
}

/// Steps one at a time, calling `f` after each step with the step number and state
/// ([`Engine::record`]: on the GPU, many steps' states copied out and read back at once).
pub fn trajectory(engine: &mut dyn Engine, steps: u64, mut f: impl FnMut(u64, &[Particle])) {
    engine
        .record(steps, 1, &mut |s, state| {
            f(s, state);
            Ok(())
        })
        .expect("finite simulation");
}

static GPU: std::sync::OnceLock<Result<motes::engine::gpu::GpuContext, String>> =
    std::sync::OnceLock::new();

/// `MOTES_REQUIRE_GPU` set to anything but an empty string, `0`, `false`, `no` or `off`
/// (case-insensitive) makes a missing adapter a failure.
pub fn gpu_required() -> bool {
    std::env::var("MOTES_REQUIRE_GPU").is_ok_and(|v| {
        !matches!(
            v.trim().to_ascii_lowercase().as_str(),
            "" | "0" | "false" | "no" | "off"
        )
    })
}

/// The GPU tests' one turn on GL ([`gpu_context`]).
static GL_TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());

thread_local! {
    /// This test's hold on [`GL_TURN`], taken at its first [`gpu_context`] call and let go
    /// when the test's thread ends (libtest runs every test on a thread of its own, with
    /// `--test-threads=1` too).
    static TURN: std::cell::RefCell<Option<std::sync::MutexGuard<'static, ()>>> =
        const { std::cell::RefCell::new(None) };
    /// This test has had a context (and, on GL, holds the turn).
    static SEEN: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// With `MOTES_LIST_GPU_TESTS` set (`.ci/run` sets it), each test that gets a GPU context
/// says so once, `motes-gpu-test: <binary> <test>`, on the process's stderr past the harness's
/// capture, so that CI counts the GPU tests that ran on each backend.
fn say_gpu_test() {
    if std::env::var_os("MOTES_LIST_GPU_TESTS").is_none() {
        return;
    }
    use std::io::Write;
    let binary = std::env::current_exe()
        .ok()
        .and_then(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
        .map(|s| {
            s.rsplit_once('-')
                .map_or(s.clone(), |(name, _)| name.to_string())
        })
        .unwrap_or_default();
    let name = std::thread::current()
        .name()
        .unwrap_or("(unnamed test)")
        .to_string();
    let _ = writeln!(std::io::stderr().lock(), "motes-gpu-test: {binary} {name}");
}

/// The shared GPU context of this test binary, or `None` after saying that this test is
/// skipped. With `MOTES_REQUIRE_GPU=1` (CI) a missing adapter fails the test instead.
///
/// On GL the calling test also takes the binary's one GPU turn and holds it until it ends, so
/// GPU tests run one at a time there, beside the CPU tests. Every submission and wait of the
/// one shared device holds wgpu's one EGL context lock, so GPU tests on two threads gain
/// nothing from running together, and the engine's pacing (`engine::gpu::pacing`) is tested
/// on its own (`two_engines_on_two_threads_share_one_gl_context`). A test that spawns
/// threads hands them the context it got here; they must not call this again.
///
/// The skip is written straight to the process's stderr, past the test harness's capture, so
/// that `cargo test` shows one `SKIPPED GPU TEST <name>` line per skipped test (it reports
/// them as passed, which is all a stable test harness allows).
///
/// Mesa's software rasterisers (llvmpipe on GL, lavapipe on Vulkan) run here with their
/// worker threads off (`LP_NUM_THREADS=0`, unless the environment sets it): the tests'
/// scenes are small, and waking the pool for every dispatch costs more than the dispatch
/// (0.011 against 0.040 ms a step of one particle on lavapipe, 3.5x). Each workgroup runs the
/// same code either way. What only concurrent workgroups can show (determinism under atomics,
/// engines on two threads) is tested with the pool on, through [`gpu_context_threaded`].
pub fn gpu_context() -> Option<motes::engine::gpu::GpuContext> {
    context(Llvmpipe::Inline)
}

/// What an adapter was measured to do beyond the parity policy (docs/testing.md, the parity
/// policy's table), keyed on its info, so that the tests assert it where it was measured and
/// the policy alone elsewhere.
#[allow(dead_code)] // each test binary uses what it needs
pub struct Expected {
    /// Lockstep steps bit-identical to the CPU reference (see [`Expected::lockstep_identical`])
    /// and every fused kernel bit-identical to its per-pass twin: the same f32 operations in
    /// the same order, rounded the same way. Measured on lavapipe (Mesa's llvmpipe through
    /// Vulkan) with LLVM 15; GL llvmpipe rounds some results differently (98% of the cloth's
    /// components bit-identical under rk4), and other adapters may too.
    pub bit_identical: bool,
}

#[allow(dead_code)]
impl Expected {
    /// Whether lockstep steps under `integrator` are bit-identical to the CPU's: every
    /// integrator but `implicit_euler`, whose solve (within its slack, the same iterations)
    /// left 135,885 of the cloth's 153,600 components bit-identical in 25 steps on lavapipe.
    pub fn lockstep_identical(&self, integrator: motes::Integrator) -> bool {
        self.bit_identical && integrator != motes::Integrator::ImplicitEuler
    }
}

#[allow(dead_code)]
pub fn expected(info: &wgpu::AdapterInfo) -> Expected {
    Expected {
        bit_identical: info.backend == wgpu::Backend::Vulkan
            && info.name.starts_with("llvmpipe (LLVM 15."),
    }
}

/// [`gpu_context`] with the software rasterisers' worker threads as they come (one per core),
/// so that workgroups run concurrently: for the tests of determinism and of threads. A test
/// binary uses one of the two, for the whole process.
pub fn gpu_context_threaded() -> Option<motes::engine::gpu::GpuContext> {
    context(Llvmpipe::Threaded)
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Llvmpipe {
    Inline,
    Threaded,
}

static MODE: std::sync::OnceLock<Llvmpipe> = std::sync::OnceLock::new();

fn context(mode: Llvmpipe) -> Option<motes::engine::gpu::GpuContext> {
    let chosen = *MODE.get_or_init(|| mode);
    assert_eq!(
        chosen, mode,
        "a test binary runs llvmpipe one way: gpu_context and gpu_context_threaded are not mixed"
    );
    let ctx = GPU.get_or_init(|| {
        if mode == Llvmpipe::Inline && std::env::var_os("LP_NUM_THREADS").is_none() {
            // Before the first instance, while no other thread reads the environment (the
            // OnceLock holds the others back).
            std::env::set_var("LP_NUM_THREADS", "0");
        }
        motes::engine::gpu::GpuContext::new()
            .inspect(|ctx| eprintln!("GPU tests run on {}", ctx.describe()))
            .map_err(|e| e.to_string())
    });
    match ctx {
        Ok(ctx) => {
            if !SEEN.replace(true) {
                say_gpu_test();
                if ctx.info.backend == wgpu::Backend::Gl {
                    let turn = GL_TURN.lock().unwrap_or_else(|e| e.into_inner());
                    TURN.with(|t| *t.borrow_mut() = Some(turn));
                }
            }
            Some(ctx.clone())
        }
        Err(e) => {
            if gpu_required() {
                panic!("MOTES_REQUIRE_GPU is set but there is no GPU adapter: {e}");
            }
            static SAID: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
            let name = std::thread::current()
                .name()
                .unwrap_or("(unnamed test)")
                .to_string();
            let mut said = SAID.lock().unwrap();
            if !said.contains(&name) {
                use std::io::Write;
                let mut err = std::io::stderr().lock();
                if said.is_empty() {
                    let _ = writeln!(err, "no GPU adapter: {e}");
                }
                let _ = writeln!(
                    err,
                    "SKIPPED GPU TEST {name} (no GPU adapter; MOTES_REQUIRE_GPU=1 fails instead)"
                );
                said.push(name);
            }
            None
        }
    }
}

/// A GPU engine factory (call only after `gpu_context()` returned `Some`).
pub fn gpu(scene: &Scene) -> Box<dyn Engine> {
    let ctx = gpu_context().expect("gpu_context() checked first");
    Box::new(motes::engine::gpu::GpuEngine::new(&ctx, &lower(scene)).expect("GPU engine"))
}

/// The CPU engine on the scene with `contact = "impact_time"` (for the contact tests that must
/// hold under both contact modes).
pub fn cpu_impact(scene: &Scene) -> Box<dyn Engine> {
    let mut scene = scene.clone();
    scene.contact = motes::scene::Contact::ImpactTime;
    Box::new(CpuEngine::new(&lower(&scene)))
}

/// The GPU engine with `contact = "impact_time"` (call only after `gpu_context()` returned
/// `Some`).
pub fn gpu_impact(scene: &Scene) -> Box<dyn Engine> {
    let mut scene = scene.clone();
    scene.contact = motes::scene::Contact::ImpactTime;
    gpu(&scene)
}

/// The start of the e = 0.5 orbit the accuracy and rk45 tests share (G M = 1, a = 1, period
/// 2 pi), at a true anomaly of 1 rad (not at perihelion, whose symmetry hides errors): the
/// position and velocity, from the conic r = p / (1 + e cos theta), p = a (1 - e^2).
pub fn eccentric_orbit_start() -> (glam::DVec3, glam::DVec3) {
    use glam::DVec3;
    let (a, e, theta) = (1.0f64, 0.5f64, 1.0f64);
    let p = a * (1.0 - e * e);
    let r = p / (1.0 + e * theta.cos());
    let (radial, across) = (
        DVec3::new(theta.cos(), theta.sin(), 0.0),
        DVec3::new(-theta.sin(), theta.cos(), 0.0),
    );
    let k = (1.0 / p).sqrt();
    let v = k * e * theta.sin() * radial + k * (1.0 + e * theta.cos()) * across;
    (r * radial, v)
}
