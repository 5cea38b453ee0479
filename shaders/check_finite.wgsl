// Flags the first step with a non-finite position or velocity and the lowest particle id in
// that step (cpu::check_finite). Tested by exponent bits, since `x != x` may be optimised away.
// `status` is declared in common.wgsl, since the passes that write particles read it.

@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(10) var<uniform> step_index: StepIndex;

fn non_finite(v: vec3<f32>) -> bool {
    let e = bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u);
    return any(e == vec3<u32>(0x7f800000u));
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn check_finite(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let p = particles[i];
    if non_finite(p.position) || non_finite(p.velocity) {
        let step = status.base_step + step_index.index;
        let first = atomicMin(&status.step, step);
        if first >= step {
            atomicMin(&status.particle, i);
        }
    }
}
