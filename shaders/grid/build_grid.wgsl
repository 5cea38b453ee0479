// The neighbour grid of [interaction] (cpu::grid::Grid::build): each particle's cell
// floor(x * cell_scale), its hash slot, a count per slot, an exclusive prefix sum into
// `grid_starts`, a scatter of the ids, then each slot's ids sorted ascending, so the order in
// which neighbours are visited (and their forces summed) is fixed: the same as the CPU's.
// The cell and slot functions are in grid_cells.wgsl.

// Cursors to zero, one thread per slot.
@compute @workgroup_size(WORKGROUP_SIZE)
fn grid_clear(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = particle_index(gid, groups);
    if s < interaction.slots {
        atomicStore(&grid_cursor[s], 0u);
    }
}

// Each particle's cell, and the count of its slot.
@compute @workgroup_size(WORKGROUP_SIZE)
fn grid_count(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let c = cell_of(particles[i].position);
    grid_cells[i] = vec4<i32>(c, 0);
    atomicAdd(&grid_cursor[slot_of(c)], 1u);
}

const SCAN_THREADS: u32 = 256u;
var<workgroup> scan_totals: array<u32, 256>;

// A slot's count, 0 past the thread's chunk.
fn count_at(s: u32, last: u32) -> u32 {
    if s < last {
        return atomicLoad(&grid_cursor[s]);
    }
    return 0u;
}

// Slot s's start (`running`, the counts before it), its cursor reset for the scatter; the
// start of the next. Nothing past the thread's chunk.
fn start_at(s: u32, last: u32, running: u32) -> u32 {
    if s >= last {
        return running;
    }
    let count = atomicLoad(&grid_cursor[s]);
    grid_starts[s] = running;
    atomicStore(&grid_cursor[s], 0u);
    return running + count;
}

// grid_starts[s] = the counts of the slots before s (grid_starts[slots] = N), in one
// workgroup: each thread sums a contiguous chunk, the chunk totals are scanned, then each
// thread writes its chunk's prefix sums and resets its cursors for the scatter. Each loop
// trip takes eight slots: llvmpipe ends an invocation's loops past 65,535 trips in all
// (layout::dispatch::LOOP_BUDGET), and at eight slots a trip a chunk walked twice stays
// within it up to 2^25 slots (16.7 million particles); at one a trip, 2^23 slots (past
// 2.1 million particles) already went past it.
@compute @workgroup_size(256)
fn grid_scan(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let chunk = (interaction.slots + SCAN_THREADS - 1u) / SCAN_THREADS;
    let first = min(t * chunk, interaction.slots);
    let last = min(first + chunk, interaction.slots);
    var sum = 0u;
    for (var s = first; s < last; s += 8u) {
        sum += count_at(s, last) + count_at(s + 1u, last) + count_at(s + 2u, last) + count_at(s + 3u, last);
        sum += count_at(s + 4u, last) + count_at(s + 5u, last) + count_at(s + 6u, last) + count_at(s + 7u, last);
    }
    scan_totals[t] = sum;
    workgroupBarrier();
    // A serial scan of the 256 totals by thread 0 (256 additions).
    if t == 0u {
        var running = 0u;
        for (var k = 0u; k < SCAN_THREADS; k++) {
            let v = scan_totals[k];
            scan_totals[k] = running;
            running += v;
        }
    }
    workgroupBarrier();
    var running = scan_totals[t];
    for (var s = first; s < last; s += 8u) {
        running = start_at(s, last, running);
        running = start_at(s + 1u, last, running);
        running = start_at(s + 2u, last, running);
        running = start_at(s + 3u, last, running);
        running = start_at(s + 4u, last, running);
        running = start_at(s + 5u, last, running);
        running = start_at(s + 6u, last, running);
        running = start_at(s + 7u, last, running);
    }
    if t == SCAN_THREADS - 1u {
        grid_starts[interaction.slots] = params.particle_count;
    }
}

// Each particle's id into its slot's run (in whatever order the atomics give).
@compute @workgroup_size(WORKGROUP_SIZE)
fn grid_scatter(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let s = slot_of(grid_cells[i].xyz);
    let k = atomicAdd(&grid_cursor[s], 1u);
    grid_ids[grid_starts[s] + k] = i;
}

// Each slot's ids in ascending order (an insertion sort: a slot holds a few ids).
@compute @workgroup_size(WORKGROUP_SIZE)
fn grid_sort(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = particle_index(gid, groups);
    if s >= interaction.slots {
        return;
    }
    let first = grid_starts[s];
    let end = grid_starts[s + 1u];
    for (var a = first + 1u; a < end; a++) {
        let id = grid_ids[a];
        var b = a;
        while b > first && grid_ids[b - 1u] > id {
            grid_ids[b] = grid_ids[b - 1u];
            b -= 1u;
        }
        grid_ids[b] = id;
    }
}
