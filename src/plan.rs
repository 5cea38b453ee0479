//! The plan: the ordered passes of one simulation step, decided from the scene and nothing
//! else. Both engines walk it, the GPU engine builds pipelines only for the passes in it, and
//! `motes plan` prints it. A pass's `name()` is its shader's file stem and its CPU function.

use std::fmt;

use crate::scene::{Integrator, Scene};

/// Threads per workgroup of every compute pass (`@workgroup_size` in the shaders).
pub const WORKGROUP_SIZE: u32 = 64;
/// The most workgroups per dispatch dimension that every wgpu backend allows.
pub const MAX_GROUPS_PER_DIM: u32 = 65_535;

/// Steps recorded into one GPU submission (one 256-byte step-index slot each). Longer runs are
/// split into submissions queued back to back, with no wait or readback between them.
pub const STEPS_PER_SUBMIT: u32 = 256;

/// One stage of an integrator: the force passes before it evaluate f(y) at the stage's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Stage {
    pub integrator: Integrator,
    /// 0-based stage within the step, < `integrator.stages()`.
    pub index: u32,
}

impl Stage {
    /// The WGSL entry point in `shaders/integrate.wgsl`.
    pub fn entry_point(self) -> String {
        match self.integrator {
            Integrator::Euler | Integrator::SymplecticEuler => {
                format!("integrate_{}", self.integrator.name())
            }
            _ => format!("integrate_{}_{}", self.integrator.name(), self.index),
        }
    }
}

/// A compute pass over all particles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Pass {
    ClearForces,
    AccumulateGravity,
    AccumulateAttractors,
    AccumulateDrag,
    AccumulateSprings,
    /// Friction, then cancelling the pressing force, for particles touching a plane.
    ApplyPlaneContact,
    Integrate(Stage),
    /// Restitution response and putting penetrating particles back on the plane.
    ResolvePlaneCollisions,
    /// Flags the first non-finite position or velocity.
    CheckFinite,
}

/// A buffer a pass binds; the binding number is the same in every shader.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Buffer {
    Params,
    Particles,
    Forces,
    Attractors,
    Planes,
    SpringOffsets,
    SpringEntries,
    Base,
    Accum,
    Status,
    StepIndex,
}

impl Buffer {
    pub fn binding(self) -> u32 {
        self as u32
    }
    /// Bytes per element (the `layout` struct it holds).
    pub fn element_size(self) -> u64 {
        use crate::layout;
        use std::mem::size_of;
        (match self {
            Buffer::Params => size_of::<layout::Params>(),
            Buffer::Particles => size_of::<layout::Particle>(),
            Buffer::Forces => size_of::<[f32; 4]>(),
            Buffer::Attractors => size_of::<layout::Attractor>(),
            Buffer::Planes => size_of::<layout::Plane>(),
            Buffer::SpringOffsets => size_of::<u32>(),
            Buffer::SpringEntries => size_of::<layout::SpringEntry>(),
            Buffer::Base | Buffer::Accum => size_of::<layout::State>(),
            Buffer::Status => size_of::<layout::Status>(),
            Buffer::StepIndex => size_of::<layout::StepIndex>(),
        }) as u64
    }

    /// Elements this buffer holds for a scene of these sizes.
    pub fn element_count(self, counts: &Counts) -> u64 {
        match self {
            Buffer::Params | Buffer::Status => 1,
            Buffer::Particles | Buffer::Forces | Buffer::Base | Buffer::Accum => counts.particles,
            Buffer::Attractors => counts.attractors,
            Buffer::Planes => counts.planes,
            Buffer::SpringOffsets => counts.particles + 1,
            Buffer::SpringEntries => 2 * counts.springs,
            Buffer::StepIndex => STEPS_PER_SUBMIT as u64,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Buffer::Params => "params",
            Buffer::Particles => "particles",
            Buffer::Forces => "forces",
            Buffer::Attractors => "attractors",
            Buffer::Planes => "planes",
            Buffer::SpringOffsets => "spring_offsets",
            Buffer::SpringEntries => "spring_entries",
            Buffer::Base => "base",
            Buffer::Accum => "accum",
            Buffer::Status => "status",
            Buffer::StepIndex => "step_index",
        }
    }
}

