//! The rk45 tableau and controller constants both engines use, each an f32 (the GPU kernel
//! generator writes the same bits into WGSL: `engine::gpu::wgsl::rk45_constants`); the
//! method and its controller are described in `engine::cpu::integrators::rk45`.

/// a_(s+2, j) as (numerator, denominator), row s = 0..6 (stage states y_2 .. y_7 = y1).
pub const A: [[(f32, f32); 6]; 6] = [
    [
        (1.0, 5.0),
        (0.0, 1.0),
        (0.0, 1.0),
        (0.0, 1.0),
        (0.0, 1.0),
        (0.0, 1.0),
    ],
    [
        (3.0, 40.0),
        (9.0, 40.0),
        (0.0, 1.0),
        (0.0, 1.0),
        (0.0, 1.0),
        (0.0, 1.0),
    ],
    [
        (44.0, 45.0),
        (-56.0, 15.0),
        (32.0, 9.0),
        (0.0, 1.0),
        (0.0, 1.0),
        (0.0, 1.0),
    ],
    [
        (19372.0, 6561.0),
        (-25360.0, 2187.0),
        (64448.0, 6561.0),
        (-212.0, 729.0),
        (0.0, 1.0),
        (0.0, 1.0),
    ],
    [
        (9017.0, 3168.0),
        (-355.0, 33.0),
        (46732.0, 5247.0),
        (49.0, 176.0),
        (-5103.0, 18656.0),
        (0.0, 1.0),
    ],
    [
        (35.0, 384.0),
        (0.0, 1.0),
        (500.0, 1113.0),
        (125.0, 192.0),
        (-2187.0, 6784.0),
        (11.0, 84.0),
    ],
];

/// b_j - b*_j, j = 1..7: the fifth-order weights (A's last row, b_7 = 0) less the fourth's
/// (5179/57600, 0, 7571/16695, 393/640, -92097/339200, 187/2100, 1/40).
pub const E: [(f32, f32); 7] = [
    (71.0, 57600.0),
    (0.0, 1.0),
    (-71.0, 16695.0),
    (71.0, 1920.0),
    (-17253.0, 339200.0),
    (22.0, 525.0),
    (-1.0, 40.0),
];

/// The controller's safety factor: the next step aims at an error norm of SAFETY^5 (0.03),
/// not 1. The usual 0.9 (norm 0.59) lets each of an orbit's 20 to 45 steps leave a local
/// error near rtol |y|, and they add up to 34 to 60 rtol at the end of one period (measured);
/// 0.5 keeps the end error within 5 rtol for 1.5 times the steps and almost no rejections
/// (docs/physics.md, "Adaptive Dormand-Prince").
pub const SAFETY: f64 = 0.5;

/// The step-size factors 2^(k/8), k = -18..=18.
pub const FACTORS: usize = 37;

/// A coefficient as the f32 both engines use: the fraction in f64, rounded once.
pub fn coefficient((num, den): (f32, f32)) -> f32 {
    (num as f64 / den as f64) as f32
}

/// The factor 2^(k/8) of table entry `k` (0..FACTORS), and its test constant
/// c = (2^(k/8) / SAFETY)^10: the factor is allowed when c m <= 1.
pub fn factor(k: usize) -> (f32, f32) {
    let e = k as f64 - 18.0;
    let f = 2f64.powf(e / 8.0);
    (f as f32, (f / SAFETY).powi(10) as f32)
}

/// The smallest step, as a fraction of dt: an attempt at it is accepted whatever its error.
pub const H_FLOOR: f32 = 1.0 / 16_777_216.0;

/// Slot `j` (0..7) of particle `i` in the stage buffer: k_(j+1) as (dx/dt, dv/dt) = (v, a);
/// slot 6's `pad0` holds the particle's error sum. Slot-major, as on the GPU.
pub fn slot(j: usize, i: usize, n: usize) -> usize {
    j * n + i
}
