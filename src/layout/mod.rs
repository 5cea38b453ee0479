//! The memory layout shared by the CPU reference and the WGSL passes.
//!
//! Every struct here has a twin of the same name and field names in `shaders/common.wgsl`;
//! `tests/layout.rs` parses that file with naga and proves sizes and offsets agree. A WGSL
//! `vec3<f32>` is 16-byte aligned, so each `[f32; 3]` is followed by one 4-byte scalar.
//!
//! The structs are generic over the float type so that the CPU engine can run the same code
//! in f64 (`Particle<f64>` and so on); the default, f32, is the one the GPU shares, and only
//! it is `Pod`.
//!
//! Beside the structs, the numbers the engines and the shaders must agree on: the dispatch
//! geometry ([`dispatch`]), the neighbour grid's sizes ([`grid`]) and the rk45 tableau
//! ([`rk45`]). This is the bottom of the house: it imports nothing from motes but [`Real`].

pub mod builds;
pub mod colour;
pub mod dispatch;
pub mod fluid;
pub mod grid;
pub mod multigrid;
pub mod rk45;
pub mod solve;

pub use fluid::TAIT_GAMMA;

use bytemuck::{Pod, Zeroable};

use crate::real::Real;

/// `Pod` for the f32 instance of a generic `repr(C)` struct whose fields are all 4 bytes.
macro_rules! pod_f32 {
    ($($name:ident),*) => {
        $(
            // SAFETY: repr(C), every field is f32, u32 or an array of f32: no padding, and
            // every bit pattern is valid.
            unsafe impl Zeroable for $name<f32> {}
            unsafe impl Pod for $name<f32> {}
        )*
    };
}

pod_f32!(
    Particle,
    State,
    Attractor,
    Plane,
    SpringEntry,
    Params,
    InteractionParams
);

/// One particle: position x, velocity v and mass m of the seed's (x, v, F, m). The force lives
/// in its own buffer because it is rebuilt at every stage.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Particle<T = f32> {
    /// Metres.
    pub position: [T; 3],
    /// 1/m in 1/kg; 0 for a pinned particle (infinite mass, never moves).
    pub inv_mass: T,
    /// Metres per second.
    pub velocity: [T; 3],
    /// Kilograms (the mass a pinned particle was given; forces use it, motion does not).
    pub mass: T,
}

/// The integrator's saved state: y0 = (x, v) at the start of a step, or the weighted sum of
/// stage derivatives (dx, dv) for RK4.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct State<T = f32> {
    pub position: [T; 3],
    pub pad0: T,
    pub velocity: [T; 3],
    pub pad1: T,
}

/// A radial gravity source, precomputed for the kernels.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Attractor<T = f32> {
    /// Centre S, metres.
    pub center: [T; 3],
    /// G * M, m^3/s^2.
    pub gm: T,
    /// Squared minimum distance: no force when |S - x|^2 <= this.
    pub min_distance2: T,
    /// Squared Plummer softening eps^2 (0: the plain inverse-square law).
    pub softening2: T,
    pub pad0: T,
    pub pad1: T,
}

/// Contact band of a plane, in units of f32::EPSILON times the scale |x|_1 + |c|: a particle
/// touches a plane when N.x - c <= CONTACT_BAND * EPSILON * (|x|_1 + |c|). Putting a particle
/// back onto a tilted plane leaves N.x - c a few ulps of that scale away from zero (each
/// coordinate is rounded on its own); the seed's exact rule N.(x - P) <= 0 then misses the
/// contact in about half the steps, and the particle free-falls in them (no friction, no
/// cancelled normal force). `tests/physics` measures the residual at under 2 EPSILON of the
/// scale; 4 leaves room for the GPU's own rounding.
pub const CONTACT_BAND: f32 = 4.0;

/// A collision plane N . x = c (the seed's N . (X - P) = 0 with c = N . P, computed in f64 so
/// a far-away P costs no precision) with N a unit vector pointing outside.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Plane<T = f32> {
    /// Unit normal N, pointing outside.
    pub normal: [T; 3],
    /// c = N . P, metres.
    pub offset: T,
    /// Coefficient of restitution r in [0, 1].
    pub restitution: T,
    /// Friction coefficient k_f >= 0.
    pub friction: T,
    pub pad0: T,
    pub pad1: T,
}

