//! The local interaction of `[interaction]`: pair forces between particles closer than the
//! range h, gathered over the neighbour grid ([`crate::engine::cpu::grid`]) in its fixed order. Each pair
//! force is computed one way, from the lower id to the higher, and negated for the other
//! particle, so the two are equal and opposite in floating point (as the springs are) and
//! momentum is conserved to the rounding of the sums.
//!
//! - `soft_sphere`: F_i += (k (h - d) - c ((v_i - v_j) . n)) n, with r = x_i - x_j, d = |r|,
//!   n = r / d, for 0 < d < h. Not clamped at zero: a closing pair's damping can pull as the
//!   spheres part.
//! - `sph` (Mueller, Charypar and Gross 2003): density rho_i = sum_j m_j W(d_ij) (i itself
//!   at d = 0 first), pressure p = k (rho - rho0) (or its positive part), then
//!   F_i += -sum_j m_i m_j (p_i + p_j) / (2 rho_i rho_j) grad W + mu sum_j m_i m_j
//!   (v_j - v_i) / (rho_i rho_j) lap W.

use rayon::prelude::*;

use crate::layout::{InteractionParams, Particle};
use crate::real::{Real, V3};

use crate::engine::cpu::common::{force, set_force, v3, Force};
use crate::engine::cpu::grid::Grid;
use crate::engine::cpu::terms::fluid;

/// soft_sphere's force on `a` from `b` (the lower id is `a` in [`pair_force`]).
#[inline(always)]
fn soft_sphere<T: Real>(ip: &InteractionParams<T>, a: &Particle<T>, b: &Particle<T>) -> V3<T> {
    let r = v3(a.position) - v3(b.position);
    let d2 = r.dot(r);
    if !(d2 > T::ZERO && d2 < ip.range2) {
        return V3::zero();
    }
    let d = d2.sqrt();
    let n = r / d;
    let closing = (v3(a.velocity) - v3(b.velocity)).dot(n);
    (ip.stiffness * (ip.range - d) - ip.damping * closing) * n
}

/// sph's force on `a` from `b`, with their densities and pressures.
#[inline(always)]
fn sph<T: Real>(
    ip: &InteractionParams<T>,
    a: &Particle<T>,
    b: &Particle<T>,
    (rho_a, p_a): (T, T),
    (rho_b, p_b): (T, T),
) -> V3<T> {
    let r = v3(a.position) - v3(b.position);
    let d2 = r.dot(r);
    if !(d2 > T::ZERO && d2 < ip.range2) {
        return V3::zero();
    }
    let d = d2.sqrt();
    let n = r / d;
    let q = ip.range - d;
    // grad W = -g (h - d)^2 n, so -(...) grad W = +(...) g (h - d)^2 n.
    let mm = a.mass * b.mass;
    let rr = rho_a * rho_b;
    let pressure = mm * (p_a + p_b) / (T::from_f32(2.0) * rr) * (ip.grad_coeff * q * q);
    let viscous = ip.viscosity * mm / rr * (ip.lap_coeff * q);
    pressure * n + viscous * (v3(b.velocity) - v3(a.velocity))
}

/// The force on `i` from `j`: computed from the lower id's side and negated on the other, so
/// pair_force(i, j) = -pair_force(j, i) exactly.
#[inline(always)]
pub fn pair_force<T: Real>(
    ip: &InteractionParams<T>,
    particles: &[Particle<T>],
    density: &[[T; 2]],
    i: usize,
    j: usize,
) -> V3<T> {
    pair_force_of(ip, density, (i, &particles[i]), (j, &particles[j]))
}

/// [`pair_force`] of particles `i` and `j` given with their data.
#[inline(always)]
fn pair_force_of<T: Real>(
    ip: &InteractionParams<T>,
    density: &[[T; 2]],
    (i, pi): (usize, &Particle<T>),
    (j, pj): (usize, &Particle<T>),
) -> V3<T> {
    let (a, pa, b, pb, sign) = if i < j {
        (i, pi, j, pj, T::ONE)
    } else {
        (j, pj, i, pi, -T::ONE)
    };
    let f = if ip.kind == InteractionParams::<T>::SPH {
        let da = (density[a][0], density[a][1]);
        let db = (density[b][0], density[b][1]);
        sph(ip, pa, pb, da, db)
    } else if ip.kind == InteractionParams::<T>::WCSPH {
        fluid::pair_force(
            ip,
            &fluid::fluid(pa, density[a]),
            &fluid::fluid(pb, density[b]),
        )
    } else {
        soft_sphere(ip, pa, pb)
    };
    sign * f
}

/// The particles in the grid's slot order, so a walk over a slot reads consecutive memory.
fn in_slot_order<T: Real>(grid: &Grid, particles: &[Particle<T>]) -> Vec<Particle<T>> {
    grid.ids.iter().map(|&i| particles[i as usize]).collect()
}

/// `accumulate_interaction`: F += each particle's pair forces. The particles are walked in
/// the grid's slot order, so consecutive ones share neighbour cells and their data is in
/// cache; each particle's sum is the same sum in any walking order.
pub fn accumulate_interaction<T: Real>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    particles: &[Particle<T>],
    density: &[[T; 2]],
    forces: &mut [Force<T>],
) {
    let sorted = in_slot_order(grid, particles);
    for k in 0..grid.ids.len() {
        let total = interaction_total(ip, grid, &sorted, density, forces, k);
        set_force(&mut forces[grid.ids[k] as usize], total);
    }
}

