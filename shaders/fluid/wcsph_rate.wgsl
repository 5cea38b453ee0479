// wcsph's density rate (engine::cpu::terms::fluid::rate_of): the continuity equation with
// Fourtakas et al.'s density diffusion, over the neighbours in the grid's order, each
// followed by its images across the near planes, then the particle's own images.

fn density_rate_of(i: u32) -> f32 {
    let me = fluid_of(i);
    let w = walls_near(me.x);
    let sets = 1u << w.count;
    var rate = 0.0;
    var walk = neighbours_of(i);
    var j = 0u;
    while next_neighbour(&walk, &j) {
        let o = fluid_of(j);
        // An image is never nearer than the particle it mirrors.
        let r = me.x - o.x;
        let near_enough = dot(r, r) < interaction.range2;
        rate += fluid_rate_term(me, o);
        for (var s = 1u; s < select(1u, sets, near_enough); s += 1u) {
            if image_set(s) {
                let g = ghost(w, s, me, o);
                if g.m > 0.0 {
                    rate += fluid_rate_term(me, g);
                }
            }
        }
    }
    for (var s = 1u; s < sets; s += 1u) {
        if image_set(s) {
            let g = ghost(w, s, me, me);
            if g.m > 0.0 {
                rate += fluid_rate_term(me, g);
            }
        }
    }
    return rate;
}
