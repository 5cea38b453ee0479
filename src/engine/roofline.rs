//! The roofline's ceilings: what a step's bytes would cost at the machine's copy speed, the
//! yardstick `motes bench` holds each engine's step against ("41% of this adapter's copy
//! speed"). [`Ceiling`] is the measurement both engines report; the GPU's kernels are in
//! `engine::gpu::roofline`, the CPU's here.
//!
//! The CPU ceiling is a copy of the same bytes per particle-step as the GPU's copy kernel,
//! over every core with rayon (as the CPU engine's fused kernels run): `reads` 16-byte
//! elements read and `writes` written per particle ([`Layout`]), each element index a stream
//! of its own, `n` elements long, read or written front to back. For scenes with springs, a
//! gather over the scene's CSR rows
//! ([`Setup::springs`](crate::plan::Setup::springs), the rows both engines read) with
//! the reads and writes of `accumulate_springs`. Both go through [`std::hint::black_box`], so
//! the compiler can drop neither the reads nor the writes.

use std::hint::black_box;
use std::time::Instant;

use rayon::prelude::*;

use crate::layout::{Particle, SpringEntry};
use crate::plan::{Pass, Terms, Traffic};

/// Each timed trial of a ceiling lasts at least this long (its count of runs is raised to
/// reach it), and the best of [`TRIALS`] trials is kept: 0.3 s of timing at least.
pub const MIN_SECS: f64 = 0.1;
/// Timed runs of each ceiling; the fastest counts.
pub const TRIALS: usize = 3;

/// The CPU for reports and figures: its model name (from `/proc/cpuinfo` where there is
/// one) and the threads the engine spreads over, e.g. `CPU: AMD EPYC 7B13, 2 threads`.
pub fn cpu_description() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, m)| m.split_whitespace().collect::<Vec<_>>().join(" "))
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    format!("CPU: {model}, {} threads", rayon::current_num_threads())
}

/// One ceiling's measurement: the bytes it moves per step by the traffic model's count, the
/// best time per step, and their ratio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ceiling {
    pub bytes_per_step: f64,
    pub secs_per_step: f64,
    /// Bytes per second / 1e9.
    pub gbps: f64,
}

impl Ceiling {
    pub fn new(bytes_per_step: f64, secs_per_step: f64) -> Ceiling {
        Ceiling {
            bytes_per_step,
            secs_per_step,
            gbps: bytes_per_step / secs_per_step.max(f64::MIN_POSITIVE) / 1e9,
        }
    }

    /// What fraction of this ceiling's speed `bytes` moved in `secs` is (0.41: 41%).
    pub fn fraction(&self, bytes: f64, secs: f64) -> f64 {
        bytes / secs.max(f64::MIN_POSITIVE) / 1e9 / self.gbps.max(f64::MIN_POSITIVE)
    }
}

/// The copy's shape: 16-byte elements read and written per particle, the traffic model's
/// particle bytes (`particle_read`, `particle_written`) each rounded up to 16 B, at least one
/// of each. The spring part of the traffic belongs to the gather, not to the copy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub reads: u32,
    pub writes: u32,
}

impl Layout {
    pub fn of(traffic: Traffic) -> Layout {
        Layout {
            reads: traffic.particle_read.div_ceil(16).max(1) as u32,
            writes: traffic.particle_written.div_ceil(16).max(1) as u32,
        }
    }

    /// Bytes the copy moves per particle.
    pub fn bytes_per_particle(self) -> u64 {
        16 * (self.reads + self.writes) as u64
    }
}

/// The copy both engines' ceilings run, element for element: written element `k` of particle
/// `i` (at `k * n + i`) is read element `k % reads`, with the read elements past `writes`
/// xor-ed in under `mask` (zero: the output is the input bit for bit, but the compiler cannot
/// know it).
pub fn copy_into(layout: Layout, n: usize, src: &[[u32; 4]], dst: &mut [[u32; 4]], mask: u32) {
    let (r, w) = (layout.reads as usize, layout.writes as usize);
    assert_eq!(src.len(), r * n);
    assert_eq!(dst.len(), w * n);
    // Each written stream in blocks of particles, over every core.
    const BLOCK: usize = 16 << 10;
    dst.par_chunks_mut(n.max(1))
        .enumerate()
        .for_each(|(k, stream)| {
            let from = &src[(k % r) * n..(k % r + 1) * n];
            stream
                .par_chunks_mut(BLOCK)
                .enumerate()
                .for_each(|(b, out)| {
                    let at = b * BLOCK;
                    let from = &from[at..at + out.len()];
                    if w + k >= r {
                        out.copy_from_slice(from);
                        return;
                    }
                    // One pass: each written element with its folded reads.
                    for (j, o) in out.iter_mut().enumerate() {
                        let mut v = from[j];
                        let mut e = w + k;
                        while e < r {
                            let x = src[e * n + at + j];
                            for l in 0..4 {
                                v[l] ^= x[l] & mask;
                            }
                            e += w;
                        }
                        *o = v;
                    }
                });
        });
}

