//! NumPy `.npz`: a trajectory as named arrays in a zip, streamed frame by frame.
//!
//! | array | shape | dtype |
//! |---|---|---|
//! | `positions` | (frames, N, 3) | `<f4`, metres |
//! | `velocities` | (frames, N, 3) | `<f4`, m/s |
//! | `step` | (frames,) | `<u8`, steps done at each frame |
//! | `t` | (frames,) | `<f8`, seconds |
//! | `id` | (N,) | `<u4` |
//! | `mass` | (N,) | `<f4`, kg |
//! | `density` | (frames, N) | `<f4`, kg/m^3: fluid scenes only |
//! | `pressure` | (frames, N) | `<f4`, Pa: fluid scenes only |
//!
//! `density` and `pressure` are there only for a fluid scene (`[interaction]` of
//! `kind = "sph"` or `"wcsph"`); any other scene's `.npz` holds the six arrays above it.
//!
//! The frame count is known before the run (`output::frame_count`) and the members are
//! stored uncompressed, so every member's size, and so the whole layout of the zip, is fixed
//! before the first frame arrives. Each frame's positions and velocities (and a fluid's
//! densities and pressures) are written in place into their members (a seek apiece), and each member's CRC-32 is accumulated as
//! its bytes go out, in order. Nothing but the frame at hand is held in memory: a 100-frame
//! trajectory of 1M particles (2.4 GB) streams with the engine's own state and one frame of
//! buffers. The local headers, the small members and the central directory are written at
//! the end. Every member carries the zip64 extra field, so members past 4 GiB read back
//! (`zipfile`, which `numpy.load` uses, reads zip64).
//!
//! (The `zip` crate writes one member at a time, so two arrays growing frame by frame would
//! need one of them spilled to a second file and copied in at the end: 1.2 GB more I/O for
//! the 100 frames above.)

use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

use super::file::{check_fluid, write_error, AtomicFile, Frame, Sink};
use super::npy::npy_header;
use crate::error::{Error, Result};

/// A zip member: its name, its `.npy` header, the bytes after the header, and where its
/// local header starts.
struct Member {
    name: &'static str,
    npy: Vec<u8>,
    data_len: u64,
    offset: u64,
    crc: crc32fast::Hasher,
    written: u64,
}

impl Member {
    fn local_len(&self) -> u64 {
        LOCAL_FIXED + self.name.len() as u64 + LOCAL_EXTRA
    }
    /// Where the `.npy` data (after its header) starts in the file.
    fn data_start(&self) -> u64 {
        self.offset + self.local_len() + self.npy.len() as u64
    }
    /// The member's size in the zip: the `.npy` header and its data.
    fn size(&self) -> u64 {
        self.npy.len() as u64 + self.data_len
    }
}

const LOCAL_FIXED: u64 = 30;
/// The zip64 extra field of a local header: id, size, uncompressed and compressed sizes.
const LOCAL_EXTRA: u64 = 20;
/// The zip64 extra field of a central header: the two sizes and the local header's offset.
const CENTRAL_EXTRA: u16 = 28;
/// Version 4.5: zip64.
const VERSION: u16 = 45;
/// 1980-01-01 00:00 in DOS form (the zip's earliest date: the file's own mtime says when).
const DOS_DATE: u16 = (1 << 5) | 1;
const DOS_TIME: u16 = 0;

const POSITIONS: usize = 0;
const VELOCITIES: usize = 1;
const STEP: usize = 2;
const TIME: usize = 3;
const ID: usize = 4;
const MASS: usize = 5;
const DENSITY: usize = 6;
const PRESSURE: usize = 7;

/// The `.npz` [`Sink`].
pub struct NpzSink {
    file: AtomicFile,
    members: Vec<Member>,
    particles: usize,
    frames: u64,
    /// Whether the frames carry density and pressure (the members [`DENSITY`] and
    /// [`PRESSURE`] are there).
    fluid: bool,
    done: u64,
    steps: Vec<u64>,
    times: Vec<f64>,
    buf: Vec<u8>,
}

