//! The plan: the ordered passes of one simulation step, and the data they run on, decided and
//! derived from the scene once by the lowering stage ([`lower()`], which returns a [`Setup`]).
//! Both engines are built from a `Setup` alone and walk its plan; the GPU engine builds
//! pipelines only for the passes in it, and `motes plan` prints it. A pass's `name()` is its
//! shader's file stem and its CPU function.
//!
//! By concern: the lowering in [`mod@lower`], the passes of a step here (`steps_of` and the
//! kernel grouping); the passes' facts in [`pass`], the force terms' rows in [`term`], the
//! buffers in [`buffer`], fused kernels in [`fusion`], the GPU's kernels in [`kernel`] (a
//! split pass's kernel rows in [`bindings`]) and the traffic model in [`traffic`]. `motes
//! plan` prints the plan as the GPU's kernels.

pub mod bindings;
pub mod buffer;
pub mod fusion;
pub mod kernel;
pub mod lower;
pub mod pass;
pub mod term;
pub mod traffic;

pub use buffer::{Access, Buffer, Counts};
pub use fusion::{Fused, Stage};
pub use kernel::Kernel;
pub use lower::{lower, plane, rest_speed, Setup, Springs};
use pass::fuse;
pub use pass::*;
pub use term::{Term, Terms, TERMS};
pub use traffic::Traffic;

use crate::layout::dispatch::dispatch_groups;
use crate::scene::{Integrator, Scene, Solver};

/// Which kernels the GPU runs for a plan's passes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Kernels {
    /// One generated kernel per integrator stage ([`Fused`]): the default.
    #[default]
    Fused,
    /// One kernel per pass, the plan's passes one by one (`--kernels per_pass`): a second
    /// reference for the fused kernels.
    PerPass,
}

impl Kernels {
    pub fn name(self) -> &'static str {
        match self {
            Kernels::Fused => "fused",
            Kernels::PerPass => "per_pass",
        }
    }
}

/// What the scene fixes for its whole run beyond the passes, which the GPU compiles into its
/// kernels as constants and as the code it generates (`engine::gpu::wgsl`): with one plane
/// the contact and the response are one plane's, with no loop over planes and none of the
/// crease and corner handling; with none there is no contact code at all. (The passes already
/// fix the rest: which terms act, the integrator and its stage.)
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Fixed {
    /// `[[planes]]`: how many.
    pub planes: u32,
    /// `contact = "impact_time"`.
    pub impact_time: bool,
    /// Some particle is pinned (inverse mass 0): without one, the kernels carry no test for it.
    pub pinned: bool,
    /// The most springs on one particle ([`Springs::longest_row`]): how many CG
    /// iterations one dispatch of the one-workgroup solve runs
    /// (`layout::dispatch::small_solve_chunk`).
    pub longest_row: u32,
    /// The solve is preconditioned by multigrid (`Plan::multigrid`): its loop trips per
    /// thread of one coarse cycle in one workgroup (`Hierarchy::cycle_trips`), 0 without.
    pub multigrid_trips: u32,
}

impl Fixed {
    pub fn multigrid(&self) -> bool {
        self.multigrid_trips > 0
    }

    /// Whether two planes can hold a particle at once: a crease, or a corner of three. Two
    /// planes always can somewhere (the contact band is relative to |x|, so even two parallel
    /// planes facing each other across a gap meet far enough from the origin), so this is
    /// two planes or more.
    pub fn creases(self) -> bool {
        self.planes >= 2
    }
}

impl Default for Fixed {
    /// No planes, and pinning tested for: what a plan of bare passes ([`Plan::with_passes`])
    /// assumes.
    fn default() -> Fixed {
        Fixed {
            planes: 0,
            impact_time: false,
            pinned: true,
            longest_row: 0,
            multigrid_trips: 0,
        }
    }
}

