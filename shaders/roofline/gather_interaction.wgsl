// The roofline's grid gather (src/engine/gpu/roofline.rs): the reads and writes of
// `accumulate_interaction` over the engine's own neighbour grid (built by its `build_grid`
// kernels) with almost none of its arithmetic. Thread i takes the engine's neighbour walk
// (`grid/neighbours.wgsl`: the 27 cells around its own, each slot's ids, each other particle
// of the same cell's cell and state) and writes its accumulator:
// acc_i += sum of (x_j - x_i) over the particles j != i in those cells. `common.wgsl`,
// `grid/grid_cells.wgsl` (cell_of, slot_of) and `grid/neighbours.wgsl` are composed before
// this file.

struct GatherArgs {
    n: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> args: GatherArgs;
@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(2) var<storage, read> interaction: InteractionParams;
@group(0) @binding(3) var<storage, read> grid_cells: array<vec4<i32>>;
@group(0) @binding(4) var<storage, read> grid_starts: array<u32>;
@group(0) @binding(5) var<storage, read> grid_ids: array<u32>;
@group(0) @binding(6) var<storage, read_write> acc: array<vec4<f32>>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn roofline_gather_interaction(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= args.n {
        return;
    }
    let me = particles[i];
    var sum = acc[i].xyz;
    var walk = neighbours_of(i);
    var j = 0u;
    while next_neighbour(&walk, &j) {
        sum += particles[j].position - me.position;
    }
    acc[i] = vec4<f32>(sum, 0.0);
}
