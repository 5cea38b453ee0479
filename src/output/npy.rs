//! NumPy `.npy` (format 1.0): the header, and the final state as one structured array of
//! one record a particle: `id` (`<u4`), `x`, `y`, `z`, `vx`, `vy`, `vz`, `mass` (`<f4`)
//! ([`NPY_DESCR`], 32 bytes a record). A fluid scene (`[interaction]` of `kind = "sph"` or
//! `"wcsph"`) has two more fields at the end of each record, `density` (kg/m^3) and
//! `pressure` (Pa), both `<f4` ([`NPY_FLUID_DESCR`], 40 bytes a record), so
//! `numpy.load(path)["pressure"]` is each particle's pressure.

use std::io::Write;

use super::file::write_records;
use crate::layout::Particle;

/// The `.npy` state's record: the particle's id, position, velocity and mass, little-endian,
/// 32 bytes a record (numpy's dtype string).
pub const NPY_DESCR: &str = "[('id', '<u4'), ('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('vx', '<f4'), ('vy', '<f4'), ('vz', '<f4'), ('mass', '<f4')]";

/// A fluid scene's `.npy` record: [`NPY_DESCR`]'s fields, then the density (kg/m^3) and the
/// pressure (Pa), 40 bytes a record.
pub const NPY_FLUID_DESCR: &str = "[('id', '<u4'), ('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('vx', '<f4'), ('vy', '<f4'), ('vz', '<f4'), ('mass', '<f4'), ('density', '<f4'), ('pressure', '<f4')]";

/// The `.npy` header (format 1.0) of an array of `shape` with elements of `descr` (a dtype
/// string such as `'<f4'`, quoted, or a structured dtype's list): the magic, the version,
/// the header's length, and the dict padded with spaces so that the data starts at a
/// multiple of 64 bytes, as numpy writes it.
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
/// (`numpy.load(path)["x"]` and so on), or of [`NPY_FLUID_DESCR`] records with `fluid` (one
/// `[density, pressure]` a particle).
pub fn write_npy_state(
    w: &mut impl Write,
    particles: &[Particle],
    fluid: Option<&[[f32; 2]]>,
) -> std::io::Result<()> {
    let descr = if fluid.is_some() {
        NPY_FLUID_DESCR
    } else {
        NPY_DESCR
    };
    w.write_all(&npy_header(descr, &[particles.len()]))?;
    write_records(w, particles, |buf, id, p| {
        buf.extend_from_slice(&id.to_le_bytes());
        for v in p.position.iter().chain(&p.velocity).chain([&p.mass]) {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        if let Some(f) = fluid {
            for v in f[id as usize] {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
    })
}
