//! The spectrum over time: every timestep's spectrum of a 4D volume as an isovalue × time heat map
//! of one quantity (A, V, G or β₀), on a linear or a log scale, computed in the background with
//! progress and cancellation (the studio's spectrum tab).

use super::{compute, topology, Control, Spectrum, SpectrumError, SpectrumParams};
use crate::volume::Volume;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// The quantity a heat map shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Quantity {
    /// Isosurface area A(w).
    #[default]
    Area,
    /// Volume where f ≤ w.
    VolumeBelow,
    /// Gradient integral G(w).
    GradientIntegral,
    /// Connected components β₀(w) (counted in a second, slower stage).
    Components,
}

impl Quantity {
    pub const ALL: [Quantity; 4] = [
        Quantity::Area,
        Quantity::VolumeBelow,
        Quantity::GradientIntegral,
        Quantity::Components,
    ];

    /// Its name on the tab.
    pub fn label(self) -> &'static str {
        match self {
            Quantity::Area => "A",
            Quantity::VolumeBelow => "V",
            Quantity::GradientIntegral => "G",
            Quantity::Components => "β₀",
        }
    }

    /// The quantity's values over a spectrum's isovalues, where it has them (β₀ once counted).
    pub fn of(self, s: &Spectrum) -> Option<Vec<f64>> {
        match self {
            Quantity::Area => Some(s.area.clone()),
            Quantity::VolumeBelow => Some(s.volume_below.clone()),
            Quantity::GradientIntegral => Some(s.gradient_integral.clone()),
            Quantity::Components => s.components.as_ref().map(|c| c.iter().map(|&n| n as f64).collect()),
        }
    }
}

/// A heat map: `cells[t · k + i]` is timestep t at isovalue i, scaled to [0, 1] over [lo, hi];
/// NaN where a log scale has no value (≤ 0).
#[derive(Clone, Debug, PartialEq)]
pub struct Heat {
    pub k: usize,
    pub timesteps: usize,
    pub cells: Vec<f64>,
    /// The values the scale spans (the smallest positive and the largest on a log scale).
    pub lo: f64,
    pub hi: f64,
}

/// The heat map of quantity `q` over `spectra` (one a timestep, on one isovalue grid), linear from
/// 0 to the largest value or, with `log`, log10 from the smallest positive value to the largest;
/// `None` where a spectrum lacks the quantity or the spectra disagree on the grid.
pub fn heat(spectra: &[Spectrum], q: Quantity, log: bool) -> Option<Heat> {
    let k = spectra.first()?.isovalues.len();
    let rows: Vec<Vec<f64>> = spectra
        .iter()
        .map(|s| q.of(s).filter(|v| v.len() == k))
        .collect::<Option<_>>()?;
    let all = || rows.iter().flatten().copied().filter(|v| v.is_finite());
    let hi = all().fold(0.0, f64::max);
    let (lo, scale): (f64, Box<dyn Fn(f64) -> f64>) = if log {
        let lo = all().filter(|&v| v > 0.0).fold(f64::INFINITY, f64::min);
        if !lo.is_finite() {
            return Some(Heat {
                k,
                timesteps: rows.len(),
                cells: vec![f64::NAN; k * rows.len()],
                lo: 0.0,
                hi,
            });
        }
        let (a, b) = (lo.log10(), hi.log10());
        (
            lo,
            Box::new(move |v: f64| {
                if v > 0.0 {
                    if b > a {
                        (v.log10() - a) / (b - a)
                    } else {
                        1.0
                    }
                } else {
                    f64::NAN
                }
            }),
        )
    } else {
        (
            0.0,
            Box::new(move |v: f64| if hi > 0.0 { (v / hi).clamp(0.0, 1.0) } else { 0.0 }),
        )
    };
    Some(Heat {
        k,
        timesteps: rows.len(),
        cells: rows.iter().flatten().map(|&v| scale(v)).collect(),
        lo,
        hi,
    })
}

/// Progress of a job over timesteps: those done, and the one under way.
#[derive(Default)]
struct Progress {
    done: AtomicUsize,
    total: AtomicUsize,
    cancel: AtomicBool,
    current: Mutex<Option<Arc<Control>>>,
}

/// Every timestep's spectrum, computed on its own thread; and, as a second stage, their
/// component counts.
pub struct TimeSeriesJob {
    /// Whether it counts components.
    pub components: bool,
    progress: Arc<Progress>,
    handle: Option<JoinHandle<Result<Vec<Spectrum>, SpectrumError>>>,
}

impl TimeSeriesJob {
    /// Starts the geometric spectra (A, V, G) of every timestep of `volume` on one grid of
    /// `params` (its range defaulting to the value range over all timesteps).
    pub fn spawn(volume: Arc<Volume>, params: SpectrumParams) -> TimeSeriesJob {
        Self::start(volume, false, move |vol, t, ctl| compute(vol, t, &params, ctl))
    }

