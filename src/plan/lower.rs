//! The lowering stage: a [`Scene`] becomes what runs and what it runs on, once ([`lower`]).
//!
//! ```text
//! Scene ──lower──> Setup { plan, params, particles, springs, attractors, planes,
//!                          interaction, multigrid, colouring, control, counts }
//!                    ├──> CpuEngine::new(&setup)
//!                    └──> GpuEngine::new(&ctx, &setup)
//! ```
//!
//! Every decision is made here and written into the [`Plan`]: the sub-step count, the passes,
//! which implicit solver and preconditioner, the colouring, what the GPU compiles in
//! ([`Fixed`]). Every table the engines read is derived here from the scene, once: the uniform
//! at the sub-step, the particles as the engines store them, the spring graph's CSR rows, the
//! attractors, planes and interaction constants in their `layout` form, the multigrid
//! hierarchy, the colouring, rk45's controller and the buffer counts. The engines are built
//! from a [`Setup`] alone and never read a [`Scene`]; the parity tests hand both engines the
//! same one. New state a feature adds (spin, contact history, chunks) is a field here.

use glam::Vec3;

use super::{steps_of, Counts, Fixed, Kernels, Plan};
use crate::layout::colour::Colouring;
use crate::layout::multigrid::Hierarchy;
use crate::layout::{self, Control, InteractionParams, Params, Particle, SpringEntry};
use crate::scene::{
    stability, Contact, Drag, ImplicitSolver, Integrator, InteractionLaw, Preconditioner, Scene,
    SphKernel, Substeps, MULTIGRID_KAPPA,
};

/// A scene lowered: its plan and the data the plan runs on, each derived once. Both engines
/// are built from this alone.
#[derive(Clone, Debug)]
pub struct Setup {
    /// What runs, and every decision behind it.
    pub plan: Plan,
    /// The uniform every pass reads, at the sub-step (`dt` is the scene's step over
    /// `plan.substeps`, with the rest speed, the velocity lag and the CG floor at it).
    pub params: Params,
    /// The initial state as the engines store it: pinned particles with inverse mass 0 and
    /// zero velocity.
    pub particles: Vec<Particle>,
    /// The spring graph's CSR rows.
    pub springs: Springs,
    /// `[[attractors]]` as the passes read them (G M, squared distances).
    pub attractors: Vec<layout::Attractor>,
    /// `[[planes]]` as N . x = c.
    pub planes: Vec<layout::Plane>,
    /// `[interaction]`'s constants and kernel coefficients, `None` without one.
    pub interaction: Option<InteractionParams>,
    /// Each particle's density and pressure at the start: `wcsph`'s state, at rest in
    /// hydrostatic balance (`layout::fluid::initial_density`); zeros for `sph`, which
    /// computes them at every stage; empty without `[interaction]`.
    pub density: Vec<[f32; 2]>,
    /// The multigrid preconditioner's hierarchy: empty where the solve keeps block Jacobi
    /// (`plan.solver.preconditioner` says which).
    pub multigrid: Hierarchy,
    /// The hierarchy as the GPU reads it (`Hierarchy::gpu_index`), empty without multigrid.
    pub multigrid_index: Vec<u32>,
    /// `block_descent`'s colouring of the spring graph (empty for the other solvers).
    pub colouring: Colouring,
    /// rk45's controller at the start: the first step is the output interval.
    pub control: Control,
    /// The sizes buffer lengths are derived from.
    pub counts: Counts,
}

/// The springs as a CSR adjacency: particle i's springs are
/// `entries[offsets[i]..offsets[i + 1]]`, in the order the scene lists them. Each spring
/// appears in both of its particles' rows, so each particle gathers its own spring forces
/// with no atomics and a fixed summation order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Springs {
    pub offsets: Vec<u32>,
    pub entries: Vec<SpringEntry>,
    /// Each entry's spring: its index in the scene's list.
    pub spring_of: Vec<u32>,
}

