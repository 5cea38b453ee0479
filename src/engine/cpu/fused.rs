//! The CPU engine's fused kernels, spread over every core with rayon: the same grouping of a
//! step's passes as the GPU's ([`Plan::fused_passes`]), each group one sweep over the particles
//! that calls the very functions the per-pass reference calls ([`super::passes`]), in the same
//! order, particle by particle. Only the distribution over threads differs from the serial
//! reference, so the two agree bit for bit (`tests/parity.rs`). A kernel whose terms read other
//! particles (springs) reads the stage's input and writes a second buffer, as on the GPU.
//!
//! [`Plan::fused_passes`]: crate::plan::Plan::fused_passes

// The vector kernels take each column as an argument of its own (fields of one `&mut` struct
// compiled to scalar code: the compiler could not tell they do not alias), and walk several
// columns by one index.
#![allow(clippy::too_many_arguments, clippy::needless_range_loop)]

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::layout::{Attractor, Params, Particle, Plane, SpringEntry, State};
use crate::plan::Fused;
use crate::plan::Terms;
use crate::real::{Real, V3};
use crate::scene::Integrator;

use super::passes::{
    attractor_force, contact_force, drag_force, gravity_force, integrate_particle,
    resolve_particle, set_force, spring_force_of, springs_force, v3, Force,
};
use crate::layout::{band_scale, reach};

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
    fn words(&mut self, k: Fused, params: &Params<T>, n: usize) -> &mut [u64] {
        let blocks = n.div_ceil(BLOCK);
        if self.key != Some((k, *params)) || self.words.len() != blocks {
            self.words.clear();
            self.words.resize(blocks, 0);
            self.key = Some((k, *params));
        }
        &mut self.words
    }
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
    stage_force_with(t, k, input, i, stored, None)
}

/// [`stage_force`], its springs, when `springs` is given, the row's spring forces computed
/// beforehand ([`block_springs`]), added in row order as [`springs_force`] adds them.
#[inline(always)]
fn stage_force_with<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: &[Particle<T>],
    i: usize,
    stored: &mut State<T>,
    springs: Option<&[V3<T>]>,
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
        f = match springs {
            Some(row) => add_row(f, row),
            None => springs_force(t.offsets, t.entries, input, i, f),
        };
    }
    if k.store {
        stored.position = f.to_array();
    }
    if terms.contains(Terms::CONTACT) {
        f = contact_force(t.params, t.planes, p, f);
    }
    f
}

