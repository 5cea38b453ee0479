// implicit_euler's multigrid preconditioner (cpu::multigrid and cpu::solve's precondition,
// function for function): z = S(r) + P V(P^T r), the fine level's damped block-Jacobi
// smoothing S(r) = MG_OMEGA D^-1 r plus each particle's aggregate's correction, V the
// coarse levels' V-cycle (pre-smoothing, the restricted residual, the next level, the
// prolonged correction, post-smoothing; MG_SWEEPS Jacobi sweeps on the coarsest). The
// hierarchy's structure is in `mg_index` (layout::multigrid::Hierarchy::gpu_index), its
// operators and vectors in `mg`: each coarse node's r, x, t, res, D (mass in w) and D^-1,
// each coarse entry's block, and the fine level's z. mg_build sums the operators per solve,
// mg_cycle runs the coarse levels, both in one workgroup; post_of is the fine level.

const MG_OMEGA: f32 = 0.8; // plan::MG_OMEGA
const MG_SWEEPS: u32 = 32u; // plan::MG_SWEEPS
const MG_HEADER: u32 = 2u; // layout::multigrid::HEADER_WORDS
const MG_LEVEL_WORDS: u32 = 10u; // layout::multigrid::LEVEL_WORDS
const MG_NODE_SLOTS: u32 = 10u; // layout::multigrid::NODE_SLOTS
const SLOT_R: u32 = 0u;
const SLOT_X: u32 = 1u;
const SLOT_T: u32 = 2u;
const SLOT_RES: u32 = 3u;
const SLOT_DIAG: u32 = 4u;
const SLOT_DINV: u32 = 6u;
const SLOT_OWN: u32 = 8u;

struct MgLevel {
    nodes: u32,
    parent: u32,
    member_starts: u32,
    members: u32,
    entry_starts: u32,
    entry_other: u32,
    source_starts: u32,
    sources: u32,
    node_off: u32,
    entry_off: u32,
}

fn mg_levels() -> u32 {
    return mg_index[0];
}

fn mg_level(l: u32) -> MgLevel {
    let b = MG_HEADER + l * MG_LEVEL_WORDS;
    return MgLevel(
        mg_index[b],
        mg_index[b + 1u],
        mg_index[b + 2u],
        mg_index[b + 3u],
        mg_index[b + 4u],
        mg_index[b + 5u],
        mg_index[b + 6u],
        mg_index[b + 7u],
        mg_index[b + 8u],
        mg_index[b + 9u],
    );
}

fn node_slot(lv: MgLevel, c: u32, slot: u32) -> u32 {
    return lv.node_off + c * MG_NODE_SLOTS + slot;
}

fn node_vec(lv: MgLevel, c: u32, slot: u32) -> vec3<f32> {
    return mg[node_slot(lv, c, slot)].xyz;
}

fn set_node_vec(lv: MgLevel, c: u32, slot: u32, v: vec3<f32>) {
    mg[node_slot(lv, c, slot)] = vec4<f32>(v, 0.0);
}

fn node_block(lv: MgLevel, c: u32, slot: u32) -> Block {
    let a = node_slot(lv, c, slot);
    return Block(mg[a].xyz, mg[a + 1u].xyz);
}

fn entry_block(lv: MgLevel, k: u32) -> Block {
    let a = lv.entry_off + 2u * k;
    return Block(mg[a].xyz, mg[a + 1u].xyz);
}

fn block_add(a: Block, b: Block) -> Block {
    return Block(a.d + b.d, a.o + b.o);
}

// S(r) = MG_OMEGA D^-1 r (cpu::multigrid::smooth).
fn mg_smooth(dinv: Block, r: vec3<f32>) -> vec3<f32> {
    return MG_OMEGA * block_mul(dinv, r);
}

fn is_free(i: u32) -> bool {
    return !(PINNED && particles[i].inv_mass == 0.0);
}

// A spring entry's block of A (cpu::multigrid::spring_block).
fn spring_block(i: u32, k: u32) -> Block {
    let h = params.dt;
    let e = spring_entries[k];
    let geo = spring_geometry(particles[i], particles[e.other], e);
    var block = Block(vec3<f32>(0.0), vec3<f32>(0.0));
    if geo.ok {
        let ks = h * h * e.ks;
        block = block_add_spring(block, geo.n, h * e.kd + ks * (1.0 - geo.phi), ks * geo.phi);
    }
    return block;
}

fn store_block(a: u32, b: Block) {
    mg[a] = vec4<f32>(b.d, 0.0);
    mg[a + 1u] = vec4<f32>(b.o, 0.0);
}

