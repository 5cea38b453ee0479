// After the step, for each plane a particle touches (plane_touches): reflect an inward normal
// velocity with restitution about the speed it had when it crossed the plane,
// v_c = sqrt(u_n^2 - 2 g_n s) (s: how far past the plane the step took it; u = v + lag g, the
// velocity that matches the position, Integrator::velocity_lag), adding the lag back, or zero it below
// the plane's rest speed; then put the particle back on the plane, x -= (N.x - c) N. Later
// rounds settle a particle that one wall pushed into another onto the line where they meet,
// and take the lift out of its speed (cpu::resolve_plane_collisions, cpu::resolve_particle).

// cpu::respond: reflect v's normal component about one plane (energy-corrected by gravity g).
fn respond(g: vec3<f32>, plane: Plane, depth: f32, v: vec3<f32>) -> vec3<f32> {
    let n = plane.normal;
    let vn = dot(n, v);
    if vn >= 0.0 {
        return v;
    }
    let s = max(-depth, 0.0);
    let g_n = -dot(g, n);
    // The velocity that matches the position (Integrator::velocity_lag).
    let lag = params.velocity_lag * g_n;
    let un = vn - lag;
    let lift = 2.0 * g_n * s;
    var crossing: f32;
    if lift == 0.0 {
        crossing = -un;
    } else {
        crossing = sqrt(max(un * un - lift, 0.0));
    }
    let rest = params.rest_speed / (1.0 - min(plane.restitution, 0.95));
    if crossing < rest {
        return v - vn * n;
    }
    return v - vn * n + (plane.restitution * crossing + lag) * n;
}

// One particle's response to every plane after the step (cpu::resolve_particle).
fn resolve_particle(x_in: vec3<f32>, v_in: vec3<f32>) -> StageOut {
    let g = params.gravity;
    var x = x_in;
    var v = v_in;
    var last = 0xffffffffu;
    for (var k = 0u; k < params.plane_count; k++) {
        let plane = planes[k];
        if plane_touches(plane, x) {
            let depth = plane_depth(plane, x);
            v = respond(g, plane, depth, v);
            x -= depth * plane.normal;
            last = k;
        }
    }
    let rounds = select(1u, RESOLVE_ROUNDS, params.plane_count > 1u);
    for (var round = 1u; round < rounds; round++) {
        var j = 0xffffffffu;
        var depth = 0.0;
        for (var k = 0u; k < params.plane_count; k++) {
            let d = plane_depth(planes[k], x);
            if d < -plane_band(planes[k], x) && (j == 0xffffffffu || d < depth) {
                j = k;
                depth = d;
            }
        }
        if j == 0xffffffffu {
            break;
        }
        let pj = planes[j];
        let nj = pj.normal;
        let before = x;
        let no_gravity = vec3<f32>(0.0);
        if last == 0xffffffffu || last == j {
            v = respond(no_gravity, pj, depth, v);
            x -= depth * nj;
        } else {
            let pi = planes[last];
            let ni = pi.normal;
            let cos = dot(ni, nj);
            let det = 1.0 - cos * cos;
            v = respond(no_gravity, pj, depth, v);
            if det <= 1e-6 {
                x -= depth * nj;
            } else {
                let di = plane_depth(pi, x);
                let a = (di - cos * depth) / det;
                let b = (depth - cos * di) / det;
                x -= a * ni + b * nj;
                if dot(ni, v) < 0.0 {
                    var line = cross(ni, nj);
                    line = line / sqrt(dot(line, line));
                    v = dot(line, v) * line;
                }
            }
        }
        let lift = -dot(g, x - before);
        let speed2 = dot(v, v);
        if lift > 0.0 && speed2 > 0.0 {
            let half_speed2 = 0.5 * speed2;
            let keep = sqrt(max((half_speed2 - lift) / half_speed2, 0.0));
            v = keep * v;
        }
        last = j;
    }
    return StageOut(x, v);
}
