//! Particle state on disk: CSV (state or trajectory) and NumPy `.npy` (the final state),
//! chosen by the extension of `--out`, each written through a buffered writer into a
//! temporary file beside the target that is renamed onto it only when complete
//! ([`AtomicFile`]): an interrupted or failed run never leaves a truncated file under the
//! final name. CSV floats are written in Rust's shortest round-trip form, so reading a value
//! back gives the same f32 bits; `.npy` holds the bits themselves.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::layout::Particle;

pub const STATE_HEADER: &str = "id,x,y,z,vx,vy,vz";
pub const TRAJECTORY_HEADER: &str = "step,t,id,x,y,z,vx,vy,vz";

/// What `--out` writes, from its extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `.csv`: the final state, or with `--every` the trajectory, as text rows.
    Csv,
    /// `.npy`: the final state as one NumPy structured array ([`NPY_DESCR`]).
    Npy,
}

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
            _ => Err(Error::Option {
                option: "--out".into(),
                value: path.display().to_string(),
                allowed: "a file ending in .csv (the final state, or the trajectory with --every) or .npy (the final state, for numpy.load)".into(),
            }),
        }
    }
    /// Whether it holds a trajectory (`--every`).
    pub fn trajectory(self) -> bool {
        matches!(self, Format::Csv)
    }
}

/// One `id,x,y,z,vx,vy,vz` row per particle.
pub fn write_state(w: &mut impl Write, particles: &[Particle]) -> std::io::Result<()> {
    writeln!(w, "{STATE_HEADER}")?;
    for (id, p) in particles.iter().enumerate() {
        let [x, y, z] = p.position;
        let [vx, vy, vz] = p.velocity;
        writeln!(w, "{id},{x},{y},{z},{vx},{vy},{vz}")?;
    }
    Ok(())
}

/// Rows of one trajectory sample, `step,t,id,...` (the header is written once by the caller).
pub fn write_trajectory_rows(
    w: &mut impl Write,
    step: u64,
    t: f64,
    particles: &[Particle],
) -> std::io::Result<()> {
    for (id, p) in particles.iter().enumerate() {
        let [x, y, z] = p.position;
        let [vx, vy, vz] = p.velocity;
        writeln!(w, "{step},{t},{id},{x},{y},{z},{vx},{vy},{vz}")?;
    }
    Ok(())
}

/// The `.npy` state's record: the particle's id, position, velocity and mass, little-endian,
/// 32 bytes a record (numpy's dtype string).
pub const NPY_DESCR: &str = "[('id', '<u4'), ('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('vx', '<f4'), ('vy', '<f4'), ('vz', '<f4'), ('mass', '<f4')]";

/// The `.npy` header (format 1.0) of a one-dimensional array of `n` records of `descr`: the
/// magic, the version, the header's length, and the dict padded with spaces so that the data
/// starts at a multiple of 64 bytes, as numpy writes it.
pub fn npy_header(descr: &str, shape: &[usize]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut dict = format!("{{'descr': {descr}, 'fortran_order': False, 'shape': {shape}, }}");
    let unpadded = 10 + dict.len() + 1;
    dict.push_str(&" ".repeat(unpadded.next_multiple_of(64) - unpadded));
    dict.push('\n');
    let mut out = Vec::with_capacity(10 + dict.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// The final state as `.npy`: a structured array of [`NPY_DESCR`] records, one per particle
/// (`numpy.load(path)["x"]` and so on).
pub fn write_npy_state(w: &mut impl Write, particles: &[Particle]) -> std::io::Result<()> {
    w.write_all(&npy_header(NPY_DESCR, &[particles.len()]))?;
    // Records in chunks: one write per 4,096 particles, not eight per particle.
    let mut buf = Vec::with_capacity(4096 * 32);
    for (chunk_start, chunk) in particles.chunks(4096).enumerate() {
        buf.clear();
        for (k, p) in chunk.iter().enumerate() {
            let id = (chunk_start * 4096 + k) as u32;
            buf.extend_from_slice(&id.to_le_bytes());
            for v in p.position.iter().chain(&p.velocity).chain([&p.mass]) {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        w.write_all(&buf)?;
    }
    Ok(())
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
        let file = std::fs::File::create(&temp).map_err(|e| Error::Write {
            path: target.to_path_buf(),
            reason: e,
        })?;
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
        let io = |e| Error::Write {
            path: self.target.clone(),
            reason: e,
        };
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
