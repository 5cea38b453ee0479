//! The Rust side of the engine and the WGSL side agree: struct layouts (`src/layout/` against
//! `shaders/common.wgsl`), the workgroup size, that every shader file and every generated kernel
//! module (per pass and fused, for every scene shape the tests plan) parses and validates, and
//! that every planned kernel finds its entry point with exactly the bindings the plan gives it.
//! CPU-only: everything here goes through naga, no device is needed.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::mem::{align_of, offset_of, size_of};
use std::path::{Path, PathBuf};

use glam::Vec3;
use motes::engine::gpu::wgsl::{self, COMMON, FILES};
use motes::layout::dispatch::WORKGROUP_SIZE;
use motes::plan::kernel::{dispatches, Kernel};
use motes::plan::lower;
use motes::plan::{Access, Buffer, Fixed, Kernels, Stage};
use motes::scene::{Attractor, ParticleInit, Plane, Spring};
use motes::{Integrator, Pass, Scene};
use naga::proc::Layouter;
use naga::valid::{Capabilities, ModuleInfo, ValidationFlags, Validator};
use naga::{AddressSpace, Module, ShaderStage, StorageAccess, TypeInner};

/// Parses and validates one WGSL source; the error names `name` and carries naga's
/// diagnostic rendered against `source`.
fn validate(name: &str, source: &str) -> Result<(Module, ModuleInfo), String> {
    let module = naga::front::wgsl::parse_str(source).map_err(|e| {
        format!(
            "{name}: parse error\n{}",
            e.emit_to_string_with_path(source, name)
        )
    })?;
    let info = Validator::new(ValidationFlags::all(), Capabilities::default())
        .validate(&module)
        .map_err(|e| {
            format!(
                "{name}: validation error\n{}",
                e.emit_to_string_with_path(source, name)
            )
        })?;
    Ok((module, info))
}

/// `common.wgsl` followed by a text.
fn compose(text: &str) -> String {
    format!("{COMMON}\n{text}")
}

fn shader_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders")
}

/// Every `*.wgsl` file under `shaders/` (recursively) except `common.wgsl`: (path relative to
/// `shaders/`, stem, text).
fn shader_files() -> Vec<(String, String, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("read shaders/") {
            let path = entry.expect("read shaders/ entry").path();
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().and_then(|e| e.to_str()) == Some("wgsl") {
                out.push(path);
            }
        }
    }
    let mut paths = Vec::new();
    walk(&shader_dir(), &mut paths);
    let mut out = Vec::new();
    for path in paths {
        let file = path
            .strip_prefix(shader_dir())
            .unwrap()
            .to_string_lossy()
            .into_owned();
        if file == "common.wgsl" {
            continue;
        }
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&path).expect("read shader file");
        out.push((file, stem, text));
    }
    out.sort();
    out
}

/// A pass's generated module, validated.
fn module_of(pass: Kernel, fixed: Fixed) -> (Module, ModuleInfo) {
    let source = wgsl::module(pass, fixed);
    validate(&format!("{}.wgsl", pass.entry_point()), &source).unwrap_or_else(|e| panic!("{e}"))
}

/// Every distinct kernel the test scenes plan, in both kernel modes, for what each scene
/// fixes (its modules differ by that), with the scene that planned it first.
fn planned_kernels() -> Vec<(String, Kernel, Fixed)> {
    let mut out: Vec<(String, Kernel, Fixed)> = Vec::new();
    for (name, scene) in scenes() {
        for kernels in [Kernels::Fused, Kernels::PerPass] {
            let plan = lower(&scene).plan.with_kernels(kernels);
            for pass in dispatches(&plan) {
                if !out.iter().any(|(_, p, f)| *p == pass && *f == plan.fixed) {
                    out.push((format!("{name} {}", kernels.name()), pass, plan.fixed));
                }
            }
        }
    }
    out
}

