//! Scene files: TOML in, a validated [`Scene`] out. The serde structs mirror the file format
//! one to one and reject unknown keys; group-level checks (counts, pins, lattices) happen here
//! with the file's own key names, then [`SceneBuilder::build`] validates the rest.

use std::path::Path;

use glam::Vec3;
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::scene::{
    check_finite3, check_non_negative, check_positive, Attractor, Integrator, Interaction,
    InteractionLaw, ParticleInit, Plane, Scene, SceneBuilder, Solver, Spring, Substeps,
};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    simulation: SimulationFile,
    #[serde(default)]
    particles: Vec<GroupFile>,
    #[serde(default)]
    springs: Vec<SpringsFile>,
    gravity: Option<GravityFile>,
    #[serde(default)]
    attractors: Vec<AttractorFile>,
    drag: Option<DragFile>,
    #[serde(default)]
    planes: Vec<PlaneFile>,
    interaction: Option<InteractionFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InteractionFile {
    kind: String,
    range: f32,
    stiffness: Option<f32>,
    damping: Option<f32>,
    rest_density: Option<f32>,
    viscosity: Option<f32>,
    negative_pressure: Option<bool>,
    sound_speed: Option<f32>,
    density_diffusion: Option<f32>,
    artificial_viscosity: Option<f32>,
    laminar_viscosity: Option<f32>,
    kernel: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SimulationFile {
    dt: f32,
    steps: Option<i64>,
    integrator: Option<Integrator>,
    seed: Option<i64>,
    substeps: Option<SubstepsFile>,
    contact: Option<crate::scene::Contact>,
    tolerance: Option<ToleranceFile>,
    cg_tolerance: Option<f32>,
    cg_max_iterations: Option<i64>,
    implicit_solver: Option<String>,
    iterations: Option<i64>,
    newton_iterations: Option<i64>,
    preconditioner: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ToleranceFile {
    rtol: Option<f32>,
    atol: Option<f32>,
}

#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "`substeps` must be a whole number of sub-steps (>= 1) or \"auto\""
)]
enum SubstepsFile {
    Count(i64),
    Word(String),
}

#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "`mass` must be a number (kg), or a list with one number per particle"
)]
enum MassFile {
    One(f32),
    Many(Vec<f32>),
}

