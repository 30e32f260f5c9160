// shaders/lib/box.wgsl: the ray's entry into and exit from the volume's box.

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


// #if CLIP
// The crop box and clip planes (`ClipRegion` in src/render/camera.rs): the part of the ray's
// stretch tt inside the box that they keep (empty where y ≤ x), and whether they keep a point.
// The six planes are always looped over (an unused one keeps everything), so that no loop
// bound comes from the uniforms.
fn clip_ray(o: vec3<f32>, d: vec3<f32>, tt: vec2<f32>) -> vec2<f32> {
    let inv = 1.0 / select(d, vec3<f32>(1e-30), abs(d) < vec3<f32>(1e-30));
    let p = (u.clip_lo.xyz - o) * inv;
    let q = (u.clip_hi.xyz - o) * inv;
    let mn = min(p, q);
    let mx = max(p, q);
    var a = max(tt.x, max(max(mn.x, mn.y), mn.z));
    var b = min(tt.y, min(min(mx.x, mx.y), mx.z));
    for (var i = 0u; i < 6u; i++) {
        let pl = u.clip_planes[i];
        let nd = dot(pl.xyz, d);
        let no = dot(pl.xyz, o);
        if (abs(nd) < 1e-30) {
            if (no < pl.w) {
                b = a - 1.0;
            }
        } else if (nd > 0.0) {
            a = max(a, (pl.w - no) / nd);
        } else {
            b = min(b, (pl.w - no) / nd);
        }
    }
    return vec2<f32>(a, b);
}

fn clip_inside(x: vec3<f32>) -> bool {
    var inside = all(x >= u.clip_lo.xyz) && all(x <= u.clip_hi.xyz);
    for (var i = 0u; i < 6u; i++) {
        let pl = u.clip_planes[i];
        inside = inside && dot(pl.xyz, x) >= pl.w;
    }
    return inside;
}
// #endif
