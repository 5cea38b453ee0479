//! The CPU engine's fused kernels, spread over every core with rayon: the same grouping of a
//! step's passes as the GPU's ([`Plan::fused_passes`]), each group one sweep over the particles
//! that calls the very functions the per-pass reference calls ([`super::passes`]), in the same
//! order, particle by particle. Only the distribution over threads differs from the serial
//! reference, so the two agree bit for bit (`tests/parity.rs`). A kernel whose terms read other
//! particles (springs) reads the stage's input and writes a second buffer, as on the GPU.
//!
//! [`Plan::fused_passes`]: crate::plan::Plan::fused_passes

use rayon::prelude::*;

use crate::layout::{Attractor, Params, Particle, Plane, SpringEntry, State};
use crate::plan::Fused;
use crate::plan::Terms;
use crate::real::{Real, V3};
use crate::scene::Integrator;

use super::passes::{
    attractor_force, contact_force, drag_force, gravity_force, integrate_particle,
    resolve_particle, set_force, springs_force, v3, Force,
};

/// Particles per rayon task: enough work that a task's overhead does not show.
const CHUNK: usize = 4096;

/// What a fused kernel reads: the scene's tables and the stage's input.
pub struct Tables<'a, T: Real> {
    pub params: &'a Params<T>,
    pub attractors: &'a [Attractor<T>],
    pub planes: &'a [Plane<T>],
    pub offsets: &'a [u32],
    pub entries: &'a [SpringEntry<T>],
}

/// The stage's force on particle i, its terms summed in plan order from zero (or from the
/// stored force, `k.load`), the sum before the plane contact stored when `k.store`.
#[inline(always)]
fn stage_force<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: &[Particle<T>],
    i: usize,
    stored: &mut State<T>,
) -> V3<T> {
    let terms = k.terms;
    let p = &input[i];
    let mut f = if k.load {
        v3(stored.position)
    } else {
        V3::zero()
    };
    if terms.contains(Terms::GRAVITY) {
        f = gravity_force(t.params, p, f);
    }
    if terms.contains(Terms::ATTRACTORS) {
        f = attractor_force(t.attractors, p, f);
    }
    if terms.contains(Terms::DRAG) {
        f = drag_force(t.params, p, f);
    }
    if terms.contains(Terms::SPRINGS) {
        f = springs_force(t.offsets, t.entries, input, i, f);
    }
    if k.store {
        stored.position = f.to_array();
    }
    if terms.contains(Terms::CONTACT) {
        f = contact_force(t.params, t.planes, p, f);
    }
    f
}

/// A kernel with no stage: the forces of the stage into `forces` (for the implicit solve),
/// or with `k.store` into the stored slot of `base` only (verlet's prologue).
pub fn forces<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: &[Particle<T>],
    forces: &mut [Force<T>],
    base: &mut [State<T>],
) {
    if k.store {
        base.par_iter_mut()
            .with_min_len(CHUNK)
            .enumerate()
            .for_each(|(i, b)| {
                stage_force(t, k, input, i, b);
            });
    } else {
        forces
            .par_iter_mut()
            .with_min_len(CHUNK)
            .enumerate()
            .for_each(|(i, f)| {
                let mut unused = State::default();
                set_force(f, stage_force(t, k, input, i, &mut unused))
            });
    }
}

/// A stage kernel: the force, the stage's update and (when `k.resolve`) the collision
/// response, from `input` into `output` (which may be the same particles when no term reads
/// another particle: then `input` is `None` and `output` is updated in place).
pub fn stage<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: Option<&[Particle<T>]>,
    output: &mut [Particle<T>],
    base: &mut [State<T>],
    accum: &mut [State<T>],
    dv: &[V3<T>],
) {
    let stage = k.stage.expect("a stage kernel");
    let g = v3(t.params.gravity);
    let update = |i: usize, p: &Particle<T>, f: V3<T>, b: &mut State<T>, a: &mut State<T>| {
        let mut next = *p;
        if p.inv_mass != T::ZERO {
            let (mut x, mut v) = if stage.integrator == Integrator::ImplicitEuler {
                let v = v3(p.velocity) + dv[i];
                (v3(p.position) + t.params.dt * v, v)
            } else {
                integrate_particle(
                    stage,
                    t.params.dt,
                    t.params.drag_kd,
                    p.inv_mass,
                    v3(p.position),
                    v3(p.velocity),
                    f * p.inv_mass,
                    b,
                    a,
                )
            };
            if k.resolve {
                (x, v) = resolve_particle(
                    t.params.dt,
                    t.params.rest_speed,
                    t.params.velocity_lag,
                    t.params.impact_time != 0,
                    g,
                    t.planes,
                    x,
                    v,
                );
            }
            next.position = x.to_array();
            next.velocity = v.to_array();
        }
        next
    };
    let implicit = stage.integrator == Integrator::ImplicitEuler;
    // The integrator's scratch is only touched by multi-stage methods; a dummy slot keeps the
    // zip simple for the others.
    let scratch = base.len() == output.len() && accum.len() == output.len();
    match input {
        Some(input) => {
            output
                .par_iter_mut()
                .with_min_len(CHUNK)
                .zip(base.par_iter_mut())
                .zip(accum.par_iter_mut())
                .enumerate()
                .for_each(|(i, ((out, b), a))| {
                    let p = &input[i];
                    let f = if implicit {
                        V3::zero()
                    } else {
                        stage_force(t, k, input, i, b)
                    };
                    *out = update(i, p, f, b, a);
                });
        }
        None => {
            assert!(scratch, "scratch sized to the particles");
            output
                .par_iter_mut()
                .with_min_len(CHUNK)
                .zip(base.par_iter_mut())
                .zip(accum.par_iter_mut())
                .enumerate()
                .for_each(|(i, ((out, b), a))| {
                    let p = *out;
                    let f = if implicit {
                        V3::zero()
                    } else {
                        stage_force(t, k, std::slice::from_ref(&p), 0, b)
                    };
                    *out = update(i, &p, f, b, a);
                });
        }
    }
}
