// implicit_euler's CG solve (cpu::solve, kernel for kernel): Baraff and Witkin's linearised
// backward Euler, (M - h df/dv - h^2 df/dx) dv = h (f0 + h df/dx v0), by block-Jacobi
// preconditioned conjugate gradients, matrix-free over the CSR spring rows. For a spring with
// n = d / |d|, phi = max(0, 1 - d0 / |d|): S u = k_s [n (n.u) + phi (u - n (n.u))], and
// (A p)_a = (m_a + h k_drag) p_a + sum h k_d n (n.u) + h^2 S u, u = p_a - p_b. The
// preconditioner is the inverse of each particle's 3 x 3 diagonal block of A.
//
// The solve starts from the last step's dv (warm start: r = b - A dv), recomputes the true
// residual every REPLACE_EVERY iterations (residual replacement), and stops early when the
// true residual stagnates below the accept bound (STALLS replacements in a row without
// falling below 0.99 of the
// best). A solve that stops short of the tolerance is taken when |r| is below the accept
// bound (accept_bound2), with a counted warning; above it the run stops.
//
// Dot products are reduced in a fixed order, with no float atomics: each 64-wide group of
// particles is summed by a halving tree into one partial sum (vec4), and one 256-wide
// workgroup adds the partial sums t, t + 256, ... per thread and halves again
// (cpu::solve::tree_sum). The scalars live in `solve`, so a step needs no readback. A scene
// of up to plan::SMALL_SOLVE_PARTICLES runs CG in one workgroup (cg_small_start, then
// cg_small_iterate a chunk of iterations a dispatch); a larger one runs it as kernels, one
// dispatch each per iteration. The ones over the
// particles (cg_apply, cg_update, cg_replace, cg_direction) are dispatched indirectly from
// `cg_args`, which cg_start fills with their workgroup counts and cg_alpha or cg_beta zero
// when the solve stops, so the iterations left launch no workgroups there; the
// one-workgroup kernels return at once. Both paths do the same arithmetic in the same order.

const REDUCE_SIZE: u32 = 256u; // plan::REDUCE_SIZE
const SMALL_GROUPS: u32 = 256u; // plan::SMALL_SOLVE_PARTICLES / WORKGROUP_SIZE
const REPLACE_EVERY: u32 = 32u; // cpu::solve::REPLACE_EVERY
const STALLS: u32 = 2u; // cpu::solve::STALLS
const ACCEPT_CAP: f32 = 1e-2; // plan::ACCEPT_CAP

var<workgroup> shared4: array<vec4<f32>, 64>;
var<workgroup> wide: array<vec4<f32>, 256>;
var<workgroup> group_sums: array<vec4<f32>, 256>;
var<workgroup> done: u32;

// The workgroup's linear index, the same as cpu::solve::tree_sum's group number.
fn group_index(wid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return wid.x + wid.y * groups.x;
}

// Whether the step's solve has stopped (converged, or stopped short), as a value uniform
// over the workgroup.
fn converged_uniform(t: u32) -> bool {
    if t == 0u {
        done = solve.converged;
    }
    return workgroupUniformLoad(&done) != 0u;
}

// This workgroup's halving-tree sum of `value`, written to partials[g] by thread 0.
fn partial_sum(t: u32, g: u32, value: vec4<f32>) {
    shared4[t] = value;
    workgroupBarrier();
    for (var stride = WORKGROUP_SIZE / 2u; stride > 0u; stride = stride / 2u) {
        if t < stride {
            shared4[t] = shared4[t] + shared4[t + stride];
        }
        workgroupBarrier();
    }
    if t == 0u {
        partials[g] = shared4[0];
    }
}

// The halving tree over `wide` after thread t put its strided sum there; the sum, uniform
// over the workgroup.
fn wide_tree(t: u32) -> vec4<f32> {
    workgroupBarrier();
    for (var stride = REDUCE_SIZE / 2u; stride > 0u; stride = stride / 2u) {
        if t < stride {
            wide[t] = wide[t] + wide[t + stride];
        }
        workgroupBarrier();
    }
    return workgroupUniformLoad(&wide[0]);
}

