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

use super::block::Block;
use super::multigrid::{smooth, Multigrid};
use super::reduce::{group_sum, halving_tree, reduce_partials, tree_sum, GROUP};
use super::team::{self, Shared};
use crate::engine::cpu::common::{force, v3, Force};
use crate::layout::multigrid::Hierarchy;
use crate::layout::solve::{ACCEPT_CAP, CG_REPLACE_EVERY};
use crate::layout::{Particle, SpringEntry, State};
use crate::real::{Real, V3};
use crate::scene::Solver;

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

/// Replacements in a row whose true residual, already below the accept bound, did not fall
/// below 0.99 times the best so far before the solve counts as stagnated and stops iterating
/// (above the bound a slow solve is not stagnation, and it goes on to its iteration limit).
pub const STALLS: u32 = 2;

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
    /// drag coefficient), from the last step's dv; the result is in `self.dv`. The kernels of
    /// `shaders/solve/implicit_euler.wgsl` in their order, a function each.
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
        let a = System {
            h,
            kdrag,
            particles,
            offsets,
            entries,
        };
        self.measure_springs(&a);
        let rhs = self.implicit_rhs(&a, f0, newton);
        let mut start = self.cg_start(&rhs);
        if start.rr >= start.bb {
            self.cg_cold(&mut start);
        }
        self.z.resize(particles.len(), V3::zero());
        if self.mg.is_some() {
            start.rz = self.mg_first_direction(&a);
        }
        self.solves += 1;
        let bound2 = accept_bound2(floor, start.bb, start.change);
        let tol2 = self.tolerance2(solver, start.bb, newton.is_some());
        let end = self.cg_iterate(&a, &start, solver.cg_max_iterations, tol2, bound2);
        cg_finish(end, start.bb, bound2)
    }

    /// Each spring entry's geometry at the stage's state (the GPU recomputes it as it goes).
    fn measure_springs(&mut self, a: &System<T>) {
        self.geometry.clear();
        for (i, me) in a.particles.iter().enumerate() {
            for e in &a.entries[a.rows(i)] {
                self.geometry
                    .push(spring_geometry(me, &a.particles[e.other as usize], e));
            }
        }
    }

    /// `implicit_rhs` (or `newton_rhs` for a correction from `newton`): b, the block
    /// preconditioner, r = b - A dv from the last step's dv, the first direction p = z; with
    /// each particle's share of |b - b_last|^2 (the right-hand side's change) and of b.z.
    fn implicit_rhs(
        &mut self,
        a: &System<T>,
        f0: &[Force<T>],
        newton: Option<&[State<T>]>,
    ) -> Rhs<T> {
        let n = a.particles.len();
        let (h, kdrag) = (a.h, a.kdrag);
        let h2 = h * h;
        let mut db = vec![T::ZERO; n];
        let mut rz_cold = vec![T::ZERO; n];
        for i in 0..n {
            let me = &a.particles[i];
            if me.inv_mass == T::ZERO {
                self.r[i] = V3::zero();
                self.pinv[i] = Block::default();
                self.p[i] = V3::zero();
                self.b[i] = V3::zero();
                continue;
            }
            let geo = &self.geometry[a.rows(i)];
            let va = v3(me.velocity);
            let mut b = h * force(&f0[i]);
            if let Some(base) = newton {
                // newton_rhs: the nonlinear step's residual at (x_k, v_k).
                b -= me.mass * (va - v3(base[i].velocity));
            }
            let mut diag = Block::scalar(me.mass + h * kdrag);
            for (e, g) in a.entries[a.rows(i)].iter().zip(geo) {
                let other = &a.particles[e.other as usize];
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
                let w = apply_row(h, kdrag, me, i, &self.dv, &a.entries[a.rows(i)], geo);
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
        Rhs { db, rz_cold }
    }

    /// `cg_start`: |b|^2, |r|^2, r.z, b.z (for a cold start) and the right-hand side's
    /// change, each reduced in the GPU's order.
    fn cg_start(&self, rhs: &Rhs<T>) -> Start<T> {
        let n = rhs.db.len();
        let (b, r, p) = (&self.b, &self.r, &self.p);
        let bb = tree_sum(n, |i| b[i].dot(b[i]));
        let rr = tree_sum(n, |i| r[i].dot(r[i]));
        let rz = tree_sum(n, |i| r[i].dot(p[i]));
        let rz_b = tree_sum(n, |i| rhs.rz_cold[i]);
        // The first solve of a run has no last step to measure its truncation error by: it
        // is taken at the cap, as after a state set from outside (`forget`: b_step = 0).
        let change = if self.solves == 0 {
            let cap = T::from_f32(ACCEPT_CAP);
            T::from_f32(4.0) * cap * cap * bb
        } else {
            tree_sum(n, |i| rhs.db[i])
        };
        Start {
            bb,
            rr,
            rz,
            rz_b,
            change,
        }
    }

    /// `cg_cold`: the last step's dv is no better than none (a contact or a release changed
    /// the step): start from dv = 0.
    fn cg_cold(&mut self, start: &mut Start<T>) {
        for i in 0..self.b.len() {
            self.dv[i] = V3::zero();
            self.r[i] = self.b[i];
            self.p[i] = self.pinv[i].apply(self.b[i]);
        }
        start.rr = start.bb;
        start.rz = start.rz_b;
    }

    /// With multigrid: `mg_build`, then the first direction from z = M(r): `mg_coarse`,
    /// `mg_post`, `cg_first` (r.z, returned) and `cg_direction` with beta = 0.
    fn mg_first_direction(&mut self, a: &System<T>) -> T {
        let n = a.particles.len();
        let mg = self.mg.as_mut().expect("a multigrid solve");
        mg.build(
            a.h,
            a.kdrag,
            a.particles,
            a.offsets,
            a.entries,
            &self.geometry,
        );
        mg.coarse(&self.r);
        for i in 0..n {
            self.z[i] = precondition(a.particles, i, mg, &self.r, &self.pinv);
        }
        let (r, z) = (&self.r, &self.z);
        let rz = tree_sum(n, |i| r[i].dot(z[i]));
        for i in 0..n {
            self.p[i] = self.z[i] + T::ZERO * self.p[i];
        }
        rz
    }

    /// The squared relative tolerance the iterations stop at (`solve_tol2` in WGSL). A
    /// Newton correction is an inexact Newton step: solved to the accept cap, no further (its
    /// forcing term; the step's own solve keeps cg_tolerance).
    fn tolerance2(&mut self, solver: &Solver, bb: T, correction: bool) -> T {
        let cap = T::from_f32(ACCEPT_CAP);
        let tol2 = if correction {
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
        tol2
    }

    /// The CG iterations on the team: each iteration `cg_apply`, `cg_alpha`, `cg_update` (or
    /// `cg_replace`), with multigrid `mg_coarse` and `mg_post`, `cg_beta` and `cg_direction`,
    /// the phases apart at the team's barriers.
    fn cg_iterate(
        &mut self,
        a: &System<T>,
        start: &Start<T>,
        max_iterations: u32,
        tol2: T,
        bound2: T,
    ) -> CgEnd<T> {
        let n = a.particles.len();
        let bb = start.bb;
        // At least one iteration unless b = 0: a warm start that already meets the tolerance
        // is the last step's solution, and taking it unchanged step after step lags the
        // forces by a step, an error that adds up over a contact of many steps (measured: a
        // soft-sphere pair's restitution off by 13% at dt = 1e-5).
        let converged = bb == T::ZERO;
        let groups = n.div_ceil(GROUP).max(1);
        let members = team_size(groups, self.members);
        self.partials.resize(3 * groups, T::ZERO);
        let barrier = team::SpinBarrier::new(members);
        let it = Iteration {
            a,
            groups,
            dv: Shared::new(&mut self.dv),
            r: Shared::new(&mut self.r),
            p: Shared::new(&mut self.p),
            q: Shared::new(&mut self.q),
            z: Shared::new(&mut self.z),
            partials: Shared::new(&mut self.partials),
            mg: self.mg.as_mut().map(team::Solo::new),
            b: &self.b,
            pinv: &self.pinv,
            geometry: &self.geometry,
        };
        team::run(members, |m, members| {
            let mine = team::share(groups, m, members);
            let own = mine.start * GROUP..(mine.end * GROUP).min(n);
            // Each member's copy of the loop's scalars, computed alike from the partials.
            let mut end = CgEnd {
                converged,
                rr: start.rr,
                iterations: 0,
            };
            let mut rz = start.rz;
            let mut best = start.rr;
            let mut stalls = 0u32;
            // SAFETY (every phase): a phase writes only this member's rows `own` and
            // partials `mine`, and reads other rows only after the barrier that ends the
            // phase writing them (team::Shared).
            for _ in 0..max_iterations {
                if end.converged {
                    break;
                }
                unsafe { it.cg_apply(mine.clone()) };
                barrier.wait();
                // cg_alpha
                let pq = it.reduce(0);
                if pq <= T::ZERO {
                    // No direction left: r = 0 (or rounding of it).
                    end.converged = end.rr <= tol2 * bb;
                    break;
                }
                let alpha = rz / pq;
                end.iterations += 1;
                let replace = end.iterations.is_multiple_of(CG_REPLACE_EVERY);
                unsafe { it.cg_update(mine.clone(), own.clone(), alpha, replace, &barrier) };
                barrier.wait();
                if it.mg.is_some() {
                    unsafe { it.mg_coarse_and_post(m, mine.clone(), &barrier) };
                    barrier.wait();
                }
                end.rr = it.reduce(1);
                let rz_new = it.reduce(2);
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
                unsafe { it.cg_direction(own.clone(), beta) };
                barrier.wait();
            }
            end
        })
    }
}

/// The system a solve works on: A's step and drag, the state and the spring rows.
struct System<'a, T: Real> {
    h: T,
    kdrag: T,
    particles: &'a [Particle<T>],
    offsets: &'a [u32],
    entries: &'a [SpringEntry<T>],
}

impl<T: Real> System<'_, T> {
    /// Particle i's spring entries.
    fn rows(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i] as usize..self.offsets[i + 1] as usize
    }
}

