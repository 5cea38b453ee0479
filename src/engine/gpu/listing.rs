//! `motes plan`: the plan as the GPU runs it, as text (each kernel, its workgroups and
//! buffers, the traffic).

use std::fmt;

use crate::layout::dispatch::WORKGROUP_SIZE;
use crate::plan::kernel::{self, Kernel};
use crate::plan::{Kernels, Pass, Plan};

/// The plan as the GPU runs it: each pass's kernel (or kernels) with its workgroups, its
/// bindings and its traffic, as `motes plan` prints it.
pub struct Listing<'a>(pub &'a Plan);

impl fmt::Display for Listing<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let plan = self.0;
        let listed = plan.listed();
        header(plan, f, &listed)?;
        let groups = plan.workgroups();
        if kernel::dispatches(plan).first() == Some(&Kernel::Gate) {
            kernel_line(f, groups, "0.".into(), Kernel::Gate)?;
            writeln!(
                f,
                "         copies the finite check's flag into the halt word the step's kernels read"
            )?;
        }
        for (i, p) in listed.iter().enumerate() {
            match p {
                Pass::Fused(k) => {
                    let split = Kernel::splits(*k, plan.particle_count);
                    let first = if split {
                        Kernel::Free(*k)
                    } else {
                        Kernel::Pass(*p)
                    };
                    kernel_line(f, groups, format!("{}.", i + 1), first)?;
                    let does: Vec<String> = k.passes().iter().map(|q| q.entry_point()).collect();
                    writeln!(
                        f,
                        "         does {}{}",
                        does.join(", "),
                        if k.ping_pong() {
                            " (reads particles, writes particles_out: springs read the stage's input)"
                        } else {
                            " (in place)"
                        }
                    )?;
                    if split {
                        writeln!(
                            f,
                            "         for the particles no plane holds and none is touched after the update; the others it defers to:"
                        )?;
                        kernel_line(f, groups, "-".into(), Kernel::DeferArgs)?;
                        kernel_line(f, groups, "-".into(), Kernel::Deferred(*k))?;
                        writeln!(
                            f,
                            "         (over the deferred particles only, dispatched indirectly with their count)"
                        )?;
                    }
                }
                Pass::SolveImplicit => solve_lines(plan, f, i + 1, Kernel::ImplicitRhs)?,
                Pass::SolveNewton => solve_lines(plan, f, i + 1, Kernel::NewtonRhs)?,
                _ => kernel_line(f, groups, format!("{}.", i + 1), Kernel::Pass(*p))?,
            }
        }
        if !plan.prologue.is_empty() {
            writeln!(
                f,
                "  once before the first step (and whenever the state is replaced), the force the first step starts from:"
            )?;
            for p in kernel::prologue_dispatches(plan) {
                kernel_line(f, groups, "-".into(), p)?;
                if let Kernel::Pass(Pass::Fused(k)) = p {
                    let does: Vec<String> = k.passes().iter().map(|q| q.entry_point()).collect();
                    writeln!(f, "         does {}", does.join(", "))?;
                }
            }
        }
        Ok(())
    }
}

/// The first line (passes, particles, workgroups, kernels) and the sub-steps.
fn header(plan: &Plan, f: &mut fmt::Formatter<'_>, listed: &[Pass]) -> fmt::Result {
    let (x, y) = plan.workgroups();
    writeln!(
        f,
        "plan: {} passes per {} over {} particles, workgroups {}x{} of {} threads, {}",
        plan.passes.len(),
        if plan.adaptive() {
            "attempt (rk45 repeats attempts until each output interval dt is covered)"
        } else {
            "step"
        },
        plan.particle_count,
        x,
        y,
        WORKGROUP_SIZE,
        match plan.kernels {
            Kernels::PerPass => "one kernel per pass (--kernels per_pass)".to_string(),
            Kernels::Fused => {
                // The gate and each split kernel's three count; the solve is listed apart.
                let gate = kernel::dispatches(plan).first() == Some(&Kernel::Gate);
                let n = usize::from(gate)
                    + listed
                        .iter()
                        .map(|p| match p {
                            Pass::SolveImplicit | Pass::SolveNewton => 0,
                            Pass::Fused(f) if Kernel::splits(*f, plan.particle_count) => 3,
                            _ => 1,
                        })
                        .sum::<usize>();
                format!(
                    "run as {n} kernel{} (--kernels fused)",
                    if n == 1 { "" } else { "s" }
                )
            }
        }
    )?;
    if plan.substeps > 1 {
        writeln!(
            f,
            "  each step is {} sub-steps of dt / {}",
            plan.substeps, plan.substeps
        )?;
    }
    Ok(())
}

