//! VTK XML: the final state as PolyData (`.vtp`), and a trajectory as a ParaView collection
//! (`.pvd`) of one `.vtp` a frame, with each frame's time, so ParaView opens it as a time
//! series.
//!
//! A `.vtp` holds the particles as points, one vertex cell each (so the points draw in every
//! representation), and as point data `velocity` (3 components, m/s), `speed` (m/s), `mass`
//! (kg) and `id`. The arrays are raw little-endian binary in the appended section, each after
//! its byte count (`header_type="UInt64"`), so a frame is written in one pass with no base64
//! or compression, and read back as the same bits.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::file::{write_error, write_records, AtomicFile, Sink};
use crate::error::Result;
use crate::layout::Particle;

/// The appended arrays of a `.vtp`, in order: name, VTK type, components, bytes a component.
const ARRAYS: [(&str, &str, usize, usize); 7] = [
    ("Points", "Float32", 3, 4),
    ("velocity", "Float32", 3, 4),
    ("speed", "Float32", 1, 4),
    ("mass", "Float32", 1, 4),
    ("id", "UInt32", 1, 4),
    ("connectivity", "Int64", 1, 8),
    ("offsets", "Int64", 1, 8),
];

/// |v| as the `.vtp` writes it: sqrt((vx² + vy²) + vz²) in f32.
pub fn speed(v: [f32; 3]) -> f32 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// One state as a `.vtp` file.
pub fn write_vtp(w: &mut impl Write, particles: &[Particle]) -> std::io::Result<()> {
    let n = particles.len();
    let mut offsets = [0u64; ARRAYS.len()];
    let mut at = 0u64;
    for (k, (_, _, comps, bytes)) in ARRAYS.iter().enumerate() {
        offsets[k] = at;
        at += 8 + (n * comps * bytes) as u64;
    }
    let array = |k: usize| {
        let (name, ty, comps, _) = ARRAYS[k];
        format!(
            "<DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"appended\" offset=\"{}\"/>",
            offsets[k]
        )
    };
    write!(
        w,
        "<?xml version=\"1.0\"?>\n\
         <VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n\
         <PolyData>\n\
         <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n\
         <PointData Scalars=\"speed\" Vectors=\"velocity\">\n{}\n{}\n{}\n{}\n</PointData>\n\
         <Points>\n{}\n</Points>\n\
         <Verts>\n{}\n{}\n</Verts>\n\
         </Piece>\n</PolyData>\n<AppendedData encoding=\"raw\">\n_",
        array(1),
        array(2),
        array(3),
        array(4),
        array(0),
        array(5),
        array(6),
    )?;
    for (k, (_, _, comps, bytes)) in ARRAYS.iter().enumerate() {
        w.write_all(&((n * comps * bytes) as u64).to_le_bytes())?;
        write_records(w, particles, |buf, i, p| match k {
            0 => p.position.iter().for_each(|v| buf.extend(v.to_le_bytes())),
            1 => p.velocity.iter().for_each(|v| buf.extend(v.to_le_bytes())),
            2 => buf.extend(speed(p.velocity).to_le_bytes()),
            3 => buf.extend(p.mass.to_le_bytes()),
            4 => buf.extend(i.to_le_bytes()),
            5 => buf.extend((i as i64).to_le_bytes()),
            _ => buf.extend((i as i64 + 1).to_le_bytes()),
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
}

impl PvdSink {
    pub fn create(path: &Path) -> Result<PvdSink> {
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
        })
    }
}

impl Sink for PvdSink {
    fn frame(&mut self, step: u64, t: f64, particles: &[Particle]) -> Result<()> {
        if self.entries.is_empty() {
            // Made at the first frame, so a run that fails before it leaves no folder.
            std::fs::create_dir_all(&self.dir).map_err(write_error(&self.dir))?;
        }
        let name = format!("{}_{step:06}.vtp", self.stem);
        let path = self.dir.join(&name);
        let mut file = AtomicFile::create(&path)?;
        write_vtp(file.writer(), particles).map_err(write_error(&path))?;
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
