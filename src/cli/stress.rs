//! Extreme cases, generated from a seed (`volstudio trade --stress N`; a few hundred run in the
//! test suite): every illustration coefficient at 0, tiny, huge, either end of its range or just
//! outside it; steps from 0.01 to 100 voxels; |g| → 1; exponents → 0; NaN voxels; constant,
//! zero-gradient and one-voxel-thick volumes; 16-bit extremes; every optical model,
//! classification and shading. A case passes when it renders with no NaN or infinite pixel on
//! the CPU reference (and on the GPU where asked and the GPU runs it), or is refused by
//! validation with an error that names the field. It fails on a panic, a non-finite pixel, or a
//! nameless refusal.

use crate::preset::Preset;
use crate::render::params::*;
use crate::volume::{Volume, VoxelData};

/// What a run found.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Report {
    pub cases: usize,
    /// Rendered on the CPU with finite pixels.
    pub rendered: usize,
    /// Refused by validation, naming the field.
    pub refused: usize,
    /// Also rendered on the GPU with finite pixels.
    pub gpu_rendered: usize,
    /// "seed N: what went wrong", one per failed case.
    pub failures: Vec<String>,
}

/// A small deterministic generator (PCG-style LCG with an output mix).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let x = self.0;
        (x ^ (x >> 29)).wrapping_mul(0xbf58476d1ce4e5b9) ^ (x >> 32)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
    /// A value for a coefficient of range [lo, hi]: mostly an extreme inside the range, now and
    /// then one just outside it or not a number (which validation must refuse by name).
    fn extreme(&mut self, lo: f64, hi: f64, invalid: bool) -> f64 {
        if invalid {
            return [lo - 1.0, hi * 10.0 + 1.0, f64::NAN, f64::INFINITY][self.below(4)];
        }
        let tiny = lo + (hi - lo) * 1e-12;
        [
            lo,
            hi,
            tiny,
            hi - (hi - lo) * 1e-12,
            0.0f64.clamp(lo, hi),
            1.0f64.clamp(lo, hi),
            lo + (hi - lo) * self.unit(),
        ][self.below(7)]
    }
}

/// The volume of a case.
fn volume(r: &mut Rng) -> Volume {
    let f32s = |name: &str, dims: [usize; 3], f: &dyn Fn(usize, usize, usize) -> f32| {
        let mut d = Vec::with_capacity(dims.iter().product());
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    d.push(f(x, y, z));
                }
            }
        }
        let mut v = Volume::new(name, dims, 1, VoxelData::F32(d.into()));
        v.update_stats();
        v
    };
    let sphere = |x: usize, y: usize, z: usize, n: usize| {
        let c = (n as f32 - 1.0) / 2.0;
        1.0 - (((x as f32 - c).powi(2) + (y as f32 - c).powi(2) + (z as f32 - c).powi(2)).sqrt() / c.max(1.0))
    };
    match r.below(7) {
        0 => f32s("stress sphere", [6, 6, 6], &|x, y, z| sphere(x, y, z, 6)),
        1 => f32s("stress constant (zero gradient)", [5, 5, 5], &|_, _, _| 0.5),
        2 => f32s("stress one voxel thick", [7, 6, 1], &|x, y, _| (x + y) as f32 / 11.0),
        3 => f32s("stress NaN voxels", [6, 6, 6], &|x, y, z| {
            if (x + 2 * y + 3 * z) % 7 == 0 {
                f32::NAN
            } else {
                sphere(x, y, z, 6)
            }
        }),
        4 => f32s("stress thin slab", [1, 6, 6], &|_, y, z| (y * z) as f32 / 25.0),
        5 => {
            // 16-bit extremes: 0 and 65535 side by side.
            let dims = [6, 5, 4];
            let d: Vec<u16> = (0..dims.iter().product::<usize>())
                .map(|i| if (i / 3) % 2 == 0 { 0 } else { u16::MAX })
                .collect();
            let mut v = Volume::new("stress 16-bit extremes", dims, 1, VoxelData::U16(d.into()));
            v.update_stats();
            v
        }
        _ => f32s("stress huge values", [5, 5, 5], &|x, y, z| sphere(x, y, z, 5) * 1e30),
    }
}

