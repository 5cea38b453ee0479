//! The CPU reference engine: the plan walked pass by pass, each pass a function that is the
//! twin of a WGSL pass in the same order of operations, over the same `layout` structs. It
//! never calls into the GPU path; its value is that it is obvious. The folders mirror
//! `shaders/`: [`terms`] is `shaders/terms/` (with the pair forces of [`terms::interaction`]),
//! [`collide`] `shaders/collide/`, [`integrators`] `shaders/integrators/` (with
//! [`integrators::rk45`]), [`grid`] `shaders/grid/`, [`solve`] `shaders/solve/`, and
//! [`common`] `shaders/common.wgsl` and `check_finite.wgsl`. [`fused`] is the fast twin of the
//! per-pass functions, the kernels grouped as the GPU's are. In f32 the passes round as the
//! shaders do; in f64 they are the accuracy reference of the same physics.
//!
//! The engine is generic over its float type: `CpuEngine` (f32) is the reference the GPU is
//! checked against, and `CpuEngine<f64>` runs the very same passes in double precision as the
//! accuracy reference of `motes accuracy`.

pub mod collide;
pub mod common;
pub mod fused;
pub mod grid;
pub mod integrators;
pub mod solve;
pub mod terms;

use collide::{resolve_particle, resolve_plane_collisions};
use common::{check_finite, force, v3, Force};
use integrators::{integrate, integrate_implicit, rk45};
use solve::ImplicitSolve;
use terms::{accumulate_term, clear_forces, fluid, interaction, load_forces, store_forces, Tables};

use crate::engine::{Engine, SolveStats};
use crate::error::{Error, Result};
use crate::layout::{
    Attractor, CastReal, Control, InteractionParams, Params, Particle, Plane, SpringEntry, State,
};
use crate::plan::{Kernels, Pass, Plan, Setup, Terms};
use crate::real::Real;
use crate::scene::Integrator;

/// True for NaN and +-infinity, by the exponent bits (as the shader tests them).
pub fn is_non_finite(x: f32) -> bool {
    x.is_non_finite()
}

/// The reference engine: the scene's data in `layout` form and a cursor in time.
pub struct CpuEngine<T: Real = f32> {
    plan: Plan,
    /// What a step runs: the plan's passes, or with fused kernels its `fused_passes`.
    sequence: Vec<Pass>,
    params: Params<T>,
    attractors: Vec<Attractor<T>>,
    planes: Vec<Plane<T>>,
    spring_offsets: Vec<u32>,
    spring_entries: Vec<SpringEntry<T>>,
    particles: Vec<Particle<T>>,
    /// The second particle buffer a fused kernel that reads other particles writes.
    next: Vec<Particle<T>>,
    forces: Vec<Force<T>>,
    base: Vec<State<T>>,
    accum: Vec<State<T>>,
    solve: ImplicitSolve<T>,
    /// `block_descent`'s colouring of the spring graph.
    colouring: crate::layout::colour::Colouring,
    stats: SolveStats,
    /// The largest |b| of the solves of the last `step` call.
    last_b_norm: f64,
    step: u64,
    /// The prologue as a step runs it (per pass, or fused like `sequence`).
    prologue: Vec<Pass>,
    /// The prologue has run on the current state (verlet's stored force is its force).
    primed: bool,
    /// `rk45`'s stage derivatives (seven per particle, slot-major) and controller.
    stages: Vec<State<T>>,
    control: Control,
    /// `[interaction]`: its constants, the grid of the last `build_grid` and sph's densities
    /// and pressures.
    interaction: InteractionParams<T>,
    grid: grid::Grid,
    density: Vec<[T; 2]>,
    /// wcsph's density rates, from the last `wcsph_rate`.
    density_rate: Vec<T>,
    /// The interaction passes spread over every core (with fused kernels; they run per pass,
    /// bit-identical to the serial ones).
    parallel_interaction: bool,
    /// The finite check of the particles as the last pass left them, when that pass was a
    /// fused stage kernel (which checks what it writes); `None` when a pass since wrote them
    /// without checking.
    checked: Option<Option<u32>>,
    /// The particles the free-flight kernel found at rest (`fused::Resting`).
    resting: fused::Resting<T>,
}

/// The force terms' tables of an engine (`Tables`), borrowing only those fields, so that the
/// particle and force buffers stay free to borrow mutably beside them.
macro_rules! tables {
    ($engine:ident) => {
        Tables {
            params: &$engine.params,
            attractors: &$engine.attractors,
            planes: &$engine.planes,
            offsets: &$engine.spring_offsets,
            entries: &$engine.spring_entries,
        }
    };
}

