//! `kind = "wcsph"` (`shaders/fluid/`): weakly compressible SPH as DualSPHysics runs it, each
//! sum in the neighbour grid's order with the WGSL's order of operations.
//!
//! ```text
//! wcsph_rate:    D_i = rho_i sum_j V_j (v_i - v_j) . grad W_ij
//!                    + delta h c0 sum_j 2 (rho_j - rho_i - rho^H_ji) (x_j - x_i) . grad W_ij / (d^2 + eta^2) V_j
//!                V_j = m_j / rho_j, rho^H_ji = rho0 g . (x_j - x_i) / c0^2
//! wcsph_advance: rho_i += dt D_i, p_i = B ((rho_i / rho0)^7 - 1)
//! pair force:    F_a = -m_a m_b (p_a / rho_a^2 + p_b / rho_b^2 + Pi_ab) grad W_ab
//!                    + m_a m_b 4 nu (x_ab . grad W_ab) / ((rho_a + rho_b) (d^2 + eta^2)) v_ab
//!                Pi_ab = -alpha h c0 (v_ab . x_ab) / ((d^2 + eta^2) (rho_a + rho_b) / 2), approaching pairs only
//! ```
//!
//! The density is advanced by the continuity equation once per sub-step with Fourtakas et
//! al.'s (2019) density diffusion (rho^H the hydrostatic difference to first order, so a column
//! at rest does not diffuse). The pair force is computed from the lower id's side
//! (`accumulate_interaction`'s wcsph arm). `accumulate_walls` adds the same force from the
//! images of the neighbours (and of the particle itself) across the planes near it
//! (`layout::fluid`): velocity mirrored (free-slip, friction 0) or reversed (no-slip,
//! friction > 0), the pressure carried hydrostatically to the image,
//! p' = max(p_j + rho_j g . (x' - x_j), 0) (a wall pushes, never pulls), and the density
//! of that pressure. The rate sums the same images.

use rayon::prelude::*;

use crate::engine::cpu::common::{force, set_force, v3, Force};
use crate::engine::cpu::grid::Grid;
use crate::layout::fluid::{image, image_sets, kernel_grad, tait_pressure, walls_near, MAX_WALLS};
use crate::layout::{InteractionParams, Params, Particle, Plane};
use crate::real::{Real, V3};

/// A particle or an image as the sums read it.
#[derive(Clone, Copy)]
pub struct Fluid<T> {
    pub x: V3<T>,
    pub v: V3<T>,
    pub m: T,
    pub rho: T,
    pub p: T,
}

/// Particle `i` with its density and pressure.
#[inline(always)]
pub fn fluid<T: Real>(p: &Particle<T>, d: [T; 2]) -> Fluid<T> {
    Fluid {
        x: v3(p.position),
        v: v3(p.velocity),
        m: p.mass,
        rho: d[0],
        p: d[1],
    }
}

/// The image of `o` at (x, v): pressure carried along gravity, never below zero, and its
/// density by the Tait equation's slope at `o`, d rho / d p = rho / (7 (p + B)) (the
/// pressures differ by rho g times a few spacings, about 1e-4 of B: the linearisation's error
/// is under 1e-8 of rho).
#[inline(always)]
fn ghost<T: Real>(
    ip: &InteractionParams<T>,
    g: V3<T>,
    o: &Fluid<T>,
    x: V3<T>,
    v: V3<T>,
) -> Fluid<T> {
    let p = (o.p + o.rho * g.dot(x - o.x)).max(T::ZERO);
    let rho = o.rho + o.rho * (p - o.p) / (T::from_f32(7.0) * (o.p + ip.tait_b));
    Fluid {
        x,
        v,
        m: o.m,
        rho,
        p,
    }
}

/// The force on `a` from `b`.
#[inline(always)]
pub fn pair_force<T: Real>(ip: &InteractionParams<T>, a: &Fluid<T>, b: &Fluid<T>) -> V3<T> {
    let r = a.x - b.x;
    let d2 = r.dot(r);
    if !(d2 > T::ZERO && d2 < ip.range2) {
        return V3::zero();
    }
    let d = d2.sqrt();
    let w = kernel_grad(ip, d2, d);
    let vab = a.v - b.v;
    let vr = vab.dot(r);
    let rho_sum = a.rho + b.rho;
    let soft = d2 + ip.eta2;
    let mut pressure = a.p / (a.rho * a.rho) + b.p / (b.rho * b.rho);
    if vr < T::ZERO {
        pressure -= ip.alpha_hc * vr / (soft * (T::from_f32(0.5) * rho_sum));
    }
    let mm = a.m * b.m;
    let laminar = mm * ip.nu4 * (w * d2) / (rho_sum * soft);
    (-(mm * pressure * w)) * r + laminar * vab
}

/// `b`'s term of `a`'s density rate.
#[inline(always)]
pub fn rate_term<T: Real>(ip: &InteractionParams<T>, g: V3<T>, a: &Fluid<T>, b: &Fluid<T>) -> T {
    let r = a.x - b.x;
    let d2 = r.dot(r);
    if !(d2 > T::ZERO && d2 < ip.range2) {
        return T::ZERO;
    }
    let d = d2.sqrt();
    let w = kernel_grad(ip, d2, d);
    let vol = b.m / b.rho;
    let divergence = a.rho * vol * ((a.v - b.v).dot(r) * w);
    let hydrostatic = ip.rest_density * g.dot(b.x - a.x) * ip.inv_c02;
    let jump = b.rho - a.rho - hydrostatic;
    let diffusion = ip.diffusion * (T::from_f32(2.0) * jump) * (-(w * d2)) / (d2 + ip.eta2) * vol;
    divergence + diffusion
}

