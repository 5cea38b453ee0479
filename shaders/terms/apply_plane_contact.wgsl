// For each plane a particle rests on (plane_in_contact: N.x - c within the contact band) and
// presses into (N.F < 0): Coulomb friction with one coefficient, then the normal component of
// F is cancelled (cpu::apply_plane_contact). F_stop = -(F_t + m v_par / dt) would stop the
// tangential motion within the step; it is applied whole when |F_stop| <= k_f |N.F| (sticking),
// else the sliding friction k_f (N.F) v_par/|v_par| (against F_t when v_par = 0). An outward
// normal velocity v_n > 0 reduces the cancelled force by up to m v_n / dt (the plane does not
// hold a particle that leaves it, and stops rounding noise in v_n within a step).

// Coulomb friction with one coefficient, as a force to add (cpu::coulomb): `stop` whole when
// |stop| <= limit (sticking), else `limit` against `slide`, or along `stop` without one.
fn coulomb(stop: vec3<f32>, limit: f32, slide: vec3<f32>) -> vec3<f32> {
    let stop_len = sqrt(dot(stop, stop));
    let speed = sqrt(dot(slide, slide));
    if stop_len <= limit {
        return stop;
    } else if speed > 0.0 {
        return -((limit / speed) * slide);
    }
    return (limit / stop_len) * stop;
}

// One plane's contact on the accumulated force (cpu::plane_contact_force).
fn plane_contact_force(plane: Plane, p: Particle, total_in: vec3<f32>) -> vec3<f32> {
    var total = total_in;
    if !plane_in_contact(plane, p.position, reach(params.dt, p.velocity)) {
        return total;
    }
    let n = plane.normal;
    let v = p.velocity;
    let fn_ = dot(n, total);
    if fn_ < 0.0 {
        let tangential = total - fn_ * n;
        let v_n = dot(n, v);
        let v_par = v - v_n * n;
        let stop = -(tangential + (p.mass / params.dt) * v_par);
        var hold = -fn_;
        if v_n > 0.0 {
            hold = max(-fn_ - (p.mass / params.dt) * v_n, 0.0);
        }
        let limit = plane.friction * hold;
        total += coulomb(stop, limit, v_par);
        total -= fn_ * n;
        if v_n > 0.0 {
            total -= min((p.mass / params.dt) * v_n, -fn_) * n;
        }
    }
    return total;
}

// Two planes' contact in a crease (cpu::crease_contact_force).
fn crease_contact_force(pi: Plane, pj: Plane, lead: vec3<f32>, total_in: vec3<f32>) -> vec3<f32> {
    let ni = pi.normal;
    let nj = pj.normal;
    let line = cross(ni, nj);
    let u = line / sqrt(dot(line, line));
    let held = crease_point(ni, nj, u, total_in, plane_release(pi, lead), plane_release(pj, lead));
    let push = held - total_in;
    let cos = dot(ni, nj);
    let det = 1.0 - cos * cos;
    let ri = dot(ni, push);
    let rj = dot(nj, push);
    let n_i = max((ri - cos * rj) / det, 0.0);
    let n_j = max((rj - cos * ri) / det, 0.0);
    let lead_line = dot(u, lead) * u;
    let stop = -(dot(u, held) * u + lead_line);
    let limit = pi.friction * n_i + pj.friction * n_j;
    return held + coulomb(stop, limit, lead_line);
}

// Every plane's contact on one particle's force (cpu::contact_force): the planes that push,
// then one plane's contact, a crease's, or a corner's (the force cancelled whole).
// Free flight, the common case (no plane in contact), returns the force as it is: what
// contact_support finds then, without its square roots.
fn contact_force(p: Particle, total: vec3<f32>) -> vec3<f32> {
    let r = reach(params.dt, p.velocity);
    var near = false;
    for (var k = 0u; k < params.plane_count; k++) {
        if plane_in_contact(planes[k], p.position, r) {
            near = true;
        }
    }
    if !near {
        return total;
    }
    let lead = (p.mass / params.dt) * p.velocity;
    let s = contact_support(p.position, r, lead, total);
    if s.x == NO_PLANE {
        if s.y == NO_PLANE {
            return total;
        }
        return vec3<f32>(0.0);
    }
    if s.y == NO_PLANE {
        return plane_contact_force(planes[s.x], p, total);
    }
    return crease_contact_force(planes[s.x], planes[s.y], lead, total);
}
