//! The stability advisor against reality: for the spring scenes of `examples/stability/` (a
//! damped pair, a chain with mass ratio 1e3, the 12 x 12 jelly, a cloth), the blow-up time step
//! found by bisection (`study::stability::blow_up_dt`, runs of 2000 steps) is never below the
//! advisor's limit, and for symplectic Euler and RK4 it is within 2x of it. docs/numerics.md's stability
//! table is `motes check examples/stability/<scene>.toml --blow-up 2000`.

use motes::scene::file::load;
use motes::scene::stability::{advise, Limit};
use motes::study::stability::{blow_up_dt, blows_up};
use motes::{Integrator, Scene};

fn scene(name: &str) -> Scene {
    let path = format!(
        "{}/examples/stability/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    load(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

const STEPS: u64 = 2000;

fn check(name: &str) {
    let s = scene(name);
    let advice = advise(&s);
    for integrator in [
        Integrator::Euler,
        Integrator::SymplecticEuler,
        Integrator::Midpoint,
        Integrator::Rk4,
    ] {
        let limit = advice.limit(integrator);
        let Limit::Dt(h) = limit else {
            // "Never" is only allowed where the method has no stable step on an undamped
            // oscillation; those are flagged conservatively.
            assert!(
                matches!(integrator, Integrator::Euler | Integrator::Midpoint)
                    && limit == Limit::Never,
                "{name} {}: {limit:?}",
                integrator.name()
            );
            continue;
        };
        // At the advisor's dt the run does not blow up.
        assert!(
            !blows_up(&s, integrator, h, STEPS),
            "{name} {}: the advisor's dt {h:e} blows up",
            integrator.name()
        );
        let measured = blow_up_dt(&s, integrator, STEPS)
            .unwrap_or_else(|| panic!("{name} {}: no blow-up found", integrator.name()));
        eprintln!(
            "{name} {}: advisor {h:.4e}, blows up at {:.4e} (x{:.2})",
            integrator.name(),
            measured.unstable,
            measured.unstable / h
        );
        assert!(
            h <= measured.unstable,
            "{name} {}: advisor {h:e} above the blow-up {:e}",
            integrator.name(),
            measured.unstable
        );
        if matches!(integrator, Integrator::SymplecticEuler | Integrator::Rk4) {
            assert!(
                measured.stable <= 2.0 * h,
                "{name} {}: the advisor's {h:e} is more than 2x below the real limit {:e}",
                integrator.name(),
                measured.stable
            );
        }
    }
}

#[test]
fn damped_pair() {
    check("pair");
}

#[test]
fn chain_with_mass_ratio_1e3() {
    check("chain");
}

#[test]
fn jelly() {
    check("jelly");
}

#[test]
fn cloth() {
    check("cloth");
}

/// The advisor's bound for the jelly is the issue's: Omega^2 = 2 w sum k_s = 2 (4 x 400 +
/// 4 x 200), 69.3 rad/s, and the 3 x 3 block bound it steps by is tighter: w (lambda_max of
/// the particle's block, 1200, plus the off-diagonal sum 2400) = 3600, 60 rad/s.
#[test]
fn jelly_bounds() {
    let advice = advise(&scene("jelly"));
    let s = advice.stiffest.expect("springs");
    assert!((s.omega - 4800f64.sqrt()).abs() < 1e-9, "{}", s.omega);
    // The block's eigenvalues are repeated here (the lattice is symmetric), where the
    // trigonometric closed form loses half the digits: sqrt(f64 epsilon) relative, 1.5e-8.
    assert!(
        (s.omega_block - 60.0).abs() < 60.0 * 1e-7,
        "{}",
        s.omega_block
    );
}

/// Implicit Euler takes springs and drag implicitly but attractors through its right-hand
/// side: on the lecture's skip rule alone (min_distance 1e-3, G M = 1) its limit is symplectic
/// Euler's 2 / omega_a, omega_a = sqrt(G M / r^3), and the warning does not offer
/// `implicit_euler` as the fix; on the stiff curtain (springs only) it is unconditional.
#[test]
fn implicit_euler_takes_attractors_explicitly() {
    use motes::scene::stability::Limit;
    use motes::Integrator;
    let hard = |name: &str| {
        motes::scene::file::load(std::path::Path::new(&format!(
            "{}/examples/hard/{name}",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap()
    };
    let mut skip = hard("through_the_centre_skip.toml");
    let advice = advise(&skip);
    let a = &skip.attractors[0];
    let r = (a.min_distance.max(a.softening)) as f64;
    let omega = ((a.g_const * a.mass) as f64 / r.powi(3)).sqrt();
    match advice.limit(Integrator::ImplicitEuler) {
        Limit::Dt(h) => assert!(
            (h - 2.0 / omega).abs() <= 1e-12 * h,
            "{h} vs {}",
            2.0 / omega
        ),
        other => panic!("implicit Euler with an attractor: {other:?}"),
    }
    let warning = advice.warning(&skip, 1).expect("flagged");
    assert!(!warning.contains("implicit_euler"), "{warning}");
    skip.integrator = Integrator::ImplicitEuler;
    assert!(
        advise(&skip).warning(&skip, 1).is_some(),
        "flagged under implicit Euler too"
    );
    let cloth = hard("stiff_cloth.toml");
    assert_eq!(
        advise(&cloth).limit(Integrator::ImplicitEuler),
        Limit::Unconditional
    );
}
