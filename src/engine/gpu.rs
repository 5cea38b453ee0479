//! The GPU engine: the scene's plan as WGSL compute passes over storage buffers.
//!
//! State is uploaded once and stays on the GPU; a step records the plan's passes in order,
//! many steps go into one submission, and data comes back only when asked for
//! ([`Engine::particles`], a parity comparison). Pipelines are built once, only for the passes
//! in the plan, each with an explicit bind group layout derived from [`Pass::buffers`].

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use wgpu::util::DeviceExt;

use crate::engine::shaders;
use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::layout::{Particle, SolveState, State, Status, StepIndex};
use crate::plan::{Access, Buffer, Counts, Pass, Plan};
use crate::scene::Scene;

pub use crate::plan::STEPS_PER_SUBMIT;

/// A headless device: adapter, device and queue, with the adapter's own limits.
#[derive(Clone)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    errors: Arc<Mutex<Vec<String>>>,
}

fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let device = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let backend = match info.backend {
        wgpu::Backend::Vulkan => 0,
        _ => 1,
    };
    (device, backend)
}

/// A real GPU: discrete, integrated or virtual (a software rasteriser such as lavapipe or
/// llvmpipe reports `Cpu`; `Other` is unknown and treated as software).
pub fn is_hardware(info: &wgpu::AdapterInfo) -> bool {
    matches!(
        info.device_type,
        wgpu::DeviceType::DiscreteGpu
            | wgpu::DeviceType::IntegratedGpu
            | wgpu::DeviceType::VirtualGpu
    )
}

/// `name (backend)`, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)`.
pub fn describe_adapter(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?})", info.name, info.backend)
}

/// What `--backend auto` runs on, decided from the adapters wgpu offers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AutoChoice {
    /// The best hardware adapter (index into the list given to [`choose_auto`]).
    Gpu(usize),
    /// No hardware adapter: the CPU engine, which on the same cores beats a software GPU
    /// (whose every pass is emulated there, plus a dispatch cost). `passed_over` names the
    /// software adapters that were there.
    Cpu { passed_over: Vec<String> },
}

impl AutoChoice {
    /// The one line `auto` prints when it does not use a GPU (none when it does).
    pub fn note(&self) -> Option<String> {
        match self {
            AutoChoice::Gpu(_) => None,
            AutoChoice::Cpu { passed_over } if passed_over.is_empty() => Some(
                "motes: --backend auto found no GPU adapter; falling back to the CPU engine".into(),
            ),
            AutoChoice::Cpu { passed_over } => Some(format!(
                "motes: --backend auto passed over the software adapter{} {} (no hardware GPU, and on the same cores the CPU engine is faster); falling back to the CPU engine (--backend gpu runs on it anyway)",
                if passed_over.len() > 1 { "s" } else { "" },
                passed_over.join(" and ")
            )),
        }
    }
}

/// `auto`: the best-ranked hardware adapter (discrete, then integrated, then virtual; Vulkan
/// before GL), else the CPU engine.
pub fn choose_auto(adapters: &[wgpu::AdapterInfo]) -> AutoChoice {
    let best = adapters
        .iter()
        .enumerate()
        .filter(|(_, a)| is_hardware(a))
        .min_by_key(|(_, a)| rank(a));
    match best {
        Some((i, _)) => AutoChoice::Gpu(i),
        None => AutoChoice::Cpu {
            passed_over: adapters.iter().map(describe_adapter).collect(),
        },
    }
}

/// Points `XDG_RUNTIME_DIR` at a private directory when it is unset, before the first
/// instance is made. Mesa's GL probe connects to Wayland, and libwayland prints `error:
/// XDG_RUNTIME_DIR is invalid or not set in the environment.` to stderr when the variable is
/// missing (the usual case on a headless machine), which reads as motes failing. Done once.
fn quiet_mesa_probe() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| !d.is_empty()) {
            return;
        }
        let dir = std::env::temp_dir().join(format!("motes-runtime-{}", user_tag()));
        if std::fs::create_dir_all(&dir).is_ok() {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            }
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    });
}

/// The user's id (the owner of this process) as a directory-name tag.
fn user_tag() -> String {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let Ok(m) = std::fs::metadata("/proc/self") {
            return m.uid().to_string();
        }
    }
    std::env::var("USER").unwrap_or_else(|_| "user".into())
}

