//! The force terms (`shaders/terms/`): clearing, gravity, attractors, drag, springs, the
//! stored force of verlet, and the plane contact force (friction, then the pressing force
//! cancelled), each in its WGSL twin's order of operations; the pair forces of
//! `[interaction]` and the SPH density are in [`interaction`]
//! (`accumulate_interaction.wgsl`, `sph_density.wgsl`).

// The per-particle functions take what their WGSL twins take, argument for argument.
#![allow(clippy::too_many_arguments)]

pub mod fluid;
pub mod interaction;

use crate::engine::cpu::collide::*;
use crate::engine::cpu::common::{force, set_force, v3, Force};
use crate::layout::{reach, Attractor, Params, Particle, Plane, SpringEntry, State};
use crate::plan::Terms;
use crate::real::{Real, V3};

/// What the force terms read: the scene's tables (and the stage's input, passed beside them).
pub struct Tables<'a, T: Real> {
    pub params: &'a Params<T>,
    pub attractors: &'a [Attractor<T>],
    pub planes: &'a [Plane<T>],
    pub offsets: &'a [u32],
    pub entries: &'a [SpringEntry<T>],
}

/// One particle's force term `term` (a row of `plan::TERMS`) on particle `i` of `input`, added
/// to `f`: the term's CPU function, which the per-pass reference ([`accumulate_term`]) and the
/// fused kernels' `stage_force` both call. `[interaction]`'s term reads the neighbour grid and
/// is the interaction pass's own (`engine::cpu::terms::interaction`).
#[inline(always)]
pub fn term_force<T: Real>(
    term: Terms,
    t: &Tables<T>,
    input: &[Particle<T>],
    i: usize,
    f: V3<T>,
) -> V3<T> {
    match term {
        Terms::GRAVITY => gravity_force(t.params, &input[i], f),
        Terms::ATTRACTORS => attractor_force(t.attractors, &input[i], f),
        Terms::DRAG => drag_force(t.params, &input[i], f),
        Terms::SPRINGS => springs_force(t.offsets, t.entries, input, i, f),
        Terms::CONTACT => contact_force(t.params, t.planes, &input[i], f),
        other => unreachable!("{other:?} is not a per-particle term of the tables"),
    }
}

/// A force pass of the per-pass reference: [`term_force`] of `term` added to every particle's
/// force.
pub fn accumulate_term<T: Real>(
    term: Terms,
    t: &Tables<T>,
    particles: &[Particle<T>],
    forces: &mut [Force<T>],
) {
    for (i, f) in forces.iter_mut().enumerate() {
        set_force(f, term_force(term, t, particles, i, force(f)));
    }
}

/// F = 0 for every particle.
pub fn clear_forces<T: Real>(forces: &mut [Force<T>]) {
    forces.fill([T::ZERO; 4]);
}

/// F = the force the last step stored (verlet's kick-drift starts from it).
pub fn load_forces<T: Real>(base: &[State<T>], forces: &mut [Force<T>]) {
    for (f, b) in forces.iter_mut().zip(base) {
        set_force(f, v3(b.position));
    }
}

/// The force so far into the stored slot (`base`'s position) for the next step (verlet).
pub fn store_forces<T: Real>(forces: &[Force<T>], base: &mut [State<T>]) {
    for (b, f) in base.iter_mut().zip(forces) {
        b.position = force(f).to_array();
    }
}

/// F += m g (`accumulate_gravity`, `gravity_force` in WGSL).
#[inline(always)]
pub fn gravity_force<T: Real>(params: &Params<T>, p: &Particle<T>, f: V3<T>) -> V3<T> {
    f + p.mass * v3(params.gravity)
}

/// F += G M m (S - x) / |S - x|^3, or the Plummer form (|S - x|^2 + eps^2)^(3/2) when
/// softened; nothing within the minimum distance (`accumulate_attractors`, `attractor_force`
/// in WGSL).
#[inline(always)]
pub fn attractor_force<T: Real>(attractors: &[Attractor<T>], p: &Particle<T>, f: V3<T>) -> V3<T> {
    let mut total = f;
    for a in attractors {
        let r = v3(a.center) - v3(p.position);
        let r2 = r.dot(r);
        if r2 > a.min_distance2 {
            let s2 = r2 + a.softening2;
            let inv = T::ONE / (s2 * s2.sqrt());
            total += (a.gm * p.mass * inv) * r;
        }
    }
    total
}

