//! What a scene describes: its particles, springs, force fields, colliders and settings, as
//! plain data, with the enums and constants the plan and the engines share. A [`Scene`] is
//! made only by `SceneBuilder::build` (`scene::builder`), which validates it.

use glam::Vec3;

use super::checks::{check_non_negative, check_positive};
use crate::error::Result;

/// How the ODE y' = f(y, t), y = (x, v), f = (v, F/m) is advanced one step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Explicit Euler: x += dt v, v += dt a. First order, one force evaluation.
    Euler,
    /// Semi-implicit Euler: v += dt a, then x += dt v. First order, one force evaluation,
    /// energy-stable for oscillators.
    SymplecticEuler,
    /// Explicit midpoint. Second order, two force evaluations.
    Midpoint,
    /// Classic Runge-Kutta. Fourth order, four force evaluations.
    Rk4,
    /// Velocity Verlet (kick-drift-kick): v' = v + h/2 a, x1 = x + h v', then the force at
    /// (x1, v') and v1 = v' + h/2 a1. One force evaluation per step: the force a step ends
    /// with is stored and starts the next (it is evaluated once before the first step).
    /// Second order and symplectic for forces of position only; linear drag gets a
    /// closed-form implicit final half kick, so it stays second order with drag too.
    Verlet,
    /// Linearised backward Euler (Baraff and Witkin, "Large Steps in Cloth Simulation", 1998):
    /// (M - h df/dv - h^2 df/dx) dv = h (f0 + h df/dx v0), solved by conjugate gradients.
    /// First order, one force evaluation plus the solve; unconditionally stable for springs.
    ImplicitEuler,
    /// Dormand-Prince 5(4), adaptive, first-same-as-last: each step of `dt` (the output
    /// interval) is covered by as many accepted steps as `[simulation] tolerance` needs, the
    /// step size chosen on the GPU (no readback per step). Six evaluations per attempt (seven
    /// with planes, where the collision response changes the state the last one was taken at).
    Rk45,
}

impl Integrator {
    /// The fixed-step integrators (every integrator but `rk45`), which the fixed-step tests
    /// and the dt sweeps run.
    pub const FIXED: [Integrator; 6] = [
        Integrator::Euler,
        Integrator::SymplecticEuler,
        Integrator::Midpoint,
        Integrator::Rk4,
        Integrator::ImplicitEuler,
        Integrator::Verlet,
    ];
    pub const ALL: [Integrator; 7] = [
        Integrator::Euler,
        Integrator::SymplecticEuler,
        Integrator::Midpoint,
        Integrator::Rk4,
        Integrator::ImplicitEuler,
        Integrator::Verlet,
        Integrator::Rk45,
    ];

    /// The name used in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Euler => "euler",
            Integrator::SymplecticEuler => "symplectic_euler",
            Integrator::Midpoint => "midpoint",
            Integrator::Rk4 => "rk4",
            Integrator::ImplicitEuler => "implicit_euler",
            Integrator::Verlet => "verlet",
            Integrator::Rk45 => "rk45",
        }
    }

    /// Update passes per step (`Pass::Integrate` stages). Each but verlet's first is preceded
    /// by a force evaluation; verlet's first (kick-drift) uses the force stored by the step
    /// before.
    pub fn stages(self) -> u32 {
        match self {
            Integrator::Euler | Integrator::SymplecticEuler | Integrator::ImplicitEuler => 1,
            Integrator::Midpoint | Integrator::Verlet => 2,
            Integrator::Rk4 => 4,
            Integrator::Rk45 => RK45_STAGES,
        }
    }

    /// Force evaluations per step (verlet's one before the first step not counted).
    pub fn evaluations(self) -> u32 {
        match self {
            Integrator::Verlet => 1,
            Integrator::Rk45 => RK45_STAGES - 1,
            other => other.stages(),
        }
    }

    /// Whether a step carries the force it ended with into the next (verlet), which the
    /// engines evaluate once before the first step and after the state is replaced.
    pub fn carries_force(self) -> bool {
        matches!(self, Integrator::Verlet | Integrator::Rk45)
    }

    /// Adaptive: the step size is chosen by an error estimate (`rk45`).
    pub fn adaptive(self) -> bool {
        self == Integrator::Rk45
    }

    /// How far, in steps, the velocity a step leaves is behind the position's: the state
    /// (x, v) after a step under constant acceleration a matches the continuous motion with
    /// velocity v + lag h a. Symplectic (and implicit) Euler move x with the new velocity, as
    /// leapfrog does with the half-step one (+1/2); explicit Euler with the old (-1/2); the
    /// others are exact (0). The collision response reflects that velocity, so that a bounce
    /// keeps the quantity the integrator conserves in free flight (E + lag h a.v).
    pub fn velocity_lag(self) -> f32 {
        match self {
            Integrator::Euler => -0.5,
            Integrator::SymplecticEuler | Integrator::ImplicitEuler => 0.5,
            Integrator::Midpoint | Integrator::Rk4 | Integrator::Verlet | Integrator::Rk45 => 0.0,
        }
    }

    /// Global order of accuracy.
    pub fn order(self) -> u32 {
        match self {
            Integrator::Euler | Integrator::SymplecticEuler | Integrator::ImplicitEuler => 1,
            Integrator::Midpoint | Integrator::Verlet => 2,
            Integrator::Rk4 => 4,
            Integrator::Rk45 => 5,
        }
    }
}

