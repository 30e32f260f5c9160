//! The preview policy: while the camera moves the view renders at a quarter of the size, at a step
//! that adapts to the previews' measured time (as VTK's mappers adjust their sample distance for an
//! interactive rate), and each full frame sets where the next drag's previews start.

use super::*;

/// The longest the window waits for a preview in flight before it paints without it
/// ([`StudioApp::pump`]): a bound, so that a slow preview (a large volume, the CPU reference)
/// never stalls the window for more than this.
pub const PREVIEW_WAIT: std::time::Duration = std::time::Duration::from_millis(150);

/// What a preview should take (seconds): the studio's goal is 50 ms, less the window's upload
/// and paint.
pub(crate) const PREVIEW_TARGET: f64 = 0.04;

/// How long (seconds) after the wheel's last turn the zoom counts as ended: the view renders
/// previews while the wheel turns (egui spreads each notch over several frames) and refines
/// once, this long after it stops; the whole zoom is one undo step.
pub const WHEEL_SETTLE: f64 = 0.2;

/// The coarsest preview step (voxels): beyond it a preview misses thin features altogether.
pub(crate) const MAX_PREVIEW_STEP: f64 = 4.0;

/// The range of a preview's step for a preset's step: at least the Preview level's 1 voxel and
/// the preset's own, at most [`MAX_PREVIEW_STEP`] (or the preset's step, if coarser).
pub(crate) fn preview_step_bounds(preset_step: f64) -> (f64, f64) {
    let least = if preset_step.is_finite() {
        preset_step.max(1.0)
    } else {
        1.0
    };
    (least, MAX_PREVIEW_STEP.max(least))
}

/// The next preview's step from the last one's: its time scales about as 1/step (the samples a
/// ray takes), so the step that would have met [`PREVIEW_TARGET`] is step × seconds / target;
/// the next one goes half way there (in the logarithm), so that one slow frame (the window
/// painting meanwhile) does not swing it, within `least..=most`. The sample-distance adjustment
/// VTK's volume mappers make to meet an interactive frame rate, from measured frame times.
pub(crate) fn next_preview_step(step: f64, seconds: f64, least: f64, most: f64) -> f64 {
    let Some(ideal) = step_meeting_target(step, seconds) else {
        return least;
    };
    (step * ideal).sqrt().clamp(least, most)
}

/// The step at which a frame that took `seconds` at `step` voxels would take [`PREVIEW_TARGET`],
/// its time taken as proportional to 1/step; None for a broken step or time.
fn step_meeting_target(step: f64, seconds: f64) -> Option<f64> {
    (step.is_finite() && step > 0.0 && seconds.is_finite() && seconds > 0.0).then(|| step * seconds / PREVIEW_TARGET)
}

/// What a preview (a quarter of the width and height, no jitter) costs against the full frame at
/// the same step, its time taken as proportional to 1/step. A sixteenth of the rays, but far less
/// coherent ones, and the frame's fixed costs stay, so it is a quarter rather than a sixteenth
/// (measured in the window: see CHANGELOG.md).
pub(crate) const PREVIEW_FRACTION: f64 = 0.25;

/// The previews' step after a full frame (at `full_step` voxels, `seconds` long): raised to the
/// step at which a preview would meet [`PREVIEW_TARGET`] if it cost [`PREVIEW_FRACTION`] of that
/// frame, so that the first preview of a drag is not the slowest; never lowered (the previews' own
/// times, [`next_preview_step`], are the better measure, and lower it as they come), within
/// `least..=most`.
pub(crate) fn preview_step_after_full_frame(current: f64, full_step: f64, seconds: f64, least: f64, most: f64) -> f64 {
    let current = if current.is_finite() {
        current.clamp(least, most)
    } else {
        least
    };
    let Some(ideal) = step_meeting_target(full_step, seconds * PREVIEW_FRACTION) else {
        return current;
    };
    ideal.clamp(least, most).max(current)
}

/// A preview's preset: `preset` at `step` voxels, without jitter, and for Monte Carlo a couple
/// of samples per pixel (the full count when the camera stops).
pub fn preview_preset(preset: &Preset, step: f64) -> Preset {
    let mut p = preset.clone();
    p.params.quality.step_voxels = step;
    p.params.quality.jitter = false;
    p.params.optics.samples_per_pixel = p.params.optics.samples_per_pixel.min(2);
    p
}

/// The side of the frame that [`ViewRenderers::warm_preview`] renders.
pub const WARM_SIZE: usize = 8;

#[cfg(test)]
mod tests {
    use super::*;

    /// While the camera moves, the previews' step adapts to their measured time (as VTK's mappers
    /// adjust their sample distance to meet an interactive rate): toward the step that meets
    /// `PREVIEW_TARGET`, never finer than 1 voxel or the preset's step, never coarser than
    /// `MAX_PREVIEW_STEP`, and not swung by one slow frame; a full frame raises it beforehand to what
    /// its time suggests.
    #[test]
    fn the_preview_step_adapts_to_the_previews_time_within_its_bounds() {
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
}
