// Which planes hold a particle against a force or a velocity (cpu::contact_support): the
// planes it rests on allow any F with N_k.F >= 0 for each, a cone, and what they leave is
// the point of that cone closest to F. The contact force (terms/apply_plane_contact.wgsl)
// and the crease settling of the collision response (collide/resolve_plane_collisions.wgsl)
// both use it.

// Parallel-normal limit of the support search (cpu::PARALLEL); its feasibility slack
// (CONE_SLACK) and each plane's release are the one-plane contact's
// (terms/apply_plane_contact.wgsl).
const PARALLEL: f32 = 1e-3;
const NO_PLANE: u32 = 0xffffffffu;

// The point of the line where two planes meet, as a force (cpu::crease_point).
fn crease_point(ni: vec3<f32>, nj: vec3<f32>, u: vec3<f32>, total: vec3<f32>, bi: f32, bj: f32) -> vec3<f32> {
    let cos = dot(ni, nj);
    let det = 1.0 - cos * cos;
    let a = (cos * bj - bi) / det;
    let b = (cos * bi - bj) / det;
    return dot(u, total) * u + a * ni + b * nj;
}

// f presses into no plane the particle rests on beyond that plane's release (and the slack).
// (No early return from inside the loop: on GL llvmpipe that returned wrong results when
// the threads of a workgroup took different branches; Vulkan lavapipe was right.)
fn contact_feasible(x: vec3<f32>, r: f32, lead: vec3<f32>, f: vec3<f32>, slack: f32) -> bool {
    var ok = true;
    for (var k = 0u; k < PLANE_COUNT; k++) {
        let plane = planes[k];
        if plane_in_contact(plane, x, r) && dot(plane.normal, f) < -plane_release(plane, lead) - slack {
            ok = false;
        }
    }
    return ok;
}

// The planes that push (cpu::contact_support): (NO_PLANE, NO_PLANE) free, (k, NO_PLANE) one
// plane, (i, j) a crease, (NO_PLANE, 0) a corner.
fn contact_support(x: vec3<f32>, r: f32, lead: vec3<f32>, total: vec3<f32>) -> vec2<u32> {
    let slack = CONE_SLACK * (sqrt(dot(total, total)) + sqrt(dot(lead, lead)));
    if contact_feasible(x, r, lead, total, slack) {
        return vec2<u32>(NO_PLANE, NO_PLANE);
    }
    var best = vec2<u32>(NO_PLANE, 0u);
    var found = false;
    var best_d = 0.0;
    for (var i = 0u; i < PLANE_COUNT; i++) {
        let pi = planes[i];
        let fi = dot(pi.normal, total) + plane_release(pi, lead);
        if plane_in_contact(pi, x, r) && fi < 0.0 {
            let d = fi * fi;
            if !found || d < best_d {
                if contact_feasible(x, r, lead, total - fi * pi.normal, slack) {
                    best = vec2<u32>(i, NO_PLANE);
                    found = true;
                    best_d = d;
                }
            }
        }
    }
    for (var i = 0u; i < PLANE_COUNT; i++) {
        let pi = planes[i];
        let in_i = plane_in_contact(pi, x, r);
        for (var j = i + 1u; j < PLANE_COUNT; j++) {
            let pj = planes[j];
            if in_i && plane_in_contact(pj, x, r) {
                let line = cross(pi.normal, pj.normal);
                let len = sqrt(dot(line, line));
                if len > PARALLEL {
                    let f = crease_point(pi.normal, pj.normal, line / len, total, plane_release(pi, lead), plane_release(pj, lead));
                    let off = total - f;
                    let d = dot(off, off);
                    if !found || d < best_d {
                        if contact_feasible(x, r, lead, f, slack) {
                            best = vec2<u32>(i, j);
                            found = true;
                            best_d = d;
                        }
                    }
                }
            }
        }
    }
    if !found || !(dot(total, total) >= best_d) {
        return vec2<u32>(NO_PLANE, 0u);
    }
    return best;
}