impl<T: Real> Plane<T> {
    /// Signed distance N.x - c of `x` from the plane (> 0 outside). Twin of `plane_depth` in
    /// `shaders/common.wgsl`, in the same order of operations.
    #[inline(always)]
    pub fn depth(&self, x: [T; 3]) -> T {
        let n = self.normal;
        n[0] * x[0] + n[1] * x[1] + n[2] * x[2] - self.offset
    }

    /// The contact band at `x` for a particle that moves `reach` a step ([`reach`]), in units
    /// of the float type's own epsilon: the projection that put the particle on the plane
    /// rounded at the scale of where it was then, up to `reach` farther from the origin than
    /// `x` (without it, a particle sliding through the origin on a plane through the origin
    /// sees the band shrink to nothing under the residual of its last projection). Twin of
    /// `plane_band` in WGSL.
    #[inline(always)]
    pub fn band(&self, x: [T; 3], reach: T) -> T {
        self.band_at(band_scale(x, reach))
    }

    /// [`Plane::band`] from the particle's part of it, `band_scale(x, reach)`.
    #[inline(always)]
    pub fn band_at(&self, scale: T) -> T {
        T::from_f32(CONTACT_BAND) * T::EPSILON * (scale + self.offset.abs())
    }

    /// A particle at `x` touches the plane: on it (within the contact band) or past it. The
    /// collision response acts on these.
    #[inline(always)]
    pub fn touches(&self, x: [T; 3], reach: T) -> bool {
        self.depth(x) <= self.band(x, reach)
    }

    /// A particle at `x` rests on the plane: its depth is within the contact band on either
    /// side. The contact force acts on these only: an integrator stage that a fast particle
    /// takes past the plane is free flight (the crossing is the collision response's, after
    /// the step), not contact; cancelling gravity there would take speed out of every bounce
    /// of a multi-stage method.
    #[inline(always)]
    pub fn in_contact(&self, x: [T; 3], reach: T) -> bool {
        self.depth(x).abs() <= self.band(x, reach)
    }
}

/// The particle's part of the contact band, |x_x| + |x_y| + |x_z| + reach, summed in that
/// order (the band of every plane is [`Plane::band_at`] of it).
#[inline(always)]
pub fn band_scale<T: Real>(x: [T; 3], reach: T) -> T {
    x[0].abs() + x[1].abs() + x[2].abs() + reach
}

/// How far a particle with velocity `v` moves in a step of `dt`, in the 1-norm the contact
/// band measures positions with: dt (|v_x| + |v_y| + |v_z|). Twin of `reach` in WGSL.
#[inline(always)]
pub fn reach<T: Real>(dt: T, v: [T; 3]) -> T {
    dt * (v[0].abs() + v[1].abs() + v[2].abs())
}

/// Converts a layout struct between float types (exact from f32 to f64).
pub trait CastReal {
    type As<U: Real>;
    fn cast<U: Real>(&self) -> Self::As<U>;
}

fn c3<T: Real, U: Real>(a: [T; 3]) -> [U; 3] {
    a.map(|v| U::from_f64(v.to_f64()))
}

fn c<T: Real, U: Real>(v: T) -> U {
    U::from_f64(v.to_f64())
}

impl<T: Real> CastReal for Particle<T> {
    type As<U: Real> = Particle<U>;
    fn cast<U: Real>(&self) -> Particle<U> {
        Particle {
            position: c3(self.position),
            inv_mass: c(self.inv_mass),
            velocity: c3(self.velocity),
            mass: c(self.mass),
        }
    }
}

impl<T: Real> CastReal for State<T> {
    type As<U: Real> = State<U>;
    fn cast<U: Real>(&self) -> State<U> {
        State {
            position: c3(self.position),
            pad0: U::ZERO,
            velocity: c3(self.velocity),
            pad1: U::ZERO,
        }
    }
}

impl<T: Real> CastReal for Attractor<T> {
    type As<U: Real> = Attractor<U>;
    fn cast<U: Real>(&self) -> Attractor<U> {
        Attractor {
            center: c3(self.center),
            gm: c(self.gm),
            min_distance2: c(self.min_distance2),
            softening2: c(self.softening2),
            pad0: U::ZERO,
            pad1: U::ZERO,
        }
    }
}

impl<T: Real> CastReal for Plane<T> {
    type As<U: Real> = Plane<U>;
    fn cast<U: Real>(&self) -> Plane<U> {
        Plane {
            normal: c3(self.normal),
            offset: c(self.offset),
            restitution: c(self.restitution),
            friction: c(self.friction),
            pad0: U::ZERO,
            pad1: U::ZERO,
        }
    }
}

