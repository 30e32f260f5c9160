//! The GPU ray marcher: every composed shader variant validated by naga, the uniform mirror
//! against naga's layout, feature-off variants free of the feature's code, and GPU vs CPU reference
//! images on whatever adapter there is (lavapipe in CI). GPU tests skip loudly without an adapter
//! and fail when `CI` is set.

use crate::support::device::device;
use crate::support::images::assert_images_close;
use crate::support::open_ras as open;
use volstudio::gpu::compose;
use volstudio::gpu::features::{self, Feature, Features};
use volstudio::gpu::uniforms::Uniforms;
use volstudio::gpu::{GpuContext, RayMarcher};
use volstudio::preset::Preset;
use volstudio::render::cpu::render as cpu_render;
use volstudio::render::image::compare;
use volstudio::render::params::*;
use volstudio::render::Scene;
use volstudio::volume::Volume;

mod bricks;
mod display;
mod images;
mod scattering;
mod shaders;
mod slicer;
mod tables;
mod uploads;

fn validate(src: &str) -> naga::Module {
    let module =
        naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("WGSL parse error: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .unwrap_or_else(|e| panic!("WGSL validation error: {e:?}"));
    module
}

/// Feature sets covering every model, classification, term and blend mode, one at a time and all
/// together.
fn variants() -> Vec<RenderParams> {
    let mut out = Vec::new();
    for model in [
        OpticalModel::EmissionAbsorption,
        OpticalModel::AbsorptionOnly,
        OpticalModel::EmissionOnly,
        OpticalModel::Mip,
        OpticalModel::Minip,
        OpticalModel::Average,
        OpticalModel::Isosurface,
    ] {
        for class in [
            Classification::PostClassified,
            Classification::PreSeparate,
            Classification::PreOpacityWeighted,
        ] {
            let mut p = RenderParams::default();
            p.optics.model = model;
            p.optics.classification = class;
            out.push(p);
        }
    }
    let terms: [fn(&mut RenderParams); 12] = [
        |p| p.illustration.boundary = true,
        |p| p.illustration.silhouette = true,
        |p| p.illustration.oriented_fading = true,
        |p| p.illustration.boundary_color = true,
        |p| p.illustration.distance_color = true,
        |p| p.illustration.halos = true,
        |p| p.illustration.tone = true,
        |p| p.shading.model = ShadingModel::BlinnPhong,
        |p| p.optics.compositing = Compositing::BackToFront,
        |p| p.quality.early_termination = 0.02,
        |p| p.quality.jitter = true,
        |p| p.optics.opacity_correction = false,
    ];
    // Single scattering with and without shadow rays, each classification, and Henyey–Greenstein
    // and a mixture for the phase table.
    for model in [OpticalModel::SingleScattering, OpticalModel::SingleScatteringShadows] {
        for class in [
            Classification::PostClassified,
            Classification::PreSeparate,
            Classification::PreOpacityWeighted,
        ] {
            let mut p = RenderParams::default();
            p.optics.model = model;
            p.optics.classification = class;
            p.optics.albedo = 0.8;
            out.push(p);
        }
    }
    let mut p = RenderParams::default();
    p.optics.model = OpticalModel::SingleScatteringShadows;
    p.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g: 0.6 };
    out.push(p.clone());
    p.optics.phase = volstudio::optics::phase::Phase::Mixture {
        terms: vec![
            volstudio::optics::phase::WeightedPhase {
                weight: 1.0,
                phase: volstudio::optics::phase::Phase::Rayleigh,
            },
            volstudio::optics::phase::WeightedPhase {
                weight: 2.0,
                phase: volstudio::optics::phase::Phase::HenyeyGreenstein { g: -0.4 },
            },
        ],
    };
    p.optics.compositing = Compositing::BackToFront;
    out.push(p);
    // Pre-integration for each integral model, with shading and an opacity-modulating term.
    for model in [
        OpticalModel::EmissionAbsorption,
        OpticalModel::AbsorptionOnly,
        OpticalModel::EmissionOnly,
        OpticalModel::SingleScattering,
    ] {
        let mut p = RenderParams::default();
        p.optics.model = model;
        p.optics.classification = Classification::PreIntegrated;
        out.push(p);
    }
    let mut p = RenderParams::default();
    p.optics.classification = Classification::PreIntegrated;
    p.shading.model = ShadingModel::BlinnPhong;
    p.illustration.boundary = true;
    p.optics.compositing = Compositing::BackToFront;
    out.push(p);
    // 2D transfer functions (widgets set by the image test) in each classification order, and
    // gradient-opacity modulation of a 1D one.
    for class in [
        Classification::PostClassified,
        Classification::PreSeparate,
        Classification::PreOpacityWeighted,
    ] {
        let mut p = RenderParams::default();
        p.transfer.kind = TransferKind::TwoD;
        p.optics.classification = class;
        out.push(p);
    }
    let mut p = RenderParams::default();
    p.transfer.kind = TransferKind::TwoD;
    p.optics.model = OpticalModel::SingleScatteringShadows;
    p.shading.model = ShadingModel::BlinnPhong;
    out.push(p);
    let mut p = RenderParams::default();
    p.transfer.one_d.gradient_opacity = Some(vec![]);
    out.push(p);
    // Tricubic reconstruction (B-spline and Catmull–Rom) for the integral, the isosurface and
    // with shading; Blinn's gaseous layer with a forward-scattering phase function, and under tone
    // shading (which takes precedence).
    for r in [Reconstruction::TricubicBSpline, Reconstruction::CatmullRom] {
        for model in [OpticalModel::EmissionAbsorption, OpticalModel::Isosurface] {
            let mut p = RenderParams::default();
            p.quality.reconstruction = r;
            p.optics.model = model;
            p.shading.model = ShadingModel::BlinnPhong;
            out.push(p);
        }
    }
    let mut p = RenderParams::default();
    p.shading.model = ShadingModel::BlinnGaseous;
    p.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g: 0.5 };
    p.optics.albedo = 0.9;
    out.push(p.clone());
    p.illustration.tone = true;
    out.push(p);
    // Two, three and four lights, a headlight and world lights of other colours (the count is a
    // constant of the variant).
    for k in 2..=4 {
        let mut p = RenderParams::default();
        p.shading.model = ShadingModel::BlinnPhong;
        p.shading.lights = (0..k)
            .map(|i| Light {
                headlight: i == 0,
                direction: [[0.0, 0.0, 1.0], [1.0, 0.5, 0.2], [-0.3, 1.0, 0.4], [0.2, -0.6, -1.0]][i],
                color: [[1.0; 3], [1.0, 0.6, 0.3], [0.3, 0.6, 1.0], [0.5, 1.0, 0.5]][i],
                intensity: 0.6,
            })
            .collect();
        out.push(p);
    }
    // Multiple scattering, with a 1D and a 2D transfer function (compared statistically in
    // `multiple_scattering_on_the_gpu_…`).
    for kind in [TransferKind::OneD, TransferKind::TwoD] {
        let mut p = RenderParams::default();
        p.optics.model = OpticalModel::MultipleScattering;
        p.transfer.kind = kind;
        out.push(p);
    }
    // A crop box and clip planes, for the integral and for the shadow rays.
    for model in [
        OpticalModel::EmissionAbsorption,
        OpticalModel::SingleScatteringShadows,
        OpticalModel::Isosurface,
    ] {
        let mut p = RenderParams::default();
        p.optics.model = model;
        p.clip.crop = [[0.1, 0.9], [0.0, 0.7], [0.2, 1.0]];
        p.clip.planes = vec![ClipPlane {
            normal: [0.4, -0.3, 1.0],
            offset: -0.1,
        }];
        out.push(p);
    }
    let mut all = RenderParams::default();
    for t in terms {
        let mut p = RenderParams::default();
        t(&mut p);
        out.push(p);
        t(&mut all);
    }
    all.optics.compositing = Compositing::FrontToBack;
    out.push(all);
    out
}