// The sum of every workgroup's partial, by the 256 threads of one workgroup.
fn reduce_partials(t: u32) -> vec4<f32> {
    return reduce_partials_at(t, 0u);
}

// The same over the second set of partial sums (at `offset`).
fn reduce_partials_at(t: u32, offset: u32) -> vec4<f32> {
    var acc = vec4<f32>(0.0);
    for (var k = t; k < params.partial_count; k += REDUCE_SIZE) {
        acc = acc + partials[offset + k];
    }
    wide[t] = acc;
    return wide_tree(t);
}

struct Geometry {
    n: vec3<f32>,
    phi: f32,
    ok: bool,
}

fn spring_geometry(me: Particle, other: Particle, e: SpringEntry) -> Geometry {
    let d = me.position - other.position;
    let len = sqrt(dot(d, d));
    if len > 0.0 {
        return Geometry(d / len, max(1.0 - e.rest_length / len, 0.0), true);
    }
    return Geometry(vec3<f32>(0.0), 0.0, false);
}

// Particle i's preconditioner z = P r.
fn precondition(i: u32, r: vec3<f32>) -> vec3<f32> {
    return block_mul(Block(cg[i].pinv.xyz, cg[i].pinv_off.xyz), r);
}

// Row i of A applied to the dv of the last solve (or of this one, for the replacement).
fn dv_product(i: u32, me: Particle) -> vec3<f32> {
    let h = params.dt;
    let h2 = h * h;
    let xa = cg[i].dv.xyz;
    var q = (me.mass + h * params.drag_kd) * xa;
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let e = spring_entries[k];
        let geo = spring_geometry(me, particles[e.other], e);
        if geo.ok {
            let u = xa - cg[e.other].dv.xyz;
            let nn = dot(geo.n, u) * geo.n;
            let su = nn + geo.phi * (u - nn);
            q += (h * e.kd) * nn + (h2 * e.ks) * su;
        }
    }
    return q;
}

// b, the preconditioner, r = b - A dv (dv the last step's), p = z for particle i, and
// (b.b, r.r, r.z, b.P b) and |b - b_last|^2; zero for a pinned particle.
struct RhsSums {
    first: vec4<f32>,
    change: f32,
}

// A pinned particle's row of the right-hand side's pass: zeros, out of the solve.
fn pinned_rhs(i: u32) -> RhsSums {
    cg[i].r = vec4<f32>(0.0);
    cg[i].pinv = vec4<f32>(0.0);
    cg[i].pinv_off = vec4<f32>(0.0);
    cg[i].p = vec4<f32>(0.0);
    cg[i].b = vec4<f32>(0.0);
    return RhsSums(vec4<f32>(0.0), 0.0);
}

// The block-Jacobi preconditioner of particle i, the inverse of its diagonal block (zero
// where singular: cpu::solve::Block::inverse), stored in cg[i] and returned.
fn store_preconditioner(i: u32, diag: Block) -> Block {
    let pinv = block_inverse(diag);
    cg[i].pinv = vec4<f32>(pinv.d, 0.0);
    cg[i].pinv_off = vec4<f32>(pinv.o, 0.0);
    return pinv;
}

