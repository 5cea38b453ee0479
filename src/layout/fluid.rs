//! `wcsph`'s equation of state and its mirrored walls, as both engines compute them (the WGSL
//! twins are in `shaders/fluid/wcsph.wgsl`, in the same order of operations):
//!
//! - the Tait equation p = B ((rho / rho0)^7 - 1), B = rho0 c0^2 / 7, with the power taken by
//!   multiplications so the two engines round alike (no `pow`), and its inverse by three
//!   Newton steps from the linearised root, for the hydrostatic start the lowering computes;
//! - the planes near a particle (closer than the range, up to [`MAX_WALLS`] in plane order),
//!   and the images of a neighbour across them: each non-empty set of up to three of them,
//!   reflected in plane order, kept when the image lies behind every plane of its set (in a
//!   crease or a corner the double and triple images; two parallel walls' double image is in
//!   front of one of them and is dropped).

use super::{InteractionParams, Particle, Plane};
use crate::real::Real;

/// gamma of the Tait equation of state.
pub const TAIT_GAMMA: u32 = 7;

/// The most planes whose images a particle takes (the nearest in plane order): a corner of a
/// thin slab has four within a few spacings, a narrow box six; more are not taken.
pub const MAX_WALLS: usize = 6;

/// p of density `rho`: B ((rho / rho0)^7 - 1).
#[inline(always)]
pub fn tait_pressure<T: Real>(ip: &InteractionParams<T>, rho: T) -> T {
    let r = rho / ip.rest_density;
    let r2 = r * r;
    let r3 = r2 * r;
    let r7 = r3 * r3 * r;
    ip.tait_b * (r7 - T::ONE)
}

/// The density whose Tait pressure is `p` (p > -B): rho0 x^(1/7) with x = 1 + p / B, by
/// three Newton steps on r^7 = x from r = 1 + (x - 1) / 7 (relative error under 1e-7 for
/// x in [0.5, 3]).
#[inline(always)]
pub fn tait_density<T: Real>(ip: &InteractionParams<T>, p: T) -> T {
    let x = T::ONE + p / ip.tait_b;
    let seven = T::from_f32(7.0);
    let mut r = T::ONE + (x - T::ONE) / seven;
    for _ in 0..3 {
        let r2 = r * r;
        let r3 = r2 * r;
        let r6 = r3 * r3;
        r = r - (r6 * r - x) / (seven * r6);
    }
    ip.rest_density * r
}

/// The kernel's gradient over the separation: grad_i W_ij = kernel_grad(d) (x_i - x_j), for
/// 0 < d < range (negative: W falls with distance).
#[inline(always)]
pub fn kernel_grad<T: Real>(ip: &InteractionParams<T>, d2: T, d: T) -> T {
    if ip.kernel == InteractionParams::<T>::WENDLAND_C2 {
        let q = T::ONE - d / ip.range;
        ip.kernel_coeff * (q * q * q)
    } else if ip.kernel == InteractionParams::<T>::SPIKY {
        let q = ip.range - d;
        ip.kernel_coeff * (q * q) / d
    } else {
        let q = ip.range2 - d2;
        ip.kernel_coeff * (q * q)
    }
}

/// The planes within the range of `x` (signed distance N.x - c < range; the fluid is on the
/// side N points to, where it is positive),
/// at most [`MAX_WALLS`], in plane order: their indices and how many.
#[inline(always)]
pub fn walls_near<T: Real>(
    ip: &InteractionParams<T>,
    planes: &[Plane<T>],
    x: [T; 3],
) -> ([u32; MAX_WALLS], usize) {
    let mut near = [0u32; MAX_WALLS];
    let mut count = 0;
    for (k, p) in planes.iter().enumerate() {
        if count < MAX_WALLS && p.depth(x) < ip.range {
            near[count] = k as u32;
            count += 1;
        }
    }
    (near, count)
}

