//! What accuracy costs in time (`motes accuracy`): a scene run to its end time under each
//! integrator at time steps spread logarithmically over a range, each run's error measured
//! against an f64 reference of the same scene, beside the work (force evaluations, steps) and
//! the time it took: the numbers of a work-precision diagram (Hairer and Wanner's
//! precision-against-work plots).
//!
//! - **The reference** is the same scene on the CPU engine in f64 ([`CpuEngine<f64>`], the
//!   same pass functions, not a second physics), under RK4 at a step 4 times below the
//!   sweep's smallest (or what the stability advisor allows, if less). Its own error is bounded
//!   without assuming an order: it is run at that step h and at 2h, and for a method of any
//!   order p >= 1 the error of the h run is at most |y(h) - y(2h)| / (2^p - 1) <= |y(h) -
//!   y(2h)|. The report gives that bound and how far below the smallest measured error it is.
//! - **The error** of a run is, over the particles that move (pinned ones are left out), the
//!   RMS and the maximum of |x - x_ref| / L and of |v - v_ref| / V at the end time. L is the
//!   scene's length scale: the largest extent (over the axes) of the bounding box of every
//!   particle over 65 states along the reference run (the start, the end and 63 between:
//!   an orbit's start and end alone would give nearly nothing), or 1 m if nothing extends
//!   or moves. V is the largest speed over the same states, or L / T.
//! - **The end time** is the scene's `steps` times its `dt`. Each run's step is T / n for a
//!   whole number of steps n, rounded to f32 as every scene's dt is: its end time differs
//!   from T by at most n ulps of dt (relative 6e-8), which is part of the f32 floor.
//! - **The derived numbers** (per backend and integrator, from the position RMS error): the
//!   observed order, the least-squares slope of log error against log dt over the longest
//!   stretch of the sweep, from its large-dt end, where the error is below 10% and each step
//!   down in dt lowers it with a local slope of at least half the first step's, and at least
//!   0.5 (where the error stops falling at its rate, the f32 floor is near); the floor, the
//!   smallest error the sweep reached and its dt; and for each of 1e-2, 1e-4 and 1e-6 the
//!   cheapest run that reached it.
//! - **Block descent** (`implicit_euler` by vertex block descent, [`Method::descent`]) runs
//!   beside the integrators wherever the sweep has `implicit_euler` and the scene has springs,
//!   once per sweep count of [`Sweep::descent`]: the same backward-Euler step as CG's,
//!   solved to a fixed number of Gauss-Seidel sweeps, so the figure shows what each sweep
//!   count buys. Its work is one evaluation per sweep (each sweep evaluates every particle's
//!   springs and forces once); the plain `implicit_euler` runs solve by CG.

use crate::engine::cpu::CpuEngine;
use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::layout::Particle;
use crate::scene::{ImplicitSolver, Integrator, Scene};

/// What a run steps by: an integrator (`implicit_euler` solving by CG), or `implicit_euler`
/// by block descent at a number of sweeps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Method {
    pub integrator: Integrator,
    /// Block descent's sweeps a step (`None`: the integrator alone, CG for implicit_euler).
    pub descent: Option<u32>,
}

impl From<Integrator> for Method {
    fn from(integrator: Integrator) -> Self {
        Method {
            integrator,
            descent: None,
        }
    }
}

impl Method {
    /// `implicit_euler` by block descent at `iterations` sweeps a step.
    pub fn descent(iterations: u32) -> Method {
        Method {
            integrator: Integrator::ImplicitEuler,
            descent: Some(iterations),
        }
    }
    /// The name in tables and legends: the integrator's, or `block_descent x N`.
    pub fn name(&self) -> String {
        match self.descent {
            None => self.integrator.name().to_string(),
            Some(n) => format!("block_descent x{n}"),
        }
    }
    /// The solver column of the CSV: `cg` or `block_descent` for implicit_euler, empty for
    /// the others.
    pub fn solver(&self) -> &'static str {
        match (self.integrator, self.descent) {
            (Integrator::ImplicitEuler, None) => "cg",
            (_, Some(_)) => "block_descent",
            _ => "",
        }
    }
    /// The scene under this method.
    pub fn apply(&self, scene: &Scene) -> Scene {
        let mut s = with_integrator(scene, self.integrator);
        match self.descent {
            Some(n) => {
                s.solver.method = ImplicitSolver::BlockDescent;
                s.solver.iterations = n;
            }
            None => s.solver.method = ImplicitSolver::Cg,
        }
        s
    }
}