impl GpuContext {
    /// The best adapter among Vulkan and GL (or those named by `WGPU_BACKEND`): a real GPU
    /// first, then a software one such as lavapipe or llvmpipe.
    pub fn new() -> Result<GpuContext> {
        GpuContext::with_backends(default_backends())
    }

    /// Like [`GpuContext::new`] over exactly these backends.
    pub fn with_backends(backends: wgpu::Backends) -> Result<GpuContext> {
        let mut adapters = compute_adapters(backends);
        adapters.sort_by_key(|a| rank(&a.get_info()));
        let Some(adapter) = adapters.into_iter().next() else {
            return Err(no_adapter(backends));
        };
        GpuContext::from_adapter(adapter)
    }

    /// `--backend auto`: a context on the best hardware adapter, or `None` (after the one
    /// line of [`AutoChoice::note`] on stderr) when there is only software or nothing.
    pub fn auto() -> Result<Option<GpuContext>> {
        let adapters = compute_adapters(default_backends());
        let infos: Vec<wgpu::AdapterInfo> = adapters.iter().map(|a| a.get_info()).collect();
        let choice = choose_auto(&infos);
        if let Some(note) = choice.note() {
            eprintln!("{note}");
        }
        match choice {
            AutoChoice::Gpu(i) => {
                let adapter = adapters.into_iter().nth(i).expect("chosen from this list");
                GpuContext::from_adapter(adapter).map(Some)
            }
            AutoChoice::Cpu { .. } => Ok(None),
        }
    }

    fn from_adapter(adapter: wgpu::Adapter) -> Result<GpuContext> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("motes"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::NoAdapter(format!("adapter `{}` refused a device: {e}", info.name)))?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            sink.lock().unwrap().push(e.to_string());
        }));
        Ok(GpuContext {
            device,
            queue,
            info,
            limits,
            errors,
        })
    }

    /// `name (backend)`, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)`.
    pub fn describe(&self) -> String {
        describe_adapter(&self.info)
    }

    /// Fails with [`Error::DeviceLimit`] when the scene needs more than this device allows.
    pub fn check_fits(&self, scene: &Scene) -> Result<()> {
        check_limits(
            &self.limits,
            &self.describe(),
            &Plan::for_scene(scene),
            &Counts::of(scene),
        )
    }

    /// Takes the validation errors wgpu reported since the last call.
    pub fn take_errors(&self) -> Result<()> {
        let mut errors = self.errors.lock().unwrap();
        if errors.is_empty() {
            Ok(())
        } else {
            let all = errors.join("; ");
            errors.clear();
            Err(Error::Gpu(all))
        }
    }

    fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| Error::Gpu(format!("waiting for the GPU: {e}")))?;
        Ok(())
    }

    /// Copies `size` bytes of `buffer` back to the CPU (through a temporary staging buffer).
    pub fn read_buffer(&self, buffer: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("motes.readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        encoder.copy_buffer_to_buffer(buffer, 0, &staging, 0, size);
        self.queue.submit([encoder.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|_| Error::Gpu("readback never completed".into()))?
            .map_err(|e| Error::Gpu(format!("mapping a readback buffer: {e}")))?;
        let bytes = slice
            .get_mapped_range()
            .map_err(|e| Error::Gpu(format!("reading a mapped buffer: {e}")))?
            .to_vec();
        staging.unmap();
        self.take_errors()?;
        Ok(bytes)
    }
}

/// Vulkan and GL, or the backends `WGPU_BACKEND` names.
fn default_backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::GL)
}

/// What each compute-capable adapter of the default backends (or `WGPU_BACKEND`) is, as
/// [`choose_auto`] sees them.
pub fn adapter_infos() -> Vec<wgpu::AdapterInfo> {
    compute_adapters(default_backends())
        .iter()
        .map(|a| a.get_info())
        .collect()
}

/// The adapters of `backends` that can run compute shaders.
fn compute_adapters(backends: wgpu::Backends) -> Vec<wgpu::Adapter> {
    quiet_mesa_probe();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backends;
    desc.flags = wgpu::InstanceFlags::empty();
    let instance = wgpu::Instance::new(desc);
    let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
    adapters.retain(|a| {
        let d = a.get_downlevel_capabilities();
        d.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
    });
    adapters
}

fn no_adapter(backends: wgpu::Backends) -> Error {
    Error::NoAdapter(format!(
        "looked for a compute-capable adapter on backends {backends:?}"
    ))
}

