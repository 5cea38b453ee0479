// wcsph's force from the planes as mirrored walls (engine::cpu::terms::fluid::walls_force_of):
// the images of the neighbours across the near planes, in the grid's order, then the
// particle's own, each pushing as a fluid particle would.

fn walls_force(i: u32, p: Particle, f: vec3<f32>) -> vec3<f32> {
    let me = fluid_of(i);
    let w = walls_near(me.x);
    var total = f;
    if w.count == 0u {
        return total;
    }
    let sets = 1u << w.count;
    var walk = neighbours_of(i);
    var j = 0u;
    while next_neighbour(&walk, &j) {
        let o = fluid_of(j);
        // An image is never nearer than the particle it mirrors.
        let r = me.x - o.x;
        let near_enough = dot(r, r) < interaction.range2;
        for (var s = 1u; s < select(1u, sets, near_enough); s += 1u) {
            if image_set(s) {
                let g = ghost(w, s, me, o);
                if g.m > 0.0 {
                    total += fluid_pair_force(me, g);
                }
            }
        }
    }
    for (var s = 1u; s < sets; s += 1u) {
        if image_set(s) {
            let g = ghost(w, s, me, me);
            if g.m > 0.0 {
                total += fluid_pair_force(me, g);
            }
        }
    }
    return total;
}