/// One Rust struct of `motes::layout`: its size, alignment and (field, offset, size) in order.
struct RustStruct {
    name: &'static str,
    size: usize,
    align: usize,
    fields: Vec<(&'static str, usize, usize)>,
}

/// Lists the fields of `motes::layout::$t` with their `offset_of!` and size. The destructuring
/// pattern has no `..`, so the list must name every field; the offsets are checked to increase
/// in list order, so (with `repr(C)`) the list is also in declaration order.
macro_rules! rust_struct {
    ($t:ident { $($f:ident),* $(,)? }) => {{
        let value: motes::layout::$t = bytemuck::Zeroable::zeroed();
        let motes::layout::$t { $($f),* } = value;
        RustStruct {
            name: stringify!($t),
            size: size_of::<motes::layout::$t>(),
            align: align_of::<motes::layout::$t>(),
            fields: vec![$((
                stringify!($f),
                offset_of!(motes::layout::$t, $f),
                std::mem::size_of_val(&$f),
            )),*],
        }
    }};
}

/// The Rust twins of the WGSL structs in `common.wgsl`.
fn rust_structs() -> Vec<RustStruct> {
    vec![
        rust_struct!(Particle {
            position,
            inv_mass,
            velocity,
            mass
        }),
        rust_struct!(State {
            position,
            pad0,
            velocity,
            pad1
        }),
        rust_struct!(Attractor {
            center,
            gm,
            min_distance2,
            softening2,
            pad0,
            pad1
        }),
        rust_struct!(Plane {
            normal,
            offset,
            restitution,
            friction,
            pad0,
            pad1
        }),
        rust_struct!(SpringEntry {
            other,
            ks,
            kd,
            rest_length
        }),
        rust_struct!(Params {
            gravity,
            dt,
            wind,
            drag_kd,
            particle_count,
            attractor_count,
            plane_count,
            rest_speed,
            cg_tolerance,
            cg_max_iterations,
            partial_count,
            velocity_lag,
            impact_time,
            rtol,
            atol,
            moving,
            cg_floor,
            descent_iterations,
            pad0,
            pad1
        }),
        rust_struct!(CgRow {
            dv,
            r,
            p,
            q,
            b,
            pinv,
            pinv_off,
            b_step
        }),
        rust_struct!(SolveState {
            bb,
            rz,
            alpha,
            beta,
            rr,
            iterations,
            converged,
            solves,
            total_iterations,
            max_iterations,
            failed_residual,
            accepted,
            best_rr,
            stalls,
            change,
            bound2,
            cold,
            tol2,
            forcing2
        }),
        rust_struct!(Status {
            step,
            particle,
            base_step,
            reason
        }),
        rust_struct!(StepIndex {
            index,
            pad0,
            pad1,
            pad2
        }),
        rust_struct!(InteractionParams {
            range,
            range2,
            cell_scale,
            kind,
            stiffness,
            damping,
            rest_density,
            viscosity,
            negative_pressure,
            density_coeff,
            grad_coeff,
            lap_coeff,
            slots,
            sound_speed,
            tait_b,
            inv_c02,
            diffusion,
            alpha_hc,
            nu4,
            eta2,
            kernel,
            kernel_coeff,
            pad0
        }),
    ]
}

/// Every disagreement between `rust` and the structs of the WGSL source `common`.
fn layout_mismatches(common: &str, rust: &[RustStruct]) -> Vec<String> {
    let uniform = ["Params", "StepIndex"];
    let atomics = [("Status", "step"), ("Status", "particle")];

    let (module, _) = match validate("common.wgsl", common) {
        Ok(m) => m,
        Err(e) => return vec![e],
    };
    let mut layouter = Layouter::default();
    if let Err(e) = layouter.update(module.to_ctx()) {
        return vec![format!("common.wgsl: layout error {e}")];
    }

    let mut errors = Vec::new();
    for r in rust {
        let offsets: Vec<usize> = r.fields.iter().map(|f| f.1).collect();
        if !offsets.windows(2).all(|w| w[0] < w[1]) {
            errors.push(format!(
                "{}: Rust field list is not in declaration order: {:?}",
                r.name, r.fields
            ));
        }
        let found = module
            .types
            .iter()
            .find(|(_, ty)| ty.name.as_deref() == Some(r.name));
        let Some((handle, ty)) = found else {
            errors.push(format!("{}: no WGSL struct of that name", r.name));
            continue;
        };
        let TypeInner::Struct { members, span } = &ty.inner else {
            errors.push(format!("{}: WGSL type is not a struct", r.name));
            continue;
        };
        let wgsl_names: Vec<&str> = members
            .iter()
            .map(|m| m.name.as_deref().unwrap_or("<unnamed>"))
            .collect();
        let rust_names: Vec<&str> = r.fields.iter().map(|f| f.0).collect();
        if wgsl_names != rust_names {
            errors.push(format!(
                "{}: member names differ: WGSL {wgsl_names:?}, Rust {rust_names:?}",
                r.name
            ));
        }
        for (m, &(field, offset, size)) in members.iter().zip(&r.fields) {
            let wgsl_name = m.name.as_deref().unwrap_or("<unnamed>");
            // `Type.field`, or `Type.wgsl_member/rust_field` where the names disagree.
            let name = if wgsl_name == field {
                field.to_string()
            } else {
                format!("{wgsl_name}/{field}")
            };
            if m.offset as usize != offset {
                errors.push(format!(
                    "{}.{name}: WGSL offset {} != Rust offset_of!({}, {field}) = {offset}",
                    r.name, m.offset, r.name
                ));
            }
            let wgsl_size = layouter[m.ty].size as usize;
            if wgsl_size != size {
                errors.push(format!(
                    "{}.{name}: WGSL member size {wgsl_size} != Rust field size {size}",
                    r.name
                ));
            }
            let is_atomic = matches!(module.types[m.ty].inner, TypeInner::Atomic(_));
            let should_be_atomic = atomics.contains(&(r.name, wgsl_name));
            if is_atomic != should_be_atomic {
                errors.push(format!(
                    "{}.{name}: WGSL atomic = {is_atomic}, expected {should_be_atomic}",
                    r.name
                ));
            }
            if should_be_atomic && (wgsl_size != 4 || size != 4) {
                errors.push(format!(
                    "{}.{name}: atomic<u32> must be 4 bytes (WGSL {wgsl_size}, Rust {size})",
                    r.name
                ));
            }
        }
        if *span as usize != r.size {
            errors.push(format!(
                "{}: WGSL span {span} != size_of = {}",
                r.name, r.size
            ));
        }
        let layout = layouter[handle];
        if layout.size != *span {
            errors.push(format!(
                "{}: Layouter size {} != struct span {span}",
                r.name, layout.size
            ));
        }
        let wgsl_align = layout.alignment.round_up(1) as usize;
        // Rust aligns these structs to 4, WGSL to 16 when they hold a vec3: the types agree as
        // array elements exactly when the Rust size is already a multiple of the WGSL
        // alignment (then both strides equal the size).
        if !r.size.is_multiple_of(wgsl_align) {
            errors.push(format!(
                "{}: Rust size {} is not a multiple of the WGSL alignment {wgsl_align}",
                r.name, r.size
            ));
        }
        if layout.to_stride() as usize != r.size {
            errors.push(format!(
                "{}: WGSL array stride {} != Rust size {} (the Rust array stride)",
                r.name,
                layout.to_stride(),
                r.size
            ));
        }
        if !wgsl_align.is_multiple_of(r.align) {
            errors.push(format!(
                "{}: Rust alignment {} does not divide the WGSL alignment {wgsl_align}",
                r.name, r.align
            ));
        }
        // WGSL's uniform address space rounds a struct's size up to 16 (and the engine
        // writes the Rust value into 16-byte-granular slots): both sides must already be.
        if uniform.contains(&r.name) && (!r.size.is_multiple_of(16) || !span.is_multiple_of(16)) {
            errors.push(format!(
                "{}: a uniform struct's size must be a multiple of 16, is {span} in WGSL \
                 and {} in Rust",
                r.name, r.size
            ));
        }
    }
    errors
}

#[test]
fn rust_and_wgsl_structs_agree() {
    let errors = layout_mismatches(COMMON, &rust_structs());
    assert!(
        errors.is_empty(),
        "layout mismatches:\n{}",
        errors.join("\n")
    );
}

/// The layout check itself can fail: mutated copies of `common.wgsl` are caught.
#[test]
fn broken_layout_is_reported() {
    // Swapped members: the names and offsets disagree.
    let swapped = COMMON.replacen(
        "    gravity: vec3<f32>,\n    dt: f32,",
        "    dt: f32,\n    gravity: vec3<f32>,",
        1,
    );
    assert_ne!(swapped, COMMON, "the mutation must apply");
    let errors = layout_mismatches(&swapped, &rust_structs());
    assert!(
        errors
            .iter()
            .any(|e| e.starts_with("Params: member names differ")),
        "{errors:?}"
    );
    assert!(
        errors
            .iter()
            .any(|e| e.starts_with("Params.gravity/dt: WGSL offset 16")),
        "{errors:?}"
    );
    assert!(
        errors
            .iter()
            .any(|e| e.starts_with("Params: WGSL span 112")),
        "{errors:?}"
    );

    // A uniform struct without its padding: size and the 16-byte rule.
    let unpadded = COMMON.replacen(
        "    index: u32,\n    pad0: u32,\n    pad1: u32,\n    pad2: u32,",
        "    index: u32,",
        1,
    );
    assert_ne!(unpadded, COMMON, "the mutation must apply");
    let errors = layout_mismatches(&unpadded, &rust_structs());
    assert!(
        errors
            .iter()
            .any(|e| e.starts_with("StepIndex: WGSL span 4")),
        "{errors:?}"
    );
    assert!(
        errors
            .iter()
            .any(|e| e.starts_with("StepIndex: a uniform struct's size")),
        "{errors:?}"
    );

    // A vec3 where the Rust side has a scalar: the member size is caught.
    let widened = COMMON.replacen("    gm: f32,", "    gm: vec3<f32>,", 1);
    assert_ne!(widened, COMMON, "the mutation must apply");
    let errors = layout_mismatches(&widened, &rust_structs());
    assert!(
        errors
            .iter()
            .any(|e| e.starts_with("Attractor.gm: WGSL member size")),
        "{errors:?}"
    );
}

/// The value of the WGSL `const WORKGROUP_SIZE`.
fn wgsl_workgroup_size(module: &Module) -> u32 {
    let (_, constant) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some("WORKGROUP_SIZE"))
        .expect("common.wgsl declares const WORKGROUP_SIZE");
    match module.global_expressions[constant.init] {
        naga::Expression::Literal(naga::Literal::U32(n)) => n,
        naga::Expression::Literal(naga::Literal::I32(n)) => n as u32,
        naga::Expression::Literal(naga::Literal::AbstractInt(n)) => n as u32,
        ref other => panic!("WORKGROUP_SIZE is not an integer literal: {other:?}"),
    }
}

