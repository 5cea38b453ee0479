//! The stability advisor: before stepping, from the scene alone, how stiff it is and the
//! largest time step each integrator can take. A property of the scene, so it lives here: the
//! plan reads it for `substeps = "auto"`. The measured blow-up time step that proves it
//! against reality needs an engine and is `study::stability`'s.
//!
//! **Rates.** Each free particle i (w = 1/m; pinned: w = 0, and ignored) gets an angular
//! frequency bound and a damping rate:
//!
//! * Omega_i^2 = 2 w_i sum over its springs of k_s max(1, |1 - d0/L|) (L the spring's initial
//!   length, so that a spring starting far from rest counts as stiffer), plus omega_a^2 of every
//!   attractor. By Gershgorin's theorem the largest eigenvalue of M^-1 K, the spring network's
//!   highest angular frequency squared, is at most the largest row sum: 2 w_i sum k_s for a
//!   particle's own row and its neighbours' (equal masses); so Omega = max_i Omega_i bounds the
//!   network's highest frequency (the 12 x 12 jelly of k = 400 structural and 200 shear with
//!   m = 1: 69.3 rad/s against an exact 48.4).
//! * The limits use a tighter bound, the block form of Gershgorin's theorem (Feingold and
//!   Varga): every eigenvalue lies within w_i (lambda_max(K_ii) + sum_j ||K_ij||) of 0 for some
//!   i, with K_ii = sum k_s [n n^T + |e| (I - n n^T)] the particle's 3 x 3 block (e = 1 - d0/L)
//!   and ||K_ij|| = k_s max(1, |e|): for the jelly 60 rad/s, where the scalar bound gives 69.3
//!   and the exact value is 48.4 ([`Stiffest::omega_block`]).
//! * C_i = w_i (2 sum of k_d at i + k_drag), the same bound for the damping matrix (printed);
//!   the limits use the range the damping of the fastest mode can take: c_high, the block
//!   bound w_i (lambda_max(sum k_d n n^T) + sum k_d + k_drag), and c_low, drag alone when a mode
//!   can move across a spring's axis (springs off their rest length or loaded by gravity or an
//!   attractor), else drag plus (k_d / k_s)_min Omega^2.
//! * An attractor acts like a spring of angular frequency sqrt(G M / r^3) at the closest
//!   distance it acts, r = max(min_distance, softening); with both 0 a particle passing the
//!   centre meets an unbounded force and is ejected, and no time step is safe.
//!
//! **Limits.** For the damped oscillator u'' + C u' + Omega^2 u = 0 (eigenvalues
//! -C/2 +- sqrt(C^2/4 - Omega^2)):
//!
//! * symplectic Euler: the one-step matrix has trace 2 - h C - h^2 Omega^2 and determinant
//!   1 - h C; it is stable while h^2 Omega^2 + 2 h C < 4, so
//!   h < (-C + sqrt(C^2 + 4 Omega^2)) / Omega^2 (2 / C without springs);
//! * explicit Euler, midpoint and RK4: stable while their amplification polynomial R (the
//!   Taylor polynomial of exp of degree 1, 2 and 4) has |R(h lambda)| <= 1 at both eigenvalues;
//!   the largest such h is found numerically. Undamped, RK4 gets h Omega < 2 sqrt 2 = 2.83,
//!   and explicit Euler and midpoint get nothing: |R(i y)| > 1 for every y > 0, so they are
//!   unstable on any undamped oscillation and stable only with enough damping (explicit Euler
//!   h < 2 zeta / omega for an under-damped spring);
//! * implicit Euler: unconditionally stable (its amplification 1 / (1 - h lambda) is below 1
//!   in the whole left half-plane) for the springs and drag it takes implicitly; attractors
//!   enter its right-hand side explicitly, and for them it is symplectic Euler (h omega_a < 2).
//!
//! The scene's limit for an integrator is the smallest over its particles, each taken at both
//! c_low and c_high (damping helps explicit Euler and midpoint and costs symplectic Euler).

use std::collections::HashMap;

use glam::DMat3;
use std::fmt;

use crate::scene::{Integrator, Scene};

/// The largest stable time step of one integrator for a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Limit {
    /// Stable for dt below this many seconds.
    Dt(f64),
    /// No dt is stable (an undamped oscillation under explicit Euler or midpoint).
    Never,
    /// Stable at every dt.
    Unconditional,
    /// Nothing in the scene limits dt (no springs, drag or attractors).
    None,
    /// An attractor without softening or minimum distance: a particle passing its centre is
    /// ejected at any dt.
    Unbounded,
}

impl Limit {
    /// Whether a step of `dt` seconds is within the limit.
    pub fn allows(self, dt: f64) -> bool {
        match self {
            Limit::Dt(h) => dt < h,
            Limit::Never | Limit::Unbounded => false,
            Limit::Unconditional | Limit::None => true,
        }
    }
}

