// Offscreen rendering of a running simulation (src/render/gpu.rs), composed after common.wgsl
// like a compute pass. The particle buffer is the engine's own storage buffer, read in the
// vertex stage, so no particle state goes through the CPU. Three pipelines share this module:
//   grid    (vs_grid   + fs_line):  the scene's planes as faint lines, one instance per line
//                                    segment from a vertex buffer of endpoint pairs;
//   markers (vs_marker + fs_marker): each attractor's centre as a small ring, one instance each;
//   springs (vs_spring + fs_line):  one line per spring, endpoints read from `springs`;
//   points  (vs_point  + fs_point): one instanced quad per particle, a round anti-aliased disc.
// Every line is a quad (two triangles, `line_width` pixels wide, butt ends) built by
// `line_vertex`, never a LineList primitive: line rasterisation differs between backends (GL
// drivers use the diamond-exit rule, Vulkan rectangles), triangles follow one rule everywhere.
// Every formula here has a twin in src/render/cpu.rs (the CPU splatter) or, for colours,
// src/render/color.rs: keep them in step.

struct RenderUniforms {
    view_proj: mat4x4<f32>,
    // Unit "up" of the height colour map.
    up: vec3<f32>,
    // Disc radius in pixels.
    point_radius: f32,
    // Target size in pixels.
    viewport: vec2<f32>,
    // The colour map's range: speed in m/s, or height along `up` in metres.
    color_lo: f32,
    color_hi: f32,
    // sRGB colour of ColorMode::Uniform (alpha unused).
    uniform_color: vec4<f32>,
    // sRGB colour and base opacity of plane grid lines.
    grid_color: vec4<f32>,
    // 0 speed, 1 height, 2 id, 3 uniform.
    color_mode: u32,
    particle_count: u32,
    point_alpha: f32,
    spring_alpha: f32,
    // sRGB colour and opacity of attractor markers.
    marker_color: vec4<f32>,
    // Radius of an attractor's ring in pixels.
    marker_radius: f32,
    // The mass whose disc is `point_radius` (the median); others scale by the cube root.
    mass_ref: f32,
    // Width in pixels of spring and grid lines.
    line_width: f32,
    pad: f32,
}

@group(0) @binding(16) var<uniform> view: RenderUniforms;
@group(0) @binding(17) var<storage, read> particles: array<Particle>;
@group(0) @binding(18) var<storage, read> springs: array<vec2<u32>>;

// Where the colour map starts: viridis' darkest purple vanishes on the dark background.
const COLORMAP_FLOOR: f32 = 0.12;

// matplotlib's viridis (sRGB) at t = 0, 0.1, ..., 1, linearly interpolated.
fn colormap(t_in: f32) -> vec3<f32> {
    var lut = array<vec3<f32>, 11>(
        vec3<f32>(0.267004, 0.004874, 0.329415),
        vec3<f32>(0.282623, 0.140926, 0.457517),
        vec3<f32>(0.253935, 0.265254, 0.529983),
        vec3<f32>(0.206756, 0.371758, 0.553117),
        vec3<f32>(0.163625, 0.471133, 0.558148),
        vec3<f32>(0.127568, 0.566949, 0.550556),
        vec3<f32>(0.134692, 0.658636, 0.517649),
        vec3<f32>(0.266941, 0.748751, 0.440573),
        vec3<f32>(0.477504, 0.821444, 0.318195),
        vec3<f32>(0.741388, 0.873449, 0.149561),
        vec3<f32>(0.993248, 0.906157, 0.143936),
    );
    let t = COLORMAP_FLOOR + (1.0 - COLORMAP_FLOOR) * clamp(t_in, 0.0, 1.0);
    let s = t * 10.0;
    let i = min(u32(floor(s)), 9u);
    let f = s - f32(i);
    return mix(lut[i], lut[i + 1u], f);
}

fn unit_range(x: f32) -> f32 {
    return (x - view.color_lo) / max(view.color_hi - view.color_lo, 1e-12);
}

fn particle_color(id: u32) -> vec3<f32> {
    let p = particles[id];
    switch view.color_mode {
        case 0u: {
            return colormap(unit_range(length(p.velocity)));
        }
        case 1u: {
            return colormap(unit_range(dot(p.position, view.up)));
        }
        case 2u: {
            return colormap(f32(id) / f32(max(view.particle_count, 2u) - 1u));
        }
        default: {
            return view.uniform_color.rgb;
        }
    }
}

