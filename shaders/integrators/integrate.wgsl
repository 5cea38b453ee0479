// One entry point per integrator stage over y = (x, v), f(y) = (v, F/m); the force passes
// before each stage evaluated F at the stage's state (cpu::integrate). Pinned particles
// (inverse mass 0) are never written, and nothing is once a step went non-finite (`halted`).

@group(0) @binding(1) var<storage, read_write> particles: array<Particle>;
@group(0) @binding(2) var<storage, read> forces: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> base: array<State>;
@group(0) @binding(8) var<storage, read_write> accum: array<State>;
@group(0) @binding(11) var<storage, read> cg: array<CgRow>;

struct Stage {
    i: u32,
    x: vec3<f32>,
    v: vec3<f32>,
    a: vec3<f32>,
    live: bool,
}

fn load(gid: vec3<u32>, groups: vec3<u32>) -> Stage {
    let i = particle_index(gid, groups);
    if i >= params.particle_count || halted() {
        return Stage(i, vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), false);
    }
    let p = particles[i];
    return Stage(i, p.position, p.velocity, forces[i].xyz * p.inv_mass, p.inv_mass != 0.0);
}

fn store(i: u32, x: vec3<f32>, v: vec3<f32>) {
    particles[i].position = x;
    particles[i].velocity = v;
}

fn state(x: vec3<f32>, v: vec3<f32>) -> State {
    return State(x, 0.0, v, 0.0);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_euler(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    let dt = params.dt;
    store(s.i, s.x + dt * s.v, s.v + dt * s.a);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_symplectic_euler(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    let dt = params.dt;
    let nv = s.v + dt * s.a;
    store(s.i, s.x + dt * nv, nv);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_midpoint_0(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    let half = 0.5 * params.dt;
    base[s.i] = state(s.x, s.v);
    store(s.i, s.x + half * s.v, s.v + half * s.a);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_midpoint_1(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    let dt = params.dt;
    let b = base[s.i];
    store(s.i, b.position + dt * s.v, b.velocity + dt * s.a);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_rk4_0(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    let half = 0.5 * params.dt;
    base[s.i] = state(s.x, s.v);
    accum[s.i] = state(s.v, s.a);
    store(s.i, s.x + half * s.v, s.v + half * s.a);
}

fn rk4_middle(s: Stage, h: f32) {
    let acc = accum[s.i];
    accum[s.i] = state(acc.position + 2.0 * s.v, acc.velocity + 2.0 * s.a);
    let b = base[s.i];
    store(s.i, b.position + h * s.v, b.velocity + h * s.a);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_rk4_1(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    rk4_middle(s, 0.5 * params.dt);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_rk4_2(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    rk4_middle(s, params.dt);
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_rk4_3(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = load(gid, groups);
    if !s.live {
        return;
    }
    let sixth = params.dt / 6.0;
    let b = base[s.i];
    let acc = accum[s.i];
    store(s.i, b.position + sixth * (acc.position + s.v), b.velocity + sixth * (acc.velocity + s.a));
}

// implicit_euler: v1 = v0 + dv (the solve's), x1 = x0 + h v1 (cpu::integrate_implicit).
@compute @workgroup_size(WORKGROUP_SIZE)
fn integrate_implicit_euler(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count || halted() {
        return;
    }
    let p = particles[i];
    if p.inv_mass == 0.0 {
        return;
    }
    let v = p.velocity + cg[i].dv.xyz;
    store(i, p.position + params.dt * v, v);
}
