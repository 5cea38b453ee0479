//! Collision with planes (`shaders/collide/`): which planes hold a particle
//! (`plane_support.wgsl`) and the response after the step: restitution, rest, creases and
//! corners (`resolve_plane_collisions.wgsl`).

// The per-particle functions take what their WGSL twins take, argument for argument.
#![allow(clippy::too_many_arguments)]

use crate::engine::cpu::common::v3;
use crate::layout::{reach, Params, Particle, Plane};
use crate::real::{Real, V3};

/// Feasibility slack of [`contact_support`]: a candidate may press into a plane by this
/// fraction of |F| + |m v / dt| (the projections that form it round at a few f32 epsilons).
pub const CONE_SLACK: f32 = 1e-5;

/// Normals closer to parallel than this (|n_i x n_j|) make no crease line.
pub const PARALLEL: f32 = 1e-3;

/// Which planes hold a particle against a force F. A plane the particle rests on
/// ([`Plane::in_contact`]) pushes only as hard as it must: it allows any force with
/// n_k.F' >= -b_k, where b_k = max(n_k.(m v / dt), 0) lets go of a particle that leaves it
/// (the plane does not hold back one moving away, which also absorbs rounding noise in
/// n_k.v; one plane alone, this is [`plane_contact_force`](crate::engine::cpu::terms::plane_contact_force)'s release). The force left is the
/// point of that convex set closest to F (Moreau's projection): F's projection onto one face
/// (F itself, F with one plane's normal part set to -b_k, or F's part along the line where
/// two planes meet with both set, [`crease_point`]), the candidate closest to F among those
/// that press into no plane (the closest point of a convex set is unique, lies on one face,
/// and every candidate tested is in the set), or zero at a corner of three or more planes.
/// Returned as the planes that push, at most two; `Corner` when none of one or two planes
/// will do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Support {
    Free,
    One(usize),
    Two(usize, usize),
    Corner,
}

/// The release b = max(n.lead, 0) of one plane (see [`contact_support`]).
#[inline(always)]
pub(super) fn release<T: Real>(plane: &Plane<T>, lead: V3<T>) -> T {
    v3(plane.normal).dot(lead).max(T::ZERO)
}

/// The point of the line where planes i and j meet, as a force: F's part along the line,
/// u (u.F), plus c = a n_i + b n_j with n_i.c = -b_i and n_j.c = -b_j.
#[inline(always)]
pub fn crease_point<T: Real>(ni: V3<T>, nj: V3<T>, u: V3<T>, total: V3<T>, bi: T, bj: T) -> V3<T> {
    let cos = ni.dot(nj);
    let det = T::ONE - cos * cos;
    let a = (cos * bj - bi) / det;
    let b = (cos * bi - bj) / det;
    u.dot(total) * u + a * ni + b * nj
}

#[inline(always)]
pub fn contact_support<T: Real>(
    planes: &[Plane<T>],
    x: [T; 3],
    reach: T,
    lead: V3<T>,
    total: V3<T>,
) -> Support {
    let slack = T::from_f32(CONE_SLACK) * (total.length() + lead.length());
    let feasible = |f: V3<T>| {
        planes.iter().all(|pl| {
            !pl.in_contact(x, reach) || v3(pl.normal).dot(f) >= -release(pl, lead) - slack
        })
    };
    if feasible(total) {
        return Support::Free;
    }
    let mut best: Option<(Support, T)> = None;
    for (i, pi) in planes.iter().enumerate() {
        let ni = v3(pi.normal);
        let fi = ni.dot(total) + release(pi, lead);
        if !pi.in_contact(x, reach) || fi >= T::ZERO {
            continue;
        }
        let d = fi * fi;
        if best.is_none_or(|(_, b)| d < b) && feasible(total - fi * ni) {
            best = Some((Support::One(i), d));
        }
    }
    for (i, pi) in planes.iter().enumerate() {
        if !pi.in_contact(x, reach) {
            continue;
        }
        for (j, pj) in planes.iter().enumerate().skip(i + 1) {
            if !pj.in_contact(x, reach) {
                continue;
            }
            let (ni, nj) = (v3(pi.normal), v3(pj.normal));
            let line = ni.cross(nj);
            let len = line.length();
            if len <= T::from_f32(PARALLEL) {
                continue;
            }
            let f = crease_point(
                ni,
                nj,
                line / len,
                total,
                release(pi, lead),
                release(pj, lead),
            );
            let off = total - f;
            let d = off.dot(off);
            if best.is_none_or(|(_, b)| d < b) && feasible(f) {
                best = Some((Support::Two(i, j), d));
            }
        }
    }
    match best {
        Some((support, d)) if total.dot(total) >= d => support,
        _ => Support::Corner,
    }
}

