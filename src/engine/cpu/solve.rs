//! `implicit_euler`'s solve on the CPU, the twin of `shaders/solve/implicit_euler.wgsl`: kernel
//! for kernel, with the dot products reduced over the same fixed tree as the GPU's (a 64-wide
//! workgroup tree, then one 256-wide workgroup over the partial sums), so both engines take the
//! same iterations and round alike.
//!
//! Baraff and Witkin's linearised backward Euler: with h the (sub-)step,
//!
//! ```text
//! (M - h df/dv - h^2 df/dx) dv = h (f0 + h (df/dx) v0),   v1 = v0 + dv,   x1 = x0 + h v1
//! ```
//!
//! For a spring from a to b with d = x_a - x_b, L = |d|, n = d / L:
//! df_a/dx_a = -k_s [n n^T + phi (I - n n^T)] =: -S, phi = max(0, 1 - d0 / L) (clamped so that A
//! stays symmetric positive definite), df_a/dx_b = S, df_a/dv_a = -k_d n n^T; drag adds
//! -k_drag I to df/dv. So (A p)_a = (m_a + h k_drag) p_a + sum over a's springs of
//! h k_d n (n.u) + h^2 S u with u = p_a - p_b. Gravity, attractors and plane contact enter
//! through f0 only. Pinned particles (w = 0) have r = z = p = 0 throughout, which takes their
//! rows and columns out of the solve.

use crate::layout::{Particle, SpringEntry};
use crate::plan::WORKGROUP_SIZE;
use crate::real::{Real, V3};
use crate::scene::Solver;

use super::passes::{force, v3, Force};

const REDUCE_SIZE: usize = crate::plan::REDUCE_SIZE as usize;

/// The sum of `value(i)` for i in 0..n in the GPU's order: each run of 64 values is summed by
/// a halving tree (t += t + 32, ..., t += t + 1), then thread t of one 256-wide workgroup adds
/// the partial sums t, t + 256, t + 512, ... in turn, and a halving tree sums the 256.
pub fn tree_sum<T: Real>(n: usize, value: impl Fn(usize) -> T) -> T {
    let group = WORKGROUP_SIZE as usize;
    let groups = n.div_ceil(group).max(1);
    let partial: Vec<T> = (0..groups)
        .map(|g| {
            let mut shared: Vec<T> = (0..group)
                .map(|t| {
                    let i = g * group + t;
                    if i < n {
                        value(i)
                    } else {
                        T::ZERO
                    }
                })
                .collect();
            halving_tree(&mut shared);
            shared[0]
        })
        .collect();
    reduce_partials(&partial)
}

/// The single-workgroup reduction of partial sums (`reduce_partials` in WGSL).
pub fn reduce_partials<T: Real>(partials: &[T]) -> T {
    let mut shared = vec![T::ZERO; REDUCE_SIZE];
    for (t, slot) in shared.iter_mut().enumerate() {
        let mut acc = T::ZERO;
        let mut k = t;
        while k < partials.len() {
            acc += partials[k];
            k += REDUCE_SIZE;
        }
        *slot = acc;
    }
    halving_tree(&mut shared);
    shared[0]
}

fn halving_tree<T: Real>(shared: &mut [T]) {
    let mut stride = shared.len() / 2;
    while stride > 0 {
        for t in 0..stride {
            let (a, b) = (shared[t], shared[t + stride]);
            shared[t] = a + b;
        }
        stride /= 2;
    }
}

/// How one implicit step's solve went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveOutcome {
    pub iterations: u32,
    pub converged: bool,
    /// |r| / |b| at the end (0 when b = 0).
    pub residual: f64,
    /// |b|, the right-hand side's norm.
    pub b_norm: f64,
}

/// The solve's vectors, kept between steps so that no step allocates.
#[derive(Clone, Debug, Default)]
pub struct ImplicitSolve<T: Real> {
    pub dv: Vec<V3<T>>,
    r: Vec<V3<T>>,
    p: Vec<V3<T>>,
    q: Vec<V3<T>>,
    pinv: Vec<V3<T>>,
}

/// One spring's geometry at the stage's state: the unit direction and phi.
fn spring_geometry<T: Real>(
    me: &Particle<T>,
    other: &Particle<T>,
    e: &SpringEntry<T>,
) -> Option<(V3<T>, T)> {
    let d = v3(me.position) - v3(other.position);
    let len = d.dot(d).sqrt();
    if len > T::ZERO {
        let phi = (T::ONE - e.rest_length / len).max(T::ZERO);
        Some((d / len, phi))
    } else {
        None
    }
}

impl<T: Real> ImplicitSolve<T> {
    /// The residual r after the last solve (b - A dv).
    pub fn residual(&self) -> &[V3<T>] {
        &self.r
    }
    /// The Jacobi preconditioner 1 / diag(A) of the last solve.
    pub fn preconditioner(&self) -> &[V3<T>] {
        &self.pinv
    }

