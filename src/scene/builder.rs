//! [`SceneBuilder`]: a scene from Rust code, and the one validator every scene passes
//! through (the TOML reader, `scene::file`, ends in [`SceneBuilder::build`] too), with the
//! checks that name a bad key, its value and the allowed range.

use glam::Vec3;

use super::checks::*;
use super::model::*;
use super::stability;
use crate::error::{Error, Result};

impl Scene {
    pub fn builder() -> SceneBuilder {
        SceneBuilder::default()
    }
}

/// Builds a [`Scene`] from Rust code; `build` validates everything.
#[derive(Clone, Debug)]
pub struct SceneBuilder {
    dt: f32,
    steps: u64,
    integrator: Integrator,
    seed: u64,
    particles: Vec<ParticleInit>,
    springs: Vec<Spring>,
    gravity: Option<Vec3>,
    attractors: Vec<Attractor>,
    drag: Option<Drag>,
    planes: Vec<Plane>,
    interaction: Option<Interaction>,
    substeps: Substeps,
    contact: Contact,
    tolerance: Tolerance,
    solver: Solver,
    spring_groups: Vec<SpringGroup>,
}

impl Default for SceneBuilder {
    fn default() -> Self {
        SceneBuilder {
            dt: 1e-3,
            steps: 1000,
            integrator: Integrator::Rk4,
            seed: 0,
            particles: Vec::new(),
            springs: Vec::new(),
            gravity: None,
            attractors: Vec::new(),
            drag: None,
            planes: Vec::new(),
            interaction: None,
            substeps: Substeps::Fixed(1),
            contact: Contact::AfterStep,
            tolerance: Tolerance::default(),
            solver: Solver::default(),
            spring_groups: Vec::new(),
        }
    }
}
impl SceneBuilder {
    /// Seconds per step, > 0 (default 0.001).
    pub fn dt(mut self, dt: f32) -> Self {
        self.dt = dt;
        self
    }
    /// Default run length (default 1000).
    pub fn steps(mut self, steps: u64) -> Self {
        self.steps = steps;
        self
    }
    /// Default rk4.
    pub fn integrator(mut self, integrator: Integrator) -> Self {
        self.integrator = integrator;
        self
    }
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
    /// Adds a particle; its id is the number of particles added before it.
    pub fn particle(mut self, p: ParticleInit) -> Self {
        self.particles.push(p);
        self
    }
    pub fn particles(mut self, ps: impl IntoIterator<Item = ParticleInit>) -> Self {
        self.particles.extend(ps);
        self
    }
    /// The id the next added particle will get.
    pub fn next_id(&self) -> u32 {
        self.particles.len() as u32
    }
    pub fn spring(mut self, s: Spring) -> Self {
        self.springs.push(s);
        self
    }
    /// Names the springs added from now on (in messages such as the stability advisor's);
    /// default `springs`.
    pub fn spring_group(mut self, name: impl Into<String>) -> Self {
        self.spring_groups.push(SpringGroup {
            name: name.into(),
            first: self.springs.len(),
        });
        self
    }
    /// Sub-steps per step (default 1).
    pub fn substeps(mut self, substeps: Substeps) -> Self {
        self.substeps = substeps;
        self
    }
    /// When the plane collision response acts (default `Contact::AfterStep`).
    pub fn contact(mut self, contact: Contact) -> Self {
        self.contact = contact;
        self
    }
    /// `rk45`'s error tolerance (default rtol 1e-6, atol 1e-9).
    pub fn tolerance(mut self, tolerance: Tolerance) -> Self {
        self.tolerance = tolerance;
        self
    }
    /// The conjugate-gradient settings of `implicit_euler`.
    pub fn solver(mut self, solver: Solver) -> Self {
        self.solver = solver;
        self
    }
    pub fn gravity(mut self, g: Vec3) -> Self {
        self.gravity = Some(g);
        self
    }
    pub fn attractor(mut self, a: Attractor) -> Self {
        self.attractors.push(a);
        self
    }
    pub fn drag(mut self, kd: f32, wind: Vec3) -> Self {
        self.drag = Some(Drag { kd, wind });
        self
    }
    pub fn plane(mut self, p: Plane) -> Self {
        self.planes.push(p);
        self
    }
    pub fn interaction(mut self, i: Interaction) -> Self {
        self.interaction = Some(i);
        self
    }