#[test]
fn workgroup_size_matches() {
    let (common, _) = validate("common.wgsl", COMMON).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        wgsl_workgroup_size(&common),
        WORKGROUP_SIZE,
        "WGSL const WORKGROUP_SIZE != motes::layout::dispatch::WORKGROUP_SIZE"
    );
    let mut errors = Vec::new();
    for (_, pass, fixed) in planned_kernels() {
        let (module, _) = module_of(pass, fixed);
        let entry = pass.entry_point();
        let Some(ep) = module.entry_points.iter().find(|ep| ep.name == entry) else {
            continue;
        };
        // The single-workgroup reductions run REDUCE_SIZE threads, the gate and defer_args one;
        // the rest one per particle.
        let expected = if matches!(pass, Kernel::Gate | Kernel::DeferArgs) {
            1
        } else if pass.single_workgroup() {
            motes::layout::dispatch::REDUCE_SIZE
        } else {
            WORKGROUP_SIZE
        };
        if ep.workgroup_size != [expected, 1, 1] {
            errors.push(format!(
                "{entry} has workgroup_size {:?}, expected [{expected}, 1, 1]",
                ep.workgroup_size
            ));
        }
        if ep.workgroup_size_overrides.is_some() {
            errors.push(format!("{entry} has an override-sized workgroup"));
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}

/// Every buffer declared, at the widest access, and `halted`: a module in which any
/// shader file's functions can be checked alone.
fn everything_declared() -> String {
    let mut out = String::new();
    // Every buffer, at the widest access a kernel binds it with.
    let declared = Buffer::ALL.map(|b| {
        let access = match b {
            Buffer::Params => Pass::ClearForces.access(Buffer::Params),
            Buffer::StepIndex => Access::DynamicUniform,
            _ => Access::ReadWrite,
        };
        (b, access)
    });
    for (b, access) in declared {
        let space = match access {
            Access::Uniform | Access::DynamicUniform => "uniform".to_string(),
            Access::Read => "storage, read".to_string(),
            Access::ReadWrite => "storage, read_write".to_string(),
        };
        let ty = match b {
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
            | Buffer::Colours
            | Buffer::MgIndex => "array<u32>",
            Buffer::Mg => "array<vec4<f32>>",
            // Appended to with atomics (shaders/defer.wgsl).
            Buffer::Deferred => "array<atomic<u32>>",
            Buffer::GridCursor => "array<atomic<u32>>",
            Buffer::Density => "array<vec2<f32>>",
            Buffer::DensityRate => "array<f32>",
        };
        let _ = writeln!(
            out,
            "@group(0) @binding({}) var<{space}> {}: {ty};",
            b.binding(),
            b.name()
        );
    }
    out.push_str("fn halted() -> bool { return halt[0] != 0xffffffffu; }\n");
    // What the generator declares for a scene's planes (wgsl::module).
    out.push_str(
        "const PLANE_COUNT: u32 = 3u;\nconst IMPACT_TIME: bool = true;\nconst PINNED: bool = true;\n\
         const SWEEP_FIRST: u32 = 0u;\nconst SWEEP_COUNT: u32 = 1u;\nconst SMALL_CHUNK: u32 = 32u;\n\
         const MULTIGRID: bool = true;\n",
    );
    out
}

#[test]
fn every_shader_validates() {
    let files = shader_files();
    assert!(!files.is_empty(), "no shader files found");
    let mut failures = Vec::new();
    // Each file alone, with every buffer declared, after the files of functions that others
    // build on (the generator composes them before the plane passes), less itself.
    let header = everything_declared();
    let shared = [
        "solve/block.wgsl",
        "collide/plane.wgsl",
        "terms/apply_plane_contact.wgsl",
        "collide/plane_support.wgsl",
        "collide/resolve_plane_collisions.wgsl",
    ];
    for (file, _, text) in &files {
        if file.starts_with("roofline/") {
            // The roofline's kernels are not the engine's: tests/roofline.rs validates them
            // as engine::gpu::roofline composes them.
            continue;
        }
        if file.starts_with("render/") {
            // The render shader declares its own bindings.
            if let Err(e) = validate(file, &compose(text)) {
                failures.push(e);
            }
            continue;
        }
        let support: String = shared
            .iter()
            .filter(|s| **s != file.as_str())
            .map(|s| {
                files
                    .iter()
                    .find(|(f, _, _)| f == s)
                    .unwrap_or_else(|| panic!("shaders/{s}"))
                    .2
                    .clone()
            })
            .collect::<Vec<_>>()
            .join("\n");
        let cells = &files
            .iter()
            .find(|(file, _, _)| file == "grid/grid_cells.wgsl")
            .expect("the grid cell file")
            .2;
        let walk = &files
            .iter()
            .find(|(file, _, _)| file == "grid/neighbours.wgsl")
            .expect("the neighbour walk's file")
            .2;
        let source = if file == "grid/grid_cells.wgsl" {
            compose(&format!("{header}\n{text}"))
        } else if file.starts_with("grid/") {
            // They build on the cell and slot functions.
            compose(&format!("{header}\n{cells}\n{text}"))
        } else if file.ends_with("interaction.wgsl")
            || file.ends_with("sph_density.wgsl")
            || file.starts_with("fluid/")
        {
            // And these on the neighbour walk (and wcsph's on its shared functions).
            let fluid = if file == "fluid/wcsph.wgsl" {
                String::new()
            } else {
                files
                    .iter()
                    .find(|(f, _, _)| f == "fluid/wcsph.wgsl")
                    .expect("wcsph's shared file")
                    .2
                    .clone()
            };
            compose(&format!(
                "{header}\n{support}\n{cells}\n{walk}\n{fluid}\n{text}"
            ))
        } else if file == "solve/implicit_euler.wgsl" || file == "solve/multigrid.wgsl" {
            // The solve's kernels and its multigrid call each other (wgsl::module composes
            // the two).
            let other = if file == "solve/multigrid.wgsl" {
                "solve/implicit_euler.wgsl"
            } else {
                "solve/multigrid.wgsl"
            };
            let other = &files.iter().find(|(f, _, _)| f == other).expect(other).2;
            compose(&format!("{header}\n{support}\n{text}\n{other}"))
        } else if file == "integrators/rk45.wgsl" {
            // Its stage functions and constants are generated after it.
            compose(&format!(
                "{header}\n{support}\n{text}\n{}",
                wgsl::rk45_functions()
            ))
        } else {
            compose(&format!("{header}\n{support}\n{text}"))
        };
        if let Err(e) = validate(file, &source) {
            failures.push(e);
        }
    }
    // Every file is one the generator knows, with the text it compiles in.
    for (file, _, text) in &files {
        if file.starts_with("render/") || file.starts_with("roofline/") {
            continue;
        }
        match FILES.iter().find(|f| f.path == file.as_str()) {
            None => failures.push(format!("shaders/{file} is not in wgsl::FILES")),
            Some(f) if f.source != text => failures.push(format!(
                "shaders/{file} differs from its text in wgsl::FILES"
            )),
            _ => {}
        }
    }
    for f in FILES {
        if !files.iter().any(|(file, _, _)| file == f.path) {
            failures.push(format!(
                "wgsl::FILES lists shaders/{} which does not exist",
                f.path
            ));
        }
    }
    // Every generated module the test scenes plan, per pass and fused.
    for (scene, pass, fixed) in planned_kernels() {
        if let Err(e) = validate(
            &format!("{} ({scene})", pass.entry_point()),
            &wgsl::module(pass, fixed),
        ) {
            failures.push(e);
        }
    }
    assert!(
        failures.is_empty(),
        "{} shader problem(s):\n{}",
        failures.len(),
        failures.join("\n\n")
    );
}

#[test]
fn broken_shader_is_reported() {
    let undefined_call = "
@compute @workgroup_size(WORKGROUP_SIZE)
fn broken(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = no_such_function(gid.x);
}
";
    let err = validate("broken_pass.wgsl", &compose(undefined_call))
        .expect_err("a call to an undefined function must not validate");
    assert!(err.contains("broken_pass.wgsl"), "{err}");
    assert!(err.contains("no_such_function"), "{err}");

    // Parses, but the validator rejects it: a uniform `array<f32>` (runtime-sized, stride 4)
    // breaks the uniform address space's rules.
    let bad_uniform = "
@group(0) @binding(3) var<uniform> values: array<f32>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn broken(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = values[gid.x];
}
";
    let err = validate("bad_uniform.wgsl", &compose(bad_uniform))
        .expect_err("a runtime-sized uniform must not validate");
    assert!(err.contains("bad_uniform.wgsl"), "{err}");

    // And a good one passes, so the helper does not reject everything.
    let good = "
@compute @workgroup_size(WORKGROUP_SIZE)
fn fine(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
}
";
    validate("good_pass.wgsl", &compose(good)).unwrap_or_else(|e| panic!("{e}"));
}

/// Scenes that between them plan every pass with every integrator.
fn scenes() -> Vec<(String, Scene)> {
    let mut out = Vec::new();
    for integrator in Integrator::ALL {
        let full = Scene::builder()
            .particle(ParticleInit::new(Vec3::new(0.0, 1.0, 0.0), 1.0))
            .particle(ParticleInit::new(Vec3::new(1.0, 1.0, 0.0), 2.0))
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .attractor(Attractor::new(Vec3::new(0.0, 10.0, 0.0), 1.0e6))
            .drag(0.1, Vec3::new(1.0, 0.0, 0.0))
            .spring(Spring::new(0, 1, 10.0, 0.5))
            .plane(Plane::new(Vec3::ZERO, Vec3::Y))
            .integrator(integrator)
            .build()
            .expect("full scene builds");
        out.push((format!("full {}", integrator.name()), full));
        let bare = Scene::builder()
            .particle(ParticleInit::new(Vec3::ZERO, 1.0))
            .integrator(integrator)
            .build()
            .expect("bare scene builds");
        out.push((format!("bare {}", integrator.name()), bare));
    }
    // What else a scene fixes: three planes (creases and corners), the contact at the time
    // of impact, a pinned particle.
    for integrator in Integrator::ALL {
        let planes = Scene::builder()
            .particle(ParticleInit::new(Vec3::new(0.5, 0.5, 0.5), 1.0))
            .particle(ParticleInit::new(Vec3::new(1.0, 1.0, 0.5), 1.0).pinned())
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .spring(Spring::new(0, 1, 10.0, 0.5))
            .plane(Plane::new(Vec3::ZERO, Vec3::Y))
            .plane(Plane::new(Vec3::ZERO, Vec3::X))
            .plane(Plane::new(Vec3::ZERO, Vec3::Z))
            .contact(motes::scene::Contact::ImpactTime)
            .integrator(integrator)
            .build()
            .expect("three-plane scene builds");
        out.push((format!("three planes {}", integrator.name()), planes));
    }
    // Past plan::SPLIT_PARTICLES the stage kernels with plane contact run as a free sweep,
    // the deferred list's arguments and the kernel over the deferred particles.
    let n = motes::layout::dispatch::SPLIT_PARTICLES as usize;
    for integrator in Integrator::ALL {
        for planes in [1, 3] {
            let mut b = Scene::builder()
                .particles((0..n).map(|i| ParticleInit::new(Vec3::new(i as f32, 1.0, 0.0), 1.0)))
                .gravity(Vec3::new(0.0, -9.81, 0.0))
                .drag(0.1, Vec3::ZERO)
                .spring(Spring::new(0, 1, 10.0, 0.5))
                .integrator(integrator);
            for normal in [Vec3::Y, Vec3::X, Vec3::Z].iter().take(planes) {
                b = b.plane(Plane::new(Vec3::ZERO, *normal));
            }
            let scene = b.build().expect("large scene with planes builds");
            out.push((
                format!("{n} particles, {planes} planes, {}", integrator.name()),
                scene,
            ));
        }
    }
    // Past plan::SMALL_SOLVE_PARTICLES the implicit solve runs as one kernel per CG step.
    let n = motes::layout::solve::SMALL_SOLVE_PARTICLES + 1;
    let large = Scene::builder()
        .particles((0..n).map(|i| ParticleInit::new(Vec3::new(i as f32, 0.0, 0.0), 1.0)))
        .spring(Spring::new(0, 1, 10.0, 0.5))
        .integrator(Integrator::ImplicitEuler)
        .build()
        .expect("large scene builds");
    out.push(("large implicit_euler".into(), large.clone()));
    // implicit_euler's block descent: its start, one sweep kernel per colour, its finish,
    // with and without a pinned particle, and on the large scene.
    for pinned in [false, true] {
        let mut first = ParticleInit::new(Vec3::new(0.0, 1.0, 0.0), 1.0);
        if pinned {
            first = first.pinned();
        }
        let mut scene = Scene::builder()
            .particle(first)
            .particle(ParticleInit::new(Vec3::new(1.0, 1.0, 0.0), 2.0))
            .particle(ParticleInit::new(Vec3::new(2.0, 1.0, 0.0), 2.0))
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .attractor(Attractor::new(Vec3::new(0.0, 10.0, 0.0), 1.0e6))
            .drag(0.1, Vec3::new(1.0, 0.0, 0.0))
            .spring(Spring::new(0, 1, 10.0, 0.5))
            .spring(Spring::new(1, 2, 10.0, 0.5))
            .plane(Plane::new(Vec3::ZERO, Vec3::Y))
            .integrator(Integrator::ImplicitEuler)
            .build()
            .expect("block descent scene builds");
        scene.solver.method = motes::scene::ImplicitSolver::BlockDescent;
        out.push((format!("block descent, pinned {pinned}"), scene));
    }
    let mut large_descent = large;
    large_descent.solver.method = motes::scene::ImplicitSolver::BlockDescent;
    out.push(("large block descent".into(), large_descent));
    // The multigrid preconditioner: W3 in one workgroup, and at 130 x 130 (past
    // SMALL_SOLVE_PARTICLES) as one kernel per CG step and multigrid stage.
    let w3 = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/hard/w3_cloth.toml"
    ))
    .unwrap();
    for (name, text) in [
        ("w3 multigrid", w3.clone()),
        (
            "w3 130 x 130 multigrid",
            w3.replace("nu = 64, nv = 64", "nu = 130, nv = 130"),
        ),
    ] {
        let scene = motes::scene::file::parse(&text, name).unwrap();
        assert!(
            !motes::plan::lower(&scene).plan.multigrid.is_empty(),
            "{name}"
        );
        out.push((name.into(), scene));
    }
    for (kind, interaction) in [
        (
            "soft_sphere",
            motes::scene::Interaction::soft_sphere(0.05, 100.0, 0.1),
        ),
        (
            "sph",
            motes::scene::Interaction::sph(0.05, 1000.0, 100.0, 0.1),
        ),
    ] {
        for integrator in Integrator::ALL {
            let scene = Scene::builder()
                .particle(ParticleInit::new(Vec3::new(0.0, 1.0, 0.0), 1.0))
                .particle(ParticleInit::new(Vec3::new(0.02, 1.0, 0.0), 1.0))
                .gravity(Vec3::new(0.0, -9.81, 0.0))
                .plane(Plane::new(Vec3::ZERO, Vec3::Y))
                .interaction(interaction)
                .integrator(integrator)
                .build()
                .expect("interaction scene builds");
            out.push((format!("{kind} {}", integrator.name()), scene));
        }
    }
    out
}

