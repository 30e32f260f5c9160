//! The render worker: a thread that renders the newest request on the chosen renderer (GPU ray
//! marcher, slicer or CPU reference), drops requests a newer one has overtaken, and shows path
//! tracing's passes as they come.

use super::*;

pub(super) struct Request {
    pub(super) volume: Arc<Volume>,
    pub(super) timestep: usize,
    pub(super) generation: u64,
    pub(super) preset: Preset,
    /// The difference view's B and gain.
    pub(super) compare: Option<(Preset, f64)>,
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) renderer: ViewRenderer,
    /// A preview while the camera or a slider moves (the halo field may stay that of the last
    /// view).
    pub(super) preview: bool,
    /// Woken when an image is ready, so the window need not poll (on a software GPU, every
    /// repaint of the window takes the cores the renderer needs).
    pub(super) repaint: egui::Context,
}

/// Which renderer draws the viewport (a studio setting, not part of the preset).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ViewRenderer {
    /// The GPU ray marcher (the CPU reference where it lacks a feature, said in the status).
    #[default]
    RayMarch,
    /// The lecture's texture-slicing renderer.
    Slices,
    /// The CPU reference.
    Cpu,
}

pub(super) struct Rendered {
    /// The request's generation (what the play loop waits for).
    pub(super) generation: u64,
    pub(super) image: Image,
    pub(super) seconds: f64,
    pub(super) renderer: String,
    /// For a difference view: A compared with B.
    pub(super) difference: Option<crate::render::image::ImageError>,
    /// An image of the Monte Carlo samples so far; the frame goes on.
    pub(super) partial: bool,
    /// A preview's step (voxels), which its time adapts ([`next_preview_step`]).
    pub(super) preview_step: Option<f64>,
}

/// The worker's renderers and the scenes it has prepared (for A and for the difference view's B).
pub(super) struct ViewRenderers {
    pub(super) gpu: Result<crate::gpu::GpuContext, String>,
    pub(super) rm: crate::gpu::RayMarcher,
    pub(super) sl: crate::gpu::slicer::Slicer,
    /// (volume, timestep, scene) per slot.
    pub(super) scenes: [Option<(Arc<Volume>, usize, crate::render::scene::Scene)>; 2],
    /// Per slot, why its scene is streamed from the volume ([`crate::gpu::streams`]), if it is.
    pub(super) stream_notes: [Option<String>; 2],
    /// (volume, timestep, its downsampling and the notice) where the volume is over the
    /// device's 3D texture limit: made once, not again for every edit.
    pub(super) fitted: Option<(Arc<Volume>, usize, Arc<Volume>, String)>,
}

impl ViewRenderers {
    /// Renders `p` (a preview's parameters, [`preview_preset`]) at [`WARM_SIZE`]² with the ray
    /// marcher through slot 0's scene, where that scene is of `volume`'s timestep `t`, and drops
    /// the image: the pipeline of its feature set is then built and compiled, so the first
    /// preview costs what the others do. The scene is not changed; the frame is a few
    /// milliseconds where the variant is compiled already.
    pub(super) fn warm_preview(&mut self, volume: &Arc<Volume>, t: usize, p: &crate::render::params::RenderParams) {
        let (Ok(ctx), Some((v, st, scene))) = (&self.gpu, &self.scenes[0]) else {
            return;
        };
        if Arc::ptr_eq(v, volume) && *st == t {
            let _ = self.rm.render(ctx, scene, p, WARM_SIZE, WARM_SIZE);
        }
    }