impl CpuEngine {
    /// The f32 reference engine for a lowered scene: the plan's passes one by one, serially.
    pub fn new(setup: &Setup) -> CpuEngine {
        CpuEngine::<f32>::in_precision(setup)
    }

    /// The f32 engine with the passes grouped into `kernels`: `Fused` runs each stage as one
    /// sweep spread over every core ([`fused`]), bit-identical to the per-pass reference.
    pub fn with_kernels(setup: &Setup, kernels: Kernels) -> CpuEngine {
        let mut engine = CpuEngine::new(setup);
        engine.plan.kernels = kernels;
        engine.sequence = match kernels {
            Kernels::PerPass => engine.plan.passes.clone(),
            Kernels::Fused => engine.plan.fused_passes(),
        };
        engine.prologue = engine.plan.prologue_listed();
        if engine.plan.adaptive() || setup.interaction.is_some() {
            // rk45's stages run per pass on the CPU (its stage buffer is not in the fused
            // CPU kernels); the GPU fuses them. So does `[interaction]`, whose two passes
            // then run over every core.
            engine.sequence = engine.plan.passes.clone();
            engine.prologue = engine.plan.prologue.clone();
        }
        engine.parallel_interaction = kernels == Kernels::Fused;
        engine
    }
}

impl<T: Real> CpuEngine<T> {
    /// The engine for a lowered scene computing in `T` (its f32 values converted exactly),
    /// from the setup alone: its plan run per pass, its tables copied.
    pub fn in_precision(setup: &Setup) -> CpuEngine<T> {
        let n = setup.particles.len();
        let plan = setup.plan.clone().with_kernels(Kernels::PerPass);
        let implicit = plan.integrator == Integrator::ImplicitEuler;
        CpuEngine {
            params: setup.params.cast(),
            sequence: plan.passes.clone(),
            prologue: plan.prologue.clone(),
            attractors: setup.attractors.iter().map(|a| a.cast()).collect(),
            planes: setup.planes.iter().map(|p| p.cast()).collect(),
            spring_offsets: setup.springs.offsets.clone(),
            spring_entries: setup.springs.entries.iter().map(|e| e.cast()).collect(),
            particles: setup.particles.iter().map(|p| p.cast()).collect(),
            next: Vec::new(),
            forces: vec![[T::ZERO; 4]; n],
            base: vec![State::default(); n],
            accum: vec![State::default(); n],
            solve: if implicit {
                ImplicitSolve::new(n).with_multigrid(&setup.multigrid, &setup.springs.offsets)
            } else {
                ImplicitSolve::default()
            },
            colouring: setup.colouring.clone(),
            stats: SolveStats::default(),
            last_b_norm: 0.0,
            step: 0,
            primed: false,
            stages: if plan.integrator == Integrator::Rk45 {
                vec![State::default(); crate::scene::RK45_STAGES as usize * n]
            } else {
                Vec::new()
            },
            control: setup.control,
            interaction: setup.interaction.unwrap_or_default().cast(),
            grid: grid::Grid::build(0, 1.0, |_| [0.0; 3]),
            density: setup.density.iter().map(|d| d.map(T::from_f32)).collect(),
            density_rate: vec![T::ZERO; setup.density.len()],
            parallel_interaction: false,
            checked: None,
            resting: fused::Resting::default(),
            plan,
        }
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The neighbour grid of the last `build_grid` (empty without `[interaction]`).
    pub fn grid(&self) -> &grid::Grid {
        &self.grid
    }

    /// sph's density and pressure of each particle, from the last `sph_density`.
    pub fn density(&self) -> &[[T; 2]] {
        &self.density
    }

    /// wcsph's density rates of the last `wcsph_rate`.
    pub fn density_rate(&self) -> &[T] {
        &self.density_rate
    }

    /// Replaces the densities and pressures (wcsph's state; sph recomputes its own).
    pub fn set_density(&mut self, density: &[[f32; 2]]) {
        self.density = density.iter().map(|d| d.map(T::from_f32)).collect();
    }

    /// The particles as they are now (no copy).
    pub fn state(&self) -> &[Particle<T>] {
        &self.particles
    }

    /// `f` of the state as f32 particles: the engine's own (an f32 engine), or cast into
    /// `cast` (an f64 one).
    fn lend(
        &self,
        cast: &mut Vec<Particle>,
        f: &mut dyn FnMut(&[Particle]) -> Result<()>,
    ) -> Result<()> {
        match (&self.particles as &dyn std::any::Any).downcast_ref::<Vec<Particle>>() {
            Some(state) => f(state),
            None => {
                cast.clear();
                cast.extend(self.particles.iter().map(|p| p.cast()));
                f(cast)
            }
        }
    }

    /// The force buffer as the last pass left it.
    pub fn forces(&self) -> &[Force<T>] {
        &self.forces
    }

    /// How many particles the free-flight kernel found at rest on its last run, and copies
    /// instead of computing (`fused::Resting`); 0 per pass or after anything else wrote the
    /// particles.
    pub fn resting(&self) -> u64 {
        self.resting.count()
    }

    /// Runs one pass on the current buffers; `SolveImplicit` fails when CG does not converge.
    /// Long as a table is long: one arm per pass, each calling that pass's function.
    pub fn run_pass(&mut self, pass: Pass) -> Result<()> {
        if !matches!(pass, Pass::Fused(k) if k.stage.is_none()) {
            // Every pass but a fused force kernel may write the particles.
            self.checked = None;
        }
        if !matches!(pass, Pass::Fused(k) if k.stage.is_none() || fused::free_flight_applies(k)) {
            // Only the free-flight kernel keeps what it knows of resting particles.
            self.resting.forget();
        }
        match pass {
            Pass::ClearForces => clear_forces(&mut self.forces),
            Pass::BuildGrid => {
                self.grid = interaction::build_grid(&self.interaction, &self.particles);
            }
            Pass::SphDensity => {
                let pass = if self.parallel_interaction {
                    interaction::sph_density_parallel
                } else {
                    interaction::sph_density
                };
                pass(
                    &self.interaction,
                    &self.grid,
                    &self.particles,
                    &mut self.density,
                )
            }
            Pass::WcsphRate => fluid::wcsph_rate(
                &fluid::Sums::new(
                    &self.interaction,
                    &self.params,
                    &self.planes,
                    &self.grid,
                    &self.particles,
                    &self.density,
                ),
                &mut self.density_rate,
            ),
            Pass::WcsphAdvance => fluid::wcsph_advance(
                &self.interaction,
                &self.params,
                &mut self.density,
                &self.density_rate,
            ),
            Pass::Term(Terms::WALLS) => fluid::accumulate_walls(
                &fluid::Sums::new(
                    &self.interaction,
                    &self.params,
                    &self.planes,
                    &self.grid,
                    &self.particles,
                    &self.density,
                ),
                &mut self.forces,
            ),
            Pass::Term(Terms::INTERACTION) => {
                let pass = if self.parallel_interaction {
                    interaction::accumulate_interaction_parallel
                } else {
                    interaction::accumulate_interaction
                };
                pass(
                    &self.interaction,
                    &self.grid,
                    &self.particles,
                    &self.density,
                    &mut self.forces,
                )
            }
            Pass::Term(term) => {
                let tables = tables!(self);
                accumulate_term(term, &tables, &self.particles, &mut self.forces)
            }
            Pass::LoadForces => load_forces(&self.base, &mut self.forces),
            Pass::StoreForces => store_forces(&self.forces, &mut self.base),
            Pass::Integrate(stage) if stage.integrator == Integrator::ImplicitEuler => {
                integrate_implicit(
                    stage.index,
                    &self.params,
                    &mut self.particles,
                    &mut self.base,
                    &self.solve.dv,
                )
            }
            Pass::Integrate(stage) if stage.integrator == Integrator::Rk45 => {
                self.rk45_stage(stage.index)
            }
            Pass::Rk45Control => {
                let n = self.particles.len();
                let stages = &self.stages;
                rk45::control(
                    self.params.dt.to_f32(),
                    self.params.moving,
                    |i| stages[crate::layout::rk45::slot(6, i, n)].pad0,
                    n,
                    &mut self.control,
                );
            }
            Pass::Rk45Finish { resolve } => self.rk45_finish(resolve),
            Pass::Integrate(stage) => integrate(
                stage,
                &self.params,
                &mut self.particles,
                &self.forces,
                &mut self.base,
                &mut self.accum,
            ),
            Pass::ResolvePlaneCollisions => {
                resolve_plane_collisions(&self.params, &self.planes, &mut self.particles)
            }
            // The step loop checks after every step; as a lone pass it changes nothing.
            Pass::CheckFinite => {}
            Pass::SolveImplicit | Pass::SolveNewton => {
                let outcome = self.solve.solve(
                    &self.plan.solver,
                    self.params.cg_floor,
                    self.params.dt,
                    self.params.drag_kd,
                    &self.particles,
                    &self.forces,
                    &self.spring_offsets,
                    &self.spring_entries,
                    (pass == Pass::SolveNewton).then_some(self.base.as_slice()),
                );
                self.stats.solves += 1;
                self.last_b_norm = self.last_b_norm.max(outcome.b_norm);
                self.stats.total_iterations += outcome.iterations as u64;
                self.stats.max_iterations = self.stats.max_iterations.max(outcome.iterations);
                self.stats.accepted += u64::from(outcome.accepted);
                self.stats.worst_accepted = self.stats.worst_accepted.max(if outcome.accepted {
                    outcome.residual
                } else {
                    0.0
                });
                if !outcome.converged && !outcome.accepted {
                    return Err(Error::Solve {
                        step: self.step + 1,
                        iterations: outcome.iterations,
                        residual: outcome.residual,
                        tolerance: self.plan.solver.cg_tolerance,
                        bound: outcome.bound,
                    });
                }
            }
            Pass::SolveDescent => {
                self.solve.descend(
                    &self.params,
                    &self.colouring,
                    &self.particles,
                    &self.forces,
                    &self.spring_offsets,
                    &self.spring_entries,
                );
                self.stats.solves += 1;
                self.stats.total_iterations += self.params.descent_iterations as u64;
                self.stats.max_iterations = self.params.descent_iterations;
            }
            Pass::Fused(k) => self.run_fused(k),
        }
        Ok(())
    }

    /// The largest right-hand-side norm |b| of `implicit_euler`'s solves in the last `step`
    /// call (0 for other integrators): how far apart two solutions that both meet the
    /// tolerance can be (parity widens its tolerance by it).
    pub fn last_solve_norm(&self) -> f64 {
        self.last_b_norm
    }

    /// One fused kernel ([`fused`]).
    fn run_fused(&mut self, k: crate::plan::Fused) {
        self.checked = self.fused_kernel(k);
    }

    /// Runs fused kernel `k`; a stage kernel returns its finite check of what it wrote.
    fn fused_kernel(&mut self, k: crate::plan::Fused) -> Option<Option<u32>> {
        let tables = tables!(self);
        if k.stage.is_none() {
            fused::forces(
                &tables,
                k,
                &self.particles,
                &mut self.forces,
                &mut self.base,
            );
            self.checked
        } else if k.ping_pong() {
            self.next.resize(self.particles.len(), Particle::default());
            let bad = fused::stage(
                &tables,
                k,
                Some(&self.particles),
                &mut self.next,
                &mut self.base,
                &mut self.accum,
                &self.solve.dv,
                &mut self.resting,
            );
            std::mem::swap(&mut self.particles, &mut self.next);
            Some(bad)
        } else {
            Some(fused::stage(
                &tables,
                k,
                None,
                &mut self.particles,
                &mut self.base,
                &mut self.accum,
                &self.solve.dv,
                &mut self.resting,
            ))
        }
    }

    /// The lowest id not finite after the step's passes: the last stage kernel's own check
    /// when no pass wrote the particles since, else a sweep ([`check_finite`]).
    fn first_non_finite(&mut self) -> Option<u32> {
        match self.checked.take() {
            Some(bad) => bad,
            None => check_finite(&self.particles),
        }
    }

    /// One rk45 stage over every particle that is not pinned (idle once the target is met).
    fn rk45_stage(&mut self, s: u32) {
        if self.control.idle != 0 && s != 7 {
            return;
        }
        let n = self.particles.len();
        let h = T::from_f32(self.control.h);
        for i in 0..n {
            let p = self.particles[i];
            if p.inv_mass == T::ZERO {
                continue;
            }
            let mut k = [State::default(); 7];
            for (j, slot) in k.iter_mut().enumerate() {
                *slot = self.stages[crate::layout::rk45::slot(j, i, n)];
            }
            let (x, v) = rk45::stage(
                s,
                &self.params,
                h,
                v3(p.position),
                v3(p.velocity),
                force(&self.forces[i]) * p.inv_mass,
                &mut self.base[i],
                &mut k,
            );
            for (j, slot) in k.iter().enumerate() {
                self.stages[crate::layout::rk45::slot(j, i, n)] = *slot;
            }
            self.particles[i].position = x.to_array();
            self.particles[i].velocity = v.to_array();
        }
    }

    /// `rk45_finish`: keep the accepted attempt (k_1 = k_7, then the collision response) or
    /// restore the state before a rejected one.
    fn rk45_finish(&mut self, resolve: bool) {
        let n = self.particles.len();
        let g = v3(self.params.gravity);
        for i in 0..n {
            let p = &mut self.particles[i];
            if p.inv_mass == T::ZERO {
                continue;
            }
            match self.control.outcome {
                1 => {
                    self.stages[crate::layout::rk45::slot(0, i, n)] =
                        self.stages[crate::layout::rk45::slot(6, i, n)];
                    if resolve {
                        let (x, v) = resolve_particle(
                            self.params.dt,
                            self.params.rest_speed,
                            self.params.velocity_lag,
                            self.params.impact_time != 0,
                            g,
                            &self.planes,
                            v3(p.position),
                            v3(p.velocity),
                        );
                        p.position = x.to_array();
                        p.velocity = v.to_array();
                    }
                }
                2 => {
                    p.position = self.base[i].position;
                    p.velocity = self.base[i].velocity;
                }
                _ => {}
            }
        }
    }

    /// `rk45`'s controller as it is now (accepted and rejected attempts, step sizes).
    pub fn control(&self) -> Control {
        self.control
    }

    /// `rk45`'s stage buffer (k_1 is what the next attempt starts from).
    pub fn stages(&self) -> &[State<T>] {
        &self.stages
    }

    /// `implicit_euler`'s iterations so far.
    pub fn solve_stats(&self) -> SolveStats {
        self.stats
    }

    /// Overwrites the force buffer (for single-pass parity tests).
    pub fn set_forces(&mut self, forces: &[Force<T>]) {
        self.forces.copy_from_slice(forces);
    }

    /// Overwrites the integrator scratch (for single-pass parity tests). It holds verlet's
    /// stored force, which then counts as evaluated.
    pub fn set_scratch(&mut self, base: &[State<T>], accum: &[State<T>]) {
        self.base.copy_from_slice(base);
        self.accum.copy_from_slice(accum);
        self.primed = true;
    }

    /// Runs the prologue ([`Plan::prologue`]) unless it has run on the current state (each
    /// step does this first).
    pub fn prime(&mut self) -> Result<()> {
        if !self.primed {
            for i in 0..self.prologue.len() {
                self.run_pass(self.prologue[i])?;
            }
            self.primed = true;
        }
        Ok(())
    }

    pub fn scratch(&self) -> (&[State<T>], &[State<T>]) {
        (&self.base, &self.accum)
    }

    /// Overwrites `implicit_euler`'s dv (for single-pass parity tests; vec4 as on the GPU).
    pub fn set_dv(&mut self, dv: &[Force<T>]) {
        self.solve.dv = dv.iter().map(force).collect();
    }

    /// `implicit_euler`'s solve (its vectors after the last step).
    pub fn implicit_solve(&self) -> &ImplicitSolve<T> {
        &self.solve
    }

    /// `implicit_euler`'s last solution dv.
    pub fn dv(&self) -> &[crate::real::V3<T>] {
        &self.solve.dv
    }

    /// Steps of `dt` seconds from now on, computed in `T` (a reference in f64 can take a step
    /// no f32 holds): the sub-step, the rest speed and the velocity lag follow it, as
    /// the lowering (`plan::lower`) derives them from a scene's dt.
    pub fn set_step(&mut self, dt: T) {
        let h = dt / T::from_u32(self.plan.substeps);
        let g = crate::real::V3::from_array(self.params.gravity);
        self.params.rest_speed = T::from_f32(4.0) * g.length() * h;
        self.params.velocity_lag = T::from_f32(self.plan.integrator.velocity_lag()) * h;
        self.params.dt = h;
        self.resting.forget();
    }

    /// Replaces the state in `T` (the engine's own precision); a force carried from step to
    /// step (verlet's) is evaluated anew at it before the next step.
    pub fn set_state(&mut self, particles: &[Particle<T>]) {
        self.particles.copy_from_slice(particles);
        self.primed = false;
        self.resting.forget();
    }
}

impl<T: Real> CpuEngine<T> {
    /// Runs `steps` steps timing each pass (or fused kernel), summed over the steps, in the
    /// order a step first runs them (`motes bench --profile`); the finite check is timed as
    /// `check_finite`.
    pub fn profile(&mut self, steps: u64) -> Result<crate::engine::Profile> {
        if self.plan.adaptive() {
            return Err(Error::Option {
                option: "--profile".into(),
                value: "integrator rk45".into(),
                allowed: "a fixed-step integrator: rk45's attempts per step vary (time it without --profile)".into(),
            });
        }
        let mut profile = crate::engine::Profile {
            kernels: Vec::new(),
            source: "wall clock around each pass",
        };
        self.prime()?;
        for _ in 0..steps {
            for i in 0..self.sequence.len() {
                let pass = self.sequence[i];
                if pass == Pass::CheckFinite {
                    continue;
                }
                let start = std::time::Instant::now();
                self.run_pass(pass)?;
                profile.add(pass.entry_point(), start.elapsed().as_secs_f64());
            }
            self.step += 1;
            let start = std::time::Instant::now();
            let bad = self.first_non_finite();
            profile.add(
                Pass::CheckFinite.entry_point(),
                start.elapsed().as_secs_f64(),
            );
            if let Some(id) = bad {
                return Err(self.non_finite(id));
            }
        }
        Ok(profile)
    }

