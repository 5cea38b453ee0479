//! The GPU's roofline ceilings: kernels that move a step's bytes and do nothing else, timed
//! on the engine's adapter, so that `motes bench` can say what fraction of this adapter's
//! copy speed a step reaches.
//!
//! - [`GpuCopy`] (`shaders/roofline/copy.wgsl`): per particle, the step's particle bytes by
//!   the traffic model (`Traffic::particle_read` and `particle_written`, each rounded up to
//!   16 B: [`Layout`]) read from one storage buffer and written to another as 16-byte
//!   elements, element `k` of particle `i` at `k * n + i` (each element a contiguous stream,
//!   as each of the engine's per-particle buffers is). The spring part of the traffic is the
//!   gather's. Its bytes per step are the copy's own, `16 (reads + writes) n`.
//! - [`GpuGather`], for scenes with springs or `[interaction]`: the reads and writes of
//!   `accumulate_springs` over the engine's own CSR rows (`shaders/roofline/gather_springs.wgsl`),
//!   or of `accumulate_interaction` over the engine's own neighbour grid as its `build_grid`
//!   kernels left it (`gather_interaction.wgsl`), with one vec4 accumulator per particle read
//!   and written. Its bytes per step are what the traffic model counts for the pass it stands
//!   in for ([`Pass::traffic`] of `AccumulateSprings` or `AccumulateInteraction`); the model
//!   counts a spring's CSR entry and other end, but not the grid's cells or neighbours, so an
//!   interaction gather's GB/s is by that (smaller) count.
//!
//! Every ceiling kernel uses the engine's workgroup size (64) and its dispatch over the
//! particles ([`dispatch_groups`], folded into y past 65,535 workgroups, read back through
//! `particle_index`), and is compiled with the engine's options. The pipelines, buffers and
//! uploads are made before any timing. A timing is two untimed dispatches, then [`TRIALS`]
//! trials of `steps` dispatches (more if they would last under `MIN_SECS`: [`runs_for`]),
//! recorded into compute passes of at most [`STEPS_PER_SUBMIT`] dispatches, submitted back to
//! back and waited for once (on GL, each submission sized to about [`pacing::TARGET_SECS`]
//! and waited for, as the engine's are), wall clock from the first submission to the end of
//! the wait; the fastest trial's time per dispatch counts.

use std::time::Instant;

use wgpu::util::DeviceExt;

use super::wgsl::COMMON;
use super::{pacing, GpuContext, GpuEngine};
use crate::error::{Error, Result};
use crate::layout::dispatch::{dispatch_groups, STEPS_PER_SUBMIT};
use crate::plan::{Buffer, Counts, Pass, Terms, Traffic};

use crate::engine::roofline::{runs_for, Ceiling, Layout, TRIALS};

const COPY: &str = include_str!("../../../shaders/roofline/copy.wgsl");
const GATHER_SPRINGS: &str = include_str!("../../../shaders/roofline/gather_springs.wgsl");
const GATHER_INTERACTION: &str = include_str!("../../../shaders/roofline/gather_interaction.wgsl");
const GRID_CELLS: &str = include_str!("../../../shaders/grid/grid_cells.wgsl");
const NEIGHBOURS: &str = include_str!("../../../shaders/grid/neighbours.wgsl");

/// The copy kernel's WGSL for `layout`: `common.wgsl`, the element counts, `copy.wgsl`.
pub fn copy_module(layout: Layout) -> String {
    format!(
        "{COMMON}\nconst READS: u32 = {}u;\nconst WRITES: u32 = {}u;\n{COPY}",
        layout.reads, layout.writes
    )
}

/// The spring gather's WGSL: `common.wgsl`, `gather_springs.wgsl`.
pub fn gather_springs_module() -> String {
    format!("{COMMON}\n{GATHER_SPRINGS}")
}

