// shaders/lib/scatter.wgsl: single scattering, with and without shadow rays.
// #if SCATTER

// #if SHADOWS
// #if RAYMARCH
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
        var a = classify(vg.w, g).a;
// #else
        var a = classify(value_at(y), 0.0).a;
// #endif
// #if CLIP
        a = select(0.0, a, clip_inside(y));
// #endif
        tr *= 1.0 - opacity_correct(a, r);
        s += step;
    }
    return tr;
}
// #else
// The slicer's half-angle light buffer (`light_buffer` in shaders/slices.wgsl): the opacity
// between the light and this slice along the light's direction, read bilinearly where x falls.

// x in the light buffer's clip coordinates, [-1, 1]² over the box's silhouette.
fn light_plane(x: vec3<f32>) -> vec2<f32> {
    return vec2<f32>(dot(x, su.light_right.xyz), dot(x, su.light_up.xyz)) * su.light_right.w;
}

fn transmittance_to_light(x: vec3<f32>, l: vec3<f32>) -> f32 {
    let q = light_plane(x);
    return 1.0 - textureSampleLevel(light_buffer, light_sampler, vec2<f32>(0.5 + 0.5 * q.x, 0.5 - 0.5 * q.y), 0.0).a;
}
// #endif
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

