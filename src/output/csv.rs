//! CSV: one `id,x,y,z,vx,vy,vz` row per particle for the final state, or
//! `step,t,id,x,y,z,vx,vy,vz` rows for a trajectory. A fluid scene (`[interaction]` of
//! `kind = "sph"` or `"wcsph"`) has two more columns after the velocity, `density` (kg/m^3)
//! and `pressure` (Pa): `id,x,y,z,vx,vy,vz,density,pressure` and
//! `step,t,id,x,y,z,vx,vy,vz,density,pressure`. Floats are written in Rust's shortest
//! round-trip form, so reading a value back gives the same f32 bits.

use std::io::Write;
use std::path::Path;

use super::file::{check_fluid, write_error, AtomicFile, Frame, Sink};
use crate::error::Result;
use crate::layout::Particle;

pub const STATE_HEADER: &str = "id,x,y,z,vx,vy,vz";
pub const TRAJECTORY_HEADER: &str = "step,t,id,x,y,z,vx,vy,vz";
/// The columns a fluid scene's rows add after the velocity.
pub const FLUID_COLUMNS: &str = ",density,pressure";

/// One `id,x,y,z,vx,vy,vz` row per particle, `...,density,pressure` with `fluid` (one
/// `[density, pressure]` a particle).
pub fn write_state(
    w: &mut impl Write,
    particles: &[Particle],
    fluid: Option<&[[f32; 2]]>,
) -> std::io::Result<()> {
    let extra = if fluid.is_some() { FLUID_COLUMNS } else { "" };
    writeln!(w, "{STATE_HEADER}{extra}")?;
    for (id, p) in particles.iter().enumerate() {
        let [x, y, z] = p.position;
        let [vx, vy, vz] = p.velocity;
        write!(w, "{id},{x},{y},{z},{vx},{vy},{vz}")?;
        end_row(w, fluid, id)?;
    }
    Ok(())
}

/// Rows of one trajectory sample, `step,t,id,...` (the header is written once by the caller),
/// with `density,pressure` at the end of each with `fluid`.
pub fn write_trajectory_rows(
    w: &mut impl Write,
    step: u64,
    t: f64,
    particles: &[Particle],
    fluid: Option<&[[f32; 2]]>,
) -> std::io::Result<()> {
    for (id, p) in particles.iter().enumerate() {
        let [x, y, z] = p.position;
        let [vx, vy, vz] = p.velocity;
        write!(w, "{step},{t},{id},{x},{y},{z},{vx},{vy},{vz}")?;
        end_row(w, fluid, id)?;
    }
    Ok(())
}

/// `,density,pressure` of particle `id` where there is fluid data, then the newline.
fn end_row(w: &mut impl Write, fluid: Option<&[[f32; 2]]>, id: usize) -> std::io::Result<()> {
    match fluid {
        Some(f) => {
            let [density, pressure] = f[id];
            writeln!(w, ",{density},{pressure}")
        }
        None => writeln!(w),
    }
}

/// The CSV [`Sink`]: the state rows of its one frame, or a trajectory's rows frame by frame.
pub struct CsvSink {
    file: AtomicFile,
    trajectory: bool,
    fluid: bool,
    frames: u64,
}

impl CsvSink {
    /// `fluid`: whether the frames carry density and pressure (a fluid scene).
    pub fn create(path: &Path, trajectory: bool, fluid: bool) -> Result<CsvSink> {
        let mut file = AtomicFile::create(path)?;
        if trajectory {
            let extra = if fluid { FLUID_COLUMNS } else { "" };
            writeln!(file.writer(), "{TRAJECTORY_HEADER}{extra}").map_err(write_error(path))?;
        }
        Ok(CsvSink {
            file,
            trajectory,
            fluid,
            frames: 0,
        })
    }
}

impl Sink for CsvSink {
    fn frame(&mut self, frame: Frame<'_>) -> Result<()> {
        let path = self.file.target().to_path_buf();
        check_fluid(&path, self.fluid, &frame)?;
        let w = self.file.writer();
        if self.trajectory {
            write_trajectory_rows(w, frame.step, frame.t, frame.particles, frame.fluid)
        } else {
            debug_assert_eq!(self.frames, 0, "a CSV state holds one frame");
            write_state(w, frame.particles, frame.fluid)
        }
        .map_err(write_error(&path))?;
        self.frames += 1;
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<()> {
        self.file.commit()
    }
}
