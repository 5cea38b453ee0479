//! Springs on the fast path: each block's spring forces gathered in batches (the CSR rows in
//! order, as the general path adds them), then the block's free-flight update.

#![allow(clippy::too_many_arguments, clippy::needless_range_loop)]

use crate::layout::{Particle, SpringEntry, State};
use crate::plan::Fused;
use crate::plan::Terms;
use crate::real::{Real, V3};
use crate::scene::Integrator;

use super::free_flight::*;
use super::general::*;
use crate::engine::cpu::common::v3;
use crate::engine::cpu::terms::{spring_force_of, Tables};

/// The stages the free-flight path takes with springs: a one-stage explicit method, forces
/// from gravity, drag and springs (besides the plane contact), read from the stage's input.
pub fn spring_flight_applies(k: Fused) -> bool {
    let allowed = Terms::GRAVITY
        .with(Terms::DRAG)
        .with(Terms::SPRINGS)
        .with(Terms::CONTACT);
    one_explicit_stage(k) && k.ping_pong() && k.terms.within(allowed)
}

/// Springs per batch of [`block_springs`].
pub(super) const BATCH: usize = 64;

/// `block_springs`' working memory, made once per rayon task.
pub struct SpringScratch<T> {
    /// A batch of springs as columns: ks, kd, rest length, d = x_me - x_other and
    /// d' = v_me - v_other.
    columns: Box<[[T; BATCH]; 9]>,
    /// The batch's forces on this end.
    out: Box<[[T; BATCH]; 3]>,
    /// The block's spring forces, in CSR order.
    forces: Vec<V3<T>>,
    /// [`free_flight`]'s columns.
    flight: Box<Columns<T>>,
}

impl<T: Real> SpringScratch<T> {
    pub(super) fn new() -> Self {
        SpringScratch {
            columns: Box::new([[T::ZERO; BATCH]; 9]),
            out: Box::new([[T::ZERO; BATCH]; 3]),
            forces: Vec::new(),
            flight: Box::new(Columns::new()),
        }
    }
}

/// [`spring_force_of`] on each spring of a batch, from columns to columns: a loop with no
/// calls and no branches (the zero-length case is a select), so it vectorizes; the same bits
/// as one call per spring.
#[inline(always)]
pub(super) fn spring_batch<T: Real>(n: usize, c: &[[T; BATCH]; 9], out: &mut [[T; BATCH]; 3]) {
    let n = n.min(BATCH);
    for l in 0..n {
        let e = SpringEntry {
            other: 0,
            ks: c[0][l],
            kd: c[1][l],
            rest_length: c[2][l],
        };
        let d = V3::from_array([c[3][l], c[4][l], c[5][l]]);
        let ddot = V3::from_array([c[6][l], c[7][l], c[8][l]]);
        let f = spring_force_of(&e, d, ddot).to_array();
        for k in 0..3 {
            out[k][l] = f[k];
        }
    }
}

/// [`spring_batch`] on the first `n` springs of the columns, their forces appended to
/// `forces`. (A function, not a closure: a closure here would be compiled without the vector
/// build's features.)
#[inline(always)]
pub(super) fn flush_batch<T: Real>(
    n: usize,
    columns: &[[T; BATCH]; 9],
    out: &mut [[T; BATCH]; 3],
    forces: &mut Vec<V3<T>>,
) {
    spring_batch(n, columns, out);
    forces.extend((0..n).map(|l| V3::from_array([out[0][l], out[1][l], out[2][l]])));
}