impl fmt::Display for Limit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Limit::Dt(h) => write!(f, "{h:.3e} s"),
            Limit::Never => f.write_str("none (unstable on undamped oscillation)"),
            Limit::Unconditional => f.write_str("any (unconditionally stable)"),
            Limit::None => f.write_str("any (nothing stiff in the scene)"),
            Limit::Unbounded => f.write_str("none (an attractor's force is unbounded)"),
        }
    }
}

/// The stiffest particle: the one with the largest Omega_i.
#[derive(Clone, Debug, PartialEq)]
pub struct Stiffest {
    pub particle: u32,
    /// Omega_i = sqrt(2 w_i sum k_s), rad/s.
    pub omega: f64,
    /// The 3 x 3 block bound on the frequency, rad/s (at most `omega`); the limits use it.
    pub omega_block: f64,
    /// C_i, 1/s.
    pub damping: f64,
    /// The spring group of its stiffest spring (`particles[0].springs`, `springs[1]`), if the
    /// stiffness comes from springs.
    pub group: Option<String>,
}

/// One attractor's rate.
#[derive(Clone, Debug, PartialEq)]
pub struct AttractorRate {
    pub index: usize,
    /// sqrt(G M / r^3) at r = max(min_distance, softening); `None` when both are 0.
    pub omega: Option<f64>,
    pub r: f64,
}

/// What the advisor found for a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Advice {
    pub stiffest: Option<Stiffest>,
    /// max k_drag / m, 1/s.
    pub drag_rate: Option<f64>,
    pub attractors: Vec<AttractorRate>,
    /// The distinct rates (omega, c_high, c_low) of the free particles: the 3 x 3 block bound on
    /// the frequency, and bounds above and below on the damping of an oscillation at it.
    rates: Vec<(f64, f64, f64)>,
    /// `soft_sphere` contact: (omega, damping rate) of the stiffest contact mode, taken
    /// explicitly by every integrator ([`contact_rate`]).
    pub contact: Option<(f64, f64)>,
    /// `wcsph`: the acoustic and viscous steps ([`wcsph_steps`]), seconds; every integrator
    /// takes the pressure and the viscosity explicitly.
    pub fluid: Option<(f64, f64)>,
}

/// `wcsph`'s time-step limits (Monaghan 1992; Morris, Fox and Zhu 1997, as DualSPHysics
/// takes them): the acoustic CFL 0.2 h / c0 and the viscous 0.125 h^2 / nu, h = range / 2
/// the smoothing length. At 0.2 a sound wave crosses a fifth of a smoothing length a step;
/// the symplectic pairing of the density advance and the kick is stable to about 1.
pub fn wcsph_steps(range: f32, sound_speed: f32, nu: f32) -> (f64, f64) {
    let h = range as f64 / 2.0;
    let acoustic = 0.2 * h / sound_speed as f64;
    let viscous = if nu > 0.0 {
        0.125 * h * h / nu as f64
    } else {
        f64::INFINITY
    };
    (acoustic, viscous)
}

/// The smaller of [`wcsph_steps`], as the f32 a scene's dt is.
pub fn wcsph_dt(range: f32, sound_speed: f32, nu: f32) -> f32 {
    let (a, v) = wcsph_steps(range, sound_speed, nu);
    a.min(v) as f32
}

/// The contacts a soft sphere is assumed to have at once: the kissing number of equal spheres.
pub const MAX_CONTACTS: f64 = 12.0;

/// The stiffest contact mode of `[interaction] kind = "soft_sphere"`: a contact is a spring k
/// with a dashpot c between two particles, so with up to [`MAX_CONTACTS`] at once on the
/// lightest particle m the frequency is at most omega = sqrt(2 Z k / m) (the same Gershgorin
/// bound as the springs'), and that mode's damping rate is (c / k) omega^2.
pub fn contact_rate(scene: &Scene) -> Option<(f64, f64)> {
    let i = scene.interaction?;
    let crate::scene::InteractionLaw::SoftSphere { stiffness, damping } = i.law else {
        return None;
    };
    let m = scene
        .particles
        .iter()
        .filter(|p| !p.pinned)
        .map(|p| p.mass as f64)
        .fold(f64::INFINITY, f64::min);
    if !m.is_finite() {
        return None;
    }
    let omega = (2.0 * MAX_CONTACTS * stiffness as f64 / m).sqrt();
    Some((omega, damping as f64 / stiffness as f64 * omega * omega))
}

