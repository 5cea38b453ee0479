//! CPU-vs-GPU parity in lockstep. At every step both engines start from the same state (the
//! CPU's, uploaded), take one step, and each component of the result must satisfy
//! `|gpu - cpu| <= atol + rtol * scale`, where `scale` is the sum of the magnitudes of what went
//! into that value (the net force is a bad scale: forces cancel at rest). Free-running drift is
//! reported beside it, since a bounce one step apart makes trajectories diverge for good.

use glam::Vec3;

use crate::engine::cpu::CpuEngine;
use crate::engine::gpu::{GpuContext, GpuEngine};
use crate::engine::Engine;
use crate::error::Result;
use crate::layout::{reach, Control, Particle};
use crate::plan::{Buffer, Kernels, Pass, Setup};
use crate::scene::{ImplicitSolver, Integrator, Tolerance};

/// The comparison policy. docs/testing.md ("CPU-vs-GPU parity policy") states these numbers; do not widen them to pass a case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Policy {
    /// Absolute slack, in metres (positions) or metres per second (velocities).
    pub atol: f32,
    /// Relative slack, times the magnitude scale.
    pub rtol: f32,
}

/// 1e-9 absolute, 16 ulps (of 1.0) relative to the magnitude scale: a step is some tens of
/// f32 operations whose results may honestly differ by an ulp or two between engines
/// (operation order, fused multiply-add, WGSL's sqrt and division accuracy), but errors of
/// that size are relative to the operands, which `scale` sums.
pub const POLICY: Policy = Policy {
    atol: 1e-9,
    rtol: 16.0 * f32::EPSILON,
};

/// Sum of the magnitudes of every force term that goes into each particle's F, at `state`.
pub fn force_scale(setup: &Setup, state: &[Particle]) -> Vec<f32> {
    ForceScale::new(setup).of(state)
}

/// [`force_scale`] over a lowered scene's tables, for use at every step.
pub struct ForceScale<'a> {
    setup: &'a Setup,
}

impl<'a> ForceScale<'a> {
    pub fn new(setup: &'a Setup) -> Self {
        ForceScale { setup }
    }

    pub fn of(&self, state: &[Particle]) -> Vec<f32> {
        self.of_fluid(state, &self.setup.density)
    }

    /// [`ForceScale::of`] with wcsph's densities and pressures `density` (its state, which
    /// the particles do not carry; sph's are recomputed from the positions).
    pub fn of_fluid(&self, state: &[Particle], density: &[[f32; 2]]) -> Vec<f32> {
        let setup = self.setup;
        let params = &setup.params;
        let gravity = Vec3::from_array(params.gravity).length();
        let wind = Vec3::from_array(params.wind).length();
        let pairs = setup.interaction.map(|ip| {
            if ip.kind == crate::layout::InteractionParams::<f32>::WCSPH {
                fluid_scales(setup, &ip, state, density)
            } else {
                pair_scales(&ip, state)
            }
        });
        state
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let x = Vec3::from_array(p.position);
                let v = Vec3::from_array(p.velocity);
                let mut s = 0.0f32;
                s += p.mass * gravity;
                for a in &setup.attractors {
                    let r2 = (Vec3::from_array(a.center) - x).length_squared() + a.softening2;
                    if r2 > 0.0 {
                        s += a.gm * p.mass / r2;
                    }
                }
                s += params.drag_kd * (wind + v.length());
                for e in setup.springs.row(i) {
                    let o = &state[e.other as usize];
                    let len = x.distance(Vec3::from_array(o.position));
                    s += e.ks * (len + e.rest_length)
                        + e.kd * (v - Vec3::from_array(o.velocity)).length();
                }
                if let Some(pairs) = &pairs {
                    s += pairs[i];
                }
                // Cancelling the pressing force and friction re-add up to (1 + k_f) times it per
                // plane touched.
                let touching: f32 = setup
                    .planes
                    .iter()
                    .filter(|pl| pl.touches(p.position, reach(setup.plan.dt, p.velocity)))
                    .map(|pl| 1.0 + pl.friction)
                    .sum();
                s * (1.0 + touching)
            })
            .collect()
    }
}

