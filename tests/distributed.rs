//! Distributed sort-last rendering: the k-d decomposition, radix-k compositing and the
//! agreement on failure over threads in one process (the same code MPI runs), region reads
//! against whole reads, and the distributed image against the single-process one. Under the
//! `mpi` feature the same renders run under `mpirun` (`mpi` below).

use crate::support::{gzip, le_bytes};
use std::path::Path;
use std::sync::Arc;
use volstudio::distributed::kd::{front_to_back, Decomposition};
use volstudio::distributed::{self, agree, Comm, Source, Threads};
use volstudio::preset::Preset;
use volstudio::render::cpu::render;
use volstudio::render::image::Image;
use volstudio::render::params::*;
use volstudio::volume::{self, LoadOptions, Volume};

fn phantom(spec: &str) -> Arc<Volume> {
    Arc::new(volume::load(spec, &LoadOptions::default()).unwrap().reoriented_to_ras())
}

fn max_diff(a: &Image, b: &Image) -> f64 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..4).map(move |k| (p[k] - q[k]).abs()))
        .fold(0.0, f64::max)
}

/// The f32 partial pixels in transit round each layer to 2⁻²⁴ relative; a few layers stay far
/// below 1e-5 (the issue asks 1/255).
const TRANSIT: f64 = 1e-5;

fn shaded() -> RenderParams {
    let mut p = Preset::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/optics-emission-absorption.json"))
        .unwrap()
        .preset
        .params;
    p.quality.step_voxels = 0.5;
    p.quality.jitter = true;
    p
}

/// Cubic reconstruction, Sobel gradients, halos of radius 3, a crop and a clip plane: what no
/// preset combines, each with a reach of its own past a brick's face.
fn what_no_preset_combines() -> RenderParams {
    let mut p = shaded();
    p.quality.reconstruction = Reconstruction::TricubicBSpline;
    p.quality.gradient = volstudio::volume::gradient::GradientMethod::Sobel;
    p.illustration.halos = true;
    p.illustration.halo_radius_voxels = 3;
    p.illustration.silhouette = true;
    p.illustration.distance_color = true;
    p.clip.crop = [[0.1, 0.9], [0.0, 0.7], [0.2, 1.0]];
    p.clip.planes = vec![ClipPlane {
        normal: [1.0, 1.0, 0.0],
        offset: -0.2,
    }];
    p.camera.azimuth_deg = 200.0;
    p
}

fn cameras() -> Vec<(&'static str, Camera)> {
    let base = Camera::default();
    let at = |az: f64, el: f64, proj: Projection| Camera {
        azimuth_deg: az,
        elevation_deg: el,
        projection: proj,
        ..base.clone()
    };
    vec![
        ("along −x", at(0.0, 0.0, Projection::Perspective)),
        ("along +y", at(270.0, 0.0, Projection::Perspective)),
        ("along −z", at(0.0, 89.9, Projection::Perspective)),
        ("oblique", at(37.0, 24.0, Projection::Perspective)),
        ("oblique orthographic", at(-128.0, -31.0, Projection::Orthographic)),
    ]
}

#[test]
fn decompositions_partition_the_grid_and_the_rows() {
    for n in 1..=12 {
        let dims = [23, 17, 11];
        let d = Decomposition::new(dims, n).unwrap();
        assert_eq!(d.radices.iter().product::<usize>(), n, "{n} ranks");
        if n.is_power_of_two() {
            assert!(
                d.radices.iter().all(|&k| k == 2),
                "{n} ranks: binary swap, radices {:?}",
                d.radices
            );
        }
        // Every voxel is owned by exactly one rank, by box and by `Owned`.
        let mut count = vec![0u8; dims.iter().product()];
        for r in 0..n {
            let (lo, hi) = d.bricks[r];
            let own = d.owned(r);
            for z in lo[2]..hi[2] {
                for y in lo[1]..hi[1] {
                    for x in lo[0]..hi[0] {
                        assert!(own.contains(glam::DVec3::new(x as f64, y as f64, z as f64)));
                        count[x + dims[0] * (y + dims[1] * z)] += 1;
                    }
                }
            }
        }
        assert!(
            count.iter().all(|&c| c == 1),
            "{n} ranks: a voxel owned {:?} times",
            count.iter().max()
        );
        // A point between voxels (and past the last) is owned once too.
        for p in [
            [0.5, 0.5, 0.5],
            [11.5, 8.25, 5.5],
            [22.9, 16.99, 10.5],
            [-0.3, 20.0, 4.0],
        ] {
            let p = glam::DVec3::from(p);
            assert_eq!((0..n).filter(|&r| d.owned(r).contains(p)).count(), 1, "{n} ranks, {p}");
        }
        // The final strips cover the image once.
        let h = 37;
        let mut rows = vec![0u8; h];
        for r in 0..n {
            d.final_rows(r, h).for_each(|y| rows[y] += 1);
        }
        assert!(rows.iter().all(|&c| c == 1), "{n} ranks: rows {rows:?}");
    }
    assert!(
        Decomposition::new([2, 2, 2], 27).is_err(),
        "27 ranks cannot split 2³ voxels"
    );
}