// Node c's own block K, its diagonal block D and D^-1 (zero where singular).
fn store_node(lv: MgLevel, c: u32, own: Block, diag: Block) {
    store_block(node_slot(lv, c, SLOT_OWN), own);
    store_block(node_slot(lv, c, SLOT_DIAG), diag);
    store_block(node_slot(lv, c, SLOT_DINV), block_inverse(diag));
}

// The first coarse level's row c at the solve's state (cpu::multigrid::Multigrid::build):
// K = the free members' masses and their springs to pinned particles, D = K + the springs
// that leave the aggregate, and the entries' blocks.
fn build_first(lv: MgLevel, c: u32) {
    let h = params.dt;
    let first = mg_index[lv.member_starts + c];
    let last = mg_index[lv.member_starts + c + 1u];
    var mass = 0.0;
    for (var m = first; m < last; m++) {
        let i = mg_index[lv.members + m];
        if is_free(i) {
            mass += particles[i].mass + h * params.drag_kd;
        }
    }
    var own = Block(vec3<f32>(mass), vec3<f32>(0.0));
    for (var m = first; m < last; m++) {
        let i = mg_index[lv.members + m];
        if !is_free(i) {
            continue;
        }
        let end = spring_offsets[i + 1u];
        for (var k = spring_offsets[i]; k < end; k++) {
            if !is_free(spring_entries[k].other) {
                own = block_add(own, spring_block(i, k));
            }
        }
    }
    var diag = own;
    for (var m = first; m < last; m++) {
        let i = mg_index[lv.members + m];
        if !is_free(i) {
            continue;
        }
        let end = spring_offsets[i + 1u];
        for (var k = spring_offsets[i]; k < end; k++) {
            let j = spring_entries[k].other;
            if is_free(j) && mg_index[lv.parent + j] != c {
                diag = block_add(diag, spring_block(i, k));
            }
        }
    }
    store_node(lv, c, own, diag);
    let owners = mg_index[1];
    let end = mg_index[lv.entry_starts + c + 1u];
    for (var k = mg_index[lv.entry_starts + c]; k < end; k++) {
        var block = Block(vec3<f32>(0.0), vec3<f32>(0.0));
        let s_end = mg_index[lv.source_starts + k + 1u];
        for (var q = mg_index[lv.source_starts + k]; q < s_end; q++) {
            let s = mg_index[lv.sources + q];
            let i = mg_index[owners + s];
            if is_free(i) && is_free(spring_entries[s].other) {
                block = block_add(block, spring_block(i, s));
            }
        }
        store_block(lv.entry_off + 2u * k, block);
    }
}

// A coarser level's row c from the level below's operator: K the members' K summed, D = K +
// the entries that leave the aggregate.
fn build_next(lv: MgLevel, below: MgLevel, c: u32) {
    let first = mg_index[lv.member_starts + c];
    let last = mg_index[lv.member_starts + c + 1u];
    var own = Block(vec3<f32>(0.0), vec3<f32>(0.0));
    for (var m = first; m < last; m++) {
        own = block_add(own, node_block(below, mg_index[lv.members + m], SLOT_OWN));
    }
    var diag = own;
    for (var m = first; m < last; m++) {
        let b = mg_index[lv.members + m];
        let end = mg_index[below.entry_starts + b + 1u];
        for (var k = mg_index[below.entry_starts + b]; k < end; k++) {
            if mg_index[lv.parent + mg_index[below.entry_other + k]] != c {
                diag = block_add(diag, entry_block(below, k));
            }
        }
    }
    store_node(lv, c, own, diag);
    let end = mg_index[lv.entry_starts + c + 1u];
    for (var k = mg_index[lv.entry_starts + c]; k < end; k++) {
        var block = Block(vec3<f32>(0.0), vec3<f32>(0.0));
        let s_end = mg_index[lv.source_starts + k + 1u];
        for (var q = mg_index[lv.source_starts + k]; q < s_end; q++) {
            block = block_add(block, entry_block(below, mg_index[lv.sources + q]));
        }
        store_block(lv.entry_off + 2u * k, block);
    }
}

// Every coarse level's operator, level by level, by one workgroup.
fn mg_build_all(t: u32) {
    let levels = mg_levels();
    for (var l = 0u; l < levels; l++) {
        let lv = mg_level(l);
        for (var c = t; c < lv.nodes; c += REDUCE_SIZE) {
            if l == 0u {
                build_first(lv, c);
            } else {
                build_next(lv, mg_level(l - 1u), c);
            }
        }
        storageBarrier();
    }
}

// Row c of a coarse level's A x, x in `slot` (cpu::multigrid's apply).
fn coarse_apply(lv: MgLevel, c: u32, slot: u32) -> vec3<f32> {
    var q = block_mul(node_block(lv, c, SLOT_DIAG), node_vec(lv, c, slot));
    let end = mg_index[lv.entry_starts + c + 1u];
    for (var k = mg_index[lv.entry_starts + c]; k < end; k++) {
        q -= block_mul(entry_block(lv, k), node_vec(lv, mg_index[lv.entry_other + k], slot));
    }
    return q;
}

