// A particle and a plane (layout::Plane): the signed distance, how far a step moves the
// particle, the contact band, touching and resting. The contact force and the collision
// response build on these; a scene with no plane has none of them.

// Contact band in units of EPSILON * (|x|_1 + |c|) (layout::CONTACT_BAND: why it is needed).
const CONTACT_BAND: f32 = 4.0;
const F32_EPSILON: f32 = 1.1920929e-7;

// Signed distance N.x - c of x from the plane, > 0 outside (layout::Plane::depth).
fn plane_depth(plane: Plane, x: vec3<f32>) -> f32 {
    let n = plane.normal;
    return n.x * x.x + n.y * x.y + n.z * x.z - plane.offset;
}

// How far a particle moves in a step of dt, in the band's 1-norm (layout::reach).
fn reach(dt: f32, v: vec3<f32>) -> f32 {
    return dt * (abs(v.x) + abs(v.y) + abs(v.z));
}

// The contact band at x for a particle that moves `r` a step (layout::Plane::band).
fn plane_band(plane: Plane, x: vec3<f32>, r: f32) -> f32 {
    return CONTACT_BAND * F32_EPSILON * (abs(x.x) + abs(x.y) + abs(x.z) + r + abs(plane.offset));
}

// A particle at x touches the plane: on it (within the contact band) or past it
// (layout::Plane::touches). The collision response acts on these.
fn plane_touches(plane: Plane, x: vec3<f32>, r: f32) -> bool {
    return plane_depth(plane, x) <= plane_band(plane, x, r);
}

// A particle at x rests on the plane: its depth is within the contact band on either side
// (layout::Plane::in_contact). The contact force acts on these only.
fn plane_in_contact(plane: Plane, x: vec3<f32>, r: f32) -> bool {
    return abs(plane_depth(plane, x)) <= plane_band(plane, x, r);
}