/// The grid gather's WGSL: `common.wgsl`, `grid/grid_cells.wgsl`, `grid/neighbours.wgsl`
/// (the walk the interaction kernels take), `gather_interaction.wgsl`.
pub fn gather_interaction_module() -> String {
    format!("{COMMON}\n{GRID_CELLS}\n{NEIGHBOURS}\n{GATHER_INTERACTION}")
}

/// A compute pipeline from `source`'s `entry`, with the engine's compilation options, and
/// its bind group over `buffers` (binding k is `buffers[k]`).
fn pipeline(
    ctx: &GpuContext,
    label: &str,
    source: String,
    entry: &str,
    buffers: &[&wgpu::Buffer],
) -> Result<(wgpu::ComputePipeline, wgpu::BindGroup)> {
    let device = &ctx.device;
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: None,
        module: &module,
        entry_point: Some(entry),
        // As the engine's (`build.rs`); these kernels have no workgroup memory.
        compilation_options: wgpu::PipelineCompilationOptions {
            zero_initialize_workgroup_memory: false,
            ..Default::default()
        },
        cache: None,
    });
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .enumerate()
        .map(|(k, b)| wgpu::BindGroupEntry {
            binding: k as u32,
            resource: b.as_entire_binding(),
        })
        .collect();
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    });
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(Error::Gpu(format!("building {label}: {e}")));
    }
    Ok((pipeline, group))
}

/// A kernel ready to dispatch over `n` particles.
struct Ready {
    ctx: GpuContext,
    pipeline: wgpu::ComputePipeline,
    group: wgpu::BindGroup,
    groups: (u32, u32),
}

impl Ready {
    /// `count` dispatches, submitted in compute passes of at most `per_submit`, waiting after
    /// each submission on GL and once at the end; the wall time from the first submission.
    fn run(&self, count: u64, per_submit: u64) -> Result<f64> {
        let gl = self.ctx.info.backend == wgpu::Backend::Gl;
        let start = Instant::now();
        let mut left = count;
        while left > 0 {
            let k = left.min(per_submit.max(1));
            let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("motes.roofline"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &self.group, &[]);
                for _ in 0..k {
                    pass.dispatch_workgroups(self.groups.0, self.groups.1, 1);
                }
            }
            self.ctx.queue.submit([encoder.finish()]);
            if gl {
                self.ctx.wait()?;
            }
            left -= k;
        }
        self.ctx.wait()?;
        let secs = start.elapsed().as_secs_f64();
        self.ctx.take_errors()?;
        Ok(secs)
    }

    /// The best seconds per dispatch (see the module's docs).
    fn time(&self, steps: u64) -> Result<f64> {
        // The first dispatch may carry the pipeline's compilation; the second is timed.
        self.run(1, 1)?;
        let one = self.run(1, 1)?.max(1e-9);
        let per_submit = if self.ctx.info.backend == wgpu::Backend::Gl {
            ((pacing::TARGET_SECS / one) as u64).clamp(1, STEPS_PER_SUBMIT as u64)
        } else {
            STEPS_PER_SUBMIT as u64
        };
        let (count, first) = runs_for(steps, |count| self.run(count, per_submit))?;
        let mut best = first / count as f64;
        for _ in 1..TRIALS {
            best = best.min(self.run(count, per_submit)? / count as f64);
        }
        Ok(best)
    }
}

fn storage(ctx: &GpuContext, label: &str, contents: &[u8]) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        })
}

fn uniform_n(ctx: &GpuContext, label: &str, words: [u32; 4]) -> wgpu::Buffer {
    ctx.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(&words),
            usage: wgpu::BufferUsages::UNIFORM,
        })
}

/// The copy kernel over `n` particles, its buffers filled.
pub struct GpuCopy {
    ready: Ready,
    layout: Layout,
    n: u32,
    dst: wgpu::Buffer,
}

