//! The free-flight fast path: a stage whose particles feel only gravity, drag and attractors
//! (and, with [`super::springs`], precomputed spring forces) runs as columns: the terms and the
//! update vectorised, the few near a plane or pinned redone by the general path
//! ([`super::stage`]), resting particles copied.

#![allow(clippy::too_many_arguments, clippy::needless_range_loop)]

use crate::layout::{Params, Particle, State};
use crate::plan::Fused;
use crate::plan::Terms;
use crate::real::{Real, V3};
use crate::scene::Integrator;

use super::general::*;
use crate::engine::cpu::common::v3;
use crate::engine::cpu::terms::{drag_force, gravity_force, Tables};
use crate::layout::{band_scale, reach};

/// A free-flight kernel's compile-time flags: gravity, drag, symplectic Euler (else Euler).
pub(super) fn flight_terms(k: Fused) -> (bool, bool, bool) {
    (
        k.terms.contains(Terms::GRAVITY),
        k.terms.contains(Terms::DRAG),
        k.stage
            .is_some_and(|s| s.integrator == Integrator::SymplecticEuler),
    )
}

/// Particles per block of the free-flight path.
pub(super) const BLOCK: usize = 64;

/// The stages the free-flight path takes: in place, a one-stage explicit method (Euler,
/// symplectic Euler), forces from gravity and drag only (besides the plane contact).
pub(in crate::engine::cpu) fn free_flight_applies(k: Fused) -> bool {
    one_explicit_stage(k)
        && !k.ping_pong()
        && k.terms
            .within(Terms::GRAVITY.with(Terms::DRAG).with(Terms::CONTACT))
}

/// A stage of Euler or symplectic Euler that neither loads nor stores a carried force.
pub(super) fn one_explicit_stage(k: Fused) -> bool {
    k.stage.is_some_and(|s| {
        matches!(
            s.integrator,
            Integrator::Euler | Integrator::SymplecticEuler
        )
    }) && !k.load
        && !k.store
}

vector_builds!(
    wide,
    free_flight_chunk,
    [T: Real, const G: bool, const D: bool, const S: bool],
    [T, G, D, S],
    (t: &Tables<T>, k: Fused, chunk: &mut [Particle<T>], rest: &mut [u64]) -> Option<usize>
);

/// The working columns of [`free_flight`], made once per chunk of blocks.
pub(super) struct Columns<T> {
    /// The block's particles as columns: position, inverse mass, velocity, mass (the eight
    /// fields in order).
    pub(super) col: [[T; BLOCK]; 8],
    /// The force on each particle.
    pub(super) force: [[T; BLOCK]; 3],
    /// The updated position and velocity.
    pub(super) out: [[T; BLOCK]; 6],
    /// The band scales before and after the update.
    pub(super) scale: [[T; BLOCK]; 2],
    /// The particles the general path redoes.
    pub(super) slow: [bool; BLOCK],
}

impl<T: Real> Columns<T> {
    pub(super) fn new() -> Self {
        Columns {
            col: [[T::ZERO; BLOCK]; 8],
            force: [[T::ZERO; BLOCK]; 3],
            out: [[T::ZERO; BLOCK]; 6],
            scale: [[T::ZERO; BLOCK]; 2],
            slow: [false; BLOCK],
        }
    }
}

/// [`free_flight`] over the blocks of `chunk`, with their words of [`Resting`]; the first
/// particle of it not finite.
#[inline(always)]
pub(super) fn free_flight_chunk<T: Real, const G: bool, const D: bool, const SYMPLECTIC: bool>(
    t: &Tables<T>,
    k: Fused,
    chunk: &mut [Particle<T>],
    rest: &mut [u64],
) -> Option<usize> {
    let mut columns = Columns::new();
    // A plain loop, not an iterator adapter with a closure: what it calls is inlined here, so
    // it is compiled with this build's vector features.
    let mut first = None;
    for ((b, block), rest) in chunk.chunks_mut(BLOCK).enumerate().zip(rest) {
        let c = &mut columns;
        // The columns as separate arguments: each is then known not to alias the others or
        // the block, and the loops over them vectorize (fields of one `&mut` are not).
        let bad = free_flight::<T, G, D, SYMPLECTIC>(
            t,
            k,
            None,
            block,
            None,
            &mut c.col,
            &mut c.force,
            &mut c.out,
            &mut c.scale,
            &mut c.slow,
            Some(rest),
        );
        if first.is_none() {
            first = bad.map(|j| b * BLOCK + j);
        }
    }
    first
}

