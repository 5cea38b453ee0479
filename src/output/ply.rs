//! PLY (binary little-endian 1.0): the final state as one `vertex` element of N records, with
//! `x`, `y`, `z`, the velocity `vx`, `vy`, `vz`, `mass` (float) and `id` (uint) as its
//! properties. Blender imports the points; Houdini and meshio keep every property as a
//! point attribute.

use std::io::Write;
use std::path::Path;

use super::{write_error, write_records, AtomicFile, Sink};
use crate::error::Result;
use crate::layout::Particle;

/// The header of `n` particles.
pub fn ply_header(n: usize) -> String {
    let mut h =
        String::from("ply\nformat binary_little_endian 1.0\ncomment motes particle state\n");
    h.push_str(&format!("element vertex {n}\n"));
    for p in ["x", "y", "z", "vx", "vy", "vz", "mass"] {
        h.push_str(&format!("property float {p}\n"));
    }
    h.push_str("property uint id\nend_header\n");
    h
}

/// The final state as PLY: [`ply_header`] and a 32-byte record a particle.
pub fn write_ply_state(w: &mut impl Write, particles: &[Particle]) -> std::io::Result<()> {
    w.write_all(ply_header(particles.len()).as_bytes())?;
    write_records(w, particles, |buf, id, p| {
        for v in p.position.iter().chain(&p.velocity).chain([&p.mass]) {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        buf.extend_from_slice(&id.to_le_bytes());
    })
}

/// The `.ply` [`Sink`]: its one frame, the final state.
pub struct PlySink(AtomicFile);

impl PlySink {
    pub fn create(path: &Path) -> Result<PlySink> {
        Ok(PlySink(AtomicFile::create(path)?))
    }
}

impl Sink for PlySink {
    fn frame(&mut self, _step: u64, _t: f64, particles: &[Particle]) -> Result<()> {
        let path = self.0.target().to_path_buf();
        write_ply_state(self.0.writer(), particles).map_err(write_error(&path))
    }
    fn finish(self: Box<Self>) -> Result<()> {
        self.0.commit()
    }
}
