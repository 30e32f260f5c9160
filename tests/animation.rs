//! Animation export: turntables, camera paths and sweeps, as PNG sequences, GIFs and animated
//! PNGs; a frame equals the screenshot of its view; cancelling leaves no partial file; bad
//! requests are refused naming what was wrong.

use crate::support::open_ras as open;
use std::sync::atomic::{AtomicBool, Ordering};
use volstudio::animation::{between, export, turned, Animation, AnimationError, Motion, Output};
use volstudio::preset::Preset;
use volstudio::render::params::*;

fn preset() -> Preset {
    let mut p = volstudio::preset::studio_default();
    p.params.quality.step_voxels = 1.0;
    p
}

fn run(anim: &Animation, out: Output, cancel: &AtomicBool) -> Result<std::path::PathBuf, AnimationError> {
    let v = open("synth:shepp-logan:32");
    export(
        anim,
        &preset(),
        &v,
        "synth:shepp-logan:32",
        (32, 24),
        12.0,
        out,
        None,
        cancel,
        &mut |_, _| {},
    )
}

fn turntable(frames: usize) -> Animation {
    Animation {
        motion: Motion::Turntable {
            axis: None,
            degrees: 360.0,
        },
        frames,
    }
}

#[test]
fn a_turntable_of_12_frames_is_12_distinct_pngs_the_first_the_screenshot_of_its_view() {
    let dir = tempfile::tempdir().unwrap();
    let seq = dir.path().join("seq/");
    run(&turntable(12), Output::of(&seq).unwrap(), &AtomicBool::new(false)).unwrap();
    let mut frames = Vec::new();
    for i in 0..12 {
        let f = seq.join(format!("frame_{i:04}.png"));
        frames.push(image::open(&f).unwrap().to_rgba8().into_raw());
        // Each carries its preset: the turned camera.
        let text = volstudio::render::image::png_text(&f).unwrap();
        let json = &text
            .iter()
            .find(|(k, _)| k == volstudio::render::image::PNG_PRESET_KEY)
            .unwrap()
            .1;
        let p: serde_json::Value = serde_json::from_str(json).unwrap();
        let az = p["camera"]["azimuth_deg"].as_f64().unwrap();
        assert!(
            (az - (preset().params.camera.azimuth_deg + 30.0 * i as f64)).abs() < 1e-9,
            "frame {i}: azimuth {az}"
        );
    }
    for i in 0..12 {
        for j in i + 1..12 {
            assert!(frames[i] != frames[j], "frames {i} and {j} are the same");
        }
    }
    assert!(!seq.join("frame_0012.png").exists());
    // The first frame is the screenshot at the preset's own view (the CPU reference, as here).
    let v = open("synth:shepp-logan:32");
    let shot = volstudio::render::cpu::render(&v, 0, &preset().params, 32, 24).to_rgba8();
    assert!(frames[0] == shot, "frame 0 differs from a render at its azimuth");
    assert!(
        shot.chunks(4).filter(|q| q[0] > 20).count() > 50,
        "the view shows too little to tell frames apart"
    );
}

#[test]
fn a_gif_and_an_animated_png_hold_every_frame() {
    use image::AnimationDecoder;
    let dir = tempfile::tempdir().unwrap();
    let gif = dir.path().join("t.gif");
    run(&turntable(12), Output::of(&gif).unwrap(), &AtomicBool::new(false)).unwrap();
    let dec = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(std::fs::File::open(&gif).unwrap())).unwrap();
    assert_eq!(dec.into_frames().count(), 12);
    let apng = dir.path().join("t.png");
    let path = Animation {
        motion: Motion::Path(vec![
            Camera {
                azimuth_deg: 350.0,
                ..Camera::default()
            },
            Camera {
                azimuth_deg: 10.0,
                elevation_deg: 60.0,
                ..Camera::default()
            },
        ]),
        frames: 5,
    };
    run(&path, Output::of(&apng).unwrap(), &AtomicBool::new(false)).unwrap();
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&apng).unwrap()));
    let reader = dec.read_info().unwrap();
    assert_eq!(reader.info().animation_control().map(|a| a.num_frames), Some(5));
    // Nothing else was left in the folder.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn cancelling_leaves_no_partial_file() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["c.gif", "c.png"] {
        let out = dir.path().join(name);
        let cancel = AtomicBool::new(false);
        let v = open("synth:tissue-bone:24");
        let r = export(
            &turntable(12),
            &preset(),
            &v,
            "v",
            (32, 24),
            12.0,
            Output::of(&out).unwrap(),
            None,
            &cancel,
            &mut |done, _| {
                if done == 3 {
                    cancel.store(true, Ordering::Relaxed);
                }
            },
        );
        assert!(matches!(r, Err(AnimationError::Cancelled)), "{r:?}");
        assert!(!out.exists(), "{name}: a cancelled export left its file");
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "a partial file was left behind"
    );
}