/// A block of [`stage`] for the stages [`free_flight_applies`] or [`spring_flight_applies`] to.
/// The block (in place, or from `src`, the stage's input and the block's first id, when the
/// kernel reads other particles: then `springs` holds the block's spring forces in CSR order,
/// [`block_springs`]) is first turned into columns, one per field, and every particle is
/// computed as if no plane were near: the
/// same term calls as the general path ([`stage_force`]'s) and [`integrate_particle`]'s update
/// written out in the column loop (asserted equal bit for bit), which is
/// exactly what it computes for a particle that is in contact with no plane at the start (the
/// contact force is then the force itself) and touches none after the update (the collision
/// response then leaves it as it is). These loops read and write columns, with no calls and
/// no branches on the particle, so they vectorize. Every result is stored; then the few
/// particles that are pinned, in contact or touching are done again by the general path from
/// their input (still in the columns), or copied unchanged where `rest` (this block's word of
/// [`Resting`], in place only) says the last run left them so, and `rest` is updated. The
/// result is bit-identical to the general path. Returns the first particle of the block that is not
/// finite.
///
/// One long function on purpose: the column loops and the redo of the exceptions share the
/// columns and the const-generic terms, and it is written as one inlined body for the loops
/// to vectorize (not measured split; the fast path's bit-identity tests would hold either way).
#[inline(always)]
pub(super) fn free_flight<T: Real, const G: bool, const D: bool, const SYMPLECTIC: bool>(
    t: &Tables<T>,
    k: Fused,
    src: Option<(&[Particle<T>], usize)>,
    block: &mut [Particle<T>],
    springs: Option<&[V3<T>]>,
    col: &mut [[T; BLOCK]; 8],
    force: &mut [[T; BLOCK]; 3],
    out: &mut [[T; BLOCK]; 6],
    scale: &mut [[T; BLOCK]; 2],
    slow: &mut [bool; BLOCK],
    rest: Option<&mut u64>,
) -> Option<usize> {
    // Tells the compiler every index below is in bounds: the loops then have no panics and
    // vectorize.
    let len = block.len().min(BLOCK);
    let block = &mut block[..len];
    let n = block.len();
    let dt = t.params.dt;
    // The block as columns (position, inverse mass, velocity, mass: the particle's eight
    // fields in order), so that every loop below reads and writes whole vectors.
    let from: &[Particle<T>] = match src {
        Some((input, i0)) => &input[i0..i0 + n],
        None => block,
    };
    for (j, p) in from.iter().enumerate() {
        let fields = [
            p.position[0],
            p.position[1],
            p.position[2],
            p.inv_mass,
            p.velocity[0],
            p.velocity[1],
            p.velocity[2],
            p.mass,
        ];
        for (c, v) in fields.into_iter().enumerate() {
            col[c][j] = v;
        }
    }
    for j in 0..n {
        let p = particle_at(col, j);
        let mut f = V3::zero();
        if G {
            f = gravity_force(t.params, &p, f);
        }
        if D {
            f = drag_force(t.params, &p, f);
        }
        let f = f.to_array();
        for c in 0..3 {
            force[c][j] = f[c];
        }
    }
    // The springs after gravity and drag, each row in its order ([`stage_force_with`]).
    if let (Some(forces), Some((_, i0))) = (springs, src) {
        let start = t.offsets[i0] as usize;
        for j in 0..n {
            let row = t.offsets[i0 + j] as usize - start..t.offsets[i0 + j + 1] as usize - start;
            let f = V3::from_array([force[0][j], force[1][j], force[2][j]]);
            let f = add_row(f, &forces[row]).to_array();
            for c in 0..3 {
                force[c][j] = f[c];
            }
        }
    }
    for j in 0..n {
        let p = particle_at(col, j);
        let f = V3::from_array([force[0][j], force[1][j], force[2][j]]);
        let (x, v) = (v3(p.position), v3(p.velocity));
        let a = f * p.inv_mass;
        let (x, v) = if SYMPLECTIC {
            let nv = v + dt * a;
            (x + dt * nv, nv)
        } else {
            (x + dt * v, v + dt * a)
        };
        let (x, v) = (x.to_array(), v.to_array());
        for c in 0..3 {
            out[c][j] = x[c];
            out[3 + c][j] = v[c];
        }
        scale[0][j] = band_scale(p.position, reach(dt, p.velocity));
        scale[1][j] = band_scale(x, reach(dt, v));
        slow[j] = p.inv_mass == T::ZERO;
    }
    // Plane::in_contact at the start and Plane::touches after the update, from the columns.
    if k.terms.contains(Terms::CONTACT) {
        for plane in t.planes {
            for j in 0..n {
                let depth = plane.depth([col[0][j], col[1][j], col[2][j]]);
                slow[j] |= depth.abs() <= plane.band_at(scale[0][j]);
            }
        }
    }
    if k.resolve {
        for plane in t.planes {
            for j in 0..n {
                let depth = plane.depth([out[0][j], out[1][j], out[2][j]]);
                slow[j] |= depth <= plane.band_at(scale[1][j]);
            }
        }
    }
    // Whether any output may be non-finite: the free-flight results, and below the redone.
    let mut bad = false;
    for j in 0..n {
        bad |= (0..6).fold(false, |b, c| b | out[c][j].is_non_finite());
    }
    // Every particle stored as free flight (a loop with no branches), then the few to redo
    // done again from their input, which the columns still hold.
    for (j, p) in block.iter_mut().enumerate() {
        *p = Particle {
            position: [out[0][j], out[1][j], out[2][j]],
            inv_mass: col[3][j],
            velocity: [out[3][j], out[4][j], out[5][j]],
            mass: col[7][j],
        };
    }
    // The particles to redo as a mask (no branch per particle), those of them known to rest
    // copied from their input, the others done by the general path.
    let mut redo = 0u64;
    for j in 0..n {
        redo |= u64::from(slow[j]) << j;
    }
    let known = rest.as_deref().copied().unwrap_or(0);
    let mut resting = redo & known;
    let mut copy = resting;
    while copy != 0 {
        let j = copy.trailing_zeros() as usize;
        copy &= copy - 1;
        // At rest when the last run left it: it leaves it unchanged again.
        block[j] = particle_at(col, j);
    }
    let mut general = redo & !known;
    let mut unused = (State::default(), State::default());
    while general != 0 {
        let j = general.trailing_zeros() as usize;
        general &= general - 1;
        let p = particle_at(col, j);
        let f = match src {
            Some((input, i0)) => stage_force(t, k, input, i0 + j, &mut unused.0),
            None => stage_force(t, k, std::slice::from_ref(&p), 0, &mut unused.0),
        };
        let next = update(t, k, &[], 0, &p, f, &mut unused.0, &mut unused.1);
        let finite = finite(&next);
        bad |= !finite;
        if finite && same_bits(&next, &p) {
            resting |= 1 << j;
        }
        block[j] = next;
    }
    if let Some(rest) = rest {
        *rest = resting;
    }
    if bad {
        block.iter().position(|p| !finite(p))
    } else {
        None
    }
}

