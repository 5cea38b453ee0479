//! Linear test problems solved exactly. Per axis, x' = v, v' = k x + d v + b with constant
//! coefficients (gravity, drag with wind, a spring's relative coordinate). On the augmented
//! state y = (x, v, 1) the exact solution is y(t) = exp(t A) y0, and one step of each
//! integrator is a matrix M(h) on the same state, so a method's error on the problem is exactly
//! M(h)^n y0 - exp(n h A) y0: the integrator's error term with its constant, not only its
//! order. A test bounds an engine by that error plus an f32 rounding floor.
#![allow(dead_code)]

use motes::Integrator;

pub type M3 = [[f64; 3]; 3];

pub const IDENTITY: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// x' = v, v' = k x + d v + b.
pub fn system(k: f64, d: f64, b: f64) -> M3 {
    [[0.0, 1.0, 0.0], [k, d, b], [0.0, 0.0, 0.0]]
}

pub fn mul(a: &M3, b: &M3) -> M3 {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

pub fn scale(a: &M3, s: f64) -> M3 {
    a.map(|row| row.map(|v| v * s))
}

pub fn add(a: &M3, b: &M3) -> M3 {
    let mut out = *a;
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] += b[i][j];
        }
    }
    out
}

pub fn apply(a: &M3, y: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * y[k]).sum())
}

pub fn pow(a: &M3, mut n: u64) -> M3 {
    let (mut base, mut out) = (*a, IDENTITY);
    while n > 0 {
        if n & 1 == 1 {
            out = mul(&out, &base);
        }
        base = mul(&base, &base);
        n >>= 1;
    }
    out
}

/// exp(t A) by scaling and squaring with a 20-term Taylor series (f64-exact for these sizes).
pub fn expm(a: &M3, t: f64) -> M3 {
    let norm: f64 = a
        .iter()
        .map(|row| row.iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
        * t.abs();
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as u32
    } else {
        0
    };
    let x = scale(a, t / 2f64.powi(squarings as i32));
    let (mut term, mut sum) = (IDENTITY, IDENTITY);
    for k in 1..=20 {
        term = scale(&mul(&term, &x), 1.0 / k as f64);
        sum = add(&sum, &term);
    }
    for _ in 0..squarings {
        sum = mul(&sum, &sum);
    }
    sum
}

/// One step of `integrator` (as `cpu::integrate` does it) on the linear system `a`, as a matrix.
pub fn step_matrix(integrator: Integrator, h: f64, a: &M3) -> M3 {
    let ha = scale(a, h);
    let taylor = |degree: u32| {
        let (mut term, mut sum) = (IDENTITY, IDENTITY);
        for k in 1..=degree {
            term = scale(&mul(&term, &ha), 1.0 / k as f64);
            sum = add(&sum, &term);
        }
        sum
    };
    #[allow(unreachable_patterns)]
    match integrator {
        // y1 = y0 + h f(y0).
        Integrator::Euler => taylor(1),
        // v1 = v0 + h a(x0, v0), then x1 = x0 + h v1.
        Integrator::SymplecticEuler => {
            let (k, d, b) = (a[1][0], a[1][1], a[1][2]);
            let v_row = [h * k, 1.0 + h * d, h * b];
            let x_row = [1.0 + h * v_row[0], h * v_row[1], h * v_row[2]];
            [x_row, v_row, [0.0, 0.0, 1.0]]
        }
        // y1 = y0 + h f(y0 + h/2 f(y0)) and classic RK4: the Taylor polynomials of exp(hA).
        Integrator::Midpoint => taylor(2),
        Integrator::Rk4 => taylor(4),
        // Backward Euler, which Baraff and Witkin's linearisation is exactly on a linear
        // problem: v1 = v0 + h (k x1 + d v1 + b) with x1 = x0 + h v1, so
        // v1 = (h k x0 + v0 + h b) / (1 - h d - h^2 k).
        Integrator::ImplicitEuler => {
            let (k, d, b) = (a[1][0], a[1][1], a[1][2]);
            let den = 1.0 - h * d - h * h * k;
            let v_row = [h * k / den, 1.0 / den, h * b / den];
            let x_row = [1.0 + h * v_row[0], h * v_row[1], h * v_row[2]];
            [x_row, v_row, [0.0, 0.0, 1.0]]
        }
        // Velocity Verlet with the velocity term taken as linear drag (implicitly, as the
        // engine's closing kick does): the stored force is the one at (x0, v0), so
        // v' = v0 + h/2 (k x0 + d v0 + b), x1 = x0 + h v', and
        // v1 = (v' + h/2 (k x1 + b)) / (1 - h d / 2).
        Integrator::Verlet => {
            let (k, d, b) = (a[1][0], a[1][1], a[1][2]);
            let half = 0.5 * h;
            let vh = [half * k, 1.0 + half * d, half * b];
            let x1 = [1.0 + h * vh[0], h * vh[1], h * vh[2]];
            let den = 1.0 - half * d;
            let v1 = [0, 1, 2].map(|j| (vh[j] + half * (k * x1[j] + [0.0, 0.0, b][j])) / den);
            [x1, v1, [0.0, 0.0, 1.0]]
        }
        other => panic!("no step matrix for {}", other.name()),
    }
}

