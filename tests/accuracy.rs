//! `motes accuracy` (what accuracy costs in time): its errors against closed forms, its
//! observed orders on smooth scenes, its files and its option errors.

mod common;

use std::process::Command;

use common::TempDir;
use glam::{DVec3, Vec3};
use motes::engine::cpu::CpuEngine;
use motes::plan::lower;
use motes::scene::{Attractor, Integrator, ParticleInit};
use motes::study::accuracy::{self, Sweep};
use motes::{Engine, Scene};

/// A projectile with linear drag and wind: x'' = g - c (x' - w), c = kd / m, whose closed
/// form is v(t) = u + (v0 - u) e^(-ct) with u = w + g / c, x(t) = x0 + u t + (v0 - u)(1 -
/// e^(-ct)) / c.
fn drag_scene() -> (Scene, impl Fn(f64) -> DVec3) {
    let (x0, v0) = (DVec3::new(0.0, 1.0, 0.0), DVec3::new(3.0, 4.0, 0.5));
    let (g, w) = (DVec3::new(0.0, -9.81, 0.0), DVec3::new(1.0, 0.0, -0.5));
    let (m, kd) = (0.5f32, 0.2f32);
    let scene = Scene::builder()
        .dt(0.01)
        .steps(200)
        .integrator(Integrator::Rk4)
        .particle(ParticleInit::new(x0.as_vec3(), m).with_velocity(v0.as_vec3()))
        .gravity(g.as_vec3())
        .drag(kd, w.as_vec3())
        .build()
        .unwrap();
    let c = kd as f64 / m as f64;
    let u = w + g / c;
    let closed = move |t: f64| x0 + u * t + (v0 - u) * (1.0 - (-c * t).exp()) / c;
    (scene, closed)
}

fn cpu_make(s: &Scene) -> motes::Result<Box<CpuEngine>> {
    Ok(Box::new(CpuEngine::new(&lower(s))))
}

fn cpu_time(e: &mut CpuEngine, n: u64) -> motes::Result<(f64, &'static str)> {
    let start = std::time::Instant::now();
    e.step(n)?;
    Ok((start.elapsed().as_secs_f64(), "wall clock"))
}

fn run_sweep(
    scene: &Scene,
    sweep: &Sweep,
) -> (accuracy::Reference, accuracy::Scales, Vec<accuracy::Run>) {
    let end = accuracy::end_time(scene);
    let smallest = sweep
        .steps(end)
        .iter()
        .map(|s| s.0)
        .fold(f64::INFINITY, f64::min);
    let (reference, scales) = accuracy::reference(scene, smallest / 4.0).unwrap();
    let runs = accuracy::measure(
        scene,
        sweep,
        "cpu",
        &reference,
        &scales,
        &mut cpu_make,
        &mut cpu_time,
        &mut || {},
    )
    .unwrap();
    (reference, scales, runs)
}

/// The report's error of each run equals the error against the closed form measured directly
/// (the run repeated, its end state compared with x(t) at the time it actually reached, n
/// times its f32 dt), within 1%, for the runs well above the f32 floor (1e-5 of L; the
/// reference's own error, bounded in the report, is far below both).
#[test]
fn report_error_is_the_closed_form_error() {
    let (scene, closed) = drag_scene();
    let sweep = Sweep {
        integrators: vec![
            Integrator::Euler,
            Integrator::SymplecticEuler,
            Integrator::Midpoint,
        ],
        dt: (1e-3, 5e-2),
        points: 4,
        repeats: 1,
        tolerances: vec![],
        descent: Vec::new(),
    };
    let (reference, scales, runs) = run_sweep(&scene, &sweep);
    assert!(
        reference.error_bound < 1e-10,
        "the reference's error bound {:e}",
        reference.error_bound
    );
    let mut compared = 0;
    for run in &runs {
        let e = run.error.expect("stable");
        let s = accuracy::with_step(
            &accuracy::with_integrator(&scene, run.integrator),
            run.dt,
            run.steps,
        );
        let mut engine = CpuEngine::new(&lower(&s));
        engine.step(run.steps).unwrap();
        let p = engine.state()[0];
        let t = run.steps as f64 * s.dt as f64;
        let direct = (Vec3::from_array(p.position).as_dvec3() - closed(t)).length() / scales.length;
        if direct < 1e-5 {
            continue;
        }
        compared += 1;
        assert!(
            (e.x_rms - direct).abs() <= 0.01 * direct,
            "{} at dt {:e}: the report's error {:e}, the closed form's {direct:e}",
            run.integrator.name(),
            run.dt,
            e.x_rms
        );
    }
    assert!(compared >= 8, "only {compared} runs above the floor");
}

