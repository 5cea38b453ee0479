//! `motes plan`, `motes parity` and `motes bench` through the built binary.

mod common;

use common::motes;

fn scene(name: &str) -> String {
    format!("{}/examples/scenes/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn plan_prints_passes_workgroups_and_buffers() {
    // Fused (the default): one kernel doing the seven passes, with no force buffer, run on
    // the GPU after the gate as the free sweep, the deferred list's arguments and the kernel
    // over the particles near the plane.
    let (ok, out, err) = motes(&["plan", &scene("rain.toml")]);
    assert!(ok, "{err}");
    assert!(out.contains("run as 4 kernels (--kernels fused)"), "{out}");
    assert!(
        out.contains("0. gate")
            && out.contains("1. fused_symplectic_euler_resolve_check_free")
            && out.contains("- defer_args")
            && out.contains("- fused_symplectic_euler_resolve_check_deferred workgroups indirect"),
        "{out}"
    );
    assert!(
        out.contains("fused_symplectic_euler_resolve_check")
            && out.contains("does clear_forces, accumulate_gravity, accumulate_drag, apply_plane_contact, integrate_symplectic_euler, resolve_plane_collisions, check_finite (in place)"),
        "{out}"
    );
    assert!(!out.contains("forces  "), "{out}");
    let (ok, out, err) = motes(&["plan", &scene("rain.toml"), "--kernels", "per_pass"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("7 passes per step over 20000 particles"),
        "{out}"
    );
    assert!(
        out.contains("accumulate_drag") && out.contains("workgroups 313x1"),
        "{out}"
    );
    assert!(
        out.contains("binds params, particles, forces, planes"),
        "{out}"
    );
    assert!(
        !out.contains("accumulate_springs") && !out.contains("spring_entries"),
        "{out}"
    );
    assert!(out.contains("particles        20000 x 32 bytes"), "{out}");
}

#[test]
fn parity_passes_and_reports_worst_and_drift() {
    if common::gpu_context().is_none() {
        return;
    }
    let (ok, out, err) = motes(&[
        "parity",
        &scene("cloth.toml"),
        "--steps",
        "5",
        "--from",
        "10",
    ]);
    assert!(ok, "{out}{err}");
    for needle in [
        "worst: step",
        "beyond tolerance",
        "free-running drift after 5 steps",
        "PASS",
    ] {
        assert!(out.contains(needle), "missing `{needle}` in {out}");
    }
}

#[test]
fn bench_smoke_run_times_both_engines() {
    if common::gpu_context().is_none() {
        return;
    }
    let (ok, out, err) = motes(&[
        "bench",
        &scene("orbit.toml"),
        "--steps",
        "20",
        "--warmup",
        "2",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("5 particles") && out.contains("20 steps"),
        "{out}"
    );
    let rates: Vec<f64> = out
        .lines()
        .filter(|l| l.contains("particle-steps/s"))
        .map(|l| {
            let before = l.split("particle-steps/s").next().unwrap();
            before.split_whitespace().last().unwrap().parse().unwrap()
        })
        .collect();
    assert_eq!(rates.len(), 2, "a cpu and a gpu line: {out}");
    assert!(rates.iter().all(|r| *r > 0.0 && r.is_finite()), "{out}");
    assert!(out.contains("  cpu ") && out.contains("  gpu: "), "{out}");
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("motes-cli-render-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn render_writes_frames_and_sheet_on_each_backend() {
    let backends: &[&str] = if common::gpu_context().is_some() {
        &["cpu", "gpu"]
    } else {
        &["cpu"]
    };
    for backend in backends {
        let dir = temp_dir(backend);
        let d = dir.to_str().unwrap();
        let args = [
            "render",
            &scene("cloth.toml"),
            "--out",
            d,
            "--frames",
            "3",
            "--steps-per-frame",
            "20",
            "--size",
            "96x64",
            "--sheet",
            "--backend",
            backend,
        ];
        let (ok, out, err) = motes(&args);
        assert!(ok, "{err}");
        assert!(
            out.is_empty(),
            "results go to files, messages to stderr: {out}"
        );
        assert!(
            err.contains("wrote 3 frames of 96x64") && err.contains("contact sheet"),
            "{err}"
        );
        assert!(
            !err.contains('\u{2588}') && !err.contains("frames/s"),
            "no progress bar off a terminal: {err}"
        );
        for f in 0..3 {
            let img = image::open(dir.join(format!("frame_{f:04}.png"))).unwrap();
            assert_eq!((img.width(), img.height()), (96, 64));
        }
        assert!(dir.join("sheet.png").exists());
        std::fs::remove_file(dir.join("sheet.png")).unwrap();
        let (ok, _, err) = motes(&["sheet", d]);
        assert!(ok && dir.join("sheet.png").exists(), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn render_rejects_bad_options_clearly() {
    let dir = temp_dir("bad");
    let d = dir.to_str().unwrap();
    for (option, value, needle) in [
        ("--size", "0x10", "--size"),
        ("--size", "wide", "--size"),
        ("--frames", "0", "--frames"),
        ("--point-size", "-2", "--point-size"),
        ("--camera", "eye=1,2;target=0,0,0", "eye"),
    ] {
        let arg = format!("{option}={value}");
        let (ok, _, err) = motes(&[
            "render",
            &scene("orbit.toml"),
            "--out",
            d,
            "--backend",
            "cpu",
            &arg,
        ]);
        assert!(!ok, "{option} {value} accepted");
        assert!(
            err.contains(needle) && !err.contains("panicked"),
            "{option} {value}: {err}"
        );
    }
}

/// docs/commands.md: `motes run SCENE --out` writes the same CSV from the CPU and the GPU engine. On
/// lavapipe (Vulkan) every example scene's full run is byte-identical: the same f32
/// operations in the same order, rounded the same way. Another adapter may round its sqrt or
/// division differently (WGSL allows it), so there the claim checked is the parity policy's:
/// lockstep parity of the scene passes (`motes parity`).
#[test]
fn cpu_and_gpu_write_the_same_csv() {
    let Some(ctx) = common::gpu_context() else {
        return;
    };
    let lavapipe = common::expected(&ctx.info).bit_identical;
    let dir = std::env::temp_dir().join(format!("motes-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["cloth.toml", "fountain.toml", "orbit.toml", "rain.toml"] {
        if !lavapipe {
            let (ok, out, err) = motes(&["parity", &scene(name), "--steps", "20"]);
            assert!(ok && out.contains("PASS"), "{name}: {out}{err}");
            continue;
        }
        let mut csv = Vec::new();
        for backend in ["cpu", "gpu"] {
            let path = dir.join(format!("{name}.{backend}.csv"));
            let (ok, _, err) = motes(&[
                "run",
                &scene(name),
                "--backend",
                backend,
                "--out",
                path.to_str().unwrap(),
            ]);
            assert!(ok, "{name} {backend}: {err}");
            csv.push(std::fs::read(&path).unwrap());
        }
        assert!(
            csv[0] == csv[1],
            "{name}: the CPU and GPU CSV differ on lavapipe"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `bench --profile` times every kernel of the plan on both engines: one row per distinct
/// kernel (fused: one per RK4 stage; per pass: every pass), each a positive time, and the
/// shares add up to 100%.
#[test]
fn bench_profile_times_every_kernel_on_both_engines() {
    if common::gpu_context().is_none() {
        return;
    }
    for (kernels, names) in [
        (
            "fused",
            vec![
                "fused_rk4_0",
                "fused_rk4_1",
                "fused_rk4_2",
                "fused_rk4_3_resolve_check",
            ],
        ),
        (
            "per_pass",
            vec![
                "clear_forces",
                "accumulate_gravity",
                "accumulate_drag",
                "accumulate_springs",
                "apply_plane_contact",
                "integrate_rk4_0",
                "integrate_rk4_3",
                "resolve_plane_collisions",
                "check_finite",
            ],
        ),
    ] {
        let (ok, out, err) = motes(&[
            "bench",
            &scene("cloth.toml"),
            "--steps",
            "4",
            "--warmup",
            "1",
            "--kernels",
            kernels,
            "--profile",
        ]);
        assert!(ok, "{err}");
        let profiles: Vec<&str> = out.split("  profile of ").skip(1).collect();
        assert_eq!(profiles.len(), 2, "a cpu and a gpu profile: {out}");
        for profile in profiles {
            let mut share = 0.0;
            for name in &names {
                let row = profile
                    .lines()
                    .find(|l| l.split_whitespace().next() == Some(name))
                    .unwrap_or_else(|| panic!("{kernels}: no row for {name}: {profile}"));
                let ms: f64 = row.split_whitespace().nth(1).unwrap().parse().unwrap();
                assert!(ms > 0.0 && ms.is_finite(), "{row}");
            }
            for row in profile.lines().skip(1) {
                if let Some(p) = row.trim_end().strip_suffix('%') {
                    share += p.split_whitespace().last().unwrap().parse::<f64>().unwrap();
                }
            }
            assert!(
                (share - 100.0).abs() < 0.5,
                "shares add to {share}: {profile}"
            );
        }
    }
}

/// `motes accuracy --backend both`: the GPU's runs are measured like the CPU's (their time
/// labelled with what measured it), and their errors are the CPU's to within 1% where they
/// stand above the f32 floor (the same physics; on lavapipe the same bits).
#[test]
fn accuracy_measures_both_engines() {
    if common::gpu_context().is_none() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("motes-accuracy-gpu-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let scene = dir.join("drag.toml");
    std::fs::write(
        &scene,
        "[simulation]\ndt = 0.01\nsteps = 100\nintegrator = \"rk4\"\n\n[[particles]]\n\
         positions = [[0.0, 1.0, 0.0], [1.0, 2.0, 0.0]]\nvelocities = [[3.0, 4.0, 0.5], [0.0, 1.0, 2.0]]\n\
         mass = 0.5\n\n[gravity]\ng = [0.0, -9.81, 0.0]\n\n[drag]\nkd = 0.2\nwind = [1.0, 0.0, -0.5]\n",
    )
    .unwrap();
    let out = dir.join("out");
    let (ok, stdout, err) = motes(&[
        "accuracy",
        scene.to_str().unwrap(),
        "--integrators",
        "euler,midpoint",
        "--dt",
        "2e-3..1e-2",
        "--points",
        "3",
        "--repeats",
        "1",
        "--backend",
        "both",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("| gpu: "), "{stdout}");
    let csv = std::fs::read_to_string(out.join("accuracy.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 12, "{csv}");
    let (cpu, gpu): (Vec<_>, Vec<_>) = rows.iter().partition(|r| r[0] == "cpu");
    assert_eq!(cpu.len(), 6);
    for (c, g) in cpu.iter().zip(&gpu) {
        assert!(
            g[0].starts_with("gpu: ") && g[1] == c[1] && g[3] == c[3],
            "{c:?} {g:?}"
        );
        assert!(
            g[10] == "GPU timestamp queries" || g[10] == "wall clock (GPU synchronised)",
            "{g:?}"
        );
        let (ec, eg): (f64, f64) = (c[11].parse().unwrap(), g[11].parse().unwrap());
        if ec > 1e-5 {
            assert!((ec - eg).abs() <= 0.01 * ec, "cpu {c:?}, gpu {g:?}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `motes bench --particles --backend both`: a row per engine and count, the GPU's naming its
/// adapter, each with its copy ceiling measured on its own machine.
#[test]
fn bench_particles_times_both_engines() {
    if common::gpu_context().is_none() {
        return;
    }
    let dir = common::TempDir::new("cli-gpu-scaling");
    let out = dir.path("scaling");
    let (ok, _, err) = motes(&[
        "bench",
        &scene("rain.toml"),
        "--particles",
        "256,1024",
        "--steps",
        "3",
        "--warmup",
        "1",
        "--backend",
        "both",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let csv = std::fs::read_to_string(out.join("scaling.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 4, "{csv}");
    for (row, (n, engine)) in
        rows.iter()
            .zip([(256, "cpu"), (256, "gpu"), (1024, "cpu"), (1024, "gpu")])
    {
        assert!(
            row.starts_with(&format!("\"rain.toml\",{n},{n},0,{engine},")),
            "{row}"
        );
        let adapter = if engine == "gpu" {
            ",\"GPU: "
        } else {
            ",\"CPU: "
        };
        assert!(row.contains(adapter), "{row}");
        // Steps 3, then eight numbers and an empty error column.
        let tail: Vec<&str> = row.rsplitn(10, ',').collect();
        assert_eq!(tail[0], "", "{row}");
        assert_eq!(tail[9].rsplit(',').next(), Some("3"), "{row}");
        for f in &tail[1..9] {
            assert!(f.parse::<f64>().is_ok_and(|v| v > 0.0), "{f} in {row}");
        }
    }
    assert!(out.join("scaling.png").exists());
}
