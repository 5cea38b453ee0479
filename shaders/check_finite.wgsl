// Flags the first step with a non-finite position or velocity and the lowest particle id in
// that step (cpu::check_finite). Tested by exponent bits, since `x != x` may be optimised away.

fn non_finite(v: vec3<f32>) -> bool {
    let e = bitcast<vec3<u32>>(v) & vec3<u32>(0x7f800000u);
    return any(e == vec3<u32>(0x7f800000u));
}

fn flag_non_finite(i: u32, p: Particle) {
    if non_finite(p.position) || non_finite(p.velocity) {
        let step = status.base_step + step_index.index;
        let first = atomicMin(&status.step, step);
        if first >= step {
            atomicMin(&status.particle, i);
        }
    }
}
