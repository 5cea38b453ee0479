// The response of a scene with one plane (cpu::resolve_particle with one plane): the plane's
// response where the particle touches it (collide/resolve_plane_collisions.wgsl), with no
// rounds after it, which need a second plane. IMPACT_TIME (contact = "impact_time") is the
// scene's, generated.

fn resolve_particle(x_in: vec3<f32>, v_in: vec3<f32>) -> StageOut {
    let plane = planes[0];
    var x = x_in;
    var v = v_in;
    if !plane_touches(plane, x, reach(params.dt, v_in)) {
        return StageOut(x, v);
    }
    let g = params.gravity;
    let depth = plane_depth(plane, x);
    var hit = Impact(x, v, false);
    if IMPACT_TIME {
        hit = impact(g, plane, depth, x, v);
    }
    if hit.hit {
        return StageOut(hit.x, hit.v);
    }
    v = respond(g, plane, depth, v).v;
    x -= depth * plane.normal;
    return StageOut(x, v);
}

// Whether resolve_particle may not return the particle as it is: its first test (a split
// kernel's free sweep defers the particles for which it holds, plan::Kernel::Free).
fn touches_a_plane(x: vec3<f32>, v: vec3<f32>) -> bool {
    return plane_touches(planes[0], x, reach(params.dt, v));
}
