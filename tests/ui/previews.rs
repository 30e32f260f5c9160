//! The previews while the camera moves: which one the window waits for, which it drops, their step.

/// While the camera moves the window waits for the preview of the view it just asked for: an
/// older preview arriving first does not end the wait (painting on it, the window would paint
/// while the newest renders), the wait is bounded, and what has arrived is shown either way.
#[test]
fn the_window_waits_for_the_newest_preview_not_the_one_before_it() {
    use std::sync::mpsc;
    use std::time::{Duration, Instant};
    use volstudio::ui::newest_until;
    let (tx, rx) = mpsc::channel::<u32>();
    let sender = std::thread::spawn(move || {
        tx.send(1).unwrap();
        std::thread::sleep(Duration::from_millis(60));
        tx.send(2).unwrap();
        std::thread::sleep(Duration::from_millis(400));
        tx.send(3).unwrap();
    });
    let t = Instant::now();
    assert_eq!(
        newest_until(&rx, |&g| g >= 2, Duration::from_secs(5)),
        Some(2),
        "the older one does not end the wait"
    );
    assert!(
        t.elapsed() >= Duration::from_millis(50),
        "returned after {:?}, before the wanted one was sent",
        t.elapsed()
    );
    let t = Instant::now();
    assert_eq!(
        newest_until(&rx, |&g| g >= 3, Duration::from_millis(30)),
        None,
        "nothing came within the bound"
    );
    assert!(
        t.elapsed() < Duration::from_millis(300),
        "the bound holds: {:?}",
        t.elapsed()
    );
    assert_eq!(
        newest_until(&rx, |&g| g >= 3, Duration::ZERO),
        None,
        "no wait: only what is waiting"
    );
    sender.join().unwrap();
    assert_eq!(newest_until(&rx, |&g| g >= 3, Duration::ZERO), Some(3));
}

/// A preview that finishes after the camera has stopped is not shown when the full frame is
/// already asked for (the window would repaint for a view it is leaving, on the cores the full
/// frame needs); one followed by another preview is shown meanwhile. The worker renders the
/// newest request, so the older ones waiting are dropped either way.
#[test]
fn a_preview_overtaken_by_the_full_frame_is_dropped_and_one_overtaken_by_a_preview_is_shown() {
    use std::sync::mpsc;
    use volstudio::ui::{after_preview, Next};
    // (generation, is a preview)
    let (tx, rx) = mpsc::channel::<(u32, bool)>();
    let is_preview = |q: &(u32, bool)| q.1;
    assert_eq!(after_preview(&rx, is_preview), Next::Nothing);
    tx.send((2, true)).unwrap();
    tx.send((3, false)).unwrap();
    assert_eq!(
        after_preview(&rx, is_preview),
        Next::FullFrame((3, false)),
        "the camera stopped"
    );
    tx.send((4, false)).unwrap();
    tx.send((5, true)).unwrap();
    assert_eq!(
        after_preview(&rx, is_preview),
        Next::Preview((5, true)),
        "moving again: the newest is a preview"
    );
    assert_eq!(after_preview(&rx, is_preview), Next::Nothing, "nothing left waiting");
}

/// While the camera moves, the previews' step adapts to their measured time (as VTK's mappers
/// adjust their sample distance to meet an interactive rate): toward the step that meets
/// `PREVIEW_TARGET`, never finer than 1 voxel or the preset's step, never coarser than
/// `MAX_PREVIEW_STEP`, and not swung by one slow frame; a full frame raises it beforehand to what
/// its time suggests.
#[test]
fn the_preview_step_adapts_to_the_previews_time_within_its_bounds() {
    use volstudio::ui::{
        next_preview_step, preview_step_after_full_frame, preview_step_bounds, MAX_PREVIEW_STEP, PREVIEW_FRACTION,
        PREVIEW_TARGET,
    };
    assert_eq!(preview_step_bounds(0.5), (1.0, MAX_PREVIEW_STEP));
    assert_eq!(preview_step_bounds(2.0), (2.0, MAX_PREVIEW_STEP));
    assert_eq!(
        preview_step_bounds(6.0),
        (6.0, 6.0),
        "a preset coarser than the cap keeps its step"
    );
    assert_eq!(preview_step_bounds(f64::NAN), (1.0, MAX_PREVIEW_STEP));
    // A scene whose preview takes 10 ms plus 100 ms per voxel of step⁻¹ (110 ms at 1 voxel):
    // the target is met at 100 / (40 − 10) = 3.33 voxels.
    let cost = |step: f64| 0.01 + 0.1 / step;
    let (least, most) = preview_step_bounds(1.0);
    let mut step = least;
    let mut steps = vec![step];
    for _ in 0..12 {
        step = next_preview_step(step, cost(step), least, most);
        steps.push(step);
    }
    assert!(
        steps.windows(2).all(|w| w[1] >= w[0] - 1e-12),
        "it approaches from below without overshooting back: {steps:?}"
    );
    assert!(
        (cost(step) - PREVIEW_TARGET).abs() < 0.002,
        "after 12 previews {:.1} ms at {step:.2} voxels",
        cost(step) * 1e3
    );
    // A cheap scene stays at the finest step; one that cannot meet the target stops at the cap.
    assert_eq!(next_preview_step(1.0, 0.005, least, most), least);
    assert_eq!(next_preview_step(most, 1.0, least, most), most);
    // One frame four times too slow (the window painting meanwhile) doubles the step, not four times.
    assert!((next_preview_step(1.5, 4.0 * PREVIEW_TARGET, least, most) - 3.0).abs() < 1e-12);
    // Nothing measured (a zero or broken time): the finest step.
    assert_eq!(next_preview_step(3.0, f64::NAN, least, most), least);
    assert_eq!(next_preview_step(3.0, 0.0, least, most), least);
    // A full frame raises the step to where a preview, PREVIEW_FRACTION of it, meets the target.
    let full = 0.45;
    let seeded = preview_step_after_full_frame(1.0, 1.0, full, least, most);
    assert!(
        (seeded * PREVIEW_TARGET - full * PREVIEW_FRACTION).abs() < 1e-12,
        "{seeded}"
    );
    assert!(
        seeded > 2.0 && seeded < most,
        "0.45 s at 1 voxel: a first preview at {seeded:.2} voxels"
    );
    assert_eq!(
        preview_step_after_full_frame(3.5, 1.0, full, least, most),
        3.5,
        "never lowered"
    );
    assert_eq!(
        preview_step_after_full_frame(1.0, 1.0, 0.05, least, most),
        1.0,
        "a fast frame leaves it"
    );
    assert_eq!(preview_step_after_full_frame(1.0, 1.0, 30.0, least, most), most);
    assert_eq!(preview_step_after_full_frame(2.0, 1.0, f64::NAN, least, most), 2.0);
    assert_eq!(
        preview_step_after_full_frame(f64::NAN, 1.0, f64::NAN, least, most),
        least
    );
}