    /// The error for particle `id`, found non-finite after the current step.
    fn non_finite(&self, id: u32) -> Error {
        let p: Particle = self.particles[id as usize].cast();
        Error::NonFinite {
            step: self.step,
            particle: id,
            position: p.position,
            velocity: p.velocity,
        }
    }
}

impl<T: Real> Engine for CpuEngine<T> {
    fn backend(&self) -> String {
        if T::NAME == "f32" {
            "cpu".to_string()
        } else {
            format!("cpu ({})", T::NAME)
        }
    }

    fn step(&mut self, steps: u64) -> Result<()> {
        self.last_b_norm = 0.0;
        self.prime()?;
        for _ in 0..steps {
            if self.plan.adaptive() {
                // Attempts until the output interval is covered (the controller idles then).
                self.control.wanted = 1;
                self.control.intervals = 0;
                self.control.idle = 0;
                self.control.outcome = 0;
                while self.control.idle == 0 {
                    for i in 0..self.sequence.len() {
                        self.run_pass(self.sequence[i])?;
                    }
                }
            }
            for i in 0..self.sequence.len() {
                if self.plan.adaptive() {
                    break;
                }
                // The finite check runs after the step, below.
                let pass = self.sequence[i];
                if pass != Pass::CheckFinite {
                    self.run_pass(pass)?;
                }
            }
            self.step += 1;
            if let Some(id) = self.first_non_finite() {
                return Err(self.non_finite(id));
            }
        }
        Ok(())
    }

