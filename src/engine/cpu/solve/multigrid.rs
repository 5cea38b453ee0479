//! The multigrid preconditioner of `implicit_euler`'s CG solve on the CPU, the twin of
//! `shaders/solve/multigrid.wgsl`: one symmetric V-cycle of aggregation multigrid over the
//! hierarchy of `layout::multigrid` per application, z = V(r).
//!
//! On each level, with D the 3 x 3 block diagonal of that level's operator A and
//! S(r) = omega D^-1 r (damped block Jacobi, [`MG_OMEGA`]):
//!
//! ```text
//! x = S(r)                      pre-smoothing from zero
//! r' = P^T (r - A x)            the residual restricted: summed over each aggregate
//! x' = V'(r')                   the next level's cycle (the coarsest: MG_SWEEPS Jacobi sweeps)
//! y = x + P x'                  the correction: each node's aggregate's
//! z = y + S(r - A y)            post-smoothing
//! ```
//!
//! Pre- and post-smoothing are the same symmetric operator and the coarsest sweeps a fixed
//! polynomial in D^-1 A, so z = V(r) is linear, symmetric and positive definite (omega D^-1 A
//! has its eigenvalues in (0, 2 omega) for A of this form: A <= 2 D - M), as CG needs. Every
//! level's operator is the Galerkin P^T A P of the one below, summed per solve in the orders
//! `layout::multigrid` fixes; each node's value is computed alike by any thread, so the
//! result does not depend on who computes it, and the GPU's is the same.

use crate::layout::multigrid::{Hierarchy, Level};
use crate::layout::{Particle, SpringEntry};
use crate::real::{Real, V3};

use super::block::Block;

use crate::layout::solve::{MG_OMEGA, MG_SWEEPS};

/// The damped block-Jacobi smoother S(r) = omega D^-1 r (`mg_smooth` in WGSL).
#[inline]
pub fn smooth<T: Real>(dinv: Block<T>, r: V3<T>) -> V3<T> {
    T::from_f32(MG_OMEGA) * dinv.apply(r)
}

/// A spring entry's block of A, a n n^T + c I with a = h k_d + h^2 k_s (1 - phi),
/// c = h^2 k_s phi, from its geometry (zero for a spring of zero length, which A leaves out):
/// the term `Block::add_spring` adds to the diagonal (`spring_block` in WGSL).
#[inline]
pub fn spring_block<T: Real>(h: T, e: &SpringEntry<T>, geometry: Option<(V3<T>, T)>) -> Block<T> {
    let mut block = Block::default();
    if let Some((n, phi)) = geometry {
        let ks = h * h * e.ks;
        block.add_spring(n, h * e.kd + ks * (T::ONE - phi), ks * phi);
    }
    block
}

/// One coarse level's operator and vectors.
#[derive(Clone, Debug, Default)]
struct LevelState<T: Real> {
    /// Each node's own block K: the free members' masses (m + h k_drag) and the blocks of
    /// their springs to pinned particles, summed up the levels.
    own: Vec<Block<T>>,
    /// The diagonal blocks D and their inverses.
    diag: Vec<Block<T>>,
    dinv: Vec<Block<T>>,
    /// The off-diagonal blocks, one an entry: row c of A x is D_c x_c - sum B_k x_other.
    blocks: Vec<Block<T>>,
    /// The restricted residual, the pre-smoothed x (and the post-smoothed result), the
    /// corrected y (and the coarsest sweeps' second vector), and the residual r - A x.
    r: Vec<V3<T>>,
    x: Vec<V3<T>>,
    t: Vec<V3<T>>,
    res: Vec<V3<T>>,
}

/// The coarse levels' state, kept between solves (the fine level's vectors are the
/// solve's).
#[derive(Clone, Debug, Default)]
pub struct Multigrid<T: Real> {
    pub hierarchy: Hierarchy,
    /// Each spring entry's row (its particle).
    owner: Vec<u32>,
    levels: Vec<LevelState<T>>,
}

