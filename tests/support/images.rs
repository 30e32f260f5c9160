//! GPU images against the CPU reference, with stated tolerances; on failure both images and their
//! difference are written under `target/gpu-test-failures`.

use volstudio::render::image::compare;

/// Asserts a GPU image within `mean_tol` and `p99_tol` of the reference; on failure writes both
/// and their difference (×10) under target/gpu-test-failures.
pub fn assert_images_close(
    gpu: &volstudio::render::Image,
    cpu: &volstudio::render::Image,
    name: &str,
    mean_tol: f64,
    p99_tol: f64,
) {
    let (w, h) = (gpu.width, gpu.height);
    assert!(gpu.is_finite(), "{name}: NaN on the GPU");
    let first = cpu.pixels[0];
    assert!(
        cpu.pixels
            .iter()
            .any(|q| (0..3).any(|k| (q[k] - first[k]).abs() > 1e-3)),
        "{name}: the reference image is empty"
    );
    let e = compare(gpu, cpu);
    eprintln!(
        "{name}: mean |Δ| {:.2e}, p99 {:.2e}, max {:.2e}",
        e.mean_abs, e.p99, e.max_abs
    );
    if e.mean_abs > mean_tol || e.p99 > p99_tol {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/gpu-test-failures");
        std::fs::create_dir_all(&dir).ok();
        let diff = volstudio::render::Image {
            width: w,
            height: h,
            pixels: gpu
                .pixels
                .iter()
                .zip(&cpu.pixels)
                .map(|(a, b)| {
                    [
                        (a[0] - b[0]).abs() * 10.0,
                        (a[1] - b[1]).abs() * 10.0,
                        (a[2] - b[2]).abs() * 10.0,
                        1.0,
                    ]
                })
                .collect(),
        };
        for (img, suffix) in [(gpu, "gpu"), (cpu, "cpu"), (&diff, "diff-x10")] {
            img.save_png(&dir.join(format!("{name}-{suffix}.png")), &[]).ok();
        }
        panic!(
            "{name}: GPU vs CPU mean |Δ| {:.5} (≤ {mean_tol}), p99 {:.5} (≤ {p99_tol}); images in {}",
            e.mean_abs,
            e.p99,
            dir.display()
        );
    }
}
