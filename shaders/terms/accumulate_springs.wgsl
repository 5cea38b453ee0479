// Each particle gathers its own springs from its CSR row, in a fixed order and without
// atomics: F_i -= (ks (|d| - d0) + kd d'.d/|d|) d/|d|, d = x_i - x_j (cpu::accumulate_springs).
// The other ends are read from `particles`, the stage's input state, which no kernel of the
// stage writes (a fused kernel writes `particles_out`).

fn spring_force(i: u32, me: Particle, f: vec3<f32>) -> vec3<f32> {
    var total = f;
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
            total += -(magnitude * dir);
        }
    }
    return total;
}