impl<T: Real> Multigrid<T> {
    /// The preconditioner over `hierarchy` for `n` particles with CSR rows `offsets`.
    pub fn new(hierarchy: Hierarchy, n: usize, offsets: &[u32]) -> Self {
        let mut owner = vec![0u32; offsets.last().copied().unwrap_or(0) as usize];
        for i in 0..n {
            for k in offsets[i]..offsets[i + 1] {
                owner[k as usize] = i as u32;
            }
        }
        let levels = hierarchy
            .levels
            .iter()
            .map(|l| {
                let nodes = l.nodes as usize;
                LevelState {
                    own: vec![Block::default(); nodes],
                    diag: vec![Block::default(); nodes],
                    dinv: vec![Block::default(); nodes],
                    blocks: vec![Block::default(); l.entry_other.len()],
                    r: vec![V3::zero(); nodes],
                    x: vec![V3::zero(); nodes],
                    t: vec![V3::zero(); nodes],
                    res: vec![V3::zero(); nodes],
                }
            })
            .collect();
        Multigrid {
            hierarchy,
            owner,
            levels,
        }
    }

    /// Every coarse level's operator at the solve's state (`mg_build` in WGSL): the first
    /// from the particles' masses and the spring blocks at `geometry` (entry by entry of
    /// `entries`), each next one from the level below's.
    pub fn build(
        &mut self,
        h: T,
        kdrag: T,
        particles: &[Particle<T>],
        offsets: &[u32],
        entries: &[SpringEntry<T>],
        geometry: &[Option<(V3<T>, T)>],
    ) {
        let free = |i: usize| particles[i].inv_mass != T::ZERO;
        for l in 0..self.levels.len() {
            let (below, here) = self.levels.split_at_mut(l);
            let state = &mut here[0];
            let level = &self.hierarchy.levels[l];
            for c in 0..level.nodes as usize {
                // K, the node's own block: its mass and what holds it to pinned particles;
                // then D = K + the blocks of the entries that leave the aggregate.
                let mut own;
                let mut diag;
                if l == 0 {
                    let mut mass = T::ZERO;
                    for &i in level.members(c) {
                        let i = i as usize;
                        if free(i) {
                            mass += particles[i].mass + h * kdrag;
                        }
                    }
                    own = Block::scalar(mass);
                    for &i in level.members(c) {
                        let i = i as usize;
                        if !free(i) {
                            continue;
                        }
                        for k in offsets[i] as usize..offsets[i + 1] as usize {
                            if !free(entries[k].other as usize) {
                                own.add(spring_block(h, &entries[k], geometry[k]));
                            }
                        }
                    }
                    diag = own;
                    for &i in level.members(c) {
                        let i = i as usize;
                        if !free(i) {
                            continue;
                        }
                        for k in offsets[i] as usize..offsets[i + 1] as usize {
                            let j = entries[k].other as usize;
                            if free(j) && level.parent[j] != c as u32 {
                                diag.add(spring_block(h, &entries[k], geometry[k]));
                            }
                        }
                    }
                } else {
                    let prev = &below[l - 1];
                    let lower = &self.hierarchy.levels[l - 1];
                    own = Block::default();
                    for &m in level.members(c) {
                        own.add(prev.own[m as usize]);
                    }
                    diag = own;
                    for &m in level.members(c) {
                        for k in lower.entries(m as usize) {
                            if level.parent[lower.entry_other[k] as usize] != c as u32 {
                                diag.add(prev.blocks[k]);
                            }
                        }
                    }
                }
                state.own[c] = own;
                state.diag[c] = diag;
                state.dinv[c] = diag.inverse();
                for k in level.entries(c) {
                    let mut block = Block::default();
                    for &s in level.sources(k) {
                        let s = s as usize;
                        if l == 0 {
                            let (i, j) = (self.owner[s] as usize, entries[s].other as usize);
                            if free(i) && free(j) {
                                block.add(spring_block(h, &entries[s], geometry[s]));
                            }
                        } else {
                            block.add(below[l - 1].blocks[s]);
                        }
                    }
                    state.blocks[k] = block;
                }
            }
        }
    }

