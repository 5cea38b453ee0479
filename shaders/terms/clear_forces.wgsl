// F = 0 for every particle (cpu::clear_forces).

@group(0) @binding(2) var<storage, read_write> forces: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn clear_forces(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    forces[i] = vec4<f32>(0.0);
}