/// What `implicit_rhs` leaves for `cg_start` to reduce, a value per particle.
struct Rhs<T> {
    /// |b - b_last|^2 (a correction: its share of the cap).
    db: Vec<T>,
    /// b . P b, a cold start's r.z.
    rz_cold: Vec<T>,
}

/// `cg_start`'s sums.
struct Start<T> {
    bb: T,
    rr: T,
    rz: T,
    rz_b: T,
    change: T,
}

/// The iterations' shared state, each vector written a row at a time by the member that owns
/// the row; its methods are the phases of an iteration, each a kernel of the GPU's loop.
struct Iteration<'a, T: Real> {
    a: &'a System<'a, T>,
    groups: usize,
    dv: Shared<'a, V3<T>>,
    r: Shared<'a, V3<T>>,
    p: Shared<'a, V3<T>>,
    q: Shared<'a, V3<T>>,
    z: Shared<'a, V3<T>>,
    /// A workgroup's partial sums each of p . q, r . r and r . z, in that order.
    partials: Shared<'a, T>,
    mg: Option<team::Solo<&'a mut Multigrid<T>>>,
    b: &'a [V3<T>],
    pinv: &'a [Block<T>],
    geometry: &'a [Option<(V3<T>, T)>],
}

impl<T: Real> Iteration<'_, T> {
    /// Row i of A applied to `x` (zero for a pinned particle).
    fn row(&self, i: usize, x: &[V3<T>]) -> V3<T> {
        let me = &self.a.particles[i];
        if me.inv_mass == T::ZERO {
            V3::zero()
        } else {
            let rs = self.a.rows(i);
            apply_row(
                self.a.h,
                self.a.kdrag,
                me,
                i,
                x,
                &self.a.entries[rs.clone()],
                &self.geometry[rs],
            )
        }
    }

    /// The reduction of the partial sums of kind `k` (0 p . q, 1 r . r, 2 r . z).
    fn reduce(&self, k: usize) -> T {
        let at = k * self.groups;
        reduce_partials(&unsafe { self.partials.all() }[at..at + self.groups])
    }

    /// Workgroup g's partial sums of r.r and r.z, each by its halving tree.
    ///
    /// # Safety
    /// g is one of the calling member's workgroups.
    unsafe fn sums(&self, g: usize, mut rr_g: [T; GROUP], mut rz_g: [T; GROUP]) {
        halving_tree(&mut rr_g);
        halving_tree(&mut rz_g);
        unsafe {
            self.partials.set(self.groups + g, rr_g[0]);
            self.partials.set(2 * self.groups + g, rz_g[0]);
        }
    }

    /// `cg_apply`: q = A p over the member's workgroups `mine`, and their partial sums of
    /// p . q.
    ///
    /// # Safety
    /// As for every phase: the member owns `mine`, and p is not written in this phase.
    unsafe fn cg_apply(&self, mine: std::ops::Range<usize>) {
        let n = self.a.particles.len();
        let p_all = unsafe { self.p.all() };
        for g in mine {
            let s = group_sum(g, n, |i| {
                let qi = self.row(i, p_all);
                unsafe { self.q.set(i, qi) };
                p_all[i].dot(qi)
            });
            unsafe { self.partials.set(g, s) };
        }
    }

    /// `cg_update` (and `cg_replace`: the true residual b - A dv, once every dv is updated,
    /// past the barrier), then without multigrid z = P r and the partial sums of r . r and
    /// r . z.
    ///
    /// # Safety
    /// The member owns `mine` and its rows `own`.
    unsafe fn cg_update(
        &self,
        mine: std::ops::Range<usize>,
        own: std::ops::Range<usize>,
        alpha: T,
        replace: bool,
        barrier: &team::SpinBarrier,
    ) {
        let n = self.a.particles.len();
        let (dv, r, p, q, z) = (&self.dv, &self.r, &self.p, &self.q, &self.z);
        if replace {
            for i in own {
                unsafe { dv.set(i, dv.get(i) + alpha * p.get(i)) };
            }
            barrier.wait();
        }
        // The neighbours' dv, read only where this phase writes none.
        let dv_all = replace.then(|| unsafe { dv.all() });
        let block_jacobi = self.mg.is_none();
        for g in mine {
            let (mut rr_g, mut rz_g) = ([T::ZERO; GROUP], [T::ZERO; GROUP]);
            for t in 0..GROUP {
                let i = g * GROUP + t;
                if i >= n {
                    break;
                }
                let ri = if let Some(dv_all) = dv_all {
                    self.b[i] - self.row(i, dv_all)
                } else {
                    unsafe { dv.set(i, dv.get(i) + alpha * p.get(i)) };
                    unsafe { r.get(i) - alpha * q.get(i) }
                };
                unsafe { r.set(i, ri) };
                if block_jacobi {
                    let zi = self.pinv[i].apply(ri);
                    unsafe { z.set(i, zi) };
                    rr_g[t] = ri.dot(ri);
                    rz_g[t] = ri.dot(zi);
                }
            }
            if block_jacobi {
                unsafe { self.sums(g, rr_g, rz_g) };
            }
        }
    }

    /// `mg_coarse` by one member (m = 0), then `mg_post`: z = S(r) + P x' over `mine`, and
    /// the partial sums of r.r and r.z.
    ///
    /// # Safety
    /// The member owns `mine`; r is not written in this phase.
    unsafe fn mg_coarse_and_post(
        &self,
        m: usize,
        mine: std::ops::Range<usize>,
        barrier: &team::SpinBarrier,
    ) {
        let n = self.a.particles.len();
        let mg = self.mg.as_ref().expect("a multigrid solve");
        if m == 0 {
            unsafe { mg.get_mut().coarse(self.r.all()) };
        }
        barrier.wait();
        let (mg, r_all) = unsafe { (mg.get(), self.r.all()) };
        for g in mine {
            let (mut rr_g, mut rz_g) = ([T::ZERO; GROUP], [T::ZERO; GROUP]);
            for t in 0..GROUP {
                let i = g * GROUP + t;
                if i >= n {
                    break;
                }
                let zi = precondition(self.a.particles, i, mg, r_all, self.pinv);
                unsafe { self.z.set(i, zi) };
                rr_g[t] = r_all[i].dot(r_all[i]);
                rz_g[t] = r_all[i].dot(zi);
            }
            unsafe { self.sums(g, rr_g, rz_g) };
        }
    }

    /// `cg_direction`: p = z + beta p over the member's rows.
    ///
    /// # Safety
    /// The member owns the rows `own`.
    unsafe fn cg_direction(&self, own: std::ops::Range<usize>, beta: T) {
        for i in own {
            unsafe { self.p.set(i, self.z.get(i) + beta * self.p.get(i)) };
        }
    }
}

/// `cg_finish`: the outcome, a solve that stopped short taken below the accept bound.
fn cg_finish<T: Real>(end: CgEnd<T>, bb: T, bound2: T) -> SolveOutcome {
    let CgEnd {
        converged,
        rr,
        iterations,
    } = end;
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
        let text = include_str!("../../../../examples/hard/w3_cloth.toml");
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
        let text = include_str!("../../../../examples/hard/stiff_cloth.toml");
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
