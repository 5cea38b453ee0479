//! `kind = "wcsph"` against closed forms and water: the Tait equation of state and the
//! kernels' gradients, a hydrostatic tank (pressure rho0 g (H - y), density at rest, no
//! particle through a wall), the Martin and Moyce dam break (on both engines), mass and
//! energy, and the CPU and GPU passes term by term.

mod common;

use glam::Vec3;
use motes::engine::cpu::CpuEngine;
use motes::engine::gpu::GpuEngine;
use motes::layout::fluid::{kernel_grad, tait_density, tait_pressure};
use motes::layout::{InteractionParams, Particle};
use motes::plan::{lower, Buffer, Kernels, Pass, Terms};
use motes::scene::{Integrator, Interaction, SphKernel, Wcsph};
use motes::study::fluid::{energy, fronts, DamBreak, Tank, MARTIN_MOYCE};
use motes::{Engine, Scene};

use common::gpu_context;

/// The constants of a wcsph scene of range `range` with these kernel and sound speed.
fn params(range: f32, kernel: SphKernel, c0: f32) -> InteractionParams {
    let scene = Scene::builder()
        .dt(1e-4)
        .particle(motes::scene::ParticleInit::new(Vec3::ZERO, 1.0))
        .interaction(Interaction::wcsph(
            range,
            Wcsph {
                kernel,
                ..Wcsph::water(c0)
            },
        ))
        .build()
        .unwrap();
    lower(&scene).interaction.unwrap()
}

/// p = B ((rho / rho0)^7 - 1) with B = rho0 c0^2 / 7, and the density of a pressure inverts
/// it to within a few units of f32 rounding over the densities a flow meets.
#[test]
fn tait_equation_of_state_and_its_inverse() {
    let ip = params(0.03, SphKernel::WendlandC2, 20.0);
    let b = 1000.0 * 20.0f64 * 20.0 / 7.0;
    assert!(
        (ip.tait_b as f64 - b).abs() <= b * 1e-7,
        "B = {}",
        ip.tait_b
    );
    assert_eq!(tait_pressure(&ip, 1000.0), 0.0);
    for k in 0..=60 {
        let rho = 950.0 + k as f32 * 2.5;
        let p = tait_pressure(&ip, rho);
        let exact = b * ((rho as f64 / 1000.0).powi(7) - 1.0);
        // The power by six multiplications, each rounded: within 8 units of B's scale.
        assert!(
            (p as f64 - exact).abs() <= 8.0 * f32::EPSILON as f64 * b * 1.3,
            "p({rho}) = {p}, exact {exact}"
        );
        let back = tait_density(&ip, p);
        assert!(
            ((back - rho) / rho).abs() <= 4.0 * f32::EPSILON,
            "rho({p}) = {back}, wanted {rho}"
        );
    }
}

/// Each kernel's gradient is its W's derivative (central differences of the closed form in
/// f64), and each W integrates to one over its support.
#[test]
fn kernel_gradients_are_the_derivatives_of_normalised_kernels() {
    use std::f64::consts::PI;
    let r = 0.03f64;
    let hs = r / 2.0;
    type Kernel = Box<dyn Fn(f64) -> f64>;
    let kernels: [(SphKernel, Kernel); 3] = [
        (
            SphKernel::WendlandC2,
            Box::new(move |d: f64| {
                let q = d / hs;
                21.0 / (16.0 * PI * hs.powi(3)) * (1.0 - q / 2.0).powi(4) * (2.0 * q + 1.0)
            }),
        ),
        (
            SphKernel::Spiky,
            Box::new(move |d: f64| 15.0 / (PI * r.powi(6)) * (r - d).powi(3)),
        ),
        (
            SphKernel::Poly6,
            Box::new(move |d: f64| 315.0 / (64.0 * PI * r.powi(9)) * (r * r - d * d).powi(3)),
        ),
    ];
    for (kernel, w) in kernels {
        // The integral of W over the ball of radius r, by the midpoint rule in d.
        let n = 20000;
        let integral: f64 = (0..n)
            .map(|k| {
                let d = (k as f64 + 0.5) * r / n as f64;
                4.0 * PI * d * d * w(d) * r / n as f64
            })
            .sum();
        assert!(
            (integral - 1.0).abs() < 1e-6,
            "{kernel:?}: integral {integral}"
        );
        let ip = params(r as f32, kernel, 20.0);
        for k in 1..30 {
            let d = r * k as f64 / 30.0;
            let e = 1e-7 * r;
            let slope = (w(d + e) - w(d - e)) / (2.0 * e);
            let g = kernel_grad(&ip, (d * d) as f32, d as f32) as f64 * d;
            assert!(
                (g - slope).abs() <= 1e-5 * slope.abs().max(1e-3 * w(0.0) / r),
                "{kernel:?} at d = {d}: grad {g}, dW/dd {slope}"
            );
        }
    }
}