/// The inward normal speed below which a contact with `plane` rests instead of bouncing:
/// `rest_speed` ([`plan::lower::rest_speed`](crate::plan::lower::rest_speed)) over 1 - min(r, 0.95).
#[inline(always)]
pub(super) fn rest_threshold<T: Real>(rest_speed: T, plane: &Plane<T>) -> T {
    rest_speed / (T::ONE - plane.restitution.min(T::from_f32(0.95)))
}

/// Rounds of [`resolve_plane_collisions`]: the first visits every plane once; the later ones
/// settle particles that putting back onto one plane pushed into another (a narrow wedge).
pub const RESOLVE_ROUNDS: u32 = 4;

/// After the step, for each plane a particle touches ([`Plane::touches`]):
///
/// * if it moves inward (N.v < 0), the normal velocity is reflected with the plane's
///   restitution r: v_n -> r v_c, where v_c = sqrt(v_n^2 - 2 g_n s) is the normal speed it had
///   when it crossed the plane, s = -(N.x - c) how far past it the step carried it and g_n =
///   -g.N gravity's pull toward the plane. Reflecting the speed at the detection depth instead
///   (the seed's -(1 + r)(N.v)N, taken literally after the step) would add m g_n s of energy
///   at every bounce, as the particle is then lifted back by s; with r = 1 the ball would gain
///   height bounce after bounce. The velocity reflected is the one that matches the position,
///   u = v + lag g with lag = `Params::velocity_lag` (`Integrator::velocity_lag`: symplectic
///   Euler's v is half a step behind its x, explicit Euler's half a step ahead), and the lag
///   is added back after: u_n -> r u_c, v_n = r u_c + lag g_n. An elastic bounce then keeps
///   the energy the integrator conserves in free flight (E + lag h a.v), so the apex stays
///   where it was instead of sinking (symplectic Euler) or climbing (explicit Euler) by
///   h |v_n| a bounce. Below the plane's rest speed (`plan::lower::rest_speed`), v_n is zeroed
///   instead;
/// * it is put back onto the plane, x -= (N.x - c) N.
///
/// One pass over the planes settles a particle against planes at right angles (a box), but in
/// a wedge putting it back onto one wall pushes it into the other. Later rounds
/// ([`RESOLVE_ROUNDS`] in all) take the plane it is still inside together with the one it was
/// last put onto, and put it onto the line where both meet (the closest point that satisfies
/// both); a velocity still heading into the first is then slid along that line, inelastically.
/// Where no point satisfies every plane (walls that leave no room), the last projection stands
/// and the particle is left on the last plane handled.
pub fn resolve_plane_collisions<T: Real>(
    params: &Params<T>,
    planes: &[Plane<T>],
    particles: &mut [Particle<T>],
) {
    let g = v3(params.gravity);
    for p in particles.iter_mut() {
        if p.inv_mass == T::ZERO {
            continue;
        }
        let (x, v) = resolve_particle(
            params.dt,
            params.rest_speed,
            params.velocity_lag,
            params.impact_time != 0,
            g,
            planes,
            v3(p.position),
            v3(p.velocity),
        );
        p.position = x.to_array();
        p.velocity = v.to_array();
    }
}

/// Reflects v's normal component about one plane with the energy correction of
/// [`resolve_plane_collisions`] (or zeroes it below the rest speed).
#[inline(always)]
pub(super) fn respond<T: Real>(
    rest_speed: T,
    lag: T,
    g: V3<T>,
    plane: &Plane<T>,
    depth: T,
    v: V3<T>,
) -> (V3<T>, bool) {
    let n = v3(plane.normal);
    let vn = n.dot(v);
    if vn >= T::ZERO {
        return (v, false);
    }
    let s = (-depth).max(T::ZERO);
    let g_n = -g.dot(n);
    // The velocity that matches the position (Integrator::velocity_lag): its normal part
    // is reflected, and the lag added back.
    let lag = lag * g_n;
    let un = vn - lag;
    let lift = T::from_f32(2.0) * g_n * s;
    let crossing = if lift == T::ZERO {
        -un
    } else {
        (un * un - lift).max(T::ZERO).sqrt()
    };
    let rest = rest_threshold(rest_speed, plane);
    let out = plane.restitution * crossing + lag;
    // A bounce that would not leave the plane (r = 0, or explicit Euler's lag above r v_c)
    // is a rest.
    if crossing < rest || out <= T::ZERO {
        (v - vn * n, false)
    } else {
        (v - vn * n + out * n, true)
    }
}