fn rhs_of(i: u32) -> RhsSums {
    let h = params.dt;
    let h2 = h * h;
    let me = particles[i];
    if PINNED && me.inv_mass == 0.0 {
        return pinned_rhs(i);
    }
    let va = me.velocity;
    var b = h * forces[i].xyz;
    var diag = Block(vec3<f32>(me.mass + h * params.drag_kd), vec3<f32>(0.0));
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let e = spring_entries[k];
        let other = particles[e.other];
        let geo = spring_geometry(me, other, e);
        if geo.ok {
            let u = va - other.velocity;
            let nn = dot(geo.n, u) * geo.n;
            let su = nn + geo.phi * (u - nn);
            b -= (h2 * e.ks) * su;
            let ks = h2 * e.ks;
            diag = block_add_spring(diag, geo.n, h * e.kd + ks * (1.0 - geo.phi), ks * geo.phi);
        }
    }
    let w = dv_product(i, me);
    let change = b - cg[i].b_step.xyz;
    cg[i].b = vec4<f32>(b, 0.0);
    cg[i].b_step = vec4<f32>(b, 0.0);
    let r = b - w;
    cg[i].r = vec4<f32>(r, 0.0);
    let pinv = store_preconditioner(i, diag);
    let z = block_mul(pinv, r);
    cg[i].p = vec4<f32>(z, 0.0);
    return RhsSums(vec4<f32>(dot(b, b), dot(r, r), dot(r, z), dot(b, block_mul(pinv, b))), dot(change, change));
}

// A Newton correction's b = h f(x_k, v_k) - M (v_k - v0) for particle i (v0 in `base`),
// the preconditioner at x_k, dv = 0, r = b, p = z; its "change" is 4 ACCEPT_CAP^2 |b|^2, so
// that the correction is taken at the cap (cpu::solve: an inexact Newton step converges for
// any forcing term below 1).
fn newton_rhs_of(i: u32) -> RhsSums {
    let h = params.dt;
    let h2 = h * h;
    let me = particles[i];
    if PINNED && me.inv_mass == 0.0 {
        return pinned_rhs(i);
    }
    var b = h * forces[i].xyz;
    b -= me.mass * (me.velocity - base[i].velocity);
    var diag = Block(vec3<f32>(me.mass + h * params.drag_kd), vec3<f32>(0.0));
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let e = spring_entries[k];
        let geo = spring_geometry(me, particles[e.other], e);
        if geo.ok {
            let ks = h2 * e.ks;
            diag = block_add_spring(diag, geo.n, h * e.kd + ks * (1.0 - geo.phi), ks * geo.phi);
        }
    }
    cg[i].dv = vec4<f32>(0.0);
    cg[i].b = vec4<f32>(b, 0.0);
    cg[i].r = vec4<f32>(b, 0.0);
    let pinv = store_preconditioner(i, diag);
    let z = block_mul(pinv, b);
    cg[i].p = vec4<f32>(z, 0.0);
    let bz = dot(b, z);
    return RhsSums(vec4<f32>(dot(b, b), dot(b, b), bz, bz), 4.0 * ACCEPT_CAP * ACCEPT_CAP * dot(b, b));
}

// A cold start for particle i: dv = 0, r = b, p = P b.
fn cold_of(i: u32) {
    cg[i].dv = vec4<f32>(0.0);
    let b = cg[i].b.xyz;
    cg[i].r = vec4<f32>(b, 0.0);
    cg[i].p = vec4<f32>(precondition(i, b), 0.0);
}

// q = A p for particle i (written to cg[i].q), and p.q.
fn apply_of(i: u32) -> f32 {
    let h = params.dt;
    let h2 = h * h;
    let me = particles[i];
    if PINNED && me.inv_mass == 0.0 {
        cg[i].q = vec4<f32>(0.0);
        return 0.0;
    }
    let pa = cg[i].p.xyz;
    var q = (me.mass + h * params.drag_kd) * pa;
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let e = spring_entries[k];
        let other = particles[e.other];
        let geo = spring_geometry(me, other, e);
        if geo.ok {
            let u = pa - cg[e.other].p.xyz;
            let nn = dot(geo.n, u) * geo.n;
            let su = nn + geo.phi * (u - nn);
            q += (h * e.kd) * nn + (h2 * e.ks) * su;
        }
    }
    cg[i].q = vec4<f32>(q, 0.0);
    return dot(pa, q);
}

// dv += alpha p, r -= alpha q for particle i, and (r.r, r.z).
fn update_of(i: u32, alpha: f32) -> vec4<f32> {
    let row = cg[i];
    cg[i].dv = vec4<f32>(row.dv.xyz + alpha * row.p.xyz, 0.0);
    let r = row.r.xyz - alpha * row.q.xyz;
    cg[i].r = vec4<f32>(r, 0.0);
    return residual_sums(i, r);
}