/// `rk45`'s stages per attempt (`Pass::Integrate` stages 0 to 6; stage 7 is the prologue's).
pub const RK45_STAGES: u32 = 7;

/// The smallest relative tolerance an f32 run can honour: below it the error estimate is
/// rounding noise, and a tighter request only burns steps.
pub const RK45_MIN_RTOL: f32 = 1e-7;

/// `[simulation] tolerance` of `rk45`: each step's error estimate e must satisfy
/// RMS(e / (atol + rtol max(|y0|, |y1|))) <= 1 over every position and velocity component.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// > 0; values below [`RK45_MIN_RTOL`] are raised to it (`Scene::notes` says so).
    pub rtol: f32,
    /// > 0, in metres and metres per second alike.
    pub atol: f32,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance {
            rtol: 1e-6,
            atol: 1e-9,
        }
    }
}

impl std::str::FromStr for Integrator {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Integrator::ALL
            .into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Integrator::ALL.iter().map(|i| i.name()).collect();
                format!(
                    "unknown integrator `{s}`: expected one of {}",
                    names.join(", ")
                )
            })
    }
}

/// One particle's initial state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleInit {
    /// Metres.
    pub position: Vec3,
    /// Metres per second (forced to zero for a pinned particle).
    pub velocity: Vec3,
    /// Kilograms, > 0.
    pub mass: f32,
    /// Pinned: infinite mass, never moves.
    pub pinned: bool,
}

impl ParticleInit {
    pub fn new(position: Vec3, mass: f32) -> Self {
        ParticleInit {
            position,
            velocity: Vec3::ZERO,
            mass,
            pinned: false,
        }
    }
    pub fn with_velocity(mut self, velocity: Vec3) -> Self {
        self.velocity = velocity;
        self
    }
    pub fn pinned(mut self) -> Self {
        self.pinned = true;
        self
    }
}

/// A damped spring between two particles, F_i = -(ks(|d| - d0) + kd d'.d/|d|) d/|d|.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spring {
    /// Global particle ids.
    pub a: u32,
    pub b: u32,
    /// Spring constant, N/m, >= 0.
    pub ks: f32,
    /// Damping constant, N s/m, >= 0.
    pub kd: f32,
    /// Rest length d0, metres, >= 0; `None` in the builder means the initial distance.
    pub rest_length: Option<f32>,
}

impl Spring {
    pub fn new(a: u32, b: u32, ks: f32, kd: f32) -> Self {
        Spring {
            a,
            b,
            ks,
            kd,
            rest_length: None,
        }
    }
    pub fn with_rest_length(mut self, rest_length: f32) -> Self {
        self.rest_length = Some(rest_length);
        self
    }
}

