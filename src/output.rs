//! CSV output of particle state. Floats are written in Rust's shortest round-trip form, so
//! reading a value back gives the same f32 bits.

use std::io::Write;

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