/// `contact = "impact_time"`: the response to one plane at the time the particle crossed it
/// during the step, for a particle the step took to depth s = -(N.x - c) > 0 while heading in.
/// Its end state (x, u), u = v + lag g the velocity that matches the position, is traced back
/// along free flight under gravity g to the crossing: tau = 2 s / (v_c - u_n) before the end,
/// where the normal speed was -v_c, v_c = sqrt(u_n^2 + 2 (N.g) s) (the smaller root of
/// s + u_n tau - (N.g) tau^2 / 2 = 0, written without cancellation). There the normal
/// velocity u_c = u_n - (N.g) tau is reflected with the plane's restitution, and the flight
/// goes on for tau: the tangential motion is unchanged, and in the normal direction
/// x' = x - (1 + r) u_c tau N, v' = v - (1 + r) u_c N. So under gravity alone a bounce costs
/// no timing error, whatever the step. `None` where the after-step response applies instead:
/// the particle was inside before the step began (tau > dt), it crosses slower than the rest
/// speed (it comes to rest), or the bounce would not carry it out of the plane within the
/// step.
#[inline(always)]
pub fn impact<T: Real>(
    dt: T,
    rest_speed: T,
    lag: T,
    g: V3<T>,
    plane: &Plane<T>,
    depth: T,
    x: V3<T>,
    v: V3<T>,
) -> Option<(V3<T>, V3<T>)> {
    let n = v3(plane.normal);
    let u = v + lag * g;
    let un = n.dot(u);
    if depth >= T::ZERO || un >= T::ZERO {
        return None;
    }
    let s = -depth;
    let an = n.dot(g);
    let two = T::from_f32(2.0);
    let vc = (un * un + two * an * s).max(T::ZERO).sqrt();
    let tau = two * s / (vc - un);
    if tau > dt || vc < rest_threshold(rest_speed, plane) {
        return None;
    }
    let kick = (T::ONE + plane.restitution) * (un - an * tau);
    let lifted = depth - kick * tau;
    if un - kick <= T::ZERO || lifted < T::ZERO {
        return None;
    }
    Some((x - (kick * tau) * n, v - kick * n))
}