    /// Renders `p` with the renderer asked for (the CPU reference where the GPU lacks a feature
    /// or is lost, saying why) and names the renderer used. `slot` keeps a prepared scene per
    /// setting: while only the camera or the image size changes, an orbit re-renders without
    /// preparing the volume again.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn render(
        &mut self,
        volume: &Arc<Volume>,
        t: usize,
        p: &crate::render::params::RenderParams,
        w: usize,
        h: usize,
        which: ViewRenderer,
        slot: usize,
        preview: bool,
        progress: &mut dyn FnMut(&Image, u32) -> bool,
    ) -> (Image, String) {
        let cpu = |why: String| {
            let label = |more: Option<String>| {
                let why: Vec<String> = [Some(why.clone()).filter(|w| !w.is_empty()), more]
                    .into_iter()
                    .flatten()
                    .collect();
                if why.is_empty() {
                    "CPU reference".to_string()
                } else {
                    format!("CPU reference ({})", why.join("; "))
                }
            };
            // Within the memory budget (in bricks over it); where nothing fits, an empty frame
            // that says why rather than a render that could exhaust the memory.
            match crate::distributed::serial::render(volume, t, p, w, h) {
                Ok((img, note)) => (img, label(note)),
                Err(e) => (
                    crate::render::image::Image {
                        width: w,
                        height: h,
                        pixels: vec![[0.0, 0.0, 0.0, 1.0]; w * h],
                    },
                    label(Some(e)),
                ),
            }
        };
        let ctx = match (&self.gpu, which) {
            (_, ViewRenderer::Cpu) => return cpu(String::new()),
            (Err(e), _) => return cpu(format!("no GPU: {e}")),
            (Ok(ctx), _) => ctx,
        };
        let scene = &mut self.scenes[slot];
        let same_volume = scene
            .as_ref()
            .is_some_and(|(v, st, _)| Arc::ptr_eq(v, volume) && *st == t);
        let same = same_volume
            && scene.as_ref().is_some_and(|(_, _, s)| {
                let mut a = s.params.clone();
                a.camera = p.camera.clone();
                a == *p
            });
        // The slicer draws a volume over the 3D texture limit downsampled; the ray marcher
        // bricks it at full resolution.
        let slices = which == ViewRenderer::Slices;
        let fits = !slices || crate::volume::resample::fitted_dims(volume.dims, ctx.texture_limit_3d()) == volume.dims;
        if !fits
            && !self
                .fitted
                .as_ref()
                .is_some_and(|(v, st, _, _)| Arc::ptr_eq(v, volume) && *st == t)
        {
            let (small, notice) = crate::gpu::fitted_to_device(ctx, volume, t).expect("over the limit, checked above");
            self.fitted = Some((volume.clone(), t, Arc::new(small), notice));
        }
        // What the scene is prepared from: the timestep itself, or its downsampling.
        let (from, ft, notice): (&Arc<Volume>, usize, Option<String>) = match &self.fitted {
            Some((_, _, small, n)) if !fits => (small, 0, Some(n.clone())),
            _ => (volume, t, None),
        };
        // Streamed from the volume where the prepared scene would be over the memory budget,
        // the bytes the scene it replaces holds counted as free: decided where a scene is
        // prepared or takes new parameters, not again for each camera move, which keeps it.
        let streamed = if same {
            self.stream_notes[slot].clone()
        } else {
            let held = scene.as_ref().map_or(0, |(_, _, s)| s.bytes());
            crate::gpu::streams(from, p, held)
        };
        self.stream_notes[slot] = streamed.clone();
        // A scene of the downsampling and one of the whole volume are not the same scene, nor
        // a streamed scene and one in memory.
        let same_volume = same_volume
            && scene
                .as_ref()
                .is_some_and(|(_, _, s)| s.dims() == from.dims && s.stream().is_some() == streamed.is_some());
        let same = same && same_volume;
        if same {
            let s = &mut scene.as_mut().expect("checked above").2;
            if preview {
                s.set_camera_keeping_halos(&p.camera, w, h);
            } else {
                s.set_camera(&p.camera, w, h);
            }
        } else if same_volume {
            // Other parameters of the same timestep: the values (and usually the gradients) stay.
            scene.as_mut().expect("checked above").2.set_params(from, ft, p, w, h);
        } else {
            // The old scene goes first, so the two are never held together.
            *scene = None;
            let s = match streamed {
                Some(_) => crate::render::scene::Scene::streamed(from.clone(), ft, p, w, h),
                None => crate::render::scene::Scene::new(from, ft, p, w, h),
            };
            *scene = Some((volume.clone(), t, s));
        }
        let s = &scene.as_ref().expect("prepared above").2;
        let (r, name) = if which == ViewRenderer::Slices {
            (self.sl.render(ctx, s, p, w, h), "GPU slices")
        } else {
            (self.rm.render_progressive(ctx, s, p, w, h, progress), "GPU ray march")
        };
        let bricks = (!slices)
            .then(|| self.rm.last_bricks.as_ref().map(|b| b.line()))
            .flatten();
        let notes: Vec<String> = [notice, streamed, bricks].into_iter().flatten().collect();
        let notice = (!notes.is_empty()).then(|| notes.join(" · "));
        match r {
            Ok(img) => (
                img,
                format!(
                    "{name} ({}){}",
                    ctx.adapter_info.name,
                    notice.map(|n| format!(" · {n}")).unwrap_or_default()
                ),
            ),
            // A feature the GPU lacks, or a lost device: the reference draws, the status says why.
            Err(e) => cpu(e.to_string()),
        }
    }
}

/// The newest of the messages waiting on `rx` (the older ones are dropped), if any.
pub(super) fn newest_waiting<T>(rx: &mpsc::Receiver<T>) -> Option<T> {
    rx.try_iter().last()
}

/// The newest of the messages that arrive on `rx` until one `is_wanted` arrives or `timeout`
/// passes, and any waiting then (none: `None`).
pub(super) fn newest_until<T>(
    rx: &mpsc::Receiver<T>,
    is_wanted: impl Fn(&T) -> bool,
    timeout: std::time::Duration,
) -> Option<T> {
    let deadline = std::time::Instant::now() + timeout;
    let mut latest = None;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            break;
        }
        match rx.recv_timeout(left) {
            Ok(r) => {
                let done = is_wanted(&r);
                latest = Some(r);
                if done {
                    break;
                }
            }
            Err(_) => break,
        }
    }
    newest_waiting(rx).or(latest)
}

/// What the window asked for while a preview rendered ([`after_preview`]).
#[derive(Debug, PartialEq)]
enum Next<T> {
    /// A full frame: the preview is not shown. On a software GPU every repaint of the window
    /// takes the cores the full frame needs, and the full frame replaces the preview soon.
    FullFrame(T),
    /// Another preview: this one is shown meanwhile (dropping it would leave the view as it was
    /// while the camera keeps moving).
    Preview(T),
    Nothing,
}

