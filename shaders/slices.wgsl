// The lecture's texture-based renderer: view-aligned slices through the 3D texture, each fragment
// classified and shaded exactly as a ray-marcher sample (shade_sample of shaders/raymarch.wgsl,
// which precedes this file), blended by the fixed-function blender into a 16-bit float target:
// back to front with premultiplied "over" (One, OneMinusSrcAlpha), front to back with
// (OneMinusDstAlpha, One) as the lecture's glBlendFunc. The background is put under on readback.

struct SliceUniforms {
    // the slices' normal (the view direction; in half-angle slicing the half-way vector between
    // it and the light's), w: slice spacing along it (world units)
    forward_ds: vec4<f32>,
    // tile of the full image in pixels: x0, y0, tile width, tile height
    tile: vec4<f32>,
    // half-angle slicing: the light buffer's axes (world), w: 1 / the box's half diagonal …
    light_right: vec4<f32>,
    // … and w: the light's path through one slab (world units)
    light_up: vec4<f32>,
};

@group(0) @binding(6) var<uniform> su: SliceUniforms;

struct SliceOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    // 0: the instance index of a draw of one instance, for `opaque` (shaders/raymarch.wgsl).
    @location(1) @interpolate(flat) zero: u32,
};

// World point → clip space of this tile, the exact inverse of the ray marcher's pixel rays.
@vertex
fn vs_main(@location(0) x: vec3<f32>, @builtin(instance_index) instance: u32) -> SliceOut {
    opaque_zero = instance;
    let e = x - u.eye.xyz;
    let xe = dot(e, u.right.xyz);
    let ye = dot(e, u.up.xyz);
    let ze = dot(e, u.forward.xyz);
    let hh = u.image.z;
    let aspect = u.image.w;
    var w = ze;
    if (opaque(u.lut_range.w) > 0.5) {
        w = 1.0;
    }
    // Full-image NDC (times w), then this tile's.
    let nx = xe / (hh * aspect);
    let ny = ye / hh;
    let fw = u.tile.z;
    let fh = u.tile.w;
    let px = (nx / w + 1.0) * 0.5 * fw;
    let py = (1.0 - ny / w) * 0.5 * fh;
    let tx = 2.0 * (px - su.tile.x) / su.tile.z - 1.0;
    let ty = 1.0 - 2.0 * (py - su.tile.y) / su.tile.w;
    var o: SliceOut;
    o.clip = vec4<f32>(tx * w, ty * w, 0.5 * w, w);
    o.world = x;
    o.zero = instance;
    return o;
}

