//! End-to-end tests of the `motes` binary: `run` and `check` on scene files written to a fresh
//! temporary directory, CSV output checked against the library, and the error exits.
//! Only `--backend cpu` is exercised; whether a GPU exists is not this file's business.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

use common::TempDir;
use motes::engine::cpu::CpuEngine;
use motes::layout::Particle;
use motes::plan::lower;
use motes::{Engine, Scene};

fn motes(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_motes"))
        .args(args)
        .output()
        .expect("run the motes binary")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts a zero exit, showing stderr otherwise.
fn assert_ok(o: &Output) {
    assert!(
        o.status.success(),
        "motes failed with {}:\nstdout:\n{}\nstderr:\n{}",
        o.status,
        stdout(o),
        stderr(o)
    );
}

/// Asserts the exit of a handled error: status 1, one `error:` message, no panic. Returns
/// stderr.
fn assert_error_exit(o: &Output) -> String {
    let err = stderr(o);
    assert_eq!(
        o.status.code(),
        Some(1),
        "status {}, stderr:\n{err}",
        o.status
    );
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 temp path")
}

/// Header and rows of a CSV file; every row must have as many fields as the header.
fn read_csv(path: &Path) -> (String, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).expect("read CSV");
    let mut lines = text.lines();
    let header = lines.next().expect("CSV header").to_string();
    let width = header.split(',').count();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), width, "row {i} of {}: {r:?}", path.display());
    }
    (header, rows)
}

fn f32_field(v: &str) -> f32 {
    v.parse()
        .unwrap_or_else(|e| panic!("CSV value {v:?} is not an f32: {e}"))
}

/// What the library gives for `steps` steps of `scene` on the CPU.
fn library_state(scene: &Scene, steps: u64) -> Vec<Particle> {
    let mut engine = CpuEngine::new(&lower(scene));
    engine.step(steps).expect("finite simulation");
    engine.particles().expect("particles")
}

/// Asserts that `row` (`x,y,z,vx,vy,vz`) holds exactly `p`'s bits.
fn assert_row_bits(row: &[String], p: &Particle, what: &str) {
    let expected = [
        p.position[0],
        p.position[1],
        p.position[2],
        p.velocity[0],
        p.velocity[1],
        p.velocity[2],
    ];
    for (k, (field, want)) in row.iter().zip(expected).enumerate() {
        let got = f32_field(field);
        assert_eq!(
            got.to_bits(),
            want.to_bits(),
            "{what}, column {k}: CSV {field} vs library {want:?}"
        );
    }
}

/// Three particles (one pinned) joined by a spring, under gravity and drag, dropping onto a
/// ground plane within a few steps.
const SPRING_SCENE: &str = "\
[simulation]
dt = 0.005
steps = 200
integrator = \"rk4\"

[[particles]]
positions = [[0.0, 0.05, 0.0], [0.3, 0.08, 0.0], [0.0, 1.0, 0.0]]
velocities = [[0.2, -1.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.0, 0.0]]
mass = [1.0, 0.5, 2.0]
pinned = [2]

[[springs]]
pairs = [[0, 1], [1, 2]]
ks = 40.0
kd = 0.2

[gravity]
g = [0.0, -9.81, 0.0]

[drag]
kd = 0.05
wind = [0.5, 0.0, 0.0]

[[planes]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
restitution = 0.5
friction = 0.25
";

#[test]
fn run_writes_final_state_equal_to_the_library() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let out = dir.path("state.csv");
    let steps = 60;
    let o = motes(&[
        "run",
        s(&scene_path),
        "--backend",
        "cpu",
        "--steps",
        &steps.to_string(),
        "--out",
        s(&out),
    ]);
    assert_ok(&o);

    let (header, rows) = read_csv(&out);
    assert_eq!(header, "id,x,y,z,vx,vy,vz");
    let scene = motes::scene::file::load(&scene_path).expect("valid scene");
    let expected = library_state(&scene, steps);
    assert_eq!(rows.len(), 3);
    assert_eq!(rows.len(), expected.len());
    for (i, (row, p)) in rows.iter().zip(&expected).enumerate() {
        assert_eq!(row[0], i.to_string(), "id column");
        assert_row_bits(&row[1..], p, &format!("particle {i}"));
    }
    // The scene did something: the pinned particle stayed, the others moved and stayed
    // above the ground.
    assert_eq!(expected[2].position, [0.0, 1.0, 0.0]);
    assert_ne!(expected[1].position, [0.3, 0.08, 0.0]);
    for p in &expected[..2] {
        assert!(p.position[1] >= -1e-3, "{p:?}");
    }
}

