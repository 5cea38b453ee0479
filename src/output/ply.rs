//! PLY (binary little-endian 1.0): the final state as one `vertex` element of N records, with
//! `x`, `y`, `z`, the velocity `vx`, `vy`, `vz`, `mass` (float) and `id` (uint) as its
//! properties; a fluid scene (`[interaction]` of `kind = "sph"` or `"wcsph"`) has
//! `density` (kg/m^3) and `pressure` (Pa) (float) after `mass`. Blender imports the points;
//! Houdini and meshio keep every property as a point attribute.

use std::io::Write;

use super::file::write_records;
use crate::layout::Particle;

/// The header of `n` particles, with the `density` and `pressure` properties if `fluid`.
pub fn ply_header(n: usize, fluid: bool) -> String {
    let mut h =
        String::from("ply\nformat binary_little_endian 1.0\ncomment motes particle state\n");
    h.push_str(&format!("element vertex {n}\n"));
    let extra: &[&str] = if fluid { &["density", "pressure"] } else { &[] };
    for p in ["x", "y", "z", "vx", "vy", "vz", "mass"]
        .iter()
        .chain(extra)
    {
        h.push_str(&format!("property float {p}\n"));
    }
    h.push_str("property uint id\nend_header\n");
    h
}

/// The final state as PLY: [`ply_header`] and a 32-byte record a particle, 40 bytes with
/// `fluid` (one `[density, pressure]` a particle).
pub fn write_ply_state(
    w: &mut impl Write,
    particles: &[Particle],
    fluid: Option<&[[f32; 2]]>,
) -> std::io::Result<()> {
    w.write_all(ply_header(particles.len(), fluid.is_some()).as_bytes())?;
    write_records(w, particles, |buf, id, p| {
        for v in p.position.iter().chain(&p.velocity).chain([&p.mass]) {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(f) = fluid {
            for v in f[id as usize] {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        buf.extend_from_slice(&id.to_le_bytes());
    })
}