    fn fluid(&mut self) -> Result<Option<Vec<[f32; 2]>>> {
        let fluid = self.interaction.kind != InteractionParams::<T>::SOFT_SPHERE;
        Ok((fluid && !self.density.is_empty()).then(|| {
            self.density
                .iter()
                .map(|d| [d[0].to_f32(), d[1].to_f32()])
                .collect()
        }))
    }

    fn particles(&mut self) -> Result<Vec<Particle>> {
        Ok(self.particles.iter().map(|p| p.cast()).collect())
    }

    /// The engine's own f32 state, with no copy ([`Engine::record`]'s samples come through
    /// here too: a trajectory of 1M particles written frame by frame needs no second 32 MB
    /// frame in memory).
    fn with_particles(&mut self, f: &mut dyn FnMut(&[Particle]) -> Result<()>) -> Result<()> {
        self.lend(&mut Vec::new(), f)
    }

    fn set_particles(&mut self, particles: &[Particle]) -> Result<()> {
        for (mine, p) in self.particles.iter_mut().zip(particles) {
            *mine = p.cast();
        }
        self.primed = false;
        self.checked = None;
        self.resting.forget();
        self.solve.forget();
        Ok(())
    }

    fn steps_done(&self) -> u64 {
        self.step
    }

    fn adaptive_stats(&mut self) -> Result<Option<Control>> {
        Ok(self.plan.adaptive().then_some(self.control))
    }

    fn solve_stats(&mut self) -> Result<Option<SolveStats>> {
        Ok((self.stats.solves > 0).then_some(self.stats))
    }
}
