// shaders/lib/sample.wgsl: reconstruction: trilinear (the texture units' filter or eight loads), tricubic, the packed
// values buffer; the value, gradient and halo at a point.

// The trilinear weight of corner offset `o` (0 or 1 per axis) at fractional position `f`.
fn corner_weight(f: vec3<f32>, o: vec3<i32>) -> f32 {
    return select(1.0 - f.x, f.x, o.x == 1) * select(1.0 - f.y, f.y, o.y == 1) * select(1.0 - f.z, f.z, o.z == 1);
}

fn voxel_coords(x: vec3<f32>) -> vec3<f32> {
    return (x + u.half_ds.xyz) / u.voxel_runit.xyz;
}

// #if BRICKED
// The brick pool's page table (src/gpu/bricked.rs): pages[0] = (brick edge B in voxels, bricks
// per axis); then per level-0 brick, x fastest, the pool texel of its shown brick's first voxel
// (xyz) and that brick's level L (w): a brick of level L holds B voxels a side of the volume
// averaged 2^L to a voxel. A slot carries a halo of `POOL_HALO` voxels on each side, so every
// reconstruction stays within the slot of its point's brick; bricks the transfer function leaves
// empty share one slot of a value it maps to zero opacity.
// #if BRICKED_UNIFORM
// On a CPU device a storage-buffer load is a loop over the lanes; a uniform one is not.
@group(0) @binding(15) var<uniform> pages: array<vec4<u32>, PAGES_UNIFORM_VECS>;
// #else
@group(0) @binding(15) var<storage, read> pages: array<vec4<u32>>;
// #endif
// #endif

// A point in the values textures' own texels: the texel at or below it and the fraction past it.
struct TexelPoint {
    i: vec3<i32>,
    f: vec3<f32>,
};

// Continuous voxel coordinates `p` in the values textures' texels: the volume's own or, with
// BRICKED, the pool's, in the slot of p's brick. At level 0 the fraction is p's own (exact), so
// the bricked path reconstructs as the monolithic one does.
fn texel_point(p: vec3<f32>) -> TexelPoint {
// #if BRICKED
    let h = pages[0];
    let g = vec3<i32>(h.yzw);
    let b = clamp(vec3<i32>(floor(p / f32(h.x))), vec3<i32>(0), g - vec3<i32>(1));
    let e = pages[1 + b.x + g.x * (b.y + g.y * b.z)];
    let first = vec3<f32>((vec3<u32>(b) >> vec3<u32>(e.w)) * h.x);
    var q = p - first;
    if (e.w > 0u) {
        // Voxel j of level L averages voxels j·2^L … (j + 1)·2^L − 1 of level 0.
        q = (p + 0.5) * exp2(-f32(e.w)) - 0.5 - first;
    }
    let fl = floor(q);
    return TexelPoint(vec3<i32>(e.xyz) + vec3<i32>(fl), q - fl);
// #else
    let fl = floor(p);
    return TexelPoint(vec3<i32>(fl), p - fl);
// #endif
}

// The last texel of the values textures (the pool's with BRICKED, whose halos make the clamp a
// no-op inside a slot): loads clamp to it, which is clamp-to-edge addressing.
fn texel_max() -> vec3<i32> {
// #if BRICKED
    return vec3<i32>(textureDimensions(values)) - vec3<i32>(1);
// #else
    return vec3<i32>(u.dims_lut.xyz) - vec3<i32>(1);
// #endif
}

// Trilinear reconstruction by hand (R32Float and RGBA32Float are not filterable everywhere):
// eight clamped loads around continuous voxel coordinates `p`.
fn trilinear(t: texture_3d<f32>, p: vec3<f32>) -> vec4<f32> {
    let tp = texel_point(p);
    let d = texel_max();
    var v = vec4<f32>(0.0);
    for (var c = 0; c < 8; c++) {
        let o = vec3<i32>(c & 1, (c >> 1u) & 1, (c >> 2u) & 1);
        v += corner_weight(tp.f, o) * textureLoad(t, clamp(tp.i + o, vec3<i32>(0), d), 0);
    }
    return v;
}

// The value of texel `i` of the values texture (clamped to its edge), in data units.
fn load_value(i: vec3<i32>) -> f32 {
    return textureLoad(values, clamp(i, vec3<i32>(0), texel_max()), 0).x * u.value_map.x + u.value_map.y;
}

// Trilinear reconstruction of texture `t` at world position `x`.
fn reconstruct(t: texture_3d<f32>, x: vec3<f32>) -> vec4<f32> {
// #if HW_FILTER
    // Texel i's centre is at (i + 0.5)/dims in texture coordinates; clamp-to-edge as above.
// #if BRICKED
    let tp = texel_point(voxel_coords(x));
    return textureSampleLevel(t, linear_clamp, (vec3<f32>(tp.i) + tp.f + 0.5) / vec3<f32>(textureDimensions(t)), 0.0);
// #else
    return textureSampleLevel(t, linear_clamp, (voxel_coords(x) + 0.5) / u.dims_lut.xyz, 0.0);
// #endif
// #else
    return trilinear(t, voxel_coords(x));
// #endif
}

