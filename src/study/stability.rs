//! The stability advisor's claims against reality: the blow-up time step of a scene,
//! measured on the CPU engine by bisection ([`blow_up_dt`]). The advisor itself, which needs
//! only the scene, is [`crate::scene::stability`].

use crate::scene::stability::{advise, Limit};
use crate::scene::{Integrator, Scene};

/// What [`blow_up_dt`] measured: the largest time step that survived and the smallest that
/// blew up, within 1% of each other.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlowUp {
    pub stable: f64,
    pub unstable: f64,
}

/// Whether `scene` run at `dt` under `integrator` for `steps` steps blows up: goes non-finite,
/// or carries a particle further from where it started than 100 times the scene's size (its
/// bounding box's diagonal, at least 1 m). Runs on the CPU engine (f32, fused kernels over
/// every core); the GPU engine takes the same steps (the parity tests).
pub fn blows_up(scene: &Scene, integrator: Integrator, dt: f64, steps: u64) -> bool {
    use crate::engine::cpu::CpuEngine;
    use crate::engine::Engine;
    use crate::plan::Kernels;
    let mut s = scene.clone();
    s.integrator = integrator;
    s.dt = dt as f32;
    s.substeps = crate::scene::Substeps::Fixed(1);
    let setup = crate::plan::lower(&s);
    let start = &setup.particles;
    let (lo, hi) = start.iter().fold(
        (glam::Vec3::splat(f32::MAX), glam::Vec3::splat(f32::MIN)),
        |(lo, hi), p| {
            let x = glam::Vec3::from_array(p.position);
            (lo.min(x), hi.max(x))
        },
    );
    let far = 100.0 * (hi - lo).length().max(1.0);
    let mut engine = CpuEngine::with_kernels(&setup, Kernels::Fused);
    let chunk = 100u64;
    let mut done = 0u64;
    while done < steps {
        let n = chunk.min(steps - done);
        if engine.step(n).is_err() {
            return true;
        }
        done += n;
        let state = engine.particles().expect("the CPU engine reads back");
        let escaped = state.iter().zip(start).any(|(p, p0)| {
            let d = glam::Vec3::from_array(p.position) - glam::Vec3::from_array(p0.position);
            let moved = d.length();
            moved.is_nan() || moved > far
        });
        if escaped {
            return true;
        }
    }
    false
}

/// The time step at which `scene` blows up under `integrator` within `steps` steps, by
/// bisection (in log dt, to 1%) from the advisor's limit (or the scene's dt); `None` when it
/// survived every dt up to 2^20 times the start, or blew up at every dt down to 2^-20 times it.
pub fn blow_up_dt(scene: &Scene, integrator: Integrator, steps: u64) -> Option<BlowUp> {
    let start = match advise(scene).limit(integrator) {
        Limit::Dt(h) => h,
        _ => scene.dt as f64,
    };
    let blows = |dt: f64| blows_up(scene, integrator, dt, steps);
    let (mut stable, mut unstable);
    if blows(start) {
        unstable = start;
        stable = start / 2.0;
        let mut tries = 0;
        while blows(stable) {
            unstable = stable;
            stable /= 2.0;
            tries += 1;
            if tries == 20 {
                return None;
            }
        }
    } else {
        stable = start;
        unstable = start * 2.0;
        let mut tries = 0;
        while !blows(unstable) {
            stable = unstable;
            unstable *= 2.0;
            tries += 1;
            if tries == 20 {
                return None;
            }
        }
    }
    while unstable / stable > 1.01 {
        let mid = (stable * unstable).sqrt();
        if blows(mid) {
            unstable = mid;
        } else {
            stable = mid;
        }
    }
    Some(BlowUp { stable, unstable })
}
