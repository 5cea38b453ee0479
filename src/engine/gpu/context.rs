//! The GPU context: choosing an adapter (and, for `--backend auto`, whether to use one at
//! all), making a device with the adapter's own limits, the limit check a scene must pass, and
//! the one readback helper.

use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};
use crate::plan::{Access, Buffer, Counts, Plan, Setup};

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
            // Timestamp queries where the adapter has them (`motes bench --profile`).
            required_features: adapter.features() & wgpu::Features::TIMESTAMP_QUERY,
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

    /// Fails with [`Error::DeviceLimit`] when the lowered scene needs more than this device
    /// allows.
    pub fn check_fits(&self, setup: &Setup) -> Result<()> {
        check_limits(&self.limits, &self.describe(), &setup.plan, &setup.counts)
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

    /// Waits for everything submitted so far. On GL in slices of at most
    /// [`WAIT_SLICE`](super::pacing::WAIT_SLICE): a wait holds the one context lock, and
    /// between slices another thread can take it ([`pacing`](super::pacing)). Elsewhere in one
    /// wait with no timeout: wgpu-core 30 can panic ("If the queue is empty, the current
    /// submission index ... should be at least the wait submission index") when a wait times
    /// out while another thread's poll empties the queue (gfx-rs/wgpu#9958, fixed after 30);
    /// `tests/render.rs` met it on lavapipe with tests side by side. On GL the pacing keeps a
    /// submission near 0.25 s, so a slice rarely times out.
    pub fn wait(&self) -> Result<()> {
        let timeout = (self.info.backend == wgpu::Backend::Gl).then_some(super::pacing::WAIT_SLICE);
        loop {
            match self.device.poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout,
            }) {
                Ok(_) => return Ok(()),
                Err(wgpu::PollError::Timeout) => continue,
                Err(e) => return Err(Error::Gpu(format!("waiting for the GPU: {e}"))),
            }
        }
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
        map_read(self, &staging, size)
    }
}

/// Maps the first `size` bytes of a `MAP_READ` buffer once everything submitted so far is
/// done, copies them out and unmaps it.
pub fn map_read(ctx: &GpuContext, staging: &wgpu::Buffer, size: u64) -> Result<Vec<u8>> {
    let slice = staging.slice(..size);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.wait()?;
    rx.recv()
        .map_err(|_| Error::Gpu("readback never completed".into()))?
        .map_err(|e| Error::Gpu(format!("mapping a readback buffer: {e}")))?;
    let bytes = slice
        .get_mapped_range()
        .map_err(|e| Error::Gpu(format!("reading a mapped buffer: {e}")))?
        .to_vec();
    staging.unmap();
    ctx.take_errors()?;
    Ok(bytes)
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
    for b in crate::plan::kernel::buffers(plan) {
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