fn expected_space_ok(access: Access, space: AddressSpace) -> bool {
    match (access, space) {
        (Access::Uniform | Access::DynamicUniform, AddressSpace::Uniform) => true,
        (Access::Read, AddressSpace::Storage { access }) => {
            access.contains(StorageAccess::LOAD) && !access.contains(StorageAccess::STORE)
        }
        (Access::ReadWrite, AddressSpace::Storage { access }) => {
            access.contains(StorageAccess::STORE)
        }
        _ => false,
    }
}

/// Everything wrong with how `module` serves `pass`: a missing entry point, a binding the
/// entry point uses that the plan does not bind or the reverse (usage is naga's per-entry-point
/// global usage, which includes the functions it calls), or an address space or access mode
/// that disagrees with `pass.access`.
fn pass_mismatches(label: &str, module: &Module, info: &ModuleInfo, pass: Kernel) -> Vec<String> {
    let mut errors = Vec::new();
    let entry = pass.entry_point();
    let Some(index) = module.entry_points.iter().position(|ep| ep.name == entry) else {
        return vec![format!(
            "[{label}] {}.wgsl has no entry point {entry}",
            pass.name()
        )];
    };
    if module.entry_points[index].stage != ShaderStage::Compute {
        errors.push(format!("[{label}] {entry} is not a compute entry point"));
    }
    let ep_info = info.get_entry_point(index);

    let mut used: BTreeMap<u32, (String, AddressSpace)> = BTreeMap::new();
    for (handle, global) in module.global_variables.iter() {
        if ep_info[handle].is_empty() {
            continue;
        }
        let name = global.name.clone().unwrap_or_default();
        match global.binding {
            Some(ref b) if b.group == 0 => {
                used.insert(b.binding, (name, global.space));
            }
            Some(ref b) => errors.push(format!(
                "[{label}] {entry} uses {name} in group {} (only group 0 is bound)",
                b.group
            )),
            None => {}
        }
    }

    let expected: BTreeMap<u32, Buffer> =
        pass.buffers().iter().map(|b| (b.binding(), *b)).collect();
    let used_set: BTreeSet<u32> = used.keys().copied().collect();
    let expected_set: BTreeSet<u32> = expected.keys().copied().collect();
    if used_set != expected_set {
        let mut msg =
            format!("[{label}] {entry}: uses bindings {used_set:?}, plan binds {expected_set:?}");
        for b in used_set.difference(&expected_set) {
            let _ = write!(msg, "; uses unplanned @binding({b}) {}", used[b].0);
        }
        for b in expected_set.difference(&used_set) {
            let _ = write!(
                msg,
                "; plan binds {} (@binding({b})) but the entry point never uses it",
                expected[b].name()
            );
        }
        errors.push(msg);
    }
    for (binding, buffer) in &expected {
        let Some((name, space)) = used.get(binding) else {
            continue;
        };
        if name != buffer.name() {
            errors.push(format!(
                "[{label}] {entry}: @binding({binding}) is named {name}, Buffer::{buffer:?} is {}",
                buffer.name()
            ));
        }
        let access = pass.access(*buffer);
        if !expected_space_ok(access, *space) {
            errors.push(format!(
                "[{label}] {entry}: {} (@binding({binding})) is {space:?} in WGSL, plan says {access:?}",
                buffer.name()
            ));
        }
    }
    errors
}

