//! The CPU reference renderer against closed forms and properties, and
//! every shipped preset loaded and rendered.

use crate::support::open_ras as open;
use crate::support::{assert_close, data_dir};
use volstudio::preset::Preset;
use volstudio::render::cpu::render;
use volstudio::render::params::*;
use volstudio::render::Image;
use volstudio::transfer::{ColorPoint, OpacityPoint};
use volstudio::volume::{Volume, VoxelData};

mod clip;
mod integral;
mod oracles;
mod presets;
mod robustness;
mod scene;

fn tf(colors: &[(f64, [f64; 3])], opacity: &[(f64, f64)], ds0: f64) -> volstudio::transfer::TransferFunction1D {
    volstudio::transfer::TransferFunction1D {
        color: colors
            .iter()
            .map(|&(value, color)| ColorPoint::new(value, color))
            .collect(),
        opacity: opacity
            .iter()
            .map(|&(value, opacity)| OpacityPoint::new(value, opacity))
            .collect(),
        opacity_unit_distance: ds0,
        ..Default::default()
    }
}

/// Looking down −x at the box, orthographic, so every ray inside crosses 2 world units.
fn ortho_along_x() -> Camera {
    Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        distance: 4.0,
        projection: Projection::Orthographic,
        ortho_height: 1.0,
        ..Default::default()
    }
}

fn centre(img: &Image) -> [f64; 4] {
    img.pixels[img.width / 2 + img.width * (img.height / 2)]
}

/// A linear ramp f = (x + 1)/2 on [-1, 1] along x, seen orthographically along x: s runs 0 → 1
/// along each ray (front at x = +1, so s = 1 − t/2).
fn ramp() -> Volume {
    let n = 33;
    let mut d = Vec::new();
    for _z in 0..n {
        for _y in 0..n {
            for x in 0..n {
                d.push(x as f32 / (n - 1) as f32);
            }
        }
    }
    let mut v = Volume::new("ramp", [n, n, n], 1, VoxelData::F32(d.into()));
    v.spacing = [2.0 / (n - 1) as f64; 3];
    v
}

fn assert_finite_image(v: &Volume, p: &RenderParams, what: &str) {
    let img = render(v, 0, p, 6, 6);
    assert!(img.is_finite(), "{what}: NaN or Inf pixel");
    assert!(
        img.pixels.iter().all(|px| px[3] >= 0.0 && px[3] <= 1.0),
        "{what}: alpha out of range"
    );
}
