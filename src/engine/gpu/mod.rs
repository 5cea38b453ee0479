//! The GPU engine: the scene's plan as WGSL compute kernels over storage buffers.
//!
//! State is uploaded once and stays on the GPU; a step records the plan's dispatches in order
//! ([`kernel::dispatches`]: one fused kernel per stage by default, or one kernel per pass;
//! the grid build and the implicit solve as several [`Kernel`]s each),
//! many steps go into one submission, and data comes back only when asked for
//! ([`Engine::particles`], a parity comparison). Pipelines are built once, only for the
//! kernels in the plan, each from its generated module ([`wgsl`]) with an explicit bind
//! group layout derived from [`Kernel::buffers`].
//!
//! A fused stage kernel whose terms read other particles (springs) reads the stage's input
//! from one particle buffer and writes the other; the two swap roles kernel by kernel, and the
//! engine keeps track of which holds the current state.

mod build;
mod context;
pub mod listing;
pub mod pacing;
pub mod roofline;
pub mod wgsl;

pub use listing::Listing;

pub use context::*;
pub use pacing::Pacing;

use crate::plan::kernel::{self, Kernel};
use build::Pipeline;
use pacing::Pacer;

use std::collections::HashMap;

use crate::engine::{record_by_steps, Engine, Profile};
use crate::error::{Error, Result};
use crate::layout::dispatch::STEPS_PER_SUBMIT;
use crate::layout::{Control, Particle, SolveState, State, Status};
use crate::plan::{Buffer, Kernels, Pass, Plan, Setup};

/// rk45: the most attempts recorded into one submission.
const MAX_ATTEMPTS_PER_SUBMIT: u64 = 2048;

/// [`Engine::record`]: the most bytes of samples one submission copies out (a staging
/// buffer of this size at most).
pub const RECORD_BYTES: u64 = 64 << 20;

/// The GPU engine for one scene.
pub struct GpuEngine {
    ctx: GpuContext,
    plan: Plan,
    buffers: HashMap<Buffer, wgpu::Buffer>,
    /// The two particle buffers (the second only when some kernel swaps them).
    particles: [Option<wgpu::Buffer>; 2],
    pipelines: Vec<Pipeline>,
    /// `kernel::dispatches(&plan)` as indices into `pipelines`.
    sequence: Vec<usize>,
    /// `kernel::prologue_dispatches(&plan)` likewise.
    prologue: Vec<usize>,
    /// The prologue has run on the current state (verlet's stored force is its force).
    primed: bool,
    /// Buffers mapped for reading so far (rk45 reads its controller once per batch of
    /// attempts, never per step; tests count these).
    readbacks: std::sync::atomic::AtomicU64,
    /// rk45: attempts recorded per output interval in the next batch (learned from the last).
    attempts_per_step: f64,
    /// rk45: attempts the controller had counted at the last read.
    attempts_seen: u64,
    /// Which particle buffer holds the current state.
    current: usize,
    step_stride: u64,
    /// The grid's hash slots (`[interaction]`), for the dispatches over them.
    slots: u32,
    step: u64,
    /// Sizes the submissions of steps ([`pacing`]: by their measured time on GL).
    pacer: Pacer,
}

impl GpuEngine {
    /// Uploads a lowered scene and builds its plan's pipelines (fused kernels).
    pub fn new(ctx: &GpuContext, setup: &Setup) -> Result<GpuEngine> {
        GpuEngine::with_kernels(ctx, setup, Kernels::Fused)
    }

