//! The GPU's reductions on the CPU: a 64-wide workgroup's halving tree, then one 256-wide
//! workgroup over the partial sums (`partial_sum`, `reduce_partials` of
//! `shaders/solve/implicit_euler.wgsl`), so that a dot product rounds alike on both engines.

use crate::layout::dispatch::WORKGROUP_SIZE;
use crate::real::Real;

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
pub(super) fn group_sum<T: Real>(g: usize, n: usize, value: impl Fn(usize) -> T) -> T {
    let mut shared = [T::ZERO; GROUP];
    for (t, slot) in shared.iter_mut().enumerate() {
        let i = g * GROUP + t;
        *slot = if i < n { value(i) } else { T::ZERO };
    }
    halving_tree(&mut shared);
    shared[0]
}

/// One workgroup's values in [`tree_sum`].
pub(super) const GROUP: usize = WORKGROUP_SIZE as usize;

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

pub(super) fn halving_tree<T: Real>(shared: &mut [T]) {
    let mut stride = shared.len() / 2;
    while stride > 0 {
        for t in 0..stride {
            let (a, b) = (shared[t], shared[t + stride]);
            shared[t] = a + b;
        }
        stride /= 2;
    }
}