#[test]
fn every_planned_entry_point_exists_with_its_bindings() {
    let mut integrators_seen = BTreeSet::new();
    let mut fused_seen = 0;
    let mut errors = Vec::new();
    for (scene_name, pass, fixed) in planned_kernels() {
        match pass {
            Kernel::Pass(Pass::Integrate(stage)) => {
                integrators_seen.insert(stage.integrator.name());
            }
            Kernel::Pass(Pass::Fused(_)) => fused_seen += 1,
            _ => {}
        }
        let (module, info) = module_of(pass, fixed);
        errors.extend(pass_mismatches(&scene_name, &module, &info, pass));
    }
    for integrator in Integrator::ALL {
        assert!(
            integrators_seen.contains(integrator.name()),
            "the test scenes never plan integrator {}",
            integrator.name()
        );
    }
    assert!(fused_seen > 10, "only {fused_seen} fused kernels planned");
    // Coverage the other way: every compute entry point written in a file (the solve's) is
    // planned by some scene, so none is dead code and none escaped the checks above.
    let planned: BTreeSet<String> = planned_kernels()
        .iter()
        .map(|(_, p, _)| p.entry_point())
        .collect();
    for f in FILES {
        let Ok(module) = naga::front::wgsl::parse_str(&compose(&format!(
            "{}\n{}",
            everything_declared(),
            f.source
        ))) else {
            continue;
        };
        for ep in &module.entry_points {
            if ep.stage == ShaderStage::Compute && !planned.contains(&ep.name) {
                errors.push(format!(
                    "{}: compute entry point {} is never planned by the test scenes",
                    f.path, ep.name
                ));
            }
        }
    }
    assert!(
        errors.is_empty(),
        "{} entry point/binding mismatch(es):\n{}",
        errors.len(),
        errors.join("\n")
    );
}

