//! The integrators written once more, in f64, from their textbook formulas, for problems with no
//! matrix form (an orbit): the method's exact-arithmetic trajectory, so a test can bound an
//! engine by the method's own error on the problem (this trajectory against the closed form)
//! plus f32 rounding, and check the engine follows this method and not another.
#![allow(dead_code)]

use glam::DVec3;
use motes::Integrator;

/// One step of `integrator` for x' = v, v' = a(x, v).
pub fn step(
    integrator: Integrator,
    h: f64,
    x: DVec3,
    v: DVec3,
    a: &impl Fn(DVec3, DVec3) -> DVec3,
) -> (DVec3, DVec3) {
    #[allow(unreachable_patterns)]
    match integrator {
        Integrator::Euler => (x + h * v, v + h * a(x, v)),
        // Without springs or drag (the problems this reference serves: an orbit, a bounce)
        // implicit Euler's linearised solve is M dv = h f0: symplectic Euler.
        Integrator::SymplecticEuler | Integrator::ImplicitEuler => {
            let v1 = v + h * a(x, v);
            (x + h * v1, v1)
        }
        Integrator::Midpoint => {
            let (xm, vm) = (x + 0.5 * h * v, v + 0.5 * h * a(x, v));
            (x + h * vm, v + h * a(xm, vm))
        }
        Integrator::Rk4 => {
            let k1 = (v, a(x, v));
            let y2 = (x + 0.5 * h * k1.0, v + 0.5 * h * k1.1);
            let k2 = (y2.1, a(y2.0, y2.1));
            let y3 = (x + 0.5 * h * k2.0, v + 0.5 * h * k2.1);
            let k3 = (y3.1, a(y3.0, y3.1));
            let y4 = (x + h * k3.0, v + h * k3.1);
            let k4 = (y4.1, a(y4.0, y4.1));
            (
                x + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
                v + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
            )
        }
        // Kick-drift-kick. For forces of position only (the problems this serves) the stored
        // force the engine starts a step from is a(x, v) itself.
        Integrator::Verlet => {
            let vh = v + 0.5 * h * a(x, v);
            let x1 = x + h * vh;
            (x1, vh + 0.5 * h * a(x1, vh))
        }
        other => panic!("no f64 reference step for {}", other.name()),
    }
}

/// `n` steps; returns the state after each.
pub fn run(
    integrator: Integrator,
    h: f64,
    n: u64,
    x0: DVec3,
    v0: DVec3,
    a: impl Fn(DVec3, DVec3) -> DVec3,
) -> Vec<(DVec3, DVec3)> {
    let mut out = Vec::with_capacity(n as usize);
    let (mut x, mut v) = (x0, v0);
    for _ in 0..n {
        (x, v) = step(integrator, h, x, v, &a);
        out.push((x, v));
    }
    out
}