#[test]
fn the_camera_path_interpolates_on_the_orbit() {
    let a = Camera {
        azimuth_deg: 350.0,
        elevation_deg: 10.0,
        distance: 2.0,
        ..Camera::default()
    };
    let b = Camera {
        azimuth_deg: 10.0,
        elevation_deg: 50.0,
        distance: 8.0,
        target: [0.2, 0.0, -0.4],
        ..Camera::default()
    };
    assert_eq!(between(&a, &b, 0.0), a);
    let end = between(&a, &b, 1.0);
    assert!(((end.azimuth_deg - 370.0).abs() < 1e-9) && (end.distance - 8.0).abs() < 1e-9);
    let mid = between(&a, &b, 0.5);
    // The short way round (through 0°, not 180°); the distance geometrically; the target linearly.
    assert!((mid.azimuth_deg - 360.0).abs() < 1e-9, "{}", mid.azimuth_deg);
    assert!((mid.elevation_deg - 30.0).abs() < 1e-9 && (mid.distance - 4.0).abs() < 1e-9);
    assert!((mid.target[2] + 0.2).abs() < 1e-12);
    // A turn about +z is a turn of the azimuth; about x it tilts the eye over the top.
    let c = Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        ..Camera::default()
    };
    let z = turned(&c, Some([0.0, 0.0, 1.0]), 30.0);
    assert!((z.azimuth_deg - 30.0).abs() < 1e-9 && z.elevation_deg.abs() < 1e-9);
    let y = turned(&c, Some([0.0, -1.0, 0.0]), 45.0);
    assert!(
        (y.elevation_deg - 45.0).abs() < 1e-9 && y.azimuth_deg.abs() < 1e-9,
        "{y:?}"
    );
}

#[test]
fn bad_animation_requests_are_refused_naming_what_was_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let seq = Output::of(&dir.path().join("s/")).unwrap();
    let no = AtomicBool::new(false);
    let err = |a: Animation, out: Output| run(&a, out, &no).unwrap_err().to_string();
    assert!(err(turntable(0), seq.clone()).contains("frames"));
    let sweep = |field: &str| Animation {
        motion: Motion::Sweep {
            field: field.into(),
            from: 0.1,
            to: 0.9,
        },
        frames: 4,
    };
    assert!(err(sweep("optics.no_such_field"), seq.clone()).contains("optics.no_such_field"));
    let one = Animation {
        motion: Motion::Path(vec![Camera::default()]),
        frames: 4,
    };
    assert!(err(one, seq.clone()).contains("at least 2 views"));
    let axis = Animation {
        motion: Motion::Turntable {
            axis: Some([0.0; 3]),
            degrees: 360.0,
        },
        frames: 4,
    };
    assert!(err(axis, seq.clone()).contains("axis"));
    // An unwritable output: a folder where a file is.
    let file = dir.path().join("f");
    std::fs::write(&file, b"x").unwrap();
    assert!(err(turntable(2), Output::Gif(file.join("a.gif"))).contains("a.gif"));
    assert!(Output::of(std::path::Path::new("x.avi2"))
        .unwrap_err()
        .to_string()
        .contains("x.avi2"));
    // A sweep that works: the isovalue of an isosurface.
    let mut p = preset();
    p.params.optics.model = OpticalModel::Isosurface;
    let v = open("synth:tissue-bone:24");
    let out = Output::of(&dir.path().join("iso/")).unwrap();
    export(
        &sweep("optics.isovalue"),
        &p,
        &v,
        "v",
        (16, 16),
        12.0,
        out,
        None,
        &no,
        &mut |_, _| {},
    )
    .unwrap();
    assert!(dir.path().join("iso/frame_0003.png").exists());
}

#[test]
fn video_goes_through_ffmpeg_or_says_it_is_missing() {
    let dir = tempfile::tempdir().unwrap();
    let mp4 = dir.path().join("t.mp4");
    let has_ffmpeg =
        std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()).any(|d| d.join("ffmpeg").is_file());
    let r = run(&turntable(4), Output::of(&mp4).unwrap(), &AtomicBool::new(false));
    if has_ffmpeg {
        r.unwrap();
        assert!(std::fs::metadata(&mp4).unwrap().len() > 100, "an empty video");
    } else {
        let e = r.unwrap_err().to_string();
        assert!(e.contains("ffmpeg") && e.contains("t.mp4"), "{e}");
        assert!(!mp4.exists());
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        usize::from(has_ffmpeg),
        "a partial file was left"
    );
}