/// What the springs add at each particle, for the advisor's bounds.
struct SpringSums {
    /// Sum of k_s max(1, |e|) and of k_d over the particle's springs.
    ks_sum: Vec<f64>,
    kd_sum: Vec<f64>,
    /// 3 x 3 blocks: the sum at each particle of k_s [n n^T + |e| (I - n n^T)] (e = 1 - d0/L,
    /// the geometric stiffness of a spring off its rest length) and of k_d n n^T.
    k_block: Vec<DMat3>,
    d_block: Vec<DMat3>,
    /// Whether some oscillation is damped only by drag: a spring off its rest length (or one
    /// that gravity or an attractor will stretch) is stiff across its axis, and its k_d acts
    /// along the axis only.
    transverse: bool,
    /// The least k_d / k_s over the springs.
    ratio_min: f64,
    /// The stiffest spring at each particle (w k_s factor), for naming its group.
    strongest: Vec<Option<(f64, usize)>>,
}

fn spring_sums(scene: &Scene) -> SpringSums {
    let n = scene.particle_count();
    let loaded = !scene.springs.is_empty()
        && (scene.gravity.is_some_and(|g| g != glam::Vec3::ZERO) || !scene.attractors.is_empty());
    // A scene without springs gets empty sums (read as zero): a million free particles need
    // no 170 bytes each of zeros.
    let n = if scene.springs.is_empty() { 0 } else { n };
    let mut sums = SpringSums {
        ks_sum: vec![0f64; n],
        kd_sum: vec![0f64; n],
        k_block: vec![DMat3::ZERO; n],
        d_block: vec![DMat3::ZERO; n],
        transverse: loaded,
        ratio_min: f64::INFINITY,
        strongest: vec![None; n],
    };
    for (k, s) in scene.springs.iter().enumerate() {
        let (a, b) = (s.a as usize, s.b as usize);
        let d = (scene.particles[a].position - scene.particles[b].position).as_dvec3();
        let length = d.length();
        let e = if length > 0.0 {
            1.0 - s.rest_length as f64 / length
        } else {
            0.0
        };
        if e.abs() > 1e-6 || length == 0.0 {
            sums.transverse = true;
        }
        let factor = e.abs().max(1.0);
        let ks = s.ks as f64 * factor;
        // A zero-length spring has no direction: count it as stiff every way.
        let nn = if length > 0.0 {
            let u = d / length;
            DMat3::from_cols(u * u.x, u * u.y, u * u.z)
        } else {
            DMat3::IDENTITY
        };
        let kb = s.ks as f64 * (nn + e.abs() * (DMat3::IDENTITY - nn));
        let db = s.kd as f64 * nn;
        sums.ratio_min = sums.ratio_min.min(if s.ks > 0.0 {
            s.kd as f64 / s.ks as f64
        } else {
            f64::INFINITY
        });
        for i in [a, b] {
            sums.ks_sum[i] += ks;
            sums.kd_sum[i] += s.kd as f64;
            sums.k_block[i] += kb;
            sums.d_block[i] += db;
            if sums.strongest[i].is_none_or(|(best, _)| ks > best) {
                sums.strongest[i] = Some((ks, k));
            }
        }
    }
    sums
}

/// Each attractor's rate at its closest approach, sqrt(G M / r^3) with r its minimum
/// distance or softening (none when both are 0).
fn attractor_rates(scene: &Scene) -> Vec<AttractorRate> {
    scene
        .attractors
        .iter()
        .enumerate()
        .map(|(index, a)| {
            let r = (a.min_distance.max(a.softening)) as f64;
            let gm = a.g_const as f64 * a.mass as f64;
            AttractorRate {
                index,
                omega: (r > 0.0).then(|| (gm / (r * r * r)).sqrt()),
                r,
            }
        })
        .collect()
}

/// The implicit system's conditioning at step `h`, by Gershgorin: the largest over free
/// particles of 1 + sum over its springs of (2 h^2 k_s + 2 h k_d) / (m + h k_drag).
pub fn conditioning(scene: &Scene, h: f32) -> f64 {
    let h = h as f64;
    let kdrag = scene.drag.map_or(0.0, |d| d.kd as f64);
    let mut row = vec![0.0f64; scene.particles.len()];
    for s in &scene.springs {
        let k = 2.0 * h * h * s.ks as f64 + 2.0 * h * s.kd as f64;
        row[s.a as usize] += k;
        row[s.b as usize] += k;
    }
    scene
        .particles
        .iter()
        .zip(&row)
        .filter(|(p, _)| !p.pinned)
        .map(|(p, k)| 1.0 + k / (p.mass as f64 + h * kdrag))
        .fold(1.0f64, f64::max)
}

