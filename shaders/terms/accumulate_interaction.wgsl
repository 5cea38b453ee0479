// [interaction]'s pair forces (cpu::terms::interaction): each particle sums over the
// neighbour walk (`grid/neighbours.wgsl`: the 27 cells around its own in a fixed order, each
// cell's ids ascending, a particle in a slot counted only for the cell it is in). Each pair force is
// computed from the lower id's side and negated on the other, so the two are exactly
// opposite. Other particles are read from `particles`, the stage's input, which no kernel of
// the stage writes.

fn soft_sphere_force(a: Particle, b: Particle) -> vec3<f32> {
    let r = a.position - b.position;
    let d2 = dot(r, r);
    if !(d2 > 0.0 && d2 < interaction.range2) {
        return vec3<f32>(0.0);
    }
    let d = sqrt(d2);
    let n = r / d;
    let closing = dot(a.velocity - b.velocity, n);
    return (interaction.stiffness * (interaction.range - d) - interaction.damping * closing) * n;
}

fn sph_force(a: Particle, b: Particle, da: vec2<f32>, db: vec2<f32>) -> vec3<f32> {
    let r = a.position - b.position;
    let d2 = dot(r, r);
    if !(d2 > 0.0 && d2 < interaction.range2) {
        return vec3<f32>(0.0);
    }
    let d = sqrt(d2);
    let n = r / d;
    let q = interaction.range - d;
    let mm = a.mass * b.mass;
    let rr = da.x * db.x;
    let pressure = mm * (da.y + db.y) / (2.0 * rr) * (interaction.grad_coeff * q * q);
    let viscous = interaction.viscosity * mm / rr * (interaction.lap_coeff * q);
    return pressure * n + viscous * (b.velocity - a.velocity);
}

fn pair_force(i: u32, j: u32) -> vec3<f32> {
    var a = i;
    var b = j;
    var sign = 1.0;
    if i > j {
        a = j;
        b = i;
        sign = -1.0;
    }
    var f: vec3<f32>;
    if interaction.kind == 1u {
        f = sph_force(particles[a], particles[b], density[a], density[b]);
    } else if interaction.kind == 2u {
        f = fluid_pair_force(fluid_of(a), fluid_of(b));
    } else {
        f = soft_sphere_force(particles[a], particles[b]);
    }
    return sign * f;
}

fn interaction_force(i: u32, me: Particle, f: vec3<f32>) -> vec3<f32> {
    var total = f;
    var walk = neighbours_of(i);
    var j = 0u;
    while next_neighbour(&walk, &j) {
        total += pair_force(i, j);
    }
    return total;
}
