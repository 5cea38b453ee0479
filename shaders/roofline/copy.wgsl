// The roofline's copy kernel (src/engine/gpu/roofline.rs): thread i reads READS 16-byte
// elements and writes WRITES, the bytes per particle the traffic model counts for a step's
// particle buffers, rounded up to 16 B. Element k of particle i sits at k * n + i in its
// buffer, so each of the READS streams and each of the WRITES streams is read or written
// contiguously by consecutive threads, as each of the engine's per-particle buffers is.
// Written element k is read element k % READS; read elements past WRITES are folded into
// written element k % WRITES through `args.mask`, which the host sets to zero: the output is
// then the input bit for bit, and no compiler can drop the reads it cannot see are unused.
// `common.wgsl` (WORKGROUP_SIZE, particle_index) and the constants READS and WRITES are
// composed before this file.

struct CopyArgs {
    n: u32,
    mask: u32,
    pad0: u32,
    pad1: u32,
}

@group(0) @binding(0) var<uniform> args: CopyArgs;
@group(0) @binding(1) var<storage, read> src: array<vec4<u32>>;
@group(0) @binding(2) var<storage, read_write> dst: array<vec4<u32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn roofline_copy(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    let n = args.n;
    if i >= n {
        return;
    }
    for (var k = 0u; k < WRITES; k++) {
        var v = src[(k % READS) * n + i];
        for (var e = WRITES + k; e < READS; e += WRITES) {
            v ^= src[e * n + i] & vec4<u32>(args.mask);
        }
        dst[k * n + i] = v;
    }
}