#[test]
fn front_to_back_orders_children_along_rays() {
    let split = volstudio::distributed::kd::Split {
        axis: 0,
        cuts: vec![10, 20],
    };
    // Eye before, inside, after; parallel rays both ways.
    assert_eq!(front_to_back(&split, Some(-5.0), 1.0), vec![0, 1, 2]);
    assert_eq!(front_to_back(&split, Some(15.0), 1.0), vec![1, 2, 0]);
    assert_eq!(front_to_back(&split, Some(25.0), -1.0), vec![2, 1, 0]);
    assert_eq!(
        front_to_back(&split, Some(20.0), 1.0),
        vec![2, 1, 0],
        "on a cut: the upper slab owns it"
    );
    assert_eq!(front_to_back(&split, None, -0.3), vec![2, 1, 0]);
    assert_eq!(front_to_back(&split, None, 0.3), vec![0, 1, 2]);
}

#[test]
fn distributed_equals_one_process_for_every_count_and_view() {
    let vol = phantom("synth:tissue-bone:33");
    let src = Source::Whole(vol.clone());
    let mut worst: f64 = 0.0;
    for (view, cam) in cameras() {
        let mut p = shaded();
        p.camera = cam;
        let one = render(&vol, 0, &p, 40, 36);
        for n in [2, 3, 4, 6, 8] {
            let img = distributed::render_threads(n, &src, &p, 0, 40, 36).unwrap();
            let e = max_diff(&img, &one);
            worst = worst.max(e);
            assert!(e <= TRANSIT, "{view}, {n} ranks: max |Δ| {e:e}");
        }
        assert!(
            one.pixels.iter().any(|q| q[3] > 0.5 && q[0] > 0.05),
            "{view}: the image shows the phantom"
        );
    }
    eprintln!("distributed vs one process: worst max |Δ| {worst:e}");
}

#[test]
fn distributed_equals_one_process_for_every_model_and_term() {
    let vol = phantom("synth:ct-anatomy:40");
    let src = Source::Whole(vol.clone());
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let mut rendered = 0;
    for name in names {
        let preset = Preset::load(&dir.join(&name)).unwrap().preset;
        let mut p = preset.params.clone();
        if distributed::refusal(&p).is_some() {
            let err = distributed::render_threads(2, &src, &p, 0, 8, 8)
                .unwrap_err()
                .to_string();
            assert!(err.contains("optics.model"), "{name}: {err}");
            continue;
        }
        p.quality.step_voxels = p.quality.step_voxels.max(0.5);
        p.camera.azimuth_deg += 23.0;
        p.camera.elevation_deg = 17.0;
        // On the phantom the preset was made for where it is one (a smaller one), else on the CT head.
        let v = match preset.volume.as_deref().and_then(|s| s.strip_prefix("synth:")) {
            Some(s) if !s.starts_with("ct-anatomy") => phantom(&format!("synth:{}:33", s.split(':').next().unwrap())),
            _ => vol.clone(),
        };
        let s = if Arc::ptr_eq(&v, &vol) {
            src.clone()
        } else {
            Source::Whole(v.clone())
        };
        let one = render(&v, 0, &p, 30, 28);
        for n in [3, 4] {
            let img = distributed::render_threads(n, &s, &p, 0, 30, 28).unwrap();
            let e = max_diff(&img, &one);
            assert!(e <= TRANSIT, "{name}, {n} ranks: max |Δ| {e:e}");
        }
        rendered += 1;
    }
    assert!(rendered >= 25, "{rendered} presets compared");
    let p = what_no_preset_combines();
    let one = render(&vol, 0, &p, 30, 28);
    for n in [2, 5] {
        let e = max_diff(&distributed::render_threads(n, &src, &p, 0, 30, 28).unwrap(), &one);
        assert!(e <= TRANSIT, "cubic, Sobel, halos, clip; {n} ranks: max |Δ| {e:e}");
    }
}

