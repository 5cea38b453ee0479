//! Building a GPU engine for a plan, in named steps: the buffers the plan uses, with the
//! scene's data uploaded ([`create_buffers`]); one pipeline per distinct kernel, each with an
//! explicit bind group layout from [`Kernel::buffers`] and its bind groups for either particle
//! buffer holding the current state ([`build_pipelines`]); and a dispatch sequence as indices
//! into those pipelines ([`index_dispatches`]). Nothing here runs per step.

use std::collections::HashMap;

use wgpu::util::DeviceExt;

use super::wgsl;
use crate::layout::dispatch::STEPS_PER_SUBMIT;
use crate::layout::{SolveState, State, Status, StepIndex};
use crate::plan::kernel::{self, Kernel};
use crate::plan::{Access, Buffer, Plan, Setup};

/// One distinct kernel's compiled pipeline and its bind groups.
pub(super) struct Pipeline {
    pub(super) kernel: Kernel,
    pub(super) pipeline: wgpu::ComputePipeline,
    /// The bind groups for the current state in particle buffer 0 and in buffer 1 (the same
    /// group twice for a kernel that binds neither role's swap).
    pub(super) bind_groups: [wgpu::BindGroup; 2],
    /// Whether the kernel swaps the particle buffers (reads one, writes the other).
    pub(super) swaps: bool,
}

/// The plan's buffers, keyed by role, and the two particle buffers (the second only when
/// some kernel swaps them), each initialised from the setup's data.
pub(super) fn create_buffers(
    device: &wgpu::Device,
    setup: &Setup,
    plan: &Plan,
    step_stride: u64,
) -> (HashMap<Buffer, wgpu::Buffer>, [Option<wgpu::Buffer>; 2]) {
    let n = setup.particles.len();
    let counts = &setup.counts;
    let storage =
        wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
    let mut buffers = HashMap::new();
    let mut particles = [None, None];
    for b in kernel::buffers(plan) {
        let label = format!("motes.{}", b.name());
        // An empty table (no springs in an implicit scene) still needs a binding of one
        // element: wgpu allows no zero-sized bindings.
        let one = vec![0u8; b.element_size() as usize];
        let init = |contents: &[u8], usage| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(&label),
                contents: if contents.is_empty() { &one } else { contents },
                usage,
            })
        };
        let zeros = || vec![0u8; (b.element_count(counts) * b.element_size()) as usize];
        let buffer = match b {
            Buffer::Params => init(bytemuck::bytes_of(&setup.params), storage),
            Buffer::Particles | Buffer::ParticlesOut => {
                let slot = usize::from(b == Buffer::ParticlesOut);
                particles[slot] = Some(init(bytemuck::cast_slice(&setup.particles), storage));
                continue;
            }
            Buffer::Forces | Buffer::Cg | Buffer::Partials => init(&zeros(), storage),
            Buffer::Base | Buffer::Accum => {
                init(bytemuck::cast_slice(&vec![State::default(); n]), storage)
            }
            Buffer::Attractors => init(bytemuck::cast_slice(&setup.attractors), storage),
            Buffer::Planes => init(bytemuck::cast_slice(&setup.planes), storage),
            Buffer::SpringOffsets => init(bytemuck::cast_slice(&setup.springs.offsets), storage),
            Buffer::SpringEntries => init(bytemuck::cast_slice(&setup.springs.entries), storage),
            Buffer::Status => init(bytemuck::bytes_of(&Status::CLEAR), storage),
            Buffer::Solve => init(bytemuck::bytes_of(&SolveState::default()), storage),
            Buffer::Stages => init(&zeros(), storage),
            Buffer::Control => init(bytemuck::bytes_of(&setup.control), storage),
            Buffer::Interaction => init(
                bytemuck::bytes_of(&setup.interaction.unwrap_or_default()),
                storage,
            ),
            Buffer::Density if setup.density.len() == n => {
                init(bytemuck::cast_slice(&setup.density), storage)
            }
            Buffer::GridCells
            | Buffer::GridStarts
            | Buffer::GridIds
            | Buffer::Density
            | Buffer::DensityRate
            | Buffer::GridCursor => init(&zeros(), storage),
            Buffer::Halt => init(bytemuck::cast_slice(&[u32::MAX; 4]), storage),
            Buffer::Colours => init(bytemuck::cast_slice(&setup.colouring.order), storage),
            // The header alone (no levels) without multigrid.
            Buffer::MgIndex if setup.multigrid_index.is_empty() => {
                init(bytemuck::cast_slice(&[0u32; 2]), storage)
            }
            Buffer::MgIndex => init(bytemuck::cast_slice(&setup.multigrid_index), storage),
            Buffer::Mg => init(&zeros(), storage),
            Buffer::Deferred => init(
                bytemuck::cast_slice(&vec![0u32; Buffer::Deferred.element_count(counts) as usize]),
                storage | wgpu::BufferUsages::INDIRECT,
            ),
            Buffer::CgArgs => {
                let (x, y) = plan.workgroups();
                init(
                    bytemuck::cast_slice(&[0u32, 0, 0, x, y, 1]),
                    storage | wgpu::BufferUsages::INDIRECT,
                )
            }
            Buffer::StepIndex => {
                let mut bytes = vec![0u8; (step_stride * STEPS_PER_SUBMIT as u64) as usize];
                for k in 0..STEPS_PER_SUBMIT {
                    let slot = StepIndex {
                        index: k,
                        ..Default::default()
                    };
                    let at = (k as u64 * step_stride) as usize;
                    bytes[at..at + 16].copy_from_slice(bytemuck::bytes_of(&slot));
                }
                init(&bytes, uniform)
            }
        };
        buffers.insert(b, buffer);
    }
    (buffers, particles)
}