#[test]
fn run_free_fall_matches_the_closed_form() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write(
        "fall.toml",
        "[simulation]\ndt = 0.02\nintegrator = \"rk4\"\n\n\
         [[particles]]\npositions = [[0.5, 1.0, -0.25]]\nmass = 1.0\n\n\
         [gravity]\ng = [0.0, -9.81, 0.0]\n",
    );
    let out = dir.path("fall.csv");
    let steps = 20u64;
    let o = motes(&[
        "run",
        s(&scene_path),
        "--backend",
        "cpu",
        "--steps",
        &steps.to_string(),
        "--out",
        s(&out),
    ]);
    assert_ok(&o);
    let (header, rows) = read_csv(&out);
    assert_eq!(header, "id,x,y,z,vx,vy,vz");
    assert_eq!(rows.len(), 1);
    let v: Vec<f64> = rows[0][1..].iter().map(|f| f32_field(f) as f64).collect();

    // RK4 is exact for a quadratic trajectory, so only f32 roundoff remains.
    let (dt, g, y0) = (0.02f32 as f64, 9.81f32 as f64, 1.0);
    let t = steps as f64 * dt;
    let y = y0 - g * t * t / 2.0;
    assert!((v[1] - y).abs() < 1e-5, "y = {} vs {y}", v[1]);
    assert!((v[4] + g * t).abs() < 1e-5, "vy = {} vs {}", v[4], -g * t);
    assert_eq!([v[0], v[2], v[3], v[5]], [0.5, -0.25, 0.0, 0.0]);
}

/// Runs `--every every` for `steps` and checks the trajectory CSV against the library.
fn check_trajectory(steps: u64, every: u64, expected_steps: &[u64]) {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let out = dir.path("trajectory.csv");
    let o = motes(&[
        "run",
        s(&scene_path),
        "--backend",
        "cpu",
        "--steps",
        &steps.to_string(),
        "--every",
        &every.to_string(),
        "--out",
        s(&out),
    ]);
    assert_ok(&o);

    let scene = motes::scene::file::load(&scene_path).expect("valid scene");
    let n = scene.particle_count();
    let (header, rows) = read_csv(&out);
    assert_eq!(header, "step,t,id,x,y,z,vx,vy,vz");
    assert_eq!(rows.len(), n * expected_steps.len());

    for (sample, chunk) in rows.chunks(n).enumerate() {
        let step = expected_steps[sample];
        // The state after `step` steps, computed in the same chunks the CLI steps in.
        let state = library_state(&scene, step);
        for (i, row) in chunk.iter().enumerate() {
            assert_eq!(row[0], step.to_string(), "step column of sample {sample}");
            let t: f64 = row[1].parse().expect("t is a number");
            assert_eq!(
                t,
                step as f64 * scene.dt.to_string().parse::<f64>().unwrap(),
                "t column at step {step}"
            );
            assert_eq!(row[2], i.to_string(), "id column");
            assert_row_bits(&row[3..], &state[i], &format!("step {step}, particle {i}"));
        }
    }
}

#[test]
fn run_every_samples_start_every_k_steps_and_end() {
    check_trajectory(10, 4, &[0, 4, 8, 10]);
}

#[test]
fn run_every_does_not_repeat_the_last_sample() {
    check_trajectory(8, 4, &[0, 4, 8]);
}

#[test]
fn run_every_with_zero_steps_writes_the_initial_state() {
    check_trajectory(0, 3, &[0]);
}

