//! Writing one file safely: under a temporary name renamed onto its target when complete
//! ([`AtomicFile`]), by a [`Sink`] that takes a run's frames one at a time, with the records
//! written a chunk at a time. Every format of `output` writes through these.

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::layout::Particle;

/// One sample of a run, as a [`Sink`] takes it.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    /// Steps done.
    pub step: u64,
    /// Seconds simulated.
    pub t: f64,
    pub particles: &'a [Particle],
    /// Each particle's `[density (kg/m^3), pressure (Pa)]` in a fluid scene (`sph`, `wcsph`:
    /// [`crate::Engine::fluid`]), `None` in any other.
    pub fluid: Option<&'a [[f32; 2]]>,
}

/// Where the frames of a run go: [`Sink::frame`] once per sample, in order, then
/// [`Sink::finish`], which completes the file and renames it onto its target. Dropped
/// unfinished (an error, a panic), a sink leaves the target as it was.
///
/// A sink made for a fluid scene (`output::create`'s `fluid`) writes each particle's density
/// and pressure too, and takes only frames that carry them; any other sink takes only frames
/// that carry none, and writes what it always has.
pub trait Sink {
    /// The state after `frame.step` steps, at `frame.t` seconds.
    fn frame(&mut self, frame: Frame<'_>) -> Result<()>;
    /// Completes the file: flushed and renamed onto the target.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// The error of a frame whose fluid data does not fit the sink: `fluid` is whether the sink
/// was made for a fluid scene.
pub(crate) fn check_fluid(path: &Path, fluid: bool, frame: &Frame<'_>) -> Result<()> {
    let problem = match frame.fluid {
        Some(_) if !fluid => "density and pressure for a sink made without them".to_string(),
        None if fluid => "no density and pressure for a fluid scene's sink".to_string(),
        Some(d) if d.len() != frame.particles.len() => format!(
            "density and pressure of {} particles for a frame of {}",
            d.len(),
            frame.particles.len()
        ),
        _ => return Ok(()),
    };
    Err(Error::Write {
        path: path.to_path_buf(),
        reason: std::io::Error::other(format!("frame at step {}: {problem}", frame.step)),
    })
}

/// How a state format writes its one frame: the particles, and in a fluid scene each one's
/// `[density, pressure]`.
type WriteState =
    fn(&mut BufWriter<std::fs::File>, &[Particle], Option<&[[f32; 2]]>) -> std::io::Result<()>;

/// The [`Sink`] of a format that holds the final state alone (`.npy`, `.vtp`, `.ply`): its
/// one frame by `write`, into a temporary file renamed at [`Sink::finish`].
pub struct StateSink {
    file: AtomicFile,
    write: WriteState,
    fluid: bool,
}

impl StateSink {
    /// `fluid`: whether the frame will carry density and pressure (a fluid scene).
    pub fn create(path: &Path, write: WriteState, fluid: bool) -> Result<StateSink> {
        Ok(StateSink {
            file: AtomicFile::create(path)?,
            write,
            fluid,
        })
    }
}

impl Sink for StateSink {
    fn frame(&mut self, frame: Frame<'_>) -> Result<()> {
        let path = self.file.target().to_path_buf();
        check_fluid(&path, self.fluid, &frame)?;
        (self.write)(self.file.writer(), frame.particles, frame.fluid).map_err(write_error(&path))
    }
    fn finish(self: Box<Self>) -> Result<()> {
        self.file.commit()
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
