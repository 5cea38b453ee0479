//! `motes plan`, `motes parity` and `motes bench` through the built binary.

mod common;

fn motes(args: &[&str]) -> (bool, String, String) {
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

fn scene(name: &str) -> String {
    format!("{}/examples/scenes/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn plan_prints_passes_workgroups_and_buffers() {
    let (ok, out, err) = motes(&["plan", &scene("rain.toml")]);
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
