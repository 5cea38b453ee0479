//! The general path of a fused kernel, particle by particle: a stage's force on one particle
//! (its terms in plan order), its update and collision response, and the finite checks. The
//! per-pass reference's functions, called in its order; every path of the fused kernels ends
//! here for the particles it does not take itself.

#![allow(clippy::too_many_arguments)]

use crate::layout::{Particle, State};
use crate::plan::Fused;
use crate::plan::Terms;
use crate::real::{Real, V3};
use crate::scene::Integrator;

use crate::engine::cpu::collide::resolve_particle;
use crate::engine::cpu::common::v3;
use crate::engine::cpu::integrators::{implicit_update, integrate_particle};
use crate::engine::cpu::terms::{term_force, Tables};

/// Particles per rayon task: enough work that a task's overhead does not show.
pub(super) const CHUNK: usize = 4096;

/// The stage's force on particle i, its terms summed in plan order from zero (or from the
/// stored force, `k.load`), the sum before the plane contact stored when `k.store`.
#[inline(always)]
pub(super) fn stage_force<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: &[Particle<T>],
    i: usize,
    stored: &mut State<T>,
) -> V3<T> {
    stage_force_with(t, k, input, i, stored, None)
}

/// [`stage_force`], its springs, when `springs` is given, the row's spring forces computed
/// beforehand ([`block_springs`]), added in row order as [`springs_force`] adds them.
#[inline(always)]
pub(super) fn stage_force_with<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: &[Particle<T>],
    i: usize,
    stored: &mut State<T>,
    springs: Option<&[V3<T>]>,
) -> V3<T> {
    let mut f = if k.load {
        v3(stored.position)
    } else {
        V3::zero()
    };
    // The rows of plan::TERMS in order, as the per-pass reference runs them; the sum of the
    // additive terms stored before the plane contact acts on it.
    for row in crate::plan::TERMS {
        if row.set == Terms::CONTACT && k.store {
            stored.position = f.to_array();
        }
        if !k.terms.contains(row.set) {
            continue;
        }
        f = match (row.set, springs) {
            (Terms::SPRINGS, Some(rowed)) => add_row(f, rowed),
            (term, _) => term_force(term, t, input, i, f),
        };
    }
    f
}

/// `f` plus a row's spring forces, one by one in row order (as [`springs_force`] adds them).
#[inline(always)]
pub(super) fn add_row<T: Real>(f: V3<T>, row: &[V3<T>]) -> V3<T> {
    let mut total = f;
    for force in row {
        total += *force;
    }
    total
}

/// The first particle of `block` not finite: a branch-free sweep that vectorizes, then the
/// search only when it found one.
#[inline(always)]
pub(super) fn first_non_finite<T: Real>(block: &[Particle<T>]) -> Option<usize> {
    let bad = block.iter().fold(false, |bad, p| {
        p.position
            .iter()
            .chain(&p.velocity)
            .fold(bad, |b, c| b | c.is_non_finite())
    });
    if bad {
        block.iter().position(|p| !finite(p))
    } else {
        None
    }
}

/// One particle's stage update from its force `f`: the integrator stage (or implicit
/// Euler's dv), then the collision response when the kernel resolves.
#[inline(always)]
pub(super) fn update<T: Real>(
    t: &Tables<T>,
    k: Fused,
    dv: &[V3<T>],
    i: usize,
    p: &Particle<T>,
    f: V3<T>,
    b: &mut State<T>,
    a: &mut State<T>,
) -> Particle<T> {
    let stage = k.stage.expect("a stage kernel");
    let mut next = *p;
    if p.inv_mass != T::ZERO {
        let (mut x, mut v) = if stage.integrator == Integrator::ImplicitEuler {
            implicit_update(
                stage.index,
                t.params.dt,
                v3(p.position),
                v3(p.velocity),
                dv[i],
                b,
            )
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
                v3(t.params.gravity),
                t.planes,
                x,
                v,
            );
        }
        next.position = x.to_array();
        next.velocity = v.to_array();
    }
    next
}

/// Position and velocity the same bits in both (so -0 and 0 differ, as they may in what
/// follows).
#[inline(always)]
pub(super) fn same_bits<T: Real>(a: &Particle<T>, b: &Particle<T>) -> bool {
    a.position
        .iter()
        .chain(&a.velocity)
        .zip(b.position.iter().chain(&b.velocity))
        .all(|(x, y)| x.bits() == y.bits())
}

/// Position and velocity finite (the test of [`super::passes::check_finite`]).
#[inline(always)]
pub(super) fn finite<T: Real>(p: &Particle<T>) -> bool {
    p.position
        .iter()
        .chain(&p.velocity)
        .all(|c| !c.is_non_finite())
}