    pub fn new(n: usize) -> Self {
        ImplicitSolve {
            dv: vec![V3::zero(); n],
            r: vec![V3::zero(); n],
            p: vec![V3::zero(); n],
            q: vec![V3::zero(); n],
            pinv: vec![V3::zero(); n],
        }
    }

    /// Solves for dv at the state `particles` with forces `f0` (`h` the step, `kdrag` the
    /// drag coefficient); the result is in `self.dv`.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        solver: &Solver,
        h: T,
        kdrag: T,
        particles: &[Particle<T>],
        f0: &[Force<T>],
        offsets: &[u32],
        entries: &[SpringEntry<T>],
    ) -> SolveOutcome {
        let n = particles.len();
        let h2 = h * h;
        let row = |i: usize| &entries[offsets[i] as usize..offsets[i + 1] as usize];
        // implicit_rhs: r = b, the preconditioner, the first direction.
        for i in 0..n {
            let me = &particles[i];
            if me.inv_mass == T::ZERO {
                self.r[i] = V3::zero();
                self.pinv[i] = V3::zero();
                self.p[i] = V3::zero();
                self.dv[i] = V3::zero();
                continue;
            }
            let va = v3(me.velocity);
            let mut b = h * force(&f0[i]);
            let mut diag = V3::splat(me.mass + h * kdrag);
            for e in row(i) {
                let other = &particles[e.other as usize];
                if let Some((nrm, phi)) = spring_geometry(me, other, e) {
                    let u = va - v3(other.velocity);
                    let nn = nrm.dot(u) * nrm;
                    let su = nn + phi * (u - nn);
                    b -= (h2 * e.ks) * su;
                    let n2 = nrm.mul_elem(nrm);
                    diag += (h * e.kd) * n2 + (h2 * e.ks) * (n2 + phi * (V3::splat(T::ONE) - n2));
                }
            }
            self.r[i] = b;
            self.pinv[i] = V3::new(T::ONE / diag.x, T::ONE / diag.y, T::ONE / diag.z);
            // The first direction: p = z, dv = 0.
            self.p[i] = self.r[i].mul_elem(self.pinv[i]);
            self.dv[i] = V3::zero();
        }
        // cg_start
        let r = &self.r;
        let pinv = &self.pinv;
        let bb = tree_sum(n, |i| r[i].dot(r[i]));
        let mut rz = tree_sum(n, |i| r[i].dot(r[i].mul_elem(pinv[i])));
        let tol = T::from_f32(solver.cg_tolerance);
        let mut converged = bb == T::ZERO;
        let mut rr = bb;
        let mut iterations = 0u32;
        for _ in 0..solver.cg_max_iterations {
            if converged {
                break;
            }
            // cg_apply: q = A p.
            for i in 0..n {
                let me = &particles[i];
                if me.inv_mass == T::ZERO {
                    self.q[i] = V3::zero();
                    continue;
                }
                let pa = self.p[i];
                let mut q = (me.mass + h * kdrag) * pa;
                for e in row(i) {
                    let other = &particles[e.other as usize];
                    if let Some((nrm, phi)) = spring_geometry(me, other, e) {
                        let u = pa - self.p[e.other as usize];
                        let nn = nrm.dot(u) * nrm;
                        let su = nn + phi * (u - nn);
                        q += (h * e.kd) * nn + (h2 * e.ks) * su;
                    }
                }
                self.q[i] = q;
            }
            // cg_alpha
            let (p, q) = (&self.p, &self.q);
            let pq = tree_sum(n, |i| p[i].dot(q[i]));
            if pq <= T::ZERO {
                converged = true;
                break;
            }
            let alpha = rz / pq;
            // cg_update
            for i in 0..n {
                self.dv[i] += alpha * self.p[i];
                self.r[i] -= alpha * self.q[i];
            }
            let (r, pinv) = (&self.r, &self.pinv);
            rr = tree_sum(n, |i| r[i].dot(r[i]));
            let rz_new = tree_sum(n, |i| r[i].dot(r[i].mul_elem(pinv[i])));
            // cg_beta
            iterations += 1;
            if rr <= tol * tol * bb {
                converged = true;
                break;
            }
            let beta = rz_new / rz;
            rz = rz_new;
            // cg_direction
            for i in 0..n {
                self.p[i] = self.r[i].mul_elem(self.pinv[i]) + beta * self.p[i];
            }
        }
        SolveOutcome {
            iterations,
            converged,
            residual: if bb > T::ZERO {
                (rr.to_f64() / bb.to_f64()).sqrt()
            } else {
                0.0
            },
            b_norm: bb.to_f64().sqrt(),
        }
    }
}