/// Where the velocity term d v of a linear system comes from, which decides how verlet takes
/// it: linear drag in its implicit closing kick, spring damping explicitly at the half step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Damping {
    Drag,
    Spring,
}

/// (x, v) after `n` steps of `integrator` in exact arithmetic, the velocity term taken as
/// `damping` says (only verlet tells them apart). Verlet with spring damping carries its
/// stored force a(x1, v') from step to step, which no matrix on (x, v) holds, so it is
/// iterated.
#[allow(clippy::too_many_arguments)]
pub fn method_solution_with(
    integrator: Integrator,
    damping: Damping,
    h: f64,
    n: u64,
    a: &M3,
    x0: f64,
    v0: f64,
) -> (f64, f64) {
    if integrator != Integrator::Verlet || damping == Damping::Drag || a[1][1] == 0.0 {
        return method_solution(integrator, h, n, a, x0, v0);
    }
    let (k, d, b) = (a[1][0], a[1][1], a[1][2]);
    let (mut x, mut v) = (x0, v0);
    let mut acc = k * x + d * v + b;
    for _ in 0..n {
        let vh = v + 0.5 * h * acc;
        x += h * vh;
        acc = k * x + d * vh + b;
        v = vh + 0.5 * h * acc;
    }
    (x, v)
}

/// (x, v) after `n` steps of `integrator` in exact arithmetic.
pub fn method_solution(
    integrator: Integrator,
    h: f64,
    n: u64,
    a: &M3,
    x0: f64,
    v0: f64,
) -> (f64, f64) {
    let y = apply(&pow(&step_matrix(integrator, h, a), n), [x0, v0, 1.0]);
    (y[0], y[1])
}

/// The exact (x, v) at time t.
pub fn exact_solution(a: &M3, t: f64, x0: f64, v0: f64) -> (f64, f64) {
    let y = apply(&expm(a, t), [x0, v0, 1.0]);
    (y[0], y[1])
}

/// |method - exact| for x and v after n steps: the integrator's own error on this problem.
pub fn method_error(
    integrator: Integrator,
    h: f64,
    n: u64,
    a: &M3,
    x0: f64,
    v0: f64,
) -> (f64, f64) {
    let (xm, vm) = method_solution(integrator, h, n, a, x0, v0);
    let (xe, ve) = exact_solution(a, n as f64 * h, x0, v0);
    ((xm - xe).abs(), (vm - ve).abs())
}

/// The largest infinity norm of M^k for k = 0..=n: how much the method can amplify an error
/// made during the run.
pub fn max_power_norm(m: &M3, n: u64) -> f64 {
    let norm = |a: &M3| {
        a.iter()
            .map(|row| row.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    let (mut p, mut worst) = (IDENTITY, 1.0f64);
    for _ in 0..n {
        p = mul(&p, m);
        worst = worst.max(norm(&p));
    }
    worst
}

/// The rotation per step of the (x, v) block of a step matrix: the argument of its complex
/// eigenvalues (an oscillating method's phase advance per step).
pub fn rotation_angle(m: &M3) -> f64 {
    let (a, b, c, d) = (m[0][0], m[0][1], m[1][0], m[1][1]);
    let trace = a + d;
    let det = a * d - b * c;
    let disc = det - trace * trace / 4.0;
    assert!(disc > 0.0, "the method does not oscillate");
    disc.sqrt().atan2(trace / 2.0)
}