/// The copy ceiling on the CPU: `particles` particles' worth of [`Layout::of`]`(traffic)`
/// copied over every core, timed by [`time_runs`] over `steps` runs at least. Its bytes per
/// step are the copy's own (the rounded particle bytes).
pub fn cpu_copy(particles: u64, traffic: Traffic, steps: u64) -> Ceiling {
    let layout = Layout::of(traffic);
    let n = particles.max(1) as usize;
    let src: Vec<[u32; 4]> = (0..layout.reads as usize * n)
        .map(|k| [k as u32, 1, 2, 3])
        .collect();
    let mut dst = vec![[0u32; 4]; layout.writes as usize * n];
    let secs = time_runs(steps, || {
        copy_into(layout, n, black_box(&src), &mut dst, black_box(0));
        black_box(&mut dst);
    });
    Ceiling::new((layout.bytes_per_particle() * n as u64) as f64, secs)
}

/// The spring gather's sum for particle `i` over its CSR row, added to `acc`: the same f32
/// operations in the same order as `shaders/roofline/gather_springs.wgsl`.
pub fn gather_row(
    i: usize,
    particles: &[Particle],
    offsets: &[u32],
    entries: &[SpringEntry],
    acc: [f32; 4],
) -> [f32; 4] {
    let me = particles[i];
    let mut sum = [acc[0], acc[1], acc[2]];
    for e in &entries[offsets[i] as usize..offsets[i + 1] as usize] {
        let other = particles[e.other as usize];
        let extra = [e.ks, e.kd, e.rest_length];
        for c in 0..3 {
            sum[c] += ((other.position[c] - me.position[c]) + (other.velocity[c] - me.velocity[c]))
                + extra[c];
        }
    }
    [sum[0], sum[1], sum[2], 0.0]
}

/// The spring gather over the CSR `offsets`/`entries` into `acc`, over every core.
pub fn gather_springs_into(
    particles: &[Particle],
    offsets: &[u32],
    entries: &[SpringEntry],
    acc: &mut [[f32; 4]],
) {
    acc.par_iter_mut()
        .enumerate()
        .for_each(|(i, a)| *a = gather_row(i, particles, offsets, entries, *a));
}

/// The gather ceiling on the CPU for a scene with springs: [`gather_springs_into`] over the
/// setup's CSR rows, timed as [`cpu_copy`]. Its bytes per step are `accumulate_springs`'s by
/// the traffic model ([`Pass::traffic`]).
pub fn cpu_gather_springs(setup: &crate::plan::Setup, steps: u64) -> Ceiling {
    let particles = &setup.particles;
    let (offsets, entries) = (&setup.springs.offsets, &setup.springs.entries);
    let mut acc = vec![[0f32; 4]; particles.len()];
    let secs = time_runs(steps, || {
        gather_springs_into(
            black_box(particles),
            black_box(offsets),
            black_box(entries),
            &mut acc,
        );
        black_box(&mut acc);
    });
    let bytes = Pass::Term(Terms::SPRINGS).traffic().bytes(&setup.counts);
    Ceiling::new(bytes as f64, secs)
}

/// How many runs of `f` a timed trial makes: `steps` at least, raised until a trial lasts
/// [`MIN_SECS`] (each try's count scaled from the last's time, at most 2^20 runs).
/// Returns the count and the first trial's time with it.
pub fn runs_for<E>(
    steps: u64,
    mut time: impl FnMut(u64) -> Result<f64, E>,
) -> Result<(u64, f64), E> {
    let mut count = steps.max(1);
    loop {
        let secs = time(count)?;
        if secs >= MIN_SECS || count >= 1 << 20 {
            return Ok((count, secs));
        }
        let scale = (1.2 * MIN_SECS / secs.max(1e-9)).clamp(1.5, 1e6);
        count = ((count as f64 * scale).ceil() as u64).min(1 << 20);
    }
}

/// The best time per run of `f`: one untimed run, then [`TRIALS`] timed trials of
/// [`runs_for`] runs each, the fastest per run.
pub fn time_runs(steps: u64, mut f: impl FnMut()) -> f64 {
    f();
    let mut time = |count: u64| {
        let start = Instant::now();
        for _ in 0..count {
            f();
        }
        Ok::<f64, std::convert::Infallible>(start.elapsed().as_secs_f64())
    };
    let Ok((count, first)) = runs_for(steps, &mut time);
    let mut best = first / count as f64;
    for _ in 1..TRIALS {
        let Ok(secs) = time(count);
        best = best.min(secs / count as f64);
    }
    best
}