/// The f32 floor of `implicit_euler`'s relative CG residual at step `h`: eps32 sqrt(kappa),
/// with kappa bounded by Gershgorin on M^-1 A ([`conditioning`]), the largest over particles
/// of 1 + (2 h^2 sum k_s + 2 h sum k_d) / (m + h k_drag). Rounding the matrix-vector product
/// perturbs r by about eps |A| |dv|, i.e. eps kappa |b| in the worst direction, but CG's
/// recurrences stagnate near eps sqrt(kappa) |b| in practice (measured: 1.6e-5 to 3e-5 on
/// the stiff cloths, where eps sqrt(kappa) is 8e-5); below that a solve cannot be asked to
/// go, and it is the least a stopped-short solve is taken at.
pub fn solve_floor(scene: &Scene, h: f32) -> f32 {
    (f32::EPSILON as f64 * conditioning(scene, h).sqrt()) as f32
}

/// `cg_max_iterations` when the scene gives none: CG's iteration bound for the scene's
/// conditioning, sqrt(kappa) / 2 ln(2 / tol) (the Chebyshev bound on CG's error, kappa by
/// Gershgorin as in [`solve_floor`]), at least 32 and at most 1000. The GPU records every
/// iteration's dispatches of a step up front (those after convergence launch no workgroups
/// but still cost a dispatch), so a scene that converges in a few iterations should not carry
/// a thousand.
pub fn auto_cg_iterations(scene: &Scene) -> u32 {
    let floor = solve_floor(scene, scene.dt) as f64;
    let kappa = (floor / f32::EPSILON as f64).powi(2).max(1.0);
    let bound = kappa.sqrt() / 2.0 * (2.0 / scene.solver.cg_tolerance as f64).ln();
    bound.ceil().clamp(32.0, 1000.0) as u32
}

/// The advisor for `scene` (no stepping).
pub fn advise(scene: &Scene) -> Advice {
    let w: Vec<f64> = scene
        .particles
        .iter()
        .map(|p| if p.pinned { 0.0 } else { 1.0 / p.mass as f64 })
        .collect();
    let SpringSums {
        ks_sum,
        kd_sum,
        k_block,
        d_block,
        transverse,
        ratio_min,
        strongest,
    } = spring_sums(scene);
    let attractors = attractor_rates(scene);
    let attractor_omega2: f64 = attractors
        .iter()
        .map(|a| a.omega.map_or(0.0, |o| o * o))
        .sum();
    let kdrag = scene.drag.map_or(0.0, |d| d.kd as f64);
    let mut stiffest: Option<Stiffest> = None;
    let mut distinct: HashMap<(u64, u64, u64), ()> = HashMap::new();
    let mut drag_rate: Option<f64> = None;
    for (i, &w_i) in w.iter().enumerate() {
        if w_i == 0.0 {
            continue;
        }
        let (ks_i, kd_i) = (
            ks_sum.get(i).copied().unwrap_or(0.0),
            kd_sum.get(i).copied().unwrap_or(0.0),
        );
        let (kb_i, db_i) = (
            k_block.get(i).copied().unwrap_or(DMat3::ZERO),
            d_block.get(i).copied().unwrap_or(DMat3::ZERO),
        );
        let omega = (2.0 * w_i * ks_i + attractor_omega2).sqrt();
        let damping = w_i * (2.0 * kd_i + kdrag);
        // Block Gershgorin (Feingold and Varga): every eigenvalue of M^-1 K lies within
        // w_i (lambda_max(K_ii) + sum_j |K_ij|) of 0 for some i, and |K_ij| <= k_s max(1, |e|)
        // for the spring between i and j; likewise for the damping matrix.
        let omega_block = (w_i * (sym_max_eigenvalue(kb_i) + ks_i) + attractor_omega2).sqrt();
        let c_high = w_i * (sym_max_eigenvalue(db_i) + kd_i + kdrag);
        // The least damping an oscillation at omega_block can have: drag alone when some
        // oscillation crosses a spring's axis; else spring damping proportional to stiffness
        // (D >= (k_d / k_s)_min K) adds (k_d / k_s)_min omega^2.
        let c_low = w_i * kdrag
            + if transverse || ks_i == 0.0 || !ratio_min.is_finite() {
                0.0
            } else {
                ratio_min * (omega_block * omega_block - attractor_omega2)
            };
        let c_low = c_low.min(c_high);
        if kdrag > 0.0 {
            drag_rate = Some(drag_rate.unwrap_or(0.0).max(kdrag * w_i));
        }
        if omega > 0.0 && stiffest.as_ref().is_none_or(|s| omega > s.omega) {
            stiffest = Some(Stiffest {
                particle: i as u32,
                omega,
                omega_block,
                damping,
                group: strongest
                    .get(i)
                    .copied()
                    .flatten()
                    .map(|(_, k)| scene.spring_group_of(k).to_string()),
            });
        }
        // Distinct rates, rounded conservatively (omega and c_high up, c_low down) to 4
        // significant digits when there are many, so that the numeric limits stay cheap.
        let key = if distinct.len() < 4096 {
            (omega_block.to_bits(), c_high.to_bits(), c_low.to_bits())
        } else {
            (
                round_sig(omega_block, 4, true).to_bits(),
                round_sig(c_high, 4, true).to_bits(),
                round_sig(c_low, 4, false).to_bits(),
            )
        };
        distinct.insert(key, ());
    }
    let mut rates: Vec<(f64, f64, f64)> = distinct
        .into_keys()
        .map(|(o, c, l)| (f64::from_bits(o), f64::from_bits(c), f64::from_bits(l)))
        .collect();
    rates.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let contact = contact_rate(scene);
    if let Some((omega, c)) = contact {
        rates.push((omega, c, c));
    }
    let fluid = scene.interaction.and_then(|i| match i.law {
        crate::scene::InteractionLaw::Wcsph(w) => {
            Some(wcsph_steps(i.range, w.sound_speed, w.laminar_viscosity))
        }
        _ => None,
    });
    Advice {
        stiffest,
        drag_rate,
        attractors,
        rates,
        contact,
        fluid,
    }
}

