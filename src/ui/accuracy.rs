//! The accuracy readout: the PSNR of the current settings against their converged reference,
//! estimated on the CPU in the background after each frame has shown, and stopped within a pixel
//! when the view changes, so it never takes the cores from the next frame.

use super::*;

/// The accuracy estimate's scene: the volume and timestep it was prepared from, and the scene.
pub(super) type AccuracyScene = Arc<std::sync::Mutex<Option<(Arc<Volume>, usize, crate::render::scene::Scene)>>>;

/// The accuracy estimate prepares a scene of its own, a second copy of the timestep's f32 values
/// and gradients (16 bytes a voxel): up to 4 GiB (a 512 × 512 × 512 shaded CT takes 2.1 GB). A
/// 512 × 512 × 1871 volume's would take 7.8 GB more beside the view's, which put the studio at
/// 20 GB resident on a 0.98 GB file; over the limit the estimate renders the volume in bricks
/// taken in turn, each within the limit (`distributed::serial`), and keeps no scene between
/// estimates.
pub const ACCURACY_SCENE_LIMIT: u64 = 4 << 30;

impl StudioApp {
    /// Stops an estimate for an older view at once (within a pixel of its render), so that it
    /// never takes the cores from the frames of the view the user has moved to; while the camera
    /// moves no new one starts ([`StudioApp::pump_accuracy`]).
    pub(super) fn cancel_stale_accuracy(&mut self) {
        if let Some((g, _, cancel)) = &self.accuracy_job {
            if *g != self.generation {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }

    /// Keeps the accuracy readout current: one background estimate at a time, at 64 pixels
    /// across; an estimate for an older view has been stopped ([`StudioApp::cancel_stale_accuracy`],
    /// before `pump`) and restarts for the current one once its frame has shown.
    pub(super) fn pump_accuracy(&mut self, ctx: &egui::Context) {
        use std::sync::atomic::AtomicBool;
        if self.mode == RenderMode::Off || self.interacting {
            return;
        }
        if let Some((g, rx, _)) = &self.accuracy_job {
            match rx.try_recv() {
                Ok(psnr) => {
                    if *g == self.generation {
                        self.accuracy = Some((*g, psnr));
                    }
                    self.accuracy_job = None;
                }
                Err(mpsc::TryRecvError::Disconnected) => self.accuracy_job = None,
                Err(mpsc::TryRecvError::Empty) => return,
            }
        }
        if self.accuracy.is_some_and(|(g, _)| g == self.generation) {
            return;
        }
        if self
            .accuracy_unavailable
            .as_ref()
            .is_some_and(|(g, _)| *g == self.generation)
        {
            return;
        }
        // One scene within the limit (kept between estimates); over it, the fewest bricks within
        // it, prepared for each estimate, and no scene kept.
        let p = &self.preset.params;
        let plan = crate::distributed::serial::Plan::new(
            &self.volume,
            p,
            self.accuracy_limit_bytes
                .min(crate::distributed::serial::budget_bytes()),
        )
        .and_then(|plan| {
            let refused = crate::distributed::refusal(p).or_else(|| crate::distributed::refusal(&p.converged()));
            match refused.filter(|_| plan.bricks > 1) {
                Some(why) => Err(format!(
                    "a volume this large renders in bricks, and {}",
                    why.trim_start_matches("optics.model ")
                )),
                None => Ok(plan),
            }
        });
        let bricks = match plan {
            Ok(plan) if plan.bricks == 1 => None,
            plan => {
                if let Ok(mut s) = self.accuracy_scene.try_lock() {
                    *s = None;
                }
                match plan {
                    Ok(plan) => Some(plan.bricks),
                    Err(why) => {
                        self.accuracy_unavailable = Some((self.generation, why));
                        return;
                    }
                }
            }
        };
        // After the view's own frame: on a software GPU both compete for the same cores, and
        // the frame is what the user waits for.
        if self.mode == RenderMode::Background && self.displayed_generation != self.generation {
            return;
        }
        let (vw, vh) = self.viewport_size;
        let w = if self.mode == RenderMode::Synchronous { 12 } else { 64 };
        let h = (w * vh / vw.max(1)).clamp(4, 2 * w);
        let (vol, p, g, t) = (
            self.volume.clone(),
            self.preset.params.clone(),
            self.generation,
            self.timestep,
        );
        let cache = self.accuracy_scene.clone();
        let estimate = move |cancel: &AtomicBool| -> Option<f64> {
            if let Some(n) = bricks {
                let pair = [p.clone(), p.converged()];
                let images = crate::distributed::serial::render_each_in_bricks_unless(&vol, t, &pair, w, h, n, cancel);
                let [current, reference]: [_; 2] = images.ok()??.try_into().ok()?;
                return Some(crate::render::image::compare(&current, &reference).psnr);
            }
            // One estimate at a time holds the scene; a cancelled one still running stops
            // within a pixel of its render (`render_unless`). Preparing the volume (gradients
            // above all) took seconds at 256³ and shared the cores with the view's next frame.
            let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
            let scene = match &mut *cache {
                Some((v, st, scene)) if Arc::ptr_eq(v, &vol) && *st == t => {
                    scene.set_params(&vol, t, &p, w, h);
                    scene
                }
                slot => {
                    &mut slot
                        .insert((vol.clone(), t, crate::render::scene::Scene::new(&vol, t, &p, w, h)))
                        .2
                }
            };
            let current = scene.render_unless(w, h, cancel)?;
            scene.set_params(&vol, t, &p.converged(), w, h);
            let reference = scene.render_unless(w, h, cancel)?;
            Some(crate::render::image::compare(&current, &reference).psnr)
        };
        if self.mode == RenderMode::Synchronous {
            self.accuracy = estimate(&AtomicBool::new(false)).map(|psnr| (g, psnr));
            return;
        }
        let (tx, rx) = mpsc::channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let c = cancel.clone();
        let wake = ctx.clone();
        if std::thread::Builder::new()
            .name("accuracy".into())
            .spawn(move || {
                if let Some(psnr) = estimate(&c) {
                    let _ = tx.send(psnr);
                }
                // The window does not poll: done or cancelled, it looks again, to show the result
                // or to start the estimate of the view it now shows. The sender goes first, so that
                // a cancelled estimate reads as finished (disconnected), not as still running.
                drop(tx);
                wake.request_repaint();
            })
            .is_ok()
        {
            self.accuracy_job = Some((g, rx, cancel));
        }
    }

    /// The readout's text: "≈ 43 dB vs converged", or that it is being estimated.
    pub fn accuracy_text(&self) -> String {
        match self.accuracy {
            Some((g, psnr)) if g == self.generation => {
                if psnr.is_finite() {
                    format!("≈ {psnr:.0} dB vs converged")
                } else {
                    "= converged".into()
                }
            }
            _ => match &self.accuracy_unavailable {
                Some((g, why)) if *g == self.generation => format!("accuracy: not estimated ({why})"),
                _ => "accuracy: estimating…".into(),
            },
        }
    }
}