/// What a particle `me`'s sums over a neighbour `o` and its images add: `each` of `o`
/// itself (when `real`), then of each image closer than the range, in the order of
/// `image_sets`.
#[inline(always)]
fn with_images<T: Real>(
    ip: &InteractionParams<T>,
    g: V3<T>,
    planes: &[Plane<T>],
    (near, count): ([u32; MAX_WALLS], usize),
    me: &Fluid<T>,
    o: &Fluid<T>,
    real: bool,
    mut each: impl FnMut(&Fluid<T>),
) {
    if real {
        each(o);
    }
    // An image is never nearer than the particle it mirrors (both on the fluid side of the
    // plane, the reflection only lengthens the normal separation).
    let r = me.x - o.x;
    if r.dot(r) >= ip.range2 {
        return;
    }
    for set in image_sets(count) {
        if let Some((x, v)) = image(planes, &near, count, set, o.x.to_array(), o.v.to_array()) {
            let (x, v) = (v3(x), v3(v));
            let r = me.x - x;
            if r.dot(r) < ip.range2 {
                each(&ghost(ip, g, o, x, v));
            }
        }
    }
}

/// What wcsph's per-particle sums read: the constants, gravity, the planes, the grid of the
/// stage's positions, the particles and their densities and pressures.
pub struct Sums<'a, T: Real> {
    pub ip: &'a InteractionParams<T>,
    pub gravity: V3<T>,
    pub planes: &'a [Plane<T>],
    pub grid: &'a Grid,
    pub particles: &'a [Particle<T>],
    pub density: &'a [[T; 2]],
}

impl<'a, T: Real> Sums<'a, T> {
    pub fn new(
        ip: &'a InteractionParams<T>,
        params: &Params<T>,
        planes: &'a [Plane<T>],
        grid: &'a Grid,
        particles: &'a [Particle<T>],
        density: &'a [[T; 2]],
    ) -> Self {
        Sums {
            ip,
            gravity: v3(params.gravity),
            planes,
            grid,
            particles,
            density,
        }
    }

    /// Each term of particle `i`'s sums, as `f(me, other)`: its neighbours in the grid's
    /// order (each itself when `real`, then its images), then its own images.
    pub fn visit(&self, i: usize, real: bool, mut f: impl FnMut(&Fluid<T>, &Fluid<T>)) {
        let (ip, g, planes) = (self.ip, self.gravity, self.planes);
        let me = fluid(&self.particles[i], self.density[i]);
        let near = walls_near(ip, planes, me.x.to_array());
        if !real && near.1 == 0 {
            return;
        }
        self.grid.for_each_candidate_entry(i, |_, j| {
            let o = fluid(&self.particles[j], self.density[j]);
            with_images(ip, g, planes, near, &me, &o, real, |b| f(&me, b));
        });
        with_images(ip, g, planes, near, &me, &me, false, |b| f(&me, b));
    }

    /// One particle's density rate D_i: its neighbours and their images in the grid's
    /// order, then its own images.
    pub fn rate_of(&self, i: usize) -> T {
        let mut rate = T::ZERO;
        self.visit(i, true, |me, b| {
            rate += rate_term(self.ip, self.gravity, me, b)
        });
        rate
    }

    /// One particle's force from the walls, added to `f`: the images of its neighbours in
    /// the grid's order, then its own.
    pub fn walls_force_of(&self, i: usize, f: V3<T>) -> V3<T> {
        let mut total = f;
        self.visit(i, false, |me, b| total += pair_force(self.ip, me, b));
        total
    }
}

/// `value(i)` of every particle, computed over every core in the grid's slot order (as the
/// GPU's invocations walk it), then handed to `store` by id: each value is the one a serial
/// loop computes.
fn in_slot_order<V: Send>(
    grid: &Grid,
    value: impl Fn(usize) -> V + Sync,
    mut store: impl FnMut(usize, V),
) {
    let values: Vec<V> = grid
        .ids
        .par_iter()
        .with_min_len(CHUNK)
        .map(|&i| value(i as usize))
        .collect();
    for (&i, v) in grid.ids.iter().zip(values) {
        store(i as usize, v);
    }
}

/// Particles per rayon task.
const CHUNK: usize = 256;

/// `wcsph_rate`: every particle's density rate.
pub fn wcsph_rate<T: Real>(sums: &Sums<T>, rate: &mut [T]) {
    in_slot_order(sums.grid, |i| sums.rate_of(i), |i, v| rate[i] = v);
}

/// `wcsph_advance`: rho += dt D, and its Tait pressure.
pub fn wcsph_advance<T: Real>(
    ip: &InteractionParams<T>,
    params: &Params<T>,
    density: &mut [[T; 2]],
    rate: &[T],
) {
    for (d, &r) in density.iter_mut().zip(rate) {
        let rho = d[0] + params.dt * r;
        *d = [rho, tait_pressure(ip, rho)];
    }
}

/// `accumulate_walls`: F += every particle's force from the walls.
pub fn accumulate_walls<T: Real>(sums: &Sums<T>, forces: &mut [Force<T>]) {
    let before: &[Force<T>] = forces;
    let totals: Vec<(usize, V3<T>)> = {
        let mut out = Vec::with_capacity(before.len());
        in_slot_order(
            sums.grid,
            |i| sums.walls_force_of(i, force(&before[i])),
            |i, v| out.push((i, v)),
        );
        out
    };
    for (i, total) in totals {
        set_force(&mut forces[i], total);
    }
}