#[test]
fn run_prints_a_summary_on_stderr() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let o = motes(&["run", s(&scene_path), "--backend", "cpu", "--steps", "7"]);
    assert_ok(&o);
    let err = stderr(&o);
    assert!(err.contains("3 particles"), "{err}");
    assert!(err.contains("7 steps"), "{err}");
    assert!(err.contains("backend cpu"), "{err}");
    assert!(
        stdout(&o).is_empty(),
        "run writes nothing on stdout: {}",
        stdout(&o)
    );
}

#[test]
fn run_defaults_to_the_scene_steps() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let out = dir.path("state.csv");
    let o = motes(&["run", s(&scene_path), "--backend", "cpu", "--out", s(&out)]);
    assert_ok(&o);
    assert!(stderr(&o).contains("200 steps"), "{}", stderr(&o));
    let scene = motes::scene::file::load(&scene_path).expect("valid scene");
    let expected = library_state(&scene, 200);
    let (_, rows) = read_csv(&out);
    for (i, (row, p)) in rows.iter().zip(&expected).enumerate() {
        assert_row_bits(&row[1..], p, &format!("particle {i}"));
    }
}

#[test]
fn check_prints_counts_forces_and_colliders() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let o = motes(&["check", s(&scene_path)]);
    assert_ok(&o);
    let out = stdout(&o);
    assert!(out.contains(&format!("{}: ok", s(&scene_path))), "{out}");
    assert!(out.contains("dt = 0.005 s"), "{out}");
    assert!(out.contains("steps = 200"), "{out}");
    assert!(out.contains("integrator = rk4"), "{out}");
    assert!(out.contains("particles: 3 (1 pinned)"), "{out}");
    assert!(out.contains("springs: 2"), "{out}");
    assert!(out.contains("gravity g = [0.0, -9.81, 0.0]"), "{out}");
    assert!(
        out.contains("drag kd = 0.05, wind = [0.5, 0.0, 0.0]"),
        "{out}"
    );
    assert!(out.contains("2 damped springs"), "{out}");
    assert!(
        out.contains(
            "plane 0: point [0.0, 0.0, 0.0], normal [0.0, 1.0, 0.0], restitution 0.5, friction 0.25"
        ),
        "{out}"
    );
    assert!(!out.contains("colliders: none"), "{out}");
}

#[test]
fn check_reports_no_forces_and_no_colliders() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write(
        "still.toml",
        "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 0.0, 0.0]]\nmass = 1.0\n",
    );
    let o = motes(&["check", s(&scene_path)]);
    assert_ok(&o);
    let out = stdout(&o);
    assert!(out.contains("particles: 1 (0 pinned)"), "{out}");
    assert!(out.contains("springs: 0"), "{out}");
    assert!(out.contains("forces: none"), "{out}");
    assert!(out.contains("colliders: none"), "{out}");
}

const TYPO_SCENE: &str = "\
[simulation]
dt = 0.01

[[particles]]
positions = [[0.0, 1.0, 0.0]]
mass = 1.0

[[planes]]
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
restitutoin = 0.5
";

#[test]
fn unknown_key_fails_naming_key_and_file() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("typo.toml", TYPO_SCENE);
    for args in [
        vec!["run", s(&scene_path), "--backend", "cpu"],
        vec!["check", s(&scene_path)],
    ] {
        let err = assert_error_exit(&motes(&args));
        assert!(err.contains("`restitutoin`"), "{args:?}: {err}");
        assert!(
            err.contains(&format!("{}:11:1:", s(&scene_path))),
            "{args:?}: file, line and column: {err}"
        );
    }
}

#[test]
fn out_of_range_value_fails_naming_key_and_file() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write(
        "heavy.toml",
        "[simulation]\ndt = 0.01\n[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nmass = -3.0\n",
    );
    let out = dir.path("state.csv");
    let o = motes(&["run", s(&scene_path), "--backend", "cpu", "--out", s(&out)]);
    let err = assert_error_exit(&o);
    assert!(err.contains("`particles[0].mass` = -3"), "{err}");
    assert!(err.contains("must be > 0"), "{err}");
    assert!(err.contains(s(&scene_path)), "the file is named: {err}");
    assert!(!out.exists(), "no output for a rejected scene");
}