/// Each particle's sum over its neighbours of the magnitudes of its pair-force terms:
/// k (h + d) + c |v_i - v_j| for soft spheres; for sph the pressure term's magnitude and the
/// viscous term's, each times (1 + the neighbour count), since the densities they divide by
/// are themselves sums over the neighbours, rounded once per term.
/// wcsph's: each particle's sum of the magnitudes of its pair and wall terms
/// (`engine::cpu::terms::fluid::Sums::visit`), times (1 + their count), as sph's.
fn fluid_scales(
    setup: &Setup,
    ip: &crate::layout::InteractionParams,
    state: &[Particle],
    density: &[[f32; 2]],
) -> Vec<f32> {
    use crate::engine::cpu::terms::{fluid, interaction};
    let grid = interaction::build_grid(ip, state);
    let sums = fluid::Sums::new(ip, &setup.params, &setup.planes, &grid, state, density);
    (0..state.len())
        .map(|i| {
            let (mut s, mut count) = (0.0f32, 0u32);
            sums.visit(i, true, |me, b| {
                s += fluid::pair_force(ip, me, b).length();
                count += 1;
            });
            s * (1.0 + count as f32)
        })
        .collect()
}

fn pair_scales(ip: &crate::layout::InteractionParams, state: &[Particle]) -> Vec<f32> {
    use crate::engine::cpu::{grid::distance2, terms::interaction};
    let grid = interaction::build_grid(ip, state);
    let density: Vec<[f32; 2]> = if ip.kind == crate::layout::InteractionParams::<f32>::SPH {
        (0..state.len())
            .map(|i| interaction::density_of(ip, &grid, state, i))
            .collect()
    } else {
        Vec::new()
    };
    (0..state.len())
        .map(|i| {
            let (mut s, mut count) = (0.0f32, 0u32);
            let me = &state[i];
            grid.for_each_candidate(i, |j| {
                let o = &state[j];
                let d2 = distance2(me.position, o.position);
                if !(d2 > 0.0 && d2 < ip.range2) {
                    return;
                }
                count += 1;
                let d = d2.sqrt();
                let dv = Vec3::from_array(me.velocity).distance(Vec3::from_array(o.velocity));
                if ip.kind == crate::layout::InteractionParams::<f32>::SPH {
                    let (di, dj) = (density[i], density[j]);
                    let mm = me.mass * o.mass;
                    let rr = di[0] * dj[0];
                    let q = ip.range - d;
                    s += mm * (di[1].abs() + dj[1].abs()) / (2.0 * rr) * ip.grad_coeff * q * q
                        + ip.viscosity * mm / rr * ip.lap_coeff * q * dv;
                } else {
                    s += ip.stiffness * (ip.range + d) + ip.damping * dv;
                }
            });
            if ip.kind == crate::layout::InteractionParams::<f32>::SPH {
                s *= 1.0 + count as f32;
            }
            s
        })
        .collect()
}

/// Where the comparison came closest to (or beyond) its tolerance.
#[derive(Clone, Debug, PartialEq)]
pub struct Worst {
    pub step: u64,
    pub particle: u32,
    /// `position.x` ... `velocity.z`.
    pub field: &'static str,
    pub cpu: f32,
    pub gpu: f32,
    pub diff: f32,
    pub allowed: f32,
}

impl Worst {
    /// diff / allowed: <= 1 passes.
    pub fn ratio(&self) -> f32 {
        self.diff / self.allowed
    }
}

const FIELDS: [&str; 6] = [
    "position.x",
    "position.y",
    "position.z",
    "velocity.x",
    "velocity.y",
    "velocity.z",
];

/// What a step's method leaves free beyond rounding, widening [`compare_step`]'s tolerance.
/// Both are zero for a fixed-step explicit method: then the policy alone applies.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Slack {
    /// For a step whose `implicit_euler` solve only fixes dv to its CG tolerance: two
    /// solutions with |r| <= tol |b| differ by at most 2 tol |b| / m_min in any velocity
    /// component ([`solve_slack`]); positions get dt times it.
    pub solve: f32,
    /// For an `rk45` step whose two controllers took different step sequences (their error
    /// norms differ by rounding, and a quantised step-size choice or an acceptance flips):
    /// each run then meets the tolerance on its own, and they may differ by what the
    /// tolerance allows ([`tolerance_slack`]), `scaled` times (atol + rtol scale) of the
    /// scene's `[simulation] tolerance`.
    pub scaled: f32,
    pub tolerance: crate::scene::Tolerance,
}

impl Slack {
    /// No slack: the policy alone.
    pub fn none() -> Slack {
        Slack::default()
    }
}

