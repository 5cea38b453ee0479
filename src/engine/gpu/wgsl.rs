//! The WGSL of every kernel, composed from the shader files. The files under `shaders/` hold
//! functions: one force term each (`terms/`), the integrator stages (`integrators/`), the
//! collision response (`collide/`), the finite check, and the implicit solve (`solve/`, whose
//! kernels are written there as entry points). None declares a binding. For each kernel the
//! generator writes one module: `common.wgsl`, the bindings the kernel's passes need (numbers
//! from [`Buffer::binding`], access from [`Pass::access`]), the files those passes use, and the
//! entry point, either a pass alone (the per-pass path) or a stage's passes fused into one
//! sweep ([`Fused`]). The files stay the one place a reader finds a term; the generator only
//! composes them, so the per-pass and the fused kernels run the same functions.

use std::collections::BTreeMap;

use crate::plan::Kernel;
use crate::plan::{Access, Buffer, Fixed, Fused, Pass, Stage, Term, Terms};
use crate::scene::Integrator;

/// `shaders/common.wgsl`: the shared structs and helpers, first in every module.
pub const COMMON: &str = include_str!("../../../shaders/common.wgsl");

/// A shader file of functions. The buffers its functions name are not listed here: a kernel's
/// module declares exactly the buffers the kernel binds (`Kernel::buffers`), and keeps only
/// the functions its entry point calls.
#[derive(Clone, Copy, Debug)]
pub struct ShaderFile {
    /// The file stem, unique across `shaders/`.
    pub stem: &'static str,
    /// The path under `shaders/`.
    pub path: &'static str,
    pub source: &'static str,
}

macro_rules! file {
    ($stem:literal, $path:literal) => {
        ShaderFile {
            stem: $stem,
            path: $path,
            source: include_str!(concat!("../../../shaders/", $path)),
        }
    };
}

/// Every shader file of the compute kernels.
pub const FILES: &[ShaderFile] = &[
    file!("clear_forces", "terms/clear_forces.wgsl"),
    file!("stored_force", "terms/stored_force.wgsl"),
    file!("accumulate_gravity", "terms/accumulate_gravity.wgsl"),
    file!("accumulate_attractors", "terms/accumulate_attractors.wgsl"),
    file!("accumulate_drag", "terms/accumulate_drag.wgsl"),
    file!("accumulate_springs", "terms/accumulate_springs.wgsl"),
    file!("grid_cells", "grid/grid_cells.wgsl"),
    file!("build_grid", "grid/build_grid.wgsl"),
    file!("neighbours", "grid/neighbours.wgsl"),
    file!(
        "accumulate_interaction",
        "terms/accumulate_interaction.wgsl"
    ),
    file!("sph_density", "terms/sph_density.wgsl"),
    file!("wcsph", "fluid/wcsph.wgsl"),
    file!("wcsph_rate", "fluid/wcsph_rate.wgsl"),
    file!("wcsph_advance", "fluid/wcsph_advance.wgsl"),
    file!("accumulate_walls", "fluid/accumulate_walls.wgsl"),
    file!("plane", "collide/plane.wgsl"),
    file!("apply_plane_contact", "terms/apply_plane_contact.wgsl"),
    file!("contact_one_plane", "terms/contact_one_plane.wgsl"),
    file!("plane_support", "collide/plane_support.wgsl"),
    file!("contact_planes", "terms/contact_planes.wgsl"),
    file!("integrate", "integrators/integrate.wgsl"),
    file!("rk45", "integrators/rk45.wgsl"),
    file!(
        "resolve_plane_collisions",
        "collide/resolve_plane_collisions.wgsl"
    ),
    file!("resolve_one_plane", "collide/resolve_one_plane.wgsl"),
    file!("resolve_planes", "collide/resolve_planes.wgsl"),
    file!("check_finite", "check_finite.wgsl"),
    file!("defer", "defer.wgsl"),
    file!("gate", "gate.wgsl"),
    file!("block", "solve/block.wgsl"),
    file!("multigrid", "solve/multigrid.wgsl"),
    file!("descent_start", "solve/descent_start.wgsl"),
    file!("descent_sweep", "solve/descent_sweep.wgsl"),
    file!("descent_finish", "solve/descent_finish.wgsl"),
    file!("implicit_euler", "solve/implicit_euler.wgsl"),
];

