// After the step, for each plane a particle touches (plane_touches): reflect an inward normal
// velocity with restitution about the speed it had when it crossed the plane,
// v_c = sqrt(u_n^2 - 2 g_n s) (s: how far past the plane the step took it; u = v + lag g, the
// velocity that matches the position, Integrator::velocity_lag), adding the lag back, or zero it below
// the plane's rest speed; then put the particle back on the plane, x -= (N.x - c) N
// (cpu::resolve_plane_collisions, cpu::resolve_particle). One plane's response is here; the
// particle's, over its planes, is collide/resolve_one_plane.wgsl or collide/resolve_planes.wgsl.

// cpu::respond: reflect v's normal component about one plane (energy-corrected by gravity g).
// The inward normal speed below which a contact rests instead of bouncing
// (cpu::rest_threshold).
fn rest_threshold(plane: Plane) -> f32 {
    return params.rest_speed / (1.0 - min(plane.restitution, 0.95));
}

// The response: the new velocity, and whether it bounced.
struct Response {
    v: vec3<f32>,
    bounced: bool,
}

fn respond(g: vec3<f32>, plane: Plane, depth: f32, v: vec3<f32>) -> Response {
    let n = plane.normal;
    let vn = dot(n, v);
    if vn >= 0.0 {
        return Response(v, false);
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
    let rest = rest_threshold(plane);
    let out = plane.restitution * crossing + lag;
    // A bounce that would not leave the plane is a rest (cpu::respond).
    if crossing < rest || out <= 0.0 {
        return Response(v - vn * n, false);
    }
    return Response(v - vn * n + out * n, true);
}

// contact = "impact_time": the response at the time the particle crossed the plane during the
// step, traced back along free flight under g (cpu::impact); `hit` false where the after-step
// response applies instead.
struct Impact {
    x: vec3<f32>,
    v: vec3<f32>,
    hit: bool,
}

fn impact(g: vec3<f32>, plane: Plane, depth: f32, x: vec3<f32>, v: vec3<f32>) -> Impact {
    let miss = Impact(x, v, false);
    let n = plane.normal;
    let u = v + params.velocity_lag * g;
    let un = dot(n, u);
    if depth >= 0.0 || un >= 0.0 {
        return miss;
    }
    let s = -depth;
    let an = dot(n, g);
    let vc = sqrt(max(un * un + 2.0 * an * s, 0.0));
    let tau = 2.0 * s / (vc - un);
    if tau > params.dt || vc < rest_threshold(plane) {
        return miss;
    }
    let kick = (1.0 + plane.restitution) * (un - an * tau);
    let lifted = depth - kick * tau;
    if un - kick <= 0.0 || lifted < 0.0 {
        return miss;
    }
    return Impact(x - (kick * tau) * n, v - kick * n, true);
}