// (r.r, r.z) for particle i with block Jacobi's z; with multigrid z is not known yet, and
// post_of's sums replace these (r.r alone here).
fn residual_sums(i: u32, r: vec3<f32>) -> vec4<f32> {
    if MULTIGRID {
        return vec4<f32>(dot(r, r), 0.0, 0.0, 0.0);
    }
    return vec4<f32>(dot(r, r), dot(r, precondition(i, r)), 0.0, 0.0);
}

// The true residual r = b - A dv for particle i, and (r.r, r.z).
fn replace_of(i: u32) -> vec4<f32> {
    let me = particles[i];
    var r = vec3<f32>(0.0);
    if !(PINNED && me.inv_mass == 0.0) {
        r = cg[i].b.xyz - dv_product(i, me);
    }
    cg[i].r = vec4<f32>(r, 0.0);
    return residual_sums(i, r);
}

// p = z + beta p for particle i (the first direction, p = z, is rhs_of's; with multigrid,
// cg_first's beta = 0 after the first z). With multigrid z is post_of's, kept in mg.
fn direction_of(i: u32, beta: f32) {
    var z: vec3<f32>;
    if MULTIGRID && mg_levels() > 0u {
        z = mg[i].xyz;
    } else {
        z = precondition(i, cg[i].r.xyz);
    }
    cg[i].p = vec4<f32>(z + beta * cg[i].p.xyz, 0.0);
}

// The CG loop's dispatches stop: no workgroups for the kernels of the iterations left.
fn stop_iterations() {
    cg_args[0] = 0u;
    cg_args[1] = 0u;
    cg_args[2] = 0u;
}

// The accept bound on |r|^2 (cpu::solve::accept_bound2): the larger of the f32 floor and
// the step's own truncation error, |b - b_last| / 2, that capped at ACCEPT_CAP |b|.
fn accept_bound2(floor: f32, bb: f32, change: f32) -> f32 {
    let truncation = min(0.25 * change, ACCEPT_CAP * ACCEPT_CAP * bb);
    return max(floor * floor * bb, truncation);
}

