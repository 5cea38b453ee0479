// The response of a scene with two planes or more (cpu::resolve_particle): each plane the
// particle touches in turn, then rounds that settle a particle one wall pushed into another
// onto the line where they meet (or the corner of three), taking the lift out of its speed,
// and the joint velocity of a particle left in a crease or a corner. PLANE_COUNT and
// IMPACT_TIME (contact = "impact_time") are the scene's, generated.

// Rounds of the plane resolution in a crease (cpu::RESOLVE_ROUNDS).
const RESOLVE_ROUNDS: u32 = 4u;

// One particle's response to every plane after the step (cpu::resolve_particle).
fn resolve_particle(x_in: vec3<f32>, v_in: vec3<f32>) -> StageOut {
    let g = params.gravity;
    var x = x_in;
    var v = v_in;
    let r = reach(params.dt, v_in);
    var bounced = false;
    var kept = 1.0;
    var last = 0xffffffffu;
    var prev = 0xffffffffu;
    for (var k = 0u; k < PLANE_COUNT; k++) {
        let plane = planes[k];
        if plane_touches(plane, x, r) {
            let depth = plane_depth(plane, x);
            var hit = Impact(x, v, false);
            if IMPACT_TIME {
                hit = impact(g, plane, depth, x, v);
            }
            if hit.hit {
                x = hit.x;
                v = hit.v;
                bounced = true;
            } else {
                let response = respond(g, plane, depth, v);
                v = response.v;
                bounced = bounced || response.bounced;
                x -= depth * plane.normal;
            }
            prev = last;
            last = k;
        }
    }
    if last == 0xffffffffu {
        // No plane touched: none is deeper than its band and none in contact (cpu).
        return StageOut(x, v);
    }
    for (var round = 1u; round < RESOLVE_ROUNDS; round++) {
        var j = 0xffffffffu;
        var depth = 0.0;
        for (var k = 0u; k < PLANE_COUNT; k++) {
            let d = plane_depth(planes[k], x);
            if d < -plane_band(planes[k], x, r) && (j == 0xffffffffu || d < depth) {
                j = k;
                depth = d;
            }
        }
        if j == 0xffffffffu {
            break;
        }
        let pj = planes[j];
        let before = x;
        let no_gravity = vec3<f32>(0.0);
        let response = respond(no_gravity, pj, depth, v);
        v = response.v;
        bounced = bounced || response.bounced;
        let pi = planes[last];
        var corner = CornerPoint(false, x);
        if prev != 0xffffffffu && prev != j {
            corner = corner_point(planes[prev], pi, pj, x);
        }
        if corner.found {
            x = corner.x;
        } else {
            x = onto_crease(pi, pj, x);
        }
        let lift = -dot(g, x - before);
        let speed2 = dot(v, v);
        if lift > 0.0 && speed2 > 0.0 {
            let half_speed2 = 0.5 * speed2;
            let keep = sqrt(max((half_speed2 - lift) / half_speed2, 0.0));
            v = keep * v;
            kept *= keep;
        }
        prev = last;
        last = j;
    }
    // Resting against two planes or more with no bounce: the joint response starts from the
    // incoming velocity (cpu::resolve_particle, cpu::settle_velocity).
    var touching = 0u;
    for (var k = 0u; k < PLANE_COUNT; k++) {
        if plane_in_contact(planes[k], x, r) {
            touching += 1u;
        }
    }
    if touching < 2u {
        return StageOut(x, v);
    }
    if bounced {
        return StageOut(x, settle_velocity(x, r, crease_bounces(x, r, v), false));
    }
    return StageOut(x, settle_velocity(x, r, kept * v_in, true));
}

// A bounce in a crease or corner (cpu::crease_bounces): off the first plane in contact the
// velocity heads into, plainly reflected, CREASE_BOUNCES times at most. No early exit from
// the loops (see plane_support.wgsl): a reflection that finds no plane changes nothing.
const CREASE_BOUNCES: u32 = 8u;

fn crease_bounces(x: vec3<f32>, r: f32, v_in: vec3<f32>) -> vec3<f32> {
    var v = v_in;
    let no_gravity = vec3<f32>(0.0);
    for (var bounce = 0u; bounce < CREASE_BOUNCES; bounce++) {
        var into = 0xffffffffu;
        for (var k = 0u; k < PLANE_COUNT; k++) {
            if into == 0xffffffffu && plane_in_contact(planes[k], x, r)
                && dot(planes[k].normal, v) < 0.0 {
                into = k;
            }
        }
        if into != 0xffffffffu {
            v = respond(no_gravity, planes[into], 0.0, v).v;
        }
    }
    return v;
}