/// Radial gravity toward `center`: F = G M m (S - x) / |S - x|^3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Attractor {
    pub center: Vec3,
    /// M, kilograms, > 0.
    pub mass: f32,
    /// G, > 0 (default 1).
    pub g_const: f32,
    /// No force when |S - x| <= this (the seed's rule), metres, >= 0 (default 0).
    pub min_distance: f32,
    /// Plummer softening eps, metres, >= 0 (default 0: the plain law).
    pub softening: f32,
}

impl Attractor {
    pub fn new(center: Vec3, mass: f32) -> Self {
        Attractor {
            center,
            mass,
            g_const: 1.0,
            min_distance: 0.0,
            softening: 0.0,
        }
    }
}

/// Viscous drag F = kd (V - v).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Drag {
    /// kg/s, >= 0.
    pub kd: f32,
    /// Environment velocity V, m/s.
    pub wind: Vec3,
}

/// A collider N . (X - P) = 0; N points outside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    pub point: Vec3,
    /// Unit after `build` (normalised there); must not be zero.
    pub normal: Vec3,
    /// Coefficient of restitution r in [0, 1] (default 0.5).
    pub restitution: f32,
    /// Friction coefficient k_f >= 0 (default 0).
    pub friction: f32,
}

impl Plane {
    pub fn new(point: Vec3, normal: Vec3) -> Self {
        Plane {
            point,
            normal,
            restitution: 0.5,
            friction: 0.0,
        }
    }
    pub fn with_restitution(mut self, r: f32) -> Self {
        self.restitution = r;
        self
    }
    pub fn with_friction(mut self, kf: f32) -> Self {
        self.friction = kf;
        self
    }
}

/// A validated simulation.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Seconds per step, > 0.
    pub dt: f32,
    /// Default run length of `motes run`.
    pub steps: u64,
    pub integrator: Integrator,
    /// Seed of generated particle groups.
    pub seed: u64,
    pub particles: Vec<ParticleInit>,
    /// Springs with their rest length resolved.
    pub springs: Vec<ResolvedSpring>,
    /// Homogeneous gravity g, m/s^2.
    pub gravity: Option<Vec3>,
    pub attractors: Vec<Attractor>,
    pub drag: Option<Drag>,
    pub planes: Vec<Plane>,
    /// Pair forces between nearby particles (`[interaction]`), found on a neighbour grid.
    pub interaction: Option<Interaction>,
    /// Equal sub-steps each step is split into.
    pub substeps: Substeps,
    /// When the plane collision response acts (`[simulation] contact`).
    pub contact: Contact,
    /// `rk45`'s error tolerance (`[simulation] tolerance`), rtol already clamped.
    pub tolerance: Tolerance,
    /// The rtol the scene asked for, before clamping.
    pub requested_rtol: f32,
    /// The conjugate-gradient solve of `implicit_euler`.
    pub solver: Solver,
    /// Where each run of springs came from (`particles[0].springs`, `springs[1]`, ...), in
    /// spring order, for messages.
    pub spring_groups: Vec<SpringGroup>,
}

/// `[interaction]`: pair forces between particles closer than `range`, found on the
/// neighbour grid (`engine::cpu::grid`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interaction {
    /// h, metres, > 0: the interaction distance (the particle diameter for `soft_sphere`,
    /// the kernels' support for `sph`).
    pub range: f32,
    pub law: InteractionLaw,
}

/// The pair force of an [`Interaction`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InteractionLaw {
    /// A linear spring-dashpot contact along the line of centres:
    /// F_i += (k (h - d) - c ((v_i - v_j) . n)) n, not clamped at zero.
    SoftSphere {
        /// k, N/m, > 0.
        stiffness: f32,
        /// c, N s/m, >= 0 (default 0).
        damping: f32,
    },
    /// Smoothed-particle hydrodynamics (Mueller, Charypar and Gross 2003): density, then
    /// pressure and viscosity forces.
    Sph {
        /// rho0, kg/m^3, > 0 (default 1000).
        rest_density: f32,
        /// k in p = k (rho - rho0), > 0.
        stiffness: f32,
        /// mu, >= 0 (default 0).
        viscosity: f32,
        /// false (default): p = k max(rho - rho0, 0), which keeps free surfaces from
        /// clumping.
        negative_pressure: bool,
    },
    /// Weakly compressible SPH (Monaghan 1994, as DualSPHysics runs it): the density of each
    /// particle advanced by the continuity equation with density diffusion, the Tait equation
    /// of state, a symmetric pressure gradient, artificial and laminar viscosity, and planes
    /// as mirrored walls (`docs/interaction.md`).
    Wcsph(Wcsph),
}