/// The error targets of the summary.
pub const TARGETS: [f64; 3] = [1e-2, 1e-4, 1e-6];

/// What a sweep runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    pub integrators: Vec<Integrator>,
    /// The smallest and largest time step, seconds (min < max).
    pub dt: (f64, f64),
    /// Time steps over the range, >= 2.
    pub points: u32,
    /// Timed runs of each point (the median is reported), >= 1.
    pub repeats: u32,
    /// `rk45`'s relative tolerances, each one run (atol the scene's), with the output interval
    /// the sweep's largest dt: the controller, not the interval, sets its steps.
    pub tolerances: Vec<f64>,
    /// Block descent's sweep counts, each one run at every step of the sweep where the
    /// sweep has `implicit_euler` (empty: none).
    pub descent: Vec<u32>,
}

/// What `--descent-iterations` allows, for its errors.
pub fn descent_allowed() -> String {
    format!(
        "block descent's sweeps a step, each in 1..={}, comma-separated, or none",
        crate::scene::MAX_DESCENT_ITERATIONS
    )
}

/// Block descent's default sweep counts (scenes with springs).
pub const DESCENT: [u32; 3] = [5, 20, 80];

/// `rk45`'s default tolerances.
pub const TOLERANCES: [f64; 5] = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7];

impl Sweep {
    /// Every integrator, from the scene's dt / 16 to its dt, 5 points, 3 repeats.
    pub fn default_for(scene: &Scene) -> Sweep {
        let dt = scene.dt as f64;
        Sweep {
            integrators: Integrator::ALL.to_vec(),
            dt: (dt / 16.0, dt),
            points: 5,
            repeats: 3,
            tolerances: TOLERANCES.to_vec(),
            descent: if scene.springs.is_empty() {
                Vec::new()
            } else {
                DESCENT.to_vec()
            },
        }
    }

    /// The methods run: the integrators in order, each followed, for `implicit_euler`, by
    /// block descent at each of [`Sweep::descent`].
    pub fn methods(&self) -> Vec<Method> {
        let mut out = Vec::new();
        for &i in &self.integrators {
            out.push(Method::from(i));
            if i == Integrator::ImplicitEuler {
                out.extend(self.descent.iter().map(|&n| Method::descent(n)));
            }
        }
        out
    }

    /// Rejects what cannot be swept, naming the option, its value and what is allowed.
    pub fn validate(&self) -> Result<()> {
        let bad = |option: &str, value: String, allowed: &str| Error::Option {
            option: option.into(),
            value,
            allowed: allowed.into(),
        };
        let (lo, hi) = self.dt;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo < hi) {
            return Err(bad(
                "--dt",
                format!("{lo}..{hi}"),
                "MIN..MAX in seconds with 0 < MIN < MAX",
            ));
        }
        if self.points < 2 {
            return Err(bad("--points", self.points.to_string(), "at least 2"));
        }
        if self.repeats < 1 {
            return Err(bad("--repeats", self.repeats.to_string(), "at least 1"));
        }
        if let Some(t) = self
            .tolerances
            .iter()
            .find(|t| !(**t > 0.0 && t.is_finite()))
        {
            return Err(bad(
                "--tolerances",
                t.to_string(),
                "relative tolerances > 0",
            ));
        }
        let max = crate::scene::MAX_DESCENT_ITERATIONS;
        if let Some(n) = self.descent.iter().find(|n| !(1..=max).contains(*n)) {
            return Err(bad(
                "--descent-iterations",
                n.to_string(),
                &descent_allowed(),
            ));
        }
        if self.integrators.is_empty() {
            return Err(bad(
                "--integrators",
                "(none)".into(),
                "at least one integrator",
            ));
        }
        Ok(())
    }

    /// The sweep's (dt, steps) for end time `end`: `points` steps spread logarithmically from
    /// max to min, each T / n for a whole n (points that round to the same n are merged).
    pub fn steps(&self, end: f64) -> Vec<(f64, u64)> {
        let (lo, hi) = self.dt;
        let mut out: Vec<(f64, u64)> = Vec::new();
        for k in 0..self.points {
            let f = k as f64 / (self.points - 1) as f64;
            let target = hi * (lo / hi).powf(f);
            let n = (end / target).round().max(1.0) as u64;
            if out.iter().all(|&(_, m)| m != n) {
                out.push((end / n as f64, n));
            }
        }
        out
    }
}

