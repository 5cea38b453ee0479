// The force a verlet step carries into the next, kept in `base[i].position`
// (cpu::load_forces, cpu::store_forces): stored after the additive terms of the closing kick's
// evaluation (before the plane contact, which acts on it again at the next step's state), and
// loaded in place of a cleared force by the next kick-drift.

fn stored_force(i: u32) -> vec3<f32> {
    return base[i].position;
}

fn store_force(i: u32, f: vec3<f32>) {
    base[i].position = f;
}
