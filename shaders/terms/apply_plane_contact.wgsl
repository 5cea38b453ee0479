// For each plane a particle rests on (plane_in_contact: N.x - c within the contact band) and
// presses into (N.F < 0): Coulomb friction with one coefficient, then the normal component of
// F is cancelled (cpu::apply_plane_contact). F_stop = -(F_t + m v_par / dt) would stop the
// tangential motion within the step; it is applied whole when |F_stop| <= k_f |N.F| (sticking),
// else the sliding friction k_f (N.F) v_par/|v_par| (against F_t when v_par = 0). An outward
// normal velocity v_n > 0 reduces the cancelled force by up to m v_n / dt (the plane does not
// hold a particle that leaves it, and stops rounding noise in v_n within a step).

// Feasibility slack of the contact (cpu::CONE_SLACK): how far past a plane's release a force
// may press and still count as held.
const CONE_SLACK: f32 = 1e-5;

// The release b = max(n.lead, 0) of one plane (cpu::release): the part of the momentum
// force m v / dt leaving the plane that the contact does not hold back.
fn plane_release(plane: Plane, lead: vec3<f32>) -> f32 {
    return max(dot(plane.normal, lead), 0.0);
}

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
