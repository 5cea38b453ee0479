// Shared definitions, first in every module. Each struct is the twin of the Rust struct of the
// same name in src/layout.rs (tests/layout.rs proves sizes and offsets agree). The bindings are
// not here: the kernel generator (src/engine/gpu/wgsl.rs) declares each module's from the
// plan (`Buffer::binding`, `Pass::access`), so that the term functions below it can be
// composed into per-pass and fused kernels alike.

const WORKGROUP_SIZE: u32 = 64u;

struct Particle {
    position: vec3<f32>,
    inv_mass: f32,
    velocity: vec3<f32>,
    mass: f32,
}

struct State {
    position: vec3<f32>,
    pad0: f32,
    velocity: vec3<f32>,
    pad1: f32,
}

struct Attractor {
    center: vec3<f32>,
    gm: f32,
    min_distance2: f32,
    softening2: f32,
    pad0: f32,
    pad1: f32,
}

struct Plane {
    normal: vec3<f32>,
    offset: f32,
    restitution: f32,
    friction: f32,
    pad0: f32,
    pad1: f32,
}

struct SpringEntry {
    other: u32,
    ks: f32,
    kd: f32,
    rest_length: f32,
}

struct Params {
    gravity: vec3<f32>,
    dt: f32,
    wind: vec3<f32>,
    drag_kd: f32,
    particle_count: u32,
    attractor_count: u32,
    plane_count: u32,
    rest_speed: f32,
    cg_tolerance: f32,
    cg_max_iterations: u32,
    partial_count: u32,
    velocity_lag: f32,
    // 1: the collision response acts at the time of impact (layout::Params::impact_time).
    impact_time: u32,
    // rk45's tolerance, and the particles its error norm averages over.
    rtol: f32,
    atol: f32,
    moving: u32,
    // implicit_euler: CG's f32 residual floor (Scene::solve_floor), block descent's sweeps.
    cg_floor: f32,
    descent_iterations: u32,
    pad0: u32,
    pad1: u32,
}

struct Status {
    step: atomic<u32>,
    particle: atomic<u32>,
    base_step: u32,
    // 0: a non-finite value; 1: implicit_euler's solve did not converge (layout::Status).
    reason: u32,
}

// One particle's vectors of implicit_euler's conjugate-gradient solve.
struct CgRow {
    dv: vec4<f32>,
    r: vec4<f32>,
    p: vec4<f32>,
    q: vec4<f32>,
    b: vec4<f32>,
    pinv: vec4<f32>,
    pinv_off: vec4<f32>,
    b_step: vec4<f32>,
}

// The solve's scalars and the run's totals.
struct SolveState {
    bb: f32,
    rz: f32,
    alpha: f32,
    beta: f32,
    rr: f32,
    iterations: u32,
    converged: u32,
    solves: u32,
    total_iterations: u32,
    max_iterations: u32,
    failed_residual: f32,
    accepted: u32,
    best_rr: f32,
    stalls: u32,
    change: f32,
    bound2: f32,
    cold: u32,
    tol2: f32,
    forcing2: f32,
}

struct StepIndex {
    index: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

// A particle's new (x, v), as the stage and collision functions return it.
struct StageOut {
    x: vec3<f32>,
    v: vec3<f32>,
}

// One thread per particle; dispatches wider than 65535 workgroups fold into y.
fn particle_index(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * WORKGROUP_SIZE;
}

// [interaction]'s constants (layout::InteractionParams).
struct InteractionParams {
    range: f32,
    range2: f32,
    cell_scale: f32,
    // 0: soft_sphere; 1: sph; 2: wcsph.
    kind: u32,
    stiffness: f32,
    damping: f32,
    rest_density: f32,
    viscosity: f32,
    negative_pressure: u32,
    density_coeff: f32,
    grad_coeff: f32,
    lap_coeff: f32,
    slots: u32,
    // wcsph (layout::InteractionParams): c0, Tait's B, 1 / c0^2, delta h c0, alpha h c0,
    // 4 nu, eta^2, the kernel (0: Wendland C2; 1: spiky; 2: poly6) and its gradient's
    // coefficient.
    sound_speed: f32,
    tait_b: f32,
    inv_c02: f32,
    diffusion: f32,
    alpha_hc: f32,
    nu4: f32,
    eta2: f32,
    kernel: u32,
    kernel_coeff: f32,
    pad0: u32,
}

// rk45's controller (layout::Control).
struct Control {
    h: f32,
    t: f32,
    msq: f32,
    h_min: f32,
    h_max: f32,
    intervals: u32,
    wanted: u32,
    idle: u32,
    outcome: u32,
    clipped: u32,
    accepted: u32,
    rejected: u32,
}