/// Every ray-marcher feature set the tests compose: each of `variants()` with the shader's own
/// trilinear filter and with the texture units', with empty-space skipping where it applies, with
/// the values from the texture or from the packed buffer of each width where trilinear values are
/// read, and with the classification table in a uniform or a storage buffer; and each through
/// the brick pool.
fn raymarch_feature_sets() -> std::collections::BTreeSet<Features> {
    let vs = variants();
    assert!(vs.len() > 30, "the variant list must not be empty");
    let mut seen = std::collections::BTreeSet::new();
    for p in &vs {
        let f = Features::of(p).unwrap();
        let skips = if volstudio::gpu::skip_applies(&f) {
            vec![false, true]
        } else {
            vec![false]
        };
        let packs: &[u32] = if f.has(Feature::TRICUBIC) || f.has(Feature::CLASS_PRE) {
            &[0]
        } else {
            &[0, 8, 16, 32]
        };
        for hw in [false, true] {
            for &skip in &skips {
                // The brick pool's values come from textures, never the packed buffer.
                // Its page table in a uniform buffer (as on a CPU device) or a storage one.
                let f = f.clone().with(Feature::BRICKED, true);
                seen.insert(
                    f.clone()
                        .with(Feature::BRICKED_UNIFORM, hw == skip)
                        .with(Feature::HW_FILTER, hw)
                        .with(Feature::SKIP, skip)
                        .with(Feature::LUT_EVEN, !f.has(Feature::TF2D) || f.has(Feature::TF_SEPARABLE)),
                );
                let f = f.with(Feature::BRICKED, false);
                for &bits in packs {
                    // The table in a uniform buffer (as on a CPU device) with the 8-bit packed
                    // values and with the texture units' filter, in a storage buffer otherwise;
                    // a 1D table even or knotted, each in either buffer.
                    let lut_uniform = bits == 8 || (bits == 0 && hw);
                    let even = (hw != (bits == 8)) && (!f.has(Feature::TF2D) || f.has(Feature::TF_SEPARABLE));
                    seen.insert(
                        f.clone()
                            .with(Feature::HW_FILTER, hw)
                            .with(Feature::SKIP, skip)
                            .with(Feature::SKIP_UNIFORM, skip && lut_uniform)
                            .with(Feature::PACKED, bits > 0)
                            .with(Feature::PACKED8, bits == 8)
                            .with(Feature::PACKED16, bits == 16)
                            .with(Feature::LUT_UNIFORM, lut_uniform)
                            .with(Feature::LUT_EVEN, even),
                    );
                }
            }
        }
    }
    seen
}

/// Compares GPU and CPU images; on failure writes both and their difference under target/.
fn check(ctx: &GpuContext, rm: &mut RayMarcher, v: &Volume, p: &RenderParams, name: &str, mean_tol: f64, p99_tol: f64) {
    let (w, h) = (32, 32);
    let scene = Scene::new(v, 0, p, w, h);
    let gpu = rm.render(ctx, &scene, p, w, h).unwrap();
    let cpu = cpu_render(v, 0, p, w, h);
    assert_images_close(&gpu, &cpu, name, mean_tol, p99_tol);
}

/// Tolerances, with their reasons: the GPU computes in f32 instead of f64 and accumulates over a
/// few hundred samples (measured here: mean |Δ| ≤ 1e-6, p99 ≤ 1e-5 on lavapipe), and classifies
/// through a 1024-entry LUT interpolated linearly while the CPU evaluates the transfer function
/// exactly (no error for the piecewise-linear ramps used here when their knots fall on entries, at
/// most |TF''|·Δ²/8 otherwise). Smooth transfer functions: mean 2e-5, p99 2e-4 (about 20× the
/// measured worst case).
const MEAN: f64 = 2e-5;
const P99: f64 = 2e-4;
