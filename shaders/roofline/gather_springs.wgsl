// The roofline's spring gather (src/engine/gpu/roofline.rs): the reads and writes of
// `accumulate_springs` over the engine's own CSR rows with almost none of its arithmetic.
// Thread i reads its row's offsets, its particle and its accumulator (the force it adds to),
// then each entry of its row and the particle at the other end, and writes its accumulator:
// acc_i += sum over the row, in row order, of (x_j - x_i) + (v_j - v_i) + (ks, kd, rest_length).
// Only additions and subtractions, so the CPU computes the same f32 sum bit for bit
// (tests/roofline.rs). `common.wgsl` is composed before this file.

struct GatherArgs {
    n: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> args: GatherArgs;
@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(2) var<storage, read> spring_offsets: array<u32>;
@group(0) @binding(3) var<storage, read> spring_entries: array<SpringEntry>;
@group(0) @binding(4) var<storage, read_write> acc: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn roofline_gather_springs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= args.n {
        return;
    }
    let me = particles[i];
    var sum = acc[i].xyz;
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let e = spring_entries[k];
        let other = particles[e.other];
        sum += ((other.position - me.position) + (other.velocity - me.velocity))
            + vec3<f32>(e.ks, e.kd, e.rest_length);
    }
    acc[i] = vec4<f32>(sum, 0.0);
}
