//! The CPU engine's fused kernels, spread over every core with rayon: the same grouping of a
//! step's passes as the GPU's ([`Plan::fused_passes`]), each group one sweep over the particles
//! that calls the very functions the per-pass reference calls (`super::terms`, `super::integrators`, `super::collide`), in the same
//! order, particle by particle. Only the distribution over threads differs from the serial
//! reference, so the two agree bit for bit (`tests/parity.rs`). A kernel whose terms read other
//! particles (springs) reads the stage's input and writes a second buffer, as on the GPU.
//!
//! [`Plan::fused_passes`]: crate::plan::Plan::fused_passes

// The vector kernels take each column as an argument of its own (fields of one `&mut` struct
// compiled to scalar code: the compiler could not tell they do not alias), and walk several
// columns by one index.
#![allow(clippy::too_many_arguments, clippy::needless_range_loop)]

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

/// `fn $pick<generics>() -> unsafe fn(args) -> ret`: the kernel `$inner` compiled for the
/// widest vectors this CPU has, AVX-512 or AVX2 where it is there (found at run time), else the
/// x86-64 baseline. The instructions differ, the arithmetic does not: Rust never contracts
/// `a * b + c` into a fused multiply-add, so every lane rounds as the scalar code does and the
/// results are the same bits. The returned function is safe to call on this CPU.
macro_rules! vector_builds {
    ($pick:ident, $inner:ident, [$($gen:tt)*], [$($inst:tt)*], ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        #[allow(clippy::type_complexity)]
        pub(super) fn $pick<$($gen)*>() -> unsafe fn($($ty),*) -> $ret {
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

mod free_flight;
mod general;
mod springs;

pub(super) use free_flight::*;
use general::*;
use springs::*;

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::layout::{Particle, State};
use crate::plan::Fused;
use crate::real::{Real, V3};
use crate::scene::Integrator;

use super::common::{set_force, Force};
use super::terms::Tables;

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
/// finite check of the step's last stage, [`super::common::check_finite`], without a second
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