/// The tank of `tests`: 0.1 m of water on a 5 mm lattice, 4 x 4 columns.
fn tank() -> Tank {
    Tank {
        depth: 0.1,
        width: 0.02,
        spacing: 0.005,
        support: 3.0,
        integrator: Integrator::SymplecticEuler,
    }
}

/// A tank settled for `seconds`: every layer's mean pressure within 3 % of rho0 g (H - y)
/// below the top two spacings (H the surface, half a spacing above the highest particle),
/// every density within 1 % of rest, no particle through a wall.
fn assert_hydrostatic(what: &str, particles: &[Particle], density: &[[f32; 2]], t: &Tank) {
    let s = t.spacing;
    let top = particles
        .iter()
        .map(|p| p.position[1])
        .fold(f32::MIN, f32::max);
    let surface = top + 0.5 * s;
    let layers = (t.depth / s).round() as usize;
    let mut sums = vec![(0.0f64, 0.0f64, 0u32); layers + 2];
    for (p, d) in particles.iter().zip(density) {
        for (k, x) in p.position.iter().enumerate() {
            let limit = if k == 1 { f32::MAX } else { t.width };
            assert!(
                *x >= 0.0 && *x <= limit,
                "{what}: a particle through a wall at {:?}",
                p.position
            );
        }
        assert!(
            (d[0] / 1000.0 - 1.0).abs() <= 0.01,
            "{what}: density {} at {:?}",
            d[0],
            p.position
        );
        let layer = (p.position[1] / s).floor().max(0.0) as usize;
        let e = &mut sums[layer.min(layers + 1)];
        e.0 += d[1] as f64;
        e.1 += p.position[1] as f64;
        e.2 += 1;
    }
    let mut checked = 0;
    for (layer, (p, y, n)) in sums.iter().enumerate() {
        if *n == 0 {
            continue;
        }
        let (p, y) = (p / *n as f64, y / *n as f64);
        if y > (surface - 2.0 * s) as f64 {
            continue;
        }
        let exact = 1000.0 * 9.81 * (surface as f64 - y);
        assert!(
            (p - exact).abs() <= 0.03 * exact,
            "{what}: layer {layer} at y = {y:.4}: mean pressure {p:.2} Pa, rho0 g (H - y) = {exact:.2}"
        );
        checked += 1;
    }
    assert!(checked >= layers - 3, "{what}: {checked} layers checked");
}

#[test]
fn hydrostatic_tank_holds_rho_g_depth_cpu() {
    let t = tank();
    let scene = t.scene(0.15).unwrap();
    let mut e = CpuEngine::with_kernels(&lower(&scene), Kernels::Fused);
    e.step(scene.steps).unwrap();
    let d = e.fluid().unwrap().unwrap();
    assert_hydrostatic("cpu", &e.particles().unwrap(), &d, &t);
}

