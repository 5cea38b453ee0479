//! The readers other programs use, run from the tests: python3 with numpy, vtk, meshio or
//! Pillow. Where one is missing a test says SKIPPED on the terminal and passes, unless
//! `MOTES_REQUIRE_READERS=1` (CI sets it, after pip-installing them), where it fails.
#![allow(dead_code)]

use std::path::Path;

/// Runs `python3 -c script args...` and returns its stdout, or `None` where python3 or one
/// of `modules` is missing (SKIPPED is printed; with MOTES_REQUIRE_READERS=1 that is a
/// failure).
pub fn python(modules: &[&str], script: &str, args: &[&Path]) -> Option<String> {
    let import = format!("import {}", modules.join(", "));
    let has = std::process::Command::new("python3")
        .args(["-c", &import])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        assert!(
            std::env::var_os("MOTES_REQUIRE_READERS").is_none(),
            "MOTES_REQUIRE_READERS is set but python3 cannot `{import}`"
        );
        eprintln!(
            "motes-test: SKIPPED: python3 cannot `{import}` (pip install {})",
            modules.join(" ")
        );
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
