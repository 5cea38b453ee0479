// sph's density and pressure (cpu::interaction::density_of): the particle's own m W(0)
// first, then each neighbour closer than h (coincident ones included) in the grid's order.

fn poly6(d2: f32) -> f32 {
    let q = interaction.range2 - d2;
    return interaction.density_coeff * q * q * q;
}

fn density_of(i: u32, me: Particle) -> vec2<f32> {
    var rho = me.mass * poly6(0.0);
    var walk = neighbours_of(i);
    var j = 0u;
    while next_neighbour(&walk, &j) {
        let o = particles[j];
        let r = me.position - o.position;
        let d2 = dot(r, r);
        if d2 < interaction.range2 {
            rho += o.mass * poly6(d2);
        }
    }
    var excess = rho - interaction.rest_density;
    if interaction.negative_pressure == 0u {
        excess = max(excess, 0.0);
    }
    return vec2<f32>(rho, interaction.stiffness * excess);
}