impl NpzSink {
    /// `fluid`: whether the frames carry density and pressure (a fluid scene).
    pub fn create(path: &Path, particles: usize, frames: u64, fluid: bool) -> Result<NpzSink> {
        let n = particles;
        let f = frames as usize;
        // The CRC covers the member's bytes: its .npy header, then its data as it goes out.
        let member = |name, descr: &str, shape: &[usize], elem: u64| {
            let npy = npy_header(descr, shape);
            let mut crc = crc32fast::Hasher::new();
            crc.update(&npy);
            Member {
                name,
                npy,
                data_len: shape.iter().map(|&d| d as u64).product::<u64>() * elem,
                offset: 0,
                crc,
                written: 0,
            }
        };
        let mut members = vec![
            member("positions.npy", "'<f4'", &[f, n, 3], 4),
            member("velocities.npy", "'<f4'", &[f, n, 3], 4),
            member("step.npy", "'<u8'", &[f], 8),
            member("t.npy", "'<f8'", &[f], 8),
            member("id.npy", "'<u4'", &[n], 4),
            member("mass.npy", "'<f4'", &[n], 4),
        ];
        if fluid {
            members.push(member("density.npy", "'<f4'", &[f, n], 4));
            members.push(member("pressure.npy", "'<f4'", &[f, n], 4));
        }
        let mut at = 0;
        for m in &mut members {
            m.offset = at;
            at += m.local_len() + m.size();
        }
        Ok(NpzSink {
            file: AtomicFile::create(path)?,
            members,
            particles,
            frames,
            fluid,
            done: 0,
            steps: Vec::with_capacity(f),
            times: Vec::with_capacity(f),
            buf: Vec::new(),
        })
    }

    /// Writes `bytes` as the next data of member `k`, at its place in the file.
    fn put(&mut self, k: usize, bytes: &[u8]) -> std::io::Result<()> {
        let m = &mut self.members[k];
        let at = m.data_start() + m.written;
        m.crc.update(bytes);
        m.written += bytes.len() as u64;
        debug_assert!(m.written <= m.data_len, "{} overflows", m.name);
        let w = self.file.writer();
        w.seek(SeekFrom::Start(at))?;
        w.write_all(bytes)
    }

    /// Member `k`'s data from `values`, 4 or 8 bytes each.
    fn put_all<const B: usize>(
        &mut self,
        k: usize,
        values: impl Iterator<Item = [u8; B]>,
    ) -> std::io::Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        for v in values {
            buf.extend_from_slice(&v);
        }
        let r = self.put(k, &buf);
        self.buf = buf;
        r
    }

    fn finish_io(&mut self) -> std::io::Result<()> {
        let steps = std::mem::take(&mut self.steps);
        let times = std::mem::take(&mut self.times);
        self.put_all(STEP, steps.iter().map(|s| s.to_le_bytes()))?;
        self.put_all(TIME, times.iter().map(|t| t.to_le_bytes()))?;
        for m in &self.members {
            assert_eq!(m.written, m.data_len, "{} is complete", m.name);
        }
        let w = self.file.writer();
        // Local headers and the .npy headers in front of each member's data.
        for m in &self.members {
            w.seek(SeekFrom::Start(m.offset))?;
            let crc = m.crc.clone().finalize();
            let size = m.size();
            let mut h = Vec::with_capacity(m.local_len() as usize + m.npy.len());
            h.extend_from_slice(&0x0403_4b50u32.to_le_bytes());
            h.extend_from_slice(&VERSION.to_le_bytes());
            h.extend_from_slice(&0u16.to_le_bytes()); // flags
            h.extend_from_slice(&0u16.to_le_bytes()); // stored
            h.extend_from_slice(&DOS_TIME.to_le_bytes());
            h.extend_from_slice(&DOS_DATE.to_le_bytes());
            h.extend_from_slice(&crc.to_le_bytes());
            h.extend_from_slice(&u32::MAX.to_le_bytes()); // sizes in the zip64 field
            h.extend_from_slice(&u32::MAX.to_le_bytes());
            h.extend_from_slice(&(m.name.len() as u16).to_le_bytes());
            h.extend_from_slice(&(LOCAL_EXTRA as u16).to_le_bytes());
            h.extend_from_slice(m.name.as_bytes());
            h.extend_from_slice(&1u16.to_le_bytes()); // zip64 extended information
            h.extend_from_slice(&16u16.to_le_bytes());
            h.extend_from_slice(&size.to_le_bytes());
            h.extend_from_slice(&size.to_le_bytes());
            h.extend_from_slice(&m.npy);
            w.write_all(&h)?;
        }
        // The central directory after the last member, then the zip64 end records.
        let last = self.members.last().expect("six or eight members");
        let cd_start = last.offset + last.local_len() + last.size();
        w.seek(SeekFrom::Start(cd_start))?;
        let mut cd = Vec::new();
        for m in &self.members {
            let size = m.size();
            cd.extend_from_slice(&0x0201_4b50u32.to_le_bytes());
            cd.extend_from_slice(&VERSION.to_le_bytes()); // made by
            cd.extend_from_slice(&VERSION.to_le_bytes()); // needed
            cd.extend_from_slice(&0u16.to_le_bytes());
            cd.extend_from_slice(&0u16.to_le_bytes());
            cd.extend_from_slice(&DOS_TIME.to_le_bytes());
            cd.extend_from_slice(&DOS_DATE.to_le_bytes());
            cd.extend_from_slice(&m.crc.clone().finalize().to_le_bytes());
            cd.extend_from_slice(&u32::MAX.to_le_bytes());
            cd.extend_from_slice(&u32::MAX.to_le_bytes());
            cd.extend_from_slice(&(m.name.len() as u16).to_le_bytes());
            cd.extend_from_slice(&CENTRAL_EXTRA.to_le_bytes());
            cd.extend_from_slice(&0u16.to_le_bytes()); // comment
            cd.extend_from_slice(&0u16.to_le_bytes()); // disk
            cd.extend_from_slice(&0u16.to_le_bytes()); // internal attributes
            cd.extend_from_slice(&0u32.to_le_bytes()); // external attributes
            cd.extend_from_slice(&u32::MAX.to_le_bytes()); // offset in the zip64 field
            cd.extend_from_slice(m.name.as_bytes());
            cd.extend_from_slice(&1u16.to_le_bytes());
            cd.extend_from_slice(&(CENTRAL_EXTRA - 4).to_le_bytes());
            cd.extend_from_slice(&size.to_le_bytes());
            cd.extend_from_slice(&size.to_le_bytes());
            cd.extend_from_slice(&m.offset.to_le_bytes());
        }
        let count = self.members.len() as u64;
        let cd_len = cd.len() as u64;
        let eocd64 = cd_start + cd_len;
        // The zip64 end of central directory record.
        cd.extend_from_slice(&0x0606_4b50u32.to_le_bytes());
        cd.extend_from_slice(&44u64.to_le_bytes());
        cd.extend_from_slice(&VERSION.to_le_bytes());
        cd.extend_from_slice(&VERSION.to_le_bytes());
        cd.extend_from_slice(&0u32.to_le_bytes());
        cd.extend_from_slice(&0u32.to_le_bytes());
        cd.extend_from_slice(&count.to_le_bytes());
        cd.extend_from_slice(&count.to_le_bytes());
        cd.extend_from_slice(&cd_len.to_le_bytes());
        cd.extend_from_slice(&cd_start.to_le_bytes());
        // Its locator.
        cd.extend_from_slice(&0x0706_4b50u32.to_le_bytes());
        cd.extend_from_slice(&0u32.to_le_bytes());
        cd.extend_from_slice(&eocd64.to_le_bytes());
        cd.extend_from_slice(&1u32.to_le_bytes());
        // The end of central directory record, its sizes and offset in the zip64 record.
        cd.extend_from_slice(&0x0605_4b50u32.to_le_bytes());
        cd.extend_from_slice(&0u16.to_le_bytes());
        cd.extend_from_slice(&0u16.to_le_bytes());
        cd.extend_from_slice(&(count as u16).to_le_bytes());
        cd.extend_from_slice(&(count as u16).to_le_bytes());
        cd.extend_from_slice(&u32::MAX.to_le_bytes());
        cd.extend_from_slice(&u32::MAX.to_le_bytes());
        cd.extend_from_slice(&0u16.to_le_bytes());
        w.write_all(&cd)?;
        w.flush()
    }
}