// The point nearest x on the line where two planes meet, or on pj alone when they are too
// close to parallel (cpu::onto_crease).
fn onto_crease(pi: Plane, pj: Plane, x: vec3<f32>) -> vec3<f32> {
    let ni = pi.normal;
    let nj = pj.normal;
    let di = plane_depth(pi, x);
    let dj = plane_depth(pj, x);
    let cos = dot(ni, nj);
    let det = 1.0 - cos * cos;
    if det <= 1e-6 {
        return x - dj * nj;
    }
    let a = (di - cos * dj) / det;
    let b = (dj - cos * di) / det;
    return x - (a * ni + b * nj);
}

// The point nearest x where three planes meet, if their normals are independent enough
// (cpu::corner_point).
struct CornerPoint {
    found: bool,
    x: vec3<f32>,
}

fn corner_point(p0: Plane, p1: Plane, p2: Plane, x: vec3<f32>) -> CornerPoint {
    let n0 = p0.normal;
    let n1 = p1.normal;
    let n2 = p2.normal;
    let g01 = dot(n0, n1);
    let g02 = dot(n0, n2);
    let g12 = dot(n1, n2);
    let d0 = plane_depth(p0, x);
    let d1 = plane_depth(p1, x);
    let d2 = plane_depth(p2, x);
    let det = 1.0 + 2.0 * g01 * g02 * g12 - g01 * g01 - g02 * g02 - g12 * g12;
    if det <= 1e-6 {
        return CornerPoint(false, x);
    }
    let a = (d0 * (1.0 - g12 * g12) - g01 * (d1 - g12 * d2) + g02 * (d1 * g12 - d2)) / det;
    let b = ((d1 - g12 * d2) - g01 * (d0 - g02 * d2) + g02 * (d0 * g12 - d1 * g02)) / det;
    let c = ((d2 - g12 * d1) - g02 * (d0 - g01 * d1) + g01 * (d0 * g12 - d2 * g01)) / det;
    return CornerPoint(true, x - (a * n0 + b * n1 + c * n2));
}

// The unit direction of the line where two planes meet (cpu::crease_line).
fn crease_line(pi: Plane, pj: Plane) -> vec3<f32> {
    let line = cross(pi.normal, pj.normal);
    return line / sqrt(dot(line, line));
}

// The velocity of a particle left in a crease or corner (cpu::settle_velocity): the closest
// one the planes allow, and with `rest`, held on the crease line (or stopped at a corner)
// where it would leave a plane slower than that plane's rest speed.
fn settle_velocity(x: vec3<f32>, r: f32, v: vec3<f32>, rest: bool) -> vec3<f32> {
    let s = contact_support(x, r, vec3<f32>(0.0), v);
    var settled = v;
    if s.x == NO_PLANE {
        if s.y != NO_PLANE {
            return vec3<f32>(0.0);
        }
    } else if s.y == NO_PLANE {
        let n = planes[s.x].normal;
        settled = v - dot(n, v) * n;
    } else {
        let u = crease_line(planes[s.x], planes[s.y]);
        settled = dot(u, v) * u;
    }
    if !rest {
        return settled;
    }
    var held0 = NO_PLANE;
    var held1 = NO_PLANE;
    var count = 0u;
    var creep = false;
    for (var k = 0u; k < PLANE_COUNT; k++) {
        let pl = planes[k];
        if plane_in_contact(pl, x, r) {
            if count == 0u {
                held0 = k;
            } else if count == 1u {
                held1 = k;
            }
            count += 1u;
            let out = dot(pl.normal, settled);
            creep = creep || (out > 0.0 && out < rest_threshold(pl));
        }
    }
    if !creep {
        return settled;
    }
    if count == 2u {
        let line = cross(planes[held0].normal, planes[held1].normal);
        if sqrt(dot(line, line)) > PARALLEL {
            let u = crease_line(planes[held0], planes[held1]);
            return dot(u, v) * u;
        }
    }
    return vec3<f32>(0.0);
}

// Whether resolve_particle may not return the particle as it is: its first loop touches some
// plane (x changes only once one is touched; a split kernel's free sweep defers the particles
// for which it holds, plan::Kernel::Free).
fn touches_a_plane(x: vec3<f32>, v: vec3<f32>) -> bool {
    let r = reach(params.dt, v);
    var touches = false;
    for (var k = 0u; k < PLANE_COUNT; k++) {
        if plane_touches(planes[k], x, r) {
            touches = true;
        }
    }
    return touches;
}
