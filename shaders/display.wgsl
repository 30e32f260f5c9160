// The studio's viewport image on the window (src/gpu/display.rs): one quad over the viewport that
// egui-wgpu's paint callback has set, sampling the rendered image. A pipeline of its own, not
// egui's: on lavapipe egui-wgpu's shader costs 6× this per pixel, since its run-time branch to
// predictable (kittest) filtering runs for every pixel on drivers without uniform branches.

@group(0) @binding(0) var image: texture_2d<f32>;
@group(0) @binding(1) var image_sampler: sampler;

struct VertexOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> VertexOut {
    // Two triangles covering the viewport, uv (0, 0) at its top left.
    var corners = array<vec2<f32>, 6>(vec2(0.0, 0.0), vec2(1.0, 0.0), vec2(0.0, 1.0), vec2(1.0, 0.0), vec2(1.0, 1.0), vec2(0.0, 1.0));
    let uv = corners[i];
    var out: VertexOut;
    out.position = vec4<f32>(2.0 * uv.x - 1.0, 1.0 - 2.0 * uv.y, 0.0, 1.0);
    out.uv = uv;
    return out;
}

// The texels are premultiplied sRGB-encoded RGBA8, as egui's own textures: the output for a
// framebuffer that stores encoded values as they are.
@fragment
fn fs_gamma(in: VertexOut) -> @location(0) vec4<f32> {
    return textureSampleLevel(image, image_sampler, in.uv, 0.0);
}

// For an sRGB framebuffer, which encodes on store: decoded here (as egui does).
@fragment
fn fs_linear(in: VertexOut) -> @location(0) vec4<f32> {
    let c = textureSampleLevel(image, image_sampler, in.uv, 0.0);
    let cutoff = c.rgb < vec3<f32>(0.04045);
    let lower = c.rgb / vec3<f32>(12.92);
    let higher = pow((c.rgb + vec3<f32>(0.055)) / vec3<f32>(1.055), vec3<f32>(2.4));
    return vec4<f32>(select(higher, lower, cutoff), c.a);
}
