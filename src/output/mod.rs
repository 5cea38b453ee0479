//! Particle state on disk, chosen by the extension of `--out`:
//!
//! | extension | holds | read by |
//! |---|---|---|
//! | `.csv` | the final state, or with `--every` the trajectory, as text rows ([`csv`]) | anything |
//! | `.npy` | the final state, one NumPy structured array ([`npy`]) | `numpy.load` |
//! | `.npz` | the trajectory: positions and velocities as (frames, N, 3) arrays, `step`, `t`, `id`, `mass`, and a fluid's `density` and `pressure` as (frames, N) ([`npz`]) | `numpy.load` |
//! | `.vtp` | the final state, VTK XML PolyData ([`vtk`]) | ParaView, VTK, PyVista |
//! | `.pvd` | the trajectory, a ParaView collection of one `.vtp` a frame ([`vtk`]) | ParaView |
//! | `.ply` | the final state, binary little-endian PLY ([`ply`]) | Blender, Houdini, meshio |
//!
//! A fluid scene (`[interaction]` of `kind = "sph"` or `"wcsph"`) adds each particle's
//! density (kg/m^3) and pressure (Pa) to every format: the CSV columns `density,pressure`
//! after the velocity, the `.npy` fields and the `.npz` arrays `density` and `pressure`, and
//! the `.vtp` point data and `.ply` vertex properties of those names (the frame's
//! [`Frame::fluid`], from [`crate::Engine::fluid`]). Any other scene's files are as they
//! were, with neither.
//!
//! Each is written by a [`Sink`] that takes the frames one at a time and holds none of them:
//! a trajectory streams to disk. Every file goes through a buffered writer into a temporary
//! file beside its target that is renamed onto it only when complete ([`AtomicFile`]), so an
//! interrupted or failed run never leaves a truncated file under the final name.
//!
//! No crate writes these formats here: each is a header and the raw little-endian records,
//! and the one checksum (the zip's CRC-32 in `.npz`) comes from `crc32fast`, which `png`
//! already brings. docs/commands.md says why not the `zip`, `vtkio` or `ply-rs` crates.

pub mod csv;
pub mod file;
pub mod npy;
pub mod npz;
pub mod ply;
pub mod vtk;

use std::path::Path;

use crate::error::{Error, Result};

pub use csv::{write_state, write_trajectory_rows, FLUID_COLUMNS, STATE_HEADER, TRAJECTORY_HEADER};
pub use file::{AtomicFile, Frame, Sink, StateSink};
pub use npy::{npy_header, write_npy_state, NPY_DESCR, NPY_FLUID_DESCR};

/// What `--out` writes, from its extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `.csv`: the final state, or with `--every` the trajectory, as text rows.
    Csv,
    /// `.npy`: the final state as one NumPy structured array ([`NPY_DESCR`]).
    Npy,
    /// `.npz`: the trajectory (with `--every`; the final state alone without) as NumPy
    /// arrays in a zip.
    Npz,
    /// `.vtp`: the final state as VTK XML PolyData.
    Vtp,
    /// `.pvd`: the trajectory as a ParaView collection of `.vtp` files.
    Pvd,
    /// `.ply`: the final state as binary little-endian PLY.
    Ply,
}

/// What an `--out` of an unknown extension is told.
const ALLOWED: &str = "a file ending in .csv (the final state, or the trajectory with --every), \
     .npy (the final state, for numpy.load), .npz (the trajectory, for numpy.load), \
     .vtp (the final state, for ParaView), .pvd (the trajectory, for ParaView) \
     or .ply (the final state, for Blender and Houdini)";

impl Format {
    /// The format of `path` by its extension (case-insensitive).
    pub fn of(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("csv") => Ok(Format::Csv),
            Some("npy") => Ok(Format::Npy),
            Some("npz") => Ok(Format::Npz),
            Some("vtp") => Ok(Format::Vtp),
            Some("pvd") => Ok(Format::Pvd),
            Some("ply") => Ok(Format::Ply),
            _ => Err(Error::Option {
                option: "--out".into(),
                value: path.display().to_string(),
                allowed: ALLOWED.into(),
            }),
        }
    }
    /// Whether it holds a trajectory (`--every`).
    pub fn trajectory(self) -> bool {
        matches!(self, Format::Csv | Format::Npz | Format::Pvd)
    }
    /// The extension, for messages.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Csv => "csv",
            Format::Npy => "npy",
            Format::Npz => "npz",
            Format::Vtp => "vtp",
            Format::Pvd => "pvd",
            Format::Ply => "ply",
        }
    }
}

/// The error for `--every` with a format that holds one state.
pub fn not_a_trajectory(path: &Path) -> Error {
    Error::Option {
        option: "--out".into(),
        value: path.display().to_string(),
        allowed: "a trajectory (--every) goes to a .csv, .npz or .pvd file; \
                  .npy, .vtp and .ply hold the final state"
            .into(),
    }
}

/// A sink for `path` in `format` that will be given `frames` frames of `particles` particles,
/// as a trajectory (`--every`: CSV then writes `step,t,...` rows, even of one frame) or as
/// the final state. A state format takes exactly one frame and no trajectory. With `fluid`
/// (a scene of `sph` or `wcsph`) every frame carries each particle's density
/// and pressure, and the file holds them; without, no frame may.
pub fn create(
    path: &Path,
    format: Format,
    particles: usize,
    frames: u64,
    trajectory: bool,
    fluid: bool,
) -> Result<Box<dyn Sink>> {
    if (trajectory || frames != 1) && !format.trajectory() {
        return Err(not_a_trajectory(path));
    }
    Ok(match format {
        Format::Csv => Box::new(csv::CsvSink::create(path, trajectory, fluid)?),
        Format::Npy => Box::new(StateSink::create(path, npy::write_npy_state, fluid)?),
        Format::Npz => Box::new(npz::NpzSink::create(path, particles, frames, fluid)?),
        Format::Vtp => Box::new(StateSink::create(path, vtk::write_vtp, fluid)?),
        Format::Pvd => Box::new(vtk::PvdSink::create(path, fluid)?),
        Format::Ply => Box::new(StateSink::create(path, ply::write_ply_state, fluid)?),
    })
}

/// The frames a run of `steps` steps samples: the initial state and one every `every` steps
/// and at the end (as [`crate::engine`]'s `record` calls back), or the final state alone.
pub fn frame_count(steps: u64, every: Option<u64>) -> u64 {
    match every {
        Some(k) if k > 0 => 1 + steps.div_ceil(k),
        _ => 1,
    }
}
