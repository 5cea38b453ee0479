//! `motes plan`: the passes of one step, their workgroups and the buffers they bind.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;

use motes::plan::Counts;
use motes::Plan;

use super::{emit, load, KernelsChoice};

pub fn plan(path: &Path, kernels: KernelsChoice) -> Result<()> {
    let mut o = String::new();
    let scene = load(path)?;
    let plan = Plan::for_scene(&scene).with_kernels(kernels.kernels());
    write!(o, "{plan}")?;
    writeln!(o, "buffers:")?;
    let counts = Counts::of(&scene);
    for b in plan.buffers() {
        writeln!(
            o,
            "  {:>2} {:<16} {} x {} bytes",
            b.binding(),
            b.name(),
            b.element_count(&counts),
            b.element_size()
        )?;
    }
    emit(o)
}