/// The file with this stem.
pub fn file(stem: &str) -> &'static ShaderFile {
    FILES
        .iter()
        .find(|f| f.stem == stem)
        .unwrap_or_else(|| panic!("no shader file {stem}"))
}

/// The files of the plane contact for the scene's planes: one plane's, or the search over
/// several with creases and corners.
fn contact_files(fixed: Fixed) -> Vec<&'static str> {
    if fixed.creases() {
        vec![
            "plane",
            "apply_plane_contact",
            "plane_support",
            "contact_planes",
        ]
    } else {
        vec!["plane", "apply_plane_contact", "contact_one_plane"]
    }
}

/// The files of the collision response for the scene's planes (several: the rounds and the
/// crease velocities, which use the contact's support search).
fn response_files(fixed: Fixed) -> Vec<&'static str> {
    if fixed.creases() {
        vec![
            "plane",
            "apply_plane_contact",
            "plane_support",
            "resolve_plane_collisions",
            "resolve_planes",
        ]
    } else {
        vec!["plane", "resolve_plane_collisions", "resolve_one_plane"]
    }
}

/// The files a kernel's passes use, in a fixed order.
fn files_of(kernel: Kernel, fixed: Fixed) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = match kernel {
        Kernel::Pass(pass) => files_of_pass(pass, fixed),
        Kernel::Gate => vec!["gate"],
        Kernel::DeferArgs => vec!["defer"],
        Kernel::Free(f) => {
            let mut files = files_of_pass(Pass::Fused(f), fixed);
            files.push("defer");
            files
        }
        Kernel::Deferred(f) => files_of_pass(Pass::Fused(f), fixed),
        k if k.is_grid() => vec!["grid_cells", "build_grid"],
        Kernel::DescentSweep { .. } => vec!["block", "descent_sweep"],
        Kernel::DescentStart | Kernel::DescentFinish => vec![kernel.name()],
        _ => vec!["block", "implicit_euler", "multigrid"],
    };
    let mut seen = Vec::new();
    out.retain(|f| {
        let new = !seen.contains(f);
        seen.push(*f);
        new
    });
    out
}

fn files_of_pass(pass: Pass, fixed: Fixed) -> Vec<&'static str> {
    match pass {
        Pass::Fused(f) => f
            .passes()
            .into_iter()
            .flat_map(|p| files_of_pass(p, fixed))
            .collect(),
        Pass::Integrate(s) if s.integrator == Integrator::Rk45 => vec!["integrate", "rk45"],
        Pass::Integrate(_) => vec!["integrate"],
        Pass::Rk45Finish { resolve: true } => {
            let mut files = vec!["rk45", "check_finite"];
            files.extend(response_files(fixed));
            files
        }
        Pass::Rk45Finish { resolve: false } => vec!["rk45", "check_finite"],
        // The collision response returns a `StageOut` like the stages.
        Pass::ResolvePlaneCollisions => response_files(fixed),
        Pass::Term(Terms::CONTACT) => contact_files(fixed),
        Pass::Term(t) => Term::row(t).files.to_vec(),
        Pass::LoadForces | Pass::StoreForces => vec!["stored_force"],
        Pass::SphDensity => vec!["grid_cells", "neighbours", "sph_density"],
        Pass::WcsphRate => vec!["grid_cells", "neighbours", "plane", "wcsph", "wcsph_rate"],
        Pass::WcsphAdvance => vec!["wcsph", "wcsph_advance"],
        Pass::BuildGrid | Pass::SolveImplicit | Pass::SolveDescent => vec![],
        p => vec![p.shader()],
    }
}