/// F += kd (V - v) (`accumulate_drag`, `drag_force` in WGSL).
#[inline(always)]
pub fn drag_force<T: Real>(params: &Params<T>, p: &Particle<T>, f: V3<T>) -> V3<T> {
    f + params.drag_kd * (v3(params.wind) - v3(p.velocity))
}

/// The damped Hooke force on `me` from one spring to `other`,
/// -(ks (|d| - d0) + kd d'.d/|d|) d/|d| with d = x_me - x_other, d' = v_me - v_other; seen from
/// the other end the same formula gives exactly its negation. A zero-length spring gives none.
#[inline(always)]
pub fn spring_force<T: Real>(e: &SpringEntry<T>, me: &Particle<T>, other: &Particle<T>) -> V3<T> {
    spring_force_of(
        e,
        v3(me.position) - v3(other.position),
        v3(me.velocity) - v3(other.velocity),
    )
}

/// [`spring_force`] from d = x_me - x_other and d' = v_me - v_other.
#[inline(always)]
pub fn spring_force_of<T: Real>(e: &SpringEntry<T>, d: V3<T>, ddot: V3<T>) -> V3<T> {
    let len = d.dot(d).sqrt();
    if len > T::ZERO {
        let dir = d / len;
        let magnitude = e.ks * (len - e.rest_length) + e.kd * ddot.dot(dir);
        -(magnitude * dir)
    } else {
        V3::zero()
    }
}

/// Each particle gathers the force of each of its springs from its CSR row, in row order
/// (`accumulate_springs`, `spring_force` in WGSL): its CSR row's springs, in
/// order, the other ends read from `particles`.
#[inline(always)]
pub fn springs_force<T: Real>(
    offsets: &[u32],
    entries: &[SpringEntry<T>],
    particles: &[Particle<T>],
    i: usize,
    f: V3<T>,
) -> V3<T> {
    let me = &particles[i];
    let mut total = f;
    for e in &entries[offsets[i] as usize..offsets[i + 1] as usize] {
        total += spring_force(e, me, &particles[e.other as usize]);
    }
    total
}

/// For each plane the particle rests on ([`Plane::in_contact`]: N.x - c within the contact band)
/// and presses into (N.F < 0): Coulomb friction with the seed's one coefficient, then the
/// normal component of F is cancelled (`apply_plane_contact`, `contact_force` in WGSL). The
/// friction that would stop the tangential motion within one step is
/// F_stop = -(F_t + m v_par / dt), F_t the tangential force. When |F_stop| <= k_f |N.F| it is
/// applied whole (the particle sticks: a box on a slope shallower than its friction angle
/// stays put, and a sliding one stops instead of reversing); otherwise the seed's sliding
/// friction k_f (N.F) v_par/|v_par| acts (against F_t when v_par = 0). The plane pushes back
/// only as far as the particle does not leave it: with an outward normal velocity v_n > 0 the
/// cancelled force is reduced by up to m v_n / dt, so that rounding noise in v_n (which
/// projection onto the plane never removes) is stopped within a step, while a particle leaving
/// faster (a bounce) feels the whole pressing force.
///
/// Every plane's contact on one particle's force. The planes that push are found first
/// ([`contact_support`]); one plane acts as [`plane_contact_force`] says, two meeting in a
/// crease as [`crease_contact_force`] does. At a corner of three or more planes the force is
/// cancelled whole.
#[inline(always)]
pub fn contact_force<T: Real>(
    params: &Params<T>,
    planes: &[Plane<T>],
    p: &Particle<T>,
    total: V3<T>,
) -> V3<T> {
    let reach = reach(params.dt, p.velocity);
    // Free flight, the common case: no plane in contact, and `contact_support` would find
    // every force feasible (Free) after its square roots; the same answer, without them.
    if !planes.iter().any(|pl| pl.in_contact(p.position, reach)) {
        return total;
    }
    let lead = (p.mass / params.dt) * v3(p.velocity);
    match contact_support(planes, p.position, reach, lead, total) {
        Support::Free => total,
        Support::One(k) => plane_contact_force(params, &planes[k], p, total),
        Support::Two(i, j) => crease_contact_force(&planes[i], &planes[j], lead, total),
        Support::Corner => V3::zero(),
    }
}