#[test]
fn early_termination_costs_at_most_its_threshold() {
    let vol = phantom("synth:tissue-bone:33");
    let mut p = shaded();
    p.quality.early_termination = 0.05;
    p.transfer.one_d.opacity_unit_distance *= 0.2;
    let one = render(&vol, 0, &p, 32, 32);
    let img = distributed::render_threads(4, &Source::Whole(vol), &p, 0, 32, 32).unwrap();
    let e = max_diff(&img, &one);
    // Each stretch stops on its own transmittance, the whole ray on the whole's: both lie within
    // ε·C_max (C_max ≤ 1) of the untruncated integral.
    assert!(e <= 0.05 + TRANSIT, "max |Δ| {e}");
}

/// One process taking the bricks in turn composites in f64: only the association of the
/// compositing sums differs from the whole ray's (about 2⁻⁵² relative per layer), so 1e-12.
const IN_TURN: f64 = 1e-12;

#[test]
fn bricks_in_turn_equal_one_process_for_every_count_view_model_and_term() {
    use volstudio::distributed::serial::render_in_bricks;
    let vol = phantom("synth:tissue-bone:33");
    let mut worst: f64 = 0.0;
    for (view, cam) in cameras() {
        let mut p = shaded();
        p.camera = cam;
        let one = render(&vol, 0, &p, 40, 36);
        for n in [2, 3, 5, 8, 12] {
            let e = max_diff(&render_in_bricks(&vol, 0, &p, 40, 36, n).unwrap(), &one);
            worst = worst.max(e);
            assert!(e <= IN_TURN, "{view}, {n} bricks: max |Δ| {e:e}");
        }
    }
    // Every preset's model and terms on the CT head, and what a preset does not combine.
    let ct = phantom("synth:ct-anatomy:40");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    let mut rendered = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let mut p = Preset::load(&path).unwrap().preset.params;
        p.camera.azimuth_deg += 23.0;
        p.camera.elevation_deg = 17.0;
        if distributed::refusal(&p).is_some() {
            let err = render_in_bricks(&ct, 0, &p, 8, 8, 2).unwrap_err().to_string();
            assert!(err.contains("optics.model"), "{}: {err}", path.display());
            continue;
        }
        p.quality.step_voxels = p.quality.step_voxels.max(0.5);
        let e = max_diff(
            &render_in_bricks(&ct, 0, &p, 30, 28, 4).unwrap(),
            &render(&ct, 0, &p, 30, 28),
        );
        worst = worst.max(e);
        assert!(e <= IN_TURN, "{}: max |Δ| {e:e}", path.display());
        rendered += 1;
    }
    assert!(rendered >= 25, "{rendered} presets compared");
    let p = what_no_preset_combines();
    let e = max_diff(
        &render_in_bricks(&ct, 0, &p, 30, 28, 6).unwrap(),
        &render(&ct, 0, &p, 30, 28),
    );
    assert!(e <= IN_TURN, "cubic, Sobel, halos, clip: max |Δ| {e:e}");
    // Two settings over the same bricks (the accuracy estimate's pair), and a cancelled pair.
    use std::sync::atomic::AtomicBool;
    use volstudio::distributed::serial::render_each_in_bricks_unless;
    let pair = [shaded(), shaded().converged()];
    let images = render_each_in_bricks_unless(&ct, 0, &pair, 24, 20, 5, &AtomicBool::new(false))
        .unwrap()
        .unwrap();
    for (p, img) in pair.iter().zip(&images) {
        let e = max_diff(img, &render(&ct, 0, p, 24, 20));
        assert!(e <= IN_TURN, "step {} of a pair: max |Δ| {e:e}", p.quality.step_voxels);
    }
    assert!(max_diff(&images[0], &images[1]) > 1e-4, "the pair differs");
    let cancelled = render_each_in_bricks_unless(&ct, 0, &pair, 24, 20, 5, &AtomicBool::new(true)).unwrap();
    assert!(cancelled.is_none());
    eprintln!("bricks in turn vs one scene: worst max |Δ| {worst:e}");
}

