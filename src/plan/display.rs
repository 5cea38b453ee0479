//! `motes plan`: the plan as text (each pass, its workgroups and buffers, the traffic).

use std::fmt;

use super::{Kernels, Pass, Plan, WORKGROUP_SIZE};

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let listed = self.listed();
        self.header(f, &listed)?;
        let groups = self.workgroups();
        for (i, p) in listed.iter().enumerate() {
            match p {
                Pass::Fused(k) => {
                    kernel_line(f, groups, format!("{}.", i + 1), *p)?;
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
                }
                Pass::SolveImplicit => self.solve_lines(f, i + 1)?,
                _ => kernel_line(f, groups, format!("{}.", i + 1), *p)?,
            }
        }
        if !self.prologue.is_empty() {
            writeln!(
                f,
                "  once before the first step (and whenever the state is replaced), the force the first step starts from:"
            )?;
            for p in self.prologue_dispatches() {
                kernel_line(f, groups, "-".into(), p)?;
                if let Pass::Fused(k) = p {
                    let does: Vec<String> = k.passes().iter().map(|q| q.entry_point()).collect();
                    writeln!(f, "         does {}", does.join(", "))?;
                }
            }
        }
        Ok(())
    }
}

impl Plan {
    /// The first line (passes, particles, workgroups, kernels) and the sub-steps.
    fn header(&self, f: &mut fmt::Formatter<'_>, listed: &[Pass]) -> fmt::Result {
        let (x, y) = self.workgroups();
        writeln!(
            f,
            "plan: {} passes per {} over {} particles, workgroups {}x{} of {} threads, {}",
            self.passes.len(),
            if self.adaptive {
                "attempt (rk45 repeats attempts until each output interval dt is covered)"
            } else {
                "step"
            },
            self.particle_count,
            x,
            y,
            WORKGROUP_SIZE,
            match self.kernels {
                Kernels::PerPass => "one kernel per pass (--kernels per_pass)".to_string(),
                Kernels::Fused => {
                    let n = listed
                        .iter()
                        .filter(|p| !matches!(p, Pass::SolveImplicit))
                        .count();
                    format!(
                        "run as {n} kernel{} (--kernels fused)",
                        if n == 1 { "" } else { "s" }
                    )
                }
            }
        )?;
        if self.substeps > 1 {
            writeln!(
                f,
                "  each step is {} sub-steps of dt / {}",
                self.substeps, self.substeps
            )?;
        }
        Ok(())
    }

    /// The implicit solve, entry `number` of the list, and its kernels.
    fn solve_lines(&self, f: &mut fmt::Formatter<'_>, number: usize) -> fmt::Result {
        let groups = self.workgroups();
        writeln!(
            f,
            "  {:>3}. solve_implicit: conjugate gradients, up to {} iterations to |r| <= {:e} |b|:",
            number, self.solver.cg_max_iterations, self.solver.cg_tolerance
        )?;
        let kernels = Pass::solve_kernels(self.solver.cg_max_iterations, self.particle_count);
        if kernels.contains(&Pass::CgSolveSmall) {
            for k in kernels {
                kernel_line(f, groups, "-".into(), k)?;
            }
            return Ok(());
        }
        for k in [Pass::ImplicitRhs, Pass::CgStart, Pass::CgDirection] {
            kernel_line(f, groups, "-".into(), k)?;
        }
        writeln!(f, "       then each iteration:")?;
        for k in [
            Pass::CgApply,
            Pass::CgAlpha,
            Pass::CgUpdate,
            Pass::CgBeta,
            Pass::CgDirection,
        ] {
            kernel_line(f, groups, "*".into(), k)?;
        }
        kernel_line(f, groups, "-".into(), Pass::CgFinish)
    }
}

/// One kernel: its mark `i`, entry point, workgroups, bindings and traffic.
fn kernel_line(f: &mut fmt::Formatter<'_>, (x, y): (u32, u32), i: String, p: Pass) -> fmt::Result {
    let names: Vec<&str> = p.buffers().iter().map(|b| b.name()).collect();
    let (gx, gy) = if p.single_workgroup() { (1, 1) } else { (x, y) };
    let t = p.traffic();
    let traffic = if p == Pass::SolveImplicit {
        String::new()
    } else {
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
    writeln!(
        f,
        "  {:>4} {:<32} workgroups {}x{}  binds {}{}",
        i,
        p.entry_point(),
        gx,
        gy,
        names.join(", "),
        traffic
    )
}
