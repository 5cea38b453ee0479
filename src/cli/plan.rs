//! `motes plan`: the passes of one step, their workgroups and the buffers they bind; with
//! `--wgsl`, the generated module of each kernel.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;

use super::{emit, load, KernelsChoice};

pub fn plan(path: &Path, kernels: KernelsChoice, wgsl: bool) -> Result<()> {
    let mut o = String::new();
    let scene = load(path)?;
    let setup = motes::plan::lower(&scene).with_kernels(kernels.kernels());
    let (plan, counts) = (&setup.plan, &setup.counts);
    if wgsl {
        // Each distinct kernel's module, in first-use order, as the GPU engine compiles it.
        for kernel in motes::plan::kernel::distinct(plan) {
            writeln!(
                o,
                "// ==== kernel {} (entry point `{}`) ====",
                kernel.label(),
                kernel.entry_point()
            )?;
            writeln!(
                o,
                "{}",
                motes::engine::gpu::wgsl::module(kernel, plan.fixed)
            )?;
        }
        return emit(o);
    }
    write!(o, "{}", motes::engine::gpu::Listing(plan))?;
    writeln!(o, "buffers:")?;
    for b in motes::plan::kernel::buffers(plan) {
        writeln!(
            o,
            "  {:>2} {:<16} {} x {} bytes",
            b.binding(),
            b.name(),
            b.element_count(counts),
            b.element_size()
        )?;
    }
    let t = plan.traffic();
    let min = plan.minimum_traffic();
    writeln!(
        o,
        "traffic per step (a simple count, no cache reuse): read {} B + written {} B per particle{}, {:.1} B per particle-step, {} in all; the least this scene must move is {:.1} B per particle-step ({:.2}x)",
        t.particle_read,
        t.particle_written,
        if t.spring_read > 0 {
            format!(" + {} B per spring", t.spring_read)
        } else {
            String::new()
        },
        t.per_particle(counts),
        bytes(t.bytes(counts)),
        min.per_particle(counts),
        t.per_particle(counts) / min.per_particle(counts)
    )?;
    if let Some(cg) = motes::plan::kernel::solve_traffic(plan) {
        writeln!(
            o,
            "  plus per CG iteration of the implicit solve: {:.1} B per particle",
            cg.per_particle(counts)
        )?;
    }
    match motes::engine::gpu::GpuContext::new() {
        Ok(ctx) => {
            let limit = ctx
                .limits
                .max_storage_buffer_binding_size
                .min(ctx.limits.max_buffer_size);
            let (n, by) = plan.max_particles(counts, limit);
            writeln!(
                o,
                "largest scene like this on {}: {} particles (the `{}` buffer against a {} storage binding limit)",
                ctx.describe(),
                n,
                by.name(),
                bytes(limit)
            )?;
        }
        Err(e) => writeln!(o, "largest scene like this: no GPU adapter to ask ({e})")?,
    }
    emit(o)
}

fn bytes(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
    } else if b >= 1 << 20 {
        format!("{:.2} MiB", b as f64 / (1u64 << 20) as f64)
    } else if b >= 1 << 10 {
        format!("{:.2} KiB", b as f64 / 1024.0)
    } else {
        format!("{b} B")
    }
}
