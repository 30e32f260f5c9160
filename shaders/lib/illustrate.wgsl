// shaders/lib/illustrate.wgsl: the illustration terms of a classified sample, and the background.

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