@fragment
fn fs_main(i: SliceOut) -> @location(0) vec4<f32> {
    opaque_zero = i.zero;
    let x = i.world;
    var o = u.eye.xyz;
    var d = u.forward.xyz;
    if (opaque(u.lut_range.w) > 0.5) {
        // Orthographic: the ray through this point runs along forward from the image plane.
        o = x - d * dot(x - u.eye.xyz, d);
    } else {
        d = normalize(x - u.eye.xyz);
    }
    // Planes ds apart along forward are ds / cos θ apart along an oblique ray (`along`). By the
    // midpoint rule, as the ray marcher, a slice stands for the segment of the ray around it, half
    // way to its neighbours; the first and last slices inside the box reach to its faces.
    let along = su.forward_ds.w / max(abs(dot(d, su.forward_ds.xyz)), 1e-6);
    let tp = dot(x - o, d);
    var t = tp;
    // The ray's stretch the crop box and clip planes keep (tt), and the whole box's (for the
    // distance colour's d_v).
    let tbox = intersect_box(o, d);
    var tt = tbox;
// #if CLIP
    tt = clip_ray(o, d, tbox);
// #endif
    let len = max(tbox.y - tbox.x, 1e-30);
    // Whether the planes before and after this one cut the ray inside the box (jitter moves the
    // samples, not the planes). A plane that cuts it within `eps` of a face stands for nothing and
    // its neighbour reaches to the face instead: the rasteriser may or may not make a fragment of
    // a point on the box's surface, and the fragments of one pixel must agree on who covers what
    // (else half a segment was counted twice or lost).
    let eps = 0.01 * along;
    let ta = select(t - 0.5 * along, tt.x, tp - along < tt.x + eps);
    let tb = select(t + 0.5 * along, tt.y, tp + along > tt.y - eps);
    var seg = max(min(tb, tt.y) - max(ta, tt.x), 0.0);
    if (tp < tt.x + eps || tp > tt.y - eps) {
        seg = 0.0;
    }
// #if JITTER
    // The ray marcher's per-pixel offset places the sample anywhere in the slice's segment of
    // the ray, uniformly, so that the mean over the offsets is the exact integral (SPEC §11.4;
    // moved from the plane by up to a spacing, the samples covered the ray half a spacing late).
    let px = u32(i.clip.x + su.tile.x);
    let py = u32(i.clip.y + su.tile.y);
    let h = pcg_hash(px + pcg_hash(py + pcg_hash(0u)));
    t = max(ta, tt.x) + f32(h >> 8u) / 16777216.0 * seg;
// #endif
    let xs = o + d * t;
    let dv = clamp((t - tbox.x) / len, 0.0, 1.0);
// #if MODEL_PROJECTION
    // MIP, MinIP and average: the value where the transfer function makes it visible, normalised
    // to the table's range, for the blender's Max, Min or sum (alpha: visible, or the count);
    // the colour is the transfer function's at the result, on readback (src/gpu/slicer.rs).
    let v = value_at(xs);
    var none = vec4<f32>(0.0);
// #if MODEL_MIP
    none = vec4<f32>(-1.0, 0.0, 0.0, 0.0);
// #endif
// #if MODEL_MINIP
    none = vec4<f32>(2.0, 0.0, 0.0, 0.0);
// #endif
    if (seg <= 0.0 || classify(v, 0.0).a <= 0.0) {
        return none;
    }
    let lo = u.lut_range.x;
    let hi = u.lut_range.y;
    var tv = 0.0;
    if (opaque(hi) > lo) {
        tv = clamp((v - lo) / (hi - lo), 0.0, 1.0);
    }
    return vec4<f32>(tv, 0.0, 0.0, 1.0);
// #endif
// #if MODEL_ISO
    // The first crossing of the isovalue: between the previous plane's cut of the ray (or the
    // entry) and this one, refined by bisection and shaded as the ray marcher's; opaque, so that
    // under front-to-back blending the nearest plane with a crossing takes the pixel.
    let iso = u.misc.y;
    let tq = max(t - along, tt.x);
    let vq = value_at(o + d * tq);
    let vt = value_at(xs);
    if (seg <= 0.0 || !((vq - iso) * (vt - iso) <= 0.0 && vq != vt)) {
        return vec4<f32>(0.0);
    }
    return vec4<f32>(iso_crossing(o, d, tq, t, vq), 1.0);
// #endif
// #if MODEL_INTEGRAL
// #if PREINT
    // Engel et al.'s slab: the values where this plane's segment of the ray begins and ends
    // (half way to the neighbouring planes, or the box's faces) looked up in the ray marcher's
    // pre-integration table, shaded at the segment's middle.
    let sa = max(ta, tt.x);
    let sb = min(tb, tt.y);
    let tm = 0.5 * (sa + sb);
    var s = shade_segment(o + d * tm, d, clamp((tm - tbox.x) / len, 0.0, 1.0), seg * u.voxel_runit.w, value_at(o + d * sa), value_at(o + d * sb));
// #else
    var s = shade_sample(xs, d, dv, seg * u.voxel_runit.w);
// #endif
// #if SCATTER
    // Single scattering; with shadows, the light reaching xs from the light buffer.
    s = scatter(xs, d, s);
// #endif
// #if MODEL_ABSORPTION
    return vec4<f32>(0.0, 0.0, 0.0, s.a);
// #else
// #if MODEL_EMISSION
    return vec4<f32>(s.rgb * depth_per_opacity(s.a), 0.0);
// #else
    return s;
// #endif
// #endif
// #endif
}

// #if SHADOWS
// Half-angle slicing (Kniss, Premože, Hansen & Ebert 2003): after each slice is drawn into the
// eye's target it is drawn into the light buffer, seen from the light (orthographic along its
// direction), which so holds the opacity the slices between the light and the next one put in the
// light's way: `transmittance_to_light` (shaders/lib/scatter.wgsl) reads it.
@group(0) @binding(12) var light_buffer: texture_2d<f32>;
@group(0) @binding(13) var light_sampler: sampler;

struct LightOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) @interpolate(flat) zero: u32,
};

@vertex
fn vs_light(@location(0) x: vec3<f32>, @builtin(instance_index) instance: u32) -> LightOut {
    var o: LightOut;
    let q = light_plane(x);
    o.clip = vec4<f32>(q.x, q.y, 0.5, 1.0);
    o.world = x;
    o.zero = instance;
    return o;
}

// A slab's opacity along the light's path through it, classified as the ray marcher's shadow
// rays classify.
@fragment
fn fs_light(i: LightOut) -> @location(0) vec4<f32> {
    opaque_zero = i.zero;
    let y = i.world;
    let r = su.light_up.w * u.voxel_runit.w;
// #if TF2D
    let vg = value_and_gradient(y);
    let g = clamp(length(vg.xyz) / u.lut_range.z, 0.0, 1.0);
    var a = opacity_correct(classify(vg.w, g).a, r);
// #else
    var a = opacity_correct(classify(value_at(y), 0.0).a, r);
// #endif
// #if CLIP
    a = select(0.0, a, clip_inside(y));
// #endif
    return vec4<f32>(0.0, 0.0, 0.0, a);
}
// #endif