/// `kind = "wcsph"`'s constants (`[interaction]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wcsph {
    /// rho0, kg/m^3, > 0 (default 1000, water).
    pub rest_density: f32,
    /// c0, m/s, > 0 (required): the numerical speed of sound. Density varies by about
    /// (u / c0)^2 at flow speed u, so c0 >= 10 u_max keeps it within 1 %; for a column of
    /// height H falling, u_max = sqrt(2 g H).
    pub sound_speed: f32,
    /// delta of the density diffusion (Fourtakas et al. 2019), in [0, 1] (default 0.1).
    pub density_diffusion: f32,
    /// alpha of Monaghan's artificial viscosity, >= 0 (default 0.01).
    pub artificial_viscosity: f32,
    /// nu of Morris' laminar viscosity, m^2/s, >= 0 (default 1e-6, water at 20 C).
    pub laminar_viscosity: f32,
    /// The kernel whose gradient the sums take (default Wendland C2).
    pub kernel: SphKernel,
}

/// The smoothing kernel of `wcsph`, each with support `range`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SphKernel {
    /// Wendland C2 (Wendland 1995; Dehnen and Aly 2012): smooth, positive Fourier transform,
    /// no pairing instability; smoothing length h = range / 2.
    WendlandC2,
    /// Mueller et al.'s spiky kernel, (range - d)^3.
    Spiky,
    /// Mueller et al.'s poly6 kernel, (range^2 - d^2)^3.
    Poly6,
}

impl SphKernel {
    /// The `kernel` key's value.
    pub fn name(self) -> &'static str {
        match self {
            SphKernel::WendlandC2 => "wendland_c2",
            SphKernel::Spiky => "spiky",
            SphKernel::Poly6 => "poly6",
        }
    }
}

impl Wcsph {
    /// Water at rest density 1000 kg/m^3 with sound speed `c0`, every other constant at its
    /// default.
    pub fn water(sound_speed: f32) -> Wcsph {
        Wcsph {
            rest_density: 1000.0,
            sound_speed,
            density_diffusion: 0.1,
            artificial_viscosity: 0.01,
            laminar_viscosity: 1e-6,
            kernel: SphKernel::WendlandC2,
        }
    }
}

impl InteractionLaw {
    /// The `kind` key's value.
    pub fn kind(&self) -> &'static str {
        match self {
            InteractionLaw::SoftSphere { .. } => "soft_sphere",
            InteractionLaw::Sph { .. } => "sph",
            InteractionLaw::Wcsph(_) => "wcsph",
        }
    }
}

impl Interaction {
    pub fn soft_sphere(range: f32, stiffness: f32, damping: f32) -> Interaction {
        Interaction {
            range,
            law: InteractionLaw::SoftSphere { stiffness, damping },
        }
    }

    /// `kind = "wcsph"` with these constants.
    pub fn wcsph(range: f32, law: Wcsph) -> Interaction {
        Interaction {
            range,
            law: InteractionLaw::Wcsph(law),
        }
    }

    pub fn sph(range: f32, rest_density: f32, stiffness: f32, viscosity: f32) -> Interaction {
        Interaction {
            range,
            law: InteractionLaw::Sph {
                rest_density,
                stiffness,
                viscosity,
                negative_pressure: false,
            },
        }
    }

