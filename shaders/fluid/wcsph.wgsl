// wcsph's shared functions (layout::fluid, engine::cpu::terms::fluid), in the CPU's order of
// operations: the Tait equation of state, the kernel gradient, the planes
// near a particle and the images across them, and the pair terms of the force and of the
// density rate. A particle or an image as the sums read it is a `Fluid`.

const MAX_WALLS: u32 = 6u;

struct Fluid {
    x: vec3<f32>,
    v: vec3<f32>,
    m: f32,
    rho: f32,
    p: f32,
}

fn fluid_of(j: u32) -> Fluid {
    let o = particles[j];
    let d = density[j];
    return Fluid(o.position, o.velocity, o.mass, d.x, d.y);
}

// p = B ((rho / rho0)^7 - 1).
fn tait_pressure(rho: f32) -> f32 {
    let r = rho / interaction.rest_density;
    let r2 = r * r;
    let r3 = r2 * r;
    let r7 = r3 * r3 * r;
    return interaction.tait_b * (r7 - 1.0);
}

// grad_i W_ij = kernel_grad(d2, d) (x_i - x_j).
fn kernel_grad(d2: f32, d: f32) -> f32 {
    if interaction.kernel == 0u {
        let q = 1.0 - d / interaction.range;
        return interaction.kernel_coeff * (q * q * q);
    } else if interaction.kernel == 1u {
        let q = interaction.range - d;
        return interaction.kernel_coeff * (q * q) / d;
    }
    let q = interaction.range2 - d2;
    return interaction.kernel_coeff * (q * q);
}

// The planes closer than the range to x, at most MAX_WALLS, in plane order.
struct Walls {
    near: array<u32, 6>,
    count: u32,
}

fn walls_near(x: vec3<f32>) -> Walls {
    var w: Walls;
    w.count = 0u;
    for (var k = 0u; k < params.plane_count; k += 1u) {
        if w.count < MAX_WALLS && plane_depth(planes[k], x) < interaction.range {
            w.near[w.count] = k;
            w.count += 1u;
        }
    }
    return w;
}

fn reflect_point(plane: Plane, x: vec3<f32>) -> vec3<f32> {
    let s = 2.0 * plane_depth(plane, x);
    return vec3<f32>(x.x - s * plane.normal.x, x.y - s * plane.normal.y, x.z - s * plane.normal.z);
}

// An image's velocity across a plane: -v at a no-slip wall (friction > 0), the normal
// component reflected at a free-slip one.
fn reflect_vector(plane: Plane, v: vec3<f32>) -> vec3<f32> {
    if plane.friction > 0.0 {
        return -v;
    }
    let n = plane.normal;
    let s = 2.0 * (n.x * v.x + n.y * v.y + n.z * v.z);
    return vec3<f32>(v.x - s * n.x, v.y - s * n.y, v.z - s * n.z);
}

// The image of o across the near planes of `bits` (engine::cpu::terms::fluid::with_images),
// with its pressure carried along gravity (never below zero) and its density by the Tait
// equation's slope at o; `m` is 0 when there is no image within the range of `me` (one
// behind not every plane of its set, or too far).
fn ghost(w: Walls, bits: u32, me: Fluid, o: Fluid) -> Fluid {
    var x = o.x;
    var v = o.v;
    for (var k = 0u; k < w.count; k += 1u) {
        if (bits & (1u << k)) != 0u {
            let plane = planes[w.near[k]];
            x = reflect_point(plane, x);
            v = reflect_vector(plane, v);
        }
    }
    for (var k = 0u; k < w.count; k += 1u) {
        if (bits & (1u << k)) != 0u && !(plane_depth(planes[w.near[k]], x) < 0.0) {
            return Fluid(x, v, 0.0, 1.0, 0.0);
        }
    }
    let r = me.x - x;
    if !(dot(r, r) < interaction.range2) {
        return Fluid(x, v, 0.0, 1.0, 0.0);
    }
    let p = max(o.p + o.rho * dot(params.gravity, x - o.x), 0.0);
    let rho = o.rho + o.rho * (p - o.p) / (7.0 * (o.p + interaction.tait_b));
    return Fluid(x, v, o.m, rho, p);
}

// The force on a from b.
fn fluid_pair_force(a: Fluid, b: Fluid) -> vec3<f32> {
    let r = a.x - b.x;
    let d2 = dot(r, r);
    if !(d2 > 0.0 && d2 < interaction.range2) {
        return vec3<f32>(0.0);
    }
    let d = sqrt(d2);
    let w = kernel_grad(d2, d);
    let vab = a.v - b.v;
    let vr = dot(vab, r);
    let rho_sum = a.rho + b.rho;
    let soft = d2 + interaction.eta2;
    var pressure = a.p / (a.rho * a.rho) + b.p / (b.rho * b.rho);
    if vr < 0.0 {
        pressure = pressure - interaction.alpha_hc * vr / (soft * (0.5 * rho_sum));
    }
    let mm = a.m * b.m;
    let laminar = mm * interaction.nu4 * (w * d2) / (rho_sum * soft);
    return (-(mm * pressure * w)) * r + laminar * vab;
}

// b's term of a's density rate.
fn fluid_rate_term(a: Fluid, b: Fluid) -> f32 {
    let r = a.x - b.x;
    let d2 = dot(r, r);
    if !(d2 > 0.0 && d2 < interaction.range2) {
        return 0.0;
    }
    let d = sqrt(d2);
    let w = kernel_grad(d2, d);
    let vol = b.m / b.rho;
    let divergence = a.rho * vol * (dot(a.v - b.v, r) * w);
    let hydrostatic = interaction.rest_density * dot(params.gravity, b.x - a.x) * interaction.inv_c02;
    let jump = b.rho - a.rho - hydrostatic;
    let diffusion = interaction.diffusion * (2.0 * jump) * (-(w * d2)) / (d2 + interaction.eta2) * vol;
    return divergence + diffusion;
}

// Whether `bits` (bits over the near planes) is one an image is taken across: non-empty, at
// most three planes, within the near ones.
fn image_set(bits: u32) -> bool {
    return countOneBits(bits) <= 3u;
}