impl Springs {
    /// The CSR rows of the scene's springs.
    pub fn of(scene: &Scene) -> Springs {
        layout::builds::count(|b| b.csr += 1);
        let n = scene.particles.len();
        let mut offsets = vec![0u32; n + 1];
        for s in &scene.springs {
            offsets[s.a as usize + 1] += 1;
            offsets[s.b as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut entries = vec![SpringEntry::default(); 2 * scene.springs.len()];
        let mut spring_of = vec![0u32; entries.len()];
        for (k, s) in scene.springs.iter().enumerate() {
            for (me, other) in [(s.a, s.b), (s.b, s.a)] {
                let slot = &mut fill[me as usize];
                entries[*slot as usize] = SpringEntry {
                    other,
                    ks: s.ks,
                    kd: s.kd,
                    rest_length: s.rest_length,
                };
                spring_of[*slot as usize] = k as u32;
                *slot += 1;
            }
        }
        Springs {
            offsets,
            entries,
            spring_of,
        }
    }

    /// The entries of particle `i`'s row.
    pub fn row(&self, i: usize) -> &[SpringEntry] {
        &self.entries[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// The most springs on one particle, the longest row (0 without springs).
    pub fn longest_row(&self) -> u32 {
        self.offsets
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }
}

/// The scene lowered: its plan, with every decision made, and the data it runs on.
pub fn lower(scene: &Scene) -> Setup {
    let n = scene.particle_count();
    let particles = initial_particles(scene);
    let springs = Springs::of(scene);
    let substeps = match scene.substeps {
        Substeps::Fixed(n) => n.max(1),
        Substeps::Auto => stability::advise(scene).auto_substeps(scene),
    };
    let h = scene.dt / substeps as f32;
    let implicit = scene.integrator == Integrator::ImplicitEuler;
    let descent = implicit && scene.solver.method == ImplicitSolver::BlockDescent;
    let colouring = if descent {
        Colouring::greedy(&springs.offsets, |k| springs.entries[k].other)
    } else {
        Colouring::default()
    };
    let multigrid = multigrid(scene, &springs);
    let mut solver = scene.solver;
    if implicit && !descent {
        solver.preconditioner = if multigrid.is_empty() {
            Preconditioner::BlockJacobi
        } else {
            Preconditioner::Multigrid
        };
    }
    let multigrid_index = if multigrid.is_empty() {
        Vec::new()
    } else {
        multigrid.gpu_index(&springs.offsets)
    };
    let (passes, prologue) = steps_of(scene, substeps, descent);
    let plan = Plan {
        passes,
        prologue,
        integrator: scene.integrator,
        dt: scene.dt,
        particle_count: n as u32,
        substeps,
        solver,
        colours: colouring.starts.clone(),
        multigrid: multigrid.levels.iter().map(|l| l.nodes).collect(),
        kernels: Kernels::Fused,
        fixed: Fixed {
            planes: scene.planes.len() as u32,
            impact_time: scene.contact == Contact::ImpactTime,
            pinned: particles.iter().any(|p| p.inv_mass == 0.0),
            longest_row: springs.longest_row(),
            multigrid_trips: multigrid.cycle_trips(),
        },
    };
    let counts = Counts {
        particles: n as u64,
        springs: scene.springs.len() as u64,
        attractors: scene.attractors.len() as u64,
        planes: scene.planes.len() as u64,
        multigrid_index: multigrid_index.len() as u64,
        multigrid_data: if multigrid.is_empty() {
            0
        } else {
            multigrid.gpu_data_len(n) as u64
        },
    };
    let params = params(scene, h);
    let interaction = interaction(scene);
    let density = match interaction {
        Some(ip) if ip.kind == InteractionParams::<f32>::WCSPH => {
            layout::fluid::initial_density(&ip, params.gravity, &particles)
        }
        Some(_) => vec![[0.0; 2]; n],
        None => Vec::new(),
    };
    Setup {
        params,
        attractors: attractors(scene),
        planes: scene.planes.iter().map(plane).collect(),
        interaction,
        density,
        control: Control::start(scene.dt),
        plan,
        particles,
        springs,
        multigrid,
        multigrid_index,
        colouring,
        counts,
    }
}

impl Setup {
    /// The same setup with its passes grouped into `kernels` on the GPU.
    pub fn with_kernels(mut self, kernels: Kernels) -> Setup {
        self.plan.kernels = kernels;
        self
    }
}

/// The particles as the engines store them: pinned ones with inverse mass 0 and zero velocity.
fn initial_particles(scene: &Scene) -> Vec<Particle> {
    scene
        .particles
        .iter()
        .map(|p| Particle {
            position: p.position.to_array(),
            inv_mass: if p.pinned { 0.0 } else { 1.0 / p.mass },
            velocity: if p.pinned {
                [0.0; 3]
            } else {
                p.velocity.to_array()
            },
            mass: p.mass,
        })
        .collect()
}

/// Base of the rest speed at step `h`, 4 |g| h: a contact whose inward normal speed is below
/// `rest_speed / (1 - min(r, 0.95))` stops instead of bouncing. Each bounce of a particle that
/// should be resting injects up to about 2 |g| h (late detection, and explicit Euler's lag),
/// so its bounces settle at about c |g| h / (1 - r) with c <= 4 for every integrator; zeroing
/// below that ends the endless micro-bounce at r |g| h.
pub fn rest_speed(scene: &Scene, h: f32) -> f32 {
    4.0 * scene.gravity.map_or(0.0, |g| g.length()) * h
}

/// The uniform at the sub-step `h`.
fn params(scene: &Scene, h: f32) -> Params {
    let drag = scene.drag.unwrap_or(Drag {
        kd: 0.0,
        wind: Vec3::ZERO,
    });
    Params {
        gravity: scene.gravity.unwrap_or(Vec3::ZERO).to_array(),
        dt: h,
        wind: drag.wind.to_array(),
        drag_kd: drag.kd,
        particle_count: scene.particles.len() as u32,
        attractor_count: scene.attractors.len() as u32,
        plane_count: scene.planes.len() as u32,
        rest_speed: rest_speed(scene, h),
        cg_tolerance: scene.solver.cg_tolerance,
        cg_max_iterations: scene.solver.cg_max_iterations,
        cg_floor: stability::solve_floor(scene, h),
        descent_iterations: scene.solver.iterations,
        pad0: 0,
        pad1: 0,
        partial_count: {
            let (x, y) = layout::dispatch::dispatch_groups(scene.particles.len() as u32);
            x * y
        },
        velocity_lag: scene.integrator.velocity_lag() * h,
        impact_time: u32::from(scene.contact == Contact::ImpactTime),
        rtol: scene.tolerance.rtol,
        atol: scene.tolerance.atol,
        moving: scene.particles.iter().filter(|p| !p.pinned).count() as u32,
    }
}

/// `[interaction]` as the passes read it, or `None` without one: the kernels' coefficients
/// computed once in f64 and rounded.
fn interaction(scene: &Scene) -> Option<InteractionParams> {
    let i = scene.interaction?;
    let h = i.range as f64;
    let pi = std::f64::consts::PI;
    let mut p = InteractionParams {
        range: i.range,
        range2: i.range * i.range,
        cell_scale: layout::grid::cell_scale(i.range),
        density_coeff: (315.0 / (64.0 * pi * h.powi(9))) as f32,
        grad_coeff: (45.0 / (pi * h.powi(6))) as f32,
        lap_coeff: (45.0 / (pi * h.powi(6))) as f32,
        slots: layout::grid::table_size(scene.particles.len()) as u32,
        ..Default::default()
    };
    match i.law {
        InteractionLaw::SoftSphere { stiffness, damping } => {
            p.kind = InteractionParams::<f32>::SOFT_SPHERE;
            p.stiffness = stiffness;
            p.damping = damping;
        }
        InteractionLaw::Sph {
            rest_density,
            stiffness,
            viscosity,
            negative_pressure,
        } => {
            p.kind = InteractionParams::<f32>::SPH;
            p.stiffness = stiffness;
            p.rest_density = rest_density;
            p.viscosity = viscosity;
            p.negative_pressure = u32::from(negative_pressure);
        }
        InteractionLaw::Wcsph(w) => {
            let (rho0, c0) = (w.rest_density as f64, w.sound_speed as f64);
            let hs = h / 2.0;
            p.kind = InteractionParams::<f32>::WCSPH;
            p.rest_density = w.rest_density;
            p.sound_speed = w.sound_speed;
            p.tait_b = (rho0 * c0 * c0 / layout::TAIT_GAMMA as f64) as f32;
            p.inv_c02 = (1.0 / (c0 * c0)) as f32;
            p.diffusion = (w.density_diffusion as f64 * hs * c0) as f32;
            p.alpha_hc = (w.artificial_viscosity as f64 * hs * c0) as f32;
            p.nu4 = (4.0 * w.laminar_viscosity as f64) as f32;
            p.eta2 = (0.01 * hs * hs) as f32;
            let (kernel, coeff) = match w.kernel {
                // W = 21 / (16 pi hs^3) (1 - q/2)^4 (2 q + 1), q = d / hs:
                // grad W = -105 / (16 pi hs^5) (1 - d / range)^3 r.
                SphKernel::WendlandC2 => (
                    InteractionParams::<f32>::WENDLAND_C2,
                    -105.0 / (16.0 * pi * hs.powi(5)),
                ),
                // W = 15 / (pi h^6) (h - d)^3: grad W = -45 / (pi h^6) (h - d)^2 / d r.
                SphKernel::Spiky => (InteractionParams::<f32>::SPIKY, -45.0 / (pi * h.powi(6))),
                // W = 315 / (64 pi h^9) (h^2 - d^2)^3: grad W = -945 / (32 pi h^9) (h^2 - d^2)^2 r.
                SphKernel::Poly6 => (
                    InteractionParams::<f32>::POLY6,
                    -945.0 / (32.0 * pi * h.powi(9)),
                ),
            };
            p.kernel = kernel;
            p.kernel_coeff = coeff as f32;
        }
    }
    Some(p)
}

fn attractors(scene: &Scene) -> Vec<layout::Attractor> {
    scene
        .attractors
        .iter()
        .map(|a| layout::Attractor {
            center: a.center.to_array(),
            gm: a.g_const * a.mass,
            min_distance2: a.min_distance * a.min_distance,
            softening2: a.softening * a.softening,
            pad0: 0.0,
            pad1: 0.0,
        })
        .collect()
}

/// A plane as the engines store it, N . x = c, with c = N . P computed in f64 and rounded
/// once, so that a plane through the origin's neighbourhood given by a far-away point P loses
/// nothing to the cancellation in N . (x - P).
pub fn plane(p: &crate::scene::Plane) -> layout::Plane {
    layout::Plane {
        normal: p.normal.to_array(),
        offset: p.normal.as_dvec3().dot(p.point.as_dvec3()) as f32,
        restitution: p.restitution,
        friction: p.friction,
        pad0: 0.0,
        pad1: 0.0,
    }
}

/// The multigrid preconditioner's hierarchy of the spring graph, where the solve takes it:
/// `cg` under `multigrid`, or under `auto` from the conditioning [`MULTIGRID_KAPPA`] at the
/// scene's step; empty (block Jacobi) for another preconditioner or solver, a graph that does
/// not coarsen, or a hierarchy too large for the GPU's one-workgroup build and cycle
/// (`Hierarchy::fits_one_workgroup`), on both engines alike.
fn multigrid(scene: &Scene, springs: &Springs) -> Hierarchy {
    let wanted = match scene.solver.preconditioner {
        Preconditioner::Multigrid => true,
        Preconditioner::BlockJacobi => false,
        Preconditioner::Auto => stability::conditioning(scene, scene.dt) >= MULTIGRID_KAPPA,
    };
    if scene.integrator != Integrator::ImplicitEuler
        || scene.solver.method != ImplicitSolver::Cg
        || !wanted
    {
        return Hierarchy::default();
    }
    let other: Vec<u32> = springs.entries.iter().map(|e| e.other).collect();
    let hierarchy = Hierarchy::build(&springs.offsets, &other, &springs.spring_of);
    if hierarchy.fits_one_workgroup(springs.longest_row()) {
        hierarchy
    } else {
        Hierarchy::default()
    }
}
