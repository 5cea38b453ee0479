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

use crate::layout::dispatch::WORKGROUP_SIZE;
use crate::layout::{Particle, SpringEntry, State};
use crate::real::{Real, V3};
use crate::scene::Solver;

use super::multigrid::{smooth, Multigrid};
use super::passes::{force, v3, Force};
use super::team::{self, Shared};
use crate::layout::multigrid::Hierarchy;

const REDUCE_SIZE: usize = crate::layout::dispatch::REDUCE_SIZE as usize;

/// The sum of `value(i)` for i in 0..n in the GPU's order: each run of 64 values is summed by
/// a halving tree (t += t + 32, ..., t += t + 1), then thread t of one 256-wide workgroup adds
/// the partial sums t, t + 256, t + 512, ... in turn, and a halving tree sums the 256.
pub fn tree_sum<T: Real>(n: usize, value: impl Fn(usize) -> T) -> T {
    let groups = n.div_ceil(GROUP).max(1);
    let partial: Vec<T> = (0..groups).map(|g| group_sum(g, n, &value)).collect();
    reduce_partials(&partial)
}

/// Workgroup `g`'s partial sum of `value(i)` for its 64 values of i (those below n): the
/// halving tree of [`tree_sum`].
fn group_sum<T: Real>(g: usize, n: usize, value: impl Fn(usize) -> T) -> T {
    let mut shared = [T::ZERO; GROUP];
    for (t, slot) in shared.iter_mut().enumerate() {
        let i = g * GROUP + t;
        *slot = if i < n { value(i) } else { T::ZERO };
    }
    halving_tree(&mut shared);
    shared[0]
}

/// One workgroup's values in [`tree_sum`].
const GROUP: usize = WORKGROUP_SIZE as usize;

/// Workgroups of rows per member of the solve's team, at least: below that a member's phase
/// is shorter than its barrier.
const GROUPS_PER_MEMBER: usize = 16;

/// How many threads run a solve over `groups` workgroups of rows: one per rayon thread
/// (`RAYON_NUM_THREADS`, else a core each) unless `members` says, each with at least
/// [`GROUPS_PER_MEMBER`]. The result is the same for any count.
fn team_size(groups: usize, members: Option<usize>) -> usize {
    members
        .unwrap_or_else(rayon::current_num_threads)
        .min(groups / GROUPS_PER_MEMBER)
        .max(1)
}

/// Where a CG solve's iterations ended.
#[derive(Clone, Copy)]
struct CgEnd<T> {
    converged: bool,
    rr: T,
    iterations: u32,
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

/// Replacements in a row whose true residual, already below the accept bound, did not fall
/// below 0.99 times the best so far before the solve counts as stagnated and stops iterating
/// (above the bound a slow solve is not stagnation, and it goes on to its iteration limit).
pub const STALLS: u32 = 2;

use crate::layout::solve::{ACCEPT_CAP, CG_REPLACE_EVERY};

/// How one implicit step's solve went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveOutcome {
    pub iterations: u32,
    /// |r| <= tolerance |b|.
    pub converged: bool,
    /// Stopped short of the tolerance (stagnated, or out of iterations) with |r| below the
    /// accept bound: the step is taken, with a counted warning.
    pub accepted: bool,
    /// |r| / |b| at the end (0 when b = 0).
    pub residual: f64,
    /// |b|, the right-hand side's norm.
    pub b_norm: f64,
    /// The accept bound this solve was judged by, as a relative residual.
    pub bound: f64,
}

/// A symmetric 3 x 3 block: xx, yy, zz, xy, xz, yz.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Block<T: Real> {
    pub d: V3<T>,
    pub o: V3<T>,
}

