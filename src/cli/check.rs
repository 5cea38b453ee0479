//! `motes check`: validate a scene and print what it contains.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;

use super::{emit, load};

pub fn check(path: &Path, blow_up: Option<u64>) -> Result<()> {
    let mut o = String::new();
    let scene = load(path)?;
    let pinned = scene.particles.iter().filter(|p| p.pinned).count();
    writeln!(o, "{}: ok", path.display())?;
    writeln!(
        o,
        "  simulation: dt = {} s, steps = {}, integrator = {}, seed = {}",
        scene.dt,
        scene.steps,
        scene.integrator.name(),
        scene.seed
    )?;
    if !scene.planes.is_empty() {
        writeln!(o, "  contact: {}", scene.contact.name())?;
    }
    if scene.integrator.adaptive() {
        writeln!(
            o,
            "  tolerance: rtol = {:e}, atol = {:e} (dt is the first step and the output interval)",
            scene.tolerance.rtol, scene.tolerance.atol
        )?;
    }
    for note in scene.notes() {
        writeln!(o, "  {note}")?;
    }
    writeln!(
        o,
        "  particles: {} ({} pinned)",
        scene.particle_count(),
        pinned
    )?;
    writeln!(o, "  springs: {}", scene.springs.len())?;
    let mut forces = Vec::new();
    if let Some(g) = scene.gravity {
        forces.push(format!("gravity g = {:?}", g.to_array()));
    }
    for a in &scene.attractors {
        forces.push(format!(
            "attractor at {:?} (G M = {})",
            a.center.to_array(),
            a.g_const * a.mass
        ));
    }
    if let Some(d) = scene.drag {
        forces.push(format!(
            "drag kd = {}, wind = {:?}",
            d.kd,
            d.wind.to_array()
        ));
    }
    if !scene.springs.is_empty() {
        forces.push(format!("{} damped springs", scene.springs.len()));
    }
    writeln!(
        o,
        "  forces: {}",
        if forces.is_empty() {
            "none".to_string()
        } else {
            forces.join("; ")
        }
    )?;
    for inert in scene.inert_sections() {
        writeln!(o, "  no effect: {inert}; its pass is left out of the plan")?;
    }
    if scene.planes.is_empty() {
        writeln!(o, "  colliders: none")?;
    }
    for (k, p) in scene.planes.iter().enumerate() {
        writeln!(
            o,
            "  plane {k}: point {:?}, normal {:?}, restitution {}, friction {}",
            p.point.to_array(),
            p.normal.to_array(),
            p.restitution,
            p.friction
        )?;
    }
    let plan = motes::plan::lower(&scene).plan;
    writeln!(o, "  passes per step: {}", plan.passes.len())?;
    let advice = motes::scene::stability::advise(&scene);
    o.push_str(&advice.report(&scene, plan.substeps, &plan.multigrid));
    if let Some(steps) = blow_up {
        writeln!(
            o,
            "  measured blow-up dt ({steps} steps, CPU engine, bisection to 1%):"
        )?;
        for integrator in motes::Integrator::ALL {
            if integrator == motes::Integrator::ImplicitEuler || integrator.adaptive() {
                continue;
            }
            let measured = motes::study::stability::blow_up_dt(&scene, integrator, steps);
            let text = match measured {
                Some(b) => format!(
                    "stable at {:.4e} s, blows up at {:.4e} s",
                    b.stable, b.unstable
                ),
                None => "no blow-up found within 2^20 of the start".to_string(),
            };
            let ratio = match (advice.limit(integrator), measured) {
                (motes::scene::stability::Limit::Dt(h), Some(b)) => {
                    format!(" (measured / advised = {:.2})", b.unstable / h)
                }
                _ => String::new(),
            };
            writeln!(
                o,
                "    {}: advisor {}; {text}{ratio}",
                integrator.name(),
                advice.limit(integrator)
            )?;
        }
    }
    emit(o)
}