// After an iteration's (r.r, r.z): the convergence test, and at a replacement the
// stagnation test (below the accept bound only). 0: go on; 1: converged; 2: stopped short.
fn judge(rr: f32, iterations: u32, bb: f32) -> u32 {
    if rr <= solve.tol2 * bb {
        return 1u;
    }
    if iterations % REPLACE_EVERY == 0u {
        if rr < 0.99 * solve.best_rr {
            solve.best_rr = rr;
            solve.stalls = 0u;
        } else if rr <= solve.bound2 {
            solve.stalls += 1u;
            if solve.stalls >= STALLS {
                return 2u;
            }
        }
    }
    return 0u;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn implicit_rhs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    var sums = RhsSums(vec4<f32>(0.0), 0.0);
    if i < params.particle_count {
        sums = rhs_of(i);
    }
    let g = group_index(wid, groups);
    partial_sum(lid.x, g, sums.first);
    workgroupBarrier();
    partial_sum(lid.x, params.partial_count + g, vec4<f32>(sums.change, 0.0, 0.0, 0.0));
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn newton_rhs(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    var sums = RhsSums(vec4<f32>(0.0), 0.0);
    if i < params.particle_count {
        sums = newton_rhs_of(i);
    }
    let g = group_index(wid, groups);
    partial_sum(lid.x, g, sums.first);
    workgroupBarrier();
    partial_sum(lid.x, params.partial_count + g, vec4<f32>(sums.change, 1.0, 0.0, 0.0));
}

// The square of the relative residual a solve stops at (cpu::solve's tol2), from the
// right-hand side's |b|^2 and its second set of sums (y > 0 for a Newton correction): for a
// correction the accept cap, or cg_tolerance if larger, and its |b|^2 over the last solve's
// kept as the forcing; for a step's solve cg_tolerance, or the accept cap times the last
// correction's forcing if larger (inexact Newton: the correction that follows solves no
// further than the cap, so the step's solve need not either).
fn solve_tol2(bb: f32, second: vec4<f32>) -> f32 {
    if second.y > 0.0 {
        let tol = max(params.cg_tolerance, ACCEPT_CAP);
        solve.forcing2 = select(0.0, min(bb / solve.bb, 1.0), solve.bb > 0.0);
        return tol * tol;
    }
    let tol = params.cg_tolerance;
    return max(tol * tol, ACCEPT_CAP * ACCEPT_CAP * solve.forcing2);
}

// The start's scalars from the right-hand side's sums (cg_start and cg_small_start): a cold
// start where the last step's dv is no better a guess than none (|r| >= |b|).
fn start_solve(total: vec4<f32>, second: vec4<f32>) -> bool {
    let change = second.x;
    solve.tol2 = solve_tol2(total.x, second);
    let cold = total.y >= total.x;
    solve.cold = select(0u, 1u, cold);
    solve.bb = total.x;
    solve.rr = select(total.y, total.x, cold);
    solve.rz = select(total.z, total.w, cold);
    // The first solve has no last step: its truncation error taken at the cap (cpu::solve).
    solve.change = select(change, 4.0 * ACCEPT_CAP * ACCEPT_CAP * total.x, solve.solves == 0u);
    solve.bound2 = accept_bound2(params.cg_floor, total.x, solve.change);
    solve.best_rr = total.y;
    solve.stalls = 0u;
    solve.alpha = 0.0;
    solve.beta = 0.0;
    solve.iterations = 0u;
    // At least one iteration unless b = 0 (cpu::solve: a warm start taken unchanged lags).
    let converged = total.x == 0.0;
    solve.converged = select(0u, 1u, converged);
    return converged;
}

@compute @workgroup_size(256)
fn cg_start(@builtin(local_invocation_id) lid: vec3<u32>) {
    let total = reduce_partials(lid.x);
    let second = reduce_partials_at(lid.x, params.partial_count);
    if lid.x == 0u {
        if start_solve(total, second) {
            stop_iterations();
        } else {
            // Over the particles: the counts kept at 3..5.
            cg_args[0] = cg_args[3];
            cg_args[1] = cg_args[4];
            cg_args[2] = cg_args[5];
        }
    }
}

// After cg_start: the cold start's vectors, where it chose one (also when the solve is
// already done: dv = 0 is then the solution).
@compute @workgroup_size(WORKGROUP_SIZE)
fn cg_cold(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    if solve.cold != 0u {
        cold_of(i);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn cg_direction(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    if solve.converged == 0u {
        direction_of(i, solve.beta);
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn cg_apply(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    let i = particle_index(gid, groups);
    var pq = 0.0;
    if i < params.particle_count {
        pq = apply_of(i);
    }
    partial_sum(lid.x, group_index(wid, groups), vec4<f32>(pq, 0.0, 0.0, 0.0));
}

@compute @workgroup_size(256)
fn cg_alpha(@builtin(local_invocation_id) lid: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    let pq = reduce_partials(lid.x).x;
    if lid.x == 0u {
        if pq <= 0.0 {
            // No direction left: r = 0 (or rounding of it).
            solve.converged = select(2u, 1u, solve.rr <= solve.tol2 * solve.bb);
            stop_iterations();
        } else {
            solve.alpha = solve.rz / pq;
        }
    }
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn cg_update(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    let i = particle_index(gid, groups);
    var sums = vec4<f32>(0.0);
    if i < params.particle_count {
        sums = update_of(i, solve.alpha);
    }
    partial_sum(lid.x, group_index(wid, groups), sums);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn cg_replace(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    let i = particle_index(gid, groups);
    var sums = vec4<f32>(0.0);
    if i < params.particle_count {
        sums = replace_of(i);
    }
    partial_sum(lid.x, group_index(wid, groups), sums);
}

@compute @workgroup_size(256)
fn cg_beta(@builtin(local_invocation_id) lid: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    let total = reduce_partials(lid.x);
    if lid.x == 0u {
        let rr = total.x;
        solve.iterations += 1u;
        solve.rr = rr;
        let verdict = judge(rr, solve.iterations, solve.bb);
        if verdict != 0u {
            solve.converged = verdict;
            stop_iterations();
        } else {
            solve.beta = total.y / solve.rz;
            solve.rz = total.y;
        }
    }
}

// The multigrid's coarse operators at the solve's state (after the right-hand side).
@compute @workgroup_size(256)
fn mg_build(@builtin(local_invocation_id) lid: vec3<u32>) {
    mg_build_all(lid.x);
}

// The multigrid's coarse cycle from the residual.
@compute @workgroup_size(256)
fn mg_coarse(@builtin(local_invocation_id) lid: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    mg_cycle(lid.x);
}

// The multigrid's z, and the partial sums of (r.r, r.z) in place of the update's.
@compute @workgroup_size(WORKGROUP_SIZE)
fn mg_post(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    let i = particle_index(gid, groups);
    var sums = vec4<f32>(0.0);
    if i < params.particle_count {
        sums = post_of(i);
    }
    partial_sum(lid.x, group_index(wid, groups), sums);
}

// With multigrid, the first r.z from mg_post's sums; the first direction is then p = z.
@compute @workgroup_size(256)
fn cg_first(@builtin(local_invocation_id) lid: vec3<u32>) {
    if converged_uniform(lid.x) {
        return;
    }
    let total = reduce_partials(lid.x);
    if lid.x == 0u {
        solve.rz = total.y;
        solve.beta = 0.0;
    }
}

@compute @workgroup_size(256)
fn cg_finish(@builtin(local_invocation_id) lid: vec3<u32>) {
    if lid.x != 0u {
        return;
    }
    solve.solves += 1u;
    solve.total_iterations += solve.iterations;
    solve.max_iterations = max(solve.max_iterations, solve.iterations);
    if solve.converged != 1u {
        if solve.rr <= solve.bound2 {
            solve.accepted += 1u;
        } else {
            let step = status.base_step + step_index.index;
            let first = atomicMin(&status.step, step);
            if first > step {
                status.reason = 1u;
                solve.failed_residual = sqrt(solve.rr / solve.bb);
            }
            // The step's update and the rest of the run stop here (shaders/gate.wgsl).
            halt[0] = atomicLoad(&status.step);
        }
    }
}

// The 64-wide groups' partial sums of `kind` (0: p.q after q = A p; 1: (r.r, r.z) after the
// update with `alpha`; 2: (r.r, r.z) of the true residual; 3: (r.r, r.z) with multigrid's
// z, after its coarse cycle), each by its own halving tree as
// partial_sum does, four groups at a time across the 256 threads; then their 256-wide
// reduction as reduce_partials does.
fn small_pass(t: u32, kind: u32, alpha: f32) -> vec4<f32> {
    let groups = (params.particle_count + WORKGROUP_SIZE - 1u) / WORKGROUP_SIZE;
    let lane = t % WORKGROUP_SIZE;
    let sub = t / WORKGROUP_SIZE;
    for (var first = 0u; first < groups; first += 4u) {
        let g = first + sub;
        let i = g * WORKGROUP_SIZE + lane;
        var value = vec4<f32>(0.0);
        if g < groups && i < params.particle_count {
            if kind == 0u {
                value = vec4<f32>(apply_of(i), 0.0, 0.0, 0.0);
            } else if kind == 1u {
                value = update_of(i, alpha);
            } else if kind == 2u {
                value = replace_of(i);
            } else {
                value = post_of(i);
            }
        }
        wide[t] = value;
        workgroupBarrier();
        for (var stride = WORKGROUP_SIZE / 2u; stride > 0u; stride = stride / 2u) {
            if lane < stride {
                wide[t] = wide[t] + wide[t + stride];
            }
            workgroupBarrier();
        }
        if lane == 0u && g < groups {
            group_sums[g] = wide[t];
        }
        workgroupBarrier();
    }
    var acc = vec4<f32>(0.0);
    for (var k = t; k < groups; k += REDUCE_SIZE) {
        acc = acc + group_sums[k];
    }
    wide[t] = acc;
    return wide_tree(t);
}

// The one-workgroup solve, for a scene of up to SMALL_GROUPS * 64 particles: cg_start and
// cg_cold in one dispatch (the first direction is implicit_rhs's), then cg_small_iterate,
// SMALL_CHUNK iterations a dispatch. Its loops are counted by the host
// (layout::dispatch::small_solve_chunk) so that one dispatch stays within llvmpipe's limit
// on the loop iterations of an invocation, past which it ends every loop and skips the rest
// of the invocation, silently.
@compute @workgroup_size(256)
fn cg_small_start(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let start = reduce_partials(t);
    let second = reduce_partials_at(t, params.partial_count);
    if t == 0u {
        _ = start_solve(start, second);
    }
    if start.y >= start.x {
        for (var i = t; i < params.particle_count; i += REDUCE_SIZE) {
            cold_of(i);
        }
    }
    if MULTIGRID {
        // The first z = M r, r.z, and p = z (mg_coarse, mg_post, cg_first, cg_direction).
        storageBarrier();
        mg_cycle(t);
        let sums = small_pass(t, 3u, 0.0);
        if t == 0u {
            solve.rz = sums.y;
        }
        storageBarrier();
        for (var i = t; i < params.particle_count; i += REDUCE_SIZE) {
            direction_of(i, 0.0);
        }
    }
}

// SMALL_CHUNK iterations of the one-workgroup solve, from the state in `solve` (the start's,
// or the last chunk's), as cg_apply + cg_alpha, cg_update (+ cg_replace) + cg_beta and
// cg_direction do, with barriers where a step reads other particles' values. Thread 0 keeps
// the solve's scalars in `solve`; the others read them after a barrier. Once the solve
// stops, the later chunks return at once.
var<workgroup> verdict_shared: u32;
var<workgroup> iterations_shared: u32;

@compute @workgroup_size(256)
fn cg_small_iterate(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    let n = params.particle_count;
    if t == 0u {
        verdict_shared = solve.converged;
        iterations_shared = solve.iterations;
    }
    var verdict = workgroupUniformLoad(&verdict_shared);
    var iterations = workgroupUniformLoad(&iterations_shared);
    if verdict != 0u {
        return;
    }
    let bb = solve.bb;
    var rz = solve.rz;
    let last = min(iterations + SMALL_CHUNK, params.cg_max_iterations);
    while iterations < last {
        let pq = small_pass(t, 0u, 0.0).x;
        if pq <= 0.0 {
            // No direction left: r = 0 (or rounding of it).
            if t == 0u {
                verdict_shared = select(2u, 1u, solve.rr <= solve.tol2 * bb);
            }
            verdict = workgroupUniformLoad(&verdict_shared);
            break;
        }
        let alpha = rz / pq;
        storageBarrier();
        var sums = small_pass(t, 1u, alpha);
        iterations += 1u;
        if iterations % REPLACE_EVERY == 0u {
            storageBarrier();
            sums = small_pass(t, 2u, 0.0);
        }
        if MULTIGRID {
            storageBarrier();
            mg_cycle(t);
            sums = small_pass(t, 3u, 0.0);
        }
        storageBarrier();
        if t == 0u {
            solve.rr = sums.x;
            verdict_shared = judge(sums.x, iterations, bb);
        }
        verdict = workgroupUniformLoad(&verdict_shared);
        if verdict != 0u {
            break;
        }
        let beta = sums.y / rz;
        rz = sums.y;
        storageBarrier();
        for (var i = t; i < n; i += REDUCE_SIZE) {
            direction_of(i, beta);
        }
        storageBarrier();
    }
    if t == 0u {
        solve.rz = rz;
        solve.iterations = iterations;
        solve.converged = verdict;
    }
}
