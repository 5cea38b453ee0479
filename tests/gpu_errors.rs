//! A scene too large for the device, or no adapter at all, gives a clear error; `--backend
//! auto` then falls back to the CPU and says so.

mod common;

use glam::Vec3;
use motes::engine::gpu::{check_limits, GpuContext};
use motes::plan::lower;
use motes::plan::Counts;
use motes::scene::{ParticleInit, Spring};
use motes::{Error, Plan, Scene};

fn scene(n: usize) -> Scene {
    let mut b = Scene::builder().gravity(Vec3::NEG_Y);
    for i in 0..n {
        b = b.particle(ParticleInit::new(Vec3::new(i as f32, 0.0, 0.0), 1.0));
    }
    b.spring(Spring::new(0, 1, 1.0, 0.0)).build().unwrap()
}

#[test]
fn too_large_scene_names_buffer_size_and_limit() {
    let mut limits = wgpu::Limits::downlevel_defaults();
    limits.max_storage_buffer_binding_size = 32 * 1000;
    // WebGPU's default (downlevel's 4 is below RK4's integrate pass).
    limits.max_storage_buffers_per_shader_stage = 8;
    let small = scene(1000);
    check_limits(
        &limits,
        "test adapter",
        &lower(&small).plan,
        &lower(&small).counts,
    )
    .unwrap();
    let big = scene(1001);
    let err = check_limits(
        &limits,
        "test adapter",
        &lower(&big).plan,
        &lower(&big).counts,
    )
    .unwrap_err();
    match &err {
        Error::DeviceLimit {
            what,
            needed,
            limit,
            ..
        } => {
            assert!(what.contains("particles"), "{what}");
            assert_eq!((*needed, *limit), (32 * 1001, 32 * 1000));
        }
        other => panic!("expected DeviceLimit, got {other}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("test adapter") && text.contains("--backend cpu"),
        "{text}"
    );
}

#[test]
fn ten_million_particles_checked_against_real_limits_without_allocating() {
    // The plan of a 10M-particle scene (no particles are made): 320 MB of particle state.
    let plan = Plan::with_passes(
        vec![motes::Pass::ClearForces, motes::Pass::CheckFinite],
        10_000_000,
    );
    let defaults = wgpu::Limits::default();
    let counts = Counts {
        particles: 10_000_000,
        ..Counts::default()
    };
    let err = check_limits(&defaults, "defaults", &plan, &counts).unwrap_err();
    assert!(matches!(err, Error::DeviceLimit { .. }), "{err}");
    let mut roomy = defaults.clone();
    roomy.max_storage_buffer_binding_size = 1 << 30;
    roomy.max_buffer_size = 1 << 30;
    check_limits(&roomy, "roomy", &plan, &counts).unwrap();
}

#[test]
fn missing_adapter_says_what_was_looked_for_and_how_to_get_one() {
    // No Metal on Linux: asking only for it finds no adapter.
    let err = match GpuContext::with_backends(wgpu::Backends::METAL) {
        Ok(_) => return eprintln!("SKIPPED: this machine has a Metal adapter"),
        Err(e) => e,
    };
    let text = err.to_string();
    assert!(matches!(err, Error::NoAdapter(_)), "{text}");
    assert!(
        text.contains("METAL") && text.contains("mesa-vulkan-drivers"),
        "{text}"
    );
}

fn motes(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_motes"));
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

#[test]
fn auto_falls_back_to_cpu_and_gpu_fails_clearly_without_adapter() {
    let path = format!("{}/examples/scenes/orbit.toml", env!("CARGO_MANIFEST_DIR"));
    let no_gpu = [("WGPU_BACKEND", "metal")];
    let auto = motes(
        &["run", &path, "--steps", "5", "--backend", "auto"],
        &no_gpu,
    );
    let stderr = String::from_utf8_lossy(&auto.stderr);
    assert!(auto.status.success(), "{stderr}");
    assert!(
        stderr.contains("found no GPU adapter; falling back to the CPU engine"),
        "{stderr}"
    );
    assert!(stderr.contains("backend cpu"), "{stderr}");
    let gpu = motes(&["run", &path, "--steps", "5", "--backend", "gpu"], &no_gpu);
    let stderr = String::from_utf8_lossy(&gpu.stderr);
    assert!(!gpu.status.success());
    assert!(
        stderr.contains("no GPU adapter") && !stderr.contains("panicked"),
        "{stderr}"
    );
}

#[test]
fn gpu_backend_runs_and_names_the_adapter() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let path = format!("{}/examples/scenes/orbit.toml", env!("CARGO_MANIFEST_DIR"));
    let out = motes(&["run", &path, "--steps", "20", "--backend", "gpu"], &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("backend gpu: {}", ctx.describe())),
        "{stderr}"
    );
}

/// `auto` on this machine does what `choose_auto` decides for its adapters: here (software
/// adapters only) the CPU engine, with one line naming what it passed over; on a machine with
/// a GPU, that GPU.
#[test]
fn auto_follows_the_decision_for_this_machines_adapters() {
    let infos = motes::engine::gpu::adapter_infos();
    let choice = motes::engine::gpu::choose_auto(&infos);
    let path = format!("{}/examples/scenes/orbit.toml", env!("CARGO_MANIFEST_DIR"));
    let out = motes(&["run", &path, "--steps", "5", "--backend", "auto"], &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    match choice {
        motes::engine::gpu::AutoChoice::Gpu(i) => {
            assert!(
                stderr.contains(&format!("backend gpu: {}", infos[i].name)),
                "{stderr}"
            )
        }
        motes::engine::gpu::AutoChoice::Cpu { .. } => {
            let note = choice.note().unwrap();
            assert_eq!(stderr.lines().filter(|l| *l == note).count(), 1, "{stderr}");
            assert!(stderr.contains("backend cpu"), "{stderr}");
        }
    }
}

/// With `XDG_RUNTIME_DIR` unset (a headless machine), no Mesa complaint reaches the output:
/// motes points the variable at a private directory before it probes for adapters.
#[test]
fn no_mesa_complaint_without_xdg_runtime_dir() {
    let path = format!("{}/examples/scenes/orbit.toml", env!("CARGO_MANIFEST_DIR"));
    for backend in ["auto", "gpu", "cpu"] {
        let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_motes"));
        cmd.args(["run", &path, "--steps", "3", "--backend", backend]);
        cmd.env_remove("XDG_RUNTIME_DIR");
        let out = cmd.output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        if backend == "gpu" && common::gpu_context().is_none() {
            continue;
        }
        assert!(out.status.success(), "{backend}: {stderr}");
        assert!(
            !stderr.contains("XDG_RUNTIME_DIR") && !stderr.lines().any(|l| l.starts_with("error")),
            "{backend}: {stderr}"
        );
    }
}