/// Every spring force of the rows of particles `i0..i0 + n` into `scratch.forces` (in CSR
/// order, the block's rows one after another), computed in batches of [`BATCH`] springs:
/// each spring's constants and its ends' differences (as [`spring_force`] takes them)
/// gathered into columns, then [`spring_batch`].
///
/// [`spring_force`]: super::passes::spring_force
#[inline(always)]
pub(super) fn block_springs<T: Real>(
    offsets: &[u32],
    entries: &[SpringEntry<T>],
    input: &[Particle<T>],
    i0: usize,
    n: usize,
    scratch: &mut SpringScratch<T>,
) {
    let SpringScratch {
        columns,
        out,
        forces,
        ..
    } = scratch;
    let start = offsets[i0] as usize;
    forces.clear();
    let mut fill = 0;
    for i in i0..i0 + n {
        let me = &input[i];
        for e in &entries[offsets[i] as usize..offsets[i + 1] as usize] {
            let o = &input[e.other as usize];
            let d = v3(me.position) - v3(o.position);
            let ddot = v3(me.velocity) - v3(o.velocity);
            let fields = [
                e.ks,
                e.kd,
                e.rest_length,
                d.x,
                d.y,
                d.z,
                ddot.x,
                ddot.y,
                ddot.z,
            ];
            for (k, v) in fields.into_iter().enumerate() {
                columns[k][fill] = v;
            }
            fill += 1;
            if fill == BATCH {
                flush_batch(fill, columns, out, forces);
                fill = 0;
            }
        }
    }
    if fill > 0 {
        flush_batch(fill, columns, out, forces);
    }
    debug_assert_eq!(forces.len(), offsets[i0 + n] as usize - start);
}

vector_builds!(
    wide_gather,
    gather_block,
    [T: Real],
    [T],
    (
        t: &Tables<T>,
        k: Fused,
        input: &[Particle<T>],
        i0: usize,
        out: &mut [Particle<T>],
        base: &mut [State<T>],
        accum: &mut [State<T>],
        dv: &[V3<T>],
        scratch: &mut SpringScratch<T>
    ) -> Option<usize>
);

vector_builds!(
    wide_springs,
    spring_flight,
    [T: Real, const G: bool, const D: bool, const S: bool],
    [T, G, D, S],
    (
        t: &Tables<T>,
        k: Fused,
        input: &[Particle<T>],
        i0: usize,
        out: &mut [Particle<T>],
        scratch: &mut SpringScratch<T>
    ) -> Option<usize>
);

/// Particles `i0..` of a stage kernel that [`spring_flight_applies`] to: the block's springs
/// ([`block_springs`]), then [`free_flight`] from the stage's input into `out`; the first of
/// the block not finite.
#[inline(always)]
pub(super) fn spring_flight<T: Real, const G: bool, const D: bool, const SYMPLECTIC: bool>(
    t: &Tables<T>,
    k: Fused,
    input: &[Particle<T>],
    i0: usize,
    out: &mut [Particle<T>],
    scratch: &mut SpringScratch<T>,
) -> Option<usize> {
    block_springs(t.offsets, t.entries, input, i0, out.len(), scratch);
    let SpringScratch { forces, flight, .. } = scratch;
    let c = &mut **flight;
    free_flight::<T, G, D, SYMPLECTIC>(
        t,
        k,
        Some((input, i0)),
        out,
        Some(forces),
        &mut c.col,
        &mut c.force,
        &mut c.out,
        &mut c.scale,
        &mut c.slow,
        None,
    )
}

/// Particles `i0..` of a stage kernel that reads the stage's input and writes `out` (the
/// block's springs computed first, [`block_springs`]); returns the first of the block not
/// finite.
#[inline(always)]
pub(super) fn gather_block<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: &[Particle<T>],
    i0: usize,
    out: &mut [Particle<T>],
    base: &mut [State<T>],
    accum: &mut [State<T>],
    dv: &[V3<T>],
    scratch: &mut SpringScratch<T>,
) -> Option<usize> {
    let implicit = k
        .stage
        .is_some_and(|s| s.integrator == Integrator::ImplicitEuler);
    let springs = k.terms.contains(Terms::SPRINGS) && !implicit;
    if springs {
        block_springs(t.offsets, t.entries, input, i0, out.len(), scratch);
    }
    let start = t.offsets[i0] as usize;
    for (j, ((o, b), a)) in out.iter_mut().zip(base).zip(accum).enumerate() {
        let i = i0 + j;
        let f = if implicit {
            V3::zero()
        } else {
            let row = springs.then(|| {
                &scratch.forces[t.offsets[i] as usize - start..t.offsets[i + 1] as usize - start]
            });
            stage_force_with(t, k, input, i, b, row)
        };
        *o = update(t, k, dv, i, &input[i], f, b, a);
    }
    first_non_finite(out)
}
