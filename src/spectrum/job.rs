//! Running a spectrum in a background thread with progress and cancellation, and a small cache
//! per volume and timestep, as the studio's spectrum panel uses them.

use super::{compute, Control, Spectrum, SpectrumError, SpectrumParams};
use crate::volume::Volume;
use std::sync::{Arc, Weak};
use std::thread::JoinHandle;

/// A spectrum being computed on its own thread.
pub struct SpectrumJob {
    /// The timestep it is of.
    pub timestep: usize,
    ctl: Arc<Control>,
    handle: Option<JoinHandle<Result<Spectrum, SpectrumError>>>,
}

impl SpectrumJob {
    /// Starts computing the spectrum of timestep `t`.
    pub fn spawn(volume: Arc<Volume>, t: usize, params: SpectrumParams) -> SpectrumJob {
        let ctl = Arc::new(Control::default());
        let c = ctl.clone();
        let handle = std::thread::Builder::new()
            .name("volstudio-spectrum".into())
            .spawn(move || compute(&volume, t, &params, &c))
            .ok();
        SpectrumJob {
            timestep: t,
            ctl,
            handle,
        }
    }

    /// Adds the component counts to a finished geometric spectrum of timestep `t` (the second,
    /// slower stage, so that A, V and G can be shown while the components are counted).
    pub fn spawn_components(volume: Arc<Volume>, t: usize, geometry: Arc<Spectrum>) -> SpectrumJob {
        let ctl = Arc::new(Control::default());
        let c = ctl.clone();
        let handle = std::thread::Builder::new()
            .name("volstudio-components".into())
            .spawn(move || {
                let mut s = (*geometry).clone();
                s.components = Some(super::topology::components(&volume, t, &s.isovalues, &c)?);
                Ok(s)
            })
            .ok();
        SpectrumJob {
            timestep: t,
            ctl,
            handle,
        }
    }

    /// Fraction done, in [0, 1].
    pub fn progress(&self) -> f32 {
        self.ctl.progress()
    }

    /// Asks the job to stop; it returns [`SpectrumError::Cancelled`] soon after.
    pub fn cancel(&self) {
        self.ctl.cancel.store(true, std::sync::atomic::Ordering::Relaxed);
    }

    pub fn is_finished(&self) -> bool {
        self.handle.as_ref().is_none_or(|h| h.is_finished())
    }

    /// The result once finished, without blocking; `None` while running (or once taken).
    pub fn try_take(&mut self) -> Option<Result<Spectrum, SpectrumError>> {
        if !self.is_finished() {
            return None;
        }
        self.handle
            .take()
            .map(|h| h.join().unwrap_or(Err(SpectrumError::Cancelled)))
    }

    /// Blocks until the result is there.
    pub fn wait(mut self) -> Result<Spectrum, SpectrumError> {
        match self.handle.take() {
            Some(h) => h.join().unwrap_or(Err(SpectrumError::Cancelled)),
            None => Err(SpectrumError::Cancelled),
        }
    }
}

impl Drop for SpectrumJob {
    fn drop(&mut self) {
        // A job nobody waits for stops instead of running on.
        if self.handle.is_some() {
            self.cancel();
        }
    }
}

/// Finished spectra keyed by (volume, timestep, parameters); the volume by identity, so a reloaded
/// or edited volume never gets a stale spectrum.
#[derive(Default)]
pub struct SpectrumCache {
    entries: Vec<(Weak<Volume>, usize, SpectrumParams, Arc<Spectrum>)>,
}

impl SpectrumCache {
    /// Entries kept; the oldest goes first.
    pub const CAPACITY: usize = 8;

    pub fn get(&self, volume: &Arc<Volume>, t: usize, params: &SpectrumParams) -> Option<Arc<Spectrum>> {
        self.entries
            .iter()
            .find(|(v, tt, p, _)| v.upgrade().is_some_and(|v| Arc::ptr_eq(&v, volume)) && *tt == t && p == params)
            .map(|e| e.3.clone())
    }

    pub fn insert(&mut self, volume: &Arc<Volume>, t: usize, params: SpectrumParams, s: Spectrum) -> Arc<Spectrum> {
        self.entries.retain(|(v, ..)| v.strong_count() > 0);
        if self.entries.len() >= Self::CAPACITY {
            self.entries.remove(0);
        }
        let s = Arc::new(s);
        self.entries.push((Arc::downgrade(volume), t, params, s.clone()));
        s
    }
}
