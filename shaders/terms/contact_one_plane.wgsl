// The contact of a scene with one plane (cpu::contact_force with one plane): the general
// search (terms/contact_planes.wgsl) with its loops of one and without what needs a second
// plane. Free (the plane does not hold the particle against the force): the force as it is;
// held: the plane's contact (terms/apply_plane_contact.wgsl); neither, which only a force
// pressing at less than its own length into the plane can reach in rounding: none.

fn contact_force(p: Particle, total: vec3<f32>) -> vec3<f32> {
    let plane = planes[0];
    let r = reach(params.dt, p.velocity);
    if !plane_in_contact(plane, p.position, r) {
        return total;
    }
    let lead = (p.mass / params.dt) * p.velocity;
    let slack = CONE_SLACK * (sqrt(dot(total, total)) + sqrt(dot(lead, lead)));
    if !(dot(plane.normal, total) < -plane_release(plane, lead) - slack) {
        return total;
    }
    // The force less its push into the plane beyond the release, if the plane holds that.
    let fi = dot(plane.normal, total) + plane_release(plane, lead);
    let held = total - fi * plane.normal;
    if fi < 0.0 && !(dot(plane.normal, held) < -plane_release(plane, lead) - slack)
        && dot(total, total) >= fi * fi {
        return plane_contact_force(plane, p, total);
    }
    return vec3<f32>(0.0);
}

// Whether contact_force may not return the force as it is: its first test (a split kernel's
// free sweep defers the particles for which it holds, plan::Kernel::Free).
fn held_by_a_plane(p: Particle) -> bool {
    return plane_in_contact(planes[0], p.position, reach(params.dt, p.velocity));
}
