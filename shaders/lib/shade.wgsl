// shaders/lib/shade.wgsl: shading: Blinn–Phong and a sample's classification and shading in the configured order.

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

// #if MODEL_ISO
// The isosurface's colour where the ray o + t·d crosses the isovalue between ta (value va, on the
// other side of it from the value at tb): the crossing found by 24 bisections, lit by
// Blinn–Phong where there is a gradient (the isosurface is always lit, as the CPU reference's).
// The ray marcher calls it between samples, the slicer between planes.
fn iso_crossing(o: vec3<f32>, d: vec3<f32>, ta: f32, tb: f32, va: f32) -> vec3<f32> {
    let iso = u.misc.y;
    var a = ta;
    var b = tb;
    var vl = va;
    for (var k = 0; k < 24; k++) {
        let m = 0.5 * (a + b);
        let vm = value_at(o + d * m);
        if ((vl - iso) * (vm - iso) <= 0.0) {
            b = m;
        } else {
            a = m;
            vl = vm;
        }
    }
    var c = classify(iso, 0.0).rgb;
// #if GRADIENTS
    let gv = gradient_at(o + d * (0.5 * (a + b)));
    if (dot(gv, gv) > 0.0) {
        c = blinn_phong(c, normalize(gv), -d);
    }
// #endif
    return c;
}
// #endif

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