/// The multiple of (atol + rtol scale) by which two `rk45` runs over one output interval may
/// differ when their controllers chose different steps, having taken `accepted_a` and
/// `accepted_b` accepted steps over `moving` moving particles. Each accepted step's error
/// estimate e has RMS(e / sc) <= 1 over the 6 moving components, so no component's
/// |e| exceeds sqrt(6 moving) sc; local errors add over the steps (the interval is one output
/// step, far too short for the dynamics to amplify them), and the two runs' errors add.
pub fn tolerance_slack(accepted_a: u32, accepted_b: u32, moving: u32) -> f32 {
    (accepted_a as f32 + accepted_b as f32) * (6.0 * moving.max(1) as f32).sqrt()
}

/// Compares one lockstep step. `start` is the common state both engines stepped from;
/// `slack` is what the step's method leaves free beyond rounding ([`Slack`]).
#[allow(clippy::too_many_arguments)]
pub fn compare_step(
    policy: Policy,
    dt: f32,
    step: u64,
    start: &[Particle],
    forces: &[f32],
    slack: Slack,
    cpu: &[Particle],
    gpu: &[Particle],
) -> StepComparison {
    let mut worst: Option<Worst> = None;
    let mut failures = 0;
    let mut identical = 0;
    for i in 0..start.len() {
        let (s, c, g) = (&start[i], &cpu[i], &gpu[i]);
        let v0 = Vec3::from_array(s.velocity).length();
        let v1 = Vec3::from_array(c.velocity).length();
        let dv = dt * s.inv_mass * forces[i];
        let x_scale = Vec3::from_array(s.position).length() + dt * (v0 + v1) + dt * dv;
        let v_scale = v0 + v1 + dv;
        for (k, field) in FIELDS.iter().enumerate() {
            let (cv, gv, scale) = if k < 3 {
                (c.position[k], g.position[k], x_scale)
            } else {
                (c.velocity[k - 3], g.velocity[k - 3], v_scale)
            };
            let solve = if k < 3 { dt * slack.solve } else { slack.solve };
            let method = slack.scaled * (slack.tolerance.atol + slack.tolerance.rtol * scale);
            let allowed = policy.atol + policy.rtol * scale + solve + method;
            if cv.to_bits() == gv.to_bits() {
                identical += 1;
            }
            let diff = if cv == gv { 0.0 } else { (gv - cv).abs() };
            let diff = if diff.is_nan() { f32::INFINITY } else { diff };
            if diff > allowed {
                failures += 1;
            }
            if worst.as_ref().is_none_or(|w| diff / allowed > w.ratio()) {
                worst = Some(Worst {
                    step,
                    particle: i as u32,
                    field,
                    cpu: cv,
                    gpu: gv,
                    diff,
                    allowed,
                });
            }
        }
    }
    StepComparison {
        worst,
        failures,
        identical,
        compared: 6 * start.len(),
    }
}

/// The velocity slack of a step whose implicit solves had right-hand sides up to `b_norm`:
/// 2 tol |b| / m_min (A's smallest eigenvalue is at least the smallest mass).
pub fn solve_slack(setup: &Setup, b_norm: f64) -> f32 {
    if b_norm == 0.0 {
        return 0.0;
    }
    let m_min = setup
        .particles
        .iter()
        .filter(|p| p.inv_mass != 0.0)
        .map(|p| p.mass)
        .fold(f32::MAX, f32::min);
    (2.0 * setup.plan.solver.cg_tolerance as f64 * b_norm / m_min as f64) as f32
}

/// The velocity slack of a `block_descent` step: its velocity is a difference of positions
/// over the step, v1 = (x1 - x0) / h, so one rounding of a position that an adapter does
/// differently (measured on GL llvmpipe: one ulp, at a few particles in a hundred steps;
/// Vulkan lavapipe was bit-identical) shows in v as ulp(|x|) / h. Four ulps of the largest
/// coordinate, over the sub-step.
pub fn descent_slack(setup: &Setup, start: &[crate::layout::Particle]) -> f32 {
    if setup.plan.integrator != Integrator::ImplicitEuler
        || setup.plan.solver.method != ImplicitSolver::BlockDescent
    {
        return 0.0;
    }
    let h = setup.params.dt;
    let x = start
        .iter()
        .flat_map(|p| p.position)
        .fold(0.0f32, |m, c| m.max(c.abs()));
    4.0 * f32::EPSILON * x.max(f32::MIN_POSITIVE) / h
}

/// The outcome of [`compare_step`].
#[derive(Clone, Debug, PartialEq)]
pub struct StepComparison {
    /// The component closest to (or furthest beyond) its tolerance.
    pub worst: Option<Worst>,
    pub failures: usize,
    pub identical: usize,
    pub compared: usize,
}

