// Block descent's result (cpu::descent, descent_finish): dv = (x - x0) / h - v0 for the
// integrate pass (zero for a pinned particle).

@compute @workgroup_size(WORKGROUP_SIZE)
fn descent_finish(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let me = particles[i];
    var dv = vec3<f32>(0.0);
    if !(PINNED && me.inv_mass == 0.0) {
        dv = (1.0 / params.dt) * cg[i].p.xyz - me.velocity;
    }
    cg[i].dv = vec4<f32>(dv, 0.0);
}