    pub(super) fn validate(&self) -> Result<()> {
        check_positive("interaction.range", self.range)?;
        match self.law {
            InteractionLaw::SoftSphere { stiffness, damping } => {
                check_positive("interaction.stiffness", stiffness)?;
                check_non_negative("interaction.damping", damping)?;
            }
            InteractionLaw::Sph {
                rest_density,
                stiffness,
                viscosity,
                ..
            } => {
                check_positive("interaction.rest_density", rest_density)?;
                check_positive("interaction.stiffness", stiffness)?;
                check_non_negative("interaction.viscosity", viscosity)?;
            }
            InteractionLaw::Wcsph(w) => {
                check_positive("interaction.rest_density", w.rest_density)?;
                check_positive("interaction.sound_speed", w.sound_speed)?;
                check_non_negative("interaction.artificial_viscosity", w.artificial_viscosity)?;
                check_non_negative("interaction.laminar_viscosity", w.laminar_viscosity)?;
                let d = w.density_diffusion;
                if !(0.0..=1.0).contains(&d) {
                    return Err(crate::error::Error::invalid(
                        "interaction.density_diffusion",
                        d.to_string(),
                        "must be in [0, 1] (0.1 is the usual delta)",
                    ));
                }
            }
        }
        Ok(())
    }
}

/// `[simulation] contact`: when in a step the plane collision response acts.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Contact {
    /// After the step, at the position the step reached past the plane (first-order timing
    /// error in the bounce; the energy is corrected to the crossing speed).
    #[default]
    AfterStep,
    /// At the time the particle crossed the plane during the step: the step's end state is
    /// traced back along its free flight under gravity to the crossing, the velocity is
    /// reflected there, and the flight continues for the rest of the step.
    ImpactTime,
}

impl Contact {
    pub fn name(self) -> &'static str {
        match self {
            Contact::AfterStep => "after_step",
            Contact::ImpactTime => "impact_time",
        }
    }
}

/// `[simulation] substeps`: each step is split into N equal sub-steps (outputs stay at whole
/// steps), or `auto`: the smallest N that the stability advisor finds stable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Substeps {
    Fixed(u32),
    Auto,
}

/// The most Newton corrections a `cg` step may take (`simulation.newton_iterations`).
pub const MAX_NEWTON: u32 = 8;

/// The most `block_descent` sweeps a step may take (`simulation.iterations`).
pub const MAX_DESCENT_ITERATIONS: u32 = 10_000;

/// How `implicit_euler` solves its backward-Euler step (`implicit_solver`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ImplicitSolver {
    /// Baraff and Witkin's linearised step, solved by block-Jacobi preconditioned conjugate
    /// gradients (`engine::cpu::solve`).
    #[default]
    Cg,
    /// Vertex block descent (Chen et al. 2024): Gauss-Seidel over a colouring of the spring
    /// graph, each particle's 3 x 3 Newton step on the incremental potential with its
    /// neighbours held (`engine::cpu::solve::descent`).
    BlockDescent,
}

impl ImplicitSolver {
    pub const ALL: [ImplicitSolver; 2] = [ImplicitSolver::Cg, ImplicitSolver::BlockDescent];
    /// The name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            ImplicitSolver::Cg => "cg",
            ImplicitSolver::BlockDescent => "block_descent",
        }
    }
}

/// What preconditions `implicit_euler`'s CG solve (`preconditioner`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Preconditioner {
    /// Multigrid where the scene is stiff enough for it to pay, its conditioning estimate
    /// kappa at least [`MULTIGRID_KAPPA`] ([`super::stability::conditioning`]); block Jacobi below.
    #[default]
    Auto,
    /// The fine level's damped block Jacobi plus a V-cycle of aggregation multigrid over the
    /// spring graph for the coarse levels (`layout::multigrid`, `engine::cpu::solve::multigrid`);
    /// block Jacobi where the graph does not coarsen.
    Multigrid,
    /// The inverse of each particle's 3 x 3 diagonal block of the system.
    BlockJacobi,
}

/// The conditioning from which `preconditioner = "auto"` takes multigrid: there block-Jacobi
/// CG needs about sqrt(kappa) = 100 iterations or more per solve, and multigrid's (each
/// 1.5-2 times the cost of a block-Jacobi iteration on the CPU) are 5-15 times fewer on the
/// cloths measured; well below it, block Jacobi converges in as few and each costs less
/// (docs/numerics.md, "Multigrid").
pub const MULTIGRID_KAPPA: f64 = 1.0e4;

impl Preconditioner {
    pub const ALL: [Preconditioner; 3] = [
        Preconditioner::Auto,
        Preconditioner::Multigrid,
        Preconditioner::BlockJacobi,
    ];
    /// The name used in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Preconditioner::Auto => "auto",
            Preconditioner::Multigrid => "multigrid",
            Preconditioner::BlockJacobi => "block_jacobi",
        }
    }
}