/// The pure limit check behind [`GpuContext::check_fits`], testable with any `Limits`.
pub fn check_limits(
    limits: &wgpu::Limits,
    adapter: &str,
    plan: &Plan,
    counts: &Counts,
) -> Result<()> {
    let too_big = |what: String, needed: u64, limit: u64| Error::DeviceLimit {
        adapter: adapter.to_string(),
        what,
        needed,
        limit,
    };
    let binding_limit = limits
        .max_storage_buffer_binding_size
        .min(limits.max_buffer_size);
    for b in plan.buffers() {
        let size = b.element_count(counts) * b.element_size();
        if b != Buffer::Params && b != Buffer::StepIndex && size > binding_limit {
            return Err(too_big(
                format!(
                    "the `{}` storage buffer ({} particles) in bytes",
                    b.name(),
                    counts.particles
                ),
                size,
                binding_limit,
            ));
        }
    }
    let (x, y) = plan.workgroups();
    let max_groups = limits.max_compute_workgroups_per_dimension;
    if x > max_groups || y > max_groups {
        return Err(too_big(
            "workgroups per dispatch dimension".into(),
            x.max(y) as u64,
            max_groups as u64,
        ));
    }
    let storage = plan
        .passes
        .iter()
        .map(|p| {
            p.buffers()
                .iter()
                .filter(|b| matches!(p.access(**b), Access::Read | Access::ReadWrite))
                .count()
        })
        .max()
        .unwrap_or(0) as u32;
    if storage > limits.max_storage_buffers_per_shader_stage {
        return Err(too_big(
            "storage buffers in one pass".into(),
            storage as u64,
            limits.max_storage_buffers_per_shader_stage as u64,
        ));
    }
    Ok(())
}

struct Pipeline {
    pass: Pass,
    pipeline: wgpu::ComputePipeline,
    bind_group: wgpu::BindGroup,
}

/// The GPU engine for one scene.
pub struct GpuEngine {
    ctx: GpuContext,
    plan: Plan,
    buffers: BTreeMap<Buffer, wgpu::Buffer>,
    pipelines: Vec<Pipeline>,
    /// `plan.dispatches()` as indices into `pipelines`.
    sequence: Vec<usize>,
    step_stride: u64,
    step: u64,
}