/// Two planes' contact in a crease: the force left is [`crease_point`] F' (F's part along
/// the line, and each plane's normal part at its release -b), and the planes push with
/// N_i n_i + N_j n_j = F' - F (N_i, N_j >= 0 from the 2 x 2 system of the two normals).
/// Coulomb friction then acts along the line as on one plane ([`plane_contact_force`]), with
/// the limit k_i N_i + k_j N_j and the velocity's part along the line.
#[inline(always)]
pub fn crease_contact_force<T: Real>(
    pi: &Plane<T>,
    pj: &Plane<T>,
    lead: V3<T>,
    total: V3<T>,
) -> V3<T> {
    let (ni, nj) = (v3(pi.normal), v3(pj.normal));
    let line = ni.cross(nj);
    let u = line / line.length();
    let held = crease_point(ni, nj, u, total, release(pi, lead), release(pj, lead));
    let push = held - total;
    let cos = ni.dot(nj);
    let det = T::ONE - cos * cos;
    let (ri, rj) = (ni.dot(push), nj.dot(push));
    let n_i = ((ri - cos * rj) / det).max(T::ZERO);
    let n_j = ((rj - cos * ri) / det).max(T::ZERO);
    // lead = m v / dt: the part along the line is what stops the sliding within the step.
    let lead_line = u.dot(lead) * u;
    let stop = -(u.dot(held) * u + lead_line);
    let limit = pi.friction * n_i + pj.friction * n_j;
    held + coulomb(stop, limit, lead_line)
}

/// Coulomb friction with one coefficient, as a force to add: `stop` (the force that would
/// stop the tangential motion within the step) whole when |stop| <= `limit` (sticking), else
/// `limit` against `slide` (the tangential motion's direction), or along `stop` when there
/// is none.
#[inline(always)]
pub(super) fn coulomb<T: Real>(stop: V3<T>, limit: T, slide: V3<T>) -> V3<T> {
    let stop_len = stop.dot(stop).sqrt();
    let speed = slide.dot(slide).sqrt();
    if stop_len <= limit {
        stop
    } else if speed > T::ZERO {
        -((limit / speed) * slide)
    } else {
        (limit / stop_len) * stop
    }
}

/// One plane's contact on one particle's accumulated force (see [`contact_force`]).
#[inline(always)]
pub fn plane_contact_force<T: Real>(
    params: &Params<T>,
    plane: &Plane<T>,
    p: &Particle<T>,
    mut total: V3<T>,
) -> V3<T> {
    if !plane.in_contact(p.position, reach(params.dt, p.velocity)) {
        return total;
    }
    let n = v3(plane.normal);
    let v = v3(p.velocity);
    let fn_ = n.dot(total);
    if fn_ < T::ZERO {
        let tangential = total - fn_ * n;
        let v_n = n.dot(v);
        let v_par = v - v_n * n;
        let stop = -(tangential + (p.mass / params.dt) * v_par);
        // The plane holds a particle that leaves it (v_n > 0) up to m v_n / dt less (below),
        // and friction is bounded by what it still holds.
        let hold = if v_n > T::ZERO {
            (-fn_ - (p.mass / params.dt) * v_n).max(T::ZERO)
        } else {
            -fn_
        };
        let limit = plane.friction * hold;
        total += coulomb(stop, limit, v_par);
        total -= fn_ * n;
        if v_n > T::ZERO {
            total -= ((p.mass / params.dt) * v_n).min(-fn_) * n;
        }
    }
    total
}
