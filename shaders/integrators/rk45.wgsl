// rk45: Dormand-Prince 5(4), first-same-as-last, adaptive (cpu::rk45, function for function).
// The stage functions stage_rk45_<s> and the coefficients (RK45_A*, RK45_E*, RK45_F*, RK45_C*)
// are generated from the Rust tables after this file (kernels::rk45_functions), with the very
// f32 bits the CPU uses; `stages` holds k_1 .. k_7 slot-major, `control` the step size and the
// run's counts, so an adaptive run needs no readback per step.

var<workgroup> rk45_wide: array<f32, 256>;
var<workgroup> rk45_idle: u32;

// Slot j of particle i (cpu::rk45::slot).
fn rk45_slot(j: u32, i: u32) -> u32 {
    return j * params.particle_count + i;
}

// The attempt's error norm, accept or reject, and the next step (cpu::rk45::control): thread
// t sums the error sums of particles t, t + 256, ... in turn, a halving tree adds the 256, and
// thread 0 decides. One workgroup of 256.
@compute @workgroup_size(256)
fn rk45_control(@builtin(local_invocation_id) lid: vec3<u32>) {
    let t = lid.x;
    if t == 0u {
        rk45_idle = control.idle;
    }
    if workgroupUniformLoad(&rk45_idle) != 0u {
        if t == 0u {
            control.outcome = 0u;
        }
        return;
    }
    var acc = 0.0;
    for (var k = t; k < params.particle_count; k += 256u) {
        acc = acc + stages[rk45_slot(6u, k)].pad0;
    }
    rk45_wide[t] = acc;
    workgroupBarrier();
    for (var stride = 128u; stride > 0u; stride = stride / 2u) {
        if t < stride {
            rk45_wide[t] = rk45_wide[t] + rk45_wide[t + stride];
        }
        workgroupBarrier();
    }
    if t != 0u {
        return;
    }
    let msq = rk45_wide[0] / (6.0 * f32(max(params.moving, 1u)));
    control.msq = msq;
    let dt = params.dt;
    let floor = dt * RK45_H_FLOOR;
    let accept = !(msq > 1.0) || control.h <= floor;
    let f = rk45_factor(msq);
    if accept {
        control.accepted += 1u;
        control.h_min = min(control.h_min, control.h);
        control.h_max = max(control.h_max, control.h);
        if control.clipped != 0u {
            control.t = 0.0;
            control.intervals += 1u;
        } else {
            control.t = control.t + control.h;
        }
        control.outcome = 1u;
    } else {
        control.rejected += 1u;
        control.outcome = 2u;
    }
    if control.intervals >= control.wanted {
        control.idle = 1u;
    }
    let h = max(control.h * f, floor);
    let left = dt - control.t;
    if h >= left || control.t + h >= dt {
        control.h = left;
        control.clipped = 1u;
    } else {
        control.h = h;
        control.clipped = 0u;
    }
}