/// The passes of one step, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The passes of one step: each sub-step's, then the finite check (for `rk45`, one
    /// attempt's, repeated until each output interval is covered).
    pub passes: Vec<Pass>,
    /// Passes run once before the first step and after the state is replaced: verlet's first
    /// force evaluation, stored for its first kick-drift. Empty for the other integrators.
    pub prologue: Vec<Pass>,
    /// The scene's integrator.
    pub integrator: Integrator,
    /// The scene's step, seconds: the output interval (for `rk45`, also its first step); each
    /// sub-step is `dt / substeps` (`Setup::params.dt`).
    pub dt: f32,
    pub particle_count: u32,
    /// Equal sub-steps each step is split into (`[simulation] substeps`, resolved: `auto`
    /// becomes the smallest count the stability advisor finds stable).
    pub substeps: u32,
    /// The settings of `implicit_euler`'s solve, with the preconditioner decided: `Multigrid`
    /// or `BlockJacobi`, never `Auto` (`plan::lower`).
    pub solver: Solver,
    /// `block_descent`: where each colour starts in the colour order
    /// (`layout::colour::Colouring::starts`); empty for the other solvers.
    pub colours: Vec<u32>,
    /// `cg` with the multigrid preconditioner: the nodes of each coarse level of its
    /// hierarchy (`Setup::multigrid`), finest first; empty where the solve keeps block Jacobi.
    pub multigrid: Vec<u32>,
    /// How the GPU groups the passes into kernels.
    pub kernels: Kernels,
    /// What else the scene fixes, compiled into the GPU's kernels.
    pub fixed: Fixed,
}

impl Plan {
    /// The same plan with its passes grouped into `kernels` on the GPU.
    pub fn with_kernels(mut self, kernels: Kernels) -> Plan {
        self.kernels = kernels;
        self
    }

    /// A plan of exactly these passes (for tests and tools; scenes are lowered, [`lower()`]),
    /// for the integrator of its first stage (Euler without one).
    pub fn with_passes(passes: Vec<Pass>, particle_count: u32) -> Plan {
        let integrator = passes
            .iter()
            .find_map(|p| match p {
                Pass::Integrate(s) => Some(s.integrator),
                _ => None,
            })
            .unwrap_or(Integrator::Euler);
        Plan {
            passes,
            prologue: Vec::new(),
            integrator,
            dt: 1e-3,
            particle_count,
            substeps: 1,
            solver: Solver::default(),
            colours: Vec::new(),
            multigrid: Vec::new(),
            kernels: Kernels::PerPass,
            fixed: Fixed::default(),
        }
    }

    /// `rk45`: `passes` is one attempt, repeated until each output interval is covered.
    pub fn adaptive(&self) -> bool {
        self.integrator.adaptive()
    }

    /// The step's passes with each stage's passes grouped into one [`Fused`] kernel: its force
    /// terms and its update, the collision response and the finite check joining the stage
    /// that precedes them; `SolveImplicit` stays between its stage's forces and update.
    pub fn fused_passes(&self) -> Vec<Pass> {
        fuse(&self.passes)
    }

    /// The passes of the prologue ([`Plan::prologue`]), grouped into kernels as the step's are.
    pub fn prologue_listed(&self) -> Vec<Pass> {
        match self.kernels {
            Kernels::PerPass => self.prologue.clone(),
            Kernels::Fused => fuse(&self.prologue),
        }
    }

    /// The distinct passes of the prologue and of the step as grouped into kernels, in
    /// first-use order.
    pub fn distinct_listed(&self) -> Vec<Pass> {
        let mut out: Vec<Pass> = Vec::new();
        for p in self.prologue_listed().into_iter().chain(self.listed()) {
            if !out.contains(&p) {
                out.push(p);
            }
        }
        out
    }

    /// Every buffer some pass binds.
    pub fn buffers(&self) -> Vec<Buffer> {
        let mut out: Vec<Buffer> = self
            .distinct_listed()
            .iter()
            .flat_map(|p| p.buffers())
            .collect();
        out.sort();
        out.dedup();
        out
    }

