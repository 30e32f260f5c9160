// shaders/lib/skip.wgsl: the ray's segments and empty-space skipping.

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

// Where segment k (start and length `s`) is sampled, as a fraction of its length: its middle,
// but 3/8 of their length in from the entry and the exit for a jittered ray's two partial
// segments, so that the mean over the offsets is the exact integral (`sample_fraction` in the
// CPU reference, src/render/cpu/mod.rs, says why).
fn sample_fraction(k: u32, s: vec2<f32>, t1: f32) -> f32 {
// #if JITTER
    // Selects, not branches: `empty_samples` asks for segment 0 by a constant index.
    return select(select(0.5, 0.625, s.x + s.y >= t1), 0.375, k == 0u);
// #else
    return 0.5;
// #endif
}
// #endif

// #if SKIP
// Empty-space skipping: one bit per BRICK³ voxels (brick k, x fastest, in bit k % 32 of word
// k / 32), 0 where the transfer function gives no opacity anywhere in the brick's value range,
// halo included (src/gpu/skip.rs, `occupancy_bits`, builds it per frame).
// #if SKIP_UNIFORM
// In a uniform buffer on a CPU device (`skip_uniform`): lavapipe loads from a storage buffer
// lane by lane, and in a shaded frame of bench-ml that loop, one lookup a sample, was a tenth of
// the time.
@group(0) @binding(8) var<uniform> occupancy: array<vec4<u32>, OCCUPANCY_UNIFORM_VECS>;

fn occupancy_word(w: u32) -> u32 {
    return occupancy[w / 4u][w % 4u];
}
// #else
@group(0) @binding(8) var<storage, read> occupancy: array<u32>;

fn occupancy_word(w: u32) -> u32 {
    return occupancy[w];
}
// #endif

// The ray parameter of segment k's sample (`sample_fraction`).
fn segment_middle(k: u32, t0: f32, t1: f32, off: f32, ds: f32) -> f32 {
    let s = segment(k, t0, t1, off, ds);
    return s.x + sample_fraction(k, s, t1) * s.y;
}

// How many samples from sample i on (towards lower indices when `backward`) lie in the empty
// brick that holds x, sample i's position; 0 when that brick is occupied. Every sample but the
// first and last (`segment`) lies at t0 + (k + off + ½)·ds. The first and the last lie in
// their partial segments (`sample_fraction`), not always on the near side of that point: each
// is counted in from another sample's lookup only where its own position is in the brick too.
fn empty_samples(o: vec3<f32>, d: vec3<f32>, x: vec3<f32>, i: u32, t0: f32, t1: f32, off: f32, ds: f32, n: u32, backward: bool) -> u32 {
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
        var first = u32(clamp(ceil((t_entry - t0) / ds - off - 0.5), 0.0, f32(i)));
        if (first == 0u && i > 0u && segment_middle(0u, t0, t1, off, ds) < t_entry) {
            first = 1u;
        }
        return i + 1u - first;
    }
    // Samples i..next are inside, next being the first at or past the exit.
    let t_exit = min(min(max(ta.x, tb.x), max(ta.y, tb.y)), max(ta.z, tb.z));
    var next = u32(clamp(ceil((t_exit - t0) / ds - off - 0.5), f32(i + 1u), f32(n)));
    if (next == n && i + 1u < n && segment_middle(n - 1u, t0, t1, off, ds) >= t_exit) {
        next = n - 1u;
    }
    return next - i;
}
// #endif