/// The f64 reference of a scene at its end time.
#[derive(Clone, Debug)]
pub struct Reference {
    pub integrator: Integrator,
    pub dt: f64,
    pub steps: u64,
    /// The end state.
    pub particles: Vec<Particle<f64>>,
    /// max over particles of |x(h) - x(2h)| / L: a bound on the reference's own position error
    /// for any order >= 1.
    pub error_bound: f64,
}

/// One run of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// `cpu` or the GPU adapter's description.
    pub backend: String,
    pub integrator: Integrator,
    /// Block descent's sweeps a step (`None`: the integrator alone; CG for implicit_euler).
    pub descent: Option<u32>,
    pub dt: f64,
    pub steps: u64,
    pub substeps: u32,
    /// Force evaluations: steps x sub-steps x the integrator's stages (block descent: x its
    /// sweeps).
    pub evaluations: u64,
    /// Rejected steps (rk45; 0 for the fixed-step integrators).
    pub rejected: u64,
    /// rk45's relative tolerance (`dt` is then its mean accepted step, T / accepted).
    pub tolerance: Option<f64>,
    /// `implicit_euler`'s conjugate-gradient iterations (0 for the others).
    pub cg_iterations: u64,
    /// The median stepping time of the repeats, seconds.
    pub seconds: f64,
    /// What `seconds` is: wall time (the GPU synchronised) or GPU timestamps.
    pub time_source: &'static str,
    /// `None` when the run went non-finite (unstable at that step).
    pub error: Option<Errors>,
}

/// The errors of a run at the end time, relative to L (positions) and V (velocities).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Errors {
    pub x_rms: f64,
    pub x_max: f64,
    pub v_rms: f64,
    pub v_max: f64,
}

/// The scales errors are divided by, and how they were chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct Scales {
    pub length: f64,
    pub length_from: &'static str,
    pub speed: f64,
    pub speed_from: &'static str,
}

impl Run {
    pub fn method(&self) -> Method {
        Method {
            integrator: self.integrator,
            descent: self.descent,
        }
    }
}

/// The derived numbers of one backend and method.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    pub backend: String,
    pub method: Method,
    /// The observed order and the dt range it was fitted over.
    pub order: Option<(f64, f64, f64)>,
    /// The smallest error reached and its dt.
    pub floor: Option<(f64, f64)>,
    /// Per target of [`TARGETS`]: the cheapest run's (seconds, evaluations), or `None`.
    pub reach: Vec<Option<(f64, u64)>>,
}

/// A whole study.
#[derive(Clone, Debug)]
pub struct Report {
    pub scene: String,
    pub end_time: f64,
    pub scales: Scales,
    pub reference: Reference,
    pub runs: Vec<Run>,
    pub summaries: Vec<Summary>,
}

/// The scene with another time step and step count (the rest unchanged).
pub fn with_step(scene: &Scene, dt: f64, steps: u64) -> Scene {
    let mut s = scene.clone();
    s.dt = dt as f32;
    s.steps = steps;
    s
}

/// The scene under another integrator.
pub fn with_integrator(scene: &Scene, integrator: Integrator) -> Scene {
    let mut s = scene.clone();
    s.integrator = integrator;
    s
}

/// The f64 reference: RK4 at `dt` (made T / n) and at twice it, on the CPU engine in f64;
/// and the scales, from 64 samples of the fine run's trajectory.
pub fn reference(scene: &Scene, dt: f64) -> Result<(Reference, Scales)> {
    let end = end_time(scene);
    let n = (end / dt).ceil().max(2.0) as u64;
    // A whole number of samples in both runs.
    let n = n.div_ceil(128) * 128;
    let run = |steps: u64, samples: &mut Vec<Vec<Particle<f64>>>| -> Result<Vec<Particle<f64>>> {
        let s = with_integrator(scene, Integrator::Rk4);
        let mut engine = CpuEngine::<f64>::in_precision(&crate::plan::lower(&s));
        engine.set_step(end / steps as f64);
        samples.push(engine.state().to_vec());
        for _ in 0..64 {
            engine.step(steps / 64)?;
            samples.push(engine.state().to_vec());
        }
        Ok(engine.state().to_vec())
    };
    let mut samples = Vec::new();
    let fine = run(n, &mut samples)?;
    let coarse = run(n / 2, &mut Vec::new())?;
    let scales = scales(&samples, end);
    let error_bound = fine
        .iter()
        .zip(&coarse)
        .filter(|(p, _)| p.inv_mass != 0.0)
        .map(|(a, b)| distance(a.position, b.position) / scales.length)
        .fold(0.0, f64::max);
    Ok((
        Reference {
            integrator: Integrator::Rk4,
            dt: end / n as f64,
            steps: n,
            particles: fine,
            error_bound,
        },
        scales,
    ))
}

