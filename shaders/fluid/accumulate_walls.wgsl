// wcsph's force from the planes as mirrored walls (engine::cpu::terms::fluid::Sums::walls_force_of):
// the images of the neighbours across the near planes, in the grid's order, then the
// particle's own, each pushing as a fluid particle would.

// `sum` plus the force on me from each of o's images within its range, one by one (none when
// o itself is beyond it: an image is never nearer than the particle it mirrors).
fn images_force(w: Walls, me: Fluid, o: Fluid, sum: vec3<f32>) -> vec3<f32> {
    var total = sum;
    let r = me.x - o.x;
    if dot(r, r) >= interaction.range2 {
        return total;
    }
    for (var s = 1u; s < (1u << w.count); s += 1u) {
        if image_set(s) {
            let g = ghost(w, s, me, o);
            if g.m > 0.0 {
                total += fluid_pair_force(me, g);
            }
        }
    }
    return total;
}

fn walls_force(i: u32, p: Particle, f: vec3<f32>) -> vec3<f32> {
    let me = fluid_of(i);
    let w = walls_near(me.x);
    var total = f;
    if w.count == 0u {
        return total;
    }
    var walk = neighbours_of(i);
    var j = 0u;
    while next_neighbour(&walk, &j) {
        total = images_force(w, me, fluid_of(j), total);
    }
    return images_force(w, me, me, total);
}
