// Block descent's first guess (cpu::descent, descent_start): the state at the start of the
// step, x = x0: the iterate cg[i].p, the displacement x - x0, is zero.

@compute @workgroup_size(WORKGROUP_SIZE)
fn descent_start(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    cg[i].p = vec4<f32>(0.0);
}