    /// `[simulation]`: the step, substeps, tolerances and the solver's limits.
    fn check_simulation(&self) -> Result<()> {
        check_positive("simulation.dt", self.dt)?;
        if self.substeps == Substeps::Fixed(0) {
            return Err(Error::invalid(
                "simulation.substeps",
                0,
                "must be an integer >= 1, or \"auto\"",
            ));
        }
        check_positive("simulation.cg_tolerance", self.solver.cg_tolerance)?;
        check_positive("simulation.tolerance.rtol", self.tolerance.rtol)?;
        check_positive("simulation.tolerance.atol", self.tolerance.atol)?;
        if self.integrator == Integrator::Rk45 && self.substeps != Substeps::Fixed(1) {
            return Err(Error::invalid(
                "simulation.substeps",
                match self.substeps {
                    Substeps::Fixed(n) => n.to_string(),
                    Substeps::Auto => "\"auto\"".into(),
                },
                "must be 1 with integrator \"rk45\", which chooses its own steps",
            ));
        }
        if self.integrator == Integrator::Rk45
            && matches!(
                self.interaction.map(|i| i.law),
                Some(crate::scene::InteractionLaw::Wcsph(_))
            )
        {
            return Err(Error::invalid(
                "simulation.integrator",
                "\"rk45\"",
                "cannot run interaction.kind = \"wcsph\": its density is advanced once per \
                 step by the continuity equation, outside rk45's stages and error control; \
                 use \"symplectic_euler\" or \"verlet\" at the advisor's acoustic step",
            ));
        }
        if self.solver.newton > MAX_NEWTON {
            return Err(Error::invalid(
                "simulation.newton_iterations",
                self.solver.newton,
                format!("must be an integer in 0..={MAX_NEWTON}"),
            ));
        }
        if !(1..=crate::scene::MAX_DESCENT_ITERATIONS).contains(&self.solver.iterations) {
            return Err(Error::invalid(
                "simulation.iterations",
                self.solver.iterations,
                format!("must be an integer in 1..={MAX_DESCENT_ITERATIONS}"),
            ));
        }
        Ok(())
    }

    /// At least one particle, at most u32::MAX / 2, each finite with a positive mass.
    fn check_particles(&self) -> Result<()> {
        if self.particles.is_empty() {
            return Err(Error::invalid(
                "particles",
                "[]",
                "a scene needs at least one particle",
            ));
        }
        if self.particles.len() > u32::MAX as usize / 2 {
            return Err(Error::invalid(
                "particles",
                self.particles.len(),
                format!("at most {} particles", u32::MAX / 2),
            ));
        }
        for (i, p) in self.particles.iter().enumerate() {
            check_finite3(&format!("particle {i} position"), p.position)?;
            check_finite3(&format!("particle {i} velocity"), p.velocity)?;
            check_positive(&format!("particle {i} mass"), p.mass)?;
        }
        Ok(())
    }

    /// Each spring between two different existing particles, with its rest length (the
    /// particles' initial distance when none is given).
    fn resolve_springs(&self) -> Result<Vec<ResolvedSpring>> {
        let n = self.particles.len() as u64;
        let mut springs = Vec::with_capacity(self.springs.len());
        for (k, s) in self.springs.iter().enumerate() {
            let key = format!("springs[{k}]");
            for id in [s.a, s.b] {
                if u64::from(id) >= n {
                    return Err(Error::invalid(
                        format!("{key} particle id"),
                        id,
                        format!("must name an existing particle, 0..={}", n - 1),
                    ));
                }
            }
            if s.a == s.b {
                return Err(Error::invalid(
                    format!("{key} pair"),
                    format!("[{}, {}]", s.a, s.b),
                    "a spring needs two different particles",
                ));
            }
            check_non_negative(&format!("{key}.ks"), s.ks)?;
            check_non_negative(&format!("{key}.kd"), s.kd)?;
            let rest_length = match s.rest_length {
                Some(r) => {
                    check_non_negative(&format!("{key}.rest_length"), r)?;
                    r
                }
                None => self.particles[s.a as usize]
                    .position
                    .distance(self.particles[s.b as usize].position),
            };
            springs.push(ResolvedSpring {
                a: s.a,
                b: s.b,
                ks: s.ks,
                kd: s.kd,
                rest_length,
            });
        }
        Ok(springs)
    }

