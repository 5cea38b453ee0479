// F += kd (V - v) (cpu::accumulate_drag).

fn drag_force(p: Particle, f: vec3<f32>) -> vec3<f32> {
    return f + params.drag_kd * (params.wind - p.velocity);
}