/// Particle `j` of a block in [`Columns::col`] form.
#[inline(always)]
pub(super) fn particle_at<T: Real>(col: &[[T; BLOCK]; 8], j: usize) -> Particle<T> {
    Particle {
        position: [col[0][j], col[1][j], col[2][j]],
        inv_mass: col[3][j],
        velocity: [col[4][j], col[5][j], col[6][j]],
        mass: col[7][j],
    }
}

/// Which particles a free-flight kernel found at rest: one bit per particle (a word per block
/// of 64), set where the kernel's last run left the particle exactly as it found it (position
/// and velocity the same bits). Such a kernel is a function of the particle's own eight
/// fields and of tables that do not change from step to step, so a particle it left unchanged
/// it leaves unchanged again, and the next run copies it instead of computing it: exact, not
/// the approximate sleeping of game engines. The bits belong to one kernel and one set of
/// parameters (`key`); the engine [`forget`](Resting::forget)s them whenever anything else
/// writes the particles or the parameters.
#[derive(Debug, Default)]
pub struct Resting<T: Real> {
    key: Option<(Fused, Params<T>)>,
    words: Vec<u64>,
}

impl<T: Real> Resting<T> {
    /// No particle is known to rest.
    pub fn forget(&mut self) {
        self.key = None;
    }

    /// How many particles the last free-flight run found at rest.
    pub fn count(&self) -> u64 {
        match self.key {
            Some(_) => self.words.iter().map(|w| w.count_ones() as u64).sum(),
            None => 0,
        }
    }

    /// The words for kernel `k` with `params` over `n` particles, cleared unless they are the
    /// last run's of the same kernel and parameters.
    pub(super) fn words(&mut self, k: Fused, params: &Params<T>, n: usize) -> &mut [u64] {
        let blocks = n.div_ceil(BLOCK);
        if self.key != Some((k, *params)) || self.words.len() != blocks {
            self.words.clear();
            self.words.resize(blocks, 0);
            self.key = Some((k, *params));
        }
        &mut self.words
    }
}
