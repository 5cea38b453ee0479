//! `motes parity`: the GPU engine against the CPU reference in lockstep.

use std::path::Path;

use anyhow::Result;

use motes::engine::gpu::GpuContext;

use super::{emit, load, KernelsChoice};

pub fn parity(path: &Path, from: u64, steps: u64, kernels: KernelsChoice) -> Result<()> {
    let scene = load(path)?;
    let ctx = GpuContext::new()?;
    let report = motes::study::parity::run_with(
        &ctx,
        &motes::plan::lower(&scene),
        from,
        steps,
        motes::study::parity::POLICY,
        kernels.kernels(),
    )?;
    emit(format!("{}: {report}\n", path.display()))?;
    if report.passed() {
        Ok(())
    } else {
        anyhow::bail!(
            "{}: the GPU disagrees with the CPU reference in {} components beyond the tolerance",
            path.display(),
            report.failures
        )
    }
}