    /// Adds the component counts to the spectra `geometry` of every timestep.
    pub fn spawn_components(volume: Arc<Volume>, geometry: Arc<Vec<Spectrum>>) -> TimeSeriesJob {
        Self::start(volume, true, move |vol, t, ctl| {
            let mut s = geometry[t].clone();
            s.components = Some(topology::components(vol, t, &s.isovalues, ctl)?);
            Ok(s)
        })
    }

    fn start(
        volume: Arc<Volume>,
        components: bool,
        one: impl Fn(&Volume, usize, &Control) -> Result<Spectrum, SpectrumError> + Send + 'static,
    ) -> TimeSeriesJob {
        let progress = Arc::new(Progress::default());
        progress.total.store(volume.timesteps, Ordering::Relaxed);
        let p = progress.clone();
        let handle = std::thread::Builder::new()
            .name("volstudio-spectrum-time".into())
            .spawn(move || {
                let mut out = Vec::with_capacity(volume.timesteps);
                for t in 0..volume.timesteps {
                    if p.cancel.load(Ordering::Relaxed) {
                        return Err(SpectrumError::Cancelled);
                    }
                    let ctl = Arc::new(Control::default());
                    *p.current.lock().unwrap_or_else(|e| e.into_inner()) = Some(ctl.clone());
                    out.push(one(&volume, t, &ctl)?);
                    p.done.store(t + 1, Ordering::Relaxed);
                }
                Ok(out)
            })
            .ok();
        TimeSeriesJob {
            components,
            progress,
            handle,
        }
    }

    /// Fraction done, in [0, 1]: the timesteps done and the part of the one under way.
    pub fn progress(&self) -> f32 {
        let p = &self.progress;
        let total = p.total.load(Ordering::Relaxed).max(1) as f32;
        let part = p
            .current
            .lock()
            .ok()
            .and_then(|c| c.as_ref().map(|c| c.progress()))
            .unwrap_or(0.0);
        let done = p.done.load(Ordering::Relaxed) as f32;
        ((done + if done < total { part } else { 0.0 }) / total).min(1.0)
    }

    /// Timesteps done.
    pub fn timesteps_done(&self) -> usize {
        self.progress.done.load(Ordering::Relaxed)
    }

    /// Asks the job to stop; it returns [`SpectrumError::Cancelled`] soon after.
    pub fn cancel(&self) {
        self.progress.cancel.store(true, Ordering::Relaxed);
        if let Ok(c) = self.progress.current.lock() {
            if let Some(c) = c.as_ref() {
                c.cancel.store(true, Ordering::Relaxed);
            }
        }
    }

    /// The result once finished, without blocking; `None` while running (or once taken).
    pub fn try_take(&mut self) -> Option<Result<Vec<Spectrum>, SpectrumError>> {
        if !self.handle.as_ref().is_none_or(|h| h.is_finished()) {
            return None;
        }
        self.handle
            .take()
            .map(|h| h.join().unwrap_or(Err(SpectrumError::Cancelled)))
    }
}

impl Drop for TimeSeriesJob {
    fn drop(&mut self) {
        if self.handle.is_some() {
            self.cancel();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spectrum(area: Vec<f64>) -> Spectrum {
        let k = area.len();
        Spectrum {
            isovalues: (0..k).map(|i| i as f64).collect(),
            area,
            volume_below: vec![1.0; k],
            volume_above: vec![0.0; k],
            gradient_integral: vec![0.0; k],
            components: None,
            total_volume: 1.0,
            skipped_cells: 0,
        }
    }

    #[test]
    fn heat_scales_linearly_from_zero_or_by_decades_from_the_smallest_positive_value() {
        let s = [spectrum(vec![0.0, 10.0]), spectrum(vec![100.0, 1000.0])];
        let lin = heat(&s, Quantity::Area, false).unwrap();
        assert_eq!((lin.k, lin.timesteps), (2, 2));
        assert_eq!(lin.cells, vec![0.0, 0.01, 0.1, 1.0]);
        let log = heat(&s, Quantity::Area, true).unwrap();
        assert_eq!((log.lo, log.hi), (10.0, 1000.0));
        assert!(log.cells[0].is_nan());
        assert_eq!(&log.cells[1..], &[0.0, 0.5, 1.0]);
        // β₀ is not there until counted; a constant quantity fills the scale.
        assert!(heat(&s, Quantity::Components, false).is_none());
        assert!(heat(&s, Quantity::VolumeBelow, true)
            .unwrap()
            .cells
            .iter()
            .all(|&c| c == 1.0));
    }
}
