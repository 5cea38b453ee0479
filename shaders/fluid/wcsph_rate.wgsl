// wcsph's density rate (engine::cpu::terms::fluid::Sums::rate_of): the continuity equation
// with Fourtakas et al.'s density diffusion, over the neighbours in the grid's order, each
// followed by its images across the near planes, then the particle's own images.

// `sum` plus the rate terms of o's images within the range of me, one by one (none when o
// itself is beyond it: an image is never nearer than the particle it mirrors).
fn images_rate(w: Walls, me: Fluid, o: Fluid, sum: f32) -> f32 {
    var rate = sum;
    let r = me.x - o.x;
    if dot(r, r) >= interaction.range2 {
        return rate;
    }
    for (var s = 1u; s < (1u << w.count); s += 1u) {
        if image_set(s) {
            let g = ghost(w, s, me, o);
            if g.m > 0.0 {
                rate += fluid_rate_term(me, g);
            }
        }
    }
    return rate;
}

fn density_rate_of(i: u32) -> f32 {
    let me = fluid_of(i);
    let w = walls_near(me.x);
    var rate = 0.0;
    var walk = neighbours_of(i);
    var j = 0u;
    while next_neighbour(&walk, &j) {
        let o = fluid_of(j);
        rate = images_rate(w, me, o, rate + fluid_rate_term(me, o));
    }
    return images_rate(w, me, me, rate);
}