/// The sizes of a scene that buffer sizes depend on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub particles: u64,
    pub springs: u64,
    pub attractors: u64,
    pub planes: u64,
}

impl Counts {
    pub fn of(scene: &Scene) -> Counts {
        Counts {
            particles: scene.particle_count() as u64,
            springs: scene.springs.len() as u64,
            attractors: scene.attractors.len() as u64,
            planes: scene.planes.len() as u64,
        }
    }
}

/// How a pass binds a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Uniform,
    /// A uniform bound with a dynamic offset (one slot per step of a submission).
    DynamicUniform,
    Read,
    ReadWrite,
}

impl Pass {
    /// How this pass binds `buffer` (one of `self.buffers()`).
    pub fn access(self, buffer: Buffer) -> Access {
        match (self, buffer) {
            (_, Buffer::Params) => Access::Uniform,
            (_, Buffer::StepIndex) => Access::DynamicUniform,
            (Pass::Integrate(_) | Pass::ResolvePlaneCollisions, Buffer::Particles) => {
                Access::ReadWrite
            }
            (_, Buffer::Particles) => Access::Read,
            (Pass::Integrate(_), Buffer::Forces) => Access::Read,
            (_, Buffer::Forces | Buffer::Base | Buffer::Accum | Buffer::Status) => {
                Access::ReadWrite
            }
            (
                _,
                Buffer::Attractors | Buffer::Planes | Buffer::SpringOffsets | Buffer::SpringEntries,
            ) => Access::Read,
        }
    }

    /// Shader file stem, CPU function name and pipeline label suffix.
    pub fn name(self) -> &'static str {
        match self {
            Pass::ClearForces => "clear_forces",
            Pass::AccumulateGravity => "accumulate_gravity",
            Pass::AccumulateAttractors => "accumulate_attractors",
            Pass::AccumulateDrag => "accumulate_drag",
            Pass::AccumulateSprings => "accumulate_springs",
            Pass::ApplyPlaneContact => "apply_plane_contact",
            Pass::Integrate(_) => "integrate",
            Pass::ResolvePlaneCollisions => "resolve_plane_collisions",
            Pass::CheckFinite => "check_finite",
        }
    }

    /// The WGSL entry point.
    pub fn entry_point(self) -> String {
        match self {
            Pass::Integrate(stage) => stage.entry_point(),
            other => other.name().to_string(),
        }
    }

    /// Pipeline label, `motes.<entry point>`.
    pub fn label(self) -> String {
        format!("motes.{}", self.entry_point())
    }

    /// The buffers this pass binds, in binding order.
    pub fn buffers(self) -> &'static [Buffer] {
        use Buffer::*;
        match self {
            Pass::ClearForces => &[Params, Forces],
            Pass::AccumulateGravity | Pass::AccumulateDrag => &[Params, Particles, Forces],
            Pass::AccumulateAttractors => &[Params, Particles, Forces, Attractors],
            Pass::AccumulateSprings => &[Params, Particles, Forces, SpringOffsets, SpringEntries],
            Pass::ApplyPlaneContact => &[Params, Particles, Forces, Planes],
            // The passes that write particles read `status` and do nothing once a step has gone
            // non-finite, so the state stays at that step (as the CPU engine's does).
            Pass::Integrate(s) => match (s.integrator, s.index) {
                (Integrator::Euler | Integrator::SymplecticEuler, _) => {
                    &[Params, Particles, Forces, Status]
                }
                (Integrator::Midpoint, _) => &[Params, Particles, Forces, Base, Status],
                (Integrator::Rk4, _) => &[Params, Particles, Forces, Base, Accum, Status],
            },
            Pass::ResolvePlaneCollisions => &[Params, Particles, Planes, Status],
            Pass::CheckFinite => &[Params, Particles, Status, StepIndex],
        }
    }
}

impl fmt::Display for Pass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.entry_point())
    }
}