impl<T: Real> CastReal for SpringEntry<T> {
    type As<U: Real> = SpringEntry<U>;
    fn cast<U: Real>(&self) -> SpringEntry<U> {
        SpringEntry {
            other: self.other,
            ks: c(self.ks),
            kd: c(self.kd),
            rest_length: c(self.rest_length),
        }
    }
}

impl<T: Real> CastReal for Params<T> {
    type As<U: Real> = Params<U>;
    fn cast<U: Real>(&self) -> Params<U> {
        Params {
            gravity: c3(self.gravity),
            dt: c(self.dt),
            wind: c3(self.wind),
            drag_kd: c(self.drag_kd),
            particle_count: self.particle_count,
            attractor_count: self.attractor_count,
            plane_count: self.plane_count,
            rest_speed: c(self.rest_speed),
            cg_tolerance: c(self.cg_tolerance),
            cg_max_iterations: self.cg_max_iterations,
            partial_count: self.partial_count,
            velocity_lag: c(self.velocity_lag),
            impact_time: self.impact_time,
            rtol: c(self.rtol),
            atol: c(self.atol),
            moving: self.moving,
            cg_floor: c(self.cg_floor),
            descent_iterations: self.descent_iterations,
            pad0: 0,
            pad1: 0,
        }
    }
}

/// One spring as seen from one of its two particles, in that particle's CSR row.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SpringEntry<T = f32> {
    /// The particle at the other end.
    pub other: u32,
    /// Spring constant k_s, N/m.
    pub ks: T,
    /// Damping constant k_d, N s/m.
    pub kd: T,
    /// Rest length d_0, metres.
    pub rest_length: T,
}

/// Per-scene constants, one uniform for every pass.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Params<T = f32> {
    /// Homogeneous gravity g, m/s^2 (zero when the scene has none).
    pub gravity: [T; 3],
    /// Seconds per step.
    pub dt: T,
    /// Drag's environment velocity V, m/s.
    pub wind: [T; 3],
    /// Drag coefficient k_d, kg/s.
    pub drag_kd: T,
    pub particle_count: u32,
    pub attractor_count: u32,
    pub plane_count: u32,
    /// Rest speed base 4 |g| dt, m/s: a contact slower than rest_speed / (1 - min(r, 0.95))
    /// stops instead of bouncing.
    pub rest_speed: T,
    /// `implicit_euler`: the relative residual |r| / |b| the solve stops at.
    pub cg_tolerance: T,
    /// `implicit_euler`: iterations per solve before it is an error.
    pub cg_max_iterations: u32,
    /// Workgroups of a per-particle dispatch (x times y), one partial sum each.
    pub partial_count: u32,
    /// `Integrator::velocity_lag` times dt, seconds: the collision response reflects
    /// v + velocity_lag g (the velocity that matches the position).
    pub velocity_lag: T,
    /// 1: the collision response acts at the time of impact (`Contact::ImpactTime`).
    pub impact_time: u32,
    /// `rk45`'s tolerance (`Scene::tolerance`).
    pub rtol: T,
    pub atol: T,
    /// Particles that are not pinned: `rk45`'s error norm is the RMS over their components.
    pub moving: u32,
    /// `implicit_euler` (CG): the f32 floor of the relative residual, the least accept bound
    /// (`scene::stability::solve_floor`).
    pub cg_floor: T,
    /// `implicit_euler` (block descent): sweeps over all colours per step.
    pub descent_iterations: u32,
    pub pad0: u32,
    pub pad1: u32,
}

