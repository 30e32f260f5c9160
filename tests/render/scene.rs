//! The prepared scene's reuse, cancellation, and the speed/accuracy trade's measurement.

use super::*;

#[test]
fn a_scene_takes_new_parameters_as_a_freshly_prepared_one_would() {
    use volstudio::render::scene::Scene;
    use volstudio::volume::gradient::GradientMethod;
    let v = open("synth:tissue-bone:20");
    let base = RenderParams::default();
    let mut scene = Scene::new(&v, 0, &base, 24, 24);
    let mut id = scene.id();
    // Each change (in sequence) renders exactly as a scene prepared afresh with it; the
    // identity (the GPU's upload cache) changes only where the gradients were recomputed.
    let steps: Vec<(&str, fn(&mut RenderParams), bool)> = vec![
        (
            "shading on (gradients computed)",
            |p| p.shading.model = ShadingModel::BlinnPhong,
            true,
        ),
        ("a finer step", |p| p.quality.step_voxels = 0.25, false),
        ("boundary enhancement", |p| p.illustration.boundary = true, false),
        (
            "a gradient normaliser",
            |p| p.illustration.gradient_normaliser = Some(0.5),
            false,
        ),
        ("halos", |p| p.illustration.halos = true, false),
        (
            "the camera and a halo exponent",
            |p| {
                p.camera.azimuth_deg = 80.0;
                p.illustration.k_hpe = 2.0;
            },
            false,
        ),
        (
            "another gradient estimator",
            |p| p.quality.gradient = GradientMethod::Sobel,
            true,
        ),
        ("jitter", |p| p.quality.jitter = true, false),
        (
            "gradient-opacity modulation",
            |p| {
                p.transfer.one_d.gradient_opacity = Some(vec![
                    volstudio::transfer::OpacityPoint::new(0.0, 1.0),
                    volstudio::transfer::OpacityPoint::new(0.3, 0.2),
                ])
            },
            false,
        ),
        ("the converged reference's settings", |p| *p = p.converged(), false),
        (
            "back to post-classification at a coarse step",
            |p| {
                p.optics.classification = Classification::PostClassified;
                p.quality.step_voxels = 1.0;
                p.quality.jitter = true;
            },
            false,
        ),
        (
            "no term needs gradients",
            |p| {
                p.shading.model = ShadingModel::None;
                p.illustration.boundary = false;
                p.illustration.halos = false;
            },
            false,
        ),
    ];
    let mut p = base.clone();
    for (what, change, regrad) in steps {
        change(&mut p);
        scene.set_params(&v, 0, &p, 24, 24);
        let fresh = Scene::new(&v, 0, &p, 24, 24);
        assert!(
            scene.render(24, 24).pixels == fresh.render(24, 24).pixels,
            "{what}: the image differs from a freshly prepared scene's"
        );
        assert_eq!(
            scene.id() != id,
            regrad,
            "{what}: a new identity exactly when the gradients were recomputed"
        );
        id = scene.id();
    }
}

/// The studio's accuracy estimate gives up once its view has changed (`render_unless`); left
/// alone it is the scene's render.
#[test]
fn a_cancelled_render_gives_up_and_one_left_alone_is_the_render() {
    use std::sync::atomic::AtomicBool;
    use volstudio::render::scene::Scene;
    let v = open("synth:tissue-bone:24");
    let mut p = RenderParams::default();
    p.camera.azimuth_deg = 30.0;
    let s = Scene::new(&v, 0, &p, 20, 16);
    let img = s.render_unless(20, 16, &AtomicBool::new(false)).expect("not cancelled");
    assert!(img.pixels == s.render(20, 16).pixels);
    assert!(img.pixels.iter().any(|q| q[0] > 0.0), "the scene shows something");
    assert!(
        s.render_unless(20, 16, &AtomicBool::new(true)).is_none(),
        "a cancelled render gives no image"
    );
}

#[test]
fn trade_marks_the_pareto_front_and_measures_convergence_orders() {
    use volstudio::cli::trade::{mark_pareto, measure, order, Row};
    let row = |s: f64, e: f64| Row {
        label: String::new(),
        renderer: "cpu".into(),
        step_voxels: 1.0,
        seconds: s,
        rmse: e,
        max_abs: 0.0,
        psnr: 0.0,
        delta_e: 0.0,
        pareto: false,
    };
    let mut rows = vec![row(1.0, 1.0), row(2.0, 0.5), row(2.0, 2.0), row(0.5, 3.0)];
    mark_pareto(&mut rows);
    assert_eq!(
        rows.iter().map(|r| r.pareto).collect::<Vec<_>>(),
        vec![true, true, false, true]
    );
    assert_close(
        order(&[(2.0, 8.0), (1.0, 2.0), (0.5, 0.5)]),
        2.0,
        1e-12,
        "slope of a pure power law",
    );
    // On the benchmark scene post-classified samples, each at the middle of its segment, converge
    // at second order (±0.15; measured 1.90 over the five steps; at the segments' starts they
    // converged at first order, 0.83–0.95).
    let v = open("synth:marschner-lobb-u8:64");
    let p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/bench-ml.json"
    )))
    .unwrap()
    .preset
    .params;
    let (rows, orders) = measure(&v, &p, 32, 32, None).unwrap();
    assert!(rows.iter().any(|r| r.pareto) && rows.iter().all(|r| r.rmse.is_finite()));
    let post = orders.iter().find(|(k, _)| k.starts_with("post")).unwrap().1;
    assert_close(post, 2.0, 0.15, "post-classified step order");
    // Pre-integrated segments (exact between knots for linear data along the segment) converge
    // at second order once the step is fine (measured 2.09 over 1/2, 1/4, 1/8 voxel; 1.81 over
    // all five steps, the coarsest being pre-asymptotic).
    let pre = orders
        .iter()
        .find(|(k, _)| k == "pre-integrated step sweep, finest three steps")
        .unwrap()
        .1;
    assert_close(pre, 2.0, 0.15, "pre-integrated asymptotic step order");
}

#[test]
fn projecting_a_point_on_a_pixels_ray_gives_back_that_pixel() {
    // `View::project` (the view's overlay) is the inverse of `View::ray` (every renderer's rays):
    // a point anywhere along the ray through a pixel's centre lands on that centre, in
    // normalised device coordinates, for both projections and a non-square image.
    use volstudio::render::camera::View;
    let (w, h) = (40usize, 25usize);
    for projection in [Projection::Perspective, Projection::Orthographic] {
        let c = Camera {
            azimuth_deg: 20.0,
            elevation_deg: -35.0,
            target: [0.1, -0.2, 0.3],
            projection,
            ..Camera::default()
        };
        let v = View::new(&c, w, h);
        for (px, py) in [(0.0, 0.0), (17.0, 3.0), (39.0, 24.0)] {
            let (o, d) = v.ray(px, py, w, h);
            let want = [2.0 * (px + 0.5) / w as f64 - 1.0, 1.0 - 2.0 * (py + 0.5) / h as f64];
            for t in [0.5, 3.0, 9.0] {
                let got = v.project(o + d * t).expect("in front of the eye");
                assert!(
                    (got[0] - want[0]).abs() < 1e-9 && (got[1] - want[1]).abs() < 1e-9,
                    "{projection:?} pixel ({px}, {py}) at t = {t}: {got:?}, want {want:?}"
                );
            }
        }
        if projection == Projection::Perspective {
            assert!(v.project(v.eye - v.forward).is_none(), "behind the eye");
        }
    }
}
