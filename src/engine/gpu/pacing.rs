//! How much of a run goes into one GPU submission.
//!
//! On GL, wgpu-hal runs a submission's commands, and waits for the GPU, while it holds the
//! adapter's one EGL context lock. Any other thread that needs the context meanwhile (a second
//! engine on the same device, a readback, an upload) gives up after 6 s and panics ("Could not
//! lock adapter context", `CONTEXT_LOCK_TIMEOUT_SECS` in wgpu-hal's `gles/egl.rs`). A software
//! rasteriser takes far longer than that for 256 steps of a large scene, so on GL the engine
//! sizes every submission from the measured time of the one before, to take about
//! [`TARGET_SECS`], and waits for each before it records the next: no submission or wait holds
//! the context for long, on any machine and under any load (the measurement includes the
//! load). On Vulkan, which has no such lock, submissions of up to
//! [`STEPS_PER_SUBMIT`](crate::layout::dispatch::STEPS_PER_SUBMIT) steps are queued back to back without
//! waiting.
//!
//! A single dispatch cannot be split: a scene whose one kernel takes seconds on GL still holds
//! the lock that long.

use std::time::Duration;

/// The wall time a GL submission is sized for: 24 times below wgpu's 6 s lock timeout, and
/// long enough that the wait after each costs nothing measurable.
pub const TARGET_SECS: f64 = 0.25;

/// The longest one wait holds the GL context before it lets go and waits again (another
/// thread can take the context in between).
pub const WAIT_SLICE: Duration = Duration::from_millis(500);

/// What a dispatch over one particle is taken to cost before anything was measured: a
/// software rasteriser on one loaded core (llvmpipe runs a fused step at about 0.7 us a
/// particle on two quiet cores).
pub const PRIOR_SECS_PER_PARTICLE: f64 = 4e-6;

/// Sizes submissions; measures the ones it paces.
#[derive(Clone, Debug)]
pub struct Pacer {
    paced: bool,
    /// Seconds per dispatch in the last measured submission (before any, the prior).
    per_dispatch: f64,
    measured: bool,
    /// Dispatches in the last measured submission.
    last: u64,
    stats: Pacing,
}

/// What the pacer saw (on an unpaced backend only the count of submissions).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pacing {
    /// Submissions of steps (or rk45 attempts) so far.
    pub submissions: u64,
    /// The longest measured submission, submit to completion, in seconds (0 when unpaced).
    pub longest_secs: f64,
    /// Whether submissions are sized by their measured time (GL).
    pub paced: bool,
}

impl Pacer {
    /// A pacer that sizes submissions by time when `paced` (GL), and otherwise lets each
    /// caller take its own fixed batch. Until it has measured one, a dispatch over
    /// `particles` is taken to cost [`PRIOR_SECS_PER_PARTICLE`] a particle (at least a
    /// workgroup's worth).
    pub fn new(paced: bool, particles: u64) -> Pacer {
        let threads = particles.max(crate::layout::dispatch::WORKGROUP_SIZE as u64);
        Pacer {
            paced,
            per_dispatch: threads as f64 * PRIOR_SECS_PER_PARTICLE,
            measured: false,
            last: 0,
            stats: Pacing {
                paced,
                ..Pacing::default()
            },
        }
    }

    /// Whether each submission is waited for and timed.
    pub fn paced(&self) -> bool {
        self.paced
    }

    /// The most dispatches the next submission may hold: unbounded when unpaced; otherwise
    /// what fits [`TARGET_SECS`] at the last submission's speed (before the first, at the
    /// prior's), after a measurement at most twice the last submission (a fast measurement
    /// of a small batch is noisy), and at least one dispatch.
    pub fn budget(&self) -> u64 {
        if !self.paced {
            return u64::MAX;
        }
        let fits = if self.per_dispatch > 0.0 {
            (TARGET_SECS / self.per_dispatch)
                .floor()
                .min(u64::MAX as f64 / 4.0) as u64
        } else {
            u64::MAX / 4
        };
        let fits = if self.measured {
            fits.min(2 * self.last.max(1))
        } else {
            fits
        };
        fits.max(1)
    }

    /// Counts a submission of `dispatches`; when paced, `secs` is its measured wall time.
    pub fn record(&mut self, dispatches: u64, secs: Option<f64>) {
        self.stats.submissions += 1;
        if let (true, Some(secs)) = (self.paced, secs) {
            self.per_dispatch = secs / dispatches.max(1) as f64;
            self.measured = true;
            self.last = dispatches;
            self.stats.longest_secs = self.stats.longest_secs.max(secs);
        }
    }

    pub fn stats(&self) -> Pacing {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unpaced_backends_take_any_batch() {
        let mut p = Pacer::new(false, 1_000_000);
        assert_eq!(p.budget(), u64::MAX);
        p.record(768, None);
        assert_eq!(p.budget(), u64::MAX);
        assert_eq!(p.stats().submissions, 1);
        assert_eq!(p.stats().longest_secs, 0.0);
    }

    #[test]
    fn the_first_submission_is_sized_by_the_particle_count() {
        // 0.25 s at 4 us a particle: 62,500 particle-dispatches.
        assert_eq!(Pacer::new(true, 62_500).budget(), 1);
        assert_eq!(Pacer::new(true, 6_250).budget(), 10);
        assert_eq!(Pacer::new(true, 1_000_000).budget(), 1);
        // A workgroup's worth at least: 64 threads.
        assert_eq!(Pacer::new(true, 1).budget(), 976);
    }

    #[test]
    fn paced_submissions_grow_at_most_twofold() {
        let mut p = Pacer::new(true, 62_500);
        // 3 dispatches in 1 ms: 250 ms would fit 750, but at most twice the last.
        p.record(3, Some(1e-3));
        assert_eq!(p.budget(), 6);
        p.record(6, Some(2e-3));
        assert_eq!(p.budget(), 12);
    }

    #[test]
    fn paced_submissions_shrink_to_the_target_at_once() {
        let mut p = Pacer::new(true, 1);
        // 1000 dispatches took 10 s (a slow machine, or a loaded one): 25 fit 0.25 s.
        p.record(1000, Some(10.0));
        assert_eq!(p.budget(), 25);
        // One dispatch alone takes longer than the target: still one.
        p.record(25, Some(25.0));
        assert_eq!(p.budget(), 1);
        assert_eq!(p.stats().longest_secs, 25.0);
        assert_eq!(p.stats().submissions, 2);
        // A zero measurement (a coarse clock) grows by the factor of two alone.
        p.record(1, Some(0.0));
        assert_eq!(p.budget(), 2);
    }
}