fn round_sig(x: f64, digits: i32, up: bool) -> f64 {
    if x == 0.0 {
        return 0.0;
    }
    let scale = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    if up {
        (x * scale).ceil() / scale
    } else {
        (x * scale).floor() / scale
    }
}

/// |R(h lambda)|^2 - 1 as a polynomial in h, for R the degree-`p` Taylor polynomial of exp:
/// with a_k = lambda^k / k!, |R|^2 = sum_{j,k} a_j conj(a_k) h^(j+k), whose constant term is 1.
/// Returns the coefficients of h^1 .. h^(2p). Forming them separately avoids the cancellation
/// that evaluating |R|^2 - 1 directly suffers for small h (RK4's undamped margin, y^6 / 72,
/// is below f64's resolution of 1 for h omega < 0.003); a coefficient that cancels to within
/// rounding of its terms is taken as exactly 0.
fn growth_polynomial(p: u32, re: f64, im: f64) -> Vec<f64> {
    let mut a = vec![(1.0f64, 0.0f64)];
    for k in 1..=p as usize {
        let (pr, pi) = a[k - 1];
        a.push((
            (pr * re - pi * im) / k as f64,
            (pr * im + pi * re) / k as f64,
        ));
    }
    (1..=2 * p as usize)
        .map(|m| {
            let (mut sum, mut size) = (0.0f64, 0.0f64);
            for j in 0..=m.min(p as usize) {
                let k = m - j;
                if k > p as usize {
                    continue;
                }
                let term = a[j].0 * a[k].0 + a[j].1 * a[k].1;
                sum += term;
                size += term.abs();
            }
            if sum.abs() <= 1e-12 * size {
                0.0
            } else {
                sum
            }
        })
        .collect()
}

