// F = 0 at the start of every stage (cpu::clear_forces): the force a stage's terms add to.

fn cleared_force() -> vec3<f32> {
    return vec3<f32>(0.0);
}
