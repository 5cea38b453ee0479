// Each particle gathers its own springs from its CSR row, in a fixed order and without
// atomics: F_i -= (ks (|d| - d0) + kd d'.d/|d|) d/|d|, d = x_i - x_j (cpu::accumulate_springs).

@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(2) var<storage, read_write> forces: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> spring_offsets: array<u32>;
@group(0) @binding(6) var<storage, read> spring_entries: array<SpringEntry>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn accumulate_springs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let me = particles[i];
    var total = forces[i].xyz;
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let e = spring_entries[k];
        let other = particles[e.other];
        let d = me.position - other.position;
        let len = sqrt(dot(d, d));
        if len > 0.0 {
            let dir = d / len;
            let ddot = me.velocity - other.velocity;
            let magnitude = e.ks * (len - e.rest_length) + e.kd * dot(ddot, dir);
            total -= magnitude * dir;
        }
    }
    forces[i] = vec4<f32>(total, 0.0);
}
