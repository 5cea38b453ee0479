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
    word: Line<AtomicU64>,
    /// Chunks of the current phase completed.
    done: Line<AtomicUsize>,
    /// The current phase, on a line of its own: what waiting members read.
    phase: Line<AtomicU64>,
    /// The phase's state, written only by the finisher, while every chunk of the phase is
    /// done and none of the next is claimed; read by members after they load the phase's
    /// word, which the finisher stores after it (release, then acquire).
    state: UnsafeCell<S>,
    chunks: usize,
}

/// A value alone on its cache line: the members' claims, completions and waits do not
/// contend for one line.
#[repr(align(128))]
struct Line<T>(T);

// SAFETY: `state` is written only by the finisher while no member reads it (above); the rest
// is atomics.
unsafe impl<S: Send> Sync for Phased<S> {}

impl<S: Send> Phased<S> {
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
            word: Line(AtomicU64::new(0)),
            done: Line(AtomicUsize::new(0)),
            phase: Line(AtomicU64::new(0)),
            state: UnsafeCell::new(state),
            chunks,
        };
        run(members, |_, _| phased.member(&work, &finish));
        phased.state.into_inner()
    }

    fn member(&self, work: &impl Fn(&S, usize), finish: &impl Fn(&mut S) -> bool) {
        loop {
            let word = self.word.0.load(Ordering::Acquire);
            let (phase, next) = (word >> 32, (word & 0xffff_ffff) as usize);
            if phase == ENDED {
                return;
            }
            if next >= self.chunks {
                // Every chunk is claimed: wait for the next phase.
                let mut spins = 0u32;
                while self.phase.0.load(Ordering::Acquire) == phase {
                    if spins < SPINS {
                        spins += 1;
                        std::hint::spin_loop();
                    } else {
                        std::thread::yield_now();
                    }
                }
                continue;
            }
            if self
                .word
                .0
                .compare_exchange_weak(word, word + 1, Ordering::AcqRel, Ordering::Relaxed)
                .is_err()
            {
                continue;
            }
            // SAFETY: this phase's state, complete before its word was stored; the finisher
            // writes it again only after this chunk is done.
            work(unsafe { &*self.state.get() }, next);
            if self.done.0.fetch_add(1, Ordering::AcqRel) + 1 == self.chunks {
                // The phase's last chunk: every chunk's writes are visible here, and no
                // member reads the state until the next word.
                self.done.0.store(0, Ordering::Relaxed);
                let go_on = finish(unsafe { &mut *self.state.get() });
                let next_phase = if go_on { phase + 1 } else { ENDED };
                self.word.0.store(next_phase << 32, Ordering::Release);
                self.phase.0.store(next_phase, Ordering::Release);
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
