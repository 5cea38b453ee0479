//! A team of threads that run one loop together and meet at barriers, the CPU's analogue of a
//! GPU dispatch sequence without the per-dispatch cost: the implicit solve's CG iterations
//! take three or four phases each, a thousand iterations a step on a stiff cloth, and one
//! rayon fork-join per phase cost more than the phase's own work at a few thousand particles
//! (the futex wake-ups took a quarter of the CPU time of W3's solve).
//!
//! The team is made once per solve (`std::thread::scope`: OS threads, so a member waiting at a
//! barrier never holds up a rayon worker another test or engine needs), each member owns a
//! fixed run of rows, and every member computes the loop's scalars (dot products, the
//! decisions) from the same shared partial sums in the same order, so the result does not
//! depend on how many members there are.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A barrier for a team that spins, then yields: a phase lasts microseconds, where a futex
/// sleep and wake-up costs tens of them; yielding keeps a loaded machine (more threads than
/// cores) moving.
pub struct SpinBarrier {
    members: usize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
}

/// Spins before a waiting member starts yielding its core.
const SPINS: u32 = 2_000;

impl SpinBarrier {
    pub fn new(members: usize) -> Self {
        SpinBarrier {
            members,
            arrived: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
        }
    }

    /// Returns once every member has called it: what each member wrote before its call is
    /// visible to every member after (release by each arrival, acquire by each departure).
    pub fn wait(&self) {
        if self.members == 1 {
            return;
        }
        let generation = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == self.members {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return;
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == generation {
            if spins < SPINS {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// A slice the team's members share, each writing only the rows it owns in a phase while no
/// member reads them, and reading any row only in a later phase (after a [`SpinBarrier`]):
/// the solve's phases keep that rule, so no two accesses to one element ever race.
pub struct Shared<'a, T> {
    cells: &'a [UnsafeCell<T>],
}

// SAFETY: access follows the phase rule above; T itself is sent between threads.
unsafe impl<T: Send + Sync> Sync for Shared<'_, T> {}

impl<'a, T: Copy> Shared<'a, T> {
    pub fn new(slice: &'a mut [T]) -> Self {
        let len = slice.len();
        let ptr = slice.as_mut_ptr() as *const UnsafeCell<T>;
        // SAFETY: UnsafeCell<T> has T's layout, and the exclusive borrow is held for 'a.
        Shared {
            cells: unsafe { std::slice::from_raw_parts(ptr, len) },
        }
    }

    /// Element `i`.
    ///
    /// # Safety
    /// No member writes element `i` in this phase.
    #[inline]
    pub unsafe fn get(&self, i: usize) -> T {
        unsafe { *self.cells[i].get() }
    }

    /// Sets element `i`.
    ///
    /// # Safety
    /// The caller owns row `i` in this phase: no other member reads or writes it.
    #[inline]
    pub unsafe fn set(&self, i: usize, value: T) {
        unsafe { *self.cells[i].get() = value }
    }

    /// The whole slice, read-only.
    ///
    /// # Safety
    /// No member writes any element in this phase.
    #[inline]
    pub unsafe fn all(&self) -> &[T] {
        // SAFETY: as `get`, for every element.
        unsafe { std::slice::from_raw_parts(self.cells.as_ptr() as *const T, self.cells.len()) }
    }
}

/// A value one member changes in a phase of its own while the others wait at the barrier,
/// and all read after it.
pub struct Solo<T> {
    cell: UnsafeCell<T>,
}

// SAFETY: access follows the phase rule of [`Shared`], for the one value.
unsafe impl<T: Send> Sync for Solo<T> {}

impl<T> Solo<T> {
    pub fn new(value: T) -> Self {
        Solo {
            cell: UnsafeCell::new(value),
        }
    }

    /// The value, to change.
    ///
    /// # Safety
    /// No other member reads or writes it in this phase.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn get_mut(&self) -> &mut T {
        unsafe { &mut *self.cell.get() }
    }

    /// The value, read-only.
    ///
    /// # Safety
    /// No member writes it in this phase.
    pub unsafe fn get(&self) -> &T {
        unsafe { &*self.cell.get() }
    }
}

/// Runs `member(index, members)` on `members` threads at once (the calling thread is member
/// 0) and returns member 0's result.
pub fn run<R: Send>(members: usize, member: impl Fn(usize, usize) -> R + Sync) -> R {
    if members <= 1 {
        return member(0, 1);
    }
    std::thread::scope(|s| {
        for m in 1..members {
            let member = &member;
            s.spawn(move || member(m, members));
        }
        member(0, members)
    })
}

/// Member `m`'s share of `items` items split over `members` in contiguous runs.
pub fn share(items: usize, m: usize, members: usize) -> std::ops::Range<usize> {
    let start = items * m / members;
    let end = items * (m + 1) / members;
    start..end
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three members add into their own rows over many phases and read each other's after
    /// each barrier: every member ends with the same total, the one a single thread gets.
    #[test]
    fn members_see_each_others_rows_after_the_barrier() {
        let n = 300;
        let mut data = vec![0u64; n];
        for members in [1, 2, 3] {
            data.iter_mut().for_each(|d| *d = 0);
            let barrier = SpinBarrier::new(members);
            let shared = Shared::new(&mut data);
            let totals = run(members, |m, members| {
                let rows = share(n, m, members);
                let mut total = 0u64;
                for phase in 1..=200u64 {
                    for i in rows.clone() {
                        // SAFETY: own rows, written only in this phase.
                        unsafe { shared.set(i, shared.get(i) + phase * i as u64) };
                    }
                    barrier.wait();
                    // SAFETY: nobody writes until the next barrier.
                    total = unsafe { shared.all() }.iter().sum();
                    barrier.wait();
                }
                let expected: u64 = (0..n as u64).map(|i| i * 200 * 201 / 2).sum();
                assert_eq!(total, expected, "member {m} of {members}");
                total
            });
            assert!(totals > 0);
        }
    }
}