#[test]
fn missing_scene_file_fails_clearly() {
    let dir = TempDir::new("cli");
    let missing = dir.path("no-such-scene.toml");
    let os_message = std::fs::read_to_string(&missing)
        .expect_err("the file does not exist")
        .to_string();
    for args in [
        vec!["run", s(&missing), "--backend", "cpu"],
        vec!["check", s(&missing)],
    ] {
        let o = motes(&args);
        let err = assert_error_exit(&o);
        assert!(err.contains("cannot read scene file"), "{err}");
        assert!(err.contains(s(&missing)), "{err}");
        assert_eq!(
            err.matches(&os_message).count(),
            1,
            "the OS reason, once: {err}"
        );
    }
}

#[test]
fn every_zero_is_rejected() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let out = dir.path("trajectory.csv");
    let o = motes(&[
        "run",
        s(&scene_path),
        "--backend",
        "cpu",
        "--every",
        "0",
        "--out",
        s(&out),
    ]);
    let err = assert_error_exit(&o);
    assert!(err.contains("`--every` = 0"), "{err}");
    assert!(err.contains(">= 1"), "{err}");
}

#[test]
fn every_without_out_is_rejected() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let o = motes(&["run", s(&scene_path), "--backend", "cpu", "--every", "5"]);
    let err = assert_error_exit(&o);
    assert!(err.contains("--every"), "{err}");
    assert!(err.contains("--out"), "{err}");
}

#[test]
fn unwritable_output_fails_naming_the_path() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    let out = dir.path("no-such-dir").join("state.csv");
    let o = motes(&["run", s(&scene_path), "--backend", "cpu", "--out", s(&out)]);
    let err = assert_error_exit(&o);
    assert!(err.contains(s(&out)), "{err}");
}