/// What `motes parity` measured.
#[derive(Clone, Debug)]
pub struct Report {
    pub steps: u64,
    pub particles: usize,
    pub adapter: String,
    pub policy: Policy,
    /// Worst component over all lockstep steps.
    pub worst: Option<Worst>,
    /// Components beyond tolerance, over all steps.
    pub failures: usize,
    /// Components compared, and how many of them were bit-identical.
    pub compared: usize,
    pub identical: usize,
    /// The lockstep window started after this many steps.
    pub from: u64,
    /// `rk45` only: lockstep steps whose two controllers took different step sequences (then
    /// compared within [`tolerance_slack`]); zero for every other integrator.
    pub diverged: u64,
    /// The free-running drift ([`run_from`]; `None` from [`lockstep`] alone).
    pub drift: Option<Drift>,
}

/// Largest |x_gpu - x_cpu| and |v_gpu - v_cpu| after running both engines freely for the
/// window's steps from the scene's start, and the particle with the largest position drift.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drift {
    pub position: f32,
    pub velocity: f32,
    pub particle: u32,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.failures == 0
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "parity: {} particles, {} lockstep steps on {}, policy |gpu - cpu| <= {:e} + {:e} * scale",
            self.particles, self.steps, self.adapter, self.policy.atol, self.policy.rtol
        )?;
        match &self.worst {
            Some(w) => writeln!(
                f,
                "  worst: step {}, particle {}, {}: cpu {} gpu {} diff {:e} allowed {:e} ({:.1}% of tolerance)",
                w.step,
                w.particle,
                w.field,
                w.cpu,
                w.gpu,
                w.diff,
                w.allowed,
                100.0 * w.ratio()
            )?,
            None => writeln!(f, "  worst: (no steps compared)")?,
        }
        writeln!(
            f,
            "  components: {} compared from step {}, {} bit-identical, {} beyond tolerance",
            self.compared, self.from, self.identical, self.failures
        )?;
        if self.diverged > 0 {
            writeln!(
                f,
                "  rk45: the two controllers took different step sequences in {} of {} steps \
                 (those compared within what the tolerance allows)",
                self.diverged, self.steps
            )?;
        }
        if let Some(d) = &self.drift {
            writeln!(
                f,
                "  free-running drift after {} steps: position {:e} m, velocity {:e} m/s (particle {})",
                self.steps, d.position, d.velocity, d.particle
            )?;
        }
        write!(f, "  {}", if self.passed() { "PASS" } else { "FAIL" })
    }
}

/// Runs the CPU alone for `from` steps, then compares `steps` steps in lockstep; then measures
/// the free-running drift of both engines over `steps` steps from the scene's start.
pub fn run(
    ctx: &GpuContext,
    setup: &Setup,
    from: u64,
    steps: u64,
    policy: Policy,
) -> Result<Report> {
    run_with(ctx, setup, from, steps, policy, Kernels::Fused)
}

/// [`run`] with the GPU's passes grouped into `kernels` (the CPU side is always the serial
/// per-pass reference).
pub fn run_with(
    ctx: &GpuContext,
    setup: &Setup,
    from: u64,
    steps: u64,
    policy: Policy,
    kernels: Kernels,
) -> Result<Report> {
    let mut cpu = CpuEngine::new(setup);
    cpu.step(from)?;
    run_from(ctx, setup, from, cpu, steps, policy, kernels)
}

/// The lockstep window of [`run_with`] from wherever `cpu` stands (labelled step `from`),
/// however it got there: a test reaches a late state once, puts it into an engine for each
/// integrator with `set_particles`, and compares each from it. Then the free-running drift
/// over as many steps from the scene's start.
pub fn run_from(
    ctx: &GpuContext,
    setup: &Setup,
    from: u64,
    cpu: CpuEngine,
    steps: u64,
    policy: Policy,
    kernels: Kernels,
) -> Result<Report> {
    let mut cpu = cpu;
    let mut report = lockstep(
        ctx,
        setup,
        from,
        &mut cpu,
        steps,
        policy,
        kernels,
        |_, _| {},
    )?;
    report.drift = Some(drift(ctx, setup, steps, kernels)?);
    Ok(report)
}