impl<T: Real> Block<T> {
    /// s I.
    pub fn scalar(s: T) -> Self {
        Block {
            d: V3::splat(s),
            o: V3::zero(),
        }
    }
    /// self += a n n^T + c I (`add_spring` in WGSL).
    pub fn add_spring(&mut self, n: V3<T>, a: T, c: T) {
        self.d += (a * n).mul_elem(n) + V3::splat(c);
        self.o += a * V3::new(n.x * n.y, n.x * n.z, n.y * n.z);
    }
    /// self += other.
    pub fn add(&mut self, other: Block<T>) {
        self.d += other.d;
        self.o += other.o;
    }
    /// The adjugate and determinant: inverse = adjugate / det (`block_inverse` in WGSL).
    pub fn adjugate(self) -> (Block<T>, T) {
        let (xx, yy, zz) = (self.d.x, self.d.y, self.d.z);
        let (xy, xz, yz) = (self.o.x, self.o.y, self.o.z);
        let a00 = yy * zz - yz * yz;
        let a11 = xx * zz - xz * xz;
        let a22 = xx * yy - xy * xy;
        let a01 = xz * yz - xy * zz;
        let a02 = xy * yz - xz * yy;
        let a12 = xy * xz - xx * yz;
        let det = xx * a00 + xy * a01 + xz * a02;
        (
            Block {
                d: V3::new(a00, a11, a22),
                o: V3::new(a01, a02, a12),
            },
            det,
        )
    }
    /// The inverse (zero where the block is singular).
    pub fn inverse(self) -> Block<T> {
        let (adj, det) = self.adjugate();
        if det > T::ZERO {
            let inv = T::ONE / det;
            Block {
                d: inv * adj.d,
                o: inv * adj.o,
            }
        } else {
            Block::default()
        }
    }
    /// self r.
    pub fn apply(self, r: V3<T>) -> V3<T> {
        V3::new(
            self.d.x * r.x + self.o.x * r.y + self.o.y * r.z,
            self.o.x * r.x + self.d.y * r.y + self.o.z * r.z,
            self.o.y * r.x + self.o.z * r.y + self.d.z * r.z,
        )
    }
}

/// The solve's vectors, kept between steps so that no step allocates. `dv` is also the next
/// step's first guess (warm start); block descent keeps its iterate in `p`.
#[derive(Clone, Debug, Default)]
pub struct ImplicitSolve<T: Real> {
    pub dv: Vec<V3<T>>,
    r: Vec<V3<T>>,
    pub(crate) p: Vec<V3<T>>,
    q: Vec<V3<T>>,
    /// The preconditioned residual P r.
    z: Vec<V3<T>>,
    b: Vec<V3<T>>,
    /// The last step's own right-hand side, for the accept bound's change (`b_step` of
    /// `layout::CgRow`: a correction's b is not kept here).
    b_step: Vec<V3<T>>,
    pinv: Vec<Block<T>>,
    /// The iterations' partial sums, a workgroup each: p . q, r . r, r . z.
    partials: Vec<T>,
    /// Each spring entry's geometry at the stage's state (the GPU recomputes it; the same
    /// bits either way).
    geometry: Vec<Option<(V3<T>, T)>>,
    /// Solves so far (the first one has no previous right-hand side to compare with).
    solves: u64,
    /// Threads for the iterations; `None`: one a rayon thread ([`team_size`]).
    members: Option<usize>,
    /// The multigrid preconditioner, where the scene's spring graph coarsens (else block
    /// Jacobi, `pinv`).
    mg: Option<Multigrid<T>>,
    /// |b|^2 of the last solve.
    last_bb: T,
    /// The last Newton correction's |b|^2 over that of the solve before it, at most 1.
    forcing2: T,
}

/// One spring's geometry at the stage's state: the unit direction and phi.
pub(crate) fn spring_geometry<T: Real>(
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

/// Row `i` of A applied to `x`: (m_i + h k_drag) x_i + sum h k_d n (n.u) + h^2 S u with
/// u = x_i - x_b (`apply_row` in WGSL).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn apply_row<T: Real>(
    h: T,
    kdrag: T,
    me: &Particle<T>,
    i: usize,
    x: &[V3<T>],
    row: &[SpringEntry<T>],
    geometry: &[Option<(V3<T>, T)>],
) -> V3<T> {
    apply_row_by(h, kdrag, me, i, |j| x[j], row, geometry)
}

/// [`apply_row`] with x given element by element.
#[allow(clippy::too_many_arguments)]
#[inline]
fn apply_row_by<T: Real>(
    h: T,
    kdrag: T,
    me: &Particle<T>,
    i: usize,
    x: impl Fn(usize) -> V3<T>,
    row: &[SpringEntry<T>],
    geometry: &[Option<(V3<T>, T)>],
) -> V3<T> {
    let h2 = h * h;
    let xa = x(i);
    let mut q = (me.mass + h * kdrag) * xa;
    for (e, g) in row.iter().zip(geometry) {
        if let Some((nrm, phi)) = *g {
            let u = xa - x(e.other as usize);
            let nn = nrm.dot(u) * nrm;
            let su = nn + phi * (u - nn);
            q += (h * e.kd) * nn + (h2 * e.ks) * su;
        }
    }
    q
}