/// The WGSL type of a buffer's binding and its variable name.
fn binding_type(b: Buffer) -> &'static str {
    match b {
        Buffer::Params => "Params",
        Buffer::Particles | Buffer::ParticlesOut => "array<Particle>",
        Buffer::Forces | Buffer::Partials => "array<vec4<f32>>",
        Buffer::Attractors => "array<Attractor>",
        Buffer::Planes => "array<Plane>",
        Buffer::SpringOffsets => "array<u32>",
        Buffer::SpringEntries => "array<SpringEntry>",
        Buffer::Base | Buffer::Accum => "array<State>",
        Buffer::Status => "Status",
        Buffer::StepIndex => "StepIndex",
        Buffer::Cg => "array<CgRow>",
        Buffer::Solve => "SolveState",
        Buffer::Stages => "array<State>",
        Buffer::Control => "Control",
        Buffer::Interaction => "InteractionParams",
        Buffer::GridCells => "array<vec4<i32>>",
        Buffer::GridStarts
        | Buffer::GridIds
        | Buffer::CgArgs
        | Buffer::Halt
        | Buffer::Deferred
        | Buffer::Colours
        | Buffer::MgIndex => "array<u32>",
        Buffer::Mg => "array<vec4<f32>>",
        Buffer::GridCursor => "array<atomic<u32>>",
        Buffer::Density => "array<vec2<f32>>",
        Buffer::DensityRate => "array<f32>",
    }
}

fn declaration(b: Buffer, access: Access) -> String {
    // The deferred list is appended to with atomics, and read plainly by the kernel of the
    // particles on it.
    let ty = match (b, access) {
        (Buffer::Deferred, Access::ReadWrite) => "array<atomic<u32>>",
        _ => binding_type(b),
    };
    let space = match access {
        Access::Uniform | Access::DynamicUniform => "uniform".to_string(),
        Access::Read => "storage, read".to_string(),
        Access::ReadWrite => "storage, read_write".to_string(),
    };
    format!(
        "@group(0) @binding({}) var<{space}> {}: {};\n",
        b.binding(),
        b.name(),
        ty
    )
}

/// The composed module of a kernel, for what the scene fixes.
pub fn module(kernel: Kernel, fixed: Fixed) -> String {
    let files = files_of(kernel, fixed);
    // The bindings: exactly those the kernel binds, with its access. The module keeps only
    // the functions its entry point calls (`only_what_is_called`), and those name no buffer
    // the kernel does not bind (`tests/layout.rs` checks every planned kernel's uses).
    let mut declared: BTreeMap<Buffer, Access> = BTreeMap::new();
    for b in kernel.buffers() {
        declared.insert(b, kernel.access(b));
    }
    declared.insert(Buffer::Params, kernel.access(Buffer::Params));
    let mut out = String::with_capacity(16 * 1024);
    out.push_str(COMMON);
    out.push_str("\n// ---- bindings of this kernel (generated from the plan) ----\n");
    for (b, access) in &declared {
        out.push_str(&declaration(*b, *access));
    }
    if declared.get(&Buffer::Halt) == Some(&Access::Read) {
        out.push_str(
            "\n// Once a step went non-finite (or a solve failed), the kernels that write particles\n\
             // stop, so the particle buffer keeps that step's state for the report (the halt\n\
             // word: shaders/gate.wgsl).\n\
             fn halted() -> bool {\n    return halt[0] != 0xffffffffu;\n}\n",
        );
    }
    if declared.contains_key(&Buffer::Control) {
        out.push_str(
            "\n// rk45: every attempt after the output intervals asked for is done does nothing.\n\
             fn idle() -> bool {\n    return control.idle != 0u;\n}\n",
        );
    }
    if files.iter().any(|f| {
        matches!(
            *f,
            "implicit_euler" | "descent_start" | "descent_sweep" | "descent_finish"
        )
    }) {
        out.push_str(&format!(
            "\n// ---- what the scene fixes for its whole run (generated from the plan) ----\n\
             const PINNED: bool = {};\nconst MULTIGRID: bool = {};\n",
            fixed.pinned,
            fixed.multigrid()
        ));
    }
    if let Kernel::CgSmallIterate { chunk } = kernel {
        out.push_str(&format!("const SMALL_CHUNK: u32 = {chunk}u;\n"));
    }
    if let Kernel::DescentSweep { first, count } = kernel {
        out.push_str(&format!(
            "const SWEEP_FIRST: u32 = {first}u;\nconst SWEEP_COUNT: u32 = {count}u;\n"
        ));
    }
    if files.contains(&"plane") {
        out.push_str(
            "\n// ---- what the scene fixes for its whole run (generated from the plan) ----\n",
        );
        if fixed.creases() {
            out.push_str(&format!("const PLANE_COUNT: u32 = {}u;\n", fixed.planes));
        }
        if files.contains(&"resolve_plane_collisions") {
            out.push_str(&format!(
                "const IMPACT_TIME: bool = {};\n",
                fixed.impact_time
            ));
        }
    }
    for stem in &files {
        let f = file(stem);
        out.push_str(&format!("\n// ---- shaders/{} ----\n", f.path));
        out.push_str(f.source);
        if *stem == "rk45" {
            out.push_str(&rk45_functions());
        }
    }
    if let Some(entry) = entry_point(kernel, fixed) {
        out.push_str("\n// ---- the kernel (generated) ----\n");
        out.push_str(&entry);
    }
    only_what_is_called(&out, &kernel.entry_point())
}

