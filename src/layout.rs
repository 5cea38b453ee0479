//! The memory layout shared by the CPU reference and the WGSL passes.
//!
//! Every struct here has a twin of the same name and field names in `shaders/common.wgsl`;
//! `tests/layout.rs` parses that file with naga and proves sizes and offsets agree. A WGSL
//! `vec3<f32>` is 16-byte aligned, so each `[f32; 3]` is followed by one 4-byte scalar.

use bytemuck::{Pod, Zeroable};

/// One particle: position x, velocity v and mass m of the seed's (x, v, F, m). The force lives
/// in its own buffer because it is rebuilt at every stage.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Particle {
    /// Metres.
    pub position: [f32; 3],
    /// 1/m in 1/kg; 0 for a pinned particle (infinite mass, never moves).
    pub inv_mass: f32,
    /// Metres per second.
    pub velocity: [f32; 3],
    /// Kilograms (the mass a pinned particle was given; forces use it, motion does not).
    pub mass: f32,
}

/// The integrator's saved state: y0 = (x, v) at the start of a step, or the weighted sum of
/// stage derivatives (dx, dv) for RK4.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct State {
    pub position: [f32; 3],
    pub pad0: f32,
    pub velocity: [f32; 3],
    pub pad1: f32,
}

/// A radial gravity source, precomputed for the kernels.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Attractor {
    /// Centre S, metres.
    pub center: [f32; 3],
    /// G * M, m^3/s^2.
    pub gm: f32,
    /// Squared minimum distance: no force when |S - x|^2 <= this.
    pub min_distance2: f32,
    /// Squared Plummer softening eps^2 (0: the plain inverse-square law).
    pub softening2: f32,
    pub pad0: f32,
    pub pad1: f32,
}

/// Contact band of a plane, in units of f32::EPSILON times the scale |x|_1 + |c|: a particle
/// touches a plane when N.x - c <= CONTACT_BAND * EPSILON * (|x|_1 + |c|). Putting a particle
/// back onto a tilted plane leaves N.x - c a few ulps of that scale away from zero (each
/// coordinate is rounded on its own); the seed's exact rule N.(x - P) <= 0 then misses the
/// contact in about half the steps, and the particle free-falls in them (no friction, no
/// cancelled normal force). `tests/physics` measures the residual at under 2 EPSILON of the
/// scale; 4 leaves room for the GPU's own rounding.
pub const CONTACT_BAND: f32 = 4.0;

/// A collision plane N . x = c (the seed's N . (X - P) = 0 with c = N . P, computed in f64 so
/// a far-away P costs no precision) with N a unit vector pointing outside.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Plane {
    /// Unit normal N, pointing outside.
    pub normal: [f32; 3],
    /// c = N . P, metres.
    pub offset: f32,
    /// Coefficient of restitution r in [0, 1].
    pub restitution: f32,
    /// Friction coefficient k_f >= 0.
    pub friction: f32,
    pub pad0: f32,
    pub pad1: f32,
}

impl Plane {
    /// Signed distance N.x - c of `x` from the plane (> 0 outside). Twin of `plane_depth` in
    /// `shaders/common.wgsl`, in the same order of operations.
    pub fn depth(&self, x: [f32; 3]) -> f32 {
        let n = self.normal;
        n[0] * x[0] + n[1] * x[1] + n[2] * x[2] - self.offset
    }

    /// The contact band at `x` (see [`CONTACT_BAND`]). Twin of `plane_band` in WGSL.
    pub fn band(&self, x: [f32; 3]) -> f32 {
        CONTACT_BAND * f32::EPSILON * (x[0].abs() + x[1].abs() + x[2].abs() + self.offset.abs())
    }

    /// A particle at `x` touches the plane: depth within the contact band.
    pub fn touches(&self, x: [f32; 3]) -> bool {
        self.depth(x) <= self.band(x)
    }
}

/// One spring as seen from one of its two particles, in that particle's CSR row.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SpringEntry {
    /// The particle at the other end.
    pub other: u32,
    /// Spring constant k_s, N/m.
    pub ks: f32,
    /// Damping constant k_d, N s/m.
    pub kd: f32,
    /// Rest length d_0, metres.
    pub rest_length: f32,
}

/// Per-scene constants, one uniform for every pass.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct Params {
    /// Homogeneous gravity g, m/s^2 (zero when the scene has none).
    pub gravity: [f32; 3],
    /// Seconds per step.
    pub dt: f32,
    /// Drag's environment velocity V, m/s.
    pub wind: [f32; 3],
    /// Drag coefficient k_d, kg/s.
    pub drag_kd: f32,
    pub particle_count: u32,
    pub attractor_count: u32,
    pub plane_count: u32,
    /// Rest speed base 4 |g| dt, m/s: a contact slower than rest_speed / (1 - min(r, 0.95))
    /// stops instead of bouncing.
    pub rest_speed: f32,
}

/// What the finite check found: the first step with a non-finite particle and the lowest id
/// in that step (WGSL: `atomic<u32>` for the first two). `u32::MAX` in `step` means nothing was found.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Pod, Zeroable)]
pub struct Status {
    pub step: u32,
    pub particle: u32,
    /// Step number of the first step in the current submission (written before each one).
    pub base_step: u32,
    pub pad0: u32,
}

impl Status {
    pub const CLEAR: Status = Status {
        step: u32::MAX,
        particle: u32::MAX,
        base_step: 0,
        pad0: 0,
    };
}

/// Which step of a submission a `check_finite` dispatch belongs to; one per 256-byte slot of
/// a uniform buffer, selected with a dynamic offset.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct StepIndex {
    pub index: u32,
    pub pad0: u32,
    pub pad1: u32,
    pub pad2: u32,
}
