// A particle's grid cell and its hash slot (cpu::grid::cell_of, slot_of): floor(x s) per
// axis with s = 1 / cell width (a multiplication, which WGSL rounds exactly, not x / h), and
// the cell's coordinates' bits times three primes, xor-ed, masked to the table.

fn cell_of(x: vec3<f32>) -> vec3<i32> {
    return vec3<i32>(floor(x * interaction.cell_scale));
}

fn slot_of(c: vec3<i32>) -> u32 {
    let u = bitcast<vec3<u32>>(c);
    return ((u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u)) & (interaction.slots - 1u);
}

