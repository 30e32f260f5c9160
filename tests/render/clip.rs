//! The crop box and clip planes: what they keep, against a volume physically cut to the box, a
//! sphere halved, and the GPU renderers against the CPU reference.

use super::*;
use crate::support::device::device;
use volstudio::gpu::features::slices_features;
use volstudio::gpu::slicer::Slicer;
use volstudio::gpu::RayMarcher;
use volstudio::render::image::compare;
use volstudio::render::Scene;

/// Tissue and bone, seen at an angle, flat (no gradients: the cut volume's one-sided gradients at
/// its new faces would differ from the crop's, which keeps the voxels beyond).
fn scene_params() -> RenderParams {
    let mut p = RenderParams::default();
    p.camera.azimuth_deg = 40.0;
    p.camera.elevation_deg = 25.0;
    p.camera.distance = 5.0;
    p.background = [0.1, 0.2, 0.3];
    p.shading.model = ShadingModel::None;
    p.transfer.one_d = tf(
        &[(0.0, [0.9, 0.5, 0.3]), (0.5, [0.8, 0.8, 0.6]), (1.0, [1.0; 3])],
        &[(0.0, 0.0), (0.1, 0.0), (0.3, 0.3), (1.0, 0.9)],
        0.05,
    );
    p
}

/// The GPU renderers' images of `p`, for the ones that draw it.
fn gpu_images(v: &Volume, p: &RenderParams, w: usize, h: usize) -> Vec<(&'static str, Image)> {
    let Some(ctx) = device() else { return Vec::new() };
    let scene = Scene::new(v, 0, p, w, h);
    let mut out = vec![("ray march", RayMarcher::new().render(&ctx, &scene, p, w, h).unwrap())];
    if slices_features(p).is_ok() {
        out.push(("slices", Slicer::new().render(&ctx, &scene, p, w, h).unwrap()));
    }
    out
}

#[test]
fn a_clip_that_cuts_nothing_changes_nothing_and_an_empty_crop_leaves_the_background() {
    let v = open("synth:tissue-bone:32");
    let p = scene_params();
    let (w, h) = (24, 24);
    let plain = render(&v, 0, &p, w, h);
    // The crop [0, 1]³ with a plane that keeps the whole box: active, cutting nothing.
    let mut all = p.clone();
    all.clip.planes = vec![ClipPlane {
        normal: [0.3, -1.0, 0.2],
        offset: -10.0,
    }];
    assert!(all.clip.is_active());
    let same = render(&v, 0, &all, w, h);
    assert_eq!(plain, same, "a clip that keeps everything changed the CPU image");
    for ((name, a), (_, b)) in gpu_images(&v, &p, w, h).iter().zip(&gpu_images(&v, &all, w, h)) {
        let e = compare(a, b);
        assert!(
            e.max_abs < 1e-6,
            "{name}: a clip that keeps everything changed the image: {e:?}"
        );
    }
    // An empty crop (a box of no width) keeps nothing: the background everywhere.
    let mut none = p.clone();
    none.clip.crop[0] = [0.5, 0.5];
    let img = render(&v, 0, &none, w, h);
    let mut images = vec![("cpu", img)];
    images.extend(gpu_images(&v, &none, w, h));
    for (name, img) in &images {
        assert!(
            img.pixels
                .iter()
                .all(|q| (0..3).all(|k| (q[k] - p.background[k]).abs() < 1e-6)),
            "{name}: an empty crop drew something"
        );
    }
    assert!(
        compare(&plain, &images[0].1).max_abs > 0.05,
        "the scene is not empty to begin with"
    );
}

