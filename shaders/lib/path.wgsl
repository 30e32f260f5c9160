// shaders/lib/path.wgsl: multiple scattering by path tracing.
// #if MODEL_PATH
// Multiple scattering (SPEC §5), the CPU reference's `path_traced` in f32: delta tracking
// (Woodcock) of free flights against the majorant τ_max, extinction τ = −ln(1 − α)/ds0 of the
// post-classified value, scattering colour = classified colour × albedo, next-event estimation
// toward each light with ratio-tracked transmittance, new directions drawn from the phase
// function's inverse CDF (the second half of the phase table), the background as environment
// light and Russian roulette after three bounces. Each pass adds u.path.w samples per pixel to
// the running sums in out_pixels (rgb: radiance; a: coverage); the host divides.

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
        var a = classify(value_at(x + l * t), 0.0).a;
// #if CLIP
        a = select(0.0, a, clip_inside(x + l * t));
// #endif
        tr *= 1.0 - extinction_of(a) / tau_max;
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
                var s = classify(value_at(y), 0.0);
// #if CLIP
                s.a = select(0.0, s.a, clip_inside(y));
// #endif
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