/// The module less every function its entry point never calls (with the comment lines right
/// above each): a file's other functions, such as the other integrators' stages, are not
/// compiled into a kernel that does not use them. Functions are written from a line starting
/// `fn ` to the next line that is `}` (every shader file is formatted so; the module is
/// validated by naga in `tests/layout.rs`). Structs, constants and bindings stay.
fn only_what_is_called(module: &str, entry: &str) -> String {
    let lines: Vec<&str> = module.lines().collect();
    // Each function: its name and its lines [comment start, first, last].
    let mut functions: Vec<(&str, usize, usize, usize)> = Vec::new();
    let mut k = 0;
    while k < lines.len() {
        if let Some(rest) = lines[k].strip_prefix("fn ") {
            let name = rest.split('(').next().unwrap_or("").trim();
            let end = (k..lines.len())
                .find(|&j| lines[j] == "}")
                .unwrap_or(lines.len() - 1);
            let mut start = k;
            while start > 0
                && (lines[start - 1].starts_with("//") || lines[start - 1].starts_with('@'))
            {
                start -= 1;
            }
            functions.push((name, start, k, end));
            k = end + 1;
        } else {
            k += 1;
        }
    }
    let words = |text: &str| -> Vec<String> {
        text.lines()
            .map(|l| l.split("//").next().unwrap_or(""))
            .flat_map(|l| {
                l.split(|c: char| !(c.is_alphanumeric() || c == '_'))
                    .filter(|w| !w.is_empty())
                    .map(str::to_string)
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let mut called: Vec<&str> = vec![entry];
    let mut todo: Vec<&str> = vec![entry];
    while let Some(name) = todo.pop() {
        let Some(&(_, _, first, last)) = functions.iter().find(|f| f.0 == name) else {
            continue;
        };
        for w in words(&lines[first..=last].join("\n")) {
            if let Some(f) = functions.iter().find(|f| f.0 == w) {
                if !called.contains(&f.0) {
                    called.push(f.0);
                    todo.push(f.0);
                }
            }
        }
    }
    let mut keep = vec![true; lines.len()];
    for &(name, start, _, last) in &functions {
        if !called.contains(&name) {
            keep[start..=last].iter_mut().for_each(|k| *k = false);
        }
    }
    let mut out = String::with_capacity(module.len());
    for (line, _) in lines.iter().zip(&keep).filter(|(_, k)| **k) {
        out.push_str(line);
        out.push('\n');
    }
    out
}

/// The stage function of `integrate.wgsl` for a stage.
fn stage_function(stage: Stage) -> String {
    format!(
        "stage_{}",
        stage.entry_point().trim_start_matches("integrate_")
    )
}

const HEADER: &str = "@compute @workgroup_size(WORKGROUP_SIZE)\nfn {name}(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {\n    let i = particle_index(gid, groups);\n    if i >= params.particle_count {\n        return;\n    }\n";

fn kernel(name: &str, body: &str) -> String {
    format!("{}{body}}}\n", HEADER.replace("{name}", name))
}

/// A kernel whose invocations take the particles in the grid's slot order: invocation t
/// works on particle `grid_ids[t]`, so a workgroup's particles are neighbours in space and
/// share the neighbour cells they read (the cpu engine walks them in the same order). Each
/// particle's arithmetic is the same in any order; only which invocation does it changes.
fn kernel_in_grid_order(name: &str, body: &str) -> String {
    let header = HEADER
        .replace("{name}", name)
        .replace("let i = particle_index", "let t = particle_index")
        .replace("if i >= params", "if t >= params");
    format!("{header}    let i = grid_ids[t];\n{body}}}\n")
}

/// A kernel over the particles a free sweep deferred: invocation t works on the t-th id of
/// the list ([`Buffer::Deferred`]), dispatched with the list's length.
fn kernel_over_deferred(name: &str, body: &str) -> String {
    let header = HEADER
        .replace("{name}", name)
        .replace("let i = particle_index", "let t = particle_index")
        .replace("if i >= params.particle_count", "if t >= deferred[4]");
    format!("{header}    let i = deferred[5u + t];\n{body}}}\n")
}

/// Whether a kernel evaluates the local interaction (and so walks the grid's order).
fn walks_grid(pass: Pass) -> bool {
    match pass {
        Pass::Term(Terms::INTERACTION)
        | Pass::Term(Terms::WALLS)
        | Pass::SphDensity
        | Pass::WcsphRate => true,
        Pass::Fused(f) => f.terms.contains(Terms::INTERACTION) || f.terms.contains(Terms::WALLS),
        _ => false,
    }
}

/// The force term call of a pass on `p` (a particle) and `f` (the force so far): its row's.
fn term_call(pass: Pass) -> &'static str {
    match pass {
        Pass::Term(t) => Term::row(t).call,
        _ => unreachable!("{pass} is not a force term"),
    }
}

/// The stage update of `p` with force `f`, as `StageOut s`.
fn stage_call(stage: Stage) -> String {
    if stage.integrator == Integrator::ImplicitEuler {
        format!("{}(i, p.position, p.velocity)", stage_function(stage))
    } else {
        format!(
            "{}(i, p.position, p.velocity, f * p.inv_mass)",
            stage_function(stage)
        )
    }
}

/// `p.inv_mass == 0.0 || `, the start of the test that leaves a pinned particle as it is, in
/// a scene that pins some; nothing in one that pins none.
fn pinned_or(fixed: Fixed) -> &'static str {
    if fixed.pinned {
        "p.inv_mass == 0.0 || "
    } else {
        ""
    }
}

/// The generated entry point of a kernel, or `None` for one written in its file.
fn entry_point(of: Kernel, fixed: Fixed) -> Option<String> {
    let pass = match of {
        Kernel::Pass(pass) => pass,
        Kernel::Free(f) => {
            let body = stage_body(f, fixed, true);
            let name = of.entry_point();
            return Some(if walks_grid(Pass::Fused(f)) {
                kernel_in_grid_order(&name, &body)
            } else {
                kernel(&name, &body)
            });
        }
        Kernel::Deferred(f) => {
            return Some(kernel_over_deferred(
                &of.entry_point(),
                &fused_body(f, fixed),
            ));
        }
        _ => return None,
    };
    let name = pass.entry_point();
    let kernel = if walks_grid(pass) {
        kernel_in_grid_order
    } else {
        kernel
    };
    let term = |pass: Pass| {
        format!(
            "    let p = particles[i];\n    let f = forces[i].xyz;\n    forces[i] = vec4<f32>({}, 0.0);\n",
            term_call(pass)
        )
    };
    Some(match pass {
        Pass::ClearForces => kernel(&name, "    forces[i] = vec4<f32>(cleared_force(), 0.0);\n"),
        Pass::LoadForces => kernel(&name, "    forces[i] = vec4<f32>(stored_force(i), 0.0);\n"),
        Pass::StoreForces => kernel(&name, "    store_force(i, forces[i].xyz);\n"),
        Pass::Term(_) => kernel(&name, &term(pass)),
        Pass::SphDensity => kernel(&name, "    density[i] = density_of(i, particles[i]);\n"),
        Pass::WcsphRate => kernel(&name, "    density_rate[i] = density_rate_of(i);\n"),
        Pass::WcsphAdvance => kernel(&name, "    density[i] = advanced_density(i);\n"),
        Pass::Rk45Finish { resolve } => kernel(&name, &rk45_finish_body(resolve, fixed)),
        Pass::Integrate(stage) => {
            let force = if stage.integrator == Integrator::ImplicitEuler {
                ""
            } else {
                "    let f = forces[i].xyz;\n"
            };
            kernel(
                &name,
                &format!(
                    "    let p = particles[i];\n    if {}{} {{\n        return;\n    }}\n{force}    let s = {};\n    particles[i].position = s.x;\n    particles[i].velocity = s.v;\n",
                    pinned_or(fixed),
                    stop(stage),
                    stage_call(stage)
                ),
            )
        }
        Pass::ResolvePlaneCollisions => kernel(
            &name,
            &format!("    let p = particles[i];\n    if {}halted() {{\n        return;\n    }}\n    let s = resolve_particle(p.position, p.velocity);\n    particles[i].position = s.x;\n    particles[i].velocity = s.v;\n", pinned_or(fixed)),
        ),
        Pass::CheckFinite => kernel(&name, "    flag_non_finite(i, particles[i]);\n"),
        Pass::Fused(f) => kernel(&name, &fused_body(f, fixed)),
        _ => return None,
    })
}

fn fused_body(f: Fused, fixed: Fixed) -> String {
    match f.stage {
        Some(_) => stage_body(f, fixed, false),
        None => {
            // The forces of the stage, for the implicit solve (or stored, verlet's prologue).
            let mut b = String::from("    let p = particles[i];\n");
            terms(&mut b, f, false);
            if !f.store {
                b.push_str("    forces[i] = vec4<f32>(f, 0.0);\n");
            }
            b
        }
    }
}

/// A fused stage kernel's body: its terms, its stage update, the response and the finite
/// check. `free`: the free sweep of a split kernel ([`Kernel::Free`]), with the plane contact
/// replaced by the test that it would leave the force as it is (no plane holds the particle)
/// and the response by the test that it would leave the particle as it is (none is touched);
/// a particle that fails either is deferred, with nothing written.
fn stage_body(f: Fused, fixed: Fixed, free: bool) -> String {
    let stage = f.stage.expect("a stage kernel");
    let mut b = String::from("    let p = particles[i];\n");
    let stop = stop(stage);
    if f.ping_pong() {
        // The input must reach the output even where nothing changes it.
        b.push_str(&format!(
            "    if {stop} {{\n        particles_out[i] = p;\n        return;\n    }}\n"
        ));
    } else {
        b.push_str(&format!("    if {stop} {{\n        return;\n    }}\n"));
    }
    if stage.integrator != Integrator::ImplicitEuler {
        terms(&mut b, f, free);
    }
    // Pinned particles keep their state; with none pinned, a plain block.
    b.push_str(if fixed.pinned {
        "    var next = p;\n    if p.inv_mass != 0.0 {\n"
    } else {
        "    var next = p;\n    {\n"
    });
    b.push_str(&format!(
        "        let s = {};\n        next.position = s.x;\n        next.velocity = s.v;\n",
        stage_call(stage)
    ));
    if f.resolve && free {
        b.push_str(
            "        if touches_a_plane(next.position, next.velocity) {\n            defer(i);\n            return;\n        }\n",
        );
    } else if f.resolve {
        b.push_str(
            "        let r = resolve_particle(next.position, next.velocity);\n        next.position = r.x;\n        next.velocity = r.v;\n",
        );
    }
    b.push_str("    }\n");
    b.push_str(&store_next(f));
    if f.check {
        b.push_str("    flag_non_finite(i, next);\n");
    }
    b
}

/// The store of a stage kernel's result: in place, the position and velocity alone (the
/// masses do not change: a quarter less to write); into the other buffer, the whole particle.
fn store_next(f: Fused) -> String {
    if f.ping_pong() {
        "    particles_out[i] = next;\n".into()
    } else {
        "    particles[i].position = next.position;\n    particles[i].velocity = next.velocity;\n"
            .into()
    }
}

/// `var f`: the stage's force, its terms summed from zero (or from the stored force), the sum
/// before the plane contact stored when the kernel stores.
/// `free` (a split kernel's free sweep): the plane contact is the test that defers.
fn terms(b: &mut String, f: Fused, free: bool) {
    b.push_str(if f.load {
        "    var f = stored_force(i);\n"
    } else {
        "    var f = cleared_force();\n"
    });
    for pass in f.passes() {
        match pass {
            Pass::StoreForces => b.push_str("    store_force(i, f);\n"),
            Pass::Term(Terms::CONTACT) if free => b.push_str(
                "    if held_by_a_plane(p) {\n        defer(i);\n        return;\n    }\n",
            ),
            p @ Pass::Term(_) => b.push_str(&format!("    f = {};\n", term_call(p))),
            _ => {}
        }
    }
}

/// When a stage kernel does nothing: once the run has halted, and for rk45's attempt stages
/// once the controller idles (its prologue stage runs before any target is set).
fn stop(stage: Stage) -> &'static str {
    if stage.integrator == Integrator::Rk45 && stage.index != 7 {
        "(halted() || idle())"
    } else {
        "halted()"
    }
}

