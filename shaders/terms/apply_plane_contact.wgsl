// For each plane a particle rests on (plane_in_contact: N.x - c within the contact band) and
// presses into (N.F < 0): Coulomb friction with one coefficient, then the normal component of
// F is cancelled (cpu::apply_plane_contact). F_stop = -(F_t + m v_par / dt) would stop the
// tangential motion within the step; it is applied whole when |F_stop| <= k_f |N.F| (sticking),
// else the sliding friction k_f (N.F) v_par/|v_par| (against F_t when v_par = 0). An outward
// normal velocity v_n > 0 reduces the cancelled force by up to m v_n / dt (the plane does not
// hold a particle that leaves it, and stops rounding noise in v_n within a step).

// One plane's contact on the accumulated force (cpu::plane_contact_force).
fn plane_contact_force(plane: Plane, p: Particle, total_in: vec3<f32>) -> vec3<f32> {
    var total = total_in;
    if !plane_in_contact(plane, p.position) {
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
        let limit = plane.friction * -fn_;
        let stop_len = sqrt(dot(stop, stop));
        let speed = sqrt(dot(v_par, v_par));
        if stop_len <= limit {
            total += stop;
        } else if speed > 0.0 {
            total -= (limit / speed) * v_par;
        } else {
            total += (limit / stop_len) * stop;
        }
        total -= fn_ * n;
        if v_n > 0.0 {
            total -= min((p.mass / params.dt) * v_n, -fn_) * n;
        }
    }
    return total;
}

// Feasibility slack and parallel-normal limit of the support search (cpu::CONE_SLACK,
// cpu::PARALLEL).
const CONE_SLACK: f32 = 1e-5;
const PARALLEL: f32 = 1e-3;
const NO_PLANE: u32 = 0xffffffffu;

// The force presses into no plane the particle rests on (within the slack).
fn contact_feasible(x: vec3<f32>, f: vec3<f32>, slack: f32) -> bool {
    for (var k = 0u; k < params.plane_count; k++) {
        let plane = planes[k];
        if plane_in_contact(plane, x) && dot(plane.normal, f) < -slack {
            return false;
        }
    }
    return true;
}

// The planes that push (cpu::contact_support): (NO_PLANE, NO_PLANE) free, (k, NO_PLANE) one
// plane, (i, j) a crease, (NO_PLANE, 0) a corner.
fn contact_support(x: vec3<f32>, total: vec3<f32>) -> vec2<u32> {
    let slack = CONE_SLACK * sqrt(dot(total, total));
    if contact_feasible(x, total, slack) {
        return vec2<u32>(NO_PLANE, NO_PLANE);
    }
    var best = vec2<u32>(NO_PLANE, 0u);
    var found = false;
    var best_d = 0.0;
    for (var i = 0u; i < params.plane_count; i++) {
        let pi = planes[i];
        let fi = dot(pi.normal, total);
        if !plane_in_contact(pi, x) || fi >= 0.0 {
            continue;
        }
        let d = fi * fi;
        if (!found || d < best_d) && contact_feasible(x, total - fi * pi.normal, slack) {
            best = vec2<u32>(i, NO_PLANE);
            found = true;
            best_d = d;
        }
    }
    for (var i = 0u; i < params.plane_count; i++) {
        let pi = planes[i];
        if !plane_in_contact(pi, x) {
            continue;
        }
        for (var j = i + 1u; j < params.plane_count; j++) {
            let pj = planes[j];
            if !plane_in_contact(pj, x) {
                continue;
            }
            let line = cross(pi.normal, pj.normal);
            let len = sqrt(dot(line, line));
            if len <= PARALLEL {
                continue;
            }
            let u = line / len;
            let along = dot(u, total);
            let d = dot(total, total) - along * along;
            if (!found || d < best_d) && contact_feasible(x, along * u, slack) {
                best = vec2<u32>(i, j);
                found = true;
                best_d = d;
            }
        }
    }
    if !found || !(dot(total, total) >= best_d) {
        return vec2<u32>(NO_PLANE, 0u);
    }
    return best;
}

// Two planes' contact in a crease (cpu::crease_contact_force).
fn crease_contact_force(pi: Plane, pj: Plane, p: Particle, total_in: vec3<f32>) -> vec3<f32> {
    let ni = pi.normal;
    let nj = pj.normal;
    let line = cross(ni, nj);
    let u = line / sqrt(dot(line, line));
    let along = dot(u, total_in) * u;
    let push = along - total_in;
    let cos = dot(ni, nj);
    let det = 1.0 - cos * cos;
    let ri = dot(ni, push);
    let rj = dot(nj, push);
    let n_i = max((ri - cos * rj) / det, 0.0);
    let n_j = max((rj - cos * ri) / det, 0.0);
    let v = p.velocity;
    let v_line = dot(u, v) * u;
    let m_dt = p.mass / params.dt;
    let stop = -(along + m_dt * v_line);
    let limit = pi.friction * n_i + pj.friction * n_j;
    let stop_len = sqrt(dot(stop, stop));
    let speed = sqrt(dot(v_line, v_line));
    var total = along;
    if stop_len <= limit {
        total += stop;
    } else if speed > 0.0 {
        total -= (limit / speed) * v_line;
    } else {
        total += (limit / stop_len) * stop;
    }
    let vi = dot(ni, v);
    let vj = dot(nj, v);
    if vi > 0.0 {
        total -= min(m_dt * vi, n_i) * ni;
    }
    if vj > 0.0 {
        total -= min(m_dt * vj, n_j) * nj;
    }
    return total;
}

// Every plane's contact on one particle's force (cpu::contact_force): the planes that push,
// then one plane's contact, a crease's, or a corner's (the force cancelled whole).
fn contact_force(p: Particle, total: vec3<f32>) -> vec3<f32> {
    let s = contact_support(p.position, total);
    if s.x == NO_PLANE {
        if s.y == NO_PLANE {
            return total;
        }
        return vec3<f32>(0.0);
    }
    if s.y == NO_PLANE {
        return plane_contact_force(planes[s.x], p, total);
    }
    return crease_contact_force(planes[s.x], planes[s.y], p, total);
}