/// One particle's collision response (see [`resolve_plane_collisions`]); with `impact_time`
/// a plane crossed during the step responds at the crossing ([`impact`]).
#[inline(always)]
pub fn resolve_particle<T: Real>(
    dt: T,
    rest_speed: T,
    lag: T,
    impact_time: bool,
    g: V3<T>,
    planes: &[Plane<T>],
    mut x: V3<T>,
    mut v: V3<T>,
) -> (V3<T>, V3<T>) {
    let reach = reach(dt, v.to_array());
    let v_in = v;
    // Whether any response bounced (left a plane it approached), and the share of the speed
    // the rounds keep after paying for their lift.
    let mut bounced = false;
    let mut kept = T::ONE;
    // The last plane the particle was put onto, and the one before it.
    let (mut last, mut prev) = (usize::MAX, usize::MAX);
    for (k, plane) in planes.iter().enumerate() {
        if plane.touches(x.to_array(), reach) {
            let depth = plane.depth(x.to_array());
            let n = v3(plane.normal);
            let hit = if impact_time {
                impact(dt, rest_speed, lag, g, plane, depth, x, v)
            } else {
                None
            };
            if let Some((xi, vi)) = hit {
                (x, v) = (xi, vi);
                bounced = true;
            } else {
                let bounce;
                (v, bounce) = respond(rest_speed, lag, g, plane, depth, v);
                bounced |= bounce;
                x -= depth * n;
            }
            prev = last;
            last = k;
        }
    }
    if last == usize::MAX {
        // No plane touched: none is deeper than its band (the rounds below find nothing) and
        // none is in contact (touching is 0), so the particle flies on unchanged.
        return (x, v);
    }
    for _ in 1..RESOLVE_ROUNDS {
        // The plane the particle is deepest inside, beyond its contact band.
        let mut worst: Option<(usize, T)> = None;
        for (k, plane) in planes.iter().enumerate() {
            let depth = plane.depth(x.to_array());
            if depth < -plane.band(x.to_array(), reach) && worst.is_none_or(|(_, d)| depth < d) {
                worst = Some((k, depth));
            }
        }
        let Some((j, depth)) = worst else {
            break;
        };
        let pj = &planes[j];
        let before = x;
        // Plain reflections here: the lift these rounds cause is paid for below, as a whole.
        let no_gravity = V3::zero();
        let bounce;
        (v, bounce) = respond(rest_speed, lag, no_gravity, pj, depth, v);
        // Onto the line where planes `last` and `j` meet. `last` is a plane the first pass
        // touched (a plane inside which the particle is now was either touched then or pushed
        // into by one that was), and not `j`: the particle is on it, within its band.
        let pi = &planes[last];
        let corner = if prev == usize::MAX || prev == j {
            None
        } else {
            corner_point(&planes[prev], pi, pj, x)
        };
        // Three planes: line projections would cycle between their pairs; the point where
        // all three meet satisfies them together.
        x = corner.unwrap_or_else(|| onto_crease(pi, pj, x));
        // The potential energy these rounds added (a lift against gravity) comes out of the
        // kinetic energy, so that the resolution never adds energy.
        let lift = -g.dot(x - before);
        let speed2 = v.dot(v);
        if lift > T::ZERO && speed2 > T::ZERO {
            let half_speed2 = T::from_f32(0.5) * speed2;
            let keep = ((half_speed2 - lift) / half_speed2).max(T::ZERO).sqrt();
            v = keep * v;
            kept *= keep;
        }
        bounced |= bounce;
        prev = last;
        last = j;
    }
    // Resting against two planes or more, with no bounce: one plane's rest response after
    // another (each zeroing its own normal speed) can lift the particle off the first (in an
    // obtuse crease, n_i.n_j > 0) and leave it hopping between them; the joint response
    // starts from the incoming velocity instead (see `settle_velocity`).
    let xa = x.to_array();
    let touching = planes.iter().filter(|pl| pl.in_contact(xa, reach)).count();
    if touching < 2 {
        return (x, v);
    }
    if bounced {
        let v = crease_bounces(rest_speed, lag, planes, xa, reach, v);
        (x, settle_velocity(planes, xa, reach, v, None))
    } else {
        (
            x,
            settle_velocity(planes, xa, reach, kept * v_in, Some(rest_speed)),
        )
    }
}

/// The most reflections [`crease_bounces`] makes: a wedge of angle alpha reflects an elastic
/// particle at most ceil(180 / alpha) times, so 8 covers wedges down to 22.5 degrees; what a
/// narrower one leaves heading in is taken by [`settle_velocity`], inelastically.
pub const CREASE_BOUNCES: u32 = 8;

/// A bounce in a crease or corner, as a particle at the point where the walls meet makes it:
/// off one wall it heads into, then off the next one the reflection sends it into, each with
/// its own restitution and rest rule (`respond` with no gravity), until it heads into none
/// (the wedge billiard). Each reflection leaves the wall it was made on, so in a crease the
/// next wall is the only one it can head into; at a corner they are taken in order.
#[inline(always)]
pub fn crease_bounces<T: Real>(
    rest_speed: T,
    lag: T,
    planes: &[Plane<T>],
    x: [T; 3],
    reach: T,
    mut v: V3<T>,
) -> V3<T> {
    for _ in 0..CREASE_BOUNCES {
        let Some(plane) = planes
            .iter()
            .find(|pl| pl.in_contact(x, reach) && v3(pl.normal).dot(v) < T::ZERO)
        else {
            break;
        };
        (v, _) = respond(rest_speed, lag, V3::zero(), plane, T::ZERO, v);
    }
    v
}

