// shaders/lib/classify.wgsl: classification: the knotted or even 1D table, the 2D and separable tables, pre-classified
// interpolation.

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
    let tp = texel_point(voxel_coords(x));
    let f = tp.f;
    let i = tp.i;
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