/// `f` plus a row's spring forces, one by one in row order (as [`springs_force`] adds them).
#[inline(always)]
fn add_row<T: Real>(f: V3<T>, row: &[V3<T>]) -> V3<T> {
    let mut total = f;
    for force in row {
        total += *force;
    }
    total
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
/// another particle: then `input` is `None` and `output` is updated in place). Returns the
/// lowest id whose new position or velocity is not finite, found in the same sweep (the
/// finite check of the step's last stage, [`super::passes::check_finite`], without a second
/// pass over memory). `resting` is what the free-flight path knows of particles at rest.
pub fn stage<T: Real>(
    t: &Tables<T>,
    k: Fused,
    input: Option<&[Particle<T>]>,
    output: &mut [Particle<T>],
    base: &mut [State<T>],
    accum: &mut [State<T>],
    dv: &[V3<T>],
    resting: &mut Resting<T>,
) -> Option<u32> {
    let stage = k.stage.expect("a stage kernel");
    let first_bad = AtomicU32::new(u32::MAX);
    let note = |i: usize, p: &Particle<T>| {
        if !finite(p) {
            first_bad.fetch_min(i as u32, Ordering::Relaxed);
        }
    };
    let implicit = stage.integrator == Integrator::ImplicitEuler;
    // The integrator's scratch is only touched by multi-stage methods; a dummy slot keeps the
    // zip simple for the others.
    let scratch = base.len() == output.len() && accum.len() == output.len();
    match input {
        Some(input) if spring_flight_applies(k) => {
            let (g, d, symplectic) = flight_terms(k);
            let kernel = by_terms!(wide_springs, T, g, d, symplectic);
            output
                .par_chunks_mut(BLOCK)
                .with_min_len(CHUNK / BLOCK)
                .enumerate()
                .for_each_init(SpringScratch::new, |scratch, (c, out)| {
                    let i0 = c * BLOCK;
                    // SAFETY: `wide_springs` returns a wider build only where the CPU has its
                    // features (`vector_builds!`).
                    if let Some(j) = unsafe { kernel(t, k, input, i0, out, scratch) } {
                        first_bad.fetch_min((i0 + j) as u32, Ordering::Relaxed);
                    }
                });
        }
        Some(input) => {
            assert!(scratch, "scratch sized to the particles");
            let kernel = wide_gather::<T>();
            output
                .par_chunks_mut(BLOCK)
                .zip(base.par_chunks_mut(BLOCK))
                .zip(accum.par_chunks_mut(BLOCK))
                .with_min_len(CHUNK / BLOCK)
                .enumerate()
                .for_each_init(SpringScratch::new, |scratch, (c, ((out, b), a))| {
                    let i0 = c * BLOCK;
                    // SAFETY: `wide_gather` returns a wider build only where the CPU has its
                    // features (`vector_builds!`).
                    if let Some(j) = unsafe { kernel(t, k, input, i0, out, b, a, dv, scratch) } {
                        first_bad.fetch_min((i0 + j) as u32, Ordering::Relaxed);
                    }
                });
        }
        None if free_flight_applies(k) => {
            let (g, d, symplectic) = flight_terms(k);
            let kernel = by_terms!(wide, T, g, d, symplectic);
            let words = resting.words(k, t.params, output.len());
            output
                .par_chunks_mut(CHUNK)
                .zip(words.par_chunks_mut(CHUNK / BLOCK))
                .enumerate()
                .for_each(|(c, (chunk, rest))| {
                    // SAFETY: `wide` returns a wider build only where the CPU has its features
                    // (`vector_builds!`).
                    if let Some(j) = unsafe { kernel(t, k, chunk, rest) } {
                        first_bad.fetch_min((c * CHUNK + j) as u32, Ordering::Relaxed);
                    }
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
                    *out = update(t, k, dv, i, &p, f, b, a);
                    note(i, out);
                });
        }
    }
    let bad = first_bad.into_inner();
    (bad != u32::MAX).then_some(bad)
}

/// `$pick::<T, G, D, S>()` for the run-time flags `g` (gravity), `d` (drag) and `s`
/// (symplectic Euler): one build of a free-flight kernel per combination.
macro_rules! by_terms {
    ($pick:ident, $t:ty, $g:expr, $d:expr, $s:expr) => {
        match ($g, $d, $s) {
            (true, true, true) => $pick::<$t, true, true, true>(),
            (true, true, false) => $pick::<$t, true, true, false>(),
            (true, false, true) => $pick::<$t, true, false, true>(),
            (true, false, false) => $pick::<$t, true, false, false>(),
            (false, true, true) => $pick::<$t, false, true, true>(),
            (false, true, false) => $pick::<$t, false, true, false>(),
            (false, false, true) => $pick::<$t, false, false, true>(),
            (false, false, false) => $pick::<$t, false, false, false>(),
        }
    };
}
use by_terms;

/// A free-flight kernel's compile-time flags: gravity, drag, symplectic Euler (else Euler).
fn flight_terms(k: Fused) -> (bool, bool, bool) {
    (
        k.terms.contains(Terms::GRAVITY),
        k.terms.contains(Terms::DRAG),
        k.stage
            .is_some_and(|s| s.integrator == Integrator::SymplecticEuler),
    )
}

/// Particles per block of the free-flight path.
const BLOCK: usize = 64;

/// The stages the free-flight path takes: in place, a one-stage explicit method (Euler,
/// symplectic Euler), forces from gravity and drag only (besides the plane contact).
pub fn free_flight_applies(k: Fused) -> bool {
    one_explicit_stage(k)
        && !k.ping_pong()
        && k.terms
            .within(Terms::GRAVITY.with(Terms::DRAG).with(Terms::CONTACT))
}

/// A stage of Euler or symplectic Euler that neither loads nor stores a carried force.
fn one_explicit_stage(k: Fused) -> bool {
    k.stage.is_some_and(|s| {
        matches!(
            s.integrator,
            Integrator::Euler | Integrator::SymplecticEuler
        )
    }) && !k.load
        && !k.store
}

/// The stages the free-flight path takes with springs: a one-stage explicit method, forces
/// from gravity, drag and springs (besides the plane contact), read from the stage's input.
pub fn spring_flight_applies(k: Fused) -> bool {
    let allowed = Terms::GRAVITY
        .with(Terms::DRAG)
        .with(Terms::SPRINGS)
        .with(Terms::CONTACT);
    one_explicit_stage(k) && k.ping_pong() && k.terms.within(allowed)
}

/// `fn $pick<generics>() -> unsafe fn(args) -> ret`: the kernel `$inner` compiled for the
/// widest vectors this CPU has, AVX-512 or AVX2 where it is there (found at run time), else the
/// x86-64 baseline. The instructions differ, the arithmetic does not: Rust never contracts
/// `a * b + c` into a fused multiply-add, so every lane rounds as the scalar code does and the
/// results are the same bits. The returned function is safe to call on this CPU.
macro_rules! vector_builds {
    ($pick:ident, $inner:ident, [$($gen:tt)*], [$($inst:tt)*], ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        #[allow(clippy::type_complexity)]
        fn $pick<$($gen)*>() -> unsafe fn($($ty),*) -> $ret {
            unsafe fn baseline<$($gen)*>($($arg: $ty),*) -> $ret {
                $inner::<$($inst)*>($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            unsafe fn avx2<$($gen)*>($($arg: $ty),*) -> $ret {
                $inner::<$($inst)*>($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            unsafe fn avx512<$($gen)*>($($arg: $ty),*) -> $ret {
                $inner::<$($inst)*>($($arg),*)
            }
            #[cfg(target_arch = "x86_64")]
            {
                if std::arch::is_x86_feature_detected!("avx512f") {
                    return avx512::<$($inst)*>;
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    return avx2::<$($inst)*>;
                }
            }
            baseline::<$($inst)*>
        }
    };
}

vector_builds!(
    wide,
    free_flight_chunk,
    [T: Real, const G: bool, const D: bool, const S: bool],
    [T, G, D, S],
    (t: &Tables<T>, k: Fused, chunk: &mut [Particle<T>], rest: &mut [u64]) -> Option<usize>
);

/// The working columns of [`free_flight`], made once per chunk of blocks.
struct Columns<T> {
    /// The block's particles as columns: position, inverse mass, velocity, mass (the eight
    /// fields in order).
    col: [[T; BLOCK]; 8],
    /// The force on each particle.
    force: [[T; BLOCK]; 3],
    /// The updated position and velocity.
    out: [[T; BLOCK]; 6],
    /// The band scales before and after the update.
    scale: [[T; BLOCK]; 2],
    /// The particles the general path redoes.
    slow: [bool; BLOCK],
}

impl<T: Real> Columns<T> {
    fn new() -> Self {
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
fn free_flight_chunk<T: Real, const G: bool, const D: bool, const SYMPLECTIC: bool>(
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
/// same calls as the general path ([`stage_force`]'s terms, [`integrate_particle`]), which is
/// exactly what it computes for a particle that is in contact with no plane at the start (the
/// contact force is then the force itself) and touches none after the update (the collision
/// response then leaves it as it is). These loops read and write columns, with no calls and
/// no branches on the particle, so they vectorize. Every result is stored; then the few
/// particles that are pinned, in contact or touching are done again by the general path from
/// their input (still in the columns), or copied unchanged where `rest` (this block's word of
/// [`Resting`], in place only) says the last run left them so, and `rest` is updated. The
/// result is bit-identical to the general path. Returns the first particle of the block that is not
/// finite.
#[inline(always)]
fn free_flight<T: Real, const G: bool, const D: bool, const SYMPLECTIC: bool>(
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
fn particle_at<T: Real>(col: &[[T; BLOCK]; 8], j: usize) -> Particle<T> {
    Particle {
        position: [col[0][j], col[1][j], col[2][j]],
        inv_mass: col[3][j],
        velocity: [col[4][j], col[5][j], col[6][j]],
        mass: col[7][j],
    }
}

/// Springs per batch of [`block_springs`].
const BATCH: usize = 64;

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
    fn new() -> Self {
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
fn spring_batch<T: Real>(n: usize, c: &[[T; BATCH]; 9], out: &mut [[T; BATCH]; 3]) {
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
fn flush_batch<T: Real>(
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
fn block_springs<T: Real>(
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
fn spring_flight<T: Real, const G: bool, const D: bool, const SYMPLECTIC: bool>(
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
fn gather_block<T: Real>(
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

/// The first particle of `block` not finite: a branch-free sweep that vectorizes, then the
/// search only when it found one.
#[inline(always)]
fn first_non_finite<T: Real>(block: &[Particle<T>]) -> Option<usize> {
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
fn update<T: Real>(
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
fn same_bits<T: Real>(a: &Particle<T>, b: &Particle<T>) -> bool {
    a.position
        .iter()
        .chain(&a.velocity)
        .zip(b.position.iter().chain(&b.velocity))
        .all(|(x, y)| x.bits() == y.bits())
}

/// Position and velocity finite (the test of [`super::passes::check_finite`]).
#[inline(always)]
fn finite<T: Real>(p: &Particle<T>) -> bool {
    p.position
        .iter()
        .chain(&p.velocity)
        .all(|c| !c.is_non_finite())
}