#[test]
fn a_budget_takes_the_fewest_bricks_that_fit_it_or_says_none_does() {
    use volstudio::distributed::serial::Plan;
    use volstudio::render::brick::halo_voxels;
    let vol = phantom("synth:ct-anatomy:64");
    let p = shaded();
    // A scene holds f32 values and three f32 gradient components a voxel; a brick also its
    // samples, cut from the volume.
    let whole = 64u64.pow(3) * 16;
    let brick_voxel = 16 + vol.data.voxel_type().size() as u64;
    let fits = Plan::new(&vol, &p, whole).unwrap();
    assert_eq!((fits.bricks, fits.whole_bytes), (1, whole));
    for budget in [whole / 3, whole / 10, whole / 40] {
        let plan = Plan::new(&vol, &p, budget).unwrap();
        assert!(plan.bricks > 1 && plan.brick_bytes <= budget, "{plan:?}");
        // No fewer bricks fit (a count with no split, a prime over an axis's voxels, is none).
        for fewer in 2..plan.bricks {
            let Ok(d) = Decomposition::new(vol.dims, fewer) else {
                continue;
            };
            let largest = (0..fewer)
                .map(|r| {
                    let (lo, hi) = d.read_box(r, halo_voxels(&p));
                    (0..3).map(|k| (hi[k] - lo[k]) as u64).product::<u64>() * brick_voxel
                })
                .max()
                .unwrap();
            assert!(
                largest > budget,
                "{fewer} bricks would fit {budget} bytes too: {plan:?}"
            );
        }
        assert!(
            plan.note().contains(&format!("{} bricks", plan.bricks)),
            "{}",
            plan.note()
        );
    }
    let err = Plan::new(&vol, &p, 4096).unwrap_err();
    assert!(
        err.contains("4096 bricks fits a budget of 4 KiB") && err.contains("ct-anatomy"),
        "{err}"
    );
}

#[test]
fn compositing_sends_binary_swaps_share() {
    // Each rank's partial image is its rank number in one pixel column, opaque: the composite
    // shows, per column, the front rank; every rank sends A(1 − 1/p) bytes in the rounds.
    for n in [2, 3, 4, 6, 8] {
        let dec = Decomposition::new([64, 64, 64], n).unwrap();
        let (w, h) = (16, 24);
        let out = Threads::run(n, |c| {
            let r = c.rank();
            let mine: Vec<[f32; 4]> = (0..w * h)
                .map(|i| {
                    if i % w == r {
                        [r as f32, 0.0, 0.0, 1.0]
                    } else {
                        [0.0; 4]
                    }
                })
                .collect();
            let order = |i: usize| (0..dec.radices[i]).collect::<Vec<_>>();
            volstudio::distributed::composite::composite(c, &dec, OpticalModel::EmissionAbsorption, order, w, h, mine)
                .unwrap()
        });
        for (r, (_, t)) in out.iter().enumerate() {
            let share = (w * h * 16) as f64 * (1.0 - 1.0 / n as f64);
            // Rows split unevenly where k does not divide them: within a row per round.
            let slack = (w * 16 * dec.radices.len()) as f64;
            assert!(
                (t.round_bytes as f64 - share).abs() <= slack,
                "{n} ranks, rank {r}: {} bytes, A(1 − 1/p) = {share}",
                t.round_bytes
            );
        }
        let img = out[0].0.as_ref().unwrap();
        for i in 0..w * h {
            let want = if i % w < n {
                [(i % w) as f32, 0.0, 0.0, 1.0]
            } else {
                [0.0; 4]
            };
            assert_eq!(img[i], want, "{n} ranks, pixel {i}");
        }
    }
}

#[test]
fn a_failing_rank_stops_every_rank_and_rank_zero_names_it() {
    let out = Threads::run(4, |c| {
        let r: Result<(), String> = if c.rank() == 2 {
            Err("cannot read brick.raw: no such file".into())
        } else {
            Ok(())
        };
        agree(c, "reading the brick", r).map_err(|e| e.to_string())
    });
    let zero = out[0].as_ref().unwrap_err();
    assert!(
        zero.contains("reading the brick failed on 1 of 4 ranks") && zero.contains("rank 2: cannot read brick.raw"),
        "{zero}"
    );
    for (r, o) in out.iter().enumerate().skip(1) {
        assert!(
            o.as_ref().unwrap_err().contains("another rank failed"),
            "rank {r}: {o:?}"
        );
    }
    // A brick of a volume that does not exist: every rank fails, rank 0 lists them all.
    let src = Source::new("/nonexistent/volume.nrrd", &LoadOptions::default()).unwrap();
    let err = distributed::render_threads(3, &src, &shaded(), 0, 8, 8)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("failed on 3 of 3 ranks") && err.contains("rank 1: ") && err.contains("volume.nrrd"),
        "{err}"
    );
}

// ---- Region reads ----

