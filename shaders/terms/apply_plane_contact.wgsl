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

// Every plane's contact on one particle's force, with the crease rounds (cpu::contact_force).
fn contact_force(p: Particle, total_in: vec3<f32>) -> vec3<f32> {
    var total = total_in;
    var last = 0xffffffffu;
    for (var k = 0u; k < params.plane_count; k++) {
        let plane = planes[k];
        if plane_in_contact(plane, p.position) && dot(plane.normal, total) < 0.0 {
            last = k;
        }
        total = plane_contact_force(plane, p, total);
    }
    // The crease rounds need two planes (cpu::contact_force finds nothing to do with one).
    let rounds = select(1u, RESOLVE_ROUNDS, params.plane_count > 1u);
    for (var round = 1u; round < rounds; round++) {
        var j = 0xffffffffu;
        var worst = 0.0;
        for (var k = 0u; k < params.plane_count; k++) {
            let plane = planes[k];
            let fn_ = dot(plane.normal, total);
            if k != last && plane_in_contact(plane, p.position) && fn_ < 0.0 && (j == 0xffffffffu || fn_ < worst) {
                j = k;
                worst = fn_;
            }
        }
        if j == 0xffffffffu {
            break;
        }
        let nj = planes[j].normal;
        if last == 0xffffffffu {
            total -= worst * nj;
        } else {
            let line = cross(planes[last].normal, nj);
            let len = sqrt(dot(line, line));
            if len > 1e-3 {
                let unit = line / len;
                total = dot(unit, total) * unit;
            } else {
                total -= worst * nj;
            }
        }
        last = j;
    }
    return total;
}
