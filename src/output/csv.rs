//! CSV: one `id,x,y,z,vx,vy,vz` row per particle for the final state, or
//! `step,t,id,x,y,z,vx,vy,vz` rows for a trajectory. Floats are written in Rust's shortest
//! round-trip form, so reading a value back gives the same f32 bits.

use std::io::Write;
use std::path::Path;

use super::file::{write_error, AtomicFile, Sink};
use crate::error::Result;
use crate::layout::Particle;

pub const STATE_HEADER: &str = "id,x,y,z,vx,vy,vz";
pub const TRAJECTORY_HEADER: &str = "step,t,id,x,y,z,vx,vy,vz";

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

/// The CSV [`Sink`]: the state rows of its one frame, or a trajectory's rows frame by frame.
pub struct CsvSink {
    file: AtomicFile,
    trajectory: bool,
    frames: u64,
}

impl CsvSink {
    pub fn create(path: &Path, trajectory: bool) -> Result<CsvSink> {
        let mut file = AtomicFile::create(path)?;
        if trajectory {
            writeln!(file.writer(), "{TRAJECTORY_HEADER}").map_err(write_error(path))?;
        }
        Ok(CsvSink {
            file,
            trajectory,
            frames: 0,
        })
    }
}

impl Sink for CsvSink {
    fn frame(&mut self, step: u64, t: f64, particles: &[Particle]) -> Result<()> {
        let path = self.file.target().to_path_buf();
        let w = self.file.writer();
        if self.trajectory {
            write_trajectory_rows(w, step, t, particles)
        } else {
            debug_assert_eq!(self.frames, 0, "a CSV state holds one frame");
            write_state(w, particles)
        }
        .map_err(write_error(&path))?;
        self.frames += 1;
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<()> {
        self.file.commit()
    }
}
