//! The buffers each kernel of a split pass binds, written once. The GPU runs the neighbour
//! grid's build (`BuildGrid`), `implicit_euler`'s solve (`SolveImplicit`, `SolveNewton`) and
//! block descent (`SolveDescent`) as several kernels each (`plan::Kernel`); a kernel's row
//! here, by its entry point, is what the GPU binds for it, and its pass binds the union of
//! its kernels' rows ([`union`]), which is what the plan allocates and `motes plan` lists.

use super::buffer::Buffer;
use Buffer::*;

/// One kernel's entry point and the buffers it binds.
#[derive(Clone, Copy, Debug)]
pub struct Bindings {
    pub entry: &'static str,
    pub buffers: &'static [Buffer],
}

const fn row(entry: &'static str, buffers: &'static [Buffer]) -> Bindings {
    Bindings { entry, buffers }
}

/// `shaders/grid/build_grid.wgsl`'s kernels, in the order they run.
pub const GRID: [Bindings; 5] = [
    row("grid_clear", &[Interaction, GridCursor]),
    row(
        "grid_count",
        &[Params, Particles, Interaction, GridCells, GridCursor],
    ),
    row("grid_scan", &[Params, Interaction, GridStarts, GridCursor]),
    row(
        "grid_scatter",
        &[
            Params,
            Interaction,
            GridCells,
            GridStarts,
            GridIds,
            GridCursor,
        ],
    ),
    row("grid_sort", &[Interaction, GridStarts, GridIds]),
];

/// What a CG scalar kernel binds (`cg_start`, `cg_alpha`, `cg_beta`).
const CG_SCALARS: &[Buffer] = &[Params, Partials, Solve, CgArgs];
/// What `cg_apply` and `cg_replace` bind (both apply A to a vector).
const CG_APPLY: &[Buffer] = &[
    Params,
    Particles,
    SpringOffsets,
    SpringEntries,
    Cg,
    Partials,
    Solve,
];

/// `shaders/solve/implicit_euler.wgsl`'s kernels: the two right-hand sides (a solve runs
/// one), then CG's. The multigrid's functions are in every solve kernel's module, so those
/// that can call them bind its buffers with or without it (a scene without multigrid gets
/// them at their least).
pub const SOLVE: [Bindings; 18] = [
    row(
        "implicit_rhs",
        &[
            Params,
            Particles,
            Forces,
            SpringOffsets,
            SpringEntries,
            Cg,
            Partials,
        ],
    ),
    row(
        "newton_rhs",
        &[
            Params,
            Particles,
            Forces,
            SpringOffsets,
            SpringEntries,
            Base,
            Cg,
            Partials,
        ],
    ),
    row("cg_start", CG_SCALARS),
    row("cg_alpha", CG_SCALARS),
    row("cg_beta", CG_SCALARS),
    row("cg_apply", CG_APPLY),
    row("cg_replace", CG_APPLY),
    row(
        "cg_small_start",
        &[
            Params,
            Particles,
            SpringOffsets,
            SpringEntries,
            Cg,
            Partials,
            Solve,
            MgIndex,
            Mg,
        ],
    ),
    row(
        "cg_small_iterate",
        &[
            Params,
            Particles,
            SpringOffsets,
            SpringEntries,
            Cg,
            Solve,
            MgIndex,
            Mg,
        ],
    ),
    row("cg_update", &[Params, Cg, Partials, Solve]),
    row("cg_direction", &[Params, Cg, Solve, MgIndex, Mg]),
    row("cg_cold", &[Params, Cg, Solve]),
    row(
        "mg_build",
        &[Params, Particles, SpringOffsets, SpringEntries, MgIndex, Mg],
    ),
    row("mg_coarse", &[Cg, Solve, MgIndex, Mg]),
    row(
        "mg_post",
        &[Params, Particles, Cg, Partials, Solve, MgIndex, Mg],
    ),
    row("cg_first", &[Params, Partials, Solve]),
    row("cg_finish", &[Status, StepIndex, Solve, Halt]),
    // The halt word's gate (`shaders/gate.wgsl`), between a solve and the passes after it.
    row("gate", &[Status, Halt]),
];

/// Block descent's kernels (`shaders/solve/descent_*.wgsl`). The first guess, a zero
/// displacement, reads no particle.
pub const DESCENT: [Bindings; 3] = [
    row("descent_start", &[Params, Cg]),
    row(
        "descent_sweep",
        &[
            Params,
            Particles,
            Forces,
            SpringOffsets,
            SpringEntries,
            Cg,
            Colours,
        ],
    ),
    row("descent_finish", &[Params, Particles, Cg]),
];

/// The row of a split kernel's entry point.
pub fn of(entry: &str) -> &'static [Buffer] {
    GRID.iter()
        .chain(&SOLVE)
        .chain(&DESCENT)
        .find(|b| b.entry == entry)
        .unwrap_or_else(|| panic!("{entry} is no split kernel"))
        .buffers
}

/// Every buffer of `rows` but those of the entry points `except`, in binding order.
pub fn union(rows: &[Bindings], except: &[&str]) -> Vec<Buffer> {
    let mut out: Vec<Buffer> = rows
        .iter()
        .filter(|r| !except.contains(&r.entry))
        .flat_map(|r| r.buffers.iter().copied())
        .collect();
    out.sort();
    out.dedup();
    out
}