#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "each `pinned` entry must be a particle index, or lattice coordinates [i, j] in a grid group"
)]
enum PinFile {
    Index(i64),
    Cell([i64; 2]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GroupFile {
    positions: Option<Vec<[f32; 3]>>,
    velocities: Option<Vec<[f32; 3]>>,
    #[serde(rename = "box")]
    box_: Option<BoxFile>,
    grid: Option<GridFile>,
    mass: MassFile,
    velocity: Option<[f32; 3]>,
    velocity_spread: Option<[f32; 3]>,
    #[serde(default)]
    pinned: Vec<PinFile>,
    springs: Option<LatticeSpringsFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BoxFile {
    min: [f32; 3],
    max: [f32; 3],
    count: i64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GridFile {
    origin: [f32; 3],
    u: [f32; 3],
    v: [f32; 3],
    nu: i64,
    nv: i64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LatticeSpringsFile {
    ks: f32,
    kd: f32,
    /// k_s of the shear (diagonal) and bend (two-apart) springs; `ks` when absent.
    shear_ks: Option<f32>,
    bend_ks: Option<f32>,
    #[serde(default = "yes")]
    structural: bool,
    #[serde(default)]
    shear: bool,
    #[serde(default)]
    bend: bool,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpringsFile {
    pairs: Vec<[i64; 2]>,
    ks: f32,
    kd: f32,
    rest_length: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GravityFile {
    g: Option<[f32; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AttractorFile {
    center: [f32; 3],
    mass: f32,
    #[serde(rename = "G")]
    g_const: Option<f32>,
    min_distance: Option<f32>,
    softening: Option<f32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DragFile {
    kd: f32,
    wind: Option<[f32; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlaneFile {
    point: [f32; 3],
    normal: [f32; 3],
    restitution: Option<f32>,
    friction: Option<f32>,
}

/// Reads and validates a scene file.
pub fn load(path: &Path) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|reason| Error::Read {
        path: path.to_path_buf(),
        reason,
    })?;
    parse(&text, &path.display().to_string())
}

/// Parses scene TOML; `origin` names the source in error messages.
pub fn parse(text: &str, origin: &str) -> Result<Scene> {
    build(read_file(text, origin)?)
}

/// The TOML as the file's structs, a syntax error naming its line and column.
fn read_file(text: &str, origin: &str) -> Result<SceneFile> {
    toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map_or((1, 1), |s| line_column(text, s.start));
        Error::Syntax {
            path: origin.to_string(),
            line,
            column,
            message: e.message().trim().to_string(),
        }
    })
}

fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn count(key: &str, v: i64, max: i64) -> Result<usize> {
    if (1..=max).contains(&v) {
        Ok(v as usize)
    } else {
        Err(Error::invalid(key, v, format!("must be in 1..={max}")))
    }
}

/// Splitmix64 (Steele, Lea and Flood; Vigna's `splitmix64.c`): a tiny, version-proof
/// generator, so that a seed means the same particles forever. A `box` group `g` of a scene
/// with seed `s` draws from the stream seeded `s ^ (g * 0xD1B54A32D192ED03)`: each particle
/// takes x, y, z in turn, each `min + (max - min) * u` with `u = (next >> 40) / 2^24`, then (with
/// `velocity_spread`) the velocities the same way. `tests/scene_errors.rs` pins the generator
/// to the reference implementation's output and the mapping to fixed particles.
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1): the top 24 bits.
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
}

const MAX_PARTICLES: i64 = 1 << 30;

/// The file's sections into a scene, in file order: `[simulation]`, the particle groups, the
/// springs, the force terms, the planes; then the builder checks the whole.
fn build(file: SceneFile) -> Result<Scene> {
    let (mut b, seed) = simulation(file.simulation)?;
    if file.particles.is_empty() {
        return Err(Error::invalid(
            "particles",
            "(none)",
            "a scene needs at least one [[particles]] group",
        ));
    }
    for (g, group) in file.particles.into_iter().enumerate() {
        b = add_group(b, g, group, seed)?;
    }
    for (k, s) in file.springs.into_iter().enumerate() {
        b = add_springs(b, k, s)?;
    }
    if let Some(g) = file.gravity {
        b = b.gravity(g.g.map_or(Vec3::new(0.0, -9.81, 0.0), Vec3::from_array));
    }
    for a in file.attractors {
        let mut att = Attractor::new(Vec3::from_array(a.center), a.mass);
        att.g_const = a.g_const.unwrap_or(1.0);
        att.min_distance = a.min_distance.unwrap_or(0.0);
        att.softening = a.softening.unwrap_or(0.0);
        b = b.attractor(att);
    }
    if let Some(d) = file.drag {
        b = b.drag(d.kd, d.wind.map_or(Vec3::ZERO, Vec3::from_array));
    }
    if let Some(i) = file.interaction {
        b = b.interaction(interaction(i)?);
    }
    for p in file.planes {
        let mut plane = Plane::new(Vec3::from_array(p.point), Vec3::from_array(p.normal));
        if let Some(r) = p.restitution {
            plane.restitution = r;
        }
        if let Some(f) = p.friction {
            plane.friction = f;
        }
        b = b.plane(plane);
    }
    b.build()
}

/// `[simulation]`: a builder with its step, length, integrator, seed, substeps, contact
/// mode, tolerance and solver; and the seed, which the particle groups draw from.
fn simulation(sim: SimulationFile) -> Result<(SceneBuilder, u64)> {
    let mut b = Scene::builder().dt(sim.dt);
    check_positive("simulation.dt", sim.dt)?;
    if let Some(steps) = sim.steps {
        if steps < 0 {
            return Err(Error::invalid("simulation.steps", steps, "must be >= 0"));
        }
        b = b.steps(steps as u64);
    }
    if let Some(i) = sim.integrator {
        b = b.integrator(i);
    }
    let seed = match sim.seed {
        Some(s) if s < 0 => return Err(Error::invalid("simulation.seed", s, "must be >= 0")),
        Some(s) => s as u64,
        None => 0,
    };
    b = b.seed(seed);
    match sim.substeps {
        None => {}
        Some(SubstepsFile::Count(n)) => {
            if !(1..=1_000_000).contains(&n) {
                return Err(Error::invalid(
                    "simulation.substeps",
                    n,
                    "must be an integer in 1..=1000000, or \"auto\"",
                ));
            }
            b = b.substeps(Substeps::Fixed(n as u32));
        }
        Some(SubstepsFile::Word(w)) if w == "auto" => b = b.substeps(Substeps::Auto),
        Some(SubstepsFile::Word(w)) => {
            return Err(Error::invalid(
                "simulation.substeps",
                format!("\"{w}\""),
                "must be an integer >= 1, or \"auto\"",
            ))
        }
    }
    if let Some(c) = sim.contact {
        b = b.contact(c);
    }
    if let Some(t) = sim.tolerance {
        let mut tolerance = crate::scene::Tolerance::default();
        if let Some(r) = t.rtol {
            tolerance.rtol = r;
        }
        if let Some(a) = t.atol {
            tolerance.atol = a;
        }
        b = b.tolerance(tolerance);
    }
    let mut solver = Solver::default();
    if let Some(t) = sim.cg_tolerance {
        check_positive("simulation.cg_tolerance", t)?;
        solver.cg_tolerance = t;
    }
    if let Some(n) = sim.cg_max_iterations {
        if !(1..=100_000).contains(&n) {
            return Err(Error::invalid(
                "simulation.cg_max_iterations",
                n,
                "must be an integer in 1..=100000",
            ));
        }
        solver.cg_max_iterations = n as u32;
    }
    if let Some(name) = sim.implicit_solver {
        solver.method = crate::scene::ImplicitSolver::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                Error::invalid(
                    "simulation.implicit_solver",
                    format!("{name:?}"),
                    "must be \"cg\" or \"block_descent\"",
                )
            })?;
    }
    if let Some(name) = sim.preconditioner {
        solver.preconditioner = crate::scene::Preconditioner::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| {
                Error::invalid(
                    "simulation.preconditioner",
                    format!("{name:?}"),
                    "must be \"auto\", \"multigrid\" or \"block_jacobi\"",
                )
            })?;
    }
    if let Some(n) = sim.iterations {
        let max = crate::scene::MAX_DESCENT_ITERATIONS as i64;
        if !(1..=max).contains(&n) {
            return Err(Error::invalid(
                "simulation.iterations",
                n,
                format!("must be an integer in 1..={max}"),
            ));
        }
        solver.iterations = n as u32;
    }
    if let Some(n) = sim.newton_iterations {
        let max = crate::scene::MAX_NEWTON as i64;
        if !(0..=max).contains(&n) {
            return Err(Error::invalid(
                "simulation.newton_iterations",
                n,
                format!("must be an integer in 0..={max}"),
            ));
        }
        solver.newton = n as u32;
    }
    Ok((b.solver(solver), seed))
}

/// A `[[springs]]` table: its pairs between existing, different particles.
fn add_springs(mut b: SceneBuilder, k: usize, s: SpringsFile) -> Result<SceneBuilder> {
    let key = format!("springs[{k}]");
    b = b.spring_group(key.clone());
    if s.pairs.is_empty() {
        return Err(Error::invalid(
            format!("{key}.pairs"),
            "[]",
            "needs at least one [a, b] pair",
        ));
    }
    check_non_negative(&format!("{key}.ks"), s.ks)?;
    check_non_negative(&format!("{key}.kd"), s.kd)?;
    if let Some(r) = s.rest_length {
        check_non_negative(&format!("{key}.rest_length"), r)?;
    }
    let n = b.next_id() as i64;
    for (p, [i, j]) in s.pairs.into_iter().enumerate() {
        for id in [i, j] {
            if !(0..n).contains(&id) {
                return Err(Error::invalid(
                    format!("{key}.pairs[{p}]"),
                    format!("[{i}, {j}]"),
                    format!("particle id {id} does not exist; ids are 0..={}", n - 1),
                ));
            }
        }
        if i == j {
            return Err(Error::invalid(
                format!("{key}.pairs[{p}]"),
                format!("[{i}, {j}]"),
                "a spring needs two different particles",
            ));
        }
        let mut spring = Spring::new(i as u32, j as u32, s.ks, s.kd);
        spring.rest_length = s.rest_length;
        b = b.spring(spring);
    }
    Ok(b)
}

/// `[interaction]`: the kind decides which keys belong; a key of the other kind is an error
/// rather than silently ignored.
fn interaction(i: InteractionFile) -> Result<Interaction> {
    let given = |key: &str, present: bool, allowed: &str| -> Result<()> {
        if present {
            return Err(Error::invalid(
                format!("interaction.{key}"),
                "(given)",
                format!(
                    "is not a key of kind = \"{}\", which takes {allowed}",
                    i.kind
                ),
            ));
        }
        Ok(())
    };
    let wcsph_keys = [
        ("sound_speed", i.sound_speed.is_some()),
        ("density_diffusion", i.density_diffusion.is_some()),
        ("artificial_viscosity", i.artificial_viscosity.is_some()),
        ("laminar_viscosity", i.laminar_viscosity.is_some()),
        ("kernel", i.kernel.is_some()),
    ];
    if i.kind != "wcsph" {
        let allowed = if i.kind == "sph" {
            "range, rest_density, stiffness, viscosity and negative_pressure"
        } else {
            "range, stiffness and damping"
        };
        for (key, present) in wcsph_keys {
            given(key, present, allowed)?;
        }
    }
    let stiffness = i.stiffness.ok_or_else(|| {
        Error::invalid(
            "interaction.stiffness",
            "(missing)",
            "is required: the contact or pressure stiffness, > 0",
        )
    });
    let law = match i.kind.as_str() {
        "soft_sphere" => {
            let allowed = "range, stiffness and damping";
            given("rest_density", i.rest_density.is_some(), allowed)?;
            given("viscosity", i.viscosity.is_some(), allowed)?;
            given("negative_pressure", i.negative_pressure.is_some(), allowed)?;
            InteractionLaw::SoftSphere {
                stiffness: stiffness?,
                damping: i.damping.unwrap_or(0.0),
            }
        }
        "sph" => {
            let allowed = "range, rest_density, stiffness, viscosity and negative_pressure";
            given("damping", i.damping.is_some(), allowed)?;
            InteractionLaw::Sph {
                rest_density: i.rest_density.unwrap_or(1000.0),
                stiffness: stiffness?,
                viscosity: i.viscosity.unwrap_or(0.0),
                negative_pressure: i.negative_pressure.unwrap_or(false),
            }
        }
        "wcsph" => {
            let allowed = "range, rest_density, sound_speed, density_diffusion, \
                           artificial_viscosity, laminar_viscosity and kernel";
            given("stiffness", i.stiffness.is_some(), allowed)?;
            given("damping", i.damping.is_some(), allowed)?;
            given("viscosity", i.viscosity.is_some(), allowed)?;
            given("negative_pressure", i.negative_pressure.is_some(), allowed)?;
            let sound_speed = i.sound_speed.ok_or_else(|| {
                Error::invalid(
                    "interaction.sound_speed",
                    "(missing)",
                    "is required: c0 in m/s, > 0; about 10 times the fastest flow \
                     (for a column of height H, 10 sqrt(2 g H))",
                )
            })?;
            let water = crate::scene::Wcsph::water(sound_speed);
            let kernel = match i.kernel.as_deref() {
                None | Some("wendland_c2") => crate::scene::SphKernel::WendlandC2,
                Some("spiky") => crate::scene::SphKernel::Spiky,
                Some("poly6") => crate::scene::SphKernel::Poly6,
                Some(other) => {
                    return Err(Error::invalid(
                        "interaction.kernel",
                        format!("\"{other}\""),
                        "must be \"wendland_c2\", \"spiky\" or \"poly6\"",
                    ))
                }
            };
            InteractionLaw::Wcsph(crate::scene::Wcsph {
                rest_density: i.rest_density.unwrap_or(water.rest_density),
                sound_speed,
                density_diffusion: i.density_diffusion.unwrap_or(water.density_diffusion),
                artificial_viscosity: i.artificial_viscosity.unwrap_or(water.artificial_viscosity),
                laminar_viscosity: i.laminar_viscosity.unwrap_or(water.laminar_viscosity),
                kernel,
            })
        }
        other => {
            return Err(Error::invalid(
                "interaction.kind",
                format!("\"{other}\""),
                "must be \"soft_sphere\", \"sph\" or \"wcsph\"",
            ))
        }
    };
    Ok(Interaction {
        range: i.range,
        law,
    })
}

/// A `[[particles]]` group into the builder: its shape checked, then its positions,
/// velocities, masses and pins, then its lattice springs, each step naming the key it reads.
fn add_group(mut b: SceneBuilder, g: usize, group: GroupFile, seed: u64) -> Result<SceneBuilder> {
    let key = format!("particles[{g}]");
    let (velocity, spread) = check_group_shape(&key, &group)?;
    let placed = group_positions(&key, g, &group, seed, velocity, spread)?;
    let n = placed.positions.len();
    let velocities = group_velocities(
        &key,
        group.velocities,
        placed.random_velocities,
        velocity,
        n,
    )?;
    let masses = group_masses(&key, group.mass, n)?;
    let pinned = group_pins(&key, &group.pinned, placed.lattice, n)?;
    let base = b.next_id();
    for i in 0..n {
        let mut p = ParticleInit::new(placed.positions[i], masses[i]).with_velocity(velocities[i]);
        p.pinned = pinned[i];
        b = b.particle(p);
    }
    if let (Some(ls), Some(lattice)) = (group.springs, placed.lattice) {
        b = lattice_springs(b, &key, &ls, base, lattice)?;
    }
    Ok(b)
}

/// Exactly one kind of group, and the velocity keys that go with it: the group's velocity and
/// velocity spread (zero when absent).
fn check_group_shape(key: &str, group: &GroupFile) -> Result<(Vec3, Vec3)> {
    let kinds = [
        group.positions.is_some(),
        group.box_.is_some(),
        group.grid.is_some(),
    ];
    if kinds.iter().filter(|k| **k).count() != 1 {
        return Err(Error::invalid(
            key,
            "(group)",
            "give exactly one of `positions`, `box` or `grid`",
        ));
    }
    if group.springs.is_some() && group.grid.is_none() {
        return Err(Error::invalid(
            format!("{key}.springs"),
            "(table)",
            "lattice springs need a `grid` group; use [[springs]] for explicit pairs",
        ));
    }
    if group.velocities.is_some() && group.positions.is_none() {
        return Err(Error::invalid(
            format!("{key}.velocities"),
            "(list)",
            "per-particle velocities need `positions`; use `velocity` for a whole group",
        ));
    }
    if group.velocities.is_some() && group.velocity.is_some() {
        return Err(Error::invalid(
            format!("{key}.velocity"),
            "(vector)",
            "give `velocity` or `velocities`, not both",
        ));
    }
    let velocity = Vec3::from_array(group.velocity.unwrap_or([0.0; 3]));
    check_finite3(&format!("{key}.velocity"), velocity)?;
    let spread = Vec3::from_array(group.velocity_spread.unwrap_or([0.0; 3]));
    if group.velocity_spread.is_some() {
        if group.box_.is_none() && group.grid.is_none() {
            return Err(Error::invalid(
                format!("{key}.velocity_spread"),
                format!("{:?}", spread.to_array()),
                "only a `box` or `grid` group draws random velocities",
            ));
        }
        check_finite3(&format!("{key}.velocity_spread"), spread)?;
        if !spread.cmpge(Vec3::ZERO).all() {
            return Err(Error::invalid(
                format!("{key}.velocity_spread"),
                format!("{:?}", spread.to_array()),
                "every component must be >= 0",
            ));
        }
    }
    Ok((velocity, spread))
}

/// A group's positions, with its lattice shape (grid groups) and the velocities a box or grid
/// group draws when it has a spread.
struct Placed {
    positions: Vec<Vec3>,
    lattice: Option<(usize, usize)>,
    random_velocities: Vec<Vec3>,
}

/// The group's random stream: one per group, from the scene's seed.
fn group_rng(seed: u64, g: usize) -> SplitMix64 {
    SplitMix64(seed ^ (g as u64).wrapping_mul(0xD1B5_4A32_D192_ED03))
}

fn group_positions(
    key: &str,
    g: usize,
    group: &GroupFile,
    seed: u64,
    velocity: Vec3,
    spread: Vec3,
) -> Result<Placed> {
    let mut random_velocities = Vec::new();
    let mut lattice = None;
    let positions: Vec<Vec3> = if let Some(ps) = &group.positions {
        ps.iter().copied().map(Vec3::from_array).collect()
    } else if let Some(bx) = &group.box_ {
        let n = count(&format!("{key}.box.count"), bx.count, MAX_PARTICLES)?;
        let (lo, hi) = (Vec3::from_array(bx.min), Vec3::from_array(bx.max));
        check_finite3(&format!("{key}.box.min"), lo)?;
        check_finite3(&format!("{key}.box.max"), hi)?;
        if !lo.cmple(hi).all() {
            return Err(Error::invalid(
                format!("{key}.box.max"),
                format!("{:?}", bx.max),
                format!("every component must be >= box.min {:?}", bx.min),
            ));
        }
        let mut rng = group_rng(seed, g);
        let mut unit = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let positions = (0..n).map(|_| lo + (hi - lo) * unit()).collect();
        if spread != Vec3::ZERO {
            random_velocities = (0..n)
                .map(|_| velocity + spread * (2.0 * unit() - Vec3::ONE))
                .collect();
        }
        positions
    } else {
        let grid = group.grid.as_ref().expect("one kind is present");
        let nu = count(&format!("{key}.grid.nu"), grid.nu, MAX_PARTICLES)?;
        let nv = count(&format!("{key}.grid.nv"), grid.nv, MAX_PARTICLES)?;
        if (nu as i64) * (nv as i64) > MAX_PARTICLES {
            return Err(Error::invalid(
                format!("{key}.grid"),
                format!("nu * nv = {}", nu * nv),
                format!("at most {MAX_PARTICLES} particles"),
            ));
        }
        let (o, u, v) = (
            Vec3::from_array(grid.origin),
            Vec3::from_array(grid.u),
            Vec3::from_array(grid.v),
        );
        check_finite3(&format!("{key}.grid.origin"), o)?;
        check_finite3(&format!("{key}.grid.u"), u)?;
        check_finite3(&format!("{key}.grid.v"), v)?;
        lattice = Some((nu, nv));
        if spread != Vec3::ZERO {
            // The same stream as a box group's, velocities only (a grid draws no positions).
            let mut rng = group_rng(seed, g);
            let mut unit = || Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            random_velocities = (0..nu * nv)
                .map(|_| velocity + spread * (2.0 * unit() - Vec3::ONE))
                .collect();
        }
        (0..nv)
            .flat_map(|j| (0..nu).map(move |i| o + u * i as f32 + v * j as f32))
            .collect()
    };
    if positions.is_empty() {
        return Err(Error::invalid(
            format!("{key}.positions"),
            "[]",
            "a group needs at least one particle",
        ));
    }
    for (i, p) in positions.iter().enumerate() {
        check_finite3(&format!("{key}.positions[{i}]"), *p)?;
    }
    Ok(Placed {
        positions,
        lattice,
        random_velocities,
    })
}

/// Per-particle velocities, the drawn ones, or the group's one velocity for all `n`.
fn group_velocities(
    key: &str,
    given: Option<Vec<[f32; 3]>>,
    random: Vec<Vec3>,
    velocity: Vec3,
    n: usize,
) -> Result<Vec<Vec3>> {
    Ok(match given {
        Some(vs) => {
            if vs.len() != n {
                return Err(Error::invalid(
                    format!("{key}.velocities"),
                    format!("{} entries", vs.len()),
                    format!("must have one entry per position ({n})"),
                ));
            }
            let vs: Vec<Vec3> = vs.into_iter().map(Vec3::from_array).collect();
            for (i, v) in vs.iter().enumerate() {
                check_finite3(&format!("{key}.velocities[{i}]"), *v)?;
            }
            vs
        }
        None if !random.is_empty() => random,
        None => vec![velocity; n],
    })
}

/// One mass for the group or one per particle, each positive.
fn group_masses(key: &str, mass: MassFile, n: usize) -> Result<Vec<f32>> {
    Ok(match mass {
        MassFile::One(m) => {
            check_positive(&format!("{key}.mass"), m)?;
            vec![m; n]
        }
        MassFile::Many(ms) => {
            if ms.len() != n {
                return Err(Error::invalid(
                    format!("{key}.mass"),
                    format!("{} entries", ms.len()),
                    format!("must be one number or one per particle ({n})"),
                ));
            }
            for (i, m) in ms.iter().enumerate() {
                check_positive(&format!("{key}.mass[{i}]"), *m)?;
            }
            ms
        }
    })
}

/// Which of the group's `n` particles are pinned: by index, or by lattice cell in a grid group.
fn group_pins(
    key: &str,
    pins: &[PinFile],
    lattice: Option<(usize, usize)>,
    n: usize,
) -> Result<Vec<bool>> {
    let mut pinned = vec![false; n];
    for (k, pin) in pins.iter().enumerate() {
        let pkey = format!("{key}.pinned[{k}]");
        let index = match (pin, lattice) {
            (PinFile::Index(i), None) => {
                if !(0..n as i64).contains(i) {
                    return Err(Error::invalid(
                        pkey,
                        i,
                        format!("must be an index within the group, 0..={}", n - 1),
                    ));
                }
                *i as usize
            }
            (PinFile::Cell([i, j]), Some((nu, nv))) => {
                if !(0..nu as i64).contains(i) || !(0..nv as i64).contains(j) {
                    return Err(Error::invalid(
                        pkey,
                        format!("[{i}, {j}]"),
                        format!("lattice pins must lie in [0, {}] x [0, {}]", nu - 1, nv - 1),
                    ));
                }
                *j as usize * nu + *i as usize
            }
            (PinFile::Index(i), Some(_)) => {
                return Err(Error::invalid(
                    pkey,
                    i,
                    "a grid group pins lattice coordinates [i, j]",
                ))
            }
            (PinFile::Cell([i, j]), None) => {
                return Err(Error::invalid(
                    pkey,
                    format!("[{i}, {j}]"),
                    "lattice coordinates need a `grid` group; pin by index here",
                ))
            }
        };
        pinned[index] = true;
    }
    Ok(pinned)
}

/// A grid group's lattice springs (structural, shear, bend) between its particles, whose ids
/// start at `base`.
fn lattice_springs(
    mut b: SceneBuilder,
    key: &str,
    ls: &LatticeSpringsFile,
    base: u32,
    (nu, nv): (usize, usize),
) -> Result<SceneBuilder> {
    b = b.spring_group(format!("{key}.springs"));
    check_non_negative(&format!("{key}.springs.ks"), ls.ks)?;
    check_non_negative(&format!("{key}.springs.kd"), ls.kd)?;
    let shear_ks = ls.shear_ks.unwrap_or(ls.ks);
    let bend_ks = ls.bend_ks.unwrap_or(ls.ks);
    check_non_negative(&format!("{key}.springs.shear_ks"), shear_ks)?;
    check_non_negative(&format!("{key}.springs.bend_ks"), bend_ks)?;
    let id = |i: usize, j: usize| base + (j * nu + i) as u32;
    let link = |b: SceneBuilder, ks: f32, i0: usize, j0: usize, i1: usize, j1: usize| {
        b.spring(Spring::new(id(i0, j0), id(i1, j1), ks, ls.kd))
    };
    for j in 0..nv {
        for i in 0..nu {
            if ls.structural {
                if i + 1 < nu {
                    b = link(b, ls.ks, i, j, i + 1, j);
                }
                if j + 1 < nv {
                    b = link(b, ls.ks, i, j, i, j + 1);
                }
            }
            if ls.shear && i + 1 < nu && j + 1 < nv {
                b = link(b, shear_ks, i, j, i + 1, j + 1);
                b = link(b, shear_ks, i + 1, j, i, j + 1);
            }
            if ls.bend {
                if i + 2 < nu {
                    b = link(b, bend_ks, i, j, i + 2, j);
                }
                if j + 2 < nv {
                    b = link(b, bend_ks, i, j, i, j + 2);
                }
            }
        }
    }
    Ok(b)
}

/// How [`load_resampled`] grows or shrinks a scene's generated groups.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resample {
    /// Each `box` and `grid` keeps its extent: more particles, closer together (a finer
    /// cloth, a denser rain).
    Extent,
    /// Each keeps its spacing: a box grows about its centre at the same number density, a
    /// grid grows from its origin at the same spacing (soft spheres keep their neighbours).
    Density,
}

/// Reads `path` with its `box` and `grid` groups resampled so that the scene holds about
/// `target` particles: `positions` groups keep theirs, the generated groups share the rest in
/// proportion to their counts (a grid's two sides each by the square root of its share).
/// Every particle keeps its group's mass and the lattice springs their constants; lattice pins
/// move to the same place on the resampled lattice, index pins must stay within their group.
/// A scene with explicit `[[springs]]` pairs is an error (resampling renumbers the particles
/// they name), as is a box or grid group with one mass per particle.
pub fn load_resampled(path: &Path, target: u64, how: Resample) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|reason| Error::Read {
        path: path.to_path_buf(),
        reason,
    })?;
    parse_resampled(&text, &path.display().to_string(), target, how)
}