impl GpuCopy {
    /// The copy of [`Layout::of`]`(traffic)` over `particles` particles, its input a pattern
    /// of distinct words.
    pub fn new(ctx: &GpuContext, particles: u32, traffic: Traffic) -> Result<GpuCopy> {
        let layout = Layout::of(traffic);
        let input: Vec<[u32; 4]> = (0..layout.reads as u64 * particles.max(1) as u64)
            .map(|k| {
                let k = k as u32;
                [k, k ^ 0x9e37_79b9, k.wrapping_mul(0x85eb_ca6b), !k]
            })
            .collect();
        GpuCopy::with_input(ctx, particles, layout, &input)
    }

    /// The copy of `layout` over `particles` particles reading `input`
    /// (`layout.reads * particles` elements, element `k` of particle `i` at `k * n + i`).
    pub fn with_input(
        ctx: &GpuContext,
        particles: u32,
        layout: Layout,
        input: &[[u32; 4]],
    ) -> Result<GpuCopy> {
        let n = particles.max(1);
        assert_eq!(input.len() as u64, layout.reads as u64 * n as u64);
        let limit = ctx.limits.max_storage_buffer_binding_size;
        let most = layout.reads.max(layout.writes) as u64 * n as u64 * 16;
        if most > limit {
            return Err(Error::Gpu(format!(
                "the copy's buffer of {most} bytes is over this adapter's {limit}-byte storage binding limit"
            )));
        }
        let args = uniform_n(ctx, "motes.roofline.copy.args", [n, 0, 0, 0]);
        let src = storage(ctx, "motes.roofline.copy.src", bytemuck::cast_slice(input));
        let dst = storage(
            ctx,
            "motes.roofline.copy.dst",
            &vec![0u8; (layout.writes as u64 * n as u64 * 16) as usize],
        );
        let (pipeline, group) = pipeline(
            ctx,
            "motes.roofline_copy",
            copy_module(layout),
            "roofline_copy",
            &[&args, &src, &dst],
        )?;
        Ok(GpuCopy {
            ready: Ready {
                ctx: ctx.clone(),
                pipeline,
                group,
                groups: dispatch_groups(n),
            },
            layout,
            n,
            dst,
        })
    }

    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The workgroups (x, y) of each dispatch.
    pub fn workgroups(&self) -> (u32, u32) {
        self.ready.groups
    }

    /// Runs the copy `times` times and waits.
    pub fn run(&self, times: u64) -> Result<()> {
        self.ready.run(times, STEPS_PER_SUBMIT as u64).map(|_| ())
    }

    /// The output buffer (`layout.writes * n` elements).
    pub fn output(&self) -> Result<Vec<[u32; 4]>> {
        let bytes = self.ready.ctx.read_buffer(&self.dst, self.dst.size())?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// The copy's ceiling, timed over `steps` dispatches at least.
    pub fn time(&self, steps: u64) -> Result<Ceiling> {
        let secs = self.ready.time(steps)?;
        Ok(Ceiling::new(
            (self.layout.bytes_per_particle() * self.n as u64) as f64,
            secs,
        ))
    }
}

/// The copy ceiling on `ctx`'s adapter for `particles` particles of `traffic` per step.
pub fn gpu_copy(ctx: &GpuContext, particles: u32, traffic: Traffic, steps: u64) -> Result<Ceiling> {
    GpuCopy::new(ctx, particles, traffic)?.time(steps)
}

/// Which gather a scene's ceiling runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gather {
    /// Over the CSR rows, as `accumulate_springs`.
    Springs,
    /// Over the neighbour grid, as `accumulate_interaction`.
    Interaction,
}

impl Gather {
    /// The pass whose reads and writes it has, and whose traffic it is counted by.
    pub fn pass(self) -> Pass {
        match self {
            Gather::Springs => Pass::Term(Terms::SPRINGS),
            Gather::Interaction => Pass::Term(Terms::INTERACTION),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Gather::Springs => "springs (CSR rows)",
            Gather::Interaction => "interaction (grid cells)",
        }
    }
}