/// An orbit of eccentricity 0.5 (G M = 1, a = 1, one period 2 pi), started at a true anomaly
/// of 1 rad (not at perihelion, whose symmetry hides errors).
fn eccentric_orbit() -> Scene {
    let (x, v) = common::eccentric_orbit_start();
    let period = 2.0 * std::f64::consts::PI;
    Scene::builder()
        .dt((period / 1000.0) as f32)
        .steps(1000)
        .particle(ParticleInit::new(x.as_vec3(), 1.0).with_velocity(v.as_vec3()))
        .attractor(Attractor::new(Vec3::ZERO, 1.0))
        .build()
        .unwrap()
}

/// The observed orders of the report are within 0.3 of nominal on smooth scenes: on the
/// orbit symplectic and implicit Euler 1, midpoint and verlet 2, RK4 4; verlet 2 on the drag
/// projectile too (its implicit closing kick keeps linear drag second order); on the drag projectile explicit
/// Euler 1 (on the orbit it spirals out: below 10% error only where its 1e5 and more steps
/// meet the f32 floor) and midpoint 2. Each gets a dt range that starts below 10% error and
/// reaches toward the f32 floor (the orbit's is near 1e-5 of L), so the fit must find where
/// to stop.
#[test]
fn observed_orders_are_nominal_on_smooth_scenes() {
    let orbit = eccentric_orbit();
    let (projectile, _) = drag_scene();
    for (scene, integrator, dt, nominal) in [
        (&orbit, Integrator::SymplecticEuler, (1e-4, 1e-2), 1.0),
        (&orbit, Integrator::ImplicitEuler, (2e-4, 4e-3), 1.0),
        (&orbit, Integrator::Midpoint, (1e-4, 3e-2), 2.0),
        (&orbit, Integrator::Rk4, (2e-3, 1e-1), 4.0),
        (&orbit, Integrator::Verlet, (1e-4, 3e-2), 2.0),
        (&projectile, Integrator::Verlet, (2e-3, 1e-1), 2.0),
        (&projectile, Integrator::Euler, (1e-3, 5e-2), 1.0),
        (&projectile, Integrator::Midpoint, (2e-3, 1e-1), 2.0),
    ] {
        let sweep = Sweep {
            integrators: vec![integrator],
            dt,
            points: 7,
            repeats: 1,
            tolerances: vec![],
            descent: Vec::new(),
        };
        let (_, _, runs) = run_sweep(scene, &sweep);
        let summary = accuracy::summarise("cpu", integrator, &runs);
        let (order, lo, hi) = summary
            .order
            .unwrap_or_else(|| panic!("{}: no order fitted: {runs:#?}", integrator.name()));
        assert!(
            (order - nominal).abs() <= 0.3,
            "{}: observed order {order:.3} over {lo:e}..{hi:e} s, nominal {nominal}",
            integrator.name()
        );
    }
}

/// Where the error stops falling (the f32 floor), the fit stops: RK4 on the drag projectile
/// is at the floor over the whole range, so no order is claimed, and the floor is the
/// smallest error reached.
#[test]
fn no_order_is_claimed_at_the_f32_floor() {
    let (scene, _) = drag_scene();
    let sweep = Sweep {
        integrators: vec![Integrator::Rk4],
        dt: (1e-3, 1e-2),
        points: 4,
        repeats: 1,
        tolerances: vec![],
        descent: Vec::new(),
    };
    let (_, _, runs) = run_sweep(&scene, &sweep);
    let summary = accuracy::summarise("cpu", Integrator::Rk4, &runs);
    let smallest = runs
        .iter()
        .map(|r| r.error.unwrap().x_rms)
        .fold(f64::INFINITY, f64::min);
    assert!(smallest < 1e-6, "RK4's smallest error {smallest:e}");
    assert_eq!(summary.floor.map(|f| f.0), Some(smallest));
    assert!(summary.order.is_none(), "{summary:?}");
    // Every target is reached by the cheapest run that meets it.
    let cheapest = runs
        .iter()
        .filter(|r| r.error.unwrap().x_rms <= 1e-6)
        .map(|r| r.seconds)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(summary.reach[2].map(|r| r.0), Some(cheapest));
}

const DRAG_TOML: &str = "[simulation]\ndt = 0.01\nsteps = 100\nintegrator = \"rk4\"\n\n\
[[particles]]\npositions = [[0.0, 1.0, 0.0]]\nvelocities = [[3.0, 4.0, 0.5]]\nmass = 0.5\n\n\
[gravity]\ng = [0.0, -9.81, 0.0]\n\n[drag]\nkd = 0.2\nwind = [1.0, 0.0, -0.5]\n";