/// f(x, y, z, t) = x + 7y + 50z + 1000t as u16, on a grid of `d` and `t` timesteps, x fastest.
fn samples(d: [usize; 3], t: usize) -> Vec<u16> {
    let mut v = Vec::new();
    for l in 0..t {
        for z in 0..d[2] {
            for y in 0..d[1] {
                for x in 0..d[0] {
                    v.push((x + 7 * y + 50 * z + 1000 * l) as u16);
                }
            }
        }
    }
    v
}

/// Files of one field in every regional format, some with axes that RAS reorientation flips or
/// permutes.
fn region_fixtures(dir: &Path) -> Vec<(String, LoadOptions)> {
    let d = [13, 9, 7];
    let raw = le_bytes(&samples(d, 2));
    let mut out = Vec::new();
    let mut put = |name: &str, bytes: Vec<u8>, opts: LoadOptions| {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        out.push((p.to_string_lossy().into_owned(), opts));
    };
    let nrrd = |enc: &str, space: &str| {
        format!(
            "NRRD0004\ntype: uint16\ndimension: 4\nsizes: 13 9 7 2\nkinds: domain domain domain list\nendian: little\nencoding: {enc}\n\
             space: {space}\nspace directions: (0.5,0,0) (0,0.75,0) (0,0,1.25) none\nspace origin: (3,-2,10)\n\n"
        )
    };
    put(
        "lps.nrrd",
        [nrrd("raw", "left-posterior-superior").into_bytes(), raw.clone()].concat(),
        LoadOptions::default(),
    );
    put(
        "ras.nrrd",
        [nrrd("gzip", "right-anterior-superior").into_bytes(), gzip(&raw)].concat(),
        LoadOptions::default(),
    );
    // MetaImage with axes permuted: i along +z, j along −x, k along +y.
    let mhd = "NDims = 4\nDimSize = 13 9 7 2\nElementType = MET_USHORT\nElementSpacing = 1 2 3 1\n\
               TransformMatrix = 0 0 1 -1 0 0 0 1 0\nOffset = 1 2 3\nElementDataFile = LOCAL\n";
    put(
        "perm.mha",
        [mhd.as_bytes().to_vec(), raw.clone()].concat(),
        LoadOptions::default(),
    );
    put(
        "v.raw",
        [vec![0u8; 6], raw.clone()].concat(),
        LoadOptions {
            raw: Some(volstudio::volume::RawOptions {
                voxel_type: volstudio::volume::VoxelType::U16,
                dims: vec![13, 9, 7, 2],
                endian: volstudio::volume::Endian::Little,
                spacing: None,
                skip: 6,
            }),
            series: None,
        },
    );
    // NIfTI, single file and gzipped, with a qform turning i to −x and j to −y.
    let mut h = vec![0u8; 348];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (i, v) in [4i16, 13, 9, 7, 2, 1, 1, 1].iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&v.to_le_bytes());
    }
    h[70..72].copy_from_slice(&512i16.to_le_bytes());
    h[72..74].copy_from_slice(&16i16.to_le_bytes());
    for (i, v) in [1.0f32, 0.8, 0.8, 1.5, 1.0, 1.0, 1.0, 1.0].iter().enumerate() {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352.0f32.to_le_bytes());
    h[112..116].copy_from_slice(&2.0f32.to_le_bytes());
    h[252..254].copy_from_slice(&1i16.to_le_bytes());
    h[264..268].copy_from_slice(&1.0f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    let nii = [h, vec![0; 4], raw].concat();
    put("q.nii.gz", gzip(&nii), LoadOptions::default());
    put("q.nii", nii, LoadOptions::default());
    out
}