#[test]
fn bad_command_line_is_a_usage_error_not_a_panic() {
    let dir = TempDir::new("cli");
    let scene_path = dir.write("springs.toml", SPRING_SCENE);
    for args in [
        vec!["run"],
        vec!["run", s(&scene_path), "--steps", "-1"],
        vec!["run", s(&scene_path), "--backend", "abacus"],
        vec!["frobnicate"],
    ] {
        let o = motes(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn help_mentions_every_option() {
    let o = motes(&["--help"]);
    assert_ok(&o);
    let top = stdout(&o);
    assert!(top.contains("run"), "{top}");
    assert!(top.contains("check"), "{top}");

    let o = motes(&["run", "--help"]);
    assert_ok(&o);
    let run = stdout(&o);
    for option in ["--steps", "--backend", "--out", "--every"] {
        assert!(
            run.contains(option),
            "`motes run --help` lacks {option}:\n{run}"
        );
    }
    for backend in ["auto", "cpu", "gpu"] {
        assert!(
            run.contains(backend),
            "`motes run --help` lacks {backend}:\n{run}"
        );
    }
}

#[test]
fn example_scenes_run_and_stay_finite() {
    let scenes_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes");
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&scenes_dir)
        .expect("examples/scenes exists")
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    assert!(!scenes.is_empty(), "no scenes in {}", scenes_dir.display());

    let dir = TempDir::new("cli");
    for scene_path in &scenes {
        let name = scene_path.file_stem().unwrap().to_string_lossy();
        let scene = motes::scene::file::load(scene_path)
            .unwrap_or_else(|e| panic!("{}: {e}", scene_path.display()));

        let o = motes(&["check", s(scene_path)]);
        assert_ok(&o);
        let particles = format!("particles: {} ", scene.particle_count());
        assert!(stdout(&o).contains(&particles), "{name}: {}", stdout(&o));

        let out = dir.path(&format!("{name}.csv"));
        let o = motes(&[
            "run",
            s(scene_path),
            "--backend",
            "cpu",
            "--steps",
            "50",
            "--out",
            s(&out),
        ]);
        assert_ok(&o);
        let (header, rows) = read_csv(&out);
        // A fluid's density and pressure follow the velocity.
        let fluid = scene
            .interaction
            .is_some_and(|i| matches!(i.law.kind(), "sph" | "wcsph"));
        let expected = if fluid {
            "id,x,y,z,vx,vy,vz,density,pressure"
        } else {
            "id,x,y,z,vx,vy,vz"
        };
        assert_eq!(header, expected, "{name}");
        assert_eq!(
            rows.len(),
            scene.particle_count(),
            "{name}: one row per particle"
        );
        for (i, row) in rows.iter().enumerate() {
            assert_eq!(row[0], i.to_string(), "{name}: id column");
            for v in &row[1..] {
                assert!(f32_field(v).is_finite(), "{name}, particle {i}: {row:?}");
            }
        }
    }
}

/// `motes plan --wgsl` prints what the GPU compiles: one module per distinct kernel of the
/// plan, in first-use order, each exactly the generator's text, each valid WGSL with its
/// kernel's entry point (per pass and fused, on a scene with springs and planes and on an
/// implicit one, whose solve is several kernels).
#[test]
fn plan_wgsl_prints_every_kernel_module() {
    use motes::engine::gpu::wgsl;
    use motes::plan::kernel;
    use motes::plan::Kernels;
    let root = env!("CARGO_MANIFEST_DIR");
    let cloth = format!("{root}/examples/scenes/cloth.toml");
    let dir = TempDir::new("cli");
    let implicit = std::fs::read_to_string(&cloth)
        .unwrap()
        .replace("integrator = \"rk4\"", "integrator = \"implicit_euler\"");
    assert!(implicit.contains("implicit_euler"));
    let implicit = dir.write("implicit.toml", &implicit);
    for path in [PathBuf::from(&cloth), implicit] {
        let scene = motes::scene::file::load(&path).unwrap();
        for (flag, kernels) in [("fused", Kernels::Fused), ("per_pass", Kernels::PerPass)] {
            let out = motes(&["plan", path.to_str().unwrap(), "--wgsl", "--kernels", flag]);
            assert!(out.status.success(), "{}", stderr(&out));
            let text = stdout(&out);
            let plan = motes::plan::lower(&scene).plan.with_kernels(kernels);
            let expected = kernel::distinct(&plan);
            let chunks: Vec<&str> = text.split("// ==== kernel ").skip(1).collect();
            assert_eq!(
                chunks.len(),
                expected.len(),
                "{flag}: one module per kernel"
            );
            for (chunk, k) in chunks.iter().zip(&expected) {
                let (head, module) = chunk.split_once(" ====\n").unwrap();
                assert!(head.starts_with(&k.label()), "{flag}: {head} is not {k}");
                assert_eq!(
                    module.trim_end(),
                    wgsl::module(*k, plan.fixed).trim_end(),
                    "{flag} {k}"
                );
                let parsed = naga::front::wgsl::parse_str(module)
                    .unwrap_or_else(|e| panic!("{flag} {k}: {}", e.emit_to_string(module)));
                assert!(
                    parsed
                        .entry_points
                        .iter()
                        .any(|e| e.name == k.entry_point()),
                    "{flag}: module of {k} has no entry point {}",
                    k.entry_point()
                );
            }
        }
    }
}

/// One CSV line's fields: commas inside double quotes belong to the field, `""` is a quote.
fn csv_fields(line: &str) -> Vec<String> {
    let (mut fields, mut field, mut quoted) = (Vec::new(), String::new(), false);
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => fields.push(std::mem::take(&mut field)),
            _ => field.push(c),
        }
    }
    fields.push(field);
    fields
}

/// The rows of scaling.csv as header-keyed maps.
fn scaling_rows(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(dir.join("scaling.csv")).unwrap();
    let mut lines = text.lines();
    let header = csv_fields(lines.next().unwrap());
    lines
        .map(|l| {
            let fields = csv_fields(l);
            assert_eq!(fields.len(), header.len(), "{l}");
            header.iter().cloned().zip(fields).collect()
        })
        .collect()
}