/// The drift of [`Report::drift`]: both engines run `steps` steps freely from the start.
pub fn drift(ctx: &GpuContext, setup: &Setup, steps: u64, kernels: Kernels) -> Result<Drift> {
    let mut free_cpu = CpuEngine::new(setup);
    let mut free_gpu = GpuEngine::with_kernels(ctx, setup, kernels)?;
    free_cpu.step(steps)?;
    free_gpu.step(steps)?;
    let g = free_gpu.particles()?;
    let mut d = Drift {
        position: 0.0,
        velocity: 0.0,
        particle: 0,
    };
    for (i, (c, g)) in free_cpu.state().iter().zip(&g).enumerate() {
        let dx = Vec3::from_array(c.position).distance(Vec3::from_array(g.position));
        let dv = Vec3::from_array(c.velocity).distance(Vec3::from_array(g.velocity));
        if dx > d.position {
            d.particle = i as u32;
        }
        d.position = d.position.max(dx);
        d.velocity = d.velocity.max(dv);
    }
    Ok(d)
}

/// `steps` lockstep steps from wherever `cpu` stands (labelled step `from`): each step the
/// GPU starts from the CPU's state (and what the CPU carries into the step), both take the
/// step, and every component is compared by `policy`. `inspect` sees each step's number and
/// the GPU's state after it, for the caller's own checks (a hard case's invariant on the
/// GPU's states). `cpu` may be the fused CPU engine, bit-identical to the reference; it is
/// left `steps` further on.
#[allow(clippy::too_many_arguments)]
pub fn lockstep(
    ctx: &GpuContext,
    setup: &Setup,
    from: u64,
    cpu: &mut CpuEngine,
    steps: u64,
    policy: Policy,
    kernels: Kernels,
    mut inspect: impl FnMut(u64, &[Particle]),
) -> Result<Report> {
    let mut gpu = GpuEngine::with_kernels(ctx, setup, kernels)?;
    let scales = ForceScale::new(setup);
    let moving = setup.params.moving;
    let integrator = setup.plan.integrator;
    let (mut worst, mut failures, mut compared, mut identical, mut diverged): (
        Option<Worst>,
        usize,
        usize,
        usize,
        u64,
    ) = (None, 0, 0, 0, 0);
    for step in from + 1..=from + steps {
        let start = cpu.state().to_vec();
        // Both engines take the state afresh, and so both forget the implicit solve's warm
        // start: each step starts from the same guess on both.
        cpu.set_particles(&start)?;
        gpu.set_particles(&start)?;
        // wcsph's density is state beside the particles: the GPU takes the CPU's too.
        let density = cpu
            .fluid()?
            .filter(|_| setup.plan.passes.contains(&Pass::WcsphAdvance));
        if let Some(d) = &density {
            gpu.write(Buffer::Density, d)?;
        }
        if integrator.carries_force() {
            cpu.prime()?;
            let (base, _) = cpu.scratch();
            gpu.set_carried(base, cpu.stages(), &cpu.control())?;
        }
        let scale = match &density {
            Some(d) => scales.of_fluid(&start, d),
            None => scales.of(&start),
        };
        let before = cpu.control();
        cpu.step(1)?;
        gpu.step(1)?;
        let g = gpu.particles()?;
        inspect(step, &g);
        let mut slack = Slack {
            solve: solve_slack(setup, cpu.last_solve_norm()).max(descent_slack(setup, &start)),
            ..Slack::none()
        };
        if integrator.adaptive() {
            let (c, gc) = (cpu.control(), gpu.control()?.unwrap_or_default());
            // The controller's choices, bit for bit.
            let choices = |c: &Control| {
                (
                    c.accepted,
                    c.rejected,
                    c.h.to_bits(),
                    c.h_min.to_bits(),
                    c.h_max.to_bits(),
                )
            };
            if choices(&c) != choices(&gc) {
                diverged += 1;
                slack.scaled = tolerance_slack(
                    c.accepted - before.accepted,
                    gc.accepted.saturating_sub(before.accepted),
                    moving,
                );
                slack.tolerance = Tolerance {
                    rtol: setup.params.rtol,
                    atol: setup.params.atol,
                };
            }
        }
        let c = compare_step(
            policy,
            setup.plan.dt,
            step,
            &start,
            &scale,
            slack,
            cpu.state(),
            &g,
        );
        failures += c.failures;
        compared += c.compared;
        identical += c.identical;
        if let Some(w) = c.worst {
            if worst.as_ref().is_none_or(|old| w.ratio() > old.ratio()) {
                worst = Some(w);
            }
        }
    }
    Ok(Report {
        steps,
        particles: setup.particles.len(),
        adapter: ctx.describe(),
        policy,
        worst,
        failures,
        compared,
        identical,
        from,
        diverged,
        drift: None,
    })
}
