// The wireframe's boundary edges and points: one instance per segment or point, a quad around
// it, and per pixel the CPU renderer's coverage at the pixel centre (1 px lines: 1 - distance;
// points: radius + 0.5 - distance), composited over what is drawn.

struct Globals {
    half_size: vec2<f32>,
    _pad: vec2<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;

struct Instance {
    // Ends in pixels from the view centre (y down); a point has a == b.
    @location(0) a: vec2<f32>,
    @location(1) b: vec2<f32>,
    // Straight alpha.
    @location(2) color: vec4<f32>,
    // 0 for a line; a point's radius in pixels.
    @location(3) radius: f32,
};

struct VsOut {
    @builtin(position) position: vec4<f32>,
    @location(0) px: vec2<f32>,
    @location(1) @interpolate(flat) a: vec2<f32>,
    @location(2) @interpolate(flat) b: vec2<f32>,
    @location(3) @interpolate(flat) color: vec4<f32>,
    @location(4) @interpolate(flat) radius: f32,
};

@vertex
fn vs_overlay(@builtin(vertex_index) vertex: u32, inst: Instance) -> VsOut {
    let d = inst.b - inst.a;
    let len = length(d);
    var dir = vec2<f32>(1.0, 0.0);
    if (len > 0.0) {
        dir = d / len;
    }
    let n = vec2<f32>(-dir.y, dir.x);
    // Far enough that every sample of a pixel with any coverage is inside the quad.
    let m = inst.radius + 2.5;
    // Two triangles: corners (0,0) (1,0) (1,1), (0,0) (1,1) (0,1) of (along, across).
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corners[vertex];
    let along = mix(-m, len + m, c.x);
    let across = mix(-m, m, c.y);
    let px = inst.a + dir * along + n * across;
    var out: VsOut;
    out.position = vec4<f32>(px.x / globals.half_size.x, -px.y / globals.half_size.y, 0.0, 1.0);
    out.px = px;
    out.a = inst.a;
    out.b = inst.b;
    out.color = inst.color;
    out.radius = inst.radius;
    return out;
}

fn distance_to_segment(p: vec2<f32>, a: vec2<f32>, b: vec2<f32>) -> f32 {
    let d = b - a;
    let l2 = dot(d, d);
    var t = 0.0;
    if (l2 > 0.0) {
        t = clamp(dot(p - a, d) / l2, 0.0, 1.0);
    }
    return length(p - (a + d * t));
}

@fragment
fn fs_overlay(in: VsOut) -> @location(0) vec4<f32> {
    let dist = distance_to_segment(in.px, in.a, in.b);
    var cov = 1.0 - dist;
    if (in.radius > 0.0) {
        cov = min(in.radius + 0.5 - dist, 1.0);
    }
    let a = in.color.a * clamp(cov, 0.0, 1.0);
    return vec4<f32>(in.color.rgb * a, a);
}