/// `motes bench SCENE --particles ... --out DIR` on the CPU: the rain resampled to 300 and
/// 3,000 particles, a row each in scaling.csv with the counts, the steps, time per step and
/// particle-steps/s consistent with each other, the copy ceiling and the step's fraction of
/// it; scaling.png is the labelled figure (a title strip and a footer strip with ink).
#[test]
fn bench_particles_writes_scaling_csv_and_figure() {
    let dir = TempDir::new("cli-scaling");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/rain.toml");
    let out = dir.path("scaling");
    let o = motes(&[
        "bench",
        s(&scene),
        "--particles",
        "3e2,3000",
        "--steps",
        "5",
        "--warmup",
        "1",
        "--backend",
        "cpu",
        "--out",
        s(&out),
    ]);
    assert_ok(&o);
    let rows = scaling_rows(&out);
    assert_eq!(rows.len(), 2);
    for (row, n) in rows.iter().zip([300u64, 3000]) {
        assert_eq!(row["scene"], "rain.toml");
        assert_eq!(row["target_particles"], n.to_string());
        assert_eq!(row["particles"], n.to_string());
        assert_eq!(row["engine"], "cpu");
        assert!(row["adapter"].starts_with("CPU: "), "{row:?}");
        assert_eq!(row["steps"], "5");
        let f = |k: &str| {
            row[k]
                .parse::<f64>()
                .unwrap_or_else(|_| panic!("{k}: {row:?}"))
        };
        let per = f("seconds") / 5.0;
        assert!(
            (f("ms_per_step") / (1e3 * per) - 1.0).abs() < 1e-4,
            "{row:?}"
        );
        assert!(
            (f("particle_steps_per_s") * per / n as f64 - 1.0).abs() < 1e-4,
            "{row:?}"
        );
        assert!(
            f("copy_gb_per_s") > 0.0 && f("fraction_of_copy") > 0.0,
            "{row:?}"
        );
        assert!(
            (f("copy_particle_steps_per_s") * f("copy_ms_per_step") / 1e3 / n as f64 - 1.0).abs()
                < 1e-3,
            "{row:?}"
        );
        assert_eq!(row["error"], "");
    }
    let png = image::open(out.join("scaling.png")).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (1200, 520));
    let dark = |y0: u32, y1: u32| {
        (y0..y1)
            .flat_map(|y| (0..png.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| png.get_pixel(x, y).0.iter().map(|&c| c as u32).sum::<u32>() < 400)
            .count()
    };
    assert!(dark(0, 28) > 100, "the title strip is blank");
    assert!(dark(500, 520) > 50, "the footer strip is blank");
}

/// `--particles` takes whole counts in 1..=2^30, and needs `--out`; `--out` needs
/// `--particles`; `--fps` is held to 1..=50: each an error naming the option, never a panic.
#[test]
fn bench_particles_and_render_fps_errors() {
    let dir = TempDir::new("cli-scaling-bad");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/rain.toml");
    let out = dir.path("x");
    for (value, shown) in [
        ("1e3,abc", "abc"),
        ("0", "0"),
        ("2.5", "2.5"),
        ("1e12", "1e12"),
    ] {
        let o = motes(&[
            "bench",
            s(&scene),
            "--particles",
            value,
            "--out",
            s(&out),
            "--backend",
            "cpu",
        ]);
        let err = assert_error_exit(&o);
        assert!(
            err.contains(&format!("`--particles` = {shown}")) && err.contains("1..=1073741824"),
            "{value}: {err}"
        );
    }
    for args in [
        vec!["bench", s(&scene), "--particles", "100"],
        vec!["bench", s(&scene), "--out", s(&out)],
    ] {
        let o = motes(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("--out") && err.contains("--particles"),
            "{err}"
        );
    }
    for fps in ["0", "51", "nan"] {
        let o = motes(&[
            "render",
            s(&scene),
            "--out",
            s(&out),
            "--gif",
            "--fps",
            fps,
            "--backend",
            "cpu",
        ]);
        let err = assert_error_exit(&o);
        assert!(
            err.contains("`--fps`") && err.contains("1..=50"),
            "{fps}: {err}"
        );
    }
    assert!(dir.entries().is_empty(), "{:?}", dir.entries());
}
