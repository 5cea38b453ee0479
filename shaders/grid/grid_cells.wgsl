// A particle's grid cell and its hash slot (cpu::grid::cell_of, slot_of): floor(x s) per
// axis with s = 1 / cell width (a multiplication, which WGSL rounds exactly, not x / h), and
// the cell's block (8 x 8 x 8 cells, coordinates shifted right by 3, arithmetically: cpu::grid::BLOCK_BITS) hashed
// with three primes, xor-ed, shifted up nine bits, the cell's place in its block (x fastest)
// in the low nine, masked to the table: a block's cells take 512 consecutive slots.

fn cell_of(x: vec3<f32>) -> vec3<i32> {
    return vec3<i32>(floor(x * interaction.cell_scale));
}

fn slot_of(c: vec3<i32>) -> u32 {
    let u = bitcast<vec3<u32>>(c >> vec3<u32>(3u));
    let l = bitcast<vec3<u32>>(c & vec3<i32>(7));
    let block = (u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u);
    return ((block << 9u) | l.x | (l.y << 3u) | (l.z << 6u)) & (interaction.slots - 1u);
}

