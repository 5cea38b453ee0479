//! The one validated description of a simulation: particles, springs, force fields and
//! colliders. A `Scene` comes from a TOML file ([`file`](mod@file)) or from Rust code through
//! [`SceneBuilder`]; both paths end in [`SceneBuilder::build`], which is the only validator.
//! A field that is `None` or empty is an effect the scene does not have, and the [`Plan`]
//! schedules no work for it.
//!
//! [`Plan`]: crate::plan::Plan

pub mod builder;
mod checks;
pub mod file;
pub mod model;
pub mod stability;

pub use builder::SceneBuilder;
pub(crate) use checks::{check_finite3, check_non_negative, check_positive};
pub use model::*;