/// [`accumulate_interaction`] spread over every core (the CPU engine with fused kernels): each
/// particle's sum computed by `interaction_total` as in the serial pass, in chunks of the
/// slot order, then stored; bit-identical to the serial pass.
pub fn accumulate_interaction_parallel<T: Real>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    particles: &[Particle<T>],
    density: &[[T; 2]],
    forces: &mut [Force<T>],
) {
    let sorted = in_slot_order(grid, particles);
    let totals: Vec<V3<T>> = {
        let forces = &*forces;
        (0..grid.ids.len())
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|k| interaction_total(ip, grid, &sorted, density, forces, k))
            .collect()
    };
    for (&i, total) in grid.ids.iter().zip(totals) {
        set_force(&mut forces[i as usize], total);
    }
}

/// Particles per rayon task in the parallel passes.
const CHUNK: usize = 1024;

/// The force on the particle at place `k` in slot order: its force so far plus each
/// neighbour's pair force, in the grid's order.
#[inline(always)]
fn interaction_total<T: Real>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    sorted: &[Particle<T>],
    density: &[[T; 2]],
    forces: &[Force<T>],
    k: usize,
) -> V3<T> {
    let i = grid.ids[k] as usize;
    let me = (i, &sorted[k]);
    let mut total = force(&forces[i]);
    grid.for_each_candidate_at(k, |m, j| {
        total += pair_force_of(ip, density, me, (j, &sorted[m]));
    });
    total
}

/// W(d) of the poly6 kernel for d^2 < h^2: coefficient (h^2 - d^2)^3.
#[inline(always)]
fn poly6<T: Real>(ip: &InteractionParams<T>, d2: T) -> T {
    let q = ip.range2 - d2;
    ip.density_coeff * q * q * q
}

/// One particle's density and pressure: its own m W(0) first, then each neighbour closer
/// than h (coincident ones included) in the grid's order.
pub fn density_of<T: Real>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    particles: &[Particle<T>],
    i: usize,
) -> [T; 2] {
    density_with(ip, grid, i, &particles[i], |_, j| &particles[j])
}

/// [`density_of`], with each candidate's data from `other(k, j)` (k its place in slot order).
#[inline(always)]
fn density_with<'a, T: Real + 'a>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    i: usize,
    me: &Particle<T>,
    other: impl Fn(usize, usize) -> &'a Particle<T>,
) -> [T; 2] {
    let mut rho = me.mass * poly6(ip, T::ZERO);
    grid.for_each_candidate_entry(i, |k, j| {
        let o = other(k, j);
        let r = v3(me.position) - v3(o.position);
        let d2 = r.dot(r);
        if d2 < ip.range2 {
            rho += o.mass * poly6(ip, d2);
        }
    });
    let excess = rho - ip.rest_density;
    let excess = if ip.negative_pressure != 0 {
        excess
    } else {
        excess.max(T::ZERO)
    };
    [rho, ip.stiffness * excess]
}

/// `sph_density`: every particle's density and pressure, for the force pass that follows
/// (walked in slot order, as [`accumulate_interaction`] is).
pub fn sph_density<T: Real>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    particles: &[Particle<T>],
    density: &mut [[T; 2]],
) {
    let sorted = in_slot_order(grid, particles);
    for (k, &i) in grid.ids.iter().enumerate() {
        density[i as usize] = density_at(ip, grid, &sorted, k);
    }
}

/// [`sph_density`] spread over every core, bit-identical to it.
pub fn sph_density_parallel<T: Real>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    particles: &[Particle<T>],
    density: &mut [[T; 2]],
) {
    let sorted = in_slot_order(grid, particles);
    let values: Vec<[T; 2]> = (0..grid.ids.len())
        .into_par_iter()
        .with_min_len(CHUNK)
        .map(|k| density_at(ip, grid, &sorted, k))
        .collect();
    for (&i, v) in grid.ids.iter().zip(values) {
        density[i as usize] = v;
    }
}

/// The density and pressure of the particle at place `k` in slot order.
#[inline(always)]
fn density_at<T: Real>(
    ip: &InteractionParams<T>,
    grid: &Grid,
    sorted: &[Particle<T>],
    k: usize,
) -> [T; 2] {
    density_with(ip, grid, grid.ids[k] as usize, &sorted[k], |m, _| {
        &sorted[m]
    })
}

/// `build_grid`: the grid of the current positions.
pub fn build_grid<T: Real>(ip: &InteractionParams<T>, particles: &[Particle<T>]) -> Grid {
    Grid::build(particles.len(), ip.range.to_f64() as f32, |i| {
        particles[i].position.map(|v| v.to_f64() as f32)
    })
}

/// Every particle's neighbours closer than h by brute force (O(n^2)), in ascending id: the
/// pair set the grid is tested against on a scene's state.
pub fn brute_force_neighbours<T: Real>(
    ip: &InteractionParams<T>,
    particles: &[Particle<T>],
) -> Vec<Vec<u32>> {
    (0..particles.len())
        .map(|i| {
            (0..particles.len())
                .filter(|&j| {
                    let r = v3(particles[i].position) - v3(particles[j].position);
                    j != i && r.dot(r) < ip.range2
                })
                .map(|j| j as u32)
                .collect()
        })
        .collect()
}
