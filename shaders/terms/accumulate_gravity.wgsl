// F += m g (cpu::accumulate_gravity).

fn gravity_force(p: Particle, f: vec3<f32>) -> vec3<f32> {
    return f + p.mass * params.gravity;
}