// A clip position no primitive survives (for particles behind the camera).
const CULLED: vec4<f32> = vec4<f32>(2.0, 2.0, 2.0, 1.0);

struct PointOut {
    @builtin(position) position: vec4<f32>,
    // Offset from the disc's centre in pixels.
    @location(0) local: vec2<f32>,
    @location(1) color: vec3<f32>,
    // This disc's radius in pixels.
    @location(2) @interpolate(flat) radius: f32,
}

// A particle's disc radius: `point_radius` scaled by the cube root of its mass over the
// median's (so by its size at equal density), within 0.5x and 3x.
fn point_radius(mass: f32) -> f32 {
    let ratio = max(mass, 0.0) / max(view.mass_ref, 1e-30);
    return view.point_radius * clamp(pow(ratio, 1.0 / 3.0), 0.5, 3.0);
}

fn quad_corner(vi: u32) -> vec2<f32> {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0),
        vec2<f32>(1.0, -1.0),
        vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0),
        vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, 1.0),
    );
    return corners[vi];
}

// A screen-aligned square of half-size `half` pixels around `world`, or CULLED.
fn quad_position(world: vec3<f32>, corner: vec2<f32>, half: f32) -> vec4<f32> {
    let clip = view.view_proj * vec4<f32>(world, 1.0);
    if clip.w <= 0.0 || clip.z < 0.0 || clip.z > clip.w {
        return CULLED;
    }
    let ndc_offset = corner * half * 2.0 / view.viewport;
    return vec4<f32>(clip.xy + ndc_offset * clip.w, clip.z, clip.w);
}

@vertex
fn vs_point(@builtin(vertex_index) vi: u32, @builtin(instance_index) id: u32) -> PointOut {
    let corner = quad_corner(vi);
    let p = particles[id];
    let radius = point_radius(p.mass);
    // One pixel beyond the radius leaves room for the anti-aliased edge.
    let half = radius + 1.0;
    var out: PointOut;
    out.radius = radius;
    // Framebuffer y grows downward while NDC y grows upward.
    out.local = vec2<f32>(corner.x, -corner.y) * half;
    out.color = particle_color(id);
    out.position = quad_position(p.position, corner, half);
    return out;
}

@fragment
fn fs_point(in: PointOut) -> @location(0) vec4<f32> {
    let r = in.radius;
    let d = length(in.local);
    let coverage = clamp(r + 0.5 - d, 0.0, 1.0);
    if coverage <= 0.0 {
        discard;
    }
    // A little darker toward the rim, so overlapping discs stay apart.
    let rr = max(r, 0.5);
    let shade = 1.0 - 0.3 * min(d * d / (rr * rr), 1.0);
    return vec4<f32>(in.color * shade, view.point_alpha * coverage);
}

struct MarkerOut {
    @builtin(position) position: vec4<f32>,
    @location(0) local: vec2<f32>,
}

@vertex
fn vs_marker(@builtin(vertex_index) vi: u32, @location(0) center: vec4<f32>) -> MarkerOut {
    let corner = quad_corner(vi);
    let half = view.marker_radius + 2.0;
    var out: MarkerOut;
    out.local = vec2<f32>(corner.x, -corner.y) * half;
    out.position = quad_position(center.xyz, corner, half);
    return out;
}

@fragment
fn fs_marker(in: MarkerOut) -> @location(0) vec4<f32> {
    let d = length(in.local);
    // A ring 1.5 pixels wide and a dot of radius 1, both anti-aliased.
    let ring = clamp(1.25 - abs(d - view.marker_radius), 0.0, 1.0);
    let center_dot = clamp(1.5 - d, 0.0, 1.0);
    let coverage = max(ring, center_dot);
    if coverage <= 0.0 {
        discard;
    }
    return vec4<f32>(view.marker_color.rgb, view.marker_color.a * coverage);
}

struct LineOut {
    @builtin(position) position: vec4<f32>,
    @location(0) color: vec4<f32>,
}

// The six corners of a line quad's two triangles, as (end, side): end 0 is the segment's start,
// 1 its end; side -1 or +1 is the offset along the screen-space normal. The triangles are
// (a-, a+, b+) and (a-, b+, b-).
fn line_corner(vi: u32) -> vec2<f32> {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, -1.0),
        vec2<f32>(0.0, 1.0),
        vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, -1.0),
        vec2<f32>(1.0, 1.0),
        vec2<f32>(1.0, -1.0),
    );
    return corners[vi];
}

