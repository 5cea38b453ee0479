//! `implicit_euler`'s second solver, vertex block descent (Chen, Macklin, Narain, Sifakis and
//! Yuksel, "Vertex Block Descent", SIGGRAPH 2024), the twin of `shaders/solve/descent_*.wgsl`.
//!
//! Backward Euler's step x1 minimises the incremental potential
//!
//! ```text
//! G(x) = sum_i m_i / (2 h^2) |x_i - x0_i - h v0_i|^2  -  f_ext . x
//!      + sum_springs k_s / 2 (|x_a - x_b| - d0)^2 + damping + drag
//! ```
//!
//! with f_ext the forces the step's force kernel computed at x0 (gravity, attractors, the
//! neighbour interaction and the plane contact; springs and drag are left to the solve). The
//! damping follows the paper: a spring's k_d acts on the relative displacement over the step,
//! f = -(k_d / h) n (n . ((x_a - x0_a) - (x_b - x0_b))), with Hessian (k_d / h) n n^T; linear
//! drag likewise, f = -k_drag ((x - x0) / h - V), Hessian (k_drag / h) I.
//!
//! Each sweep visits the colours of [`Colouring`] in turn; each particle of a colour takes
//! one Newton step on G in its own position with every other particle held,
//! dx = H_i^-1 f_i, where H_i is m_i / h^2 I + k_drag / h I plus, over its springs,
//! k_s [n n^T + phi (I - n n^T)] and (k_d / h) n n^T, phi = max(0, 1 - d0 / L) (clamped, so
//! H_i is positive definite and the step descends), and f_i = -grad_i G; the step is halved until the particle's part of G
//! does not rise ([`LINE_SEARCH`]). Particles of one colour share no spring, so they step at
//! once, in any order, with the same bits. The result is dv = (x - x0) / h - v0, which the
//! integrate pass turns into v1 = v0 + dv, x1 = x0 + h v1 as for CG.
//!
//! The iterate is each particle's displacement over the step, x - x0, not its position: a
//! position in f32 rounds to ulp(|x|), which dv = (x - x0) / h - v0 turns into ulp(|x|) / h
//! of velocity, growing as h shrinks (measured by `motes accuracy` on the example cloth: the
//! position error rose from 5.4e-4 at dt = 1e-3 to 0.14 at 6.25e-5, where CG's fell to
//! 2.7e-5). Spring vectors are formed as (x0_a - x0_b) + (d_a - d_b).
//!
//! The first guess is x0, the state at the start of the step. It is the one guess from which
//! descent alone bounds the step: G(x1) <= G(x0) = the step's starting kinetic energy plus
//! U(x0), whatever the sweeps leave undone. The paper's guesses that run ahead with the
//! motion (x0 + h v0, and its adaptive x0 + h v0 + h^2 a~) were measured on W3 (64 x 64 cloth,
//! k h^2 / m = 2.8e4) and blew up there at 10 to 40 sweeps: a guess that stretches stiff
//! springs leaves them stretched when the sweeps run out, and the next step's guess runs
//! further ahead. The cost of x0 is lag: sweeps that have not converged hold the particles
//! back (at 40 sweeps W3 has released 2% of its energy after 1 s, where converged backward
//! Euler has released 33%). `motes accuracy` shows what each sweep count costs.

use crate::layout::colour::Colouring;
use crate::layout::{Params, Particle, SpringEntry};
use crate::real::{Real, V3};

use super::block::Block;
use super::implicit_euler::ImplicitSolve;
use crate::engine::cpu::common::{force, v3, Force};

/// Halvings of a block step's length the line search tries before it keeps the particle
/// where it is.
pub const LINE_SEARCH: u32 = 8;

/// The rise of the local potential, relative to its value, that a step may still show and be
/// taken: its rounding. Near convergence a step changes the potential by less than f32 can
/// tell, and a strict test would take or halve it by rounding alone (and two adapters that
/// round one operation differently would part there).
pub const LINE_SLACK: f32 = 1e-5;