/// A pipeline for each distinct kernel of the plan (one shader module per distinct source),
/// with its bind groups over `buffers`.
pub(super) fn build_pipelines(
    device: &wgpu::Device,
    plan: &Plan,
    buffers: &HashMap<Buffer, wgpu::Buffer>,
    particles: &[Option<wgpu::Buffer>; 2],
) -> Vec<Pipeline> {
    let mut modules: HashMap<String, wgpu::ShaderModule> = HashMap::new();
    let mut pipelines = Vec::new();
    for kernel in kernel::distinct(plan) {
        let source = wgsl::module(kernel, plan.fixed);
        let module = modules.entry(source.clone()).or_insert_with(|| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(&kernel.label()),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            })
        });
        let bound = kernel.buffers();
        let layout_entries: Vec<wgpu::BindGroupLayoutEntry> = bound
            .iter()
            .map(|b| wgpu::BindGroupLayoutEntry {
                binding: b.binding(),
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match kernel.access(*b) {
                        Access::Uniform | Access::DynamicUniform => {
                            wgpu::BufferBindingType::Uniform
                        }
                        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                    },
                    has_dynamic_offset: kernel.access(*b) == Access::DynamicUniform,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let label = kernel.label();
        let bind_group_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(&label),
            entries: &layout_entries,
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(&label),
            bind_group_layouts: &[Some(&bind_group_layout)],
            immediate_size: 0,
        });
        let entry = kernel.entry_point();
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&label),
            layout: Some(&pipeline_layout),
            module,
            entry_point: Some(&entry),
            // Every kernel writes its workgroup memory before it reads it (the reductions'
            // trees, the scan's totals, the flags thread 0 sets), so the zeroing WGSL
            // promises is skipped: on GL, naga writes it as one thread storing every element
            // at each dispatch, which took 0.22 of cg_solve_small's 0.30 ms on llvmpipe
            // (docs/performance.md). tests/layout.rs lists the workgroup variables, so a
            // new one is checked against this rule when it lands.
            compilation_options: wgpu::PipelineCompilationOptions {
                zero_initialize_workgroup_memory: false,
                ..Default::default()
            },
            cache: None,
        });
        // With the current state in particle buffer `current`: `particles` is that buffer,
        // `particles_out` the other.
        let group_for = |current: usize| {
            let group_entries: Vec<wgpu::BindGroupEntry> = bound
                .iter()
                .map(|b| {
                    let buffer = match b {
                        Buffer::Particles => particles[current].as_ref(),
                        Buffer::ParticlesOut => particles[1 - current].as_ref(),
                        other => buffers.get(other),
                    }
                    .expect("every bound buffer exists");
                    wgpu::BindGroupEntry {
                        binding: b.binding(),
                        resource: if *b == Buffer::StepIndex {
                            wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                                buffer,
                                offset: 0,
                                size: wgpu::BufferSize::new(16),
                            })
                        } else {
                            buffer.as_entire_binding()
                        },
                    }
                })
                .collect();
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&label),
                layout: &bind_group_layout,
                entries: &group_entries,
            })
        };
        // A split kernel's swap comes after its last part (the free sweep writes only the
        // particles it does).
        let swaps = bound.contains(&Buffer::ParticlesOut) && !matches!(kernel, Kernel::Free(_));
        let bind_groups = if particles[1].is_some() {
            [group_for(0), group_for(1)]
        } else {
            [group_for(0), group_for(0)]
        };
        pipelines.push(Pipeline {
            kernel,
            pipeline,
            bind_groups,
            swaps,
        });
    }
    pipelines
}

/// `kernels` as indices into `pipelines` (every planned kernel has one).
pub(super) fn index_dispatches(pipelines: &[Pipeline], kernels: &[Kernel]) -> Vec<usize> {
    kernels
        .iter()
        .map(|p| {
            pipelines
                .iter()
                .position(|q| q.kernel == *p)
                .expect("every planned pass has a pipeline")
        })
        .collect()
}
