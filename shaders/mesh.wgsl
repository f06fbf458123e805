// Fills the mesh's triangles with their corner colours (premultiplied, interpolated linearly like
// the CPU renderer's), and optionally draws each triangle's edges over the fill (the wireframe).
//
// Positions arrive relative to the view centre, so nothing large ever reaches f32:
// * `vs_chunk`: a resident chunk's vertices are f32 offsets from the chunk's origin, and
//   `chunks[instance]` holds that origin minus the view centre, already in pixels (computed in
//   f64 on the CPU each frame) and the zoom;
// * `vs_direct`: pixels relative to the view centre, computed in f64 on the CPU (the canvas
//   outside, and the triangles of chunks whose f32 offsets are too coarse for the zoom).

struct Globals {
    // Half the target's size in pixels.
    half_size: vec2<f32>,
    _pad: vec2<f32>,
};

@group(0) @binding(0) var<uniform> globals: Globals;
// Per drawn chunk: (origin - centre) * zoom in pixels (xy), zoom (z).
@group(0) @binding(1) var<storage, read> chunks: array<vec4<f32>>;

struct VsOut {
    @builtin(position) position: vec4<f32>,
    @location(0) color: vec4<f32>,
    // Barycentric coordinates in the whole triangle: 0 on the edge opposite each corner.
    @location(1) bary: vec3<f32>,
};

// Pixels from the view centre (y down) to clip space.
fn to_clip(px: vec2<f32>) -> vec4<f32> {
    return vec4<f32>(px.x / globals.half_size.x, -px.y / globals.half_size.y, 0.0, 1.0);
}

@vertex
fn vs_chunk(
    @builtin(vertex_index) vertex: u32,
    @builtin(instance_index) instance: u32,
    @location(0) offset: vec2<f32>,
    @location(1) color: vec4<f32>,
) -> VsOut {
    let chunk = chunks[instance];
    var out: VsOut;
    out.position = to_clip(offset * chunk.z + chunk.xy);
    out.color = color;
    let corner = vertex % 3u;
    out.bary = vec3<f32>(f32(corner == 0u), f32(corner == 1u), f32(corner == 2u));
    return out;
}

@vertex
fn vs_direct(
    @location(0) px: vec2<f32>,
    @location(1) color: vec4<f32>,
    @location(2) bary: vec3<f32>,
) -> VsOut {
    var out: VsOut;
    out.position = to_clip(px);
    out.color = color;
    out.bary = bary;
    return out;
}

// At a pixel the triangle covers only in part, the colour is extrapolated to the pixel centre:
// keep it a valid premultiplied colour.
fn fill(color: vec4<f32>) -> vec4<f32> {
    let a = clamp(color.a, 0.0, 1.0);
    return vec4<f32>(clamp(color.rgb, vec3<f32>(0.0), vec3<f32>(a)), a);
}

@fragment
fn fs_fill(in: VsOut) -> @location(0) vec4<f32> {
    return fill(in.color);
}

// The CPU renderer's TRIANGLE_EDGE_COLOR, straight alpha.
const EDGE_COLOR: vec4<f32> = vec4<f32>(0.80, 0.40, 0.40, 0.75);

@fragment
fn fs_wire(in: VsOut) -> @location(0) vec4<f32> {
    var c = fill(in.color);
    for (var k = 0; k < 3; k++) {
        // Distance in pixels from the pixel centre to the line of edge k: the barycentric
        // coordinate over its gradient's length (both affine in the pixel position).
        let b = in.bary[k];
        let g = length(vec2<f32>(dpdx(b), dpdy(b)));
        let d = abs(b) / max(g, 1e-20);
        // The CPU renderer's 1 px anti-aliased line: coverage 1 - distance, composited over.
        let a = EDGE_COLOR.a * clamp(1.0 - d, 0.0, 1.0);
        c = vec4<f32>(EDGE_COLOR.rgb * a, a) + c * (1.0 - a);
    }
    return c;
}