    /// [`GpuEngine::new`] with the passes grouped into `kernels`, from the setup alone.
    pub fn with_kernels(ctx: &GpuContext, setup: &Setup, kernels: Kernels) -> Result<GpuEngine> {
        let plan = setup.plan.clone().with_kernels(kernels);
        check_limits(&ctx.limits, &ctx.describe(), &plan, &setup.counts)?;
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let n = setup.particles.len();
        let step_stride = (ctx.limits.min_uniform_buffer_offset_alignment as u64).max(16);

        let (buffers, particles) = build::create_buffers(device, setup, &plan, step_stride);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("creating the plan's buffers: {e}")));
        }
        let mut engine = GpuEngine {
            ctx: ctx.clone(),
            plan,
            buffers,
            particles,
            pipelines: Vec::new(),
            sequence: Vec::new(),
            prologue: Vec::new(),
            primed: false,
            readbacks: Default::default(),
            attempts_per_step: 2.0,
            attempts_seen: 0,
            current: 0,
            step_stride,
            slots: crate::layout::grid::table_size(n) as u32,
            step: 0,
            pacer: Pacer::new(ctx.info.backend == wgpu::Backend::Gl, n as u64),
        };
        engine.build_pipelines()?;
        Ok(engine)
    }

    /// The pipelines of the plan's kernels, generated for what the plan fixes, and the step's
    /// and the prologue's dispatches as indices into them.
    fn build_pipelines(&mut self) -> Result<()> {
        let device = &self.ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        self.pipelines = build::build_pipelines(device, &self.plan, &self.buffers, &self.particles);
        self.sequence = build::index_dispatches(&self.pipelines, &kernel::dispatches(&self.plan));
        self.prologue =
            build::index_dispatches(&self.pipelines, &kernel::prologue_dispatches(&self.plan));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("building the plan's pipelines: {e}")));
        }
        Ok(())
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The GPU buffer behind `b`, if the plan uses it; `Particles` is the one holding the
    /// current state (what a render reads).
    pub fn buffer(&self, b: Buffer) -> Option<&wgpu::Buffer> {
        match b {
            Buffer::Particles => self.particles[self.current].as_ref(),
            Buffer::ParticlesOut => self.particles[1 - self.current].as_ref(),
            other => self.buffers.get(&other),
        }
    }

    /// Both particle buffers, and which holds the current state (a render binds both).
    pub fn particle_buffers(&self) -> ([Option<&wgpu::Buffer>; 2], usize) {
        (
            [self.particles[0].as_ref(), self.particles[1].as_ref()],
            self.current,
        )
    }

    fn dispatch(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        p: &Pipeline,
        current: usize,
        step_slot: u32,
    ) {
        let (x, y) = p.kernel.workgroups(self.plan.particle_count, self.slots);
        pass.set_pipeline(&p.pipeline);
        let group = &p.bind_groups[current];
        if p.kernel.buffers().contains(&Buffer::StepIndex) {
            pass.set_bind_group(0, group, &[(step_slot as u64 * self.step_stride) as u32]);
        } else {
            pass.set_bind_group(0, group, &[]);
        }
        if let Some(args) = p.kernel.indirect() {
            pass.dispatch_workgroups_indirect(&self.buffers[&args], 0);
        } else {
            pass.dispatch_workgroups(x, y, 1);
        }
    }

    /// Records dispatches `pos .. pos + count` of this call's run of steps (dispatch `j` is
    /// `sequence[j % len]` of step `j / len`) into one compute pass, from the current particle
    /// buffer; returns the buffer holding the state after them. The step-index slots count
    /// from step `first_step` of the run, the submission's first. With `query_set`,
    /// timestamps 0 and 1 are written at the start and end of the pass.
    fn encode_dispatches(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pos: u64,
        count: u64,
        first_step: u64,
        query_set: Option<&wgpu::QuerySet>,
    ) -> usize {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("motes.step"),
            timestamp_writes: query_set.map(|q| wgpu::ComputePassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: Some(0),
                end_of_pass_write_index: Some(1),
            }),
        });
        let per_step = self.sequence.len() as u64;
        let mut current = self.current;
        for j in pos..pos + count {
            let p = &self.pipelines[self.sequence[(j % per_step) as usize]];
            self.dispatch(&mut pass, p, current, (j / per_step - first_step) as u32);
            if p.swaps {
                current = 1 - current;
            }
        }
        current
    }

    /// Runs `steps` steps one kernel per compute pass and returns the time each kernel took,
    /// summed over the steps, in the order the step first runs them (`motes bench
    /// --profile`). With `Features::TIMESTAMP_QUERY` the times are the GPU's own timestamps
    /// at the start and end of each kernel's pass; without it, each kernel is submitted alone
    /// and waited for, so its time includes a submission's fixed cost.
    pub fn profile(&mut self, steps: u64) -> Result<Profile> {
        if self.plan.adaptive() {
            return Err(Error::Option {
                option: "--profile".into(),
                value: "integrator rk45".into(),
                allowed: "a fixed-step integrator: rk45's attempts per step vary (time it without --profile)".into(),
            });
        }
        let timestamps = self
            .ctx
            .device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut profile = Profile {
            kernels: Vec::new(),
            source: if timestamps {
                "GPU timestamp queries"
            } else {
                "wall clock, each kernel submitted alone and waited for (no timestamp queries on this adapter)"
            },
        };
        let kernels = self.sequence.len() as u32;
        let per_submit = if timestamps {
            (wgpu::QUERY_SET_MAX_QUERIES / 2).min(kernels).max(1)
        } else {
            1
        };
        let query_set = timestamps.then(|| {
            self.ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("motes.profile"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * per_submit,
            })
        });
        let resolve = timestamps.then(|| {
            self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("motes.profile.resolve"),
                size: 16 * per_submit as u64,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        });
        let period = self.ctx.queue.get_timestamp_period() as f64 * 1e-9;
        self.prime();
        let sequence = self.sequence.clone();
        for _ in 0..steps {
            self.write_base_step(self.step + 1);
            for chunk in sequence.chunks(per_submit as usize) {
                let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
                let mut current = self.current;
                for (k, &i) in chunk.iter().enumerate() {
                    let p = &self.pipelines[i];
                    let writes = query_set
                        .as_ref()
                        .map(|q| wgpu::ComputePassTimestampWrites {
                            query_set: q,
                            beginning_of_pass_write_index: Some(2 * k as u32),
                            end_of_pass_write_index: Some(2 * k as u32 + 1),
                        });
                    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("motes.profile"),
                        timestamp_writes: writes,
                    });
                    self.dispatch(&mut pass, p, current, 0);
                    drop(pass);
                    if p.swaps {
                        current = 1 - current;
                    }
                }
                self.current = current;
                if let (Some(q), Some(r)) = (&query_set, &resolve) {
                    encoder.resolve_query_set(q, 0..2 * chunk.len() as u32, r, 0);
                    self.ctx.queue.submit([encoder.finish()]);
                    let bytes = self.ctx.read_buffer(r, 16 * chunk.len() as u64)?;
                    let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&bytes);
                    for (k, &i) in chunk.iter().enumerate() {
                        let dt = ticks[2 * k + 1].saturating_sub(ticks[2 * k]) as f64 * period;
                        profile.add(self.pipelines[i].kernel.entry_point(), dt);
                    }
                } else {
                    let start = std::time::Instant::now();
                    self.ctx.queue.submit([encoder.finish()]);
                    self.ctx.wait()?;
                    profile.add(
                        self.pipelines[chunk[0]].kernel.entry_point(),
                        start.elapsed().as_secs_f64(),
                    );
                }
            }
            self.step += 1;
        }
        self.finish()?;
        Ok(profile)
    }

    /// Submits the prologue ([`Plan::prologue`]) unless it has run on the current state: one
    /// submission before a run's first step, none per step.
    fn prime(&mut self) {
        if self.primed {
            return;
        }
        self.primed = true;
        if self.prologue.is_empty() {
            return;
        }
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            for &i in &self.prologue {
                let p = &self.pipelines[i];
                self.dispatch(&mut pass, p, self.current, 0);
                debug_assert!(!p.swaps, "the prologue writes no particles");
            }
        }
        self.ctx.queue.submit([encoder.finish()]);
    }

    /// Tells the finite check which step the next submission starts at (1-based).
    fn write_base_step(&self, first: u64) {
        let base = first.min(u32::MAX as u64) as u32;
        self.ctx.queue.write_buffer(
            &self.buffers[&Buffer::Status],
            std::mem::offset_of!(Status, base_step) as u64,
            bytemuck::bytes_of(&base),
        );
    }

    /// Records and submits `steps` steps without checking them (for rendering between
    /// frames and for benchmarks). Call [`GpuEngine::finish`] to check the result. On
    /// Vulkan nothing is waited for; on GL each submission is waited for ([`pacing`]).
    pub fn submit_steps(&mut self, steps: u64) -> Result<()> {
        self.prime();
        if self.plan.adaptive() {
            // Its errors are reported by `finish`, which reads the same state.
            let _ = self.adaptive_steps(steps);
            return Ok(());
        }
        self.run_steps(steps, None).map(|_| ())
    }

    /// The fixed-step runs behind [`GpuEngine::submit_steps`] and
    /// [`GpuEngine::timed_steps`]: `steps` steps as submissions of consecutive dispatches,
    /// each at most [`STEPS_PER_SUBMIT`] steps (one step-index slot each) and, on GL, at
    /// most what the pacer allows (a step is split across submissions when one step alone
    /// is too long). With `timer`, each submission's compute pass is timestamped and the
    /// GPU's seconds are summed and returned.
    fn run_steps(
        &mut self,
        steps: u64,
        timer: Option<(&wgpu::QuerySet, &wgpu::Buffer)>,
    ) -> Result<f64> {
        let per_step = self.sequence.len() as u64;
        let start = self.step;
        let total = steps * per_step;
        let period = self.ctx.queue.get_timestamp_period() as f64 * 1e-9;
        let mut gpu_secs = 0.0;
        let mut pos = 0;
        while pos < total {
            let first_step = pos / per_step;
            let slots_end = (first_step + STEPS_PER_SUBMIT as u64) * per_step;
            let count = self.pacer.budget().min(total - pos).min(slots_end - pos);
            self.write_base_step(start + first_step + 1);
            let mut encoder =
                self.ctx
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("motes.steps"),
                    });
            self.current =
                self.encode_dispatches(&mut encoder, pos, count, first_step, timer.map(|t| t.0));
            if let Some((query_set, resolve)) = timer {
                encoder.resolve_query_set(query_set, 0..2, resolve, 0);
            }
            let submitted = std::time::Instant::now();
            self.ctx.queue.submit([encoder.finish()]);
            if let Some((_, resolve)) = timer {
                // The readback waits for the submission.
                let ticks: Vec<u64> =
                    bytemuck::pod_collect_to_vec(&self.ctx.read_buffer(resolve, 16)?);
                gpu_secs += ticks[1].saturating_sub(ticks[0]) as f64 * period;
            } else if self.pacer.paced() {
                self.ctx.wait()?;
            }
            let secs = self
                .pacer
                .paced()
                .then(|| submitted.elapsed().as_secs_f64());
            self.pacer.record(count, secs);
            pos += count;
            self.step = start + pos / per_step;
        }
        Ok(gpu_secs)
    }

    /// How this engine's submissions were sized so far ([`pacing`]).
    pub fn pacing(&self) -> Pacing {
        self.pacer.stats()
    }

    /// [`Engine::record`] on the GPU: the samples of one submission are copied into one
    /// staging buffer as the steps run, and read back with one wait, instead of a step, a
    /// wait and a readback each. A submission holds as many sample intervals as fit
    /// [`STEPS_PER_SUBMIT`] steps, the pacer's budget and [`RECORD_BYTES`]; an interval
    /// longer than that is stepped on its own and read back. rk45 steps and reads back.
    fn record_samples(
        &mut self,
        steps: u64,
        every: u64,
        f: &mut dyn FnMut(u64, &[Particle]) -> Result<()>,
    ) -> Result<()> {
        let per_step = self.sequence.len() as u64;
        let n = self.plan.particle_count as u64;
        let frame = n * std::mem::size_of::<Particle>() as u64;
        if self.plan.adaptive() || per_step == 0 || frame == 0 || every == 0 {
            return record_by_steps(self, steps, every, f);
        }
        self.prime();
        let most_frames = (RECORD_BYTES / frame).clamp(1, STEPS_PER_SUBMIT as u64);
        let staging = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("motes.record"),
            size: most_frames * frame,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let start = self.step;
        let mut done = 0;
        while done < steps {
            let fits = (self.pacer.budget() / per_step).min(STEPS_PER_SUBMIT as u64);
            if every > fits {
                let n = every.min(steps - done);
                self.submit_steps(n)?;
                self.finish()?;
                done += n;
                f(done, &self.particles()?)?;
                continue;
            }
            // Sample intervals of `every` steps (the last one cut to what is left).
            let mut ends = Vec::new();
            let mut at = done;
            while at < steps && (ends.len() as u64) < most_frames.min(fits / every) {
                at += every.min(steps - at);
                ends.push(at);
            }
            let base = done;
            self.write_base_step(start + base + 1);
            let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
            let mut from = base;
            for (k, &end) in ends.iter().enumerate() {
                self.current = self.encode_dispatches(
                    &mut encoder,
                    from * per_step,
                    (end - from) * per_step,
                    base,
                    None,
                );
                let src = self.particles[self.current]
                    .as_ref()
                    .expect("the current state");
                encoder.copy_buffer_to_buffer(src, 0, &staging, k as u64 * frame, frame);
                from = end;
            }
            let submitted = std::time::Instant::now();
            self.ctx.queue.submit([encoder.finish()]);
            let bytes = map_read(&self.ctx, &staging, ends.len() as u64 * frame)?;
            let secs = self
                .pacer
                .paced()
                .then(|| submitted.elapsed().as_secs_f64());
            self.pacer.record((at - base) * per_step, secs);
            self.step = start + at;
            // A flagged step: the samples before it stand, then its error.
            let failed = self.finish().err();
            let failed_at = match &failed {
                Some(Error::NonFinite { step, .. }) | Some(Error::Solve { step, .. }) => *step,
                _ => u64::MAX,
            };
            let frames: &[Particle] = bytemuck::cast_slice(&bytes);
            for (k, &end) in ends.iter().enumerate() {
                if start + end >= failed_at {
                    break;
                }
                f(
                    end,
                    &frames[(k as u64 * n) as usize..((k as u64 + 1) * n) as usize],
                )?;
            }
            if let Some(e) = failed {
                return Err(e);
            }
            done = at;
        }
        Ok(())
    }

    /// rk45: `steps` output intervals, as batches of attempts recorded back to back. The
    /// controller decides on the GPU; each batch ends with one read of it (how many intervals
    /// are done), and the next batch is sized from the attempts per interval so far. Attempts
    /// past the target do nothing.
    fn adaptive_steps(&mut self, steps: u64) -> Result<()> {
        let mut left = steps;
        while left > 0 {
            let target = left.min(u32::MAX as u64 / 2) as u32;
            self.write_base_step(self.step + 1);
            let control = &self.buffers[&Buffer::Control];
            let offset = std::mem::offset_of!(Control, intervals) as u64;
            // intervals = 0, target, idle = 0, outcome = 0.
            self.ctx.queue.write_buffer(
                control,
                offset,
                bytemuck::cast_slice(&[0u32, target, 0, 0]),
            );
            let mut done = 0u64;
            while done < target as u64 {
                let want = ((target as u64 - done) as f64 * self.attempts_per_step * 1.1).ceil();
                let per_attempt = self.sequence.len() as u64;
                let fits = (self.pacer.budget() / per_attempt.max(1)).max(1);
                let attempts = (want as u64).clamp(1, MAX_ATTEMPTS_PER_SUBMIT).min(fits) as u32;
                let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
                {
                    let mut pass = encoder.begin_compute_pass(&Default::default());
                    let mut current = self.current;
                    for _ in 0..attempts {
                        for &i in &self.sequence {
                            let p = &self.pipelines[i];
                            self.dispatch(&mut pass, p, current, 0);
                            if p.swaps {
                                current = 1 - current;
                            }
                        }
                    }
                    self.current = current;
                }
                let submitted = std::time::Instant::now();
                self.ctx.queue.submit([encoder.finish()]);
                // The controller's readback waits for the attempts.
                let c: Control = self.read_one(Buffer::Control)?;
                let secs = self
                    .pacer
                    .paced()
                    .then(|| submitted.elapsed().as_secs_f64());
                self.pacer
                    .record(attempts as u64 * self.sequence.len() as u64, secs);
                let status: Status = self.read_one(Buffer::Status)?;
                let before = done;
                done = c.intervals as u64;
                let made = (c.accepted + c.rejected) as u64;
                if done > before {
                    self.attempts_per_step = (made.saturating_sub(self.attempts_seen) as f64
                        / (done - before) as f64)
                        .max(1.0);
                } else {
                    self.attempts_per_step *= 2.0;
                }
                self.attempts_seen = made;
                if status.step != u32::MAX {
                    self.step += done;
                    return Ok(());
                }
            }
            self.step += target as u64;
            left -= target as u64;
        }
        Ok(())
    }

    /// rk45's controller: accepted and rejected attempts, the smallest and largest step.
    pub fn control(&mut self) -> Result<Option<Control>> {
        if !self.plan.uses(Buffer::Control) {
            return Ok(None);
        }
        Ok(Some(self.read_one(Buffer::Control)?))
    }

    /// Buffers read back so far (`read`, `read_one`).
    pub fn readbacks(&self) -> u64 {
        self.readbacks.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Replaces what a step carries into the next, as the CPU engine holds it: verlet's stored
    /// force (`base`), rk45's k_1 (the first slot of `stages`) and controller. The next step
    /// starts from them instead of evaluating anew (lockstep parity hands them over).
    pub fn set_carried(
        &mut self,
        base: &[State],
        stages: &[State],
        control: &Control,
    ) -> Result<()> {
        if self.plan.uses(Buffer::Base) && !self.plan.adaptive() {
            self.write(Buffer::Base, base)?;
        }
        if self.plan.adaptive() {
            self.write(Buffer::Stages, stages)?;
            self.write(Buffer::Control, std::slice::from_ref(control))?;
        }
        self.primed = true;
        Ok(())
    }

    /// Runs `steps` steps, checked as [`Engine::step`] does, and returns how long the
    /// stepping took and what measured it: with `Features::TIMESTAMP_QUERY`, the GPU's own
    /// timestamps at the start and end of each submission's compute pass, summed (the
    /// readback of each pair stays outside them); without, the wall time from the first
    /// submission to the GPU's completion.
    pub fn timed_steps(&mut self, steps: u64) -> Result<(f64, &'static str)> {
        let timestamps = self
            .ctx
            .device
            .features()
            .contains(wgpu::Features::TIMESTAMP_QUERY);
        if !timestamps || self.plan.adaptive() {
            // rk45 reads its controller between batches of attempts: its time is the wall
            // time of the batches, the GPU synchronised.
            let start = std::time::Instant::now();
            self.submit_steps(steps)?;
            self.ctx.wait()?;
            let secs = start.elapsed().as_secs_f64();
            self.finish()?;
            return Ok((secs, "wall clock (GPU synchronised)"));
        }
        let query_set = self.ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("motes.timed_steps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2,
        });
        let resolve = self.ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("motes.timed_steps.resolve"),
            size: 16,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        self.prime();
        let secs = self.run_steps(steps, Some((&query_set, &resolve)))?;
        self.finish()?;
        Ok((secs, "GPU timestamp queries"))
    }

    /// Waits for the submitted steps and turns a flagged non-finite particle (or a failed
    /// implicit solve) into an error.
    pub fn finish(&mut self) -> Result<()> {
        self.ctx.take_errors()?;
        let status: Status = self.read_one(Buffer::Status)?;
        if status.step == u32::MAX {
            return Ok(());
        }
        // The kernels that write particles stopped at the flagged step (`halted()`); a fused
        // kernel that swaps the particle buffers copies its input on, so the current buffer
        // holds that step's state, as the CPU engine's does.
        if status.reason == Status::SOLVE {
            // The step's integration did not run: the state is the step before.
            self.step = status.step as u64 - 1;
            let solve: SolveState = self.read_one(Buffer::Solve)?;
            return Err(Error::Solve {
                step: status.step as u64,
                iterations: solve.iterations,
                residual: solve.failed_residual as f64,
                tolerance: self.plan.solver.cg_tolerance,
                bound: (solve.bound2 as f64 / solve.bb as f64).sqrt(),
            });
        }
        self.step = status.step as u64;
        let p = self.particles()?[status.particle as usize];
        Err(Error::NonFinite {
            step: status.step as u64,
            particle: status.particle,
            position: p.position,
            velocity: p.velocity,
        })
    }

    /// Runs one pass alone on the current buffers (for per-pass parity tests); the pass must
    /// be in the plan. `SolveImplicit` runs its kernels.
    pub fn run_pass(&mut self, pass: Pass) -> Result<()> {
        let kernels = Kernel::of(pass, &self.plan);
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        let mut current = self.current;
        {
            let mut cpass = encoder.begin_compute_pass(&Default::default());
            for kernel in kernels {
                let p = self
                    .pipelines
                    .iter()
                    .find(|p| p.kernel == kernel)
                    .ok_or_else(|| {
                        Error::Gpu(format!("pass {kernel} is not in this scene's plan"))
                    })?;
                self.dispatch(&mut cpass, p, current, 0);
                if p.swaps {
                    current = 1 - current;
                }
            }
        }
        self.current = current;
        self.ctx.queue.submit([encoder.finish()]);
        self.ctx.wait()?;
        self.ctx.take_errors()
    }

    /// Reads a whole buffer back as Pod values.
    pub fn read<T: bytemuck::Pod>(&self, b: Buffer) -> Result<Vec<T>> {
        let buffer = self.buffer(b).ok_or_else(|| {
            Error::Gpu(format!("buffer `{}` is not in this scene's plan", b.name()))
        })?;
        self.readbacks
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let bytes = self.ctx.read_buffer(buffer, buffer.size())?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Reads the first element of a buffer.
    pub fn read_one<T: bytemuck::Pod>(&self, b: Buffer) -> Result<T> {
        let buffer = self.buffer(b).ok_or_else(|| {
            Error::Gpu(format!("buffer `{}` is not in this scene's plan", b.name()))
        })?;
        self.readbacks
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let bytes = self
            .ctx
            .read_buffer(buffer, std::mem::size_of::<T>() as u64)?;
        Ok(bytemuck::pod_read_unaligned(&bytes))
    }

    /// Overwrites the start of a buffer (`Particles`: the current one).
    pub fn write<T: bytemuck::Pod>(&self, b: Buffer, data: &[T]) -> Result<()> {
        let buffer = self.buffer(b).ok_or_else(|| {
            Error::Gpu(format!("buffer `{}` is not in this scene's plan", b.name()))
        })?;
        self.ctx
            .queue
            .write_buffer(buffer, 0, bytemuck::cast_slice(data));
        Ok(())
    }
}