/// Particle `i`'s part of the incremental potential at displacement x_i + `delta` (`x` holds
/// each particle's x - x0), less its value's part
/// that does not depend on x_i (`local_energy` in WGSL): inertia, the external forces' work,
/// drag, and its springs with their damping (with n at the trial position).
#[allow(clippy::too_many_arguments)]
fn local_energy<T: Real>(
    params: &Params<T>,
    particles: &[Particle<T>],
    f_ext: V3<T>,
    i: usize,
    x: &[V3<T>],
    row: &[SpringEntry<T>],
    delta: V3<T>,
) -> T {
    let h = params.dt;
    let inv_h = T::ONE / h;
    let half = T::from_f32(0.5);
    let me = &particles[i];
    let x0 = v3(me.position);
    let di = x[i];
    let m_h2 = me.mass / (h * h);
    let u = (di - h * v3(me.velocity)) + delta;
    let moved = di + delta;
    let w = moved - h * v3(params.wind);
    let mut e =
        half * m_h2 * u.dot(u) - f_ext.dot(delta) + half * params.drag_kd * inv_h * w.dot(w);
    for s in row {
        let b = s.other as usize;
        let d = (x0 - v3(particles[b].position)) + (moved - x[b]);
        let len = d.dot(d).sqrt();
        let stretch = len - s.rest_length;
        e += half * s.ks * stretch * stretch;
        if len > T::ZERO {
            let n = d / len;
            let rel = n.dot(moved - x[b]);
            e += half * s.kd * inv_h * rel * rel;
        }
    }
    e
}

/// One particle's block step (`descent_step` in WGSL): its new displacement over the step
/// from the current displacements `x` (x - x0, the iterate) of its neighbours. The Newton step dx = H^-1 f, then halved until the local
/// incremental potential does not rise ([`LINE_SEARCH`] tries), so that every step descends
/// and the sweep can only lower the potential.
#[allow(clippy::too_many_arguments)]
pub fn descent_step<T: Real>(
    params: &Params<T>,
    particles: &[Particle<T>],
    f_ext: &[Force<T>],
    i: usize,
    x: &[V3<T>],
    row: &[SpringEntry<T>],
) -> V3<T> {
    let h = params.dt;
    let inv_h = T::ONE / h;
    let me = &particles[i];
    let x0 = v3(me.position);
    let di = x[i];
    let m_h2 = me.mass / (h * h);
    let kdrag = params.drag_kd;
    let fe = force(&f_ext[i]);
    // Inertia against the step's external forces, and the drag.
    let mut f = m_h2 * (h * v3(me.velocity) - di) + fe - kdrag * (inv_h * di - v3(params.wind));
    let mut hess = Block::scalar(m_h2 + kdrag * inv_h);
    for e in row {
        let b = e.other as usize;
        let d = (x0 - v3(particles[b].position)) + (di - x[b]);
        let len = d.dot(d).sqrt();
        if len > T::ZERO {
            let n = d / len;
            let phi = (T::ONE - e.rest_length / len).max(T::ZERO);
            let rel = di - x[b];
            let pull = e.ks * (len - e.rest_length) + e.kd * inv_h * n.dot(rel);
            f -= pull * n;
            hess.add_spring(n, e.ks * (T::ONE - phi) + e.kd * inv_h, e.ks * phi);
        }
    }
    let (adj, det) = hess.adjugate();
    if det <= T::ZERO {
        return di;
    }
    let mut step = adj.apply(f) / det;
    let e0 = local_energy(params, particles, fe, i, x, row, V3::zero());
    let limit = e0 + T::from_f32(LINE_SLACK) * e0.abs();
    for _ in 0..LINE_SEARCH {
        if local_energy(params, particles, fe, i, x, row, step) <= limit {
            return di + step;
        }
        step = T::from_f32(0.5) * step;
    }
    di
}

impl<T: Real> ImplicitSolve<T> {
    /// Block descent's step: `params.descent_iterations` sweeps over the colours from the
    /// warm start; dv in `self.dv`.
    pub fn descend(
        &mut self,
        params: &Params<T>,
        colouring: &Colouring,
        particles: &[Particle<T>],
        f_ext: &[Force<T>],
        offsets: &[u32],
        entries: &[SpringEntry<T>],
    ) {
        let h = params.dt;
        // descent_start: the first guess, x = x0 (the iterate is x - x0).
        self.p.iter_mut().for_each(|d| *d = V3::zero());
        // descent_sweep, colour by colour.
        for _ in 0..params.descent_iterations {
            for c in 0..colouring.colours() {
                for &i in colouring.colour(c) {
                    let i = i as usize;
                    if particles[i].inv_mass == T::ZERO {
                        continue;
                    }
                    let row = &entries[offsets[i] as usize..offsets[i + 1] as usize];
                    self.p[i] = descent_step(params, particles, f_ext, i, &self.p, row);
                }
            }
        }
        // descent_finish: dv = (x - x0) / h - v0.
        let inv_h = T::ONE / h;
        for (i, me) in particles.iter().enumerate() {
            self.dv[i] = if me.inv_mass == T::ZERO {
                V3::zero()
            } else {
                inv_h * self.p[i] - v3(me.velocity)
            };
        }
    }
}
