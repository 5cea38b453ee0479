// F += G M m (S - x) / (|S - x|^2 + eps^2)^(3/2); nothing within the minimum distance
// (cpu::accumulate_attractors).

@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(2) var<storage, read_write> forces: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> attractors: array<Attractor>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn accumulate_attractors(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let p = particles[i];
    var total = forces[i].xyz;
    for (var k = 0u; k < params.attractor_count; k++) {
        let a = attractors[k];
        let r = a.center - p.position;
        let r2 = dot(r, r);
        if r2 > a.min_distance2 {
            let s2 = r2 + a.softening2;
            let inv = 1.0 / (s2 * sqrt(s2));
            total += (a.gm * p.mass * inv) * r;
        }
    }
    forces[i] = vec4<f32>(total, 0.0);
}