/// The velocity of a particle the resolution left within the contact band of two planes or
/// more (a crease or a corner): one still heading into a plane it rests on keeps only the
/// part the planes allow, the closest velocity of the cone of [`contact_support`],
/// inelastically (a projection onto a cone through zero never adds speed). With `rest`
/// (no plane bounced it), a plane that this would have it leave slower than its rest speed
/// ([`plan::lower::rest_speed`](crate::plan::lower::rest_speed) over 1 - r, as in `respond`) holds it
/// too, as the rest rule zeroes such speeds against one plane: in a crease of two planes the
/// particle keeps its velocity along their line only, at a corner none.
#[inline(always)]
pub fn settle_velocity<T: Real>(
    planes: &[Plane<T>],
    x: [T; 3],
    reach: T,
    v: V3<T>,
    rest: Option<T>,
) -> V3<T> {
    let settled = match contact_support(planes, x, reach, V3::zero(), v) {
        Support::Free => v,
        Support::One(k) => {
            let n = v3(planes[k].normal);
            v - n.dot(v) * n
        }
        Support::Two(i, j) => {
            let u = crease_line(&planes[i], &planes[j]);
            u.dot(v) * u
        }
        Support::Corner => return V3::zero(),
    };
    let Some(rest_speed) = rest else {
        return settled;
    };
    let mut held = [usize::MAX; 2];
    let mut count = 0;
    let mut creep = false;
    for (k, pl) in planes.iter().enumerate() {
        if !pl.in_contact(x, reach) {
            continue;
        }
        if count < 2 {
            held[count] = k;
        }
        count += 1;
        let out = v3(pl.normal).dot(settled);
        creep |= out > T::ZERO && out < rest_threshold(rest_speed, pl);
    }
    if !creep {
        settled
    } else if count == 2
        && v3(planes[held[0]].normal)
            .cross(v3(planes[held[1]].normal))
            .length()
            > T::from_f32(PARALLEL)
    {
        let u = crease_line(&planes[held[0]], &planes[held[1]]);
        u.dot(v) * u
    } else {
        V3::zero()
    }
}

/// The point nearest `x` on the line where planes i and j meet: x' = x - a n_i - b n_j with
/// n_i.x' = c_i and n_j.x' = c_j (their normals are unit), the 2 x 2 Gram system solved
/// directly. Planes too close to parallel (1 - (n_i.n_j)^2 <= 1e-6) meet nowhere near: the
/// particle is put onto j alone.
#[inline(always)]
pub fn onto_crease<T: Real>(pi: &Plane<T>, pj: &Plane<T>, x: V3<T>) -> V3<T> {
    let (ni, nj) = (v3(pi.normal), v3(pj.normal));
    let xa = x.to_array();
    let (di, dj) = (pi.depth(xa), pj.depth(xa));
    let cos = ni.dot(nj);
    let det = T::ONE - cos * cos;
    if det <= T::from_f32(1e-6) {
        return x - dj * nj;
    }
    let a = (di - cos * dj) / det;
    let b = (dj - cos * di) / det;
    x - (a * ni + b * nj)
}

/// The point nearest `x` where three planes meet, x - (a n_0 + b n_1 + c n_2) with
/// n_k.x' = c_k for each: the Gram system G (a, b, c) = (depths), by Cramer's rule; `None`
/// when their normals are too close to dependent (det G <= 1e-6) to meet in a point.
#[inline(always)]
pub fn corner_point<T: Real>(
    p0: &Plane<T>,
    p1: &Plane<T>,
    p2: &Plane<T>,
    x: V3<T>,
) -> Option<V3<T>> {
    let (n0, n1, n2) = (v3(p0.normal), v3(p1.normal), v3(p2.normal));
    let (g01, g02, g12) = (n0.dot(n1), n0.dot(n2), n1.dot(n2));
    let xa = x.to_array();
    let (d0, d1, d2) = (p0.depth(xa), p1.depth(xa), p2.depth(xa));
    // det [[1, g01, g02], [g01, 1, g12], [g02, g12, 1]].
    let det = T::ONE + T::from_f32(2.0) * g01 * g02 * g12 - g01 * g01 - g02 * g02 - g12 * g12;
    if det <= T::from_f32(1e-6) {
        return None;
    }
    let a = (d0 * (T::ONE - g12 * g12) - g01 * (d1 - g12 * d2) + g02 * (d1 * g12 - d2)) / det;
    let b = ((d1 - g12 * d2) - g01 * (d0 - g02 * d2) + g02 * (d0 * g12 - d1 * g02)) / det;
    let c = ((d2 - g12 * d1) - g02 * (d0 - g01 * d1) + g01 * (d0 * g12 - d2 * g01)) / det;
    Some(x - (a * n0 + b * n1 + c * n2))
}

/// The unit direction of the line where two planes meet, n_i x n_j / |n_i x n_j|.
#[inline(always)]
pub(super) fn crease_line<T: Real>(pi: &Plane<T>, pj: &Plane<T>) -> V3<T> {
    let line = v3(pi.normal).cross(v3(pj.normal));
    line / line.length()
}