fn motes(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_motes"))
        .args(args)
        .output()
        .expect("run the motes binary")
}

/// `motes accuracy` writes the CSV (a row per run, rk45's one per tolerance), the tables and
/// the figure: a PNG of the requested size with coloured (series) pixels in both panels.
#[test]
fn accuracy_writes_the_csv_tables_and_figure() {
    let dir = TempDir::new("accuracy-files");
    let scene = dir.0.join("drag.toml");
    std::fs::write(&scene, DRAG_TOML).unwrap();
    let out = dir.0.join("out");
    let o = motes(&[
        "accuracy",
        scene.to_str().unwrap(),
        "--integrators",
        "euler,midpoint,rk4,rk45",
        "--dt",
        "1e-3..1e-2",
        "--points",
        "3",
        "--tolerances",
        "1e-4,1e-6",
        "--repeats",
        "1",
        "--size",
        "900x360",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let csv = std::fs::read_to_string(out.join("accuracy.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    // Three steps for each fixed-step integrator, one run per tolerance for rk45.
    assert_eq!(rows.len(), 11, "{csv}");
    assert!(
        csv.starts_with("backend,integrator,tolerance,dt,steps,"),
        "{csv}"
    );
    assert_eq!(
        rows.iter()
            .filter(|r| r.starts_with("cpu,rk45,1e-4,") || r.starts_with("cpu,rk45,1e-6,"))
            .count(),
        2,
        "{csv}"
    );
    let md = std::fs::read_to_string(out.join("accuracy.md")).unwrap();
    assert!(
        md.contains("Reference: the same scene on the CPU engine in f64, rk4")
            && md.contains("observed order")
            && md.contains("| cpu | midpoint | 2."),
        "{md}"
    );
    let img = image::open(out.join("accuracy.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (900, 360));
    let coloured = |x0: u32, x1: u32| {
        (x0..x1)
            .flat_map(|x| (0..360).map(move |y| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get_pixel(x, y).0;
                let (lo, hi) = (p.iter().min().unwrap(), p.iter().max().unwrap());
                hi - lo > 60
            })
            .count()
    };
    let (left, right) = (coloured(0, 450), coloured(450, 900));
    assert!(
        left > 500 && right > 500,
        "coloured pixels: {left} and {right}"
    );
}

/// Bad options: each a non-zero exit naming the option, the value and what is allowed.
#[test]
fn accuracy_rejects_bad_options() {
    let dir = TempDir::new("accuracy-bad");
    let scene = dir.0.join("drag.toml");
    std::fs::write(&scene, DRAG_TOML).unwrap();
    let s = scene.to_str().unwrap();
    let out = dir.0.join("out");
    let o = out.to_str().unwrap();
    for (args, expect) in [
        (vec!["--dt", "1e-2..1e-3"], "`--dt` = 1e-2..1e-3: MIN..MAX"),
        (vec!["--dt", "1e-3..1e-3"], "`--dt` = 1e-3..1e-3"),
        (vec!["--dt", "0..1e-3"], "`--dt` = 0..1e-3"),
        (vec!["--dt", "fast"], "`--dt` = fast"),
        (vec!["--points", "1"], "`--points` = 1: at least 2"),
        (vec!["--repeats", "0"], "`--repeats` = 0: at least 1"),
        (
            vec!["--integrators", "rk5"],
            "`--integrators` = rk5: a comma-separated list of euler",
        ),
        (
            vec!["--tolerances", "1e-6,-1"],
            "`--tolerances` = -1: relative tolerances > 0",
        ),
        (vec!["--tolerances", "0"], "`--tolerances` = 0"),
        (
            vec!["--descent-iterations", "0"],
            "`--descent-iterations` = 0: block descent's sweeps a step, each in 1..=10000",
        ),
        (
            vec!["--descent-iterations", "5,many"],
            "`--descent-iterations` = many",
        ),
    ] {
        let mut all = vec!["accuracy", s, "--out", o];
        all.extend(&args);
        let r = motes(&all);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{args:?} succeeded");
        assert!(err.contains(expect), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// rk45's error follows its tolerance: on the orbit, over rtol 1e-3 to 1e-6 (above the f32
/// floor), the slope of log error against log rtol is within 0.5 of 1 between each pair, and
/// the work grows as the tolerance tightens.
#[test]
fn rk45_error_follows_its_tolerance() {
    let mut orbit = eccentric_orbit();
    orbit.tolerance.atol = 1e-9;
    let sweep = Sweep {
        integrators: vec![Integrator::Rk45],
        dt: (2e-3, 0.2 * std::f64::consts::PI),
        points: 2,
        repeats: 1,
        tolerances: vec![1e-3, 1e-4, 1e-5, 1e-6],
        descent: Vec::new(),
    };
    let (_, _, runs) = run_sweep(&orbit, &sweep);
    assert_eq!(runs.len(), 4);
    for pair in runs.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let (ea, eb) = (a.error.unwrap().x_rms, b.error.unwrap().x_rms);
        let slope = (ea / eb).log10() / (a.tolerance.unwrap() / b.tolerance.unwrap()).log10();
        eprintln!(
            "rk45 rtol {:e}: error {ea:.3e}, {} evaluations, {} rejected; slope to {:e}: {slope:.2}",
            a.tolerance.unwrap(),
            a.evaluations,
            a.rejected,
            b.tolerance.unwrap()
        );
        assert!(
            (0.5..=1.5).contains(&slope),
            "slope {slope} between {a:?} and {b:?}"
        );
        assert!(
            b.evaluations > a.evaluations,
            "no more work for a tighter tolerance"
        );
    }
}

/// A small hanging cloth (8 x 8, bend springs, damping and drag; k h^2 / m = 0.02 at 1 ms).
fn small_cloth() -> Scene {
    motes::scene::file::parse(
        "[simulation]\ndt = 0.001\nsteps = 100\nintegrator = \"implicit_euler\"\n\n\
         [[particles]]\n\
         grid = { origin = [0.0, 1.0, 0.0], u = [0.1, 0.0, 0.0], v = [0.0, 0.0, 0.1], nu = 8, nv = 8 }\n\
         mass = 0.01\n\
         springs = { ks = 200.0, kd = 0.5, structural = true, shear = true, bend = true }\n\
         pinned = [[0, 0], [7, 0]]\n\n\
         [gravity]\ng = [0.0, -9.81, 0.0]\n\n[drag]\nkd = 0.001\n",
        "small cloth",
    )
    .unwrap()
}

/// Block descent in the sweep: one run per sweep count at every step, its work the steps
/// times the sweeps, and at 40 sweeps (each sweep contracts the step's error by about
/// k h^2 / m = 0.02 here, so the step is converged) it is backward Euler: first order in dt,
/// its error falling at least 3x over the 4x range of dt, and within 25% of CG's at each dt
/// (CG takes the linearised step and one Newton correction solved to 1e-2, backward Euler
/// only to that forcing term; measured 5% apart). A position iterate, whose f32 rounding puts
/// ulp(|x|) / h into v, failed this: its error grew as dt fell.
#[test]
fn block_descent_runs_beside_cg_and_is_backward_euler() {
    let scene = small_cloth();
    let sweep = Sweep {
        integrators: vec![Integrator::ImplicitEuler],
        dt: (2.5e-4, 1e-3),
        points: 3,
        repeats: 1,
        tolerances: vec![],
        descent: vec![2, 40],
    };
    assert_eq!(
        sweep.methods().iter().map(|m| m.name()).collect::<Vec<_>>(),
        ["implicit_euler", "block_descent x2", "block_descent x40"]
    );
    let (_, _, runs) = run_sweep(&scene, &sweep);
    assert_eq!(runs.len(), 9, "{runs:#?}");
    let cg: Vec<&accuracy::Run> = runs.iter().filter(|r| r.descent.is_none()).collect();
    for r in runs.iter().filter(|r| r.descent.is_some()) {
        assert_eq!(r.evaluations, r.steps * r.descent.unwrap() as u64);
        assert_eq!(r.cg_iterations, 0);
    }
    for r in runs.iter().filter(|r| r.descent == Some(40)) {
        let twin = cg.iter().find(|c| c.steps == r.steps).unwrap();
        let (e, e_cg) = (r.error.unwrap().x_rms, twin.error.unwrap().x_rms);
        assert!(
            (e - e_cg).abs() <= 0.25 * e_cg,
            "dt {:e}: block descent x40 {e:e}, cg {e_cg:e}",
            r.dt
        );
    }
    let x40: Vec<f64> = runs
        .iter()
        .filter(|r| r.descent == Some(40))
        .map(|r| r.error.unwrap().x_rms)
        .collect();
    assert!(x40[2] * 3.0 <= x40[0], "errors by falling dt: {x40:?}");
    let summary = accuracy::summarise("cpu", accuracy::Method::descent(40), &runs);
    let (order, ..) = summary.order.expect("an order for block descent x40");
    assert!((order - 1.0).abs() <= 0.3, "observed order {order}");
}
