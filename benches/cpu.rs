//! CPU benchmarks of the volume layer and the contour spectrum: `cargo bench --bench cpu`
//! (or `cargo bench --bench cpu -- volume` / `-- spectrum` for one group).
//!
//! Volume: reads a 512³ u16 volume (raw and NRRD gzip) and computes gradients plus 1D and 2D
//! histograms of 256³ and 512³ volumes. Spectrum: A, V and G of a 256³ f32 sphere field for 1, 16
//! and 256 isovalues (VTK's FlyingEdges3D + MassProperties figures are in the README), 512³ u16, and
//! the component counts. Each case runs in a fresh child process so that its peak memory (VmHWM)
//! is its own; each prints a Markdown table row. Test files go to `target/bench-data`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;
use volstudio::volume::gradient::{self, GradientMethod};
use volstudio::volume::histogram::{histogram_1d, histogram_2d};
use volstudio::volume::{load, Endian, LoadOptions, RawOptions, VoxelType};

const N: usize = 512;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-data")
}

/// A smooth u16 field with some texture (compresses like real CT, not like zeros).
fn sample(x: usize, y: usize, z: usize) -> u16 {
    let (fx, fy, fz) = (
        x as f32 / N as f32 - 0.5,
        y as f32 / N as f32 - 0.5,
        z as f32 / N as f32 - 0.5,
    );
    let r = (fx * fx + fy * fy + fz * fz).sqrt();
    let base = if r < 0.4 {
        1000.0 + 2000.0 * (1.0 - r / 0.4)
    } else {
        0.0
    };
    (base + ((x * 7 + y * 13 + z * 3) % 17) as f32) as u16
}

fn prepare() -> (PathBuf, PathBuf) {
    let dir = data_dir();
    std::fs::create_dir_all(&dir).expect("create target/bench-data");
    let raw = dir.join("v512.raw");
    let nrrd = dir.join("v512.nrrd");
    if !raw.exists() || !nrrd.exists() {
        eprintln!("writing {} and {} (once)…", raw.display(), nrrd.display());
        let mut bytes = Vec::with_capacity(N * N * N * 2);
        for z in 0..N {
            for y in 0..N {
                for x in 0..N {
                    bytes.extend(sample(x, y, z).to_le_bytes());
                }
            }
        }
        std::fs::write(&raw, &bytes).expect("write raw");
        let f = std::fs::File::create(&nrrd).expect("create nrrd");
        let mut w = std::io::BufWriter::new(f);
        write!(
            w,
            "NRRD0004\ntype: uint16\ndimension: 3\nsizes: {N} {N} {N}\nendian: little\nencoding: gzip\n\n"
        )
        .unwrap();
        let mut gz = flate2::write::GzEncoder::new(w, flate2::Compression::fast());
        gz.write_all(&bytes).unwrap();
        gz.finish().unwrap();
    }
    (raw, nrrd)
}

fn peak_rss_bytes() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|k| k.parse::<u64>().ok())
        .map(|k| k * 1024)
        .unwrap_or(0)
}

/// Runs one case in this process; prints `seconds voxel_bytes` for the parent.
fn run_case(case: &str, raw: &Path, nrrd: &Path) {
    let raw_opt = LoadOptions {
        raw: Some(RawOptions {
            voxel_type: VoxelType::U16,
            dims: vec![N, N, N],
            endian: Endian::Little,
            spacing: None,
            skip: 0,
        }),
        ..Default::default()
    };
    let (secs, bytes) = match case {
        "raw" => {
            let t = Instant::now();
            let v = load(raw.to_str().unwrap(), &raw_opt).unwrap();
            (t.elapsed().as_secs_f64(), v.data.byte_len())
        }
        "nrrd-gzip" => {
            let t = Instant::now();
            let v = load(nrrd.to_str().unwrap(), &LoadOptions::default()).unwrap();
            (t.elapsed().as_secs_f64(), v.data.byte_len())
        }
        "derived-256" | "derived-512" => {
            let v = if case == "derived-256" {
                load("synth:shepp-logan:256", &LoadOptions::default()).unwrap()
            } else {
                load(raw.to_str().unwrap(), &raw_opt).unwrap()
            };
            let t = Instant::now();
            let h1 = histogram_1d(&v, 0, 256);
            let h2 = histogram_2d(&v, 0, GradientMethod::CentralDifference, 256, 256);
            std::hint::black_box((&h1, &h2));
            (t.elapsed().as_secs_f64(), v.data.byte_len())
        }
        "packed-512" => {
            let v = load(raw.to_str().unwrap(), &raw_opt).unwrap();
            let t = Instant::now();
            let g = gradient::compute_packed(&v, 0, GradientMethod::CentralDifference);
            let h1 = histogram_1d(&v, 0, 256);
            std::hint::black_box((&g.data[0], &h1));
            (t.elapsed().as_secs_f64(), v.data.byte_len())
        }
        c if c.starts_with("spectrum-") => {
            use volstudio::spectrum::{compute, Control, SpectrumParams};
            let parts: Vec<&str> = c.split('-').collect();
            let k: usize = parts[2].parse().unwrap();
            let v = if parts[1] == "256" {
                load("synth:sphere:256", &LoadOptions::default()).unwrap()
            } else {
                load(raw.to_str().unwrap(), &raw_opt).unwrap()
            };
            let p = SpectrumParams {
                isovalues: k,
                range: None,
                components: parts.get(3) == Some(&"components"),
            };
            let t = Instant::now();
            let s = compute(&v, 0, &p, &Control::default()).unwrap();
            std::hint::black_box(&s);
            (t.elapsed().as_secs_f64(), v.data.byte_len())
        }
        other => panic!("unknown case {other}"),
    };
    println!("{secs} {bytes} {}", peak_rss_bytes());
}

