// For each plane a particle touches (plane_touches: N.x - c within the contact band) and
// presses into (N.F < 0): Coulomb friction with one coefficient, then the normal component of
// F is cancelled (cpu::apply_plane_contact). F_stop = -(F_t + m v_par / dt) would stop the
// tangential motion within the step; it is applied whole when |F_stop| <= k_f |N.F| (sticking),
// else the sliding friction k_f (N.F) v_par/|v_par| (against F_t when v_par = 0). An outward
// normal velocity v_n > 0 reduces the cancelled force by up to m v_n / dt (the plane does not
// hold a particle that leaves it, and stops rounding noise in v_n within a step).

@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(2) var<storage, read_write> forces: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> planes: array<Plane>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn apply_plane_contact(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let p = particles[i];
    let v = p.velocity;
    var total = forces[i].xyz;
    for (var k = 0u; k < params.plane_count; k++) {
        let plane = planes[k];
        if plane_touches(plane, p.position) {
            let n = plane.normal;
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
        }
    }
    forces[i] = vec4<f32>(total, 0.0);
}