// The slot of level l's result: the coarsest sweeps alternate x -> t -> x ...
fn result_slot(l: u32) -> u32 {
    if l + 1u == mg_levels() && (MG_SWEEPS - 1u) % 2u == 1u {
        return SLOT_T;
    }
    return SLOT_X;
}

// The coarse levels' cycle from the fine residual r (cg[i].r) by one workgroup
// (cpu::multigrid::Multigrid::coarse): the restriction, the levels down to the coarsest and
// its sweeps, then the levels up.
fn mg_cycle(t: u32) {
    let levels = mg_levels();
    let top = mg_level(0u);
    for (var c = t; c < top.nodes; c += REDUCE_SIZE) {
        var sum = vec3<f32>(0.0);
        let end = mg_index[top.member_starts + c + 1u];
        for (var m = mg_index[top.member_starts + c]; m < end; m++) {
            sum = sum + cg[mg_index[top.members + m]].r.xyz;
        }
        set_node_vec(top, c, SLOT_R, sum);
    }
    storageBarrier();
    for (var l = 0u; l < levels; l++) {
        let lv = mg_level(l);
        for (var c = t; c < lv.nodes; c += REDUCE_SIZE) {
            set_node_vec(lv, c, SLOT_X, mg_smooth(node_block(lv, c, SLOT_DINV), node_vec(lv, c, SLOT_R)));
        }
        storageBarrier();
        if l + 1u == levels {
            for (var sweep = 1u; sweep < MG_SWEEPS; sweep++) {
                let src = select(SLOT_X, SLOT_T, sweep % 2u == 0u);
                let dst = select(SLOT_T, SLOT_X, sweep % 2u == 0u);
                for (var c = t; c < lv.nodes; c += REDUCE_SIZE) {
                    let ax = coarse_apply(lv, c, src);
                    let r = node_vec(lv, c, SLOT_R);
                    set_node_vec(lv, c, dst, node_vec(lv, c, src) + mg_smooth(node_block(lv, c, SLOT_DINV), r - ax));
                }
                storageBarrier();
            }
        } else {
            for (var c = t; c < lv.nodes; c += REDUCE_SIZE) {
                let ax = coarse_apply(lv, c, SLOT_X);
                set_node_vec(lv, c, SLOT_RES, node_vec(lv, c, SLOT_R) - ax);
            }
            storageBarrier();
            let next = mg_level(l + 1u);
            for (var d = t; d < next.nodes; d += REDUCE_SIZE) {
                var sum = vec3<f32>(0.0);
                let end = mg_index[next.member_starts + d + 1u];
                for (var m = mg_index[next.member_starts + d]; m < end; m++) {
                    sum += node_vec(lv, mg_index[next.members + m], SLOT_RES);
                }
                set_node_vec(next, d, SLOT_R, sum);
            }
            storageBarrier();
        }
    }
    for (var up = 1u; up < levels; up++) {
        let l = levels - 1u - up;
        let lv = mg_level(l);
        let next = mg_level(l + 1u);
        let slot = result_slot(l + 1u);
        for (var c = t; c < lv.nodes; c += REDUCE_SIZE) {
            let correction = node_vec(next, mg_index[next.parent + c], slot);
            set_node_vec(lv, c, SLOT_T, node_vec(lv, c, SLOT_X) + correction);
        }
        storageBarrier();
        for (var c = t; c < lv.nodes; c += REDUCE_SIZE) {
            let ay = coarse_apply(lv, c, SLOT_T);
            let r = node_vec(lv, c, SLOT_R);
            set_node_vec(lv, c, SLOT_X, node_vec(lv, c, SLOT_T) + mg_smooth(node_block(lv, c, SLOT_DINV), r - ay));
        }
        storageBarrier();
    }
}

// The fine level for particle i once the coarse levels have their correction: z = S(r) +
// the aggregate's correction (0 for a pinned particle), kept in mg[i]; and (r.r, r.z).
fn post_of(i: u32) -> vec4<f32> {
    let r = cg[i].r.xyz;
    var z = vec3<f32>(0.0);
    if is_free(i) {
        let top = mg_level(0u);
        let correction = node_vec(top, mg_index[top.parent + i], result_slot(0u));
        z = mg_smooth(Block(cg[i].pinv.xyz, cg[i].pinv_off.xyz), r) + correction;
    }
    mg[i] = vec4<f32>(z, 0.0);
    return vec4<f32>(dot(r, r), dot(r, z), 0.0, 0.0);
}