impl<T: Real> ImplicitSolve<T> {
    /// The residual r after the last solve (b - A dv).
    pub fn residual(&self) -> &[V3<T>] {
        &self.r
    }
    /// The block-Jacobi preconditioner (the inverse of A's 3 x 3 diagonal blocks) of the
    /// last solve.
    pub fn preconditioner(&self) -> &[Block<T>] {
        &self.pinv
    }

    pub fn new(n: usize) -> Self {
        ImplicitSolve {
            dv: vec![V3::zero(); n],
            r: vec![V3::zero(); n],
            p: vec![V3::zero(); n],
            q: vec![V3::zero(); n],
            z: vec![V3::zero(); n],
            b: vec![V3::zero(); n],
            b_step: vec![V3::zero(); n],
            pinv: vec![Block::default(); n],
            partials: Vec::new(),
            geometry: Vec::new(),
            solves: 0,
            members: None,
            mg: None,
            last_bb: T::ZERO,
            forcing2: T::ZERO,
        }
    }

    /// Preconditions by a multigrid V-cycle over `hierarchy` (none: block Jacobi), for the
    /// spring rows `offsets`.
    pub fn with_multigrid(mut self, hierarchy: &Hierarchy, offsets: &[u32]) -> Self {
        let n = self.dv.len();
        self.mg = (!hierarchy.is_empty()).then(|| Multigrid::new(hierarchy.clone(), n, offsets));
        self
    }

    /// Forgets the warm start (a state set from outside starts from dv = 0, as on the GPU).
    pub fn forget(&mut self) {
        self.dv.iter_mut().for_each(|d| *d = V3::zero());
        self.b.iter_mut().for_each(|d| *d = V3::zero());
        self.b_step.iter_mut().for_each(|d| *d = V3::zero());
    }

