// For each plane a particle touches (plane_touches): reflect an inward normal velocity,
// v += -(1 + r)(N.v)N, or zero it below the plane's rest speed, then put the particle back on
// the plane, x -= (N.x - c) N (cpu::resolve_plane_collisions).

@group(0) @binding(1) var<storage, read_write> particles: array<Particle>;
@group(0) @binding(4) var<storage, read> planes: array<Plane>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn resolve_plane_collisions(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let p = particles[i];
    if p.inv_mass == 0.0 || halted() {
        return;
    }
    var x = p.position;
    var v = p.velocity;
    for (var k = 0u; k < params.plane_count; k++) {
        let plane = planes[k];
        let n = plane.normal;
        if plane_touches(plane, x) {
            let vn = dot(n, v);
            if vn < 0.0 {
                let rest = params.rest_speed / (1.0 - min(plane.restitution, 0.95));
                if -vn < rest {
                    v -= vn * n;
                } else {
                    v -= (1.0 + plane.restitution) * vn * n;
                }
            }
            x -= plane_depth(plane, x) * n;
        }
    }
    particles[i].position = x;
    particles[i].velocity = v;
}