/// The parameters of case `seed`, with the volume they render.
pub fn case(seed: u64) -> (Volume, RenderParams) {
    let mut r = Rng(seed.wrapping_mul(0x9e3779b97f4a7c15) ^ 0x5bd1e995);
    let vol = volume(&mut r);
    let mut p = RenderParams::default();
    // About one case in eight carries one invalid value.
    let bad = if r.chance(0.125) { Some(r.below(24)) } else { None };
    let il = &mut p.illustration;
    (
        il.boundary,
        il.silhouette,
        il.oriented_fading,
        il.boundary_color,
        il.distance_color,
        il.halos,
        il.tone,
    ) = (
        r.chance(0.5),
        r.chance(0.5),
        r.chance(0.5),
        r.chance(0.5),
        r.chance(0.5),
        r.chance(0.3),
        r.chance(0.4),
    );
    for (i, (_, x, lo, hi)) in crate::render::validate::illustration_ranges(il).into_iter().enumerate() {
        *x = r.extreme(lo, hi, bad == Some(i));
    }
    il.halo_radius_voxels = 1 + r.below(8) as u32;
    let (lo, hi) = (vol.stats.min, vol.stats.max);
    let span = if hi > lo { hi - lo } else { 1.0 };
    // A transfer function over the data range, at times a spike narrower than a voxel's change.
    let w = if r.chance(0.3) { span * 1e-6 } else { span * 0.3 };
    let mid = lo + span * r.unit();
    p.transfer.one_d.opacity = vec![
        crate::transfer::OpacityPoint::new(mid - w, 0.0),
        crate::transfer::OpacityPoint::new(mid, r.extreme(0.0, 1.0, bad == Some(19))),
        crate::transfer::OpacityPoint::new(mid + w, 0.0),
    ];
    p.transfer.one_d.opacity_unit_distance = [1e-6, 1.0, 1e6, 0.01][r.below(4)];
    p.optics.model = [
        OpticalModel::EmissionAbsorption,
        OpticalModel::AbsorptionOnly,
        OpticalModel::EmissionOnly,
        OpticalModel::SingleScattering,
        OpticalModel::SingleScatteringShadows,
        OpticalModel::MultipleScattering,
        OpticalModel::Mip,
        OpticalModel::Minip,
        OpticalModel::Average,
        OpticalModel::Isosurface,
    ][r.below(10)];
    p.optics.classification = [
        Classification::PostClassified,
        Classification::PreSeparate,
        Classification::PreOpacityWeighted,
        Classification::PreIntegrated,
    ][r.below(4)];
    p.optics.compositing = if r.chance(0.5) {
        Compositing::FrontToBack
    } else {
        Compositing::BackToFront
    };
    p.optics.opacity_correction = r.chance(0.8);
    p.optics.samples_per_pixel = 1 + r.below(2) as u32;
    p.optics.max_bounces = r.below(3) as u32;
    p.optics.albedo = r.extreme(0.0, 1.0, bad == Some(20));
    // |g| → 1 as far as validation allows (beyond it the phase function is a delta).
    let max_g = crate::optics::phase::MAX_HG_G;
    let g = [0.0, max_g, -max_g, 0.99][r.below(4)];
    p.optics.phase = crate::optics::phase::Phase::HenyeyGreenstein { g };
    p.optics.isovalue = mid;
    p.shading.model = [ShadingModel::None, ShadingModel::BlinnPhong, ShadingModel::BlinnGaseous][r.below(3)];
    p.shading.specular_power = r.extreme(0.0, 1e4, bad == Some(21));
    p.shading.ambient = r.extreme(0.0, 100.0, false);
    p.quality.step_voxels = [0.01, 0.05, 0.5, 7.0, 100.0][r.below(5)];
    if bad == Some(22) {
        p.quality.step_voxels = [0.0, -1.0, f64::NAN][r.below(3)];
    }
    p.quality.early_termination = r.extreme(0.0, 0.5, false);
    p.quality.jitter = r.chance(0.5);
    p.quality.reconstruction = [
        Reconstruction::Trilinear,
        Reconstruction::TricubicBSpline,
        Reconstruction::CatmullRom,
    ][r.below(3)];
    p.camera.distance = [1e-6, 0.5, 3.0, 1e6][r.below(4)];
    if bad == Some(23) {
        p.camera.distance = f64::NAN;
    }
    (vol, p)
}

/// Runs cases `first..first + n` at `size × size` pixels, on the GPU too when `gpu` holds a
/// renderer.
pub fn run(
    first: u64,
    n: usize,
    size: usize,
    mut gpu: Option<(&crate::gpu::GpuContext, &mut crate::gpu::RayMarcher)>,
) -> Report {
    let mut report = Report::default();
    for seed in first..first + n as u64 {
        report.cases += 1;
        let (vol, p) = case(seed);
        let preset = Preset {
            params: p.clone(),
            ..Preset::default()
        };
        if let Err(crate::render::InvalidParam { field, message }) = preset.validate() {
            if field.is_empty() || message.is_empty() {
                report.failures.push(format!(
                    "seed {seed}: refused without naming the field ({field:?}: {message:?})"
                ));
            } else {
                report.refused += 1;
            }
            continue;
        }
        let cpu = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            crate::render::cpu::render(&vol, 0, &p, size, size)
        }));
        match cpu {
            Err(_) => {
                report
                    .failures
                    .push(format!("seed {seed}: the CPU reference panicked on {}", vol.name));
                continue;
            }
            Ok(img) if !img.is_finite() => {
                report
                    .failures
                    .push(format!("seed {seed}: a non-finite CPU pixel on {}", vol.name));
                continue;
            }
            Ok(_) => report.rendered += 1,
        }
        if let Some((ctx, rm)) = gpu.as_mut() {
            if crate::gpu::features::Features::of(&p).is_err() {
                continue;
            }
            let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                let scene = crate::render::scene::Scene::new(&vol, 0, &p, size, size);
                rm.render(ctx, &scene, &p, size, size)
            }));
            match out {
                Ok(Ok(img)) if img.is_finite() => report.gpu_rendered += 1,
                Ok(Ok(_)) => report
                    .failures
                    .push(format!("seed {seed}: a non-finite GPU pixel on {}", vol.name)),
                Ok(Err(e)) => report.failures.push(format!("seed {seed}: the GPU failed: {e}")),
                Err(_) => report
                    .failures
                    .push(format!("seed {seed}: the GPU renderer panicked on {}", vol.name)),
            }
        }
    }
    report
}