    /// Solves for dv at the state `particles` with forces `f0` (`h` the step, `kdrag` the
    /// drag coefficient), from the last step's dv; the result is in `self.dv`.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        solver: &Solver,
        floor: T,
        h: T,
        kdrag: T,
        particles: &[Particle<T>],
        f0: &[Force<T>],
        offsets: &[u32],
        entries: &[SpringEntry<T>],
        newton: Option<&[State<T>]>,
    ) -> SolveOutcome {
        let n = particles.len();
        let h2 = h * h;
        let rows = |i: usize| offsets[i] as usize..offsets[i + 1] as usize;
        self.geometry.clear();
        for (i, me) in particles.iter().enumerate() {
            for e in &entries[rows(i)] {
                self.geometry
                    .push(spring_geometry(me, &particles[e.other as usize], e));
            }
        }
        let geo = |i: usize| &self.geometry[rows(i)];
        // implicit_rhs: b, the block preconditioner, r = b - A dv from the last step's dv,
        // the first direction p = z; and |b - b_last|^2, the right-hand side's change.
        let mut db = vec![T::ZERO; n];
        let mut rz_cold = vec![T::ZERO; n];
        for i in 0..n {
            let me = &particles[i];
            if me.inv_mass == T::ZERO {
                self.r[i] = V3::zero();
                self.pinv[i] = Block::default();
                self.p[i] = V3::zero();
                self.b[i] = V3::zero();
                continue;
            }
            let va = v3(me.velocity);
            let mut b = h * force(&f0[i]);
            if let Some(base) = newton {
                // newton_rhs: the nonlinear step's residual at (x_k, v_k).
                b -= me.mass * (va - v3(base[i].velocity));
            }
            let mut diag = Block::scalar(me.mass + h * kdrag);
            for (e, g) in entries[rows(i)].iter().zip(geo(i)) {
                let other = &particles[e.other as usize];
                if let Some((nrm, phi)) = *g {
                    let u = va - v3(other.velocity);
                    let nn = nrm.dot(u) * nrm;
                    if newton.is_none() {
                        let su = nn + phi * (u - nn);
                        b -= (h2 * e.ks) * su;
                    }
                    let ks = h2 * e.ks;
                    diag.add_spring(nrm, h * e.kd + ks * (T::ONE - phi), ks * phi);
                }
            }
            let (w, change) = if newton.is_some() {
                // A correction starts from 0, and is taken at the cap (`accept_bound2`): an
                // inexact Newton step converges for any forcing term below 1.
                self.dv[i] = V3::zero();
                let cap = T::from_f32(ACCEPT_CAP);
                (V3::zero(), T::from_f32(4.0) * cap * cap * b.dot(b))
            } else {
                let w = apply_row(h, kdrag, me, i, &self.dv, &entries[rows(i)], geo(i));
                let change = b - self.b_step[i];
                self.b_step[i] = b;
                (w, change.dot(change))
            };
            db[i] = change;
            self.b[i] = b;
            self.r[i] = b - w;
            self.pinv[i] = diag.inverse();
            self.p[i] = self.pinv[i].apply(self.r[i]);
            rz_cold[i] = b.dot(self.pinv[i].apply(b));
        }
        // cg_start
        let (b, r, p) = (&self.b, &self.r, &self.p);
        let bb = tree_sum(n, |i| b[i].dot(b[i]));
        let mut rr = tree_sum(n, |i| r[i].dot(r[i]));
        let mut rz = tree_sum(n, |i| r[i].dot(p[i]));
        let rz_b = tree_sum(n, |i| rz_cold[i]);
        // The first solve of a run has no last step to measure its truncation error by: it
        // is taken at the cap, as after a state set from outside (`forget`: b_step = 0).
        let change = if self.solves == 0 {
            let cap = T::from_f32(ACCEPT_CAP);
            T::from_f32(4.0) * cap * cap * bb
        } else {
            tree_sum(n, |i| db[i])
        };
        // cg_cold: the last step's dv is no better than none (a contact or a release changed
        // the step): start from dv = 0.
        if rr >= bb {
            for i in 0..n {
                self.dv[i] = V3::zero();
                self.r[i] = self.b[i];
                self.p[i] = self.pinv[i].apply(self.b[i]);
            }
            rr = bb;
            rz = rz_b;
        }
        self.z.resize(n, V3::zero());
        if let Some(mg) = self.mg.as_mut() {
            // mg_build, then the first direction from z = M(r): mg_coarse, mg_post, cg_first
            // (r.z) and cg_direction with beta = 0.
            mg.build(h, kdrag, particles, offsets, entries, &self.geometry);
            mg.coarse(&self.r);
            for i in 0..n {
                self.z[i] = precondition(particles, i, mg, &self.r, &self.pinv);
            }
            let (r, z) = (&self.r, &self.z);
            rz = tree_sum(n, |i| r[i].dot(z[i]));
            for i in 0..n {
                self.p[i] = self.z[i] + T::ZERO * self.p[i];
            }
        }
        self.solves += 1;
        let bound2 = accept_bound2(floor, bb, change);
        // A Newton correction is an inexact Newton step: solved to the accept cap, no
        // further (its forcing term; the step's own solve keeps cg_tolerance).
        let cap = T::from_f32(ACCEPT_CAP);
        let tol2 = if newton.is_some() {
            let tol = T::from_f32(solver.cg_tolerance.max(ACCEPT_CAP));
            self.forcing2 = if self.last_bb > T::ZERO {
                (bb / self.last_bb).min(T::ONE)
            } else {
                T::ZERO
            };
            tol * tol
        } else {
            let tol = T::from_f32(solver.cg_tolerance);
            (tol * tol).max(cap * cap * self.forcing2)
        };
        self.last_bb = bb;
        // At least one iteration unless b = 0: a warm start that already meets the tolerance
        // is the last step's solution, and taking it unchanged step after step lags the
        // forces by a step, an error that adds up over a contact of many steps (measured: a
        // soft-sphere pair's restitution off by 13% at dt = 1e-5).
        let converged = bb == T::ZERO;
        let groups = n.div_ceil(GROUP).max(1);
        let members = team_size(groups, self.members);
        self.partials.resize(3 * groups, T::ZERO);
        let end = {
            let barrier = team::SpinBarrier::new(members);
            let dv = Shared::new(&mut self.dv);
            let r = Shared::new(&mut self.r);
            let p = Shared::new(&mut self.p);
            let q = Shared::new(&mut self.q);
            let z = Shared::new(&mut self.z);
            let partials = Shared::new(&mut self.partials);
            let mg = self.mg.as_mut().map(team::Solo::new);
            let (b, pinv, geometry) = (&self.b, &self.pinv, &self.geometry);
            let max_iterations = solver.cg_max_iterations;
            let row = |i: usize, x: &[V3<T>]| {
                let me = &particles[i];
                if me.inv_mass == T::ZERO {
                    V3::zero()
                } else {
                    let rs = rows(i);
                    apply_row(h, kdrag, me, i, x, &entries[rs.clone()], &geometry[rs])
                }
            };
            team::run(members, |m, members| {
                let mine = team::share(groups, m, members);
                let own = mine.start * GROUP..(mine.end * GROUP).min(n);
                let (pq_at, rr_at, rz_at) = (0, groups, 2 * groups);
                // Workgroup g's partial sums of r.r and r.z, each by its halving tree.
                // SAFETY: g is one of this member's workgroups (`mine`).
                let sums = |g: usize, mut rr_g: [T; GROUP], mut rz_g: [T; GROUP]| unsafe {
                    halving_tree(&mut rr_g);
                    halving_tree(&mut rz_g);
                    partials.set(rr_at + g, rr_g[0]);
                    partials.set(rz_at + g, rz_g[0]);
                };
                // Each member's copy of the loop's scalars, computed alike from the partials.
                let mut end = CgEnd {
                    converged,
                    rr,
                    iterations: 0,
                };
                let mut rz = rz;
                let mut best = rr;
                let mut stalls = 0u32;
                // SAFETY (every access below): a phase writes only this member's rows `own`
                // and partials `mine`, and reads other rows only after the barrier that ends
                // the phase writing them (team::Shared).
                for _ in 0..max_iterations {
                    if end.converged {
                        break;
                    }
                    // cg_apply: q = A p, and the partial sums of p . q.
                    {
                        let p_all = unsafe { p.all() };
                        for g in mine.clone() {
                            let s = group_sum(g, n, |i| {
                                let qi = row(i, p_all);
                                unsafe { q.set(i, qi) };
                                p_all[i].dot(qi)
                            });
                            unsafe { partials.set(pq_at + g, s) };
                        }
                    }
                    barrier.wait();
                    // cg_alpha
                    let pq = reduce_partials(&unsafe { partials.all() }[pq_at..pq_at + groups]);
                    if pq <= T::ZERO {
                        // No direction left: r = 0 (or rounding of it).
                        end.converged = end.rr <= tol2 * bb;
                        break;
                    }
                    let alpha = rz / pq;
                    // cg_update (and cg_replace: the true residual, once every dv is
                    // updated), then z = P r and the partial sums of r . r and r . z.
                    end.iterations += 1;
                    let replace = end.iterations.is_multiple_of(CG_REPLACE_EVERY);
                    if replace {
                        for i in own.clone() {
                            unsafe { dv.set(i, dv.get(i) + alpha * p.get(i)) };
                        }
                        barrier.wait();
                    }
                    // The neighbours' dv, read only where this phase writes none.
                    let dv_all = replace.then(|| unsafe { dv.all() });
                    for g in mine.clone() {
                        let (mut rr_g, mut rz_g) = ([T::ZERO; GROUP], [T::ZERO; GROUP]);
                        for t in 0..GROUP {
                            let i = g * GROUP + t;
                            if i >= n {
                                break;
                            }
                            let ri = if let Some(dv_all) = dv_all {
                                b[i] - row(i, dv_all)
                            } else {
                                unsafe { dv.set(i, dv.get(i) + alpha * p.get(i)) };
                                unsafe { r.get(i) - alpha * q.get(i) }
                            };
                            unsafe { r.set(i, ri) };
                            if mg.is_none() {
                                let zi = pinv[i].apply(ri);
                                unsafe { z.set(i, zi) };
                                rr_g[t] = ri.dot(ri);
                                rz_g[t] = ri.dot(zi);
                            }
                        }
                        if mg.is_none() {
                            sums(g, rr_g, rz_g);
                        }
                    }
                    barrier.wait();
                    if let Some(mg) = &mg {
                        // mg_coarse, by one member.
                        if m == 0 {
                            unsafe { mg.get_mut().coarse(r.all()) };
                        }
                        barrier.wait();
                        // mg_post: z = S(r) + P x', and the partial sums of r.r and r.z.
                        let (mg, r_all) = unsafe { (mg.get(), r.all()) };
                        for g in mine.clone() {
                            let (mut rr_g, mut rz_g) = ([T::ZERO; GROUP], [T::ZERO; GROUP]);
                            for t in 0..GROUP {
                                let i = g * GROUP + t;
                                if i >= n {
                                    break;
                                }
                                let zi = precondition(particles, i, mg, r_all, pinv);
                                unsafe { z.set(i, zi) };
                                rr_g[t] = r_all[i].dot(r_all[i]);
                                rz_g[t] = r_all[i].dot(zi);
                            }
                            sums(g, rr_g, rz_g);
                        }
                        barrier.wait();
                    }
                    let all = unsafe { partials.all() };
                    end.rr = reduce_partials(&all[rr_at..rr_at + groups]);
                    let rz_new = reduce_partials(&all[rz_at..rz_at + groups]);
                    // cg_beta
                    if end.rr <= tol2 * bb {
                        end.converged = true;
                        break;
                    }
                    if end.iterations.is_multiple_of(CG_REPLACE_EVERY) {
                        if end.rr < T::from_f32(0.99) * best {
                            best = end.rr;
                            stalls = 0;
                        } else if end.rr <= bound2 {
                            stalls += 1;
                            if stalls >= STALLS {
                                break;
                            }
                        }
                    }
                    let beta = rz_new / rz;
                    rz = rz_new;
                    // cg_direction
                    for i in own.clone() {
                        unsafe { p.set(i, z.get(i) + beta * p.get(i)) };
                    }
                    barrier.wait();
                }
                end
            })
        };
        let CgEnd {
            converged,
            rr,
            iterations,
        } = end;
        // cg_finish: a solve that stopped short is taken below the accept bound.
        let accepted = !converged && rr <= bound2;
        SolveOutcome {
            iterations,
            converged,
            accepted,
            residual: if bb > T::ZERO {
                (rr.to_f64() / bb.to_f64()).sqrt()
            } else {
                0.0
            },
            b_norm: bb.to_f64().sqrt(),
            bound: if bb > T::ZERO {
                (bound2.to_f64() / bb.to_f64()).sqrt()
            } else {
                0.0
            },
        }
    }
}