/// The binding check itself can fail: mutated generated modules are caught.
#[test]
fn broken_bindings_are_reported() {
    let euler = Pass::Integrate(Stage {
        integrator: Integrator::Euler,
        index: 0,
    });

    // forces declared read_write where the plan binds it read-only.
    let source = wgsl::module(Kernel::Pass(euler), Fixed::default());
    let rw_forces = source.replacen(
        "var<storage, read> forces",
        "var<storage, read_write> forces",
        1,
    );
    assert_ne!(rw_forces, source, "the mutation must apply");
    let (module, info) = validate("integrate.wgsl", &rw_forces).unwrap();
    let errors = pass_mismatches("mutated", &module, &info, Kernel::Pass(euler));
    assert!(
        errors
            .iter()
            .any(|e| e.contains("forces (@binding(2)) is Storage") && e.contains("plan says Read")),
        "{errors:?}"
    );

    // An entry point that reads particles although the plan does not bind them.
    let source = wgsl::module(Kernel::Pass(Pass::ClearForces), Fixed::default());
    let reads_particles = source
        .replacen(
            "forces[i] = vec4<f32>(cleared_force(), 0.0);",
            "forces[i] = vec4<f32>(cleared_force() + particles[i].velocity, 0.0);",
            1,
        )
        .replacen(
            "// ---- bindings",
            "@group(0) @binding(1) var<storage, read> particles: array<Particle>;\n// ---- bindings",
            1,
        );
    assert_ne!(reads_particles, source, "the mutation must apply");
    let (module, info) = validate("clear_forces.wgsl", &reads_particles).unwrap();
    let errors = pass_mismatches("mutated", &module, &info, Kernel::Pass(Pass::ClearForces));
    assert!(
        errors
            .iter()
            .any(|e| e.contains("uses unplanned @binding(1) particles")),
        "{errors:?}"
    );

    // A planned buffer the entry point never touches: midpoint stage 1 without `base`.
    let midpoint_1 = Pass::Integrate(Stage {
        integrator: Integrator::Midpoint,
        index: 1,
    });
    let source = wgsl::module(Kernel::Pass(midpoint_1), Fixed::default());
    let no_base = source.replacen(
        "    let b = base[i];\n    return StageOut(b.position + dt * v, b.velocity + dt * a);",
        "    return StageOut(x + dt * v, v + dt * a);",
        1,
    );
    assert_ne!(no_base, source, "the mutation must apply");
    let (module, info) = validate("integrate.wgsl", &no_base).unwrap();
    let errors = pass_mismatches("mutated", &module, &info, Kernel::Pass(midpoint_1));
    assert!(
        errors
            .iter()
            .any(|e| e.contains("plan binds base (@binding(7)) but the entry point never uses it")),
        "{errors:?}"
    );

    // A missing entry point.
    let (module, info) = module_of(Kernel::Pass(midpoint_1), Fixed::default());
    assert!(pass_mismatches("unmutated", &module, &info, Kernel::Pass(midpoint_1)).is_empty());
    let rk4_4 = Pass::Integrate(Stage {
        integrator: Integrator::Rk4,
        index: 4,
    });
    let errors = pass_mismatches("rk4 stage 4", &module, &info, Kernel::Pass(rk4_4));
    assert!(
        errors
            .iter()
            .any(|e| e.contains("has no entry point integrate_rk4_4")),
        "{errors:?}"
    );
    let (module, info) = module_of(Kernel::Pass(Pass::ClearForces), Fixed::default());
    let errors = pass_mismatches(
        "as check_finite",
        &module,
        &info,
        Kernel::Pass(Pass::CheckFinite),
    );
    assert!(
        errors
            .iter()
            .any(|e| e.contains("has no entry point check_finite")),
        "{errors:?}"
    );
}