/// The newest of the requests waiting after a preview (older ones are dropped, as the worker
/// always renders the newest), and whether it supersedes the preview: a full frame does.
fn after_preview<T>(rx: &mpsc::Receiver<T>, is_preview: impl Fn(&T) -> bool) -> Next<T> {
    match newest_waiting(rx) {
        Some(q) if !is_preview(&q) => Next::FullFrame(q),
        Some(q) => Next::Preview(q),
        None => Next::Nothing,
    }
}

/// Renders the newest request, skipping older ones. Multiple scattering on the GPU shows its
/// image after each pass of samples, and a newer request ends it between passes.
pub(super) fn worker(rx: mpsc::Receiver<Request>, tx: mpsc::Sender<Rendered>, gpu_options: GpuOptions) {
    let mut r = ViewRenderers {
        gpu: crate::gpu::GpuContext::new(&gpu_options).map_err(|e| e.to_string()),
        rm: crate::gpu::RayMarcher::new(),
        sl: crate::gpu::slicer::Slicer::new(),
        scenes: [None, None],
        stream_notes: [None, None],
        fitted: None,
    };
    let mut next: Option<Request> = None;
    loop {
        let mut req = match next.take() {
            Some(q) => q,
            None => match rx.recv() {
                Ok(q) => q,
                Err(_) => return,
            },
        };
        if let Some(newer) = newest_waiting(&rx) {
            req = newer;
        }
        let t = std::time::Instant::now();
        let (w, h) = (req.width, req.height);
        let params = &req.preset.params;
        let total = if params.optics.model == crate::render::params::OpticalModel::MultipleScattering {
            params
                .optics
                .samples_per_pixel
                .clamp(1, crate::render::scene::MAX_SAMPLES_PER_PIXEL)
        } else {
            1
        };
        let shows_passes = req.compare.is_none() && total > 1;
        let mut progress = |img: &Image, done: u32| -> bool {
            if !shows_passes || done >= total {
                return true;
            }
            let partial = Rendered {
                generation: req.generation,
                image: img.clone(),
                seconds: t.elapsed().as_secs_f64(),
                renderer: format!("GPU ray march · {done} of {total} samples"),
                difference: None,
                partial: true,
                preview_step: None,
            };
            if tx.send(partial).is_err() {
                return false;
            }
            req.repaint.request_repaint();
            match rx.try_recv() {
                Ok(newer) => {
                    next = Some(newer);
                    false
                }
                Err(_) => true,
            }
        };
        let (image, renderer) = r.render(
            &req.volume,
            req.timestep,
            params,
            w,
            h,
            req.renderer,
            0,
            req.preview,
            &mut progress,
        );
        if next.is_some() {
            continue; // superseded between passes: the newer request renders instead
        }
        if req.preview {
            match after_preview(&rx, |q| q.preview) {
                Next::FullFrame(newer) => {
                    // The camera stopped while this preview rendered: the full frame follows
                    // at once, and the window is not woken to paint a view it is leaving.
                    next = Some(newer);
                    continue;
                }
                Next::Preview(newer) => next = Some(newer),
                Next::Nothing => {}
            }
        }
        let (image, difference) = match &req.compare {
            None => (image, None),
            Some((b, gain)) => {
                let (ib, _) = r.render(
                    &req.volume,
                    req.timestep,
                    &b.params,
                    w,
                    h,
                    req.renderer,
                    1,
                    req.preview,
                    &mut |_, _| true,
                );
                let (d, e) = difference::difference_image(&image, &ib, *gain);
                (d, Some(e))
            }
        };
        let preview_step = req.preview.then_some(params.quality.step_voxels);
        if tx
            .send(Rendered {
                generation: req.generation,
                image,
                seconds: t.elapsed().as_secs_f64(),
                renderer,
                difference,
                partial: false,
                preview_step,
            })
            .is_err()
        {
            return;
        }
        req.repaint.request_repaint();
        // Idle after a full frame: the previews' shader variant (no jitter) is compiled now, not
        // at the first preview of the next drag (a software GPU compiles a variant at its first
        // dispatch, which would make that preview many times slower than the rest).
        if !req.preview && req.compare.is_none() && req.renderer == ViewRenderer::RayMarch {
            match rx.try_recv() {
                Ok(q) => next = Some(q),
                Err(mpsc::TryRecvError::Empty) => r.warm_preview(
                    &req.volume,
                    req.timestep,
                    &preview_preset(&req.preset, params.quality.step_voxels).params,
                ),
                Err(mpsc::TryRecvError::Disconnected) => return,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// While the camera moves the window waits for the preview of the view it just asked for: an
    /// older preview arriving first does not end the wait (painting on it, the window would paint
    /// while the newest renders), the wait is bounded, and what has arrived is shown either way.
    #[test]
    fn the_window_waits_for_the_newest_preview_not_the_one_before_it() {
        use std::sync::mpsc;
        use std::time::{Duration, Instant};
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
}