/// The largest h for which |R(h lambda)| <= 1 for every h' in (0, h], for the eigenvalues of
/// u'' + C u' + Omega^2 u = 0 and the degree-`p` Taylor polynomial; `None` if no h > 0 is.
fn explicit_limit(p: u32, omega: f64, c: f64) -> Option<f64> {
    let disc = c * c / 4.0 - omega * omega;
    let eigen: Vec<(f64, f64)> = if disc >= 0.0 {
        vec![(-c / 2.0 - disc.sqrt(), 0.0), (-c / 2.0 + disc.sqrt(), 0.0)]
    } else {
        vec![(-c / 2.0, (-disc).sqrt())]
    };
    let mut best = f64::INFINITY;
    for (re, im) in eigen {
        let size = (re * re + im * im).sqrt();
        if size == 0.0 {
            continue;
        }
        let coefficients = growth_polynomial(p, re, im);
        // Growth divided by h^m0, m0 the lowest non-zero power: its sign for small h is that
        // coefficient's.
        let Some(m0) = coefficients.iter().position(|c| *c != 0.0) else {
            continue;
        };
        if coefficients[m0] > 0.0 {
            return None;
        }
        let g = |h: f64| -> f64 {
            coefficients[m0..]
                .iter()
                .enumerate()
                .map(|(k, c)| c * h.powi(k as i32))
                .sum()
        };
        // March out in |h lambda| up to 10 (every explicit region lies within |z| < 4), 0.1%
        // at a time, to the first h where it grows; then bisect.
        let (mut lo, mut found) = (0.0, None);
        let mut z = 1e-6;
        while z < 10.0 {
            let h = z / size;
            if g(h) > 0.0 {
                found = Some(h);
                break;
            }
            lo = h;
            z *= 1.001;
        }
        let Some(mut hi) = found else {
            continue;
        };
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if g(mid) > 0.0 {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        best = best.min(lo);
    }
    Some(best)
}

fn rate_limit(integrator: Integrator, omega: f64, c: f64) -> Option<f64> {
    match integrator {
        // Verlet in (x, v at the half step) is symplectic Euler with the damping taken at the
        // half step: the same region (linear drag's implicit closing kick only widens it).
        Integrator::SymplecticEuler | Integrator::Verlet => Some(if omega > 0.0 {
            (-c + (c * c + 4.0 * omega * omega).sqrt()) / (omega * omega)
        } else if c > 0.0 {
            2.0 / c
        } else {
            f64::INFINITY
        }),
        Integrator::Euler => explicit_limit(1, omega, c),
        Integrator::Midpoint => explicit_limit(2, omega, c),
        Integrator::Rk4 => explicit_limit(4, omega, c),
        Integrator::ImplicitEuler => Some(f64::INFINITY),
        // Adaptive: its controller shrinks the step wherever the error estimate grows, which
        // it does long before an instability.
        Integrator::Rk45 => Some(f64::INFINITY),
    }
}

impl Advice {
    /// The largest stable dt of `integrator` for the scene.
    pub fn limit(&self, integrator: Integrator) -> Limit {
        if self.attractors.iter().any(|a| a.omega.is_none()) {
            return Limit::Unbounded;
        }
        if integrator == Integrator::ImplicitEuler {
            // Springs and drag are taken implicitly, but attractors enter through f0 alone:
            // for them the step is symplectic Euler's (v1 = v0 + h a(x0), x1 = x0 + h v1),
            // stable while h omega_a < 2.
            let omega2: f64 = self
                .attractors
                .iter()
                .map(|a| a.omega.map_or(0.0, |o| o * o))
                .sum();
            // So do the soft-sphere contacts.
            let contact = self
                .contact
                .and_then(|(o, c)| rate_limit(Integrator::SymplecticEuler, o, c))
                .unwrap_or(f64::INFINITY);
            let attract = if omega2 > 0.0 {
                2.0 / omega2.sqrt()
            } else {
                f64::INFINITY
            };
            let h = contact.min(attract).min(self.fluid_limit());
            return if h.is_finite() {
                Limit::Dt(h)
            } else {
                Limit::Unconditional
            };
        }
        let mut best = f64::INFINITY;
        // An oscillation at omega damped anywhere between c_low and c_high: the integrator
        // must be stable at both ends (damping shrinks explicit Euler's and midpoint's
        // growth, and symplectic Euler's margin).
        for &(omega, c_high, c_low) in &self.rates {
            for c in [c_low, c_high] {
                match rate_limit(integrator, omega, c) {
                    Some(h) => best = best.min(h),
                    None => return Limit::Never,
                }
            }
        }
        best = best.min(self.fluid_limit());
        if best.is_finite() {
            Limit::Dt(best)
        } else {
            Limit::None
        }
    }

    /// The smaller of `wcsph`'s acoustic and viscous steps (infinite without it).
    fn fluid_limit(&self) -> f64 {
        self.fluid.map_or(f64::INFINITY, |(a, v)| a.min(v))
    }

    /// The smallest number of sub-steps that makes the scene's dt stable for its integrator
    /// (1 when nothing can: an unbounded attractor, or an undamped oscillation under an
    /// integrator that no dt makes stable; the warning says so).
    pub fn auto_substeps(&self, scene: &Scene) -> u32 {
        match self.limit(scene.integrator) {
            Limit::Dt(h) => {
                let n = (scene.dt as f64 / h).floor() + 1.0;
                n.clamp(1.0, u32::MAX as f64) as u32
            }
            _ => 1,
        }
    }

    /// The warning for running `scene` with `substeps` sub-steps per step, if its integrator's
    /// bound is exceeded: one line naming the stiffest element and the fixes.
    pub fn warning(&self, scene: &Scene, substeps: u32) -> Option<String> {
        let h = scene.dt as f64 / substeps as f64;
        let limit = self.limit(scene.integrator);
        if limit.allows(h) {
            return None;
        }
        let step = if substeps > 1 {
            format!("a sub-step of {h:.3e} s (dt {} / {substeps})", scene.dt)
        } else {
            format!("dt = {} s", scene.dt)
        };
        let what = self.stiffest_text(h);
        // Implicit Euler is a fix only where it takes the stiffness (springs and drag, not
        // attractors).
        let implicit_helps = if scene.integrator != Integrator::ImplicitEuler
            && self.limit(Integrator::ImplicitEuler).allows(h)
        {
            "integrator = \"implicit_euler\", or "
        } else {
            ""
        };
        Some(match limit {
            Limit::Dt(limit) => {
                let n = (scene.dt as f64 / limit).floor() + 1.0;
                format!(
                    "{step} exceeds {}'s stable step {limit:.3e} s for this scene ({what}): use dt <= {limit:.3e}, {}substeps = {n} (or \"auto\")",
                    scene.integrator.name(),
                    implicit_helps
                )
            }
            Limit::Never => format!(
                "{} is unstable on this scene at any dt ({what}: an undamped oscillation); use integrator = \"symplectic_euler\", \"rk4\"{}, or more damping",
                scene.integrator.name(),
                if implicit_helps.is_empty() { "" } else { " or \"implicit_euler\"" }
            ),
            Limit::Unbounded => {
                let a = self.attractors.iter().find(|a| a.omega.is_none()).unwrap();
                let gm = scene.attractors[a.index].g_const as f64
                    * scene.attractors[a.index].mass as f64;
                let eps = (100.0 * gm * h * h).cbrt();
                format!(
                    "attractors[{}] has no softening and no min_distance: a particle passing its centre meets an unbounded force and will be ejected; set softening >= (100 G M dt^2)^(1/3) = {eps:.3e} m",
                    a.index
                )
            }
            Limit::Unconditional | Limit::None => unreachable!("allows every dt"),
        })
    }

    fn stiffest_text(&self, h: f64) -> String {
        match &self.stiffest {
            Some(s) => format!(
                "stiffest: particle {}{}, omega <= {:.4} rad/s, h omega = {:.3}",
                s.particle,
                s.group
                    .as_ref()
                    .map_or(String::new(), |g| format!(" of {g}")),
                s.omega,
                h * s.omega
            ),
            None => match (self.contact, self.drag_rate) {
                (Some((o, _)), _) => format!(
                    "soft-sphere contacts ([interaction]): omega <= {o:.4} rad/s with {MAX_CONTACTS} contacts on the lightest particle, h omega = {:.3}",
                    h * o
                ),
                (None, Some(r)) => {
                    format!("drag rate k_d / m = {r:.4} 1/s, h k_d / m = {:.3}", h * r)
                }
                (None, None) => match self.fluid {
                    Some((a, v)) => format!(
                        "wcsph's acoustic step 0.2 h / c0 = {a:.3e} s and viscous step 0.125 h^2 / nu = {v:.3e} s"
                    ),
                    None => "nothing stiff".into(),
                },
            },
        }
    }

    /// The advisor's report for `motes check`, for the plan's decisions: its `substeps`, and
    /// `multigrid`, the nodes of each coarse level of the preconditioner's hierarchy (empty
    /// where the solve keeps block Jacobi; `Plan::multigrid`).
    pub fn report(&self, scene: &Scene, substeps: u32, multigrid: &[u32]) -> String {
        let h = scene.dt as f64 / substeps as f64;
        let mut out = String::new();
        out.push_str(&format!(
            "  stability: dt = {} s{}, {}\n",
            scene.dt,
            if substeps > 1 {
                format!(" in {substeps} sub-steps of {h:.3e} s")
            } else {
                String::new()
            },
            scene.integrator.name()
        ));
        match &self.stiffest {
            Some(s) => out.push_str(&format!(
                "    stiffest: particle {}{}: omega <= {:.4} rad/s (h omega = {:.4}; 3 x 3 blocks: omega <= {:.4}, h omega = {:.4}), damping rate {:.4} 1/s\n",
                s.particle,
                s.group.as_ref().map_or(String::new(), |g| format!(" of {g}")),
                s.omega,
                h * s.omega,
                s.omega_block,
                h * s.omega_block,
                s.damping
            )),
            None => out.push_str("    stiffest: no springs or attractors\n"),
        }
        if let Some((o, c)) = self.contact {
            out.push_str(&format!(
                "    soft-sphere contacts: omega <= {o:.4} rad/s with {MAX_CONTACTS} contacts on the lightest particle (h omega = {:.4}), damping rate {c:.4} 1/s\n",
                h * o
            ));
        }
        if let (Some((acoustic, viscous)), Some(i)) = (self.fluid, scene.interaction) {
            if let crate::scene::InteractionLaw::Wcsph(w) = i.law {
                out.push_str(&format!(
                    "    fluid (wcsph): acoustic step 0.2 h / c0 = {acoustic:.3e} s (h = range / 2 = {} m, c0 = {} m/s), viscous step 0.125 h^2 / nu = {viscous:.3e} s; dt is {:.3} of the smaller\n",
                    i.range / 2.0,
                    w.sound_speed,
                    h / acoustic.min(viscous)
                ));
            }
        }
        if let Some(r) = self.drag_rate {
            out.push_str(&format!(
                "    drag: rate k_d / m <= {r:.4} 1/s (h k_d / m = {:.4})\n",
                h * r
            ));
        }
        for a in &self.attractors {
            match a.omega {
                Some(o) => out.push_str(&format!(
                    "    attractors[{}]: omega = sqrt(G M / r^3) = {o:.4} rad/s at r = {} m\n",
                    a.index, a.r
                )),
                None => out.push_str(&format!(
                    "    attractors[{}]: no softening or min_distance: a particle passing the centre will be ejected\n",
                    a.index
                )),
            }
        }
        if scene.integrator == Integrator::ImplicitEuler && !scene.springs.is_empty() {
            out.push_str(&implicit_solve_line(scene, h, multigrid));
        }
        out.push_str("    largest stable dt:");
        for integrator in Integrator::ALL {
            out.push_str(&format!(
                " {} {};",
                integrator.name(),
                self.limit(integrator)
            ));
        }
        out.pop();
        out.push('\n');
        match self.warning(scene, substeps) {
            Some(w) => out.push_str(&format!("    verdict: UNSTABLE: {w}\n")),
            None => out.push_str(&format!(
                "    verdict: stable ({} allows {})\n",
                scene.integrator.name(),
                self.limit(scene.integrator)
            )),
        }
        out
    }
}

/// Which of `implicit_euler`'s solvers holds the scene at sub-step `h`, and about how many
/// iterations it takes, from kappa, the Gershgorin bound on M^-1 A's condition
/// ([`solve_floor`] is eps sqrt(kappa)). CG with block Jacobi: at most
/// sqrt(kappa) / 2 ln(2 / tol) iterations from a cold start (the Chebyshev bound on CG's error; warm starts and the accept
/// bound stop it sooner); with multigrid (`plan::lower` decides it, from kappa 1e4 by default) tens
/// a solve, as measured on the hard cases, for the coarse levels take the slow modes that
/// make sqrt(kappa) large. Block descent: Gauss-Seidel's error falls about 1 - 1/kappa a sweep,
/// so it follows the motion only where kappa is small; above 1e3 its sweeps lag (measured on
/// the light cloth and W3, kappa ~ 4e5: the cloth barely falls).
fn implicit_solve_line(scene: &Scene, h: f64, multigrid: &[u32]) -> String {
    let floor = solve_floor(scene, h as f32) as f64;
    let kappa = (floor / f32::EPSILON as f64).powi(2).max(1.0);
    let tol = scene.solver.cg_tolerance as f64;
    let cg = (kappa.sqrt() / 2.0 * (2.0 / tol).ln()).ceil();
    let descent = if kappa > 1e3 {
        "block_descent lags the motion at this kappa (its error falls about 1/kappa a sweep): use cg, or substeps until kappa is below 1e3".to_string()
    } else {
        format!(
            "block_descent takes about {:.0} sweeps to cut its error 1e3-fold (kappa ln 1e3)",
            (kappa * 1e3f64.ln()).ceil()
        )
    };
    let preconditioner = if multigrid.is_empty() {
        format!(
            "cg (the default) with block Jacobi takes at most about {cg:.0} iterations to cg_tolerance {:e} from a cold start (sqrt(kappa)/2 ln(2/tol); warm starts fewer; cg_max_iterations = {})",
            scene.solver.cg_tolerance, scene.solver.cg_max_iterations
        )
    } else {
        let levels: Vec<String> = std::iter::once(scene.particle_count() as u32)
            .chain(multigrid.iter().copied())
            .map(|n| n.to_string())
            .collect();
        format!(
            "cg (the default) with multigrid over {} nodes takes tens of iterations a solve, nearly independent of kappa (measured at dt = 1/60: W3 42 and the light cloth 20 a solve on average, against block Jacobi's 258 and 45, whose bound here is {cg:.0} to cg_tolerance {:e} from a cold start; cg_max_iterations = {})",
            levels.join(" -> "),
            scene.solver.cg_tolerance,
            scene.solver.cg_max_iterations
        )
    };
    format!(
        "    implicit solve: kappa <= {kappa:.3e} (Gershgorin on M^-1 A); {preconditioner}, its f32 floor eps sqrt(kappa) = {floor:.2e}; {descent}\n"
    )
}

/// The largest eigenvalue of a symmetric 3 x 3 matrix (the trigonometric closed form).
fn sym_max_eigenvalue(m: DMat3) -> f64 {
    let (a, b, c) = (m.x_axis.x, m.y_axis.y, m.z_axis.z);
    let (d, e, f) = (m.y_axis.x, m.z_axis.y, m.z_axis.x);
    let p1 = d * d + e * e + f * f;
    if p1 == 0.0 {
        return a.max(b).max(c);
    }
    let q = (a + b + c) / 3.0;
    let p2 = (a - q).powi(2) + (b - q).powi(2) + (c - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let bm = (m - DMat3::from_diagonal(glam::DVec3::splat(q))) * (1.0 / p);
    let r = (bm.determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    q + 2.0 * p * phi.cos()
}