/// A gather kernel over a GPU engine's own buffers, with an accumulator of its own.
pub struct GpuGather {
    ready: Ready,
    gather: Gather,
    bytes_per_step: f64,
    acc: wgpu::Buffer,
}

impl GpuGather {
    /// The gather for `engine`'s scene: over its springs' CSR rows when its plan uses them,
    /// else over its neighbour grid for `[interaction]`; `None` for a scene with neither.
    /// Binds the particle buffer that holds the current state now; the grid is as the
    /// engine's last `build_grid` left it (run a step first). `counts` are the scene's
    /// (`Setup::counts`), for the traffic model's bytes.
    pub fn new(engine: &GpuEngine, counts: &Counts) -> Result<Option<GpuGather>> {
        let plan = engine.plan();
        let ctx = engine.context();
        let n = plan.particle_count.max(1);
        let gather = if plan.uses(Buffer::SpringEntries) {
            Gather::Springs
        } else if plan.uses(Buffer::GridIds) {
            Gather::Interaction
        } else {
            return Ok(None);
        };
        let missing = |b: Buffer| Error::Gpu(format!("the engine has no `{}` buffer", b.name()));
        let get = |b: Buffer| engine.buffer(b).ok_or_else(|| missing(b));
        let args = uniform_n(ctx, "motes.roofline.gather.args", [n, 0, 0, 0]);
        let acc = storage(
            ctx,
            "motes.roofline.gather.acc",
            &vec![0u8; n as usize * 16],
        );
        let (pipeline, group) = match gather {
            Gather::Springs => pipeline(
                ctx,
                "motes.roofline_gather_springs",
                gather_springs_module(),
                "roofline_gather_springs",
                &[
                    &args,
                    get(Buffer::Particles)?,
                    get(Buffer::SpringOffsets)?,
                    get(Buffer::SpringEntries)?,
                    &acc,
                ],
            )?,
            Gather::Interaction => pipeline(
                ctx,
                "motes.roofline_gather_interaction",
                gather_interaction_module(),
                "roofline_gather_interaction",
                &[
                    &args,
                    get(Buffer::Particles)?,
                    get(Buffer::Interaction)?,
                    get(Buffer::GridCells)?,
                    get(Buffer::GridStarts)?,
                    get(Buffer::GridIds)?,
                    &acc,
                ],
            )?,
        };
        Ok(Some(GpuGather {
            ready: Ready {
                ctx: ctx.clone(),
                pipeline,
                group,
                groups: dispatch_groups(n),
            },
            gather,
            bytes_per_step: gather.pass().traffic().bytes(counts) as f64,
            acc,
        }))
    }

    pub fn gather(&self) -> Gather {
        self.gather
    }

    /// Runs the gather `times` times (each adds to the accumulator) and waits.
    pub fn run(&self, times: u64) -> Result<()> {
        self.ready.run(times, STEPS_PER_SUBMIT as u64).map(|_| ())
    }

    /// The accumulator, one vec4 per particle.
    pub fn output(&self) -> Result<Vec<[f32; 4]>> {
        let bytes = self.ready.ctx.read_buffer(&self.acc, self.acc.size())?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// The gather's ceiling, timed over `steps` dispatches at least; its bytes per step are
    /// its pass's by the traffic model.
    pub fn time(&self, steps: u64) -> Result<Ceiling> {
        Ok(Ceiling::new(self.bytes_per_step, self.ready.time(steps)?))
    }
}

/// The gather ceiling of `engine`'s scene, if it has springs or `[interaction]`.
pub fn gpu_gather(
    engine: &GpuEngine,
    counts: &Counts,
    steps: u64,
) -> Result<Option<(Gather, Ceiling)>> {
    match GpuGather::new(engine, counts)? {
        Some(g) => Ok(Some((g.gather(), g.time(steps)?))),
        None => Ok(None),
    }
}