    pub fn uses(&self, buffer: Buffer) -> bool {
        self.distinct_listed()
            .iter()
            .any(|p| p.buffers().contains(&buffer))
    }

    /// Workgroups (x, y) of every per-particle dispatch: one thread per particle, split over
    /// y when x would exceed the per-dimension limit.
    pub fn workgroups(&self) -> (u32, u32) {
        dispatch_groups(self.particle_count)
    }

    /// The kernels of one step as listed by `motes plan` (the implicit solve as one entry).
    pub fn listed(&self) -> Vec<Pass> {
        match self.kernels {
            Kernels::PerPass => self.passes.clone(),
            Kernels::Fused => self.fused_passes(),
        }
    }
}

/// The passes of one step and the prologue (`plan::lower` decides the rest): exactly the work
/// the scene's effects need, a force pass per effect present, repeated before each integrator
/// stage, then the collision response only when there are planes; all of it once per each of
/// `substeps` sub-steps, and the finite check once per step; `descent`: `implicit_euler` by
/// block descent. One function, read top to bottom in the order a step runs.
pub(super) fn steps_of(scene: &Scene, substeps: u32, descent: bool) -> (Vec<Pass>, Vec<Pass>) {
    // Only effects that act: a section present at zero strength (g = 0, drag kd = 0,
    // springs all ks = kd = 0) adds nothing, so it gets no pass and no buffer
    // (`Scene::inert_sections`).
    // The neighbour grid (and sph's densities) of the stage's state, before its forces.
    let mut neighbours = Vec::new();
    if let Some(i) = scene.interaction {
        neighbours.push(Pass::BuildGrid);
        if matches!(i.law, crate::scene::InteractionLaw::Sph { .. }) {
            neighbours.push(Pass::SphDensity);
        }
    }
    // The force terms in `Terms::ORDER`, the one order every path sums them in (the
    // per-pass reference, the fused CPU kernels and the generated WGSL): the ones that add,
    // then the plane contact, which acts on their sum.
    let acting = acting_terms(scene);
    let mut forces = vec![Pass::ClearForces];
    forces.extend(acting.each().map(Pass::Term));
    let additive: Vec<Pass> = forces[1..]
        .iter()
        .copied()
        .filter(|p| *p != Pass::Term(Terms::CONTACT))
        .collect();
    let forces: Vec<Pass> = neighbours.iter().chain(&forces).copied().collect();
    let contact: &[Pass] = if scene.planes.is_empty() {
        &[]
    } else {
        &[Pass::Term(Terms::CONTACT)]
    };
    let mut substep = Vec::new();
    let mut prologue = Vec::new();
    let rk45 = |index| {
        Pass::Integrate(Stage {
            integrator: Integrator::Rk45,
            index,
        })
    };
    if scene.integrator == Integrator::Rk45 {
        // One attempt: k_1 from the last accepted attempt (first same as last), or
        // evaluated afresh where the collision response may have moved the particle since;
        // six evaluations; the controller; keeping or undoing the attempt.
        let planes = !scene.planes.is_empty();
        if planes {
            substep.extend_from_slice(&forces);
            substep.push(rk45(8));
        } else {
            substep.push(rk45(0));
            prologue.extend_from_slice(&forces);
            prologue.push(rk45(7));
        }
        for index in 1..crate::scene::RK45_STAGES {
            substep.extend_from_slice(&forces);
            substep.push(rk45(index));
        }
        substep.push(Pass::Rk45Control);
        substep.push(Pass::Rk45Finish { resolve: planes });
    }
    if scene.integrator == Integrator::Verlet {
        // Kick-drift with the stored force (the plane contact acts on it at the current
        // state), then the force at the new state, stored before the contact for the
        // next step, and the closing kick.
        let stage = |index| {
            Pass::Integrate(Stage {
                integrator: Integrator::Verlet,
                index,
            })
        };
        substep.push(Pass::LoadForces);
        substep.extend_from_slice(contact);
        substep.push(stage(0));
        substep.extend_from_slice(&neighbours);
        substep.push(Pass::ClearForces);
        substep.extend_from_slice(&additive);
        substep.push(Pass::StoreForces);
        substep.extend_from_slice(contact);
        substep.push(stage(1));
        prologue.extend_from_slice(&neighbours);
        prologue.push(Pass::ClearForces);
        prologue.extend_from_slice(&additive);
        prologue.push(Pass::StoreForces);
    }
    for index in 0..scene.integrator.stages() {
        if matches!(scene.integrator, Integrator::Verlet | Integrator::Rk45) {
            break;
        }
        if descent {
            // Springs and drag are the solve's, inside the incremental potential.
            substep.extend(
                forces
                    .iter()
                    .filter(|p| !matches!(p, Pass::Term(Terms::SPRINGS) | Pass::Term(Terms::DRAG))),
            );
            substep.push(Pass::SolveDescent);
        } else if scene.integrator == Integrator::ImplicitEuler {
            // The linearised step (stage 1 also keeps (x0, v0) for the corrections),
            // then each Newton correction at the state it reached (stage 2). Only with
            // springs: they are what the step linearises (drag is linear, the other
            // forces enter explicitly), and without them the step stays the one the
            // closed-form tests hold implicit Euler to.
            let newton = if scene.springs_act() {
                scene.solver.newton
            } else {
                0
            };
            substep.extend_from_slice(&forces);
            substep.push(Pass::SolveImplicit);
            substep.push(Pass::Integrate(Stage {
                integrator: Integrator::ImplicitEuler,
                index: u32::from(newton > 0),
            }));
            for _ in 0..newton {
                substep.extend_from_slice(&forces);
                substep.push(Pass::SolveNewton);
                substep.push(Pass::Integrate(Stage {
                    integrator: Integrator::ImplicitEuler,
                    index: 2,
                }));
            }
            continue;
        } else {
            substep.extend_from_slice(&forces);
        }
        substep.push(Pass::Integrate(Stage {
            integrator: scene.integrator,
            index,
        }));
    }
    if !scene.planes.is_empty() && scene.integrator != Integrator::Rk45 {
        substep.push(Pass::ResolvePlaneCollisions);
    }
    // wcsph: the density advances once per sub-step, from the state at its first grid
    // (the sub-step's start, or verlet's kick-drift), before that stage's forces.
    if matches!(
        scene.interaction.map(|i| i.law),
        Some(crate::scene::InteractionLaw::Wcsph(_))
    ) {
        let at = substep
            .iter()
            .position(|p| *p == Pass::BuildGrid)
            .expect("an interaction's stages build the grid")
            + 1;
        substep.splice(at..at, [Pass::WcsphRate, Pass::WcsphAdvance]);
    }
    let mut passes = Vec::with_capacity(substep.len() * substeps as usize + 1);
    for _ in 0..substeps {
        passes.extend_from_slice(&substep);
    }
    // rk45's finish checks the state it keeps (`rk45_finish`).
    if !scene.integrator.adaptive() {
        passes.push(Pass::CheckFinite);
    }
    (passes, prologue)
}

/// The force terms that act in `scene`: a section present at zero strength adds nothing.
pub fn acting_terms(scene: &Scene) -> Terms {
    let mut t = Terms::default();
    for (term, acts) in [
        (Terms::GRAVITY, scene.acting_gravity().is_some()),
        (Terms::ATTRACTORS, !scene.attractors.is_empty()),
        (Terms::DRAG, scene.acting_drag().is_some()),
        (Terms::SPRINGS, scene.springs_act()),
        (Terms::INTERACTION, scene.interaction.is_some()),
        (
            Terms::WALLS,
            !scene.planes.is_empty()
                && matches!(
                    scene.interaction.map(|i| i.law),
                    Some(crate::scene::InteractionLaw::Wcsph(_))
                ),
        ),
        (Terms::CONTACT, !scene.planes.is_empty()),
    ] {
        if acts {
            t = t.with(term);
        }
    }
    t
}