/// The scene's end time, its steps times its dt.
pub fn end_time(scene: &Scene) -> f64 {
    scene.steps as f64 * scene.dt as f64
}

/// L and V (see the module documentation) from states along the reference's trajectory.
pub fn scales(samples: &[Vec<Particle<f64>>], end_time: f64) -> Scales {
    let moving: Vec<&Particle<f64>> = samples
        .iter()
        .flat_map(|s| s.iter())
        .filter(|p| p.inv_mass != 0.0)
        .collect();
    let all: Vec<&Particle<f64>> = samples.iter().flat_map(|s| s.iter()).collect();
    let extent = (0..3)
        .map(|axis| {
            let (lo, hi) = all
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.position[axis]), hi.max(p.position[axis]))
                });
            hi - lo
        })
        .fold(0.0, f64::max);
    let (length, length_from) = if extent > 0.0 {
        (
            extent,
            "the largest extent of the particles' bounding box over the reference run",
        )
    } else {
        (1.0, "1 m (nothing extends or moves)")
    };
    let speed = moving.iter().map(|p| norm(p.velocity)).fold(0.0, f64::max);
    let (speed, speed_from) = if speed > 0.0 {
        (speed, "the largest particle speed over the reference run")
    } else {
        (length / end_time, "L / T (nothing moves)")
    };
    Scales {
        length,
        length_from,
        speed,
        speed_from,
    }
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// A run's end state against the reference's.
pub fn errors(got: &[Particle], reference: &[Particle<f64>], scales: &Scales) -> Errors {
    let (mut sx, mut mx, mut sv, mut mv, mut n) = (0.0, 0.0f64, 0.0, 0.0f64, 0usize);
    for (p, r) in got.iter().zip(reference) {
        if r.inv_mass == 0.0 {
            continue;
        }
        let ex = distance(p.position.map(|c| c as f64), r.position) / scales.length;
        let ev = distance(p.velocity.map(|c| c as f64), r.velocity) / scales.speed;
        sx += ex * ex;
        sv += ev * ev;
        mx = mx.max(ex);
        mv = mv.max(ev);
        n += 1;
    }
    let n = n.max(1) as f64;
    Errors {
        x_rms: (sx / n).sqrt(),
        x_max: mx,
        v_rms: (sv / n).sqrt(),
        v_max: mv,
    }
}

/// The derived numbers of one backend and method's runs.
pub fn summarise(backend: &str, method: impl Into<Method>, runs: &[Run]) -> Summary {
    let method = method.into();
    let mut pts: Vec<(f64, f64)> = runs
        .iter()
        .filter(|r| r.backend == backend && r.method() == method)
        .filter_map(|r| r.error.map(|e| (r.dt, e.x_rms)))
        .filter(|(_, e)| *e > 0.0 && e.is_finite())
        .collect();
    pts.sort_by(|a, b| b.0.total_cmp(&a.0));
    let floor = pts
        .iter()
        .copied()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(dt, e)| (e, dt));
    // From the large-dt end: skip errors of 10% or more, then extend while the error falls
    // with a local slope of at least half the first step's (and at least 0.5).
    let local = |k: usize| {
        let (a, b) = (pts[k], pts[k + 1]);
        (a.1.ln() - b.1.ln()) / (a.0.ln() - b.0.ln())
    };
    let start = pts.iter().position(|p| p.1 < 0.1);
    let order = start.and_then(|s| {
        let first = if s + 1 < pts.len() { local(s) } else { 0.0 };
        let mut end = s;
        while end + 1 < pts.len() && local(end) >= (0.5 * first).max(0.5) {
            end += 1;
        }
        (end > s).then(|| {
            let fit = &pts[s..=end];
            (slope(fit), fit[fit.len() - 1].0, fit[0].0)
        })
    });
    let reach = TARGETS
        .iter()
        .map(|&t| {
            runs.iter()
                .filter(|r| r.backend == backend && r.method() == method)
                .filter(|r| r.error.is_some_and(|e| e.x_rms <= t))
                .min_by(|a, b| a.seconds.total_cmp(&b.seconds))
                .map(|r| (r.seconds, r.evaluations))
        })
        .collect();
    Summary {
        backend: backend.to_string(),
        method,
        order,
        floor,
        reach,
    }
}

