// F += G M m (S - x) / (|S - x|^2 + eps^2)^(3/2); nothing within the minimum distance
// (cpu::accumulate_attractors).

fn attractor_force(p: Particle, f: vec3<f32>) -> vec3<f32> {
    var total = f;
    for (var k = 0u; k < params.attractor_count; k++) {
        let a = attractors[k];
        let r = a.center - p.position;
        let r2 = dot(r, r);
        if r2 > a.min_distance2 {
            let s2 = r2 + a.softening2;
            let inv = 1.0 / (s2 * sqrt(s2));
            total += (a.gm * p.mass * inv) * r;
        }
    }
    return total;
}
