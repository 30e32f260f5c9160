// The GPU ray marcher: one compute invocation per pixel, the same math as the CPU reference
// (src/render/cpu/) in f32. Composed per feature set by src/gpu/compose.rs: lines between
// `// #if NAME` and `// #endif` (with `// #else`) are kept only when NAME is enabled, so a variant
// with a feature off contains none of its code. Everything but the compute entry point (under
// RAYMARCH) is shared with the texture-slicing renderer, which appends shaders/slices.wgsl.

// Keep in sync with `Uniforms` in src/gpu/uniforms.rs (every member is a vec4<f32>).
struct Uniforms {
    eye: vec4<f32>,
    forward: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    // xyz: half extents of the box; w: ray step ds (world units)
    half_ds: vec4<f32>,
    // xyz: world units per voxel; w: 1/ds0
    voxel_runit: vec4<f32>,
    // xyz: volume dims; w: LUT entries
    dims_lut: vec4<f32>,
    // width, height, half_height (tan(fov/2) or ortho half height), aspect
    image: vec4<f32>,
    // tile origin x, y; full width, height
    tile: vec4<f32>,
    // LUT value range lo, hi; gradient normaliser; orthographic (1) or perspective (0)
    lut_range: vec4<f32>,
    // early termination threshold; isovalue; data min; data max
    misc: vec4<f32>,
    // background rgb; transparent (1) or not
    background: vec4<f32>,
    // ambient, diffuse, specular, specular power
    shading: vec4<f32>,
    // number of lights in x
    light_count: vec4<f32>,
    // per light: direction toward the light (xyz) + intensity, colour (xyz)
    lights: array<vec4<f32>, 8>,
    boundary: vec4<f32>,    // k_gc, k_gs, k_ge
    silhouette: vec4<f32>,  // k_sc, k_ss, k_se, k_oe
    bcolor: vec4<f32>,      // k_bs, k_bv, k_be
    distance: vec4<f32>,    // k_ds, k_de
    c_b: vec4<f32>,
    tone: vec4<f32>,        // k_ta, k_td, k_ty, k_tb
    halo: vec4<f32>,        // strength
    halo_color: vec4<f32>,
    // x: gradient-magnitude entries of the classification table (1 for a 1D table)
    tf2d: vec4<f32>,
    // albedo; entries of the phase table
    scatter: vec4<f32>,
    // entries per side of the pre-integration table; reference distances of its full step
    preint: vec4<f32>,
    // data = x·texel + y: the values texture is R8Unorm or R16Unorm for 8- and 16-bit samples
    value_map: vec4<f32>,
    // multiple scattering: majorant extinction τ_max per world unit; most bounces; first sample
    // of this pass; samples in this pass
    path: vec4<f32>,
    // x: the stride of the workgroup rows' order (`row_stride`), y: the rows of workgroups.
    rows: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var values: texture_3d<f32>;
// #if LUT_UNIFORM
// Where the table fits a uniform buffer (src/gpu/tables.rs, `LUT_UNIFORM_ENTRIES`): on a CPU device
// (lavapipe) a storage-buffer load is a loop over the lanes with a bounds check per component;
// a uniform-buffer one, going by gallivm's source, gathers without those branches. Keep 4096 in
// sync with it.
@group(0) @binding(2) var<uniform> lut: array<vec4<f32>, 4096>;
// #else
@group(0) @binding(2) var<storage, read> lut: array<vec4<f32>>;
// #endif
// #if RAYMARCH
@group(0) @binding(3) var<storage, read_write> out_pixels: array<vec4<f32>>;
// #endif
// #if GRADIENTS
@group(0) @binding(4) var grads: texture_3d<f32>;
// #endif
// #if HALOS
@group(0) @binding(5) var halos: texture_3d<f32>;
// #endif
// #if HW_FILTER
// The texture units' trilinear filter, used only where the device proved it exact (src/gpu/context.rs).
@group(0) @binding(7) var linear_clamp: sampler;
// #endif

// Lavapipe (Mesa's software Vulkan) compiles a shader again, with the uniforms' values folded
// in, at every dispatch once any of its branch or loop conditions follows from uniform-buffer
// loads and constants alone (`lvp_find_inlinable_uniforms`): every new camera would cost an LLVM
// compilation. `opaque(x)` is x plus a zero that the compiler cannot see
// through (each entry point sets it from an input that is 0 at run time), so a condition on it
// follows from the uniforms no longer. A test holds every composed variant to this.
var<private> opaque_zero: u32;

fn opaque(x: f32) -> f32 {
    return x + f32(opaque_zero);
}

// The number of lights, a constant of the variant where it shades or scatters (`LIGHTS_k`, see
// `Features::of` in src/gpu/compose.rs). A loop to a count read from the uniforms, which must be
// opaque to the compiler (above), ran on a CPU device (lavapipe) as a loop whose bound might
// differ between lanes, reading each light's uniforms lane by lane: Blinn–Phong shading of one
// light took a fifth of a shaded frame of bench-ml, and half of that went with the constant.
fn light_count() -> u32 {
// #if LIGHTS_1
    return 1u;
// #else
// #if LIGHTS_2
    return 2u;
// #else
// #if LIGHTS_3
    return 3u;
// #else
// #if LIGHTS_4
    return 4u;
// #else
    return 0u;
// #endif
// #endif
// #endif
// #endif
}

// 0^0 := 1 and negative bases clamp to 0 (SPEC §0): WGSL's pow(0, 0) is undefined.
fn safe_pow(x: f32, e: f32) -> f32 {
    if (opaque(e) == 0.0) {
        return 1.0;
    }
    return pow(max(x, 0.0), e);
}

fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn opacity_correct(a: f32, r: f32) -> f32 {
    let aa = clamp(a, 0.0, 1.0);
    if (opaque(r) <= 0.0) {
        return 0.0;
    }
    if (aa >= 1.0) {
        return 1.0;
    }
    // 1 − (1 − α)^r; in f32 the direct form is accurate enough at the opacities images use.
    return clamp(1.0 - exp(r * log(1.0 - aa)), 0.0, 1.0);
}

// The trilinear weight of corner offset `o` (0 or 1 per axis) at fractional position `f`.
fn corner_weight(f: vec3<f32>, o: vec3<i32>) -> f32 {
    return select(1.0 - f.x, f.x, o.x == 1) * select(1.0 - f.y, f.y, o.y == 1) * select(1.0 - f.z, f.z, o.z == 1);
}

fn voxel_coords(x: vec3<f32>) -> vec3<f32> {
    return (x + u.half_ds.xyz) / u.voxel_runit.xyz;
}

// Trilinear reconstruction by hand (R32Float and RGBA32Float are not filterable everywhere):
// eight clamped loads around continuous voxel coordinates `p`.
fn trilinear(t: texture_3d<f32>, p: vec3<f32>) -> vec4<f32> {
    let b = floor(p);
    let f = p - b;
    let i = vec3<i32>(b);
    let d = vec3<i32>(u.dims_lut.xyz) - vec3<i32>(1);
    var v = vec4<f32>(0.0);
    for (var c = 0; c < 8; c++) {
        let o = vec3<i32>(c & 1, (c >> 1u) & 1, (c >> 2u) & 1);
        v += corner_weight(f, o) * textureLoad(t, clamp(i + o, vec3<i32>(0), d), 0);
    }
    return v;
}

fn load_value(i: vec3<i32>) -> f32 {
    let d = vec3<i32>(u.dims_lut.xyz) - vec3<i32>(1);
    return textureLoad(values, clamp(i, vec3<i32>(0), d), 0).x * u.value_map.x + u.value_map.y;
}

// Trilinear reconstruction of texture `t` at world position `x`.
fn reconstruct(t: texture_3d<f32>, x: vec3<f32>) -> vec4<f32> {
// #if HW_FILTER
    // Texel i's centre is at (i + 0.5)/dims in texture coordinates; clamp-to-edge as above.
    return textureSampleLevel(t, linear_clamp, (voxel_coords(x) + 0.5) / u.dims_lut.xyz, 0.0);
// #else
    return trilinear(t, voxel_coords(x));
// #endif
}

// #if TRICUBIC
// The cubic weights of the four samples around fraction t: Catmull–Rom (interpolating) or the
// cubic B-spline (approximating), as the CPU reference's `value`.
fn cubic_weights(t: f32) -> vec4<f32> {
    let t2 = t * t;
    let t3 = t2 * t;
// #if CATMULL_ROM
    return vec4<f32>((-t3 + 2.0 * t2 - t) / 2.0, (3.0 * t3 - 5.0 * t2 + 2.0) / 2.0, (-3.0 * t3 + 4.0 * t2 + t) / 2.0, (t3 - t2) / 2.0);
// #else
    let s = 1.0 - t;
    return vec4<f32>(s * s * s / 6.0, (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0, (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0, t3 / 6.0);
// #endif
}

// Tricubic reconstruction from the 4 × 4 × 4 samples around continuous voxel coordinates p
// (clamped at the faces), then clamped to the data range (Catmull–Rom overshoots).
fn tricubic(p: vec3<f32>) -> f32 {
    let b = floor(p);
    let f = p - b;
    let i = vec3<i32>(b) - vec3<i32>(1);
    let wx = cubic_weights(f.x);
    let wy = cubic_weights(f.y);
    let wz = cubic_weights(f.z);
    var v = 0.0;
    for (var c = 0; c < 4; c++) {
        for (var bj = 0; bj < 4; bj++) {
            var row = 0.0;
            for (var a = 0; a < 4; a++) {
                row += wx[a] * load_value(i + vec3<i32>(a, bj, c));
            }
            v += wz[c] * wy[bj] * row;
        }
    }
    return clamp(v, u.misc.z, u.misc.w);
}
// #endif

// #if PACKED
// The values as one 32-bit word per voxel in a storage buffer, reconstructed by hand: on a CPU
// device two to eight word loads cost less than a texture sample (src/gpu/upload.rs,
// `packed_values`). PACKED8: the 8-bit codes at (x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1) of
// slice z; PACKED16: the 16-bit codes at x and x + 1; neither: the f32 value. Neighbours past a
// face repeat it. data = code·value_map.z + value_map.w.
@group(0) @binding(11) var<storage, read> packed: array<u32>;

fn packed_value(x: vec3<f32>) -> f32 {
    let dm = u.dims_lut.xyz - vec3<f32>(1.0);
    // Clamping the coordinates to the voxel centres is clamp-to-edge addressing.
    let p = clamp(voxel_coords(x), vec3<f32>(0.0), dm);
    // The cell's low corner, one short of the far face, where the weight reaches 1.
    let b = min(floor(p), max(dm - vec3<f32>(1.0), vec3<f32>(0.0)));
    let f = p - b;
    let i = vec3<u32>(b);
    let w = u32(u.dims_lut.x);
    let slab = w * u32(u.dims_lut.y);
    let k = i.x + w * i.y + slab * i.z;
    // Strides to the next row and slice; 0 along an axis one voxel thick (its weight is 0).
    let sy = select(w, 0u, dm.y < 0.5);
    let sz = select(slab, 0u, dm.z < 0.5);
// #if PACKED8
    let m = vec4<u32>(255u);
    let sh = vec4<u32>(0u, 8u, 16u, 24u);
    let c = mix(vec4<f32>((vec4<u32>(packed[k]) >> sh) & m), vec4<f32>((vec4<u32>(packed[k + sz]) >> sh) & m), f.z);
    let r = mix(c.xz, c.yw, f.x);
    let v = mix(r.x, r.y, f.y);
// #else
    // The four x-rows (y, z), (y + 1, z), (y, z + 1), (y + 1, z + 1), each along x.
// #if PACKED16
    let q = vec4<u32>(packed[k], packed[k + sy], packed[k + sz], packed[k + sy + sz]);
    let e = mix(vec4<f32>(q & vec4<u32>(0xffffu)), vec4<f32>(q >> vec4<u32>(16u)), f.x);
// #else
    let sx = select(1u, 0u, dm.x < 0.5);
    let q0 = bitcast<vec4<f32>>(vec4<u32>(packed[k], packed[k + sy], packed[k + sz], packed[k + sy + sz]));
    let k1 = k + sx;
    let q1 = bitcast<vec4<f32>>(vec4<u32>(packed[k1], packed[k1 + sy], packed[k1 + sz], packed[k1 + sy + sz]));
    let e = mix(q0, q1, f.x);
// #endif
    let r = mix(e.xz, e.yw, f.y);
    let v = mix(r.x, r.y, f.z);
// #endif
    return v * u.value_map.z + u.value_map.w;
}
// #endif

fn value_at(x: vec3<f32>) -> f32 {
// #if PACKED
    return packed_value(x);
// #else
// #if TRICUBIC
    return tricubic(voxel_coords(x));
// #else
    // The map is affine, so it commutes with trilinear interpolation.
    return reconstruct(values, x).x * u.value_map.x + u.value_map.y;
// #endif
// #endif
}

// #if GRADIENTS
fn gradient_at(x: vec3<f32>) -> vec3<f32> {
    return reconstruct(grads, x).xyz;
}

// The gradient (xyz) and the value (w) at x. The gradients texture carries the values in its w
// (`Volumes::ensure` in src/gpu/upload.rs), so one trilinear sample gives both: on a CPU device
// (lavapipe) each texture sample is a long software routine. Tricubic values come from their own
// reconstruction.
fn value_and_gradient(x: vec3<f32>) -> vec4<f32> {
// #if TRICUBIC
    return vec4<f32>(gradient_at(x), value_at(x));
// #else
    return reconstruct(grads, x);
// #endif
}
// #endif

// #if HALOS
fn halo_at(x: vec3<f32>) -> f32 {
    return reconstruct(halos, x).x;
}
// #endif

// A knotted table of n cells from entry `base` (src/transfer/lut.rs, `knotted`) at x ∈ [0, 1]: the
// function at the n + 1 cell boundaries, then at the knot inside each cell (at its far boundary
// where none is), then the knots' fractions of their cells, four to an entry. Linear between a
// cell's boundaries and its knot, so a piecewise-linear transfer function comes out exact at
// every knot: a table read linearly between evenly spaced entries cuts the corner at each knot,
// and the Shepp–Logan phantom's regions sit at the default preset's knots (27 235 entries, 64
// across its narrowest gap, were needed for 46 dB). With LUT_EVEN every knot lies on a cell
// boundary, and the table is those n + 1 values alone.
fn knotted(base: u32, n: u32, x: f32) -> vec4<f32> {
    let t = x * f32(n);
    let c = min(u32(floor(t)), n - 1u);
    let f = t - f32(c);
// #if LUT_EVEN
    // Every knot on a cell boundary: the boundaries alone.
    return mix(lut[base + c], lut[base + c + 1u], f);
// #else
    let p = lut[base + 2u * n + 1u + c / 4u][c % 4u];
    let knot = base + n + 1u + c;
    let before = f < p;
    // A cell without a knot has p = 1, and f < 1 but at x = 1.
    let s = select((f - p) / max(1.0 - p, 1e-6), f / p, before);
    return mix(lut[select(knot, base + c, before)], lut[select(base + c + 1u, knot, before)], clamp(s, 0.0, 1.0));
// #endif
}

// The transfer function: straight rgb and reference α at value v; a knotted table of
// u.dims_lut.w cells, or with TF2D a table of u.dims_lut.w values by u.tf2d.x rows over
// normalised |∇f| = g ∈ [0, 1], read bilinearly; with TF_SEPARABLE a knotted table of γ(g) in
// u.tf2d.x cells follows the value table (src/transfer/lut.rs, `ClassTable`).
fn classify(v: f32, g: f32) -> vec4<f32> {
    let n = u32(u.dims_lut.w);
    let lo = u.lut_range.x;
    let hi = u.lut_range.y;
    var x = 0.0;
    if (opaque(hi) > lo) {
        x = clamp((v - lo) / (hi - lo), 0.0, 1.0);
    }
// #if TF_SEPARABLE
    // α(v)·γ(g), γ in the α of the second table.
    let m = u32(u.tf2d.x);
    let c = knotted(0u, n, x);
// #if LUT_EVEN
    let base = n + 1u;
// #else
    let base = 2u * n + 1u + (n + 3u) / 4u;
// #endif
    return vec4<f32>(c.rgb, clamp(c.a * knotted(base, m, clamp(g, 0.0, 1.0)).a, 0.0, 1.0));
// #else
// #if TF2D
    let m = u32(u.tf2d.x);
    let t = x * f32(n - 1u);
    let i = min(u32(floor(t)), n - 2u);
    let f = t - f32(i);
    let tg = clamp(g, 0.0, 1.0) * f32(m - 1u);
    let j = min(u32(floor(tg)), m - 2u);
    let fg = tg - f32(j);
    let r0 = i + n * j;
    let r1 = r0 + n;
    return mix(mix(lut[r0], lut[r0 + 1u], f), mix(lut[r1], lut[r1 + 1u], f), fg);
// #else
    return knotted(0u, n, x);
// #endif
// #endif
}

// #if CLASS_PRE
fn classify_pre(x: vec3<f32>, g: f32) -> vec4<f32> {
    let p = voxel_coords(x);
    let b = floor(p);
    let f = p - b;
    let i = vec3<i32>(b);
    var c = vec3<f32>(0.0);
    var a = 0.0;
    for (var k = 0; k < 8; k++) {
        let o = vec3<i32>(k & 1, (k >> 1u) & 1, (k >> 2u) & 1);
        let w = corner_weight(f, o);
        let s = classify(load_value(i + o), g);
        a += w * s.a;
// #if CLASS_OW
        c += w * s.a * s.rgb;
// #else
        c += w * s.rgb;
// #endif
    }
// #if CLASS_OW
    if (a > 1e-12) {
        c = c / a;
    } else {
        c = vec3<f32>(0.0);
    }
// #endif
    return vec4<f32>(c, clamp(a, 0.0, 1.0));
}
// #endif

fn rgb_to_hsv(c: vec3<f32>) -> vec3<f32> {
    let mx = max(c.r, max(c.g, c.b));
    let mn = min(c.r, min(c.g, c.b));
    let d = mx - mn;
    var h = 0.0;
    if (d > 0.0) {
        if (mx == c.r) {
            h = (c.g - c.b) / d;
            h = h - 6.0 * floor(h / 6.0);
        } else if (mx == c.g) {
            h = (c.b - c.r) / d + 2.0;
        } else {
            h = (c.r - c.g) / d + 4.0;
        }
        h = h / 6.0;
    }
    var s = 0.0;
    if (mx > 0.0) {
        s = d / mx;
    }
    return vec3<f32>(h, s, mx);
}

fn hsv_to_rgb(hsv: vec3<f32>) -> vec3<f32> {
    let h6 = fract(hsv.x) * 6.0;
    let i = floor(h6);
    let f = h6 - i;
    let v = hsv.z;
    let p = v * (1.0 - hsv.y);
    let q = v * (1.0 - hsv.y * f);
    let t = v * (1.0 - hsv.y * (1.0 - f));
    let k = i32(i) % 6;
    if (k == 0) { return vec3<f32>(v, t, p); }
    if (k == 1) { return vec3<f32>(q, v, p); }
    if (k == 2) { return vec3<f32>(p, v, t); }
    if (k == 3) { return vec3<f32>(p, q, v); }
    if (k == 4) { return vec3<f32>(t, p, v); }
    return vec3<f32>(v, p, q);
}

// The normal turned toward the viewer (two-sided lighting).
fn facing(n: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    return select(n, -n, dot(n, v) < 0.0);
}

fn blinn_phong(c: vec3<f32>, n_in: vec3<f32>, v: vec3<f32>) -> vec3<f32> {
    let n = facing(n_in, v);
    var o = c * u.shading.x;
    for (var i = 0u; i < light_count(); i++) {
        let l = u.lights[2u * i].xyz;
        let inten = u.lights[2u * i].w;
        let lc = u.lights[2u * i + 1u].xyz;
        let nl = max(dot(n, l), 0.0);
        let h = normalize(l + v);
        var spec = 0.0;
        if (nl > 0.0) {
            spec = safe_pow(max(dot(n, h), 0.0), u.shading.w);
        }
        o += inten * lc * (u.shading.y * nl * c + u.shading.z * spec);
    }
    return o;
}

// One sample: associated rgb and α for a step of r reference distances (SPEC §6.3 order).
fn shade_sample(x: vec3<f32>, d: vec3<f32>, dv: f32, r: f32) -> vec4<f32> {
    let v = -d;
    var g = 0.0;
    var has_normal = false;
    var n = vec3<f32>(0.0, 0.0, 1.0);
// #if GRADIENTS
    let vg = value_and_gradient(x);
    let gv = vg.xyz;
    let gm = length(gv);
    g = clamp(gm / u.lut_range.z, 0.0, 1.0);
    if (g > 1e-6 && gm > 0.0) {
        has_normal = true;
        n = gv / gm;
    }
// #endif
// #if CLASS_PRE
    let s = classify_pre(x, g);
// #else
// #if GRADIENTS
    let s = classify(vg.w, g);
// #else
    let s = classify(value_at(x), g);
// #endif
// #endif
    return shade_classified(x, v, dv, r, g, has_normal, n, s.rgb, s.a);
}

// #if PREINT
// Pre-integrated classification (Engel, Kraus & Ertl 2001): the table of associated colour and
// opacity of a full step (u.preint.y reference distances) from front value sf to back value sb,
// indexed [sf + n·sb] over the LUT's value range and read bilinearly.
@group(0) @binding(10) var<storage, read> preint_table: array<vec4<f32>>;

fn preintegrated(vf: f32, vb: f32) -> vec4<f32> {
    let n = u32(u.preint.x);
    let lo = u.lut_range.x;
    let hi = u.lut_range.y;
    var tf = 0.0;
    var tb = 0.0;
    if (opaque(hi) > lo) {
        tf = clamp((vf - lo) / (hi - lo), 0.0, 1.0) * f32(n - 1u);
        tb = clamp((vb - lo) / (hi - lo), 0.0, 1.0) * f32(n - 1u);
    }
    let i = min(u32(floor(tf)), n - 2u);
    let j = min(u32(floor(tb)), n - 2u);
    let fi = tf - f32(i);
    let fj = tb - f32(j);
    let r0 = i + n * j;
    let r1 = r0 + n;
    return mix(mix(preint_table[r0], preint_table[r0 + 1u], fi), mix(preint_table[r1], preint_table[r1 + 1u], fi), fj);
}

// A pre-integrated segment from value vf to vb, r reference distances long (r ≤ u.preint.y: the
// last segment of a ray is shorter). As the CPU reference, the terms that act on a sample's
// reference-distance opacity act on the segment's equivalent 1 − (1 − α)^(1/r_full), which the
// opacity correction (always on with pre-integration) takes back to length r, and shading acts
// on the segment's straight colour.
fn shade_segment(x: vec3<f32>, d: vec3<f32>, dv: f32, r: f32, vf: f32, vb: f32) -> vec4<f32> {
    let v = -d;
    var g = 0.0;
    var has_normal = false;
    var n = vec3<f32>(0.0, 0.0, 1.0);
// #if GRADIENTS
    let gv = gradient_at(x);
    let gm = length(gv);
    g = clamp(gm / u.lut_range.z, 0.0, 1.0);
    if (g > 1e-6 && gm > 0.0) {
        has_normal = true;
        n = gv / gm;
    }
// #endif
    let e = preintegrated(vf, vb);
    var c = classify(0.5 * (vf + vb), g).rgb;
    if (e.a > 0.0) {
        c = e.rgb / e.a;
    }
    return shade_classified(x, v, dv, r, g, has_normal, n, c, opacity_correct(e.a, 1.0 / u.preint.y));
}
// #endif

// #if PHASE
// The phase function (single and multiple scattering, Blinn's gaseous layer, SPEC §5):
// Φ(cos θ) = 4π p(cos θ) tabulated at u.scatter.y cosines evenly over [−1, 1] (any phase function,
// mixtures and tables included), read linearly.
@group(0) @binding(9) var<storage, read> phase_table: array<f32>;

fn phase(cos_theta: f32) -> f32 {
    let n = u32(u.scatter.y);
    let t = clamp((cos_theta + 1.0) * 0.5, 0.0, 1.0) * f32(n - 1u);
    let i = min(u32(floor(t)), n - 2u);
    return mix(phase_table[i], phase_table[i + 1u], t - f32(i));
}
// #endif

// A classified sample (straight colour c, reference opacity a): the illustration terms, shading
// and opacity correction, as the CPU reference's `finish_sample`.
fn shade_classified(x: vec3<f32>, v: vec3<f32>, dv: f32, r: f32, g: f32, has_normal: bool, n: vec3<f32>, c_in: vec3<f32>, a_in: f32) -> vec4<f32> {
    var c = c_in;
    var a = a_in;
// #if BOUNDARY
    a *= u.boundary.x + u.boundary.y * safe_pow(g, u.boundary.z);
// #endif
// #if SILHOUETTE
    if (has_normal) {
        a *= u.silhouette.x + u.silhouette.y * safe_pow(clamp(1.0 - abs(dot(n, v)), 0.0, 1.0), u.silhouette.z);
    } else {
        a *= u.silhouette.x;
    }
// #endif
// #if FADING
    if (has_normal) {
        a *= safe_pow(clamp(1.0 - abs(dot(n, v)), 0.0, 1.0), u.silhouette.w);
    }
// #endif
    a = clamp(a, 0.0, 1.0);
// #if HALOS
    let oh = clamp(halo_at(x) * u.halo.x, 0.0, 1.0);
    if (oh > 0.0) {
        c = mix(c, u.halo_color.rgb, oh);
        a = a + oh * (1.0 - a);
    }
// #endif
// #if GASEOUS
    // Blinn's gaseous layer (1982) replaces the sample's colour and opacity where it has a
    // normal: per light B = ω0 Φ μ0/(μ + μ0) (1 − e^(−τ(1/μ + 1/μ0))) of the step's optical
    // depth τ, transparency e^(−τ/μ).
    if (has_normal) {
        let tau = -log(1.0 - min(opacity_correct(a, r), 1.0 - 1e-7));
        let mu = max(abs(dot(n, v)), 1e-4);
        var b = vec3<f32>(0.0);
        var tr = 1.0;
        for (var i = 0u; i < light_count(); i++) {
            let l = u.lights[2u * i].xyz;
            let mu0 = max(abs(dot(n, l)), 1e-4);
            let bb = u.scatter.x * phase(dot(-l, v)) * mu0 / (mu + mu0) * (1.0 - exp(-tau * (1.0 / mu + 1.0 / mu0)));
            b += bb * u.lights[2u * i].w * u.lights[2u * i + 1u].xyz * c;
            tr = exp(-tau / mu);
        }
        return vec4<f32>(b, clamp(1.0 - tr, 0.0, 1.0));
    }
// #endif
// #if TONE
    if (has_normal) {
        let nn = facing(n, v);
        var t = c * u.tone.x;
        for (var i = 0u; i < light_count(); i++) {
            let l = u.lights[2u * i].xyz;
            let inten = u.lights[2u * i].w;
            let nl = clamp(dot(nn, l), -1.0, 1.0);
            let w = (1.0 + nl) / 2.0;
            let warm = vec3<f32>(u.tone.z, u.tone.z, 0.0);
            let cool = vec3<f32>(0.0, 0.0, u.tone.w);
            t += w * warm + (1.0 - w) * cool + u.tone.y * max(nl, 0.0) * inten * c;
        }
        c = t;
    }
// #else
// #if PHONG
    if (has_normal) {
        c = blinn_phong(c, n, v);
    }
// #endif
// #endif
// #if BCOLOR
    let wb = safe_pow(g, u.bcolor.z);
    if (u.bcolor.x * wb != 0.0 || u.bcolor.y * wb != 0.0) {
        let hsv = rgb_to_hsv(c);
        c = hsv_to_rgb(vec3<f32>(hsv.x, clamp(hsv.y + u.bcolor.x * wb, 0.0, 1.0), clamp(hsv.z + u.bcolor.y * wb, 0.0, max(hsv.z, 1.0))));
    }
// #endif
// #if DISTANCE
    let wd = clamp(u.distance.x * safe_pow(clamp(dv, 0.0, 1.0), u.distance.y), 0.0, 1.0);
    c = (1.0 - wd) * c + wd * u.c_b.rgb;
// #endif
// #if OPACITY_CORRECTION
    let ac = opacity_correct(a, r);
// #else
    let ac = select(0.0, min(a, 1.0), r > 0.0);
// #endif
    return vec4<f32>(max(c, vec3<f32>(0.0)) * ac, ac);
}

fn finish(c: vec3<f32>, a_in: f32) -> vec4<f32> {
    let a = clamp(a_in, 0.0, 1.0);
    let cc = max(c, vec3<f32>(0.0));
    if (opaque(u.background.w) > 0.5) {
        return vec4<f32>(cc, a);
    }
    return vec4<f32>(cc + (1.0 - a) * u.background.rgb, 1.0);
}

fn intersect_box(o: vec3<f32>, d: vec3<f32>) -> vec2<f32> {
    var t0 = 0.0;
    var t1 = 1e30;
    for (var k = 0; k < 3; k++) {
        let h = u.half_ds[k];
        // Opaque: a shadow ray's direction is a light's, from the uniforms.
        if (abs(opaque(d[k])) < 1e-30) {
            if (o[k] < -h || o[k] > h) {
                return vec2<f32>(1.0, 0.0);
            }
        } else {
            let a = (-h - o[k]) / d[k];
            let b = (h - o[k]) / d[k];
            t0 = max(t0, min(a, b));
            t1 = min(t1, max(a, b));
        }
    }
    return vec2<f32>(t0, t1);
}

// #if SCATTER

// #if SHADOWS
// Transmittance from x toward the light direction l out of the box: a shadow ray of steps
// 2·ds, classified as the primary samples (the CPU reference's `transmittance_to_light`).
fn transmittance_to_light(x: vec3<f32>, l: vec3<f32>) -> f32 {
    let tt = intersect_box(x, l);
    if (!(tt.y > tt.x)) {
        return 1.0;
    }
    let step = 2.0 * u.half_ds.w;
    let r = step * u.voxel_runit.w;
    var tr = 1.0;
    var s = step;
    while (s < tt.y && tr > 1e-6) {
        let y = x + l * s;
// #if TF2D
        let vg = value_and_gradient(y);
        let g = clamp(length(vg.xyz) / u.lut_range.z, 0.0, 1.0);
        tr *= 1.0 - opacity_correct(classify(vg.w, g).a, r);
// #else
        tr *= 1.0 - opacity_correct(classify(value_at(y), 0.0).a, r);
// #endif
        s += step;
    }
    return tr;
}
// #endif

// The light a sample (associated colour s.rgb) scatters toward the eye: ambient plus, per light,
// albedo · Φ(−l·v) · transmittance · intensity · colour.
fn scatter(x: vec3<f32>, d: vec3<f32>, s: vec4<f32>) -> vec4<f32> {
    var c = s.rgb * u.shading.x;
    for (var i = 0u; i < light_count(); i++) {
        let l = u.lights[2u * i].xyz;
        let inten = u.lights[2u * i].w;
        let lc = u.lights[2u * i + 1u].xyz;
        var t = 1.0;
// #if SHADOWS
        t = transmittance_to_light(x, l);
// #endif
        // v = −d, so −l·v = l·d.
        c += u.scatter.x * phase(dot(l, d)) * t * inten * lc * s.rgb;
    }
    return vec4<f32>(c, s.a);
}
// #endif

// #if MODEL_PATH
// Multiple scattering (SPEC §5), the CPU reference's `path_traced` in f32: delta tracking
// (Woodcock) of free flights against the majorant τ_max, extinction τ = −ln(1 − α)/ds0 of the
// post-classified value, scattering colour = classified colour × albedo, next-event estimation
// toward each light with ratio-tracked transmittance, new directions drawn from the phase
// function's inverse CDF (the second half of the phase table), the background as environment
// light and Russian roulette after three bounces. Each pass adds u.path.w samples per pixel to
// the running sums in out_pixels (rgb: radiance; a: coverage); the host divides.
const MAX_NULL_COLLISIONS: u32 = 1048576u;

fn rng_next(state: ptr<function, u32>) -> f32 {
    *state = *state * 747796405u + 2891336453u;
    let s = *state;
    let word = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
    return f32(((word >> 22u) ^ word) >> 8u) / 16777216.0;
}

// Extinction τ = −ln(1 − α)/ds0 per world unit of a reference opacity α.
fn extinction_of(a: f32) -> f32 {
    return -log(1.0 - min(a, 1.0 - 1e-7)) * u.voxel_runit.w;
}

fn sample_phase_cos(xi: f32) -> f32 {
    let n = u32(u.scatter.y);
    let t = clamp(xi, 0.0, 1.0) * f32(n - 1u);
    let i = min(u32(floor(t)), n - 2u);
    return clamp(mix(phase_table[n + i], phase_table[n + i + 1u], t - f32(i)), -1.0, 1.0);
}

fn rotate_about(d: vec3<f32>, c: f32, phi: f32) -> vec3<f32> {
    let s = sqrt(max(1.0 - c * c, 0.0));
    var a = vec3<f32>(0.0, 1.0, 0.0);
    if (abs(d.x) < 0.9) {
        a = vec3<f32>(1.0, 0.0, 0.0);
    }
    let e1 = normalize(cross(d, a));
    let e2 = cross(d, e1);
    return normalize(d * c + e1 * (s * cos(phi)) + e2 * (s * sin(phi)));
}

fn ratio_tracking(x: vec3<f32>, l: vec3<f32>, state: ptr<function, u32>) -> f32 {
    let tt = intersect_box(x, l);
    let tau_max = opaque(u.path.x);
    if (!(tt.y > tt.x) || tau_max <= 0.0) {
        return 1.0;
    }
    var t = 0.0;
    var tr = 1.0;
    for (var k = 0u; k < MAX_NULL_COLLISIONS; k++) {
        t -= log(1.0 - rng_next(state)) / tau_max;
        if (t >= tt.y || tr < 1e-6) {
            return tr;
        }
        tr *= 1.0 - extinction_of(classify(value_at(x + l * t), 0.0).a) / tau_max;
    }
    return 0.0;
}

// One path from the box entry o (direction d, tmax to the exit): (radiance, 1) where it
// interacted, (background or 0, 0) where it escaped straight through.
fn trace_path(o: vec3<f32>, d: vec3<f32>, tmax_in: f32, state: ptr<function, u32>) -> vec4<f32> {
    let tau_max = opaque(u.path.x);
    var x = o;
    var dir = d;
    var tmax = tmax_in;
    var thr = vec3<f32>(1.0);
    var radiance = vec3<f32>(0.0);
    let bounces = u32(opaque(u.path.y));
    for (var bounce = 0u; bounce <= bounces; bounce++) {
        var t = 0.0;
        var hit = false;
        var y = x;
        var c = vec3<f32>(0.0);
        if (tau_max > 0.0) {
            for (var k = 0u; k < MAX_NULL_COLLISIONS; k++) {
                t -= log(1.0 - rng_next(state)) / tau_max;
                if (t >= tmax) {
                    break;
                }
                y = x + dir * t;
                let s = classify(value_at(y), 0.0);
                if (rng_next(state) < extinction_of(s.a) / tau_max) {
                    hit = true;
                    c = s.rgb;
                    break;
                }
            }
        }
        if (!hit) {
            radiance += thr * u.background.rgb;
            if (bounce == 0u) {
                var bg = u.background.rgb;
                if (opaque(u.background.w) > 0.5) {
                    bg = vec3<f32>(0.0);
                }
                return vec4<f32>(bg, 0.0);
            }
            break;
        }
        thr *= u.scatter.x * c;
        for (var i = 0u; i < light_count(); i++) {
            let l = u.lights[2u * i].xyz;
            let inten = u.lights[2u * i].w;
            let lc = u.lights[2u * i + 1u].xyz;
            radiance += thr * phase(dot(l, dir)) * ratio_tracking(y, l, state) * inten * lc;
        }
        if (bounce == bounces) {
            break;
        }
        let cos_theta = sample_phase_cos(rng_next(state));
        let phi = 6.2831853 * rng_next(state);
        dir = rotate_about(dir, cos_theta, phi);
        x = y;
        let e = intersect_box(x, dir);
        if (!(e.y > e.x)) {
            break;
        }
        tmax = e.y;
        let m = max(thr.x, max(thr.y, thr.z));
        if (bounce >= 3u) {
            if (rng_next(state) > m) {
                break;
            }
            thr /= max(m, 1e-12);
        }
    }
    return vec4<f32>(radiance, 1.0);
}
// #endif

// #if MODEL_INTEGRAL
// Segment k of the optical integral: its start (x) and length (y). It starts at t0 + (k + off)·ds
// and reaches the next one's start or the exit t1. Jittered, off = jitter − 1, and segment 0 is
// the part of the ray before the first jittered start, from t0 with its true length (SPEC §11.3:
// without it the ray lost jitter·ds of its depth); unjittered, off = 0. As the CPU reference's.
fn segment(k: u32, t0: f32, t1: f32, off: f32, ds: f32) -> vec2<f32> {
    let a = t0 + (f32(k) + off) * ds;
    if (a < t0) {
        return vec2<f32>(t0, clamp(min(a + ds, t1) - t0, 0.0, ds));
    }
    return vec2<f32>(a, clamp(t1 - a, 0.0, ds));
}
// #endif

// #if SKIP
// Empty-space skipping: one bit per BRICK³ voxels (brick k, x fastest, in bit k % 32 of word
// k / 32), 0 where the transfer function gives no opacity anywhere in the brick's value range,
// halo included (src/gpu/skip.rs, `occupancy_bits`, builds it per frame).
// #if SKIP_UNIFORM
// In a uniform buffer on a CPU device (`skip_uniform`): lavapipe loads from a storage buffer
// lane by lane, and in a shaded frame of bench-ml that loop, one lookup a sample, was a tenth of
// the time. Keep 4096 in sync with `SKIP_UNIFORM_WORDS` / 4.
@group(0) @binding(8) var<uniform> occupancy: array<vec4<u32>, 4096>;

fn occupancy_word(w: u32) -> u32 {
    return occupancy[w / 4u][w % 4u];
}
// #else
@group(0) @binding(8) var<storage, read> occupancy: array<u32>;

fn occupancy_word(w: u32) -> u32 {
    return occupancy[w];
}
// #endif
// Keep in sync with `gpu::BRICK`.
const BRICK: f32 = 8.0;

// The ray parameter of segment k's sample, the segment's middle.
fn segment_middle(k: u32, t0: f32, t1: f32, off: f32, ds: f32) -> f32 {
    let s = segment(k, t0, t1, off, ds);
    return s.x + 0.5 * s.y;
}

// How many samples from sample i on (towards lower indices when `backward`) lie in the empty
// brick that holds x, sample i's position; 0 when that brick is occupied. Every sample but the
// first and last (`segment`) lies at t0 + (k + off + ½)·ds; the last, at most that far, lies
// between the one before it and that point, so it is in the brick (an interval along the ray)
// when both are; a jittered ray's first lies at or past that point and before the second, and
// is counted in only by its own lookup or when that point is in the brick too.
fn empty_samples(o: vec3<f32>, d: vec3<f32>, x: vec3<f32>, i: u32, t0: f32, off: f32, ds: f32, n: u32, backward: bool) -> u32 {
    let nb = vec3<i32>(ceil(u.dims_lut.xyz / BRICK));
    let b = clamp(vec3<i32>(floor(voxel_coords(x) / BRICK)), vec3<i32>(0), nb - vec3<i32>(1));
    let k = u32(b.x + nb.x * (b.y + nb.y * b.z));
    if (((occupancy_word(k / 32u) >> (k % 32u)) & 1u) != 0u) {
        return 0u;
    }
    // The brick's box in world units, and the ray parameters where it enters and leaves it (an
    // axis the ray runs parallel to never limits: its 1/d is ±1e30).
    let lo = vec3<f32>(b) * BRICK * u.voxel_runit.xyz - u.half_ds.xyz;
    let hi = lo + BRICK * u.voxel_runit.xyz;
    let inv = 1.0 / select(d, vec3<f32>(1e-30), abs(d) < vec3<f32>(1e-30));
    let ta = (lo - o) * inv;
    let tb = (hi - o) * inv;
    if (backward) {
        // Samples first..=i are inside, first being the first at or past the entry.
        let t_entry = max(max(min(ta.x, tb.x), min(ta.y, tb.y)), min(ta.z, tb.z));
        let first = clamp(ceil((t_entry - t0) / ds - off - 0.5), 0.0, f32(i));
        return i + 1u - u32(first);
    }
    // Samples i..next are inside, next being the first at or past the exit.
    let t_exit = min(min(max(ta.x, tb.x), max(ta.y, tb.y)), max(ta.z, tb.z));
    let next = clamp(ceil((t_exit - t0) / ds - off - 0.5), f32(i + 1u), f32(n));
    return u32(next) - i;
}
// #endif

// #if RAYMARCH
// Workgroup row r marches the image's row of 8 × 8 tiles (r · stride) mod rows, stride coprime
// to rows and near rows / φ. A software GPU (llvmpipe) hands each of its threads a contiguous
// share of the workgroups, rows at a time: in image order, on two cores one thread would march
// the top half and the other the bottom half, and where the volume fills one half more (a view
// panned or tilted) one core would idle while the other finished. In this order each share is
// spread over the whole image.
@compute @workgroup_size(8, 8, 1)
fn main(@builtin(workgroup_id) wg: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    let row = (wg.y * u32(u.rows.x)) % max(u32(u.rows.y), 1u);
    // The dispatch is one workgroup deep: wg.z is 0.
    opaque_zero = wg.z;
    march(vec3<u32>(wg.x * 8u + lid.x, row * 8u + lid.y, 0u));
}

// One pixel of the tile (gid: its pixel in the tile).
fn march(gid: vec3<u32>) {
    let tw = u32(u.image.x);
    let th = u32(u.image.y);
    if (gid.x >= tw || gid.y >= th) {
        return;
    }
    let px = f32(gid.x) + u.tile.x;
    let py = f32(gid.y) + u.tile.y;
    let fw = u.tile.z;
    let fh = u.tile.w;
    let xs = (2.0 * (px + 0.5) / fw - 1.0) * u.image.w;
    let ys = 1.0 - 2.0 * (py + 0.5) / fh;
    var o = u.eye.xyz;
    var d = u.forward.xyz;
    if (opaque(u.lut_range.w) > 0.5) {
        o = u.eye.xyz + u.right.xyz * (xs * u.image.z) + u.up.xyz * (ys * u.image.z);
    } else {
        d = normalize(u.forward.xyz + u.right.xyz * (xs * u.image.z) + u.up.xyz * (ys * u.image.z));
    }
    let idx = gid.x + gid.y * tw;
    let tt = intersect_box(o, d);
// #if MODEL_PATH
    // Sums over this pass's samples, added to the earlier passes'.
    var sum = vec4<f32>(0.0);
    let first = u32(opaque(u.path.z));
    let count = u32(opaque(u.path.w));
    for (var s = first; s < first + count; s++) {
        if (!(tt.y > tt.x)) {
            // Outside the box: the background, as an escaped path.
            if (opaque(u.background.w) < 0.5) {
                sum += vec4<f32>(u.background.rgb, 0.0);
            }
            continue;
        }
        var state = pcg_hash(u32(px) + 65536u * u32(py) + pcg_hash(s * 2654435769u + 1u));
        sum += trace_path(o + d * tt.x, d, tt.y - tt.x, &state);
    }
    if (first == 0u) {
        out_pixels[idx] = sum;
    } else {
        out_pixels[idx] += sum;
    }
    return;
// #endif
    if (!(tt.y > tt.x)) {
        out_pixels[idx] = finish(vec3<f32>(0.0), 0.0);
        return;
    }
    let t0 = tt.x;
    let t1 = tt.y;
    let ds = u.half_ds.w;
    var jitter = 0.0;
// #if JITTER
    let h = pcg_hash(u32(px) + pcg_hash(u32(py) + pcg_hash(0u)));
    jitter = f32(h >> 8u) / 16777216.0;
// #endif
    let len = t1 - t0;
    let n = min(u32(max(floor(len / ds - jitter), 0.0)) + 1u, 200000u);
// #if MODEL_PROJECTION
    // MIP, MinIP or average over the samples the transfer function makes visible.
    var acc = 0.0;
// #if MODEL_MIP
    acc = -3.0e38;
// #endif
// #if MODEL_MINIP
    acc = 3.0e38;
// #endif
    var count = 0u;
    for (var i = 0u; i < n; i++) {
        let v = value_at(o + d * (t0 + (f32(i) + jitter) * ds));
        if (classify(v, 0.0).a <= 0.0) {
            continue;
        }
        count += 1u;
// #if MODEL_MIP
        acc = max(acc, v);
// #endif
// #if MODEL_MINIP
        acc = min(acc, v);
// #endif
// #if MODEL_AVERAGE
        acc += v;
// #endif
    }
    if (count == 0u) {
        out_pixels[idx] = finish(vec3<f32>(0.0), 0.0);
        return;
    }
// #if MODEL_AVERAGE
    acc /= f32(count);
// #endif
    out_pixels[idx] = finish(classify(acc, 0.0).rgb, 1.0);
// #endif
// #if MODEL_ISO
    let iso = u.misc.y;
    var tp = t0;
    var vp = 0.0;
    for (var i = 0u; i < n; i++) {
        let t = t0 + (f32(i) + jitter) * ds;
        let v = value_at(o + d * t);
        if (i > 0u && (vp - iso) * (v - iso) <= 0.0 && vp != v) {
            var a = tp;
            var b = t;
            var va = vp;
            for (var k = 0; k < 24; k++) {
                let m = 0.5 * (a + b);
                let vm = value_at(o + d * m);
                if ((va - iso) * (vm - iso) <= 0.0) {
                    b = m;
                } else {
                    a = m;
                    va = vm;
                }
            }
            let x = o + d * (0.5 * (a + b));
            var c = classify(iso, 0.0).rgb;
// #if GRADIENTS
            let gv = gradient_at(x);
            if (dot(gv, gv) > 0.0) {
                c = blinn_phong(c, normalize(gv), -d);
            }
// #endif
            out_pixels[idx] = finish(c, 1.0);
            return;
        }
        tp = t;
        vp = v;
    }
    out_pixels[idx] = finish(vec3<f32>(0.0), 0.0);
// #endif
// #if MODEL_INTEGRAL
    let r_unit = u.voxel_runit.w;
    var c = vec3<f32>(0.0);
    var trans = 1.0;
    var j = 0u;
    // The segments (`segment`): one more than the samples of the other models when jittered.
    var off = 0.0;
    var ns = n;
// #if JITTER
    off = jitter - 1.0;
    ns = n + 1u;
// #endif
// #if PREINT
    // The first segment's start, t0 (its end, back to front: the last segment ends at the exit).
// #if BTF
    var carried = value_at(o + d * t1);
// #else
    var carried = value_at(o + d * t0);
// #endif
// #endif
    loop {
// #if SKIP
        // Past the empty bricks first, in a loop of its own whose body is a brick lookup: on a
        // software GPU (llvmpipe) a skip taken inside the sample loop costs about as much as a
        // sample (as if both sides of the branch ran for every lane of a SIMD group). The
        // samples skipped would each add exactly nothing.
        loop {
            if (j >= ns) {
                break;
            }
// #if BTF
            let si = ns - 1u - j;
            let skip = empty_samples(o, d, o + d * segment_middle(si, t0, t1, off, ds), si, t0, off, ds, ns, true);
// #else
            let skip = empty_samples(o, d, o + d * segment_middle(j, t0, t1, off, ds), j, t0, off, ds, ns, false);
// #endif
            if (skip == 0u) {
                break;
            }
            j += skip;
        }
// #endif
        if (j >= ns) {
            break;
        }
// #if BTF
        // Back to front over the same sample positions.
        let i = ns - 1u - j;
// #else
        let i = j;
// #endif
        j += 1u;
        // Segment i from t, seg long, by the midpoint rule as the CPU reference: its sample,
        // shading and scattering at its middle.
        let sg = segment(i, t0, t1, off, ds);
        let t = sg.x;
        let seg = sg.y;
        let tm = t + 0.5 * seg;
        let x = o + d * tm;
        let dv = clamp((tm - t0) / max(len, 1e-30), 0.0, 1.0);
// #if PREINT
        // A segment's end is the next one's start, so each value is read once (as the CPU
        // reference's `prev_value`): one read a segment beside the gradient's, not two (pre-integrated
        // segments are never skipped: `skip_applies`).
// #if BTF
        let vb = carried;
        let vf = value_at(o + d * t);
        carried = vf;
// #else
        let vf = carried;
        let vb = value_at(o + d * (t + seg));
        carried = vb;
// #endif
        var s = shade_segment(x, d, dv, seg * r_unit, vf, vb);
// #else
        var s = shade_sample(x, d, dv, seg * r_unit);
// #endif
// #if SCATTER
        s = scatter(x, d, s);
// #endif
// #if MODEL_EMISSION
        c += s.rgb;
// #endif
// #if MODEL_ABSORPTION
        trans *= 1.0 - s.a;
// #endif
// #if MODEL_EA
// #if BTF
        c = s.rgb + (1.0 - s.a) * c;
        trans *= 1.0 - s.a;
// #else
        c += trans * s.rgb;
        trans *= 1.0 - s.a;
// #endif
// #endif
// #if EARLY_TERMINATION
        if (trans <= u.misc.x) {
            break;
        }
// #endif
    }
// #if MODEL_EMISSION
    out_pixels[idx] = finish(c, 0.0);
// #endif
// #if MODEL_ABSORPTION
    if (opaque(u.background.w) > 0.5) {
        out_pixels[idx] = vec4<f32>(0.0, 0.0, 0.0, 1.0 - trans);
    } else {
        out_pixels[idx] = vec4<f32>(u.background.rgb * trans, 1.0);
    }
// #endif
// #if MODEL_EA
    out_pixels[idx] = finish(c, 1.0 - trans);
// #endif
// #endif
}
// #endif
