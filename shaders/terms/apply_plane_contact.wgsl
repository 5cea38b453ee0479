// For each plane a particle touches (N.(x - P) <= 0) and presses into (N.F < 0): friction
// k_f (N.F) v_par/|v_par|, limited to m |v_par| / dt so it cannot reverse the motion within a
// step, then the normal component of F is cancelled (cpu::apply_plane_contact).

@group(0) @binding(1) var<storage, read> particles: array<Particle>;
@group(0) @binding(2) var<storage, read_write> forces: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> planes: array<Plane>;

@compute @workgroup_size(WORKGROUP_SIZE)
fn apply_plane_contact(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = particle_index(gid, groups);
    if i >= params.particle_count {
        return;
    }
    let p = particles[i];
    let x = p.position;
    let v = p.velocity;
    var total = forces[i].xyz;
    for (var k = 0u; k < params.plane_count; k++) {
        let plane = planes[k];
        let n = plane.normal;
        if dot(n, x - plane.point) <= 0.0 {
            let fn_ = dot(n, total);
            if fn_ < 0.0 {
                let v_par = v - dot(n, v) * n;
                let speed = sqrt(dot(v_par, v_par));
                if speed > 0.0 {
                    let stop = speed * p.mass / params.dt;
                    let magnitude = min(plane.friction * -fn_, stop);
                    total -= (magnitude / speed) * v_par;
                }
                total -= fn_ * n;
            }
        }
    }
    forces[i] = vec4<f32>(total, 0.0);
}
