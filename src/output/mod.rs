//! Particle state on disk, chosen by the extension of `--out`:
//!
//! | extension | holds | read by |
//! |---|---|---|
//! | `.csv` | the final state, or with `--every` the trajectory, as text rows ([`csv`]) | anything |
//! | `.npy` | the final state, one NumPy structured array ([`npy`]) | `numpy.load` |
//! | `.npz` | the trajectory: positions and velocities as (frames, N, 3) arrays, `step`, `t`, `id`, `mass` ([`npz`]) | `numpy.load` |
//! | `.vtp` | the final state, VTK XML PolyData ([`vtk`]) | ParaView, VTK, PyVista |
//! | `.pvd` | the trajectory, a ParaView collection of one `.vtp` a frame ([`vtk`]) | ParaView |
//! | `.ply` | the final state, binary little-endian PLY ([`ply`]) | Blender, Houdini, meshio |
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
pub mod npy;
pub mod npz;
pub mod ply;
pub mod vtk;

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::layout::Particle;

pub use csv::{write_state, write_trajectory_rows, STATE_HEADER, TRAJECTORY_HEADER};
pub use npy::{npy_header, write_npy_state, NPY_DESCR};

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

/// Where the frames of a run go: [`Sink::frame`] once per sample, in order, then
/// [`Sink::finish`], which completes the file and renames it onto its target. Dropped
/// unfinished (an error, a panic), a sink leaves the target as it was.
pub trait Sink {
    /// The state after `step` steps, at `t` seconds.
    fn frame(&mut self, step: u64, t: f64, particles: &[Particle]) -> Result<()>;
    /// Completes the file: flushed and renamed onto the target.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// A sink for `path` in `format` that will be given `frames` frames of `particles` particles,
/// as a trajectory (`--every`: CSV then writes `step,t,...` rows, even of one frame) or as
/// the final state. A state format takes exactly one frame and no trajectory.
pub fn create(
    path: &Path,
    format: Format,
    particles: usize,
    frames: u64,
    trajectory: bool,
) -> Result<Box<dyn Sink>> {
    if (trajectory || frames != 1) && !format.trajectory() {
        return Err(not_a_trajectory(path));
    }
    Ok(match format {
        Format::Csv => Box::new(csv::CsvSink::create(path, trajectory)?),
        Format::Npy => Box::new(StateSink::create(path, npy::write_npy_state)?),
        Format::Npz => Box::new(npz::NpzSink::create(path, particles, frames)?),
        Format::Vtp => Box::new(StateSink::create(path, vtk::write_vtp)?),
        Format::Pvd => Box::new(vtk::PvdSink::create(path)?),
        Format::Ply => Box::new(StateSink::create(path, ply::write_ply_state)?),
    })
}

/// How a state format writes its one frame.
type WriteState = fn(&mut BufWriter<std::fs::File>, &[Particle]) -> std::io::Result<()>;

/// The [`Sink`] of a format that holds the final state alone (`.npy`, `.vtp`, `.ply`): its
/// one frame by `write`, into a temporary file renamed at [`Sink::finish`].
pub struct StateSink {
    file: AtomicFile,
    write: WriteState,
}

impl StateSink {
    pub fn create(path: &Path, write: WriteState) -> Result<StateSink> {
        Ok(StateSink {
            file: AtomicFile::create(path)?,
            write,
        })
    }
}

impl Sink for StateSink {
    fn frame(&mut self, _step: u64, _t: f64, particles: &[Particle]) -> Result<()> {
        let path = self.file.target().to_path_buf();
        (self.write)(self.file.writer(), particles).map_err(write_error(&path))
    }
    fn finish(self: Box<Self>) -> Result<()> {
        self.file.commit()
    }
}

/// The frames a run of `steps` steps samples: the initial state and one every `every` steps
/// and at the end (as [`crate::engine`]'s `record` calls back), or the final state alone.
pub fn frame_count(steps: u64, every: Option<u64>) -> u64 {
    match every {
        Some(k) if k > 0 => 1 + steps.div_ceil(k),
        _ => 1,
    }
}

/// Each particle's bytes by `record(buf, id, particle)`, written 4,096 particles at a time
/// (one write per chunk, not one per value).
pub(crate) fn write_records(
    w: &mut impl std::io::Write,
    particles: &[Particle],
    mut record: impl FnMut(&mut Vec<u8>, u32, &Particle),
) -> std::io::Result<()> {
    const CHUNK: usize = 4096;
    let mut buf = Vec::with_capacity(CHUNK * 32);
    for (c, chunk) in particles.chunks(CHUNK).enumerate() {
        buf.clear();
        for (k, p) in chunk.iter().enumerate() {
            record(&mut buf, (c * CHUNK + k) as u32, p);
        }
        w.write_all(&buf)?;
    }
    Ok(())
}

/// The error of an I/O failure writing `path`.
pub(crate) fn write_error(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::Write {
        path: path.to_path_buf(),
        reason: e,
    }
}

/// A file written under a temporary name beside its target (`.NAME.partial-PID`) and renamed
/// onto the target by [`AtomicFile::commit`]; dropped uncommitted (an error, a panic), the
/// temporary file is removed and the target is untouched.
pub struct AtomicFile {
    target: PathBuf,
    temp: PathBuf,
    writer: Option<BufWriter<std::fs::File>>,
}

impl AtomicFile {
    pub fn create(target: &Path) -> Result<AtomicFile> {
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let temp = target.with_file_name(format!(".{name}.partial-{}", std::process::id()));
        let file = std::fs::File::create(&temp).map_err(write_error(target))?;
        Ok(AtomicFile {
            target: target.to_path_buf(),
            temp,
            writer: Some(BufWriter::with_capacity(1 << 20, file)),
        })
    }
    /// The temporary file's path (where the bytes go until the commit).
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }
    pub fn target(&self) -> &Path {
        &self.target
    }
    pub fn writer(&mut self) -> &mut BufWriter<std::fs::File> {
        self.writer
            .as_mut()
            .expect("an uncommitted file has its writer")
    }
    /// Flushes and renames the file onto its target.
    pub fn commit(mut self) -> Result<()> {
        let target = self.target.clone();
        let io = write_error(&target);
        let w = self.writer.take().expect("committed once");
        let file = w.into_inner().map_err(|e| io(e.into_error()))?;
        drop(file);
        std::fs::rename(&self.temp, &self.target).map_err(|e| {
            let _ = std::fs::remove_file(&self.temp);
            io(e)
        })
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.writer.take().is_some() {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}