/// The implicit solve, entry `number` of the list, and its kernels.
fn solve_lines(plan: &Plan, f: &mut fmt::Formatter<'_>, number: usize, rhs: Kernel) -> fmt::Result {
    let groups = plan.workgroups();
    let corrected = plan.passes.contains(&crate::plan::Pass::SolveNewton);
    writeln!(
        f,
        "  {:>3}. {}: conjugate gradients, up to {} iterations to |r| <= {:e} |b|{}:",
        number,
        if rhs == Kernel::NewtonRhs {
            "solve_newton (a Newton correction)"
        } else {
            "solve_implicit"
        },
        plan.solver.cg_max_iterations,
        if rhs == Kernel::NewtonRhs {
            // An inexact Newton step, solved to the accept cap (docs/numerics.md).
            plan.solver
                .cg_tolerance
                .max(crate::layout::solve::ACCEPT_CAP)
        } else {
            plan.solver.cg_tolerance
        },
        if rhs != Kernel::NewtonRhs && corrected {
            // docs/numerics.md, "The step's solve is as exact as its correction".
            format!(
                ", or {:e} times the last correction's |b| over its step's if larger",
                crate::layout::solve::ACCEPT_CAP
            )
        } else {
            String::new()
        }
    )?;
    if plan.multigrid.is_empty() {
        writeln!(f, "       preconditioned by block Jacobi")?;
    } else {
        let levels: Vec<String> = std::iter::once(plan.particle_count)
            .chain(plan.multigrid.iter().copied())
            .map(|n| n.to_string())
            .collect();
        writeln!(
            f,
            "       preconditioned by damped block Jacobi plus a multigrid V-cycle over aggregates of the spring graph: {} nodes, {} Jacobi sweeps on the coarsest",
            levels.join(" -> "),
            crate::layout::solve::MG_SWEEPS
        )?;
    }
    let kernels = Kernel::solve(rhs, plan);
    let first_chunk = kernels
        .iter()
        .position(|k| matches!(k, Kernel::CgSmallIterate { .. }));
    if let Some(at) = first_chunk {
        let Kernel::CgSmallIterate { chunk: iterations } = kernels[at] else {
            unreachable!()
        };
        for &k in &kernels[..at] {
            kernel_line(f, groups, "-".into(), k)?;
        }
        writeln!(
            f,
            "       then {} times, {iterations} iterations each (until it stops):",
            kernels.len() - at - 1
        )?;
        kernel_line(f, groups, "*".into(), kernels[at])?;
        return kernel_line(f, groups, "-".into(), Kernel::CgFinish);
    }
    let apply = kernels
        .iter()
        .position(|&k| k == Kernel::CgApply)
        .unwrap_or(kernels.len() - 1);
    for &k in &kernels[..apply] {
        kernel_line(f, groups, "-".into(), k)?;
    }
    writeln!(f, "       then each iteration:")?;
    let next = kernels[apply + 1..]
        .iter()
        .position(|&k| k == Kernel::CgApply || k == Kernel::CgFinish)
        .map_or(kernels.len(), |n| apply + 1 + n);
    for &k in &kernels[apply..next] {
        kernel_line(f, groups, "*".into(), k)?;
    }
    kernel_line(f, groups, "-".into(), Kernel::CgFinish)
}

/// One kernel: its mark `i`, entry point, workgroups, bindings and traffic.
fn kernel_line(
    f: &mut fmt::Formatter<'_>,
    (x, y): (u32, u32),
    i: String,
    p: Kernel,
) -> fmt::Result {
    let names: Vec<&str> = p.buffers().iter().map(|b| b.name()).collect();
    let (gx, gy) = if p.single_workgroup() { (1, 1) } else { (x, y) };
    let t = p.traffic();
    let traffic = {
        format!(
            "  moves {} B/particle{}",
            t.particle_read + t.particle_written,
            if t.spring_read > 0 {
                format!(" + {} B/spring", t.spring_read)
            } else {
                String::new()
            }
        )
    };
    let groups = if p.indirect().is_some() {
        "workgroups indirect".to_string()
    } else {
        format!("workgroups {gx}x{gy}")
    };
    writeln!(
        f,
        "  {:>4} {:<32} {groups}  binds {}{}",
        i,
        p.entry_point(),
        names.join(", "),
        traffic
    )
}
