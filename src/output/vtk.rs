//! VTK XML: the final state as PolyData (`.vtp`), and a trajectory as a ParaView collection
//! (`.pvd`) of one `.vtp` a frame, with each frame's time, so ParaView opens it as a time
//! series.
//!
//! A `.vtp` holds the particles as points, one vertex cell each (so the points draw in every
//! representation), and as point data `velocity` (3 components, m/s), `speed` (m/s), `mass`
//! (kg) and `id`, and in a fluid scene (`[interaction]` of `kind = "sph"` or `"wcsph"`)
//! `density` (kg/m^3) and `pressure` (Pa), both Float32. The arrays are raw little-endian binary in the appended section, each after
//! its byte count (`header_type="UInt64"`), so a frame is written in one pass with no base64
//! or compression, and read back as the same bits.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::file::{check_fluid, write_error, write_records, AtomicFile, Frame, Sink};
use crate::error::Result;
use crate::layout::Particle;

/// What one appended array of a `.vtp` holds.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Array {
    Points,
    Velocity,
    Speed,
    Mass,
    Id,
    Density,
    Pressure,
    Connectivity,
    Offsets,
}

/// The appended arrays of a `.vtp`, in order: what it holds, its name, VTK type, components
/// and bytes a component. [`FLUID_ARRAYS`] come after `id` in a fluid scene.
const ARRAYS: [(Array, &str, &str, usize, usize); 7] = [
    (Array::Points, "Points", "Float32", 3, 4),
    (Array::Velocity, "velocity", "Float32", 3, 4),
    (Array::Speed, "speed", "Float32", 1, 4),
    (Array::Mass, "mass", "Float32", 1, 4),
    (Array::Id, "id", "UInt32", 1, 4),
    (Array::Connectivity, "connectivity", "Int64", 1, 8),
    (Array::Offsets, "offsets", "Int64", 1, 8),
];

/// A fluid scene's point data beside [`ARRAYS`]': density (kg/m^3) and pressure (Pa).
const FLUID_ARRAYS: [(Array, &str, &str, usize, usize); 2] = [
    (Array::Density, "density", "Float32", 1, 4),
    (Array::Pressure, "pressure", "Float32", 1, 4),
];

/// |v| as the `.vtp` writes it: sqrt((vx² + vy²) + vz²) in f32.
pub fn speed(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// One state as a `.vtp` file; with `fluid` (one `[density, pressure]` a particle), the
/// point data `density` and `pressure` too.
pub fn write_vtp(
    w: &mut impl Write,
    particles: &[Particle],
    fluid: Option<&[[f32; 2]]>,
) -> std::io::Result<()> {
    let n = particles.len();
    let mut arrays = ARRAYS.to_vec();
    if fluid.is_some() {
        let id = arrays.iter().position(|a| a.0 == Array::Id).expect("id") + 1;
        arrays.splice(id..id, FLUID_ARRAYS);
    }
    let mut offsets = Vec::with_capacity(arrays.len());
    let mut at = 0u64;
    for (_, _, _, comps, bytes) in &arrays {
        offsets.push(at);
        at += 8 + (n * comps * bytes) as u64;
    }
    let array = |which: Array| {
        let k = arrays.iter().position(|a| a.0 == which).expect("an array");
        let (_, name, ty, comps, _) = arrays[k];
        format!(
            "<DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{}\"/>\n",
            offsets[k]
        )
    };
    let mut point_data: String = [Array::Velocity, Array::Speed, Array::Mass, Array::Id]
        .into_iter()
        .map(array)
        .collect();
    if fluid.is_some() {
        point_data.push_str(&array(Array::Density));
        point_data.push_str(&array(Array::Pressure));
    }
    write!(
        w,
        "<?xml version=\"1.0\"?>\n\
         <VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
         <PolyData>\n\
         <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n\
         <PointData Scalars=\"speed\" Vectors=\"velocity\">\n{point_data}</PointData>\n\
         <Points>\n{}</Points>\n\
         <Verts>\n{}{}</Verts>\n\
         </Piece>\n</PolyData>\n<AppendedData encoding=\"raw\">\n_",
        array(Array::Points),
        array(Array::Connectivity),
        array(Array::Offsets),
    )?;
    for (which, _, _, comps, bytes) in &arrays {
        w.write_all(&((n * comps * bytes) as u64).to_le_bytes())?;
        let value = |i: u32, k: usize| fluid.expect("a fluid array has its data")[i as usize][k];
        write_records(w, particles, |buf, i, p| match which {
            Array::Points => p.position.iter().for_each(|v| buf.extend(v.to_le_bytes())),
            Array::Velocity => p.velocity.iter().for_each(|v| buf.extend(v.to_le_bytes())),
            Array::Speed => buf.extend(speed(p.velocity).to_le_bytes()),
            Array::Mass => buf.extend(p.mass.to_le_bytes()),
            Array::Id => buf.extend(i.to_le_bytes()),
            Array::Density => buf.extend(value(i, 0).to_le_bytes()),
            Array::Pressure => buf.extend(value(i, 1).to_le_bytes()),
            Array::Connectivity => buf.extend((i as i64).to_le_bytes()),
            Array::Offsets => buf.extend((i as i64 + 1).to_le_bytes()),
        })?;
    }
    w.write_all(b"\n</AppendedData>\n</VTKFile>\n")
}

/// The `.pvd` [`Sink`]: each frame as `STEM/STEM_<step>.vtp` beside `STEM.pvd` (each renamed
/// into place when complete), and the collection listing them with their times written
/// last, so a run that stops early leaves no `.pvd` naming frames that were never written.
pub struct PvdSink {
    target: PathBuf,
    dir: PathBuf,
    stem: String,
    /// (t, the frame's path relative to the `.pvd`).
    entries: Vec<(f64, String)>,
    fluid: bool,
}

impl PvdSink {
    /// `fluid`: whether the frames carry density and pressure (a fluid scene).
    pub fn create(path: &Path, fluid: bool) -> Result<PvdSink> {
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "frames".into());
        let dir = path.with_file_name(&stem);
        Ok(PvdSink {
            target: path.to_path_buf(),
            dir,
            stem,
            entries: Vec::new(),
            fluid,
        })
    }
}

impl Sink for PvdSink {
    fn frame(&mut self, frame: Frame<'_>) -> Result<()> {
        check_fluid(&self.target, self.fluid, &frame)?;
        let Frame {
            step,
            t,
            particles,
            fluid,
        } = frame;
        if self.entries.is_empty() {
            // Made at the first frame, so a run that fails before it leaves no folder.
            std::fs::create_dir_all(&self.dir).map_err(write_error(&self.dir))?;
        }
        let name = format!("{}_{step:06}.vtp", self.stem);
        let path = self.dir.join(&name);
        let mut file = AtomicFile::create(&path)?;
        write_vtp(file.writer(), particles, fluid).map_err(write_error(&path))?;
        file.commit()?;
        self.entries.push((t, format!("{}/{name}", self.stem)));
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<()> {
        let mut file = AtomicFile::create(&self.target)?;
        let w = file.writer();
        let mut text = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n",
        );
        for (t, name) in &self.entries {
            text.push_str(&format!(
                "<DataSet timestep=\"{t}\" group=\"\" part=\"0\" file=\"{}\"/>\n",
                xml_escape(name)
            ));
        }
        text.push_str("</Collection>\n</VTKFile>\n");
        w.write_all(text.as_bytes())
            .map_err(write_error(&self.target))?;
        file.commit()
    }
}

/// `s` safe inside a double-quoted XML attribute.
fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