    /// The force terms: gravity, the attractors, drag and `[interaction]`.
    fn check_terms(&self) -> Result<()> {
        if let Some(g) = self.gravity {
            check_finite3("gravity.g", g)?;
        }
        for (k, a) in self.attractors.iter().enumerate() {
            check_finite3(&format!("attractors[{k}].center"), a.center)?;
            check_positive(&format!("attractors[{k}].mass"), a.mass)?;
            check_positive(&format!("attractors[{k}].G"), a.g_const)?;
            check_non_negative(&format!("attractors[{k}].min_distance"), a.min_distance)?;
            check_non_negative(&format!("attractors[{k}].softening"), a.softening)?;
            check_finite(&format!("attractors[{k}].G * mass"), a.g_const * a.mass)?;
        }
        if let Some(d) = self.drag {
            check_non_negative("drag.kd", d.kd)?;
            check_finite3("drag.wind", d.wind)?;
        }
        if let Some(i) = &self.interaction {
            i.validate()?;
        }
        Ok(())
    }

    /// Validates every value and resolves defaults (spring rest lengths, unit normals), in
    /// the order of the file's sections: the simulation, the particles, the springs, the
    /// force terms, the planes.
    pub fn build(self) -> Result<Scene> {
        self.check_simulation()?;
        self.check_particles()?;
        let springs = self.resolve_springs()?;
        self.check_terms()?;
        let planes = unit_normal_planes(self.planes)?;
        let particles = self
            .particles
            .into_iter()
            .map(|p| ParticleInit {
                velocity: if p.pinned { Vec3::ZERO } else { p.velocity },
                ..p
            })
            .collect();
        let mut scene = Scene {
            dt: self.dt,
            steps: self.steps,
            integrator: self.integrator,
            seed: self.seed,
            particles,
            springs,
            gravity: self.gravity,
            attractors: self.attractors,
            drag: self.drag,
            planes,
            interaction: self.interaction,
            substeps: self.substeps,
            contact: self.contact,
            tolerance: Tolerance {
                rtol: self.tolerance.rtol.max(RK45_MIN_RTOL),
                atol: self.tolerance.atol,
            },
            requested_rtol: self.tolerance.rtol,
            solver: self.solver,
            spring_groups: {
                let mut groups = self.spring_groups;
                if groups.first().is_none_or(|g| g.first > 0) {
                    groups.insert(
                        0,
                        SpringGroup {
                            name: "springs".into(),
                            first: 0,
                        },
                    );
                }
                groups
            },
        };
        if scene.solver.cg_max_iterations == 0 {
            scene.solver.cg_max_iterations = stability::auto_cg_iterations(&scene);
        }
        Ok(scene)
    }
}

/// Each plane finite, with its normal made unit length (a zero normal is an error), its
/// restitution in [0, 1] and its friction non-negative.
fn unit_normal_planes(mut planes: Vec<Plane>) -> Result<Vec<Plane>> {
    for (k, p) in planes.iter_mut().enumerate() {
        check_finite3(&format!("planes[{k}].point"), p.point)?;
        check_finite3(&format!("planes[{k}].normal"), p.normal)?;
        let len = p.normal.length();
        if !(len > 1e-20 && len.is_finite()) {
            return Err(Error::invalid(
                format!("planes[{k}].normal"),
                format!("{:?}", p.normal.to_array()),
                "must be a non-zero vector (it is normalised by the engine)",
            ));
        }
        p.normal /= len;
        check_unit_interval(&format!("planes[{k}].restitution"), p.restitution)?;
        check_non_negative(&format!("planes[{k}].friction"), p.friction)?;
    }
    Ok(planes)
}
