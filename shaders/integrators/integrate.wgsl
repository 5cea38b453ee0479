// One function per integrator stage over y = (x, v), f(y) = (v, F/m): the stage's update from
// the stage's state (x, v) and acceleration a = F/m, the force having been evaluated at that
// state (cpu::integrate_particle). Multi-stage methods keep y0 in `base` and RK4 its weighted
// sum of stage derivatives in `accum`.

fn state_of(x: vec3<f32>, v: vec3<f32>) -> State {
    return State(x, 0.0, v, 0.0);
}

fn stage_euler(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let dt = params.dt;
    return StageOut(x + dt * v, v + dt * a);
}

fn stage_symplectic_euler(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let dt = params.dt;
    let nv = v + dt * a;
    return StageOut(x + dt * nv, nv);
}

fn stage_midpoint_0(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let half = 0.5 * params.dt;
    base[i] = state_of(x, v);
    return StageOut(x + half * v, v + half * a);
}

fn stage_midpoint_1(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let dt = params.dt;
    let b = base[i];
    return StageOut(b.position + dt * v, b.velocity + dt * a);
}

fn stage_rk4_0(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let half = 0.5 * params.dt;
    base[i] = state_of(x, v);
    accum[i] = state_of(v, a);
    return StageOut(x + half * v, v + half * a);
}

fn rk4_middle(i: u32, v: vec3<f32>, a: vec3<f32>, h: f32) -> StageOut {
    let acc = accum[i];
    accum[i] = state_of(acc.position + 2.0 * v, acc.velocity + 2.0 * a);
    let b = base[i];
    return StageOut(b.position + h * v, b.velocity + h * a);
}

fn stage_rk4_1(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    return rk4_middle(i, v, a, 0.5 * params.dt);
}

fn stage_rk4_2(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    return rk4_middle(i, v, a, params.dt);
}

fn stage_rk4_3(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let sixth = params.dt / 6.0;
    let b = base[i];
    let acc = accum[i];
    return StageOut(b.position + sixth * (acc.position + v), b.velocity + sixth * (acc.velocity + a));
}

// implicit_euler: v1 = v0 + dv (the solve's), x1 = x0 + h v1 (cpu::implicit_update).
fn stage_implicit_euler(i: u32, x: vec3<f32>, v: vec3<f32>) -> StageOut {
    let nv = v + cg[i].dv.xyz;
    return StageOut(x + params.dt * nv, nv);
}

// The same, keeping (x0, v0) in `base` for the Newton corrections.
fn stage_implicit_euler_1(i: u32, x: vec3<f32>, v: vec3<f32>) -> StageOut {
    base[i] = State(x, 0.0, v, 0.0);
    let nv = v + cg[i].dv.xyz;
    return StageOut(x + params.dt * nv, nv);
}

// A Newton correction: v = v_k + delta, x = x0 + h v.
fn stage_implicit_euler_2(i: u32, x: vec3<f32>, v: vec3<f32>) -> StageOut {
    let nv = v + cg[i].dv.xyz;
    return StageOut(base[i].position + params.dt * nv, nv);
}

// verlet, kick-drift with the stored force (a): v' = v + h/2 a, x1 = x + h v'
// (cpu::integrate_particle).
fn stage_verlet_0(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let half = 0.5 * params.dt;
    let nv = v + half * a;
    return StageOut(x + params.dt * nv, nv);
}

// verlet, the closing kick with the force at (x1, v'): linear drag implicitly,
// v1 = (v' + h/2 (a + c v')) / (1 + h c / 2) with c = kd / m, and the stored force corrected to
// the drag at v1.
fn stage_verlet_1(i: u32, x: vec3<f32>, v: vec3<f32>, a: vec3<f32>) -> StageOut {
    let half = 0.5 * params.dt;
    let kd = params.drag_kd;
    let c = kd * particles[i].inv_mass;
    let nv = (v + half * (a + c * v)) / (1.0 + half * c);
    base[i].position = base[i].position + kd * (v - nv);
    return StageOut(x, nv);
}