#[test]
fn region_reads_equal_whole_reads_cut() {
    let dir = tempfile::tempdir().unwrap();
    for (spec, opts) in region_fixtures(dir.path()) {
        let whole = volume::load(&spec, &opts).unwrap().reoriented_to_ras();
        let src = Source::new(&spec, &opts).unwrap();
        let h = src.header().unwrap();
        assert!(h.note.is_none(), "{spec}: read whole ({:?})", h.note);
        assert_eq!(
            (h.dims, h.timesteps, h.spacing),
            (whole.dims, whole.timesteps, whole.spacing),
            "{spec}"
        );
        let boxes = [
            ([0, 0, 0], whole.dims),
            ([2, 1, 3], [6, 5, 4]),
            ([1, 0, 0], [whole.dims[0], 2, 1]),
        ];
        for (lo, hi) in boxes {
            let b = src.read_brick(&h, lo, hi).unwrap();
            assert_eq!(b.dims, [0, 1, 2].map(|k| hi[k] - lo[k]), "{spec} {lo:?}..{hi:?}");
            assert_eq!(b.timesteps, 2);
            for t in 0..2 {
                for z in lo[2]..hi[2] {
                    for y in lo[1]..hi[1] {
                        for x in lo[0]..hi[0] {
                            assert_eq!(
                                b.value(x - lo[0], y - lo[1], z - lo[2], t),
                                whole.value(x, y, z, t),
                                "{spec} {lo:?}..{hi:?}: voxel ({x},{y},{z},{t})"
                            );
                        }
                    }
                }
            }
            // The brick's first voxel sits where the whole volume's voxel lo does.
            for c in 0..3 {
                let at: f64 = whole.origin[c]
                    + (0..3)
                        .map(|k| whole.axes[k][c] * whole.spacing[k] * lo[k] as f64)
                        .sum::<f64>();
                assert!((b.origin[c] - at).abs() < 1e-9, "{spec} {lo:?}: origin {:?}", b.origin);
            }
        }
    }
}

#[test]
fn distributed_from_files_equals_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = shaded();
    // Data units 2·(x + 7y + 50z + 1000t) in NIfTI (scl_slope 2), the raw values elsewhere.
    use volstudio::transfer::{ColorPoint, OpacityPoint};
    p.transfer.one_d.color = vec![
        ColorPoint::new(0.0, [0.2, 0.4, 1.0]),
        ColorPoint::new(3000.0, [1.0, 0.8, 0.2]),
    ];
    p.transfer.one_d.opacity = vec![OpacityPoint::new(100.0, 0.0), OpacityPoint::new(3000.0, 0.9)];
    p.camera.azimuth_deg = 61.0;
    p.camera.elevation_deg = 28.0;
    for (spec, opts) in region_fixtures(dir.path()) {
        let whole = volume::load(&spec, &opts).unwrap().reoriented_to_ras();
        for t in [0, 1] {
            let one = render(&whole, t, &p, 24, 24);
            let img = distributed::render_threads(3, &Source::new(&spec, &opts).unwrap(), &p, t, 24, 24).unwrap();
            let e = max_diff(&img, &one);
            assert!(e <= TRANSIT, "{spec} timestep {t}: max |Δ| {e:e}");
        }
    }
}

#[test]
fn layouts_without_a_region_reader_are_read_whole_and_said_so() {
    // A NRRD whose list axis comes first: the region reader refuses the permutation, every rank
    // reads the whole file, and the image is still the one-process image.
    let dir = tempfile::tempdir().unwrap();
    let d = [13, 9, 7];
    let s = samples(d, 2);
    let mut interleaved = Vec::new();
    for i in 0..d[0] * d[1] * d[2] {
        interleaved.extend([s[i], s[i + d[0] * d[1] * d[2]]]);
    }
    let head = "NRRD0004\ntype: uint16\ndimension: 4\nsizes: 2 13 9 7\nkinds: list domain domain domain\nendian: little\nencoding: raw\n\n";
    let p = dir.path().join("listfirst.nrrd");
    std::fs::write(&p, [head.as_bytes().to_vec(), le_bytes(&interleaved)].concat()).unwrap();
    let spec = p.to_string_lossy().into_owned();
    let src = Source::new(&spec, &LoadOptions::default()).unwrap();
    let h = src.header().unwrap();
    let note = h.note.clone().unwrap_or_default();
    assert!(note.contains("read all of") && note.contains("another order"), "{note}");
    let whole = volume::load(&spec, &LoadOptions::default())
        .unwrap()
        .reoriented_to_ras();
    assert_eq!(whole.value(4, 3, 2, 1), (4 + 21 + 100 + 1000) as f64);
    let b = src.read_brick(&h, [2, 1, 3], [6, 5, 4]).unwrap();
    assert_eq!(b.value(2, 2, 0, 1), whole.value(4, 3, 3, 1));
    let mut p = shaded();
    use volstudio::transfer::{ColorPoint, OpacityPoint};
    p.transfer.one_d.color = vec![
        ColorPoint::new(0.0, [0.2, 0.4, 1.0]),
        ColorPoint::new(1500.0, [1.0, 0.8, 0.2]),
    ];
    p.transfer.one_d.opacity = vec![OpacityPoint::new(50.0, 0.0), OpacityPoint::new(1500.0, 0.9)];
    let one = render(&whole, 1, &p, 20, 20);
    let e = max_diff(&distributed::render_threads(2, &src, &p, 1, 20, 20).unwrap(), &one);
    assert!(e <= TRANSIT, "max |Δ| {e:e}");
}