/// An f32 as a WGSL hexadecimal literal: exactly its bits, with no decimal rounding.
pub fn hex_f32(x: f32) -> String {
    if x == 0.0 {
        return "0.0f".into();
    }
    let bits = x.to_bits();
    let sign = if bits >> 31 != 0 { "-" } else { "" };
    let exponent = ((bits >> 23) & 0xff) as i32 - 127;
    let mantissa = bits & 0x7f_ffff;
    assert!(exponent > -127 && exponent < 128, "normal f32 only: {x}");
    format!("{sign}0x1.{:06x}p{exponent}f", mantissa << 1)
}

/// The generated part of `rk45.wgsl`: the coefficients with the CPU's bits, the step-size
/// factor table, and the stage functions, in `cpu::rk45::stage`'s order of operations.
pub fn rk45_functions() -> String {
    use crate::layout::rk45::{coefficient, factor, A, E, FACTORS, H_FLOOR};
    let mut out = String::from("\n// ---- generated from layout::rk45 ----\n");
    out.push_str(&format!(
        "const RK45_H_FLOOR: f32 = {};\n",
        hex_f32(H_FLOOR)
    ));
    // The largest factor f_k whose test c_k m <= 1 holds (the smallest when none does).
    out.push_str("fn rk45_factor(msq: f32) -> f32 {\n");
    for k in (0..FACTORS).rev() {
        let (f, c) = factor(k);
        out.push_str(&format!(
            "    if {} * msq <= 1.0 {{\n        return {};\n    }}\n",
            hex_f32(c),
            hex_f32(f)
        ));
    }
    out.push_str(&format!("    return {};\n}}\n", hex_f32(factor(0).0)));
    let slot = |j: usize| format!("stages[rk45_slot({j}u, i)]");
    let put = |j: usize| format!("    {0}.position = v;\n    {0}.velocity = a;\n", slot(j));
    for s in 0..=8u32 {
        out.push_str(&format!(
            "fn stage_rk45_{s}(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {{\n"
        ));
        out.push_str("    let h = control.h;\n");
        match s {
            7 => {
                out.push_str(&put(0));
                out.push_str("    return StageOut(x, v);\n}\n");
                continue;
            }
            0 | 8 => {
                if s == 8 {
                    out.push_str(&put(0));
                }
                out.push_str("    base[i] = State(x, 0.0, v, 0.0);\n");
            }
            6 => {
                out.push_str(&put(6));
                out.push_str("    let b = base[i];\n    var ex = vec3<f32>(0.0);\n    var ev = vec3<f32>(0.0);\n");
                for (j, e) in E.iter().enumerate() {
                    let c = hex_f32(coefficient(*e));
                    out.push_str(&format!(
                        "    ex += {c} * {0}.position;\n    ev += {c} * {0}.velocity;\n",
                        slot(j)
                    ));
                }
                out.push_str("    ex = h * ex;\n    ev = h * ev;\n    var sum = 0.0;\n");
                for (e, y0, y1) in [
                    ("ex.x", "b.position.x", "x.x"),
                    ("ex.y", "b.position.y", "x.y"),
                    ("ex.z", "b.position.z", "x.z"),
                    ("ev.x", "b.velocity.x", "v.x"),
                    ("ev.y", "b.velocity.y", "v.y"),
                    ("ev.z", "b.velocity.z", "v.z"),
                ] {
                    out.push_str(&format!(
                        "    {{\n        let scale = params.atol + params.rtol * max(abs({y0}), abs({y1}));\n        let q = {e} / scale;\n        sum += q * q;\n    }}\n"
                    ));
                }
                out.push_str(&format!("    {}.pad0 = sum;\n", slot(6)));
                out.push_str("    return StageOut(x, v);\n}\n");
                continue;
            }
            _ => out.push_str(&put(s as usize)),
        }
        let row = if s == 8 { 0 } else { s as usize };
        out.push_str("    var dx = vec3<f32>(0.0);\n    var dv = vec3<f32>(0.0);\n");
        for (j, c) in A[row].iter().enumerate().take(row + 1) {
            let c = hex_f32(coefficient(*c));
            out.push_str(&format!(
                "    dx += {c} * {0}.position;\n    dv += {c} * {0}.velocity;\n",
                slot(j)
            ));
        }
        out.push_str("    let y0 = base[i];\n    return StageOut(y0.position + h * dx, y0.velocity + h * dv);\n}\n");
    }
    out
}

