// shaders/lib/common.wgsl: the uniforms and the shared bindings, and the small helpers every part uses.
// Keep in sync with `Uniforms` in src/gpu/uniforms.rs (every member is a vec4<f32>).
struct Uniforms {
    eye: vec4<f32>,
    forward: vec4<f32>,
    right: vec4<f32>,
    up: vec4<f32>,
    // xyz: half extents of the box; w: ray step ds (world units)
    half_ds: vec4<f32>,
    // xyz: world units per voxel; w: 1/ds0
    voxel_runit: vec4<f32>,
    // xyz: volume dims; w: LUT entries
    dims_lut: vec4<f32>,
    // width, height, half_height (tan(fov/2) or ortho half height), aspect
    image: vec4<f32>,
    // tile origin x, y; full width, height
    tile: vec4<f32>,
    // LUT value range lo, hi; gradient normaliser; orthographic (1) or perspective (0)
    lut_range: vec4<f32>,
    // early termination threshold; isovalue; data min; data max
    misc: vec4<f32>,
    // background rgb; transparent (1) or not
    background: vec4<f32>,
    // ambient, diffuse, specular, specular power
    shading: vec4<f32>,
    // number of lights in x
    light_count: vec4<f32>,
    // per light: direction toward the light (xyz) + intensity, colour (xyz)
    lights: array<vec4<f32>, 8>,
    boundary: vec4<f32>,    // k_gc, k_gs, k_ge
    silhouette: vec4<f32>,  // k_sc, k_ss, k_se, k_oe
    bcolor: vec4<f32>,      // k_bs, k_bv, k_be
    distance: vec4<f32>,    // k_ds, k_de
    c_b: vec4<f32>,
    tone: vec4<f32>,        // k_ta, k_td, k_ty, k_tb
    halo: vec4<f32>,        // strength
    halo_color: vec4<f32>,
    // x: gradient-magnitude entries of the classification table (1 for a 1D table)
    tf2d: vec4<f32>,
    // albedo; entries of the phase table
    scatter: vec4<f32>,
    // entries per side of the pre-integration table; reference distances of its full step
    preint: vec4<f32>,
    // data = x·texel + y: the values texture is R8Unorm or R16Unorm for 8- and 16-bit samples
    value_map: vec4<f32>,
    // multiple scattering: majorant extinction τ_max per world unit; most bounces; first sample
    // of this pass; samples in this pass
    path: vec4<f32>,
    // x: the stride of the workgroup rows' order (`row_stride`), y: the rows of workgroups.
    rows: vec4<f32>,
    // the crop box (world frame), and the clip planes: unit normal, offset (kept: n·x ≥ offset)
    clip_lo: vec4<f32>,
    clip_hi: vec4<f32>,
    clip_planes: array<vec4<f32>, 6>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var values: texture_3d<f32>;
// #if LUT_UNIFORM
// Where the table fits a uniform buffer (src/gpu/tables.rs, `LUT_UNIFORM_ENTRIES`): on a CPU device
// (lavapipe) a storage-buffer load is a loop over the lanes with a bounds check per component;
// a uniform-buffer one, going by gallivm's source, gathers without those branches.
@group(0) @binding(2) var<uniform> lut: array<vec4<f32>, LUT_UNIFORM_ENTRIES>;
// #else
@group(0) @binding(2) var<storage, read> lut: array<vec4<f32>>;
// #endif
// #if RAYMARCH
@group(0) @binding(3) var<storage, read_write> out_pixels: array<vec4<f32>>;
// #endif
// #if GRADIENTS
@group(0) @binding(4) var grads: texture_3d<f32>;
// #endif
// #if HALOS
@group(0) @binding(5) var halos: texture_3d<f32>;
// #endif
// #if HW_FILTER
// The texture units' trilinear filter, used only where the device proved it exact (src/gpu/context.rs).
@group(0) @binding(7) var linear_clamp: sampler;
// #endif

// Lavapipe (Mesa's software Vulkan) compiles a shader again, with the uniforms' values folded
// in, at every dispatch once any of its branch or loop conditions follows from uniform-buffer
// loads and constants alone (`lvp_find_inlinable_uniforms`): every new camera would cost an LLVM
// compilation. `opaque(x)` is x plus a zero that the compiler cannot see
// through (each entry point sets it from an input that is 0 at run time), so a condition on it
// follows from the uniforms no longer. A test holds every composed variant to this.
var<private> opaque_zero: u32;

fn opaque(x: f32) -> f32 {
    return x + f32(opaque_zero);
}

// The number of lights, a constant of the pipeline where it shades or scatters: set from the
// frame's `LIGHTS_k` feature when the pipeline is made (`Features::light_count` in
// src/gpu/features.rs), 0 elsewhere. A loop to a count read from the uniforms, which must be
// opaque to the compiler (above), ran on a CPU device (lavapipe) as a loop whose bound might
// differ between lanes, reading each light's uniforms lane by lane; with the count a constant the
// loop's bound is the same for every lane.
override LIGHT_COUNT: u32 = 0u;

fn light_count() -> u32 {
    return LIGHT_COUNT;
}

// 0^0 := 1 and negative bases clamp to 0 (SPEC §0): WGSL's pow(0, 0) is undefined.
fn safe_pow(x: f32, e: f32) -> f32 {
    if (opaque(e) == 0.0) {
        return 1.0;
    }
    return pow(max(x, 0.0), e);
}

fn pcg_hash(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// −ln(1 − α)/α, a segment's optical depth per unit of its opacity (1 at α = 0; α capped at
// 1 − 2⁻²⁴), by its series where 1 − α would round: emission-only adds C·τ·ds, the source term
// integrated over the segment, as `optics::depth_per_opacity` in the CPU reference.
fn depth_per_opacity(a: f32) -> f32 {
    let aa = clamp(a, 0.0, 1.0 - 1.0 / 16777216.0);
    if (aa < 0.03) {
        return 1.0 + aa * (0.5 + aa * (1.0 / 3.0 + aa * (0.25 + aa * (0.2 + aa / 6.0))));
    }
    return -log(1.0 - aa) / aa;
}

fn opacity_correct(a: f32, r: f32) -> f32 {
    let aa = clamp(a, 0.0, 1.0);
    if (opaque(r) <= 0.0) {
        return 0.0;
    }
    if (aa >= 1.0) {
        return 1.0;
    }
    // 1 − (1 − α)^r = −expm1(r·ln1p(−α)), each by its series where the direct form would round
    // (1 − α and e^y near 1 hold 2⁻²⁴ absolutely: for α = 5e-4 the direct form was off by 1e-4
    // relative, 6.5e-5 of e⁻¹ after four segments of a linear τ at step 8).
    var l = 0.0;
    if (aa < 0.03) {
        l = -aa * (1.0 + aa * (0.5 + aa * (1.0 / 3.0 + aa * (0.25 + aa * (0.2 + aa / 6.0)))));
    } else {
        l = log(1.0 - aa);
    }
    let y = r * l;
    if (y > -0.03) {
        return clamp(-y * (1.0 + y * (0.5 + y * (1.0 / 6.0 + y * (1.0 / 24.0 + y / 120.0)))), 0.0, 1.0);
    }
    return clamp(1.0 - exp(y), 0.0, 1.0);
}
