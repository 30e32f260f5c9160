//! The view: the rendered image drawn through egui-wgpu's paint callback (a pipeline of its own,
//! `gpu::display`), orbit and zoom, the timestep slider, and the pump that asks the worker for
//! previews and full frames.

use super::*;

/// Points along the view's edges left to the panels' resize handles.
const BORDER_GRIP: f32 = 6.0;

impl StudioApp {
    /// The viewport's size in pixels.
    pub fn viewport_pixels(&self) -> (usize, usize) {
        self.viewport_size
    }

    /// The timestep slider with play/pause, for a time-varying volume.
    pub(super) fn timestep_ui(&mut self, ui: &mut egui::Ui) {
        let n = self.volume.timesteps;
        if n <= 1 {
            return;
        }
        let before = self.timestep;
        ui.horizontal(|ui| {
            if ui
                .button(if self.playing { "Pause" } else { "Play" })
                .on_hover_text(
                    "step through the timesteps, each as soon as its frame is shown (at most the rate beside)",
                )
                .clicked()
            {
                self.playing = !self.playing;
                self.last_step = std::time::Instant::now();
            }
            ui.add(egui::Slider::new(&mut self.timestep, 0..=n - 1).text(format!("timestep of {n}")));
            ui.add(
                egui::DragValue::new(&mut self.play_fps)
                    .range(0.1..=60.0)
                    .speed(0.1)
                    .suffix(" /s"),
            );
        });
        if self.playing {
            let due = self.last_step.elapsed().as_secs_f64() >= 1.0 / self.play_fps.max(0.1);
            let shown = self.displayed_generation == self.generation || self.mode == RenderMode::Off;
            if due && shown {
                self.timestep = (self.timestep + 1) % n;
                self.last_step = std::time::Instant::now();
                // The file's next timestep is read while this one is prepared and drawn.
                self.volume.prefetch_timestep((self.timestep + 1) % n);
            }
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(15));
        }
        if self.timestep != before {
            // The transfer-function editor's histogram follows the timestep (over the range of
            // all of them, so the axis stays put); the spectrum and the 2D histogram follow too.
            self.histogram = crate::volume::histogram::histogram_1d(&self.volume, self.timestep, 256);
            self.generation += 1;
        }
    }

    pub(super) fn viewport_ui(&mut self, ui: &mut egui::Ui) {
        let avail = ui.available_size();
        let size = (
            (avail.x.max(16.0)) as usize,
            (avail.y.max(16.0) - 20.0).max(16.0) as usize,
        );
        if size != self.viewport_size {
            self.viewport_size = size;
            self.generation += 1;
        }
        ui.label(format!(
            "{} · {:.0} ms · {} · {}",
            self.renderer_name,
            self.frame_seconds * 1000.0,
            self.accuracy_text(),
            self.volume_spec
        ));
        self.timestep_ui(ui);
        let (rect, _) = ui.allocate_exact_size(egui::vec2(size.0 as f32, size.1 as f32), egui::Sense::hover());
        // The camera takes drags a few points inside the image, so that the panels' borders
        // stay theirs: a drag on a border resizes the panel rather than orbiting.
        let response = ui.interact(
            rect.shrink(BORDER_GRIP),
            egui::Id::unique("viewport-camera"),
            egui::Sense::click_and_drag(),
        );
        if let Some(d) = &self.display {
            ui.painter().add(eframe::egui_wgpu::Callback::new_paint_callback(
                rect,
                ViewportPaint(d.clone()),
            ));
        } else if let Some(t) = &self.texture {
            ui.painter().image(
                t.id(),
                rect,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                egui::Color32::WHITE,
            );
        }
        self.overlay_ui(ui, rect);
        self.crop_handles_ui(ui, rect);
        if ui.ctx().input(|i| !i.raw.hovered_files.is_empty()) {
            ui.painter()
                .rect_filled(rect, 0.0, egui::Color32::from_black_alpha(160));
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Drop a volume, a preset (.json) or a volstudio screenshot (.png)",
                egui::FontId::proportional(18.0),
                egui::Color32::WHITE,
            );
        }
        // Orbit with the primary button, zoom with the wheel: previews while either moves the
        // camera, the full frame when it stops.
        if response.dragged() {
            let d = response.drag_delta();
            let c = &mut self.preset.params.camera;
            c.azimuth_deg -= d.x as f64 * 0.5;
            c.elevation_deg = (c.elevation_deg + d.y as f64 * 0.5).clamp(-89.0, 89.0);
        }
        let now = ui.input(|i| i.time);
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                let c = &mut self.preset.params.camera;
                c.distance = (c.distance * (1.0 - scroll as f64 * 0.002)).clamp(0.5, 100.0);
                self.last_wheel = Some(now);
            }
        }
        let wheeling = self.last_wheel.is_some_and(|t| now - t < WHEEL_SETTLE);
        if response.dragged() || wheeling {
            self.interacting = true;
            if wheeling {
                // Nothing else may come to end the zoom: look again once it has settled.
                ui.ctx()
                    .request_repaint_after(std::time::Duration::from_secs_f64(WHEEL_SETTLE));
            }
        } else if self.interacting {
            // The drag or the zoom ended: render again at full size.
            self.interacting = false;
            self.last_wheel = None;
            self.generation += 1;
        }
    }

    /// World points to points of the image in `rect`, by the view's camera (None behind the eye).
    fn projector(&self, rect: egui::Rect) -> impl Fn(glam::DVec3) -> Option<egui::Pos2> {
        let (w, h) = (rect.width() as usize, rect.height() as usize);
        let view = crate::render::camera::View::new(&self.preset.params.camera, w.max(1), h.max(1));
        move |p| {
            view.project(p).map(|[nx, ny]| {
                egui::pos2(
                    rect.left() + (0.5 * (nx + 1.0)) as f32 * rect.width(),
                    rect.top() + (0.5 * (1.0 - ny)) as f32 * rect.height(),
                )
            })
        }
    }

    /// The crop box drawn over the view, with a handle at the middle of each face that drags the
    /// face along its axis (shown while the crop panel's "drag the box's faces" is on, or while
    /// anything is cropped). A drag is one undo step, as every control's.
    fn crop_handles_ui(&mut self, ui: &egui::Ui, rect: egui::Rect) {
        let crop = self.preset.params.clip.crop;
        if !(self.crop_handles || crop != [[0.0, 1.0]; 3]) {
            return;
        }
        let half = crate::render::scene::world_half_extents(&self.volume);
        let project = self.projector(rect);
        let at = |u: [f64; 3]| glam::DVec3::from(std::array::from_fn::<f64, 3, _>(|k| -half[k] + 2.0 * half[k] * u[k]));
        let painter = ui.painter().with_clip_rect(rect);
        let orange = egui::Color32::from_rgb(255, 170, 60);
        for i in 0..8usize {
            for bit in [1usize, 2, 4] {
                if i & bit == 0 {
                    let c = |j: usize| std::array::from_fn(|k| crop[k][usize::from(j >> k & 1 == 1)]);
                    if let (Some(a), Some(b)) = (project(at(c(i))), project(at(c(i | bit)))) {
                        painter.line_segment([a, b], egui::Stroke::new(1.5, orange));
                    }
                }
            }
        }
        let mid: [f64; 3] = std::array::from_fn(|k| 0.5 * (crop[k][0] + crop[k][1]));
        for k in 0..3 {
            for side in 0..2 {
                let mut u = mid;
                u[k] = crop[k][side];
                let Some(p) = project(at(u)) else { continue };
                // The face's axis on screen: how far the handle moves for a change of 0.01 in u.
                let mut v = u;
                v[k] += 0.01;
                let Some(q) = project(at(v)) else { continue };
                let dir = q - p;
                let r = ui.interact(
                    egui::Rect::from_center_size(p, egui::vec2(14.0, 14.0)),
                    egui::Id::unique(("crop face", k, side)),
                    egui::Sense::drag(),
                );
                let hot = r.hovered() || r.dragged();
                painter.circle(
                    p,
                    if hot { 7.0 } else { 5.0 },
                    orange,
                    egui::Stroke::new(1.0, egui::Color32::BLACK),
                );
                if r.dragged() && dir.length_sq() > 1e-6 {
                    let du = (r.drag_delta().dot(dir) / dir.length_sq()) as f64 * 0.01;
                    let c = &mut self.preset.params.clip.crop[k];
                    c[side] = (c[side] + du).clamp(0.0, 1.0);
                    if c[0] > c[1] {
                        let x = c[side];
                        *c = [x, x];
                    }
                }
                r.on_hover_text(format!(
                    "drag the crop box's {}{} face",
                    ["x", "y", "z"][k],
                    ["", " far"][side]
                ));
            }
        }
    }

    /// The View menu's overlay on the image: the volume's bounding box and the R, A, S axes at
    /// its corner (the volume is shown in RAS), projected with the view's camera.
    fn overlay_ui(&self, ui: &egui::Ui, rect: egui::Rect) {
        let o = self.memory.overlay;
        if !(o.bounding_box || o.axes) {
            return;
        }
        let half = crate::render::scene::world_half_extents(&self.volume);
        let project = self.projector(rect);
        let painter = ui.painter().with_clip_rect(rect);
        let corner = |i: usize| {
            glam::DVec3::new(
                if i & 1 == 0 { -half.x } else { half.x },
                if i & 2 == 0 { -half.y } else { half.y },
                if i & 4 == 0 { -half.z } else { half.z },
            )
        };
        if o.bounding_box {
            let stroke = egui::Stroke::new(1.0, egui::Color32::from_gray(170));
            for i in 0..8usize {
                for bit in [1usize, 2, 4] {
                    if i & bit == 0 {
                        if let (Some(a), Some(b)) = (project(corner(i)), project(corner(i | bit))) {
                            painter.line_segment([a, b], stroke);
                        }
                    }
                }
            }
        }
        if o.axes {
            let origin = corner(0);
            let len = 0.35 * half.min_element().max(0.2 * half.max_element());
            for (axis, name, color) in [
                (glam::DVec3::X, "R", egui::Color32::from_rgb(230, 80, 80)),
                (glam::DVec3::Y, "A", egui::Color32::from_rgb(90, 210, 90)),
                (glam::DVec3::Z, "S", egui::Color32::from_rgb(100, 140, 250)),
            ] {
                if let (Some(a), Some(b)) = (project(origin), project(origin + axis * len)) {
                    painter.line_segment([a, b], egui::Stroke::new(2.0, color));
                    painter.text(
                        b,
                        egui::Align2::CENTER_CENTER,
                        name,
                        egui::FontId::proportional(14.0),
                        color,
                    );
                }
            }
        }
    }

    /// Sends render requests and takes finished images.
    pub(super) fn pump(&mut self, ctx: &egui::Context) {
        let (w, h) = self.viewport_size;
        // A cheaper preview while the camera moves: a quarter of the width and height, a step of
        // at least the Preview level's 1 voxel that grows where previews take longer than
        // PREVIEW_TARGET (`next_preview_step`), no jitter; the full frame when it stops.
        let (rw, rh) = if self.interacting {
            ((w / 4).max(8), (h / 4).max(8))
        } else {
            (w, h)
        };
        let preset = if self.interacting {
            let (least, most) = preview_step_bounds(self.preset.params.quality.step_voxels);
            self.preview_step = self.preview_step.clamp(least, most);
            preview_preset(&self.preset, self.preview_step)
        } else {
            self.preset.clone()
        };
        if self.generation != self.shown_generation && self.mode != RenderMode::Off {
            match self.mode {
                RenderMode::Background => {
                    if let Some(tx) = &self.tx {
                        let compare = self
                            .difference
                            .on
                            .then(|| (self.difference.b_of(&preset), self.difference.gain));
                        let _ = tx.send(Request {
                            volume: self.volume.clone(),
                            timestep: self.timestep,
                            generation: self.generation,
                            preset,
                            compare,
                            width: rw,
                            height: rh,
                            renderer: self.renderer,
                            preview: self.interacting,
                            repaint: ctx.clone(),
                        });
                    }
                    self.shown_generation = self.generation;
                }
                RenderMode::Synchronous => {
                    let (sw, sh) = (rw.min(48), rh.min(48));
                    let started = std::time::Instant::now();
                    let t = self.timestep;
                    let image = crate::render::cpu::render(&self.volume, t, &self.preset.params, sw, sh);
                    let (image, difference) = if self.difference.on {
                        let b = crate::render::cpu::render(
                            &self.volume,
                            t,
                            &self.difference.b_of(&self.preset).params,
                            sw,
                            sh,
                        );
                        let (d, e) = difference::difference_image(&image, &b, self.difference.gain);
                        (d, Some(e))
                    } else {
                        (image, None)
                    };
                    self.show(
                        ctx,
                        Rendered {
                            generation: self.generation,
                            image,
                            seconds: started.elapsed().as_secs_f64(),
                            renderer: "CPU reference".into(),
                            difference,
                            partial: false,
                            preview_step: None,
                        },
                    );
                    self.shown_generation = self.generation;
                }
                RenderMode::Off => {}
            }
        }
        let mut latest = None;
        if let Some(rx) = &self.rx {
            // While the camera moves, the window paints at the pace of the previews: it waits a
            // little for the one in flight instead of painting again without it. On a software
            // GPU each repaint takes the cores the preview needs, and the pointer's motion
            // arrives faster than either. The motion meanwhile adds up into the next drag.
            // It waits for the preview of the view just asked for, not the older one that may
            // arrive first: painting on that one, the window would paint while the newest
            // preview renders, the two sharing the cores, and stay in that phase.
            let wanted = self.shown_generation;
            let wait = if self.interacting && self.displayed_generation < wanted {
                PREVIEW_WAIT
            } else {
                std::time::Duration::ZERO
            };
            latest = newest_until(rx, |r: &Rendered| r.generation >= wanted && !r.partial, wait);
        }
        if let Some(r) = latest {
            self.show(ctx, r);
        }
        // No polling: the worker wakes the window with each image, and the accuracy estimate
        // when it is done.
    }

    pub(super) fn show(&mut self, ctx: &egui::Context, r: Rendered) {
        if self.display_on_window {
            let serial = self.display.as_ref().map_or(0, |d| d.serial + 1);
            self.display = Some(Arc::new(DisplayImage {
                serial,
                width: r.image.width as u32,
                height: r.image.height as u32,
                rgba: crate::gpu::display::premultiplied_rgba8(&r.image),
            }));
        } else {
            let rgba = r.image.to_rgba8();
            let img = egui::ColorImage::from_rgba_unmultiplied([r.image.width, r.image.height], &rgba);
            match &mut self.texture {
                Some(t) => t.set(img, egui::TextureOptions::LINEAR),
                None => self.texture = Some(ctx.load_texture("viewport", img, egui::TextureOptions::LINEAR)),
            }
        }
        self.frame_seconds = r.seconds;
        let (least, most) = preview_step_bounds(self.preset.params.quality.step_voxels);
        if let Some(step) = r.preview_step {
            self.preview_step = next_preview_step(step, r.seconds, least, most);
        } else if !r.partial && r.difference.is_none() {
            self.preview_step = preview_step_after_full_frame(
                self.preview_step,
                self.preset.params.quality.step_voxels,
                r.seconds,
                least,
                most,
            );
        }
        if !r.partial {
            self.displayed_generation = r.generation;
        }
        self.renderer_name = match &r.difference {
            Some(_) => format!(
                "|A − B| ×{:.0} (B: {}) · {}",
                self.difference.gain,
                self.difference.b_name(),
                r.renderer
            ),
            None => r.renderer,
        };
        if let Some(step) = r.preview_step {
            self.renderer_name
                .push_str(&format!(" · preview, step {step:.1} voxels"));
        }
        self.difference.stats = r.difference;
        self.last_image = Some(r.image);
    }
}

/// A viewport image for the window's [`crate::gpu::display::ImageDisplay`]: uploaded once, when
/// its serial is new.
pub struct DisplayImage {
    serial: u64,
    width: u32,
    height: u32,
    /// [`crate::gpu::display::premultiplied_rgba8`].
    rgba: Vec<u8>,
}

/// egui-wgpu's paint callback for the viewport: uploads a new image in `prepare` and draws it
/// over the callback's rectangle in `paint`.
struct ViewportPaint(Arc<DisplayImage>);

impl eframe::egui_wgpu::CallbackTrait for ViewportPaint {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &eframe::egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut eframe::egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(d) = resources.get_mut::<crate::gpu::display::ImageDisplay>() {
            d.upload(device, queue, self.0.serial, self.0.width, self.0.height, &self.0.rgba);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &eframe::egui_wgpu::CallbackResources,
    ) {
        if let Some(d) = resources.get::<crate::gpu::display::ImageDisplay>() {
            d.draw(pass);
        }
    }
}