// Clip space to pixels: x to the right, y down.
fn clip_to_pixels(c: vec4<f32>) -> vec2<f32> {
    return vec2<f32>((c.x / c.w + 1.0) * 0.5 * view.viewport.x, (1.0 - c.y / c.w) * 0.5 * view.viewport.y);
}

// Corner `vi` of the quad of the segment from clip-space `a` to `b`, coloured `color_a` to
// `color_b` (twin of `LineQuad::new` in cpu.rs):
// 1. the segment is clipped to the depth range 0 <= z <= w in clip space (colours with it);
// 2. both ends are projected to pixels;
// 3. each corner is its end offset by half the line width along the screen-space normal;
// 4. the corner goes back to clip space as its pixel position in NDC times its end's w, so
//    the colour is interpolated perspective-correctly along the segment. z is w / 2, inside
//    the depth range whatever the end's depth (there is no depth buffer).
// A segment wholly outside the depth range, or of zero length on screen, is culled.
fn line_vertex(vi: u32, a: vec4<f32>, b: vec4<f32>, color_a: vec4<f32>, color_b: vec4<f32>) -> LineOut {
    var out: LineOut;
    out.position = CULLED;
    out.color = vec4<f32>(0.0);
    var t0 = 0.0;
    var t1 = 1.0;
    // z >= 0, then w - z >= 0: f(t) = f(a) + t (f(b) - f(a)).
    let fa = vec2<f32>(a.z, a.w - a.z);
    let fb = vec2<f32>(b.z, b.w - b.z);
    for (var k = 0u; k < 2u; k++) {
        if fa[k] < 0.0 && fb[k] < 0.0 {
            return out;
        }
        if fa[k] < 0.0 {
            t0 = max(t0, fa[k] / (fa[k] - fb[k]));
        } else if fb[k] < 0.0 {
            t1 = min(t1, fa[k] / (fa[k] - fb[k]));
        }
    }
    if !(t1 > t0) {
        return out;
    }
    let ca = a * (1.0 - t0) + b * t0;
    let cb = a * (1.0 - t1) + b * t1;
    if !(ca.w > 0.0 && cb.w > 0.0) {
        return out;
    }
    let pa = clip_to_pixels(ca);
    let pb = clip_to_pixels(cb);
    let d = pb - pa;
    let len = sqrt(d.x * d.x + d.y * d.y);
    // Also false for a NaN length (non-finite ends).
    if !(len > 0.0 && len < 3.0e38) {
        return out;
    }
    let normal = vec2<f32>(-d.y, d.x) * (0.5 * view.line_width / len);
    let corner = line_corner(vi);
    let at_b = corner.x > 0.5;
    let p = select(pa, pb, at_b) + normal * corner.y;
    let w = select(ca.w, cb.w, at_b);
    let ndc = vec2<f32>(p.x / view.viewport.x * 2.0 - 1.0, 1.0 - p.y / view.viewport.y * 2.0);
    out.position = vec4<f32>(ndc * w, 0.5 * w, w);
    let t = select(t0, t1, at_b);
    out.color = color_a * (1.0 - t) + color_b * t;
    return out;
}

@vertex
fn vs_spring(@builtin(vertex_index) vi: u32, @builtin(instance_index) spring: u32) -> LineOut {
    let ends = springs[spring];
    let a = view.view_proj * vec4<f32>(particles[ends.x].position, 1.0);
    let b = view.view_proj * vec4<f32>(particles[ends.y].position, 1.0);
    let color_a = vec4<f32>(particle_color(ends.x), view.spring_alpha);
    let color_b = vec4<f32>(particle_color(ends.y), view.spring_alpha);
    return line_vertex(vi, a, b, color_a, color_b);
}

// One instance per grid segment: its two ends as [x, y, z, fade], fade toward the grid's edge.
@vertex
fn vs_grid(
    @builtin(vertex_index) vi: u32,
    @location(0) end_a: vec4<f32>,
    @location(1) end_b: vec4<f32>,
) -> LineOut {
    let a = view.view_proj * vec4<f32>(end_a.xyz, 1.0);
    let b = view.view_proj * vec4<f32>(end_b.xyz, 1.0);
    let color_a = vec4<f32>(view.grid_color.rgb, view.grid_color.a * end_a.w);
    let color_b = vec4<f32>(view.grid_color.rgb, view.grid_color.a * end_b.w);
    return line_vertex(vi, a, b, color_a, color_b);
}

@fragment
fn fs_line(in: LineOut) -> @location(0) vec4<f32> {
    return in.color;
}