/// The least-squares slope of log y against log x.
fn slope(pts: &[(f64, f64)]) -> f64 {
    let n = pts.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = pts.iter().map(|(x, y)| (x.ln(), y.ln())).unzip();
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx) * (x - mx)).sum();
    sxy / sxx
}

/// The median of some durations.
pub fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

/// Steps an engine to the end and says how long it took and what measured it.
pub type Timer<E> = dyn FnMut(&mut E, u64) -> Result<(f64, &'static str)>;

/// Runs the sweep on one engine: `make` builds the engine for a scene (outside the timing),
/// `time` steps it to the end and returns the seconds and what they are (wall time with the
/// GPU synchronised, or the GPU's timestamps). `progress` is called after each run.
#[allow(clippy::too_many_arguments)]
pub fn measure<E: Engine + ?Sized>(
    scene: &Scene,
    sweep: &Sweep,
    backend: &str,
    reference: &Reference,
    scales: &Scales,
    make: &mut dyn FnMut(&Scene) -> Result<Box<E>>,
    time: &mut Timer<E>,
    progress: &mut dyn FnMut(),
) -> Result<Vec<Run>> {
    let end = end_time(scene);
    let mut runs = Vec::new();
    // One untimed step first: thread pools and the driver start outside every timing.
    if let (Some(&integrator), Some(&(dt, _))) =
        (sweep.integrators.first(), sweep.steps(end).first())
    {
        let _ = make(&with_step(&with_integrator(scene, integrator), dt, 1))?.step(1);
    }
    let points = sweep.steps(end);
    for method in sweep.methods() {
        let integrator = method.integrator;
        // rk45: one run per tolerance, at the sweep's largest step as its output interval.
        let runs_of: Vec<(f64, u64, Option<f64>)> = if integrator.adaptive() {
            let (dt, steps) = points[0];
            sweep
                .tolerances
                .iter()
                .map(|t| (dt, steps, Some(*t)))
                .collect()
        } else {
            points
                .iter()
                .map(|&(dt, steps)| (dt, steps, None))
                .collect()
        };
        for (dt, steps, tolerance) in runs_of {
            let mut s = with_step(&method.apply(scene), dt, steps);
            if let Some(t) = tolerance {
                s.tolerance.rtol = (t as f32).max(crate::scene::RK45_MIN_RTOL);
                s.requested_rtol = t as f32;
            }
            let plan = crate::plan::lower(&s).plan;
            let mut seconds = Vec::new();
            let mut source = "wall clock";
            let mut error = None;
            let mut cg_iterations = 0;
            let mut adaptive = None;
            for _ in 0..sweep.repeats {
                let mut engine = make(&s)?;
                match time(&mut engine, steps) {
                    Ok((t, from)) => {
                        seconds.push(t);
                        source = from;
                        error = Some(errors(&engine.particles()?, &reference.particles, scales));
                        // Block descent's stats count its sweeps, which `evaluations` has.
                        cg_iterations = match method.descent {
                            Some(_) => 0,
                            None => engine.solve_stats()?.map_or(0, |st| st.total_iterations),
                        };
                        adaptive = engine.adaptive_stats()?;
                    }
                    // Unstable at this step: no error, no time.
                    Err(Error::NonFinite { .. }) | Err(Error::Solve { .. }) => {
                        error = None;
                        break;
                    }
                    Err(e) => return Err(e),
                }
            }
            // rk45: six evaluations an attempt (seven with planes, whose first stage evaluates
            // afresh), and the prologue's one; its dt is the mean accepted step.
            let (dt, evaluations, rejected) = match adaptive {
                Some(c) => {
                    let attempts = (c.accepted + c.rejected) as u64;
                    let per = if plan.prologue.is_empty() { 7 } else { 6 };
                    (
                        end / c.accepted.max(1) as f64,
                        attempts * per + u64::from(!plan.prologue.is_empty()),
                        c.rejected as u64,
                    )
                }
                None => (
                    s.dt as f64,
                    steps
                        * plan.substeps as u64
                        * integrator.evaluations() as u64
                        * method.descent.unwrap_or(1) as u64,
                    0,
                ),
            };
            runs.push(Run {
                backend: backend.to_string(),
                integrator,
                descent: method.descent,
                dt,
                steps,
                substeps: plan.substeps,
                evaluations,
                rejected,
                tolerance,
                cg_iterations,
                seconds: if error.is_some() {
                    median(seconds)
                } else {
                    f64::NAN
                },
                time_source: source,
                error,
            });
            progress();
        }
    }
    Ok(runs)
}