fn main() {
    let (raw, nrrd) = prepare();
    if let Ok(case) = std::env::var("VOLSTUDIO_BENCH_CASE") {
        run_case(&case, &raw, &nrrd);
        return;
    }
    // Warm the page cache so that "raw read" measures the reader, not the disk.
    let _ = std::fs::read(&raw);
    let exe = std::env::current_exe().unwrap();
    let group = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .unwrap_or_default();
    println!("| case | time: median of 5 (fastest) | throughput | peak memory / voxel bytes |");
    println!("|---|---|---|---|");
    for (case, label, goal) in [
        ("raw", "read 512³ u16 raw", "≥ 500 MB/s"),
        ("nrrd-gzip", "read 512³ u16 NRRD gzip", ""),
        ("derived-256", "gradient + 1D + 2D histograms, 256³ f32", "≤ 0.5 s"),
        ("derived-512", "gradient + 1D + 2D histograms, 512³ u16", ""),
        ("packed-512", "packed gradient (4 B/voxel) + 1D histogram, 512³ u16", ""),
        (
            "spectrum-256-1",
            "spectrum A+V+G, 256³ f32 sphere, 1 isovalue",
            "VTK 0.034 s",
        ),
        (
            "spectrum-256-16",
            "spectrum A+V+G, 256³ f32 sphere, 16 isovalues",
            "VTK 0.62 s",
        ),
        (
            "spectrum-256-256",
            "spectrum A+V+G, 256³ f32 sphere, 256 isovalues",
            "≤ 0.6 s; VTK 9.7 s",
        ),
        (
            "spectrum-512-256",
            "spectrum A+V+G, 512³ u16, 256 isovalues",
            "≤ 5 s, ≤ 1.5× memory",
        ),
        (
            "spectrum-256-256-components",
            "spectrum + components (join/split sweeps), 256³ f32, 256 isovalues",
            "",
        ),
        (
            "spectrum-512-256-components",
            "spectrum + components (join/split sweeps), 512³ u16, 256 isovalues",
            "",
        ),
    ] {
        let in_group = group.is_empty()
            || case.starts_with(group.as_str())
            || (group == "volume" && !case.starts_with("spectrum"));
        if !in_group {
            continue;
        }
        let mut runs: Vec<(f64, f64, f64)> = (0..5)
            .map(|_| {
                let out = std::process::Command::new(&exe)
                    .env("VOLSTUDIO_BENCH_CASE", case)
                    .output()
                    .expect("run case");
                let s = String::from_utf8_lossy(&out.stdout);
                let f: Vec<f64> = s.split_whitespace().filter_map(|x| x.parse().ok()).collect();
                assert_eq!(f.len(), 3, "case {case}: {s} {}", String::from_utf8_lossy(&out.stderr));
                (f[0], f[1], f[2])
            })
            .collect();
        runs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (t, bytes, peak) = runs[2];
        let fastest = runs[0].0;
        let mbs = bytes / t / 1e6;
        let goal = if goal.is_empty() {
            String::new()
        } else if goal.starts_with("VTK") {
            format!(" ({goal})")
        } else {
            format!(" (goal {goal})")
        };
        println!(
            "| {label}{goal} | {t:.3} s ({fastest:.3} s) | {mbs:.0} MB/s | {:.2}× |",
            peak / bytes
        );
    }
}
