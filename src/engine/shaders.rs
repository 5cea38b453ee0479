//! The WGSL sources: one file per pass under `shaders/`, each composed with
//! `shaders/common.wgsl` (the shared structs and the `params` binding) before compiling.

use crate::plan::Pass;

pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

/// Every pass file, by stem (= `Pass::name`).
pub const PASSES: &[(&str, &str)] = &[
    (
        "clear_forces",
        include_str!("../../shaders/terms/clear_forces.wgsl"),
    ),
    (
        "accumulate_gravity",
        include_str!("../../shaders/terms/accumulate_gravity.wgsl"),
    ),
    (
        "accumulate_attractors",
        include_str!("../../shaders/terms/accumulate_attractors.wgsl"),
    ),
    (
        "accumulate_drag",
        include_str!("../../shaders/terms/accumulate_drag.wgsl"),
    ),
    (
        "accumulate_springs",
        include_str!("../../shaders/terms/accumulate_springs.wgsl"),
    ),
    (
        "apply_plane_contact",
        include_str!("../../shaders/terms/apply_plane_contact.wgsl"),
    ),
    (
        "integrate",
        include_str!("../../shaders/integrators/integrate.wgsl"),
    ),
    (
        "resolve_plane_collisions",
        include_str!("../../shaders/collide/resolve_plane_collisions.wgsl"),
    ),
    (
        "check_finite",
        include_str!("../../shaders/check_finite.wgsl"),
    ),
    (
        "implicit_euler",
        include_str!("../../shaders/solve/implicit_euler.wgsl"),
    ),
];

/// `common.wgsl` followed by the named pass file.
pub fn compose_named(stem: &str) -> Option<String> {
    PASSES
        .iter()
        .find(|(name, _)| *name == stem)
        .map(|(_, src)| format!("{COMMON}\n{src}"))
}

/// The composed module of a pass (the file its entry point lives in).
pub fn compose(pass: Pass) -> String {
    compose_named(pass.shader()).expect("every pass has a shader file")
}