/// The passes of one step, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub passes: Vec<Pass>,
    pub particle_count: u32,
    /// Equal sub-steps each step is split into (`[simulation] substeps`, resolved).
    pub substeps: u32,
}

impl Plan {
    /// Exactly the work the scene's effects need: a force pass per effect present, repeated
    /// before each integrator stage, then the collision response only when there are planes.
    pub fn for_scene(scene: &Scene) -> Plan {
        let mut forces = vec![Pass::ClearForces];
        if scene.gravity.is_some() {
            forces.push(Pass::AccumulateGravity);
        }
        if !scene.attractors.is_empty() {
            forces.push(Pass::AccumulateAttractors);
        }
        if scene.drag.is_some() {
            forces.push(Pass::AccumulateDrag);
        }
        if !scene.springs.is_empty() {
            forces.push(Pass::AccumulateSprings);
        }
        if !scene.planes.is_empty() {
            forces.push(Pass::ApplyPlaneContact);
        }
        let mut passes = Vec::new();
        for index in 0..scene.integrator.stages() {
            passes.extend_from_slice(&forces);
            passes.push(Pass::Integrate(Stage {
                integrator: scene.integrator,
                index,
            }));
        }
        if !scene.planes.is_empty() {
            passes.push(Pass::ResolvePlaneCollisions);
        }
        passes.push(Pass::CheckFinite);
        Plan {
            passes,
            particle_count: scene.particle_count() as u32,
            substeps: 1,
        }
    }

    /// A plan of exactly these passes (for tests and tools; scenes use [`Plan::for_scene`]).
    pub fn with_passes(passes: Vec<Pass>, particle_count: u32) -> Plan {
        Plan {
            passes,
            particle_count,
            substeps: 1,
        }
    }

    /// The uniform the passes see: the scene's, with the sub-step as `dt`.
    pub fn params(&self, scene: &Scene) -> crate::layout::Params {
        let mut params = scene.params();
        if self.substeps > 1 {
            params.dt = scene.dt / self.substeps as f32;
            params.rest_speed = scene.rest_speed_for(params.dt);
        }
        params
    }

    /// The distinct passes (one pipeline each), in first-use order.
    pub fn distinct_passes(&self) -> Vec<Pass> {
        let mut out: Vec<Pass> = Vec::new();
        for p in &self.passes {
            if !out.contains(p) {
                out.push(*p);
            }
        }
        out
    }

    /// Every buffer some pass binds.
    pub fn buffers(&self) -> Vec<Buffer> {
        let mut out: Vec<Buffer> = self
            .passes
            .iter()
            .flat_map(|p| p.buffers().iter().copied())
            .collect();
        out.sort();
        out.dedup();
        out
    }

    pub fn uses(&self, buffer: Buffer) -> bool {
        self.passes.iter().any(|p| p.buffers().contains(&buffer))
    }

    /// Workgroups (x, y) of every dispatch: one thread per particle, split over y when x
    /// would exceed the per-dimension limit.
    pub fn workgroups(&self) -> (u32, u32) {
        let groups = self.particle_count.div_ceil(WORKGROUP_SIZE).max(1);
        if groups <= MAX_GROUPS_PER_DIM {
            (groups, 1)
        } else {
            let y = groups.div_ceil(MAX_GROUPS_PER_DIM);
            (groups.div_ceil(y), y)
        }
    }
}

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (x, y) = self.workgroups();
        writeln!(
            f,
            "plan: {} passes per step over {} particles, workgroups {}x{} of {} threads",
            self.passes.len(),
            self.particle_count,
            x,
            y,
            WORKGROUP_SIZE
        )?;
        for (i, p) in self.passes.iter().enumerate() {
            let names: Vec<&str> = p.buffers().iter().map(|b| b.name()).collect();
            writeln!(
                f,
                "  {:>2}. {:<32} workgroups {}x{}  binds {}",
                i + 1,
                p.entry_point(),
                x,
                y,
                names.join(", ")
            )?;
        }
        Ok(())
    }
}