impl Engine for GpuEngine {
    fn backend(&self) -> String {
        format!("gpu: {}", self.ctx.describe())
    }

    fn step(&mut self, steps: u64) -> Result<()> {
        self.submit_steps(steps)?;
        self.finish()
    }

    fn record(
        &mut self,
        steps: u64,
        every: u64,
        f: &mut dyn FnMut(u64, &[Particle]) -> Result<()>,
    ) -> Result<()> {
        self.record_samples(steps, every, f)
    }

    fn fluid(&mut self) -> Result<Option<Vec<[f32; 2]>>> {
        let fluid = self
            .plan
            .passes
            .iter()
            .any(|p| matches!(p, Pass::SphDensity | Pass::WcsphAdvance));
        if !fluid {
            return Ok(None);
        }
        let mut all: Vec<[f32; 2]> = self.read(Buffer::Density)?;
        all.truncate(self.plan.particle_count as usize);
        Ok(Some(all))
    }

    fn particles(&mut self) -> Result<Vec<Particle>> {
        let mut all: Vec<Particle> = self.read(Buffer::Particles)?;
        all.truncate(self.plan.particle_count as usize);
        Ok(all)
    }

    fn set_particles(&mut self, particles: &[Particle]) -> Result<()> {
        if !self.plan.fixed.pinned && particles.iter().any(|p| p.inv_mass == 0.0) {
            // The kernels were built for a scene that pins nothing, with no test for it:
            // build them again with the test (once; pipelines are never built per step).
            self.plan.fixed.pinned = true;
            self.build_pipelines()?;
        }
        self.primed = false;
        if self.plan.uses(Buffer::Cg) {
            // The solve's warm start is forgotten, as on the CPU.
            let rows = vec![crate::layout::CgRow::default(); particles.len()];
            self.write(Buffer::Cg, &rows)?;
        }
        self.write(Buffer::Particles, particles)
    }

    fn steps_done(&self) -> u64 {
        self.step
    }

    fn adaptive_stats(&mut self) -> Result<Option<Control>> {
        self.control()
    }

    fn solve_stats(&mut self) -> Result<Option<crate::engine::SolveStats>> {
        if self.plan.passes.contains(&Pass::SolveDescent) {
            // A fixed number of sweeps per solve, one solve per sub-step.
            let solves = self.step * self.plan.substeps as u64;
            if solves == 0 {
                return Ok(None);
            }
            return Ok(Some(crate::engine::SolveStats {
                solves,
                total_iterations: solves * self.plan.solver.iterations as u64,
                max_iterations: self.plan.solver.iterations,
                ..Default::default()
            }));
        }
        if !self.plan.uses(Buffer::Solve) {
            return Ok(None);
        }
        let s: SolveState = self.read_one(Buffer::Solve)?;
        Ok(Some(crate::engine::SolveStats {
            solves: s.solves as u64,
            total_iterations: s.total_iterations as u64,
            max_iterations: s.max_iterations,
            accepted: s.accepted as u64,
            worst_accepted: 0.0,
        }))
    }
}
