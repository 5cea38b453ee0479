//! The traffic model: the bytes a kernel and a step move by a simple count, the least a step
//! must move, and the largest scene a device's binding limit allows.

use super::{Access, Buffer, Counts, Pass, Plan};

/// Bytes a kernel moves per particle and per spring, counted from the buffers it binds and
/// their access: a per-particle buffer it reads costs its element once per particle, one it
/// writes once more; a spring gather reads each CSR entry (two per spring) and the particle at
/// its other end. Uniforms, planes, attractors and the status word are the same for every
/// thread and are left out, and so are caches: this is the count a kernel would move with no
/// reuse, which is what a memory-bound step costs on a GPU.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Traffic {
    pub particle_read: u64,
    pub particle_written: u64,
    pub spring_read: u64,
}

impl std::ops::Add for Traffic {
    type Output = Traffic;
    fn add(self, other: Traffic) -> Traffic {
        Traffic {
            particle_read: self.particle_read + other.particle_read,
            particle_written: self.particle_written + other.particle_written,
            spring_read: self.spring_read + other.spring_read,
        }
    }
}

impl Traffic {
    /// Bytes for a scene of these sizes.
    pub fn bytes(self, counts: &Counts) -> u64 {
        (self.particle_read + self.particle_written) * counts.particles
            + self.spring_read * counts.springs
    }

    /// Bytes per particle-step, springs spread over the particles.
    pub fn per_particle(self, counts: &Counts) -> f64 {
        self.bytes(counts) as f64 / counts.particles.max(1) as f64
    }
}

/// The traffic of a kernel binding these buffers with this access; `forces_unread`: it writes
/// the forces without reading them first (a fused kernel's, `clear_forces`).
pub fn count(bindings: impl IntoIterator<Item = (Buffer, Access)>, forces_unread: bool) -> Traffic {
    let mut t = Traffic::default();
    for (b, access) in bindings {
        let per_particle = matches!(
            b,
            Buffer::Particles
                | Buffer::ParticlesOut
                | Buffer::Forces
                | Buffer::Base
                | Buffer::Accum
                | Buffer::Cg
                | Buffer::SpringOffsets
                | Buffer::Stages
        );
        if per_particle {
            let size = b.element_size();
            match access {
                Access::Read => t.particle_read += size,
                Access::ReadWrite => {
                    // particles_out and the forces a fused kernel hands on are written
                    // without being read first.
                    if b == Buffer::ParticlesOut || (b == Buffer::Forces && forces_unread) {
                        t.particle_written += size;
                    } else {
                        t.particle_read += size;
                        t.particle_written += size;
                    }
                }
                _ => {}
            }
        } else if b == Buffer::SpringEntries {
            // Two CSR entries per spring, and the particle at the other end of each.
            t.spring_read += 2 * (b.element_size() + Buffer::Particles.element_size());
        }
    }
    t
}

impl Pass {
    /// This pass's memory traffic by a simple count (see [`Traffic`]), run as one kernel.
    pub fn traffic(self) -> Traffic {
        count(
            self.buffers().into_iter().map(|b| (b, self.access(b))),
            matches!(self, Pass::Fused(_) | Pass::ClearForces),
        )
    }
}

impl Plan {
    /// The memory traffic of one step by a simple count ([`Pass::traffic`]), without the
    /// implicit solve (its CG iterations vary in number; `plan::kernel::solve_traffic` gives
    /// one iteration's).
    pub fn traffic(&self) -> Traffic {
        self.listed()
            .iter()
            .filter(|p| !matches!(p, Pass::SolveImplicit | Pass::SolveNewton))
            .map(|p| p.traffic())
            .fold(Traffic::default(), std::ops::Add::add)
    }

    /// The least a step of this scene must move: every particle's state read and written once,
    /// and every spring read once (one CSR entry, and its CSR row offset per particle).
    pub fn minimum_traffic(&self) -> Traffic {
        let springs = self.uses(Buffer::SpringEntries);
        Traffic {
            particle_read: Buffer::Particles.element_size()
                + if springs {
                    Buffer::SpringOffsets.element_size()
                } else {
                    0
                },
            particle_written: Buffer::Particles.element_size(),
            spring_read: if springs {
                Buffer::SpringEntries.element_size()
            } else {
                0
            },
        }
    }

    /// The most particles a scene like this one (the same springs per particle) could have on
    /// an adapter whose storage bindings hold at most `binding_limit` bytes, and the buffer
    /// that decides it.
    pub fn max_particles(&self, counts: &Counts, binding_limit: u64) -> (u64, Buffer) {
        let mut best = (u64::MAX, Buffer::Particles);
        for b in self.buffers() {
            let per_particle = match b {
                Buffer::SpringEntries if counts.particles > 0 => {
                    (b.element_count(counts) * b.element_size()).div_ceil(counts.particles)
                }
                _ if b.element_count(&Counts {
                    particles: 2,
                    ..*counts
                }) > b.element_count(&Counts {
                    particles: 1,
                    ..*counts
                }) =>
                {
                    // Elements per particle (seven for rk45's stages) times their size.
                    let per = b.element_count(&Counts {
                        particles: 2,
                        ..*counts
                    }) - b.element_count(&Counts {
                        particles: 1,
                        ..*counts
                    });
                    per * b.element_size()
                }
                _ => continue,
            };
            let n = binding_limit / per_particle.max(1);
            if n < best.0 {
                best = (n, b);
            }
        }
        best
    }
}