/// The engine skips WGSL's zeroing of workgroup memory (`engine/gpu/build.rs`), which is sound
/// only while every kernel writes its workgroup memory before reading it. These are the
/// workgroup variables of every planned kernel, each written first by the code named beside
/// it; a new one fails here until its author has checked the same and listed it.
#[test]
fn workgroup_memory_is_written_before_it_is_read() {
    let known: BTreeSet<&str> = [
        "rk45_wide",         // rk45_control: every thread stores its strided sum, then the tree
        "rk45_idle",         // rk45_control: thread 0 stores it before workgroupUniformLoad
        "scan_totals",       // grid_scan: every thread stores its chunk total before the barrier
        "shared4",           // implicit solve partial_sum: every thread stores its value first
        "wide",              // implicit solve reduce_partials and small_pass: all 256 store first
        "group_sums",        // small_pass: groups g < count stored, only those read
        "done",              // converged_uniform: thread 0 stores it before workgroupUniformLoad
        "verdict_shared",    // cg_small_iterate: thread 0 stores it before workgroupUniformLoad
        "iterations_shared", // cg_small_iterate: thread 0 stores it before workgroupUniformLoad
    ]
    .into_iter()
    .collect();
    let mut seen = BTreeSet::new();
    for (scene_name, pass, fixed) in planned_kernels() {
        let (module, _) = module_of(pass, fixed);
        for (_, var) in module.global_variables.iter() {
            if var.space == AddressSpace::WorkGroup {
                let name = var.name.clone().unwrap_or_default();
                assert!(
                    known.contains(name.as_str()),
                    "[{scene_name}] {}: workgroup variable `{name}` is not in the list of those \
                     written before they are read (the engine does not zero workgroup memory)",
                    pass.entry_point()
                );
                seen.insert(name);
            }
        }
    }
    let unseen: Vec<_> = known.iter().filter(|k| !seen.contains(**k)).collect();
    assert!(unseen.is_empty(), "listed but never planned: {unseen:?}");
}