impl Sink for NpzSink {
    fn frame(&mut self, frame: Frame<'_>) -> Result<()> {
        let path = self.file.target().to_path_buf();
        check_fluid(&path, self.fluid, &frame)?;
        let Frame {
            step,
            t,
            particles,
            fluid,
        } = frame;
        if self.done == self.frames || particles.len() != self.particles {
            return Err(Error::Write {
                reason: std::io::Error::other(format!(
                    "frame {} of {} particles, for {} frames of {}",
                    self.done + 1,
                    particles.len(),
                    self.frames,
                    self.particles
                )),
                path,
            });
        }
        let io = write_error(&path);
        if self.done == 0 {
            self.put_all(ID, (0..particles.len() as u32).map(u32::to_le_bytes))
                .map_err(&io)?;
            self.put_all(MASS, particles.iter().map(|p| p.mass.to_le_bytes()))
                .map_err(&io)?;
        }
        self.put_all(
            POSITIONS,
            particles
                .iter()
                .flat_map(|p| p.position.map(f32::to_le_bytes)),
        )
        .map_err(&io)?;
        self.put_all(
            VELOCITIES,
            particles
                .iter()
                .flat_map(|p| p.velocity.map(f32::to_le_bytes)),
        )
        .map_err(&io)?;
        if let Some(f) = fluid {
            self.put_all(DENSITY, f.iter().map(|d| d[0].to_le_bytes()))
                .map_err(&io)?;
            self.put_all(PRESSURE, f.iter().map(|d| d[1].to_le_bytes()))
                .map_err(&io)?;
        }
        self.steps.push(step);
        self.times.push(t);
        self.done += 1;
        Ok(())
    }
    fn finish(mut self: Box<Self>) -> Result<()> {
        let path = self.file.target().to_path_buf();
        if self.done != self.frames {
            return Err(Error::Write {
                reason: std::io::Error::other(format!(
                    "{} frames written of {}",
                    self.done, self.frames
                )),
                path,
            });
        }
        self.finish_io().map_err(write_error(&path))?;
        self.file.commit()
    }
}