impl GpuEngine {
    /// Uploads the scene and builds the plan's pipelines.
    pub fn new(ctx: &GpuContext, scene: &Scene) -> Result<GpuEngine> {
        ctx.check_fits(scene)?;
        let plan = Plan::for_scene(scene);
        let device = &ctx.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let n = scene.particle_count();
        let step_stride = (ctx.limits.min_uniform_buffer_offset_alignment as u64).max(16);

        let (offsets, entries) = scene.spring_csr();
        let mut buffers = BTreeMap::new();
        for b in plan.buffers() {
            let storage = wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST;
            let uniform = wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST;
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
            let buffer = match b {
                Buffer::Params => init(bytemuck::bytes_of(&plan.params(scene)), uniform),
                Buffer::Particles => {
                    init(bytemuck::cast_slice(&scene.initial_particles()), storage)
                }
                Buffer::Forces => init(bytemuck::cast_slice(&vec![[0f32; 4]; n]), storage),
                Buffer::Base | Buffer::Accum => {
                    init(bytemuck::cast_slice(&vec![State::default(); n]), storage)
                }
                Buffer::Attractors => {
                    init(bytemuck::cast_slice(&scene.layout_attractors()), storage)
                }
                Buffer::Planes => init(bytemuck::cast_slice(&scene.layout_planes()), storage),
                Buffer::SpringOffsets => init(bytemuck::cast_slice(&offsets), storage),
                Buffer::SpringEntries => init(bytemuck::cast_slice(&entries), storage),
                Buffer::Status => init(bytemuck::bytes_of(&Status::CLEAR), storage),
                Buffer::Cg | Buffer::Partials => {
                    let bytes = b.element_count(&Counts::of(scene)) * b.element_size();
                    init(&vec![0u8; bytes as usize], storage)
                }
                Buffer::Solve => init(bytemuck::bytes_of(&SolveState::default()), storage),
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

        let mut modules = BTreeMap::new();
        let mut pipelines = Vec::new();
        for pass in plan.distinct_passes() {
            let module = modules.entry(pass.shader()).or_insert_with(|| {
                device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(&format!("motes.{}", pass.shader())),
                    source: wgpu::ShaderSource::Wgsl(shaders::compose(pass).into()),
                })
            });
            let layout_entries: Vec<wgpu::BindGroupLayoutEntry> = pass
                .buffers()
                .iter()
                .map(|b| wgpu::BindGroupLayoutEntry {
                    binding: b.binding(),
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: match pass.access(*b) {
                            Access::Uniform | Access::DynamicUniform => {
                                wgpu::BufferBindingType::Uniform
                            }
                            Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                            Access::ReadWrite => {
                                wgpu::BufferBindingType::Storage { read_only: false }
                            }
                        },
                        has_dynamic_offset: pass.access(*b) == Access::DynamicUniform,
                        min_binding_size: None,
                    },
                    count: None,
                })
                .collect();
            let label = pass.label();
            let bind_group_layout =
                device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                    label: Some(&label),
                    entries: &layout_entries,
                });
            let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(&label),
                bind_group_layouts: &[Some(&bind_group_layout)],
                immediate_size: 0,
            });
            let entry = pass.entry_point();
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(&label),
                layout: Some(&pipeline_layout),
                module,
                entry_point: Some(&entry),
                compilation_options: Default::default(),
                cache: None,
            });
            let group_entries: Vec<wgpu::BindGroupEntry> = pass
                .buffers()
                .iter()
                .map(|b| wgpu::BindGroupEntry {
                    binding: b.binding(),
                    resource: if *b == Buffer::StepIndex {
                        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &buffers[b],
                            offset: 0,
                            size: wgpu::BufferSize::new(16),
                        })
                    } else {
                        buffers[b].as_entire_binding()
                    },
                })
                .collect();
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(&label),
                layout: &bind_group_layout,
                entries: &group_entries,
            });
            pipelines.push(Pipeline {
                pass,
                pipeline,
                bind_group,
            });
        }
        let sequence = plan
            .dispatches()
            .iter()
            .map(|p| {
                pipelines
                    .iter()
                    .position(|q| q.pass == *p)
                    .expect("every planned pass has a pipeline")
            })
            .collect();
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(format!("building the plan's pipelines: {e}")));
        }
        Ok(GpuEngine {
            ctx: ctx.clone(),
            plan,
            buffers,
            pipelines,
            sequence,
            step_stride,
            step: 0,
        })
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The GPU buffer behind `b`, if the plan uses it (the particle buffer for rendering).
    pub fn buffer(&self, b: Buffer) -> Option<&wgpu::Buffer> {
        self.buffers.get(&b)
    }

    fn dispatch(&self, pass: &mut wgpu::ComputePass<'_>, p: &Pipeline, step_slot: u32) {
        let (x, y) = if p.pass.single_workgroup() {
            (1, 1)
        } else {
            self.plan.workgroups()
        };
        pass.set_pipeline(&p.pipeline);
        if p.pass.buffers().contains(&Buffer::StepIndex) {
            pass.set_bind_group(
                0,
                &p.bind_group,
                &[(step_slot as u64 * self.step_stride) as u32],
            );
        } else {
            pass.set_bind_group(0, &p.bind_group, &[]);
        }
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records `steps` (<= STEPS_PER_SUBMIT) whole steps into one encoder.
    pub fn encode_steps(&self, encoder: &mut wgpu::CommandEncoder, steps: u32) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("motes.step"),
            timestamp_writes: None,
        });
        for s in 0..steps {
            for &i in &self.sequence {
                self.dispatch(&mut pass, &self.pipelines[i], s);
            }
        }
    }

    /// Records and submits `steps` steps without waiting or checking (for rendering between
    /// frames and for benchmarks). Call [`GpuEngine::finish`] to check the result.
    pub fn submit_steps(&mut self, steps: u64) {
        let mut done = 0;
        while done < steps {
            let batch = (steps - done).min(STEPS_PER_SUBMIT as u64) as u32;
            let base = (self.step + 1).min(u32::MAX as u64) as u32;
            self.ctx.queue.write_buffer(
                &self.buffers[&Buffer::Status],
                std::mem::offset_of!(Status, base_step) as u64,
                bytemuck::bytes_of(&base),
            );
            let mut encoder =
                self.ctx
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("motes.steps"),
                    });
            self.encode_steps(&mut encoder, batch);
            self.ctx.queue.submit([encoder.finish()]);
            done += batch as u64;
            self.step += batch as u64;
        }
    }

    /// Waits for the submitted steps and turns a flagged non-finite particle into an error.
    pub fn finish(&mut self) -> Result<()> {
        self.ctx.take_errors()?;
        let bytes = self.ctx.read_buffer(
            &self.buffers[&Buffer::Status],
            std::mem::size_of::<Status>() as u64,
        )?;
        let status: Status = bytemuck::pod_read_unaligned(&bytes);
        if status.step != u32::MAX && status.reason == Status::SOLVE {
            // The step's integration did not run (`halted()`): the state is the step before.
            self.step = status.step as u64 - 1;
            let solve: SolveState = self.read_one(Buffer::Solve)?;
            return Err(Error::Solve {
                step: status.step as u64,
                iterations: solve.iterations,
                residual: solve.failed_residual as f64,
                tolerance: self.plan.solver.cg_tolerance,
            });
        }
        if status.step != u32::MAX {
            // The passes that write particles stopped at the flagged step (`halted()` in the
            // shaders), so the buffer holds that step's state, as the CPU engine's does.
            self.step = status.step as u64;
            let p = self.particles()?[status.particle as usize];
            return Err(Error::NonFinite {
                step: status.step as u64,
                particle: status.particle,
                position: p.position,
                velocity: p.velocity,
            });
        }
        Ok(())
    }

    /// Runs one pass alone on the current buffers (for per-pass parity tests); the pass must
    /// be in the plan.
    pub fn run_pass(&mut self, pass: Pass) -> Result<()> {
        let kernels = match pass {
            Pass::SolveImplicit => {
                Pass::solve_kernels(self.plan.solver.cg_max_iterations, self.plan.particle_count)
            }
            other => vec![other],
        };
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        {
            let mut cpass = encoder.begin_compute_pass(&Default::default());
            for kernel in kernels {
                let p = self
                    .pipelines
                    .iter()
                    .find(|p| p.pass == kernel)
                    .ok_or_else(|| {
                        Error::Gpu(format!("pass {kernel} is not in this scene's plan"))
                    })?;
                self.dispatch(&mut cpass, p, 0);
            }
        }
        self.ctx.queue.submit([encoder.finish()]);
        self.ctx.wait()?;
        self.ctx.take_errors()
    }

    /// Reads a whole buffer back as Pod values.
    pub fn read<T: bytemuck::Pod>(&self, b: Buffer) -> Result<Vec<T>> {
        let buffer = self.buffers.get(&b).ok_or_else(|| {
            Error::Gpu(format!("buffer `{}` is not in this scene's plan", b.name()))
        })?;
        let bytes = self.ctx.read_buffer(buffer, buffer.size())?;
        Ok(bytemuck::pod_collect_to_vec(&bytes))
    }

    /// Reads the first element of a buffer.
    pub fn read_one<T: bytemuck::Pod>(&self, b: Buffer) -> Result<T> {
        let buffer = self.buffers.get(&b).ok_or_else(|| {
            Error::Gpu(format!("buffer `{}` is not in this scene's plan", b.name()))
        })?;
        let bytes = self
            .ctx
            .read_buffer(buffer, std::mem::size_of::<T>() as u64)?;
        Ok(bytemuck::pod_read_unaligned(&bytes))
    }

    /// Overwrites the start of a buffer.
    pub fn write<T: bytemuck::Pod>(&self, b: Buffer, data: &[T]) -> Result<()> {
        let buffer = self.buffers.get(&b).ok_or_else(|| {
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
        self.submit_steps(steps);
        self.finish()
    }

    fn particles(&mut self) -> Result<Vec<Particle>> {
        let mut all: Vec<Particle> = self.read(Buffer::Particles)?;
        all.truncate(self.plan.particle_count as usize);
        Ok(all)
    }

    fn set_particles(&mut self, particles: &[Particle]) -> Result<()> {
        self.write(Buffer::Particles, particles)
    }

    fn steps_done(&self) -> u64 {
        self.step
    }

    fn solve_stats(&mut self) -> Result<Option<crate::engine::cpu::SolveStats>> {
        if !self.plan.uses(Buffer::Solve) {
            return Ok(None);
        }
        let s: SolveState = self.read_one(Buffer::Solve)?;
        Ok(Some(crate::engine::cpu::SolveStats {
            solves: s.solves as u64,
            total_iterations: s.total_iterations as u64,
            max_iterations: s.max_iterations,
        }))
    }
}