#[test]
fn phantoms_generated_by_region_equal_the_whole() {
    for name in ["ct-anatomy", "marschner-lobb-u8", "torus"] {
        let whole = volstudio::volume::synth::generate(name, 21).unwrap();
        let part = volstudio::volume::synth::generate_region(name, 21, [3, 5, 7], [11, 21, 12]).unwrap();
        assert_eq!(part.dims, [8, 16, 5]);
        for z in 0..5 {
            for y in 0..16 {
                for x in 0..8 {
                    assert_eq!(part.value(x, y, z, 0), whole.value(x + 3, y + 5, z + 7, 0), "{name}");
                }
            }
        }
        assert_eq!(part.origin[1], whole.origin[1] + 5.0 * whole.spacing[1]);
    }
}

/// The same renders under `mpirun`, with the MPI build `.ci/run` makes (`VOLSTUDIO_MPI_BIN`:
/// `cargo build --features mpi`; the default build has no MPI).
mod mpi {
    use crate::support::volstudio;
    use std::path::{Path, PathBuf};
    use std::process::{Command, Output};
    use std::time::{Duration, Instant};

    fn mpi_bin() -> Option<PathBuf> {
        let bin = std::env::var_os("VOLSTUDIO_MPI_BIN").map(PathBuf::from);
        let mpirun = Command::new("mpirun")
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        match bin {
            Some(b) if mpirun && b.is_file() => Some(b),
            _ if std::env::var_os("CI").is_some() => panic!(
                "CI runs the MPI tests: build with `cargo build --features mpi`, set VOLSTUDIO_MPI_BIN to the binary, \
                 install Open MPI (.ci/run does all three)"
            ),
            _ => {
                eprintln!("SKIPPED: MPI tests need VOLSTUDIO_MPI_BIN (a `--features mpi` build) and mpirun on PATH");
                None
            }
        }
    }

