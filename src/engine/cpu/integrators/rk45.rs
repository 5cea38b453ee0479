//! `rk45`: Dormand and Prince's 5(4) pair (Hairer, Norsett and Wanner, "Solving Ordinary
//! Differential Equations I", table 5.2), first-same-as-last, with the step size chosen by an
//! error estimate. One attempt is seven stages: stage s (0 to 5) finishes k_(s+1) = f(y_s)
//! (k_1 is the last attempt's k_7, or the prologue's) and forms the next stage state
//! y0 + h sum_j a_(s+2, j) k_j; stage 5 forms the fifth-order solution y1, and stage 6 takes
//! k_7 = f(y1) and the error estimate e = h sum_j (b_j - b*_j) k_j. Then `rk45_control`
//! accepts or rejects the attempt and chooses the next h, and `rk45_finish` keeps y1 (k_1 =
//! k_7) or restores y0.
//!
//! The controller is an I controller on the error norm's mean square m (the norm squared):
//! h_new = h f with f the largest of 2^(k/8), k = -18..=18 (0.21 to 4.76), such that
//! f <= SAFETY m^(-1/10), that is c_k m <= 1 with c_k = (2^(k/8) / SAFETY)^10. Quantising f to a
//! table makes the choice a chain of comparisons of exactly rounded products, so the CPU and
//! the GPU choose bit-identical steps (a `pow` would round differently on the two). An attempt
//! is accepted when m <= 1 (or its m is not finite: the state is then flagged non-finite, as
//! any integrator's is), or when h is already at its floor, dt 2^-24, so a run always ends.
//! Each output interval of dt is covered exactly: an attempt that would pass its end is cut
//! to the time left, and the interval ends when such a cut attempt is accepted.
//!
//! The tableau and the controller's constants are `layout::rk45`'s: every one an f32 whose
//! bits the WGSL uses too (`kernels::rk45_constants`).

use crate::layout::{Control, Params, State};
use crate::real::{Real, V3};

use crate::engine::cpu::common::v3;
use crate::engine::cpu::solve::reduce::reduce_partials;

use crate::layout::rk45::{coefficient, factor, A, E, FACTORS, H_FLOOR};

/// One particle's rk45 stage (see the module doc). `s` is 0..=6 for the attempt's stages, 7
/// for the prologue (k_1 = f(y0), nothing moves) and 8 for a stage 0 that evaluated k_1
/// itself (scenes with planes, whose collision response changes the state after k_7).
/// `k` is the particle's seven slots.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn stage<T: Real>(
    s: u32,
    params: &Params<T>,
    h: T,
    x: V3<T>,
    v: V3<T>,
    a: V3<T>,
    base: &mut State<T>,
    k: &mut [State<T>; 7],
) -> (V3<T>, V3<T>) {
    let put = |slot: &mut State<T>, dx: V3<T>, dv: V3<T>| {
        slot.position = dx.to_array();
        slot.velocity = dv.to_array();
    };
    match s {
        7 => {
            put(&mut k[0], v, a);
            return (x, v);
        }
        0 | 8 => {
            if s == 8 {
                put(&mut k[0], v, a);
            }
            base.position = x.to_array();
            base.velocity = v.to_array();
        }
        6 => {
            put(&mut k[6], v, a);
            let (x0, v0) = (v3(base.position), v3(base.velocity));
            let (mut ex, mut ev) = (V3::zero(), V3::zero());
            for (j, e) in E.iter().enumerate() {
                let c = T::from_f32(coefficient(*e));
                ex += c * v3(k[j].position);
                ev += c * v3(k[j].velocity);
            }
            let (ex, ev) = (h * ex, h * ev);
            let mut sum = T::ZERO;
            for (e, y0, y1) in [
                (ex.x, x0.x, x.x),
                (ex.y, x0.y, x.y),
                (ex.z, x0.z, x.z),
                (ev.x, v0.x, v.x),
                (ev.y, v0.y, v.y),
                (ev.z, v0.z, v.z),
            ] {
                let scale = params.atol + params.rtol * y0.abs().max(y1.abs());
                let q = e / scale;
                sum += q * q;
            }
            k[6].pad0 = sum;
            return (x, v);
        }
        _ => put(&mut k[s as usize], v, a),
    }
    // The next stage state y0 + h sum_j a_(s+2, j) k_j.
    let row = if s == 8 { 0 } else { s as usize };
    let (mut dx, mut dv) = (V3::zero(), V3::zero());
    for (j, c) in A[row].iter().enumerate().take(row + 1) {
        let c = T::from_f32(coefficient(*c));
        dx += c * v3(k[j].position);
        dv += c * v3(k[j].velocity);
    }
    (v3(base.position) + h * dx, v3(base.velocity) + h * dv)
}

/// `rk45_control`: the attempt's error norm from every particle's error sum (reduced in the
/// GPU's order), its acceptance and the next step (see the module doc).
pub fn control<T: Real>(
    dt: f32,
    moving: u32,
    errors: impl Fn(usize) -> T,
    n: usize,
    c: &mut Control,
) {
    if c.idle != 0 {
        c.outcome = 0;
        return;
    }
    let sums: Vec<T> = (0..n).map(errors).collect();
    let sum = reduce_partials(&sums).to_f64() as f32;
    let msq = sum / (6.0 * moving.max(1) as f32);
    c.msq = msq;
    let floor = dt * H_FLOOR;
    // Not `msq <= 1.0`: a NaN norm is accepted (the finite check then names its step).
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    let accept = !(msq > 1.0) || c.h <= floor;
    let mut f = factor(0).0;
    for k in (0..FACTORS).rev() {
        let (fk, ck) = factor(k);
        if ck * msq <= 1.0 {
            f = fk;
            break;
        }
    }
    if accept {
        c.accepted += 1;
        c.h_min = c.h_min.min(c.h);
        c.h_max = c.h_max.max(c.h);
        if c.clipped != 0 {
            c.t = 0.0;
            c.intervals += 1;
        } else {
            c.t += c.h;
        }
        c.outcome = 1;
    } else {
        c.rejected += 1;
        c.outcome = 2;
    }
    if c.intervals >= c.wanted {
        c.idle = 1;
    }
    let h = (c.h * f).max(floor);
    let left = dt - c.t;
    // Cut to the time left when it would reach the interval's end, or when t + h would round
    // to it (then the next left would be zero or negative).
    if h >= left || c.t + h >= dt {
        c.h = left;
        c.clipped = 1;
    } else {
        c.h = h;
        c.clipped = 0;
    }
}