/// The multigrid preconditioner's z for particle i (`mg_post_of` in WGSL), once the coarse
/// levels have their correction from r: z = S(r) + P x', the fine level's smoothing plus
/// the particle's aggregate's correction (zero for a pinned particle).
#[inline]
fn precondition<T: Real>(
    particles: &[Particle<T>],
    i: usize,
    mg: &Multigrid<T>,
    r: &[V3<T>],
    pinv: &[Block<T>],
) -> V3<T> {
    if particles[i].inv_mass == T::ZERO {
        return V3::zero();
    }
    smooth(pinv[i], r[i]) + mg.correction()[mg.parent(i)]
}

/// The accept bound on |r|^2 (`accept_bound2` in WGSL): the larger of the f32 floor
/// (`floor`, relative, from the conditioning: `scene::stability::solve_floor`) and the step's own
/// truncation error, half the right-hand side's change since the last step (|b - b_last| / 2,
/// BE's O(h) local error relative to the impulse it applies), that capped at
/// [`ACCEPT_CAP`] |b|.
pub fn accept_bound2<T: Real>(floor: T, bb: T, change: T) -> T {
    let cap = T::from_f32(ACCEPT_CAP);
    let truncation = (T::from_f32(0.25) * change).min(cap * cap * bb);
    (floor * floor * bb).max(truncation)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// W3 (64 workgroups of rows) with a swirl of velocities, forces of gravity, and a base
    /// state for a Newton correction.
    #[allow(clippy::type_complexity)]
    fn swirling_w3() -> (
        crate::plan::Setup,
        Vec<u32>,
        Vec<SpringEntry<f32>>,
        Vec<Particle<f32>>,
        Vec<Force<f32>>,
        Vec<State<f32>>,
    ) {
        let text = include_str!("../../../examples/hard/w3_cloth.toml");
        let setup = crate::plan::lower(&crate::scene::file::parse(text, "w3_cloth.toml").unwrap());
        assert_eq!(setup.plan.substeps, 1);
        let (offsets, entries) = (setup.springs.offsets.clone(), setup.springs.entries.clone());
        let mut particles = setup.particles.clone();
        for (i, p) in particles.iter_mut().enumerate() {
            let (x, z) = (p.position[0] - 0.63, p.position[2] - 0.63);
            let wobble = ((i * 2_654_435_761) % 1000) as f32 * 1e-4;
            p.velocity = [-z * 30.0 + wobble, 0.3 - wobble, x * 30.0];
        }
        let forces: Vec<Force<f32>> = particles
            .iter()
            .map(|p| [0.0, -9.81 * p.mass, 0.0, 0.0])
            .collect();
        let base: Vec<State<f32>> = particles
            .iter()
            .map(|p| State {
                velocity: [p.velocity[0], p.velocity[1] - 0.01, p.velocity[2]],
                ..State::default()
            })
            .collect();
        (setup, offsets, entries, particles, forces, base)
    }

    /// Gravity and the springs' forces at `state`.
    fn forces_at(
        state: &[Particle<f32>],
        offsets: &[u32],
        entries: &[SpringEntry<f32>],
    ) -> Vec<Force<f32>> {
        (0..state.len())
            .map(|i| {
                let me = v3(state[i].position);
                let mut f = V3::new(0.0, -9.81 * state[i].mass, 0.0);
                for e in &entries[offsets[i] as usize..offsets[i + 1] as usize] {
                    let d = me - v3(state[e.other as usize].position);
                    let len = d.dot(d).sqrt();
                    f -= (e.ks * (len - e.rest_length) / len) * d;
                }
                [f.x, f.y, f.z, 0.0]
            })
            .collect()
    }

    /// A step's update: v += dv, x += h v.
    fn advance(state: &mut [Particle<f32>], dv: &[V3<f32>], h: f32) {
        for (p, dv) in state.iter_mut().zip(dv) {
            for (k, d) in [dv.x, dv.y, dv.z].into_iter().enumerate() {
                p.velocity[k] += d;
                p.position[k] += h * p.velocity[k];
            }
        }
    }

    /// One solve at `state` with its forces ([`forces_at`]), `base` for a correction.
    fn solve_at(
        solve: &mut ImplicitSolve<f32>,
        setup: &crate::plan::Setup,
        (offsets, entries): (&[u32], &[SpringEntry<f32>]),
        state: &[Particle<f32>],
        base: Option<&[State<f32>]>,
    ) -> SolveOutcome {
        let forces = forces_at(state, offsets, entries);
        let h = setup.params.dt;
        let floor = setup.params.cg_floor;
        solve.solve(
            &setup.plan.solver,
            floor,
            h,
            0.0,
            state,
            &forces,
            offsets,
            entries,
            base,
        )
    }

    /// The state's velocities as a correction's base (v0).
    fn velocities(state: &[Particle<f32>]) -> Vec<State<f32>> {
        state
            .iter()
            .map(|p| State {
                velocity: p.velocity,
                ..State::default()
            })
            .collect()
    }

    /// After a Newton correction whose |b| is about its step's (W3's linearised step is far
    /// from backward Euler's), the next step's solve stops at the accept cap times that
    /// ratio, not at cg_tolerance: converged there, above cg_tolerance, in fewer
    /// iterations than the same solve held to cg_tolerance, which stagnates in f32 first.
    #[test]
    fn the_step_solve_is_as_exact_as_its_correction() {
        let (setup, offsets, entries, particles, _, _) = swirling_w3();
        let h = setup.params.dt;
        let rows = (offsets.as_slice(), entries.as_slice());
        let mut solve = ImplicitSolve::<f32>::new(particles.len());
        let mut state = particles.clone();
        let step = |solve: &mut ImplicitSolve<f32>, state: &[Particle<f32>], base| {
            solve_at(solve, &setup, rows, state, base)
        };
        let first = step(&mut solve, &state, None);
        assert_eq!(solve.forcing2, 0.0, "no correction yet");
        let v0 = velocities(&state);
        advance(&mut state, &solve.dv, h);
        let correction = step(&mut solve, &state, Some(&v0));
        let ratio2 = (correction.b_norm / first.b_norm).powi(2).min(1.0);
        assert!(
            ((solve.forcing2 as f64) / ratio2 - 1.0).abs() < 1e-5,
            "forcing {} against |b| ratio^2 {ratio2}",
            solve.forcing2
        );
        assert!(
            ratio2 > 0.1,
            "W3's correction is about as large as its step: {ratio2}"
        );
        advance(&mut state, &solve.dv, h);
        let mut tight = solve.clone();
        tight.forcing2 = 0.0;
        let loose = step(&mut solve, &state, None);
        let held = step(&mut tight, &state, None);
        let tol = setup.plan.solver.cg_tolerance as f64;
        let bound = (ACCEPT_CAP as f64) * ratio2.sqrt();
        assert!(loose.converged, "{loose:?}");
        assert!(
            loose.residual <= bound * (1.0 + 1e-5) && loose.residual > 10.0 * tol,
            "stopped at {:e}, the forcing's bound {bound:e}",
            loose.residual
        );
        assert!(
            loose.iterations * 2 < held.iterations,
            "{} iterations against {} held to cg_tolerance",
            loose.iterations,
            held.iterations
        );
    }

    /// A step's accept bound measures its right-hand side's change against the last step's,
    /// not against the Newton correction solved in between: on the example stiff cloth at
    /// dt = 1e-5, the twelfth step's bound is its truncation term |b_12 - b_11| / 2, under
    /// the cap, where |b_12 - b_correction| / 2 would have put it twice as high or more.
    #[test]
    fn the_accept_bound_compares_steps_with_steps() {
        let text = include_str!("../../../examples/hard/stiff_cloth.toml");
        let mut scene = crate::scene::file::parse(text, "stiff_cloth.toml").unwrap();
        // Short steps: the right-hand side changes by well under the cap from one to the next.
        scene.dt = 1e-5;
        let setup = crate::plan::lower(&scene);
        assert_eq!(setup.plan.substeps, 1);
        let (offsets, entries) = (setup.springs.offsets.clone(), setup.springs.entries.clone());
        let particles = setup.particles.clone();
        let h = setup.params.dt;
        let floor = setup.params.cg_floor;
        let rows = (offsets.as_slice(), entries.as_slice());
        let mut solve = ImplicitSolve::<f32>::new(particles.len());
        let mut state = particles.clone();
        let step = |solve: &mut ImplicitSolve<f32>,
                    state: &[Particle<f32>],
                    base: Option<&[State<f32>]>| {
            solve_at(solve, &setup, rows, state, base)
        };
        let change2 =
            |a: &[V3<f32>], b: &[V3<f32>]| tree_sum(a.len(), |i| (a[i] - b[i]).dot(a[i] - b[i]));
        // Steps of (solve, correction), the last one's solve checked.
        let (mut b_last_step, mut b_correction) = (Vec::new(), Vec::new());
        let mut third = None;
        for k in 0..12 {
            let outcome = step(&mut solve, &state, None);
            if k == 11 {
                third = Some(outcome);
                break;
            }
            b_last_step = solve.b.clone();
            let v0 = velocities(&state);
            advance(&mut state, &solve.dv, h);
            step(&mut solve, &state, Some(&v0));
            b_correction = solve.b.clone();
            for (p, dv) in state.iter_mut().zip(&solve.dv) {
                for (c, d) in [dv.x, dv.y, dv.z].into_iter().enumerate() {
                    p.velocity[c] += d;
                    p.position[c] += h * d;
                }
            }
        }
        let third = third.unwrap();
        let b1 = b_last_step;
        let b3 = &solve.b;
        let bb3 = tree_sum(b3.len(), |i| b3[i].dot(b3[i]));
        let relative = |bound2: f32| (bound2 as f64 / bb3 as f64).sqrt();
        let against_step = relative(accept_bound2(floor, bb3, change2(b3, &b1)));
        let against_correction = relative(accept_bound2(floor, bb3, change2(b3, &b_correction)));
        assert!(
            (third.bound - against_step).abs() <= 1e-6 * against_step,
            "bound {:e}, against the last step {against_step:e}, against the correction {against_correction:e}",
            third.bound
        );
        assert!(
            against_step < 0.5 * against_correction,
            "against the last step {against_step:e}, against the correction {against_correction:e}"
        );
    }

    /// The solve's bits do not depend on how many threads run it: W3 (64 workgroups of rows)
    /// with a swirl of velocities, three solves in a row (cold, then warm starts, one a Newton
    /// correction) on teams of 1, 2, 3 and 4, every dv and outcome the same as the lone
    /// thread's, and the solves long enough to pass replacements and the stagnation test.
    #[test]
    fn the_team_size_changes_no_bit() {
        let (setup, offsets, entries, particles, forces, base) = swirling_w3();
        let h = setup.params.dt;
        let floor = setup.params.cg_floor;
        let run = |members: usize| {
            let mut solve = ImplicitSolve::<f32>::new(particles.len());
            solve.members = Some(members);
            let mut state = particles.clone();
            let mut out = Vec::new();
            for newton in [None, None, Some(base.as_slice())] {
                let outcome = solve.solve(
                    &setup.plan.solver,
                    floor,
                    h,
                    0.0,
                    &state,
                    &forces,
                    &offsets,
                    &entries,
                    newton,
                );
                let bits: Vec<[u32; 3]> = solve
                    .dv
                    .iter()
                    .map(|d| [d.x.to_bits(), d.y.to_bits(), d.z.to_bits()])
                    .collect();
                out.push((outcome, bits));
                // The step's update, so that the next solve starts somewhere new.
                advance(&mut state, &solve.dv, h);
            }
            out
        };
        let lone = run(1);
        assert!(
            lone.iter()
                .all(|(o, _)| o.iterations > 2 * CG_REPLACE_EVERY),
            "{:?}",
            lone.iter().map(|(o, _)| o.iterations).collect::<Vec<_>>()
        );
        for members in [2, 3, 4] {
            assert_eq!(team_size(64, Some(members)), members);
            for (k, (one, many)) in lone.iter().zip(run(members)).enumerate() {
                assert_eq!(one.0, many.0, "solve {k}, {members} threads");
                assert!(
                    one.1 == many.1,
                    "solve {k}: dv differs on {members} threads"
                );
            }
        }
    }
}