/// `[interaction]` as the passes read it: the range, the law's constants, and the kernels'
/// coefficients, each computed once in f64 and rounded (`plan::lower`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InteractionParams<T = f32> {
    /// h, metres, and h^2.
    pub range: T,
    pub range2: T,
    /// 1 / cell width (`grid::cell_scale`).
    pub cell_scale: T,
    /// [`InteractionParams::SOFT_SPHERE`] or [`InteractionParams::SPH`].
    pub kind: u32,
    /// soft_sphere's k (N/m) or sph's pressure k.
    pub stiffness: T,
    /// soft_sphere's c, N s/m.
    pub damping: T,
    /// sph's rho0, kg/m^3, and mu.
    pub rest_density: T,
    pub viscosity: T,
    /// 1: p = k (rho - rho0); 0: its positive part.
    pub negative_pressure: u32,
    /// 315 / (64 pi h^9): W(d) = this (h^2 - d^2)^3.
    pub density_coeff: T,
    /// 45 / (pi h^6): grad W = -this (h - d)^2 n.
    pub grad_coeff: T,
    /// 45 / (pi h^6): lap W = this (h - d).
    pub lap_coeff: T,
    /// Slots of the hash table (`grid::table_size`, a power of two).
    pub slots: u32,
    /// wcsph: c0 (m/s), the Tait constant B = rho0 c0^2 / 7 (Pa), and 1 / c0^2.
    pub sound_speed: T,
    pub tait_b: T,
    pub inv_c02: T,
    /// wcsph: delta h c0 of the density diffusion, alpha h c0 of the artificial viscosity,
    /// 4 nu of the laminar one, and eta^2 = 0.01 h^2 (h = range / 2, the smoothing length).
    pub diffusion: T,
    pub alpha_hc: T,
    pub nu4: T,
    pub eta2: T,
    /// wcsph: the kernel ([`InteractionParams::WENDLAND_C2`], `SPIKY` or `POLY6`) and its
    /// gradient's coefficient: grad_i W = kernel_coeff w(d) (x_i - x_j) with w of
    /// `grad_factor`.
    pub kernel: u32,
    pub kernel_coeff: T,
    pub pad0: u32,
}

impl<T> InteractionParams<T> {
    pub const SOFT_SPHERE: u32 = 0;
    pub const SPH: u32 = 1;
    pub const WCSPH: u32 = 2;
    pub const WENDLAND_C2: u32 = 0;
    pub const SPIKY: u32 = 1;
    pub const POLY6: u32 = 2;
}

impl<T: Real> CastReal for InteractionParams<T> {
    type As<U: Real> = InteractionParams<U>;
    fn cast<U: Real>(&self) -> InteractionParams<U> {
        InteractionParams {
            range: c(self.range),
            range2: c(self.range2),
            cell_scale: c(self.cell_scale),
            kind: self.kind,
            stiffness: c(self.stiffness),
            damping: c(self.damping),
            rest_density: c(self.rest_density),
            viscosity: c(self.viscosity),
            negative_pressure: self.negative_pressure,
            density_coeff: c(self.density_coeff),
            grad_coeff: c(self.grad_coeff),
            lap_coeff: c(self.lap_coeff),
            slots: self.slots,
            sound_speed: c(self.sound_speed),
            tait_b: c(self.tait_b),
            inv_c02: c(self.inv_c02),
            diffusion: c(self.diffusion),
            alpha_hc: c(self.alpha_hc),
            nu4: c(self.nu4),
            eta2: c(self.eta2),
            kernel: self.kernel,
            kernel_coeff: c(self.kernel_coeff),
            pad0: self.pad0,
        }
    }
}

/// What the finite check found: the first step with a non-finite particle and the lowest id
/// in that step (WGSL: `atomic<u32>` for the first two). `u32::MAX` in `step` means nothing was found.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub struct Status {
    pub step: u32,
    pub particle: u32,
    /// Step number of the first step in the current submission (written before each one).
    pub base_step: u32,
    /// Why the run stopped at `step`: [`Status::NON_FINITE`] or [`Status::SOLVE`].
    pub reason: u32,
}

impl Status {
    pub const CLEAR: Status = Status {
        step: u32::MAX,
        particle: u32::MAX,
        base_step: 0,
        reason: 0,
    };
    /// A position or velocity went non-finite.
    pub const NON_FINITE: u32 = 0;
    /// `implicit_euler`'s solve did not converge.
    pub const SOLVE: u32 = 1;
}

/// One particle's vectors of `implicit_euler`'s conjugate-gradient solve (w unused in each).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct CgRow {
    /// The solution dv, m/s.
    pub dv: [f32; 4],
    /// The residual r = b - A dv.
    pub r: [f32; 4],
    /// The search direction p.
    pub p: [f32; 4],
    /// The product q = A p.
    pub q: [f32; 4],
    /// The right-hand side b of the solve (kept for the residual replacement).
    pub b: [f32; 4],
    /// The block-Jacobi preconditioner, the inverse of A's 3 x 3 diagonal block: xx, yy, zz
    /// here, xy, xz, yz in `pinv_off` (0 for a pinned particle).
    pub pinv: [f32; 4],
    pub pinv_off: [f32; 4],
    /// The last step's own right-hand side (a Newton correction's is not kept here): the
    /// accept bound's change |b - b_step| is the step's, not a step against a correction.
    pub b_step: [f32; 4],
}

