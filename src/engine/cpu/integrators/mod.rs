//! The integrators' stage updates (`shaders/integrators/integrate.wgsl`): each explicit
//! stage's update of a particle, and implicit Euler's update from the solved dv; rk45's
//! stages, error estimate and controller are in [`rk45`] (`rk45.wgsl`).

#![allow(clippy::too_many_arguments)]

pub mod rk45;

use crate::engine::cpu::common::{force, v3, Force};
use crate::layout::{Params, Particle, State};
use crate::plan::Stage;
use crate::real::{Real, V3};
use crate::scene::Integrator;

pub(super) fn state<T: Real>(x: V3<T>, v: V3<T>) -> State<T> {
    State {
        position: x.to_array(),
        pad0: T::ZERO,
        velocity: v.to_array(),
        pad1: T::ZERO,
    }
}

/// One integrator stage: a = F/m, then the stage's update of (x, v). Pinned particles
/// (inverse mass 0) are never written.
pub fn integrate<T: Real>(
    stage: Stage,
    params: &Params<T>,
    particles: &mut [Particle<T>],
    forces: &[Force<T>],
    base: &mut [State<T>],
    accum: &mut [State<T>],
) {
    for (i, p) in particles.iter_mut().enumerate() {
        if p.inv_mass == T::ZERO {
            continue;
        }
        let (x, v) = integrate_particle(
            stage,
            params.dt,
            params.drag_kd,
            p.inv_mass,
            v3(p.position),
            v3(p.velocity),
            force(&forces[i]) * p.inv_mass,
            &mut base[i],
            &mut accum[i],
        );
        p.position = x.to_array();
        p.velocity = v.to_array();
    }
}

/// One particle's stage update (see [`integrate`]); the twin of `integrate.wgsl`'s entry
/// points.
#[inline(always)]
pub fn integrate_particle<T: Real>(
    stage: Stage,
    dt: T,
    drag_kd: T,
    inv_mass: T,
    x: V3<T>,
    v: V3<T>,
    a: V3<T>,
    base: &mut State<T>,
    accum: &mut State<T>,
) -> (V3<T>, V3<T>) {
    let half = T::from_f32(0.5) * dt;
    let sixth = dt / T::from_f32(6.0);
    let two = T::from_f32(2.0);
    match (stage.integrator, stage.index) {
        (Integrator::Euler, _) => (x + dt * v, v + dt * a),
        (Integrator::SymplecticEuler, _) => {
            let nv = v + dt * a;
            (x + dt * nv, nv)
        }
        (Integrator::Midpoint, 0) => {
            *base = state(x, v);
            (x + half * v, v + half * a)
        }
        (Integrator::Midpoint, _) => (v3(base.position) + dt * v, v3(base.velocity) + dt * a),
        (Integrator::Rk4, 0) => {
            *base = state(x, v);
            *accum = state(v, a);
            (x + half * v, v + half * a)
        }
        (Integrator::Rk4, 1 | 2) => {
            *accum = state(v3(accum.position) + two * v, v3(accum.velocity) + two * a);
            let h = if stage.index == 1 { half } else { dt };
            (v3(base.position) + h * v, v3(base.velocity) + h * a)
        }
        (Integrator::Rk4, _) => (
            v3(base.position) + sixth * (v3(accum.position) + v),
            v3(base.velocity) + sixth * (v3(accum.velocity) + a),
        ),
        // Kick-drift with the stored force (a): v' = v + h/2 a, x1 = x + h v'.
        (Integrator::Verlet, 0) => {
            let nv = v + half * a;
            (x + dt * nv, nv)
        }
        // The closing kick with the force at (x1, v'). Linear drag F = kd (W - v) is taken
        // implicitly, v1 = v' + h/2 (a_other + c (W - v1)) with c = kd/m, which solves to
        // v1 = (v' + h/2 (a + c v')) / (1 + h c / 2); the stored force is corrected to the
        // drag at v1, F + kd (v' - v1), for the next kick-drift.
        (Integrator::Verlet, _) => {
            let c = drag_kd * inv_mass;
            let nv = (v + half * (a + c * v)) / (T::ONE + half * c);
            base.position = (v3(base.position) + drag_kd * (v - nv)).to_array();
            (x, nv)
        }
        (Integrator::ImplicitEuler, _) => {
            unreachable!("implicit_euler integrates with the solve's dv (integrate_implicit)")
        }
        (Integrator::Rk45, _) => {
            unreachable!("rk45's stages read its stage buffer and controller (cpu::rk45)")
        }
    }
}

/// `implicit_euler`'s update with the solve's dv (`stage_implicit_euler*` in WGSL), stage by
/// stage: 0, the linearised step, v1 = v0 + dv, x1 = x0 + h v1; 1, the same keeping (x0, v0)
/// in `base` for the Newton corrections; 2, a correction, v = v_k + delta,
/// x = x0 + h v. Pinned particles are never written.
pub fn implicit_update<T: Real>(
    index: u32,
    h: T,
    x: V3<T>,
    v: V3<T>,
    dv: V3<T>,
    base: &mut State<T>,
) -> (V3<T>, V3<T>) {
    let nv = v + dv;
    match index {
        0 => (x + h * nv, nv),
        1 => {
            *base = State {
                position: x.to_array(),
                pad0: T::ZERO,
                velocity: v.to_array(),
                pad1: T::ZERO,
            };
            (x + h * nv, nv)
        }
        _ => (v3(base.position) + h * nv, nv),
    }
}

/// [`implicit_update`] over the particles (the per-pass reference).
pub fn integrate_implicit<T: Real>(
    index: u32,
    params: &Params<T>,
    particles: &mut [Particle<T>],
    base: &mut [State<T>],
    dv: &[V3<T>],
) {
    for ((p, dv), b) in particles.iter_mut().zip(dv).zip(base) {
        if p.inv_mass == T::ZERO {
            continue;
        }
        let (x, v) = implicit_update(index, params.dt, v3(p.position), v3(p.velocity), *dv, b);
        p.position = x.to_array();
        p.velocity = v.to_array();
    }
}