/// The settings of `implicit_euler`'s solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Solver {
    /// Which solver takes the step (default conjugate gradients).
    pub method: ImplicitSolver,
    /// Relative residual |r| / |b| at which the solve stops, > 0 (default 1e-5).
    pub cg_tolerance: f32,
    /// Iterations before a solve stops short of its tolerance, >= 1. By default (0 in the
    /// builder) the scene's own bound, [`super::stability::auto_cg_iterations`]. A solve
    /// that stops short (or stagnates) is still taken, with a counted warning, when its
    /// residual is below the accept bound (`Solver::accept_floor`, `engine::cpu::solve`).
    pub cg_max_iterations: u32,
    /// `block_descent`: Gauss-Seidel sweeps over all colours per step, >= 1 (default 20).
    pub iterations: u32,
    /// `cg`: Newton corrections after the linearised step, 0..=8 (default 1): each solves
    /// (M - h df/dv - h^2 df/dx) delta = h f(x1, v1) - M (v1 - v0) at the corrected state, so
    /// that the step is backward Euler's, not only its linearisation (which gains energy
    /// where stiff springs turn: docs/numerics.md).
    pub newton: u32,
    /// `cg`: the preconditioner (default `Auto`: multigrid on stiff scenes).
    pub preconditioner: Preconditioner,
}

impl Default for Solver {
    fn default() -> Self {
        Solver {
            preconditioner: Preconditioner::Auto,
            method: ImplicitSolver::Cg,
            cg_tolerance: 1e-5,
            cg_max_iterations: 0,
            iterations: 20,
            newton: 1,
        }
    }
}

/// A named run of springs: `springs[first..]` up to the next group's `first`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpringGroup {
    pub name: String,
    pub first: usize,
}

/// A spring whose rest length is known.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResolvedSpring {
    pub a: u32,
    pub b: u32,
    pub ks: f32,
    pub kd: f32,
    pub rest_length: f32,
}

impl Scene {
    pub fn particle_count(&self) -> usize {
        self.particles.len()
    }

    /// `[gravity]` when it acts (g != 0).
    pub fn acting_gravity(&self) -> Option<Vec3> {
        self.gravity.filter(|g| *g != Vec3::ZERO)
    }

    /// `[drag]` when it acts: with kd = 0 the force kd (V - v) is zero whatever the wind.
    pub fn acting_drag(&self) -> Option<Drag> {
        self.drag.filter(|d| d.kd != 0.0)
    }

    /// Whether some spring has a force: one with ks = kd = 0 adds exactly nothing.
    pub fn springs_act(&self) -> bool {
        self.springs.iter().any(|s| s.ks != 0.0 || s.kd != 0.0)
    }

    /// Sections the scene has that have no effect, which the plan leaves out with their
    /// passes and buffers (`motes check` lists them).
    pub fn inert_sections(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        if self.gravity.is_some() && self.acting_gravity().is_none() {
            out.push("[gravity] g = 0");
        }
        if self.drag.is_some() && self.acting_drag().is_none() {
            out.push("[drag] kd = 0");
        }
        if !self.springs.is_empty() && !self.springs_act() {
            out.push("springs, all with ks = kd = 0");
        }
        out
    }

    /// One-line notes on settings the scene asked for that were adjusted (printed by `run`,
    /// `check` and `accuracy`).
    pub fn notes(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.integrator == Integrator::Rk45 && self.requested_rtol < RK45_MIN_RTOL {
            out.push(format!(
                "note: simulation.tolerance.rtol = {:e} raised to {:e}: below it an f32 error estimate is rounding noise and only burns steps",
                self.requested_rtol, RK45_MIN_RTOL
            ));
        }
        out
    }

    /// The name of the group spring `index` came from.
    pub fn spring_group_of(&self, index: usize) -> &str {
        self.spring_groups
            .iter()
            .rev()
            .find(|g| g.first <= index)
            .map_or("springs", |g| g.name.as_str())
    }

    /// Axis-aligned bounds of the initial positions.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.particles.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(p.position), hi.max(p.position)),
        )
    }
}
