// shaders/lib/preint.wgsl: pre-integrated segments.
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