    /// The coarse levels' part of the cycle (`mg_coarse` in WGSL), from the fine residual
    /// `res0` (zero for pinned particles): its restriction, then the cycle down and up.
    pub fn coarse(&mut self, res0: &[V3<T>]) {
        let first = &self.hierarchy.levels[0];
        let state = &mut self.levels[0];
        for c in 0..first.nodes as usize {
            let mut sum = V3::zero();
            for &i in first.members(c) {
                sum += res0[i as usize];
            }
            state.r[c] = sum;
        }
        cycle(&self.hierarchy.levels, &mut self.levels, 0);
    }

    /// The first coarse level's result: the correction of each aggregate.
    pub fn correction(&self) -> &[V3<T>] {
        result_of(&self.levels[0], self.levels.len() == 1)
    }

    /// Fine node i's aggregate on the first coarse level.
    #[inline]
    pub fn parent(&self, i: usize) -> usize {
        self.hierarchy.levels[0].parent[i] as usize
    }
}

/// A level's result: the coarsest sweeps alternate x -> t -> x ..., MG_SWEEPS - 1 of them after
/// the first.
fn result_of<T: Real>(state: &LevelState<T>, last: bool) -> &[V3<T>] {
    if last && (MG_SWEEPS - 1) % 2 == 1 {
        &state.t
    } else {
        &state.x
    }
}

/// Level l's cycle from its restricted residual `r`; the result in [`result_of`].
fn cycle<T: Real>(levels: &[Level], states: &mut [LevelState<T>], l: usize) {
    let level = &levels[l];
    let nodes = level.nodes as usize;
    let last = l + 1 == states.len();
    {
        let s = &mut states[l];
        for c in 0..nodes {
            s.x[c] = smooth(s.dinv[c], s.r[c]);
        }
        if last {
            for sweep in 1..MG_SWEEPS {
                let (from, to) = if sweep % 2 == 1 {
                    (&s.x, &mut s.t)
                } else {
                    (&s.t, &mut s.x)
                };
                for c in 0..nodes {
                    let ax = apply(level, &s.diag, &s.blocks, c, from);
                    to[c] = from[c] + smooth(s.dinv[c], s.r[c] - ax);
                }
            }
            return;
        }
        for c in 0..nodes {
            let ax = apply(level, &s.diag, &s.blocks, c, &s.x);
            s.res[c] = s.r[c] - ax;
        }
    }
    let next = &levels[l + 1];
    {
        let (here, above) = states.split_at_mut(l + 1);
        let (s, n) = (&here[l], &mut above[0]);
        for d in 0..next.nodes as usize {
            let mut sum = V3::zero();
            for &m in next.members(d) {
                sum += s.res[m as usize];
            }
            n.r[d] = sum;
        }
    }
    cycle(levels, states, l + 1);
    let coarsest = l + 2 == states.len();
    let (here, above) = states.split_at_mut(l + 1);
    let s = &mut here[l];
    let correction = result_of(&above[0], coarsest);
    for c in 0..nodes {
        s.t[c] = s.x[c] + correction[next.parent[c] as usize];
    }
    for c in 0..nodes {
        let ay = apply(level, &s.diag, &s.blocks, c, &s.t);
        s.x[c] = s.t[c] + smooth(s.dinv[c], s.r[c] - ay);
    }
}