/// The scalars of `implicit_euler`'s conjugate-gradient solve, and the run's totals (WGSL
/// twin in `shaders/solve/implicit_euler.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SolveState {
    /// |b|^2 of this step's right-hand side.
    pub bb: f32,
    /// r.z of the current iteration.
    pub rz: f32,
    /// alpha = r.z / p.q.
    pub alpha: f32,
    /// beta = (r.z)' / r.z.
    pub beta: f32,
    /// |r|^2 after the last iteration.
    pub rr: f32,
    /// Iterations this step.
    pub iterations: u32,
    /// 1 once |r| <= tolerance |b| (the later iterations of the step do nothing).
    pub converged: u32,
    /// Steps solved in this run.
    pub solves: u32,
    /// Iterations summed over the run.
    pub total_iterations: u32,
    /// The most iterations one step took.
    pub max_iterations: u32,
    /// The relative residual |r| / |b| the first unconverged solve stopped at.
    pub failed_residual: f32,
    /// Solves this run that stopped short of the tolerance and were taken under the accept
    /// bound (the run summary's warning).
    pub accepted: u32,
    /// The least true |r|^2 at a replacement so far this step.
    pub best_rr: f32,
    /// Replacements in a row without progress this step.
    pub stalls: u32,
    /// |b - b_last|^2 this step (0 at the first solve).
    pub change: f32,
    /// The accept bound on |r|^2 the last solve was judged by.
    pub bound2: f32,
    /// 1: this step's solve starts from dv = 0, the last step's dv being no better a guess
    /// (|b - A dv_last| >= |b|).
    pub cold: u32,
    /// The square of the relative residual this solve stops at (`cpu::solve`'s `tol2`):
    /// for a Newton correction the accept cap's, or `cg_tolerance`'s if larger (an inexact
    /// Newton step needs no more); for a step's solve `cg_tolerance`'s, or the accept cap's
    /// times `forcing2` if larger.
    pub tol2: f32,
    /// The last Newton correction's |b|^2 over that of the solve before it, at most 1: how
    /// far the linearised step left the nonlinear one, which the correction then solves
    /// only to the accept cap; the next step's solve need not go further than the cap times
    /// this (0 before the first correction and in a run without any).
    pub forcing2: f32,
}

/// Which step of a submission a `check_finite` dispatch belongs to; one per 256-byte slot of
/// a uniform buffer, selected with a dynamic offset.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct StepIndex {
    pub index: u32,
    pub pad0: u32,
    pub pad1: u32,
    pub pad2: u32,
}

/// `rk45`'s controller, one per scene, read and written on the GPU only (the host writes the
/// target at the start of a run of steps and reads the counts at its end).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Control {
    /// The step the current attempt takes, seconds.
    pub h: f32,
    /// The time reached within the current output interval (of `dt`), seconds.
    pub t: f32,
    /// The mean square of the last attempt's scaled error (its norm squared).
    pub msq: f32,
    /// The smallest and largest accepted step, seconds.
    pub h_min: f32,
    pub h_max: f32,
    /// Output intervals completed since the host set `wanted`.
    pub intervals: u32,
    /// Output intervals to complete; once `intervals` reaches it every rk45 kernel idles.
    pub wanted: u32,
    /// 1 while idle (target reached).
    pub idle: u32,
    /// The last attempt's outcome: 0 none (idle), 1 accepted, 2 rejected.
    pub outcome: u32,
    /// The current attempt ends the output interval (its h was cut to the time left).
    pub clipped: u32,
    pub accepted: u32,
    pub rejected: u32,
}

impl Control {
    /// The controller before the first step: the first attempt takes the whole output
    /// interval `dt`, and the smallest and largest accepted steps are not yet set.
    pub fn start(dt: f32) -> Control {
        Control {
            h: dt,
            t: 0.0,
            msq: 0.0,
            h_min: f32::INFINITY,
            h_max: 0.0,
            intervals: 0,
            wanted: 0,
            idle: 1,
            outcome: 0,
            clipped: 1,
            accepted: 0,
            rejected: 0,
        }
    }
}
