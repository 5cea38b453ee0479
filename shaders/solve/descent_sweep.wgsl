// One colour of a block descent sweep (cpu::descent::descent_step): each particle of the
// colour takes one Newton step on the incremental potential in its own displacement over
// the step (the iterate cg[i].p is x - x0), its
// neighbours (of other colours) held at their iterates. The colour is `colours[SWEEP_FIRST
// .. SWEEP_FIRST + SWEEP_COUNT]`, constants of the generated module.

const LINE_SEARCH: u32 = 8u; // cpu::descent::LINE_SEARCH
const LINE_SLACK: f32 = 1e-5; // cpu::descent::LINE_SLACK

// Particle i's part of the incremental potential at displacement x_i + delta, less what does not depend
// on x_i (cpu::descent::local_energy).
fn local_energy(i: u32, f_ext: vec3<f32>, delta: vec3<f32>) -> f32 {
    let h = params.dt;
    let inv_h = 1.0 / h;
    let me = particles[i];
    let x0 = me.position;
    let di = cg[i].p.xyz;
    let m_h2 = me.mass / (h * h);
    let u = (di - h * me.velocity) + delta;
    let moved = di + delta;
    let w = moved - h * params.wind;
    var e = 0.5 * m_h2 * dot(u, u) - dot(f_ext, delta) + 0.5 * params.drag_kd * inv_h * dot(w, w);
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let s = spring_entries[k];
        let db = cg[s.other].p.xyz;
        let d = (x0 - particles[s.other].position) + (moved - db);
        let len = sqrt(dot(d, d));
        let stretch = len - s.rest_length;
        e += 0.5 * s.ks * stretch * stretch;
        if len > 0.0 {
            let n = d / len;
            let rel = dot(n, moved - db);
            e += 0.5 * s.kd * inv_h * rel * rel;
        }
    }
    return e;
}

// The Newton step dx = H^-1 f, halved until the local potential does not rise.
fn descent_step(i: u32) -> vec3<f32> {
    let h = params.dt;
    let inv_h = 1.0 / h;
    let me = particles[i];
    let x0 = me.position;
    let di = cg[i].p.xyz;
    let m_h2 = me.mass / (h * h);
    let kdrag = params.drag_kd;
    let fe = forces[i].xyz;
    var f = m_h2 * (h * me.velocity - di) + fe - kdrag * (inv_h * di - params.wind);
    var hess = Block(vec3<f32>(m_h2 + kdrag * inv_h), vec3<f32>(0.0));
    let end = spring_offsets[i + 1u];
    for (var k = spring_offsets[i]; k < end; k++) {
        let e = spring_entries[k];
        let db = cg[e.other].p.xyz;
        let d = (x0 - particles[e.other].position) + (di - db);
        let len = sqrt(dot(d, d));
        if len > 0.0 {
            let n = d / len;
            let phi = max(1.0 - e.rest_length / len, 0.0);
            let rel = di - db;
            let pull = e.ks * (len - e.rest_length) + e.kd * inv_h * dot(n, rel);
            f -= pull * n;
            hess = block_add_spring(hess, n, e.ks * (1.0 - phi) + e.kd * inv_h, e.ks * phi);
        }
    }
    let adj = block_adjugate(hess);
    let det = block_det(hess, adj);
    if det <= 0.0 {
        return di;
    }
    var step = block_mul(adj, f) / det;
    let e0 = local_energy(i, fe, vec3<f32>(0.0));
    let limit = e0 + LINE_SLACK * abs(e0);
    for (var t = 0u; t < LINE_SEARCH; t++) {
        if local_energy(i, fe, step) <= limit {
            return di + step;
        }
        step = 0.5 * step;
    }
    return di;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn descent_sweep(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = particle_index(gid, groups);
    if k >= SWEEP_COUNT {
        return;
    }
    let i = colours[SWEEP_FIRST + k];
    if PINNED && particles[i].inv_mass == 0.0 {
        return;
    }
    cg[i].p = vec4<f32>(descent_step(i), 0.0);
}