/// Reflects the point `x` across plane `p` (x - 2 (N.x - c) N).
#[inline(always)]
pub fn reflect_point<T: Real>(p: &Plane<T>, x: [T; 3]) -> [T; 3] {
    let s = T::from_f32(2.0) * p.depth(x);
    [
        x[0] - s * p.normal[0],
        x[1] - s * p.normal[1],
        x[2] - s * p.normal[2],
    ]
}

/// An image's velocity across plane `p`: -v at a no-slip wall (friction > 0: the viscosity
/// then holds the fluid at rest on it), the normal component reflected (v - 2 (N.v) N) at a
/// free-slip one (friction 0: a symmetry plane, as a slab's walls stand for a 2-D flow).
#[inline(always)]
pub fn reflect_vector<T: Real>(p: &Plane<T>, v: [T; 3]) -> [T; 3] {
    if p.friction > T::ZERO {
        return [-v[0], -v[1], -v[2]];
    }
    let s = T::from_f32(2.0) * (p.normal[0] * v[0] + p.normal[1] * v[1] + p.normal[2] * v[2]);
    [
        v[0] - s * p.normal[0],
        v[1] - s * p.normal[1],
        v[2] - s * p.normal[2],
    ]
}

/// The image of (x, v) across the near planes of `set` (bits over `near`'s first `count`),
/// reflected in plane order; `None` unless it lies behind every one of them (N.x' < c).
#[inline(always)]
pub fn image<T: Real>(
    planes: &[Plane<T>],
    near: &[u32; MAX_WALLS],
    count: usize,
    set: u32,
    x: [T; 3],
    v: [T; 3],
) -> Option<([T; 3], [T; 3])> {
    let (mut xi, mut vi) = (x, v);
    for (k, &plane) in near.iter().enumerate().take(count) {
        if set & (1 << k) != 0 {
            let p = &planes[plane as usize];
            xi = reflect_point(p, xi);
            vi = reflect_vector(p, vi);
        }
    }
    for (k, &plane) in near.iter().enumerate().take(count) {
        if set & (1 << k) != 0 && planes[plane as usize].depth(xi) >= T::ZERO {
            return None;
        }
    }
    Some((xi, vi))
}

/// The sets of near planes an image is taken across, in order: every non-empty subset of the
/// first `count` with at most three members, as bits, ascending.
#[inline(always)]
pub fn image_sets(count: usize) -> impl Iterator<Item = u32> {
    (1u32..(1 << count)).filter(|s| s.count_ones() <= 3)
}

/// The density and pressure a wcsph scene starts with: at rest in hydrostatic balance under
/// `gravity` (none: rho0 and 0), p = rho0 |g| depth, the surface half a spacing
/// (m / rho0)^(1/3) above the highest particle against gravity (one body of fluid at rest,
/// as a dam break's column starts); each density the Tait inverse of its pressure, each
/// pressure then the Tait pressure of that density, as the engines would compute it.
pub fn initial_density(
    ip: &InteractionParams,
    gravity: [f32; 3],
    particles: &[Particle],
) -> Vec<[f32; 2]> {
    let g = gravity.map(f64::from);
    let gn = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if gn.is_nan() || gn <= 0.0 || particles.is_empty() {
        return vec![[ip.rest_density, 0.0]; particles.len()];
    }
    let height = |p: &Particle| {
        -(g[0] * p.position[0] as f64 + g[1] * p.position[1] as f64 + g[2] * p.position[2] as f64)
            / gn
    };
    let top = particles.iter().map(height).fold(f64::MIN, f64::max);
    let mass = particles.iter().map(|p| p.mass as f64).sum::<f64>() / particles.len() as f64;
    let spacing = (mass / ip.rest_density as f64).cbrt();
    let surface = top + 0.5 * spacing;
    particles
        .iter()
        .map(|p| {
            let pressure = (ip.rest_density as f64 * gn * (surface - height(p))) as f32;
            let rho = tait_density(ip, pressure);
            [rho, tait_pressure(ip, rho)]
        })
        .collect()
}
