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

