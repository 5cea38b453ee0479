//! The library's one error type. Every message says what was wrong, where (file, key,
//! particle id) and what would fix it; user input never panics.

use std::path::PathBuf;

/// Result alias used across motes.
pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The scene file could not be read.
    #[error("cannot read scene file {path}: {reason}")]
    Read {
        path: PathBuf,
        reason: std::io::Error,
    },
    /// TOML syntax, an unknown key or a value of the wrong type, with its position.
    #[error("{path}:{line}:{column}: {message}")]
    Syntax {
        path: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// A value outside its allowed range.
    #[error("invalid scene: `{key}` = {value}: {allowed}")]
    Invalid {
        key: String,
        value: String,
        allowed: String,
    },
    /// A simulation produced NaN or infinity.
    #[error(
        "simulation went non-finite at step {step}: particle {particle} has position {position:?}, velocity {velocity:?} (try a smaller dt, a stabler integrator, or more drag)"
    )]
    NonFinite {
        step: u64,
        particle: u32,
        position: [f32; 3],
        velocity: [f32; 3],
    },
    /// `implicit_euler`'s conjugate-gradient solve did not reach its tolerance.
    #[error(
        "the implicit solve at step {step} did not converge: relative residual {residual:.3e} after {iterations} iterations, above both the tolerance {tolerance:e} and the accept bound {bound:.3e} (try implicit_solver = \"block_descent\", raise simulation.cg_max_iterations, or use a smaller dt or substeps)"
    )]
    Solve {
        step: u64,
        iterations: u32,
        residual: f64,
        tolerance: f32,
        /// The accept bound (relative residual) the solve was judged by.
        bound: f64,
    },
    /// No usable GPU adapter.
    #[error("no GPU adapter found ({0}); on headless Linux install the Mesa Vulkan driver (Debian/Ubuntu: `apt-get install mesa-vulkan-drivers`), or use `--backend cpu`")]
    NoAdapter(String),
    /// The scene needs more than the device allows.
    #[error("scene too large for the GPU `{adapter}`: {what} needs {needed} but the device allows at most {limit}; reduce the particle or spring count, or use `--backend cpu`")]
    DeviceLimit {
        adapter: String,
        what: String,
        needed: u64,
        limit: u64,
    },
    /// A wgpu failure (validation, device lost, mapping).
    #[error("GPU error: {0}")]
    Gpu(String),
    /// Writing output failed.
    #[error("cannot write {path}: {reason}")]
    Write {
        path: PathBuf,
        reason: std::io::Error,
    },
    /// An image could not be encoded or decoded.
    #[error("image error for {path}: {message}")]
    Image { path: PathBuf, message: String },
    /// A command-line option outside its range.
    #[error("invalid option `{option}` = {value}: {allowed}")]
    Option {
        option: String,
        value: String,
        allowed: String,
    },
}

impl Error {
    pub(crate) fn invalid(
        key: impl Into<String>,
        value: impl std::fmt::Display,
        allowed: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            key: key.into(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }
}
