//! A team of threads that run one loop of phases together, the CPU's analogue of a
//! GPU dispatch sequence without the per-dispatch cost: the implicit solve's CG iterations
//! take three or four phases each, a thousand iterations a step on a stiff cloth, and one
//! rayon fork-join per phase cost more than the phase's own work at a few thousand particles
//! (the futex wake-ups took a quarter of the CPU time of W3's solve).
//!
//! The team is made once per solve (`std::thread::scope`: OS threads, so a member waiting for
//! a phase never holds up a rayon worker another test or engine needs). Its members claim a
//! phase's chunks (a workgroup of rows each) as they come, and the member that completes the
//! last one computes the loop's scalars (dot products, the decisions) from the chunks'
//! partial sums in one fixed order, so the result does not depend on how many members there
//! are, or on which did what.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Spins before a waiting member starts yielding its core.
const SPINS: u32 = 2_000;

/// The phase word's phase once the loop has ended.
const ENDED: u64 = u32::MAX as u64;

/// A loop of phases, each `chunks` independent chunks of work, run by a team: each member
/// claims the phase's chunks one at a time until none is left and waits for the next phase;
/// the member that completes a phase's last chunk runs its `finish` (the reductions and the
/// decisions), which sets up the next phase in the shared state `S` or ends the loop. No
/// member waits for another that has no chunk in hand: one descheduled by a loaded machine
/// leaves its share to the others (a fixed share a member would stall every phase until the
/// scheduler gave its thread a core again: on a machine with one core busy, W3's solve took
/// 1.7 times as long on two members as on one).
pub struct Phased<S> {
    /// (phase << 32) | the next unclaimed chunk.
    word: AtomicU64,
    /// Chunks of the current phase completed.
    done: AtomicUsize,
    /// The phase's state, written only by the finisher, before the next phase's word.
    state: Mutex<S>,
    chunks: usize,
}

impl<S: Clone + Send> Phased<S> {
    /// Runs phases of `chunks` chunks from `state` on `members` threads: `work(state,
    /// chunk)` for each chunk of a phase (the state as the last `finish` left it), then
    /// `finish(state)` once, which returns false to end the loop. Returns the final state.
    pub fn run(
        members: usize,
        chunks: usize,
        state: S,
        work: impl Fn(&S, usize) + Sync,
        finish: impl Fn(&mut S) -> bool + Sync,
    ) -> S {
        assert!(chunks > 0 && (chunks as u64) < 1 << 32);
        let phased = Phased {
            word: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            state: Mutex::new(state),
            chunks,
        };
        run(members, |_, _| phased.member(&work, &finish));
        phased.state.into_inner().unwrap()
    }

    fn member(&self, work: &impl Fn(&S, usize), finish: &impl Fn(&mut S) -> bool) {
        let mut seen = u64::MAX;
        let mut local: Option<S> = None;
        let (mut spins, mut waiting) = (0u32, u64::MAX);
        loop {
            let word = self.word.load(Ordering::Acquire);
            let (phase, next) = (word >> 32, (word & 0xffff_ffff) as usize);
            if phase == ENDED {
                return;
            }
            if next >= self.chunks {
                // Every chunk is claimed: wait for the phase to end.
                if waiting != phase {
                    (waiting, spins) = (phase, 0);
                }
                if spins < SPINS {
                    spins += 1;
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
                continue;
            }
            if self
                .word
                .compare_exchange_weak(word, word + 1, Ordering::AcqRel, Ordering::Relaxed)
                .is_err()
            {
                continue;
            }
            if phase != seen {
                // The finisher wrote the state before it stored this phase's word.
                local = Some(self.state.lock().unwrap().clone());
                seen = phase;
            }
            work(local.as_ref().unwrap(), next);
            if self.done.fetch_add(1, Ordering::AcqRel) + 1 == self.chunks {
                // The phase's last chunk: every chunk's writes are visible here.
                self.done.store(0, Ordering::Relaxed);
                let go_on = finish(&mut self.state.lock().unwrap());
                let next_word = if go_on {
                    (phase + 1) << 32
                } else {
                    ENDED << 32
                };
                self.word.store(next_word, Ordering::Release);
            }
        }
    }
}

/// A slice the team's members share, each writing only the rows it owns in a phase while no
/// member reads them, and reading any row only in a later phase ([`Phased`]): the solve's
/// phases keep that rule, so no two accesses to one element ever race.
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

#[cfg(test)]
mod tests {
    use super::*;

    /// 200 phases over 300 rows in chunks of 7: each adds `phase * i` to its rows, and the
    /// finisher sums every row into the state; on 1 to 4 members, some chunks slowed down,
    /// the totals are a single thread's: each finish saw every chunk of its phase, and no
    /// chunk ran twice or in the wrong phase.
    #[test]
    fn every_finish_sees_every_chunk_of_its_phase() {
        let (n, width, phases) = (300usize, 7usize, 200u64);
        let chunks = n.div_ceil(width);
        for members in [1, 2, 3, 4] {
            let mut data = vec![0u64; n];
            let shared = Shared::new(&mut data);
            let totals = Phased::run(
                members,
                chunks,
                (1u64, Vec::new()),
                |st: &(u64, Vec<u64>), c| {
                    if c % 5 == 0 {
                        std::thread::sleep(std::time::Duration::from_micros(20));
                    }
                    for i in c * width..((c + 1) * width).min(n) {
                        // SAFETY: chunk c's own rows.
                        unsafe { shared.set(i, shared.get(i) + st.0 * i as u64) };
                    }
                },
                |st| {
                    // SAFETY: no chunk runs while the finisher does.
                    let total: u64 = unsafe { shared.all() }.iter().sum();
                    st.1.push(total);
                    st.0 += 1;
                    st.0 <= phases
                },
            )
            .1;
            let expected: Vec<u64> = (1..=phases)
                .map(|k| (0..n as u64).map(|i| i * k * (k + 1) / 2).sum())
                .collect();
            assert_eq!(totals, expected, "{members} members");
        }
    }
}