#[test]
fn hydrostatic_tank_holds_rho_g_depth_gpu() {
    let Some(ctx) = gpu_context() else { return };
    let t = tank();
    // A third of the CPU's run: lavapipe takes about 0.1 s a step of this tank.
    let scene = t.scene(0.05).unwrap();
    let mut e = GpuEngine::with_kernels(&ctx, &lower(&scene), Kernels::Fused).unwrap();
    e.step(scene.steps).unwrap();
    let d = e.fluid().unwrap().unwrap();
    assert_hydrostatic(&e.backend(), &e.particles().unwrap(), &d, &t);
}

/// The dam break of the tests: 10 particles across a = 0.1 m (800 particles), to T = 3.33.
fn dam() -> DamBreak {
    DamBreak::new(10)
}

/// The front against Martin and Moyce and against Ritter's dam-break solution: never more
/// than 0.15 behind the experiment (no more friction than the tank had), never ahead of
/// Ritter's ideal front Z = 1 + 2 T (the shallow-water wave no real fluid outruns).
fn assert_front(what: &str, fronts: &[f32]) {
    for ((t, z), f) in MARTIN_MOYCE.iter().zip(fronts) {
        assert!(
            *f >= z - 0.15 && *f <= 1.0 + 2.0 * t,
            "{what}: at T = {t} the front is at Z = {f:.3}, experiment {z}, Ritter {:.2}",
            1.0 + 2.0 * t
        );
    }
}

/// The dam break on the CPU: the front between the experiment and Ritter's bound; mass
/// exact; the total energy never above its start by more than the f32 rounding of the
/// states it is summed from.
#[test]
fn dam_break_front_mass_and_energy_cpu() {
    let d = dam();
    let scene = d.scene(3.4).unwrap();
    let setup = lower(&scene);
    let ip = setup.interaction.unwrap();
    let mut e = CpuEngine::with_kernels(&setup, Kernels::Fused);
    let start = energy(&ip, setup.params.gravity, &setup.particles, &setup.density);
    let mass: f64 = setup.particles.iter().map(|p| p.mass as f64).sum();
    let (f, _) = fronts(&mut e, &d, &MARTIN_MOYCE, &[]).unwrap();
    assert_front("cpu", &f);
    let ps = e.particles().unwrap();
    let end = energy(&ip, setup.params.gravity, &ps, &e.fluid().unwrap().unwrap());
    assert_eq!(ps.iter().map(|p| p.mass as f64).sum::<f64>(), mass);
    // The rounding of the energy's own inputs: each particle's height and speed in f32.
    let rounding = mass * 9.81 * 0.2 * f32::EPSILON as f64 * ps.len() as f64;
    assert!(
        end <= start + rounding,
        "energy rose from {start} J to {end} J"
    );
    // And fell: the viscosity and the no-slip floor dissipate.
    assert!(end < start, "energy {start} J to {end} J");
}

/// The dam break's first three table times on the GPU (the whole run takes lavapipe 2.5
/// minutes; `cargo run --release --example validation -- --engine gpu` runs it): the front
/// between the bounds, and within a hundredth of the CPU's (the engines sum in one order).
#[test]
fn dam_break_front_gpu() {
    let Some(ctx) = gpu_context() else { return };
    let d = dam();
    let scene = d.scene(1.2).unwrap();
    let setup = lower(&scene);
    let mut e = GpuEngine::with_kernels(&ctx, &setup, Kernels::Fused).unwrap();
    let mut c = CpuEngine::with_kernels(&setup, Kernels::Fused);
    let (f, _) = fronts(&mut e, &d, &MARTIN_MOYCE[..3], &[]).unwrap();
    let (cf, _) = fronts(&mut c, &d, &MARTIN_MOYCE[..3], &[]).unwrap();
    assert_front(&e.backend(), &f);
    for (g, c) in f.iter().zip(&cf) {
        assert!((g - c).abs() <= 0.01, "{}: front {g}, cpu {c}", e.backend());
    }
}

