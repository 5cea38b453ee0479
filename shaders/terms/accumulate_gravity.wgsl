// F += m g (cpu::accumulate_gravity).

@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(2) var<storage, read_write> forces: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn accumulate_gravity(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let p = particles[i];
    forces[i] = vec4<f32>(forces[i].xyz + p.mass * params.gravity, 0.0);
}
