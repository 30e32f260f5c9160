// The GPU ray marcher: one compute invocation per pixel, the same math as the CPU reference
// (src/render/cpu/) in f32. Composed per feature set by src/gpu/compose.rs: lines between
// `// #if NAME` and `// #endif` (with `// #else`) are kept only when NAME is enabled, so a variant
// with a feature off contains none of its code. Everything but the compute entry point (under
// RAYMARCH) is shared with the texture-slicing renderer, which appends shaders/slices.wgsl.

// #include "lib/common.wgsl"
// #include "lib/sample.wgsl"
// #include "lib/classify.wgsl"
// #include "lib/shade.wgsl"
// #include "lib/preint.wgsl"
// #include "lib/phase.wgsl"
// #include "lib/illustrate.wgsl"
// #include "lib/box.wgsl"
// #include "lib/scatter.wgsl"
// #include "lib/path.wgsl"
// #include "lib/skip.wgsl"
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
    // The stretch the crop box and clip planes keep; the distance colour's d_v stays the
    // fraction of the whole box (tt).
    var tc = tt;
// #if CLIP
    tc = clip_ray(o, d, tt);
// #endif
// #if MODEL_PATH
    // Sums over this pass's samples, added to the earlier passes'.
    var sum = vec4<f32>(0.0);
    let first = u32(opaque(u.path.z));
    let count = u32(opaque(u.path.w));
    for (var s = first; s < first + count; s++) {
        if (!(tc.y > tc.x)) {
            // Outside the box: the background, as an escaped path.
            if (opaque(u.background.w) < 0.5) {
                sum += vec4<f32>(u.background.rgb, 0.0);
            }
            continue;
        }
        var state = pcg_hash(u32(px) + 65536u * u32(py) + pcg_hash(s * 2654435769u + 1u));
        sum += trace_path(o + d * tc.x, d, tc.y - tc.x, &state);
    }
    if (first == 0u) {
        out_pixels[idx] = sum;
    } else {
        out_pixels[idx] += sum;
    }
    return;
// #endif
    if (!(tc.y > tc.x)) {
        out_pixels[idx] = finish(vec3<f32>(0.0), 0.0);
        return;
    }
    let t0 = tc.x;
    let t1 = tc.y;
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
            out_pixels[idx] = finish(iso_crossing(o, d, tp, t, vp), 1.0);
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
            let skip = empty_samples(o, d, o + d * segment_middle(si, t0, t1, off, ds), si, t0, t1, off, ds, ns, true);
// #else
            let skip = empty_samples(o, d, o + d * segment_middle(j, t0, t1, off, ds), j, t0, t1, off, ds, ns, false);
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
        let tm = t + sample_fraction(i, sg, t1) * seg;
        let x = o + d * tm;
        let dv = clamp((tm - tt.x) / max(tt.y - tt.x, 1e-30), 0.0, 1.0);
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
        c += s.rgb * depth_per_opacity(s.a);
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