/// A wcsph scene's particles in a box with two walls and a floor (a crease and a corner),
/// moving, with densities off rest: the state the pass tests start from.
fn stirred() -> Scene {
    let s = 0.01;
    let mut b = Scene::builder()
        .dt(1e-4)
        .gravity(Vec3::new(0.0, -9.81, 0.0))
        .interaction(Interaction::wcsph(0.03, Wcsph::water(20.0)))
        .plane(motes::scene::Plane::new(Vec3::ZERO, Vec3::Y).with_friction(0.5))
        .plane(motes::scene::Plane::new(Vec3::ZERO, Vec3::X))
        .plane(motes::scene::Plane::new(
            Vec3::ZERO,
            Vec3::new(0.0, 0.6, 0.8),
        ));
    let mut k = 0u32;
    for j in 0..6 {
        for i in 0..6 {
            for l in 0..4 {
                k = k.wrapping_mul(1103515245).wrapping_add(12345);
                let jitter = (k >> 16) as f32 / 65536.0 - 0.5;
                let x = Vec3::new(i as f32 + 0.5, j as f32 + 0.5, l as f32 + 3.0) * s;
                let mut p =
                    motes::scene::ParticleInit::new(x + Vec3::splat(0.2 * s * jitter), 1e-3);
                p.velocity = Vec3::new(jitter, -0.5 * jitter, 0.3 * jitter);
                b = b.particle(p);
            }
        }
    }
    b.build().unwrap()
}

/// wcsph_rate, the pair force and the walls' force, CPU against GPU pass by pass, each within
/// the rounding of its sum: (terms + 16) units of f32 roundoff of the sum of its terms'
/// magnitudes (a recursive sum of n terms, each a few roundings).
#[test]
fn parity_wcsph_passes() {
    let Some(ctx) = gpu_context() else { return };
    let scene = stirred();
    let setup = lower(&scene);
    let ip = setup.interaction.unwrap();
    let mut cpu = CpuEngine::new(&setup);
    let mut gpu = GpuEngine::with_kernels(&ctx, &setup, Kernels::PerPass).unwrap();
    // Densities off rest, the same on both.
    let density: Vec<[f32; 2]> = setup
        .density
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let rho = d[0] * (1.0 + 0.002 * ((i % 7) as f32 - 3.0));
            [rho, tait_pressure(&ip, rho)]
        })
        .collect();
    for pass in [Pass::BuildGrid, Pass::ClearForces] {
        cpu.run_pass(pass).unwrap();
        gpu.run_pass(pass).unwrap();
    }
    gpu.write(Buffer::Density, &density).unwrap();
    cpu.set_density(&density);
    let n = setup.particles.len();
    let (scale, count) = term_magnitudes(&cpu, &setup, &density);
    for pass in [
        Pass::WcsphRate,
        Pass::Term(Terms::INTERACTION),
        Pass::Term(Terms::WALLS),
    ] {
        cpu.run_pass(pass).unwrap();
        gpu.run_pass(pass).unwrap();
    }
    let g: Vec<f32> = gpu.read(Buffer::DensityRate).unwrap();
    let c = cpu.density_rate();
    let mut near_walls = 0;
    for i in 0..n {
        let allowed = (count[i] as f32 + 16.0) * f32::EPSILON * scale[i].0;
        assert!(
            (g[i] - c[i]).abs() <= allowed,
            "rate of {i}: cpu {} gpu {} (allowed {allowed})",
            c[i],
            g[i]
        );
        near_walls += usize::from(scale[i].2);
    }
    assert!(near_walls > n / 4, "{near_walls} of {n} near a wall");
    let gf: Vec<[f32; 4]> = gpu.read(Buffer::Forces).unwrap();
    for (i, (c, g)) in cpu.forces().iter().zip(&gf).enumerate() {
        let allowed = (count[i] as f32 + 16.0) * f32::EPSILON * scale[i].1;
        for k in 0..3 {
            assert!(
                (g[k] - c[k]).abs() <= allowed,
                "force of {i}[{k}]: cpu {} gpu {} (allowed {allowed})",
                c[k],
                g[k]
            );
        }
    }
}

