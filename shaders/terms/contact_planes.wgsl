// The contact of a scene with two planes or more (cpu::contact_force): the planes that push
// (collide/plane_support.wgsl), then one plane's contact (terms/apply_plane_contact.wgsl), a
// crease's, or a corner's. PLANE_COUNT is the scene's, generated.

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
    for (var k = 0u; k < PLANE_COUNT; k++) {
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

// Whether contact_force may not return the force as it is: its first test, some plane in
// contact (a split kernel's free sweep defers the particles for which it holds,
// plan::Kernel::Free).
fn held_by_a_plane(p: Particle) -> bool {
    let r = reach(params.dt, p.velocity);
    var near = false;
    for (var k = 0u; k < PLANE_COUNT; k++) {
        if plane_in_contact(planes[k], p.position, r) {
            near = true;
        }
    }
    return near;
}