// #if TRICUBIC
// The cubic weights of the four samples around fraction t: Catmull–Rom (interpolating) or the
// cubic B-spline (approximating), as the CPU reference's `value`.
fn cubic_weights(t: f32) -> vec4<f32> {
    let t2 = t * t;
    let t3 = t2 * t;
// #if CATMULL_ROM
    return vec4<f32>((-t3 + 2.0 * t2 - t) / 2.0, (3.0 * t3 - 5.0 * t2 + 2.0) / 2.0, (-3.0 * t3 + 4.0 * t2 + t) / 2.0, (t3 - t2) / 2.0);
// #else
    let s = 1.0 - t;
    return vec4<f32>(s * s * s / 6.0, (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0, (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0, t3 / 6.0);
// #endif
}

// Tricubic reconstruction from the 4 × 4 × 4 samples around continuous voxel coordinates p
// (clamped at the faces), then clamped to the data range (Catmull–Rom overshoots).
fn tricubic(p: vec3<f32>) -> f32 {
    let tp = texel_point(p);
    let f = tp.f;
    let i = tp.i - vec3<i32>(1);
    let wx = cubic_weights(f.x);
    let wy = cubic_weights(f.y);
    let wz = cubic_weights(f.z);
    var v = 0.0;
    for (var c = 0; c < 4; c++) {
        for (var bj = 0; bj < 4; bj++) {
            var row = 0.0;
            for (var a = 0; a < 4; a++) {
                row += wx[a] * load_value(i + vec3<i32>(a, bj, c));
            }
            v += wz[c] * wy[bj] * row;
        }
    }
    return clamp(v, u.misc.z, u.misc.w);
}
// #endif

// #if PACKED
// The values as one 32-bit word per voxel in a storage buffer, reconstructed by hand: on a CPU
// device two to eight word loads cost less than a texture sample (src/gpu/upload.rs,
// `packed_values`). PACKED8: the 8-bit codes at (x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1) of
// slice z; PACKED16: the 16-bit codes at x and x + 1; neither: the f32 value. Neighbours past a
// face repeat it. data = code·value_map.z + value_map.w.
@group(0) @binding(11) var<storage, read> packed: array<u32>;

fn packed_value(x: vec3<f32>) -> f32 {
    let dm = u.dims_lut.xyz - vec3<f32>(1.0);
    // Clamping the coordinates to the voxel centres is clamp-to-edge addressing.
    let p = clamp(voxel_coords(x), vec3<f32>(0.0), dm);
    // The cell's low corner, one short of the far face, where the weight reaches 1.
    let b = min(floor(p), max(dm - vec3<f32>(1.0), vec3<f32>(0.0)));
    let f = p - b;
    let i = vec3<u32>(b);
    let w = u32(u.dims_lut.x);
    let slab = w * u32(u.dims_lut.y);
    let k = i.x + w * i.y + slab * i.z;
    // Strides to the next row and slice; 0 along an axis one voxel thick (its weight is 0).
    let sy = select(w, 0u, dm.y < 0.5);
    let sz = select(slab, 0u, dm.z < 0.5);
// #if PACKED8
    let m = vec4<u32>(255u);
    let sh = vec4<u32>(0u, 8u, 16u, 24u);
    let c = mix(vec4<f32>((vec4<u32>(packed[k]) >> sh) & m), vec4<f32>((vec4<u32>(packed[k + sz]) >> sh) & m), f.z);
    let r = mix(c.xz, c.yw, f.x);
    let v = mix(r.x, r.y, f.y);
// #else
    // The four x-rows (y, z), (y + 1, z), (y, z + 1), (y + 1, z + 1), each along x.
// #if PACKED16
    let q = vec4<u32>(packed[k], packed[k + sy], packed[k + sz], packed[k + sy + sz]);
    let e = mix(vec4<f32>(q & vec4<u32>(0xffffu)), vec4<f32>(q >> vec4<u32>(16u)), f.x);
// #else
    let sx = select(1u, 0u, dm.x < 0.5);
    let q0 = bitcast<vec4<f32>>(vec4<u32>(packed[k], packed[k + sy], packed[k + sz], packed[k + sy + sz]));
    let k1 = k + sx;
    let q1 = bitcast<vec4<f32>>(vec4<u32>(packed[k1], packed[k1 + sy], packed[k1 + sz], packed[k1 + sy + sz]));
    let e = mix(q0, q1, f.x);
// #endif
    let r = mix(e.xz, e.yw, f.y);
    let v = mix(r.x, r.y, f.z);
// #endif
    return v * u.value_map.z + u.value_map.w;
}
// #endif

fn value_at(x: vec3<f32>) -> f32 {
// #if PACKED
    return packed_value(x);
// #else
// #if TRICUBIC
    return tricubic(voxel_coords(x));
// #else
    // The map is affine, so it commutes with trilinear interpolation.
    return reconstruct(values, x).x * u.value_map.x + u.value_map.y;
// #endif
// #endif
}

// #if GRADIENTS
fn gradient_at(x: vec3<f32>) -> vec3<f32> {
    return reconstruct(grads, x).xyz;
}

// The gradient (xyz) and the value (w) at x. The gradients texture carries the values in its w
// (`Volumes::ensure` in src/gpu/upload.rs), so one trilinear sample gives both: on a CPU device
// (lavapipe) each texture sample is a long software routine. Tricubic values come from their own
// reconstruction.
fn value_and_gradient(x: vec3<f32>) -> vec4<f32> {
// #if TRICUBIC
    return vec4<f32>(gradient_at(x), value_at(x));
// #else
    return reconstruct(grads, x);
// #endif
}
// #endif

// #if HALOS
fn halo_at(x: vec3<f32>) -> f32 {
    return reconstruct(halos, x).x;
}
// #endif