/// Each particle's sums of |rate term| and |force term| over the terms it sums (its
/// neighbours, their images and its own), how many, and whether a wall is among them.
fn term_magnitudes(
    cpu: &CpuEngine,
    setup: &motes::plan::Setup,
    density: &[[f32; 2]],
) -> (Vec<(f32, f32, bool)>, Vec<u32>) {
    use motes::engine::cpu::terms::fluid::{pair_force, rate_term, Sums};
    let ip = setup.interaction.unwrap();
    let sums = Sums::new(
        &ip,
        &setup.params,
        &setup.planes,
        cpu.grid(),
        cpu.state(),
        density,
    );
    let mut scales = Vec::new();
    let mut counts = Vec::new();
    for i in 0..setup.particles.len() {
        let (mut r, mut f, mut n) = (0.0f32, 0.0f32, 0u32);
        sums.visit(i, true, |me, b| {
            r += rate_term(&ip, sums.gravity, me, b).abs();
            f += pair_force(&ip, me, b).abs_sum();
            n += 1;
        });
        let mut images = 0;
        sums.visit(i, false, |_, _| images += 1);
        scales.push((r, f, images > 0));
        counts.push(n);
    }
    (scales, counts)
}

/// Scene-file errors of wcsph name the key, the value and what is allowed.
#[test]
fn wcsph_scene_errors_name_the_key() {
    let base = |extra: &str, integrator: &str| {
        format!(
            "[simulation]\ndt = 0.0001\nintegrator = \"{integrator}\"\n[interaction]\nkind = \"wcsph\"\nrange = 0.03\n{extra}\n[[particles]]\npositions = [[0.0, 0.0, 0.0]]\nmass = 0.001\n"
        )
    };
    for (extra, integrator, key, says) in [
        (
            "",
            "symplectic_euler",
            "interaction.sound_speed",
            "is required",
        ),
        (
            "sound_speed = -3.0",
            "symplectic_euler",
            "interaction.sound_speed",
            "-3",
        ),
        (
            "sound_speed = 20.0\nkernel = \"cubic\"",
            "verlet",
            "interaction.kernel",
            "wendland_c2",
        ),
        (
            "sound_speed = 20.0\ndensity_diffusion = 2.0",
            "verlet",
            "interaction.density_diffusion",
            "[0, 1]",
        ),
        (
            "sound_speed = 20.0\nstiffness = 3.0",
            "verlet",
            "interaction.stiffness",
            "sound_speed",
        ),
        (
            "sound_speed = 20.0",
            "rk45",
            "simulation.integrator",
            "wcsph",
        ),
    ] {
        let err = motes::scene::file::parse(&base(extra, integrator), "test.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(key) && err.contains(says),
            "{extra} / {integrator}: {err}"
        );
    }
}

/// Whole steps in lockstep, CPU against GPU, under every integrator wcsph runs with (the GPU
/// takes the CPU's particles and densities before each step): within the parity policy, and
/// bit-identical where the adapter's lockstep is.
#[test]
fn wcsph_lockstep_under_every_integrator() {
    use motes::study::parity::{self, POLICY};
    let Some(ctx) = gpu_context() else { return };
    for integrator in motes::Integrator::ALL {
        if integrator == Integrator::Rk45 {
            continue;
        }
        let mut scene = stirred();
        scene.integrator = integrator;
        let setup = lower(&scene);
        let mut cpu = CpuEngine::new(&setup);
        let report = parity::lockstep(
            &ctx,
            &setup,
            0,
            &mut cpu,
            10,
            POLICY,
            Kernels::Fused,
            |_, _| {},
        )
        .unwrap();
        assert!(report.passed(), "{}: {report}", integrator.name());
        if common::expected(&ctx.info).lockstep_identical(integrator) {
            assert_eq!(
                report.identical,
                report.compared,
                "{}: not bit-identical on {}: {report}",
                integrator.name(),
                ctx.describe()
            );
        }
    }
}