/// `rk45_finish`'s body (cpu::CpuEngine::rk45_finish): keep the accepted attempt, k_1 = k_7,
/// with the collision response when the scene has planes, and flag a non-finite state at the
/// output step it falls in; or restore the state before a rejected attempt.
fn rk45_finish_body(resolve: bool, fixed: Fixed) -> String {
    let mut b = format!(
        "    let p = particles[i];\n    if {}halted() || control.outcome == 0u {{\n        return;\n    }}\n",
        pinned_or(fixed)
    );
    b.push_str("    if control.outcome == 2u {\n        let y0 = base[i];\n        particles[i].position = y0.position;\n        particles[i].velocity = y0.velocity;\n        return;\n    }\n");
    b.push_str("    stages[rk45_slot(0u, i)] = stages[rk45_slot(6u, i)];\n    var next = p;\n");
    if resolve {
        b.push_str("    let r = resolve_particle(next.position, next.velocity);\n    next.position = r.x;\n    next.velocity = r.v;\n");
    }
    b.push_str("    particles[i] = next;\n");
    // The output step it falls in: `intervals` counts the one this attempt completed (the
    // controller then set t back to 0); otherwise it is in the next one.
    b.push_str("    if non_finite(next.position) || non_finite(next.velocity) {\n        var k = control.intervals;\n        if control.t != 0.0 {\n            k += 1u;\n        }\n        let step = status.base_step + k - 1u;\n        let first = atomicMin(&status.step, step);\n        if first >= step {\n            atomicMin(&status.particle, i);\n        }\n    }\n");
    b
}

/// Every kernel the plans of these terms, stages and flags can ask for, per pass and fused:
/// what `tests/layout.rs` validates.
pub fn all_terms() -> Vec<Terms> {
    (0u8..32)
        .map(|bits| {
            let mut t = Terms::default();
            for (k, term) in Terms::ORDER.iter().enumerate() {
                if bits & (1 << k) != 0 {
                    t = t.with(*term);
                }
            }
            t
        })
        .collect()
}
