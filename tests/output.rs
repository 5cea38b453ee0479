//! `motes run --out`: the files other programs read, read back by those programs (NumPy's
//! `numpy.load`, not motes' own parser), with the values compared bit for bit against the
//! engine's state; the temporary-file-and-rename that keeps a failed run from truncating the
//! target; and the errors for an extension or an `--every` the format cannot hold.
//!
//! Where python3 with numpy is missing the NumPy test says SKIPPED on the terminal and
//! passes, unless `MOTES_REQUIRE_NUMPY=1` (CI sets it, and installs numpy), where it fails.

mod common;

use std::path::{Path, PathBuf};

use common::{cpu_fused, motes, TempDir};
use motes::scene::file::load;

/// Runs `python3 -c script args...`: its stdout, or `None` where python3 or numpy is missing
/// (then SKIPPED is printed; with MOTES_REQUIRE_NUMPY=1 that is a failure).
fn numpy(script: &str, args: &[&Path]) -> Option<String> {
    let has = std::process::Command::new("python3")
        .args(["-c", "import numpy"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        assert!(
            std::env::var_os("MOTES_REQUIRE_NUMPY").is_none(),
            "MOTES_REQUIRE_NUMPY is set but python3 with numpy is missing"
        );
        eprintln!("motes-test: SKIPPED: python3 with numpy is missing (pip install numpy)");
        return None;
    }
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn fountain() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/fountain.toml")
}

/// The final state as `.npy`: `numpy.load` reads a structured array of shape (N,) with the
/// fields id, x, y, z, vx, vy, vz and mass (u4 and f4, little-endian), and every value has
/// the bits of the CPU engine's state after the same steps (the fountain, 50 steps: moving
/// particles, some on the ground); the directory holds only the file afterwards.
#[test]
fn npy_state_is_what_numpy_loads_bit_for_bit() {
    let dir = TempDir::new("output-npy");
    let out = dir.0.join("state.npy");
    let scene_path = fountain();
    let (ok, _, err) = motes(&[
        "run",
        scene_path.to_str().unwrap(),
        "--steps",
        "50",
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(err.contains("wrote"), "{err}");
    assert_eq!(dir.entries(), ["state.npy"]);
    let scene = load(&scene_path).unwrap();
    let mut engine = cpu_fused(&scene);
    engine.step(50).unwrap();
    let state = engine.particles().unwrap();
    let script = "import sys, numpy as np\n\
                  a = np.load(sys.argv[1])\n\
                  print(a.shape[0], ','.join(a.dtype.names), ','.join(a.dtype[k].str for k in a.dtype.names))\n\
                  for row in a.view(np.uint32).reshape(a.shape[0], 8):\n\
                  \x20   print(' '.join('%08x' % v for v in row))\n";
    let Some(text) = numpy(script, &[&out]) else {
        return;
    };
    let mut lines = text.lines();
    let head = lines.next().unwrap();
    assert_eq!(
        head,
        format!(
            "{} id,x,y,z,vx,vy,vz,mass <u4,<f4,<f4,<f4,<f4,<f4,<f4,<f4",
            state.len()
        )
    );
    let mut rows = 0;
    for (i, (line, p)) in lines.zip(&state).enumerate() {
        let mut expect = vec![format!("{i:08x}")];
        for v in p.position.iter().chain(&p.velocity).chain([&p.mass]) {
            expect.push(format!("{:08x}", v.to_bits()));
        }
        assert_eq!(line, expect.join(" "), "particle {i}");
        rows += 1;
    }
    assert_eq!(rows, state.len());
}

/// A run that fails (explicit Euler on a spring at h omega = 100 goes non-finite) leaves the
/// file already under the target name as it was, and no temporary file behind.
#[test]
fn a_failed_run_leaves_the_target_untouched() {
    let dir = TempDir::new("output-failed");
    let scene = dir.0.join("blows_up.toml");
    // k = m (omega / h)^2 / 2 with omega h = 100: |1 - i h omega| > 1 grows every step.
    std::fs::write(
        &scene,
        "[simulation]\ndt = 0.1\nsteps = 60\nintegrator = \"euler\"\n\n\
         [[particles]]\npositions = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.5]]\nmass = 1.0\n\n\
         [[springs]]\npairs = [[0, 1]]\nks = 500000.0\nkd = 0.0\nrest_length = 1.0\n",
    )
    .unwrap();
    for name in ["state.npy", "state.csv"] {
        let out = dir.0.join(name);
        std::fs::write(&out, "the last good result\n").unwrap();
        let (ok, _, err) = motes(&[
            "run",
            scene.to_str().unwrap(),
            "--backend",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!ok, "{name}: the run should fail: {err}");
        assert!(
            err.contains("not finite") || err.contains("non-finite"),
            "{err}"
        );
        assert_eq!(
            std::fs::read_to_string(&out).unwrap(),
            "the last good result\n",
            "{name}"
        );
    }
    assert_eq!(dir.entries(), ["blows_up.toml", "state.csv", "state.npy"]);
}

/// An extension motes does not write, or a trajectory to a state format: an error naming
/// `--out`, the path and what is allowed, and nothing written.
#[test]
fn out_formats_it_cannot_write_are_errors() {
    let dir = TempDir::new("output-bad");
    let scene = fountain();
    for (args, expect) in [
        (vec!["--out", "x.vtk"], "a file ending in .csv"),
        (vec!["--out", "noextension"], "a file ending in .csv"),
        (
            vec!["--every", "5", "--out", "x.npy"],
            "a trajectory (--every) goes to a .csv file",
        ),
    ] {
        let args: Vec<String> = args
            .iter()
            .map(|a| {
                if a.starts_with('x') || *a == "noextension" {
                    dir.0.join(a).to_string_lossy().into_owned()
                } else {
                    a.to_string()
                }
            })
            .collect();
        let mut all = vec![
            "run",
            scene.to_str().unwrap(),
            "--steps",
            "2",
            "--backend",
            "cpu",
        ];
        all.extend(args.iter().map(String::as_str));
        let (ok, _, err) = motes(&all);
        assert!(!ok, "{args:?} succeeded");
        assert!(
            err.contains("`--out`") && err.contains(expect),
            "{args:?}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(dir.entries().is_empty(), "{:?}", dir.entries());
}