/// Row c of a coarse level's A x: D_c x_c - sum over the row's entries B_k x_other
/// (`coarse_apply` in WGSL).
#[inline]
fn apply<T: Real>(
    level: &Level,
    diag: &[Block<T>],
    blocks: &[Block<T>],
    c: usize,
    x: &[V3<T>],
) -> V3<T> {
    let mut q = diag[c].apply(x[c]);
    for k in level.entries(c) {
        q -= blocks[k].apply(x[level.entry_other[k] as usize]);
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::cpu::solve::implicit_euler::{apply_row, spring_geometry};
    use crate::layout::CastReal;

    /// W3 in f64, every spring stretched by 1% (so that phi > 0 and the blocks are full),
    /// with its pinned corners: the particles, the spring rows and their geometry, the
    /// multigrid built at h = 1/60.
    #[allow(clippy::type_complexity)]
    fn stretched_w3() -> (
        Vec<Particle<f64>>,
        Vec<u32>,
        Vec<SpringEntry<f64>>,
        Vec<Option<(V3<f64>, f64)>>,
        Multigrid<f64>,
        f64,
    ) {
        let text = include_str!("../../../../examples/hard/w3_cloth.toml");
        let setup = crate::plan::lower(&crate::scene::file::parse(text, "w3_cloth.toml").unwrap());
        let offsets = setup.springs.offsets.clone();
        let entries: Vec<SpringEntry<f64>> =
            setup.springs.entries.iter().map(|e| e.cast()).collect();
        let particles: Vec<Particle<f64>> = setup
            .particles
            .iter()
            .map(|p| {
                let mut p: Particle<f64> = p.cast();
                let x0 = p.position[0];
                for x in p.position.iter_mut() {
                    *x *= 1.01;
                }
                // A ripple out of the plane, so that the blocks are not all in-plane.
                p.position[1] += 0.003 * (x0 * 40.0).sin();
                p
            })
            .collect();
        let mut geometry = Vec::new();
        for (i, me) in particles.iter().enumerate() {
            for e in &entries[offsets[i] as usize..offsets[i + 1] as usize] {
                geometry.push(spring_geometry(me, &particles[e.other as usize], e));
            }
        }
        let h = setup.plan.dt as f64;
        let mut mg = Multigrid::new(setup.multigrid.clone(), particles.len(), &offsets);
        mg.build(h, 0.3, &particles, &offsets, &entries, &geometry);
        (particles, offsets, entries, geometry, mg, h)
    }

    /// A fixed pseudo-random vector.
    fn noise(n: usize, seed: u64) -> Vec<V3<f64>> {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        (0..n).map(|_| V3::new(next(), next(), next())).collect()
    }

    /// Each coarse operator is the Galerkin product of the one below, with pinned particles
    /// out of it as the fine solve leaves them: for a vector x' on the first coarse level,
    /// A' x' = P^T A P x' with P x' each free particle's aggregate's value (pinned: 0) and
    /// P^T the sum over an aggregate; and likewise level by level above. To 1e-12 of the
    /// scale in f64.
    #[test]
    fn each_coarse_level_is_the_galerkin_product_of_the_one_below() {
        let (particles, offsets, entries, geometry, mg, h) = stretched_w3();
        let levels = &mg.hierarchy.levels;
        assert!(levels.len() >= 2);
        let free = |i: usize| particles[i].inv_mass != 0.0;
        assert!(!free(0) && !free(63), "W3's corners are pinned");
        let first = &levels[0];
        let xc = noise(first.nodes as usize, 7);
        let fine: Vec<V3<f64>> = (0..particles.len())
            .map(|i| {
                if free(i) {
                    xc[first.parent[i] as usize]
                } else {
                    V3::zero()
                }
            })
            .collect();
        let ax: Vec<V3<f64>> = (0..particles.len())
            .map(|i| {
                if !free(i) {
                    return V3::zero();
                }
                let rows = offsets[i] as usize..offsets[i + 1] as usize;
                apply_row(
                    h,
                    0.3,
                    &particles[i],
                    i,
                    &fine,
                    &entries[rows.clone()],
                    &geometry[rows],
                )
            })
            .collect();
        let state = &mg.levels[0];
        let mut scale = 0.0f64;
        let mut worst = 0.0f64;
        for c in 0..first.nodes as usize {
            let mut galerkin = V3::zero();
            for &i in first.members(c) {
                galerkin += ax[i as usize];
            }
            let coarse = apply(first, &state.diag, &state.blocks, c, &xc);
            scale = scale.max(galerkin.dot(galerkin).sqrt());
            let d = coarse - galerkin;
            worst = worst.max(d.dot(d).sqrt());
        }
        assert!(scale > 0.0);
        assert!(
            worst <= 1e-12 * scale,
            "first level: {worst:e} of {scale:e}"
        );
        for l in 1..levels.len() {
            let (below, here) = (&levels[l - 1], &levels[l]);
            let xc = noise(here.nodes as usize, 11 + l as u64);
            let x: Vec<V3<f64>> = here.parent.iter().map(|&p| xc[p as usize]).collect();
            let s = &mg.levels[l - 1];
            let ax: Vec<V3<f64>> = (0..below.nodes as usize)
                .map(|c| apply(below, &s.diag, &s.blocks, c, &x))
                .collect();
            let t = &mg.levels[l];
            let (mut scale, mut worst) = (0.0f64, 0.0f64);
            for c in 0..here.nodes as usize {
                let mut galerkin = V3::zero();
                for &m in here.members(c) {
                    galerkin += ax[m as usize];
                }
                let d = apply(here, &t.diag, &t.blocks, c, &xc) - galerkin;
                scale = scale.max(galerkin.dot(galerkin).sqrt());
                worst = worst.max(d.dot(d).sqrt());
            }
            assert!(worst <= 1e-12 * scale, "level {l}: {worst:e} of {scale:e}");
        }
    }

    /// The preconditioner is what CG needs: linear, symmetric (a . M b = M a . b to 1e-12 in
    /// f64) and positive definite (r . M r > 0 for every r tried), with pinned particles'
    /// rows zero.
    #[test]
    fn the_preconditioner_is_symmetric_positive_definite() {
        let (particles, offsets, entries, geometry, mut mg, h) = stretched_w3();
        let n = particles.len();
        let pinv: Vec<Block<f64>> = (0..n)
            .map(|i| {
                let me = &particles[i];
                let mut d = Block::scalar(me.mass + h * 0.3);
                for k in offsets[i] as usize..offsets[i + 1] as usize {
                    d.add(spring_block(h, &entries[k], geometry[k]));
                }
                if me.inv_mass == 0.0 {
                    Block::default()
                } else {
                    d.inverse()
                }
            })
            .collect();
        let free = |i: usize| particles[i].inv_mass != 0.0;
        let mut apply_m = |r: &[V3<f64>]| -> Vec<V3<f64>> {
            let r: Vec<V3<f64>> = (0..n)
                .map(|i| if free(i) { r[i] } else { V3::zero() })
                .collect();
            mg.coarse(&r);
            (0..n)
                .map(|i| {
                    if free(i) {
                        smooth(pinv[i], r[i]) + mg.correction()[mg.parent(i)]
                    } else {
                        V3::zero()
                    }
                })
                .collect()
        };
        let dot =
            |a: &[V3<f64>], b: &[V3<f64>]| a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum::<f64>();
        for seed in 1..6 {
            let (a, b) = (noise(n, seed), noise(n, 100 + seed));
            let (ma, mb) = (apply_m(&a), apply_m(&b));
            let (ab, ba) = (dot(&a, &mb), dot(&ma, &b));
            let scale = dot(&a, &ma).abs().max(dot(&b, &mb).abs());
            assert!(
                (ab - ba).abs() <= 1e-12 * scale,
                "a.Mb {ab} against Ma.b {ba}"
            );
            assert!(dot(&a, &ma) > 0.0 && dot(&b, &mb) > 0.0);
            let ab2: Vec<V3<f64>> = a.iter().zip(&b).map(|(x, y)| 2.0 * *x + *y).collect();
            let lin = apply_m(&ab2);
            for i in 0..n {
                let d = lin[i] - (2.0 * ma[i] + mb[i]);
                assert!(
                    d.dot(d).sqrt() <= 1e-9 * (1.0 + lin[i].dot(lin[i]).sqrt()),
                    "linear at {i}"
                );
            }
            assert_eq!(ma[0], V3::zero(), "a pinned particle's row");
        }
    }
}