/// Every distinct module of a scene's kernels, both kernel modes.
fn modules_of(scene: &Scene) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for kernels in [Kernels::Fused, Kernels::PerPass] {
        let plan = lower(scene).plan.with_kernels(kernels);
        for k in motes::plan::kernel::distinct(&plan) {
            out.push((
                format!("{} {}", kernels.name(), k.entry_point()),
                wgsl::module(k, plan.fixed),
            ));
        }
    }
    out
}

/// What a one-plane scene never needs is not in its kernels: no crease or corner code, no
/// loop over the planes, no plane count; and a scene with no plane has no contact code at
/// all. Read from the generated WGSL of every integrator, both kernel modes, both contact
/// modes; a three-plane scene's kernels do carry the creases, so the test can fail.
#[test]
fn kernels_carry_only_the_contact_code_the_scene_needs() {
    let crease_code = [
        "crease",
        "corner",
        "RESOLVE_ROUNDS",
        "PLANE_COUNT",
        "contact_support",
        "settle_velocity",
        "plane_count",
        "planes[k]",
    ];
    let contact_code = [
        "plane_depth",
        "plane_touches",
        "plane_in_contact",
        "contact_force",
        "resolve_particle",
        "planes[",
        "var<storage, read> planes",
    ];
    let one_plane = |integrator, contact, normal: Vec3| {
        Scene::builder()
            .particle(ParticleInit::new(Vec3::new(0.0, 1.0, 0.0), 1.0))
            .particle(ParticleInit::new(Vec3::new(1.0, 1.0, 0.0), 2.0))
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .drag(0.1, Vec3::ZERO)
            .spring(Spring::new(0, 1, 10.0, 0.5))
            .plane(Plane::new(Vec3::ZERO, normal))
            .contact(contact)
            .integrator(integrator)
            .build()
            .expect("one-plane scene builds")
    };
    let mut errors = Vec::new();
    let mut planes_seen = 0;
    for integrator in Integrator::ALL {
        for contact in [
            motes::scene::Contact::AfterStep,
            motes::scene::Contact::ImpactTime,
        ] {
            let scene = one_plane(integrator, contact, Vec3::new(0.3, 1.0, -0.2).normalize());
            for (name, module) in modules_of(&scene) {
                // The module's own text, past the shared structs (`struct Params` names
                // plane_count, the field the engine fills for every scene).
                let own = &module[COMMON.len()..];
                planes_seen += own.contains("planes[0]") as usize;
                for word in crease_code {
                    if own.to_lowercase().contains(&word.to_lowercase()) {
                        errors.push(format!(
                            "one plane, {} {name}: has {word}",
                            integrator.name()
                        ));
                    }
                }
                let impact = format!(
                    "const IMPACT_TIME: bool = {};",
                    contact == motes::scene::Contact::ImpactTime
                );
                if own.contains("IMPACT_TIME") && !own.contains(&impact) {
                    errors.push(format!(
                        "one plane {name}: IMPACT_TIME is not the scene's ({impact})"
                    ));
                }
            }
        }
        let bare = Scene::builder()
            .particle(ParticleInit::new(Vec3::new(0.0, 1.0, 0.0), 1.0))
            .particle(ParticleInit::new(Vec3::new(1.0, 1.0, 0.0), 2.0))
            .gravity(Vec3::new(0.0, -9.81, 0.0))
            .spring(Spring::new(0, 1, 10.0, 0.5))
            .integrator(integrator)
            .build()
            .unwrap();
        for (name, module) in modules_of(&bare) {
            let own = &module[COMMON.len()..];
            for word in contact_code.iter().chain(&crease_code) {
                if own.contains(word) {
                    errors.push(format!(
                        "no plane, {} {name}: has {word}",
                        integrator.name()
                    ));
                }
            }
            // Nothing pinned: no test for it in the generated kernels (the solve's file tests
            // under a constant, false here).
            let tests = own.contains("inv_mass == 0.0") || own.contains("inv_mass != 0.0");
            if tests && !own.contains("const PINNED: bool = false;") {
                errors.push(format!(
                    "nothing pinned, {} {name}: tests for pinning",
                    integrator.name()
                ));
            }
        }
    }
    assert!(
        planes_seen > 20,
        "only {planes_seen} one-plane modules read the plane"
    );
    // Three planes: the crease code and the count are there.
    let three = scenes()
        .into_iter()
        .find(|(n, _)| n == "three planes symplectic_euler")
        .unwrap()
        .1;
    let modules = modules_of(&three);
    assert!(modules
        .iter()
        .any(|(_, m)| m.contains("const PLANE_COUNT: u32 = 3u;")
            && m.contains("fn onto_crease(")
            && m.contains("fn crease_contact_force(")));
    assert!(
        modules
            .iter()
            .any(|(_, m)| m.contains("inv_mass != 0.0") || m.contains("inv_mass == 0.0")),
        "a scene that pins a particle tests for it"
    );
    assert!(errors.is_empty(), "{}", errors.join("\n"));
}