#[test]
fn a_crop_equals_the_volume_cut_to_its_box() {
    // The oracle: the volume physically cut to the crop box (a new volume of the voxels inside),
    // drawn with the same camera. The world frame scales each volume's longest side to [−1, 1],
    // so the cut volume's frame is the full one moved by the box's centre and scaled by
    // r = full longest extent / cut longest extent: the camera's target, distance and the opacity
    // unit distance scale with it (the step is in voxels already). Emission–absorption and single
    // scattering with shadow rays (which must not be shadowed by what was cut away).
    let n = 33;
    let full = open(&format!("synth:tissue-bone:{n}"));
    let (x, y, z) = ((8, 24), (0, 20), (4, 32)); // voxel index ranges kept, on voxel nodes
    let mut data = Vec::new();
    for k in z.0..=z.1 {
        for j in y.0..=y.1 {
            for i in x.0..=x.1 {
                data.push(full.data.get_f64(i + n * (j + n * k)) as f32);
            }
        }
    }
    let dims = [x.1 - x.0 + 1, y.1 - y.0 + 1, z.1 - z.0 + 1];
    let mut cut = Volume::new("cut", dims, 1, VoxelData::F32(data.into()));
    cut.spacing = full.spacing;
    cut.value_scale = full.value_scale;
    cut.value_offset = full.value_offset;
    cut.update_stats();
    let m = (n - 1) as f64;
    let crop = [
        [x.0 as f64 / m, x.1 as f64 / m],
        [y.0 as f64 / m, y.1 as f64 / m],
        [z.0 as f64 / m, z.1 as f64 / m],
    ];
    // Full world: [−1, 1]³ (a cube); the box's centre and the scale to the cut's frame.
    let centre = crop.map(|[lo, hi]| -1.0 + (lo + hi));
    let r = m / (dims.iter().max().unwrap() - 1) as f64;
    let (w, h) = (28, 28);
    for model in [OpticalModel::EmissionAbsorption, OpticalModel::SingleScatteringShadows] {
        let mut p = scene_params();
        p.optics.model = model;
        p.optics.albedo = 0.9;
        p.shading.lights = vec![Light {
            headlight: false,
            direction: [0.5, -0.6, 0.7],
            color: [1.0; 3],
            intensity: 1.0,
        }];
        let mut cropped = p.clone();
        cropped.clip.crop = crop;
        let mut moved = p.clone();
        moved.camera.target = [0, 1, 2].map(|k| (p.camera.target[k] - centre[k]) * r);
        moved.camera.distance = p.camera.distance * r;
        moved.transfer.one_d.opacity_unit_distance = p.transfer.one_d.opacity_unit_distance * r;
        let a = render(&full, 0, &cropped, w, h);
        let b = render(&cut, 0, &moved, w, h);
        let e = compare(&a, &b);
        eprintln!("{model:?}: crop vs physically cut volume (CPU): {e:?}");
        // The same samples at the same places, up to the rounding of two frames.
        assert!(e.max_abs < 1e-9, "{model:?}: the crop is not the cut volume: {e:?}");
        assert!(
            compare(&a, &render(&full, 0, &p, w, h)).max_abs > 0.05,
            "the crop cut nothing visible"
        );
        // The GPU renderers: the same images within their arithmetic (f32, the classification
        // table over each volume's own range) and, for the slicer, its slices' placement.
        let (ga, gb) = (gpu_images(&full, &cropped, w, h), gpu_images(&cut, &moved, w, h));
        for ((name, x), (_, y)) in ga.iter().zip(&gb) {
            let e = compare(x, y);
            eprintln!("{model:?}: {name}: crop vs physically cut volume: {e:?}");
            let (mean, p99) = if *name == "slices" { (2e-3, 3e-2) } else { (2e-5, 2e-4) };
            assert!(
                e.mean_abs < mean && e.p99 < p99,
                "{model:?}, {name}: the crop is not the cut volume: {e:?}"
            );
        }
    }
}

#[test]
fn a_clip_plane_through_a_spheres_centre_halves_it_on_every_renderer() {
    // A solid ball (the distance field below 0.6), seen orthographically along x, cut by the
    // plane y = 0 keeping y ≥ 0 (edge-on to the view): half its disk is left, within a column of
    // pixels (the diameter in pixels) of half the pixels it covered.
    let v = open("synth:sphere:48");
    let mut p = RenderParams {
        camera: ortho_along_x(),
        ..Default::default()
    };
    p.shading.model = ShadingModel::None;
    p.transfer.one_d = tf(&[(0.0, [1.0; 3])], &[(0.0, 1.0), (0.6, 1.0), (0.6001, 0.0)], 0.01);
    let (w, h) = (64, 64);
    let covered = |img: &Image| img.pixels.iter().filter(|q| q[0] > 0.5).count() as f64;
    let mut clipped = p.clone();
    clipped.clip.planes = vec![ClipPlane {
        normal: [0.0, 1.0, 0.0],
        offset: 0.0,
    }];
    let mut images = vec![("cpu", render(&v, 0, &p, w, h), render(&v, 0, &clipped, w, h))];
    for ((name, a), (_, b)) in gpu_images(&v, &p, w, h).into_iter().zip(gpu_images(&v, &clipped, w, h)) {
        images.push((name, a, b));
    }
    for (name, whole, half) in &images {
        let (a, b) = (covered(whole), covered(half));
        // The disk's diameter in pixels: 0.6 of the half height 1 over 32 pixels, times 2.
        let diameter = 2.0 * 0.6 * (h as f64 / 2.0);
        eprintln!("{name}: the ball covers {a} pixels, clipped {b} (half {})", a / 2.0);
        assert!(a > 1000.0, "{name}: the ball covers only {a} pixels");
        assert!(
            (b - a / 2.0).abs() <= diameter,
            "{name}: clipped {b} pixels, half of {a} ± {diameter}"
        );
        // And the half kept is the +y one: image x grows with −y when looking down −x.
        let mut left_right = [0usize; 2];
        for (i, q) in half.pixels.iter().enumerate() {
            if q[0] > 0.5 {
                left_right[usize::from(i % w >= w / 2)] += 1;
            }
        }
        assert!(
            left_right[0] == 0 || left_right[1] == 0,
            "{name}: both halves are left: {left_right:?}"
        );
    }
}