    /// Runs `mpirun -np n BIN ARGS`, killed (and failed) after a minute: a hang is a failure.
    fn mpirun(bin: &Path, n: usize, args: &[&str]) -> Output {
        let mut child = Command::new("mpirun")
            .args(["--allow-run-as-root", "--oversubscribe", "-np", &n.to_string()])
            .arg(bin)
            .args(args)
            .env("RAYON_NUM_THREADS", "1")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("mpirun starts");
        let start = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if start.elapsed() > Duration::from_secs(60) {
                let _ = child.kill();
                panic!("mpirun -np {n} {args:?} hung for a minute");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        child.wait_with_output().unwrap()
    }

    fn png(p: &Path) -> image::RgbaImage {
        image::open(p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .to_rgba8()
    }

    /// Max difference in 8-bit levels.
    fn levels(a: &image::RgbaImage, b: &image::RgbaImage) -> u8 {
        assert_eq!(a.dimensions(), b.dimensions());
        a.as_raw()
            .iter()
            .zip(b.as_raw())
            .map(|(x, y)| x.abs_diff(*y))
            .max()
            .unwrap_or(0)
    }

    #[test]
    fn mpirun_equals_one_process() {
        let Some(bin) = mpi_bin() else { return };
        let dir = tempfile::tempdir().unwrap();
        let preset = Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/optics-emission-absorption.json");
        let preset = preset.to_str().unwrap();
        let views = [
            ("x", "0", "0"),
            ("y", "270", "0"),
            ("z", "0", "89.9"),
            ("oblique", "37", "24"),
        ];
        for (view, az, el) in views {
            let (az, el) = (format!("camera.azimuth_deg={az}"), format!("camera.elevation_deg={el}"));
            let common = [
                "render",
                "synth:tissue-bone:33",
                "--preset",
                preset,
                "--size",
                "48x40",
                "--set",
                &az,
                "--set",
                &el,
                "--set",
                "quality.jitter=true",
            ];
            let one = dir.path().join(format!("{view}-1.png"));
            let o = volstudio(&[&common[..], &["--renderer", "cpu", "--out", one.to_str().unwrap()]].concat());
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            for n in [2, 3, 4] {
                let out = dir.path().join(format!("{view}-{n}.png"));
                let o = mpirun(
                    &bin,
                    n,
                    &[&common[..], &["--distributed", "--out", out.to_str().unwrap()]].concat(),
                );
                let err = String::from_utf8_lossy(&o.stderr);
                assert!(o.status.success(), "{view}, {n} ranks: {err}");
                assert!(err.contains(&format!("distributed over {n} ranks")), "{err}");
                let d = levels(&png(&out), &png(&one));
                assert!(d <= 1, "{view}, {n} ranks: {d} levels from the one-process image");
            }
        }
    }

    #[test]
    fn mpirun_reads_bricks_of_a_file_and_reports_a_failed_read() {
        let Some(bin) = mpi_bin() else { return };
        let dir = tempfile::tempdir().unwrap();
        let fixtures = super::region_fixtures(dir.path());
        let (nrrd, _) = fixtures.iter().find(|(s, _)| s.ends_with("lps.nrrd")).unwrap();
        let common = [
            "render",
            nrrd.as_str(),
            "--size",
            "40x40",
            "--set",
            "camera.azimuth_deg=61",
            "--set",
            r#"transfer.one_d.opacity=[{"value":100,"opacity":0},{"value":3000,"opacity":0.9}]"#,
            "--set",
            r#"transfer.one_d.color=[{"value":0,"color":[0.2,0.4,1]},{"value":3000,"color":[1,0.8,0.2]}]"#,
        ];
        let one = dir.path().join("one.png");
        let o = volstudio(&[&common[..], &["--renderer", "cpu", "--out", one.to_str().unwrap()]].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let out = dir.path().join("three.png");
        let o = mpirun(
            &bin,
            3,
            &[&common[..], &["--distributed", "--out", out.to_str().unwrap()]].concat(),
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(!err.contains("read all of"), "every rank read only its brick: {err}");
        assert!(levels(&png(&out), &png(&one)) <= 1);
        // The preset travels in the PNG as in a one-process render.
        let bytes = std::fs::read(&out).unwrap();
        assert!(
            bytes.windows(4).any(|w| w == b"tEXt" || w == b"iTXt"),
            "the PNG carries the preset"
        );

        // A file that is gone: every rank fails, the job ends (no hang) and rank 0 names them.
        let o = mpirun(
            &bin,
            3,
            &[
                "render",
                "/nonexistent/ct.nrrd",
                "--distributed",
                "--out",
                "/tmp/never.png",
            ],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(
            err.contains("failed on 3 of 3 ranks") && err.contains("rank 2: /nonexistent/ct.nrrd"),
            "{err}"
        );
        // A model that crosses bricks is refused by name.
        let o = mpirun(
            &bin,
            2,
            &[
                "render",
                "synth:torus:24",
                "--distributed",
                "--set",
                r#"optics.model="single-scattering-shadows""#,
                "--out",
                "/tmp/never.png",
            ],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains("optics.model single-scattering-shadows"),
            "{err}"
        );
    }

    #[test]
    fn mpirun_animates_as_one_process_does() {
        let Some(bin) = mpi_bin() else { return };
        let dir = tempfile::tempdir().unwrap();
        let (one, two) = (dir.path().join("one/"), dir.path().join("two/"));
        let common = ["animate", "synth:ct-anatomy:32", "--turntable", "3", "--size", "36x30"];
        let o = volstudio(&[&common[..], &["--cpu", "--out", one.to_str().unwrap()]].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let o = mpirun(
            &bin,
            2,
            &[&common[..], &["--distributed", "--out", two.to_str().unwrap()]].concat(),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut frames: Vec<_> = std::fs::read_dir(&one)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        frames.sort();
        assert_eq!(frames.len(), 3, "{frames:?}");
        for f in frames {
            let d = levels(&png(&one.join(&f)), &png(&two.join(&f)));
            assert!(d <= 1, "{f:?}: {d} levels apart");
        }
    }

    #[test]
    fn mpirun_bench_reports_rates_and_traffic() {
        let Some(bin) = mpi_bin() else { return };
        let o = mpirun(
            &bin,
            4,
            &[
                "bench",
                "synth:tissue-bone:33",
                "--distributed",
                "--size",
                "64x64",
                "--frames",
                "2",
                "--json",
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(v["ranks"], 4);
        assert_eq!(v["radices"], serde_json::json!([2, 2]));
        let share = v["binary_swap_bytes"].as_f64().unwrap();
        assert_eq!(share, 64.0 * 64.0 * 16.0 * 0.75);
        for b in v["round_bytes_per_rank"].as_array().unwrap() {
            assert_eq!(b.as_f64().unwrap(), share, "{v}");
        }
        assert!(v["fps"].as_f64().unwrap() > 0.0);
    }
}