/// [`load_resampled`] of scene TOML; `origin` names the source in error messages.
pub fn parse_resampled(text: &str, origin: &str, target: u64, how: Resample) -> Result<Scene> {
    let mut file = read_file(text, origin)?;
    resample(&mut file, target, how)?;
    build(file)
}

fn resample(file: &mut SceneFile, target: u64, how: Resample) -> Result<()> {
    let option = |value: String, allowed: String| Error::Option {
        option: "--particles".into(),
        value,
        allowed,
    };
    if !file.springs.is_empty() {
        return Err(Error::invalid(
            "springs",
            format!("{} [[springs]] tables", file.springs.len()),
            "--particles cannot resample a scene with explicit spring pairs (they name particle ids, which resampling moves); give the springs as a grid group's lattice springs",
        ));
    }
    let mut fixed = 0u64;
    let mut generated = 0u64;
    for (g, group) in file.particles.iter().enumerate() {
        let key = format!("particles[{g}]");
        if let Some(ps) = &group.positions {
            fixed += ps.len() as u64;
            continue;
        }
        if matches!(group.mass, MassFile::Many(_)) {
            return Err(Error::invalid(
                format!("{key}.mass"),
                "(list)",
                "--particles resamples a box or grid group with one mass for all its particles",
            ));
        }
        if let Some(bx) = &group.box_ {
            generated += bx.count.max(0) as u64;
        } else if let Some(gr) = &group.grid {
            generated += (gr.nu.max(0) * gr.nv.max(0)) as u64;
        }
    }
    if generated == 0 {
        return Err(option(
            target.to_string(),
            "the scene has no `box` or `grid` group to resample".into(),
        ));
    }
    if target <= fixed {
        return Err(option(
            target.to_string(),
            format!("must exceed the {fixed} particles of the scene's `positions` groups, which keep their count"),
        ));
    }
    let share = (target - fixed) as f64 / generated as f64;
    for (g, group) in file.particles.iter_mut().enumerate() {
        let key = format!("particles[{g}]");
        if let Some(bx) = group.box_.as_mut() {
            if bx.count < 1 {
                continue; // build() names it
            }
            let n = ((bx.count as f64 * share).round() as i64).max(1);
            if how == Resample::Density {
                let grown: Vec<usize> = (0..3).filter(|&k| bx.max[k] > bx.min[k]).collect();
                let f = (n as f64 / bx.count as f64).powf(1.0 / grown.len().max(1) as f64) as f32;
                for k in grown {
                    let (c, r) = ((bx.min[k] + bx.max[k]) / 2.0, (bx.max[k] - bx.min[k]) / 2.0);
                    bx.min[k] = c - r * f;
                    bx.max[k] = c + r * f;
                }
            }
            bx.count = n;
            for (k, pin) in group.pinned.iter().enumerate() {
                if let PinFile::Index(i) = pin {
                    if *i >= n {
                        return Err(Error::invalid(
                            format!("{key}.pinned[{k}]"),
                            i,
                            format!("outside the group resampled to {n} particles by --particles"),
                        ));
                    }
                }
            }
        } else if let Some(gr) = group.grid.as_mut() {
            if gr.nu < 1 || gr.nv < 1 {
                continue;
            }
            let sides = [gr.nu, gr.nv];
            let grows = sides.iter().filter(|&&s| s > 1).count().max(1);
            let f = share.powf(1.0 / grows as f64);
            let new = sides.map(|s| {
                if s > 1 {
                    ((s as f64 * f).round() as i64).max(2)
                } else {
                    1
                }
            });
            if how == Resample::Extent {
                for (side, (old, n)) in [&mut gr.u, &mut gr.v]
                    .into_iter()
                    .zip(sides.iter().zip(new))
                {
                    if *old > 1 {
                        let r = (*old - 1) as f32 / (n - 1) as f32;
                        side.iter_mut().for_each(|c| *c *= r);
                    }
                }
            }
            for pin in group.pinned.iter_mut() {
                if let PinFile::Cell(cell) = pin {
                    for k in 0..2 {
                        if sides[k] > 1 && (0..sides[k]).contains(&cell[k]) {
                            cell[k] = (cell[k] as f64 * (new[k] - 1) as f64 / (sides[k] - 1) as f64)
                                .round() as i64;
                        }
                    }
                }
            }
            gr.nu = new[0];
            gr.nv = new[1];
        }
    }
    Ok(())
}
