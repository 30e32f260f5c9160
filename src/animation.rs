//! Animations: a turntable (about the view-up axis or any axis through the target), a camera path
//! through keyframe views (interpolated on the orbit), a sweep of a numeric preset field, or the
//! timesteps of a 4D volume; each frame rendered as a screenshot is (the GPU ray marcher where it
//! draws the preset, else the CPU reference) and streamed to a numbered PNG sequence, a GIF, an
//! animated PNG, or ffmpeg (MP4, WebM), so that no more than one frame is ever held.
//!
//! Files appear only complete: a sequence's frames each atomically, a single file under a temporary
//! name renamed when the last frame is in (a cancel or an error removes it).

use crate::preset::Preset;
use crate::render::camera::V3;
use crate::render::image::{Image, PNG_PRESET_KEY, PNG_VOLUME_KEY};
use crate::render::params::Camera;
use crate::volume::Volume;
use glam::DVec3;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Most frames an animation may have.
pub const MAX_FRAMES: usize = 100_000;

/// What changes from frame to frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// `degrees` about `axis` (world; `None`: the view-up axis, +z, i.e. the azimuth) through the
    /// camera's target, in equal steps, the last frame one step short of the full turn when it
    /// is 360°.
    Turntable { axis: Option<[f64; 3]>, degrees: f64 },
    /// Through these views in order, interpolated on the orbit: azimuth the short way round,
    /// elevation, the log of the distance and the target linearly between neighbours.
    Path(Vec<Camera>),
    /// A numeric field of the preset by dotted path (`transfer.one_d.opacity.2.value`,
    /// `optics.isovalue`) from `from` to `to`, both included.
    Sweep { field: String, from: f64, to: f64 },
    /// Every timestep of a 4D volume (the frame count is their number).
    Timesteps,
}

/// An animation of `frames` frames of `motion` from a preset.
#[derive(Clone, Debug, PartialEq)]
pub struct Animation {
    pub motion: Motion,
    pub frames: usize,
}

/// A bad animation request, naming what was wrong.
#[derive(Debug, thiserror::Error)]
pub enum AnimationError {
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    Preset(#[from] crate::preset::PresetError),
    #[error(transparent)]
    Param(#[from] crate::render::validate::InvalidParam),
    #[error("{path}: {message}")]
    Output { path: String, message: String },
    #[error("cancelled")]
    Cancelled,
}

impl Animation {
    /// Checks the request against the volume (timesteps) and the preset (the swept field).
    pub fn check(&self, base: &Preset, vol: &Volume) -> Result<(), AnimationError> {
        let bad = |m: String| Err(AnimationError::Invalid(m));
        let frames = self.frame_count(vol);
        if frames == 0 || frames > MAX_FRAMES {
            return bad(format!("frames: {frames} frames; an animation has 1 to {MAX_FRAMES}"));
        }
        match &self.motion {
            Motion::Turntable { axis, degrees } => {
                if !degrees.is_finite() {
                    return bad(format!("turntable: {degrees} degrees"));
                }
                if let Some(a) = axis {
                    if !(a.iter().all(|x| x.is_finite()) && DVec3::from(*a).length() > 1e-12) {
                        return bad(format!("axis {a:?}: must be a non-zero direction"));
                    }
                }
            }
            Motion::Path(views) if views.len() < 2 => {
                return bad(format!(
                    "keyframes: a path needs at least 2 views, found {}",
                    views.len()
                ))
            }
            Motion::Sweep { field, from, to } => {
                if !(from.is_finite() && to.is_finite()) {
                    return bad(format!("sweep {field}: from {from} to {to}"));
                }
                // The field must exist and take a number: try both ends.
                for x in [*from, *to] {
                    base.set(field, &format!("{x}"), "--sweep")?.validate()?;
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The number of frames (a timestep animation has one a timestep).
    pub fn frame_count(&self, vol: &Volume) -> usize {
        match self.motion {
            Motion::Timesteps => vol.timesteps,
            _ => self.frames,
        }
    }

    /// The preset and timestep of frame `i`.
    pub fn frame(&self, base: &Preset, vol: &Volume, i: usize) -> Result<(Preset, usize), AnimationError> {
        let n = self.frame_count(vol).max(1);
        let mut p = base.clone();
        match &self.motion {
            Motion::Turntable { axis, degrees } => {
                let full = (degrees.abs() - 360.0).abs() < 1e-9;
                let steps = if full { n } else { (n - 1).max(1) };
                let angle = degrees * i as f64 / steps as f64;
                p.params.camera = turned(&base.params.camera, *axis, angle);
            }
            Motion::Path(views) => {
                let s = if n > 1 {
                    i as f64 / (n - 1) as f64 * (views.len() - 1) as f64
                } else {
                    0.0
                };
                let k = (s.floor() as usize).min(views.len() - 2);
                p.params.camera = between(&views[k], &views[k + 1], s - k as f64);
            }
            Motion::Sweep { field, from, to } => {
                let w = if n > 1 { i as f64 / (n - 1) as f64 } else { 0.0 };
                p = p.set(field, &format!("{}", from + (to - from) * w), "--sweep")?;
            }
            Motion::Timesteps => return Ok((p, i)),
        }
        Ok((p, 0))
    }
}

/// The orbit camera after turning its eye by `degrees` about `axis` through the target (about +z,
/// the view-up axis, when `None`: the azimuth). The camera's up stays +z, so a turn over a pole
/// shows the volume the other way up there.
pub fn turned(c: &Camera, axis: Option<[f64; 3]>, degrees: f64) -> Camera {
    let Some(axis) = axis else {
        return Camera {
            azimuth_deg: c.azimuth_deg + degrees,
            ..c.clone()
        };
    };
    let (a, e) = (c.azimuth_deg.to_radians(), c.elevation_deg.to_radians());
    let eye: V3 = DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
    let r = glam::DQuat::from_axis_angle(DVec3::from(axis).normalize(), degrees.to_radians());
    let v = r * eye;
    Camera {
        azimuth_deg: v.y.atan2(v.x).to_degrees(),
        elevation_deg: v.z.clamp(-1.0, 1.0).asin().to_degrees().clamp(-90.0, 90.0),
        ..c.clone()
    }
}

/// The view a fraction `w` of the way from `a` to `b` on the orbit.
pub fn between(a: &Camera, b: &Camera, w: f64) -> Camera {
    let turn = (b.azimuth_deg - a.azimuth_deg + 180.0).rem_euclid(360.0) - 180.0;
    let lerp = |x: f64, y: f64| x + (y - x) * w;
    Camera {
        azimuth_deg: a.azimuth_deg + turn * w,
        elevation_deg: lerp(a.elevation_deg, b.elevation_deg),
        distance: (lerp(a.distance.max(1e-9).ln(), b.distance.max(1e-9).ln())).exp(),
        target: std::array::from_fn(|k| lerp(a.target[k], b.target[k])),
        fov_y_deg: lerp(a.fov_y_deg, b.fov_y_deg),
        ortho_height: lerp(a.ortho_height, b.ortho_height),
        projection: if w < 0.5 { a.projection } else { b.projection },
    }
}

/// Where frames go, by the output's name.
#[derive(Clone, Debug, PartialEq)]
pub enum Output {
    /// `DIR/`: `frame_0000.png`, … (each with its preset embedded).
    Sequence(PathBuf),
    Gif(PathBuf),
    /// An animated PNG (`.png`).
    Apng(PathBuf),
    /// `.mp4` or `.webm` through ffmpeg.
    Video(PathBuf),
}

impl Output {
    /// From a path: a folder (ending in `/` or existing) takes a sequence; else by extension.
    pub fn of(path: &Path) -> Result<Output, AnimationError> {
        let text = path.to_string_lossy();
        if text.ends_with('/') || path.is_dir() {
            return Ok(Output::Sequence(path.to_path_buf()));
        }
        let ext = path.extension().map(|e| e.to_string_lossy().to_lowercase());
        match ext.as_deref() {
            Some("gif") => Ok(Output::Gif(path.into())),
            Some("png") | Some("apng") => Ok(Output::Apng(path.into())),
            Some("mp4") | Some("webm") | Some("mkv") | Some("mov") => Ok(Output::Video(path.into())),
            _ => Err(AnimationError::Output {
                path: text.into(),
                message: "expected a folder (DIR/) for a PNG sequence, or .gif, .png (animated), .mp4 or .webm".into(),
            }),
        }
    }

    pub fn path(&self) -> &Path {
        match self {
            Output::Sequence(p) | Output::Gif(p) | Output::Apng(p) | Output::Video(p) => p,
        }
    }
}

/// The ffmpeg on PATH, or an error naming it.
fn ffmpeg() -> Result<PathBuf, String> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .map(|d| d.join("ffmpeg"))
        .find(|p| p.is_file())
        .ok_or_else(|| "writing MP4 or WebM needs ffmpeg on PATH, and there is none (install ffmpeg, or write a GIF, an animated PNG or a PNG sequence)".into())
}

/// A sink that takes frames one at a time.
enum Sink {
    Sequence {
        dir: PathBuf,
    },
    Gif {
        tmp: PathBuf,
        enc: Box<image::codecs::gif::GifEncoder<std::fs::File>>,
        delay: u32,
    },
    Apng {
        tmp: PathBuf,
        writer: Box<png::StreamWriter<'static, std::fs::File>>,
    },
    Video {
        tmp: PathBuf,
        child: std::process::Child,
    },
}

/// Streams frames to `out`: each frame's RGBA8 pixels as they come.
pub struct Writer {
    out: Output,
    sink: Option<Sink>,
    frames: usize,
    written: usize,
    volume: String,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> AnimationError {
    AnimationError::Output {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// A temporary name beside `path` (same folder, so the final rename is atomic).
fn temp_beside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

impl Writer {
    /// Opens `out` for `frames` frames of `width × height` at `fps`.
    pub fn create(
        out: Output,
        frames: usize,
        width: usize,
        height: usize,
        fps: f64,
        volume: &str,
    ) -> Result<Writer, AnimationError> {
        let sink = match &out {
            Output::Sequence(dir) => {
                std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
                Sink::Sequence { dir: dir.clone() }
            }
            Output::Gif(p) => {
                let tmp = temp_beside(p);
                let file = std::fs::File::create(&tmp).map_err(|e| io_err(p, e))?;
                let mut enc = image::codecs::gif::GifEncoder::new_with_speed(file, 10);
                enc.set_repeat(image::codecs::gif::Repeat::Infinite)
                    .map_err(|e| io_err(p, e))?;
                Sink::Gif {
                    tmp,
                    enc: Box::new(enc),
                    delay: (1000.0 / fps.max(0.1)).round() as u32,
                }
            }
            Output::Apng(p) => {
                let tmp = temp_beside(p);
                let file = std::fs::File::create(&tmp).map_err(|e| io_err(p, e))?;
                let mut enc = png::Encoder::new(file, width as u32, height as u32);
                enc.set_color(png::ColorType::Rgba);
                enc.set_depth(png::BitDepth::Eight);
                let num = (fps * 1000.0).round().clamp(1.0, 65535.0) as u16;
                enc.set_animated(frames as u32, 0).map_err(|e| io_err(p, e))?;
                enc.set_frame_delay(1000, num).map_err(|e| io_err(p, e))?;
                let writer = enc
                    .write_header()
                    .and_then(|w| w.into_stream_writer())
                    .map_err(|e| io_err(p, e))?;
                Sink::Apng {
                    tmp,
                    writer: Box::new(writer),
                }
            }
            Output::Video(p) => {
                let ff = ffmpeg().map_err(|m| io_err(p, m))?;
                let tmp = temp_beside(p);
                let ext = p
                    .extension()
                    .map(|e| e.to_string_lossy().into_owned())
                    .unwrap_or("mp4".into());
                let tmp = tmp.with_extension(ext);
                let child = std::process::Command::new(ff)
                    .args(["-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgba", "-s"])
                    .arg(format!("{width}x{height}"))
                    .args([
                        "-r",
                        &format!("{fps}"),
                        "-i",
                        "-",
                        "-pix_fmt",
                        "yuv420p",
                        "-vf",
                        "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                    ])
                    .arg(&tmp)
                    .stdin(std::process::Stdio::piped())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .map_err(|e| io_err(p, format!("ffmpeg: {e}")))?;
                Sink::Video { tmp, child }
            }
        };
        Ok(Writer {
            out,
            sink: Some(sink),
            frames,
            written: 0,
            volume: volume.into(),
        })
    }

    /// Adds the next frame (rendered with `preset`).
    pub fn push(&mut self, img: &Image, preset: &Preset) -> Result<(), AnimationError> {
        let path = self.out.path().to_path_buf();
        let rgba = img.to_rgba8();
        match self.sink.as_mut().expect("open until finished") {
            Sink::Sequence { dir } => {
                let f = dir.join(format!("frame_{:04}.png", self.written));
                img.save_png(
                    &f,
                    &[(PNG_PRESET_KEY, &preset.to_json()), (PNG_VOLUME_KEY, &self.volume)],
                )
                .map_err(|e| io_err(&f, e))?;
            }
            Sink::Gif { enc, delay, .. } => {
                let buf = image::RgbaImage::from_raw(img.width as u32, img.height as u32, rgba).expect("sized");
                let frame = image::Frame::from_parts(buf, 0, 0, image::Delay::from_numer_denom_ms(*delay, 1));
                enc.encode_frame(frame).map_err(|e| io_err(&path, e))?;
            }
            Sink::Apng { writer, .. } => {
                writer.write_all(&rgba).map_err(|e| io_err(&path, e))?;
            }
            Sink::Video { child, .. } => {
                let stdin = child.stdin.as_mut().expect("piped");
                stdin
                    .write_all(&rgba)
                    .map_err(|e| io_err(&path, format!("ffmpeg: {e}")))?;
            }
        }
        self.written += 1;
        Ok(())
    }

    /// Closes the output and gives it its final name (after every frame).
    pub fn finish(mut self) -> Result<PathBuf, AnimationError> {
        let path = self.out.path().to_path_buf();
        if self.written != self.frames {
            return Err(io_err(
                &path,
                format!("{} of {} frames written", self.written, self.frames),
            ));
        }
        match self.sink.take().expect("open until finished") {
            Sink::Sequence { .. } => {}
            Sink::Gif { tmp, enc, .. } => {
                drop(enc);
                std::fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))?;
            }
            Sink::Apng { tmp, writer } => {
                writer.finish().map_err(|e| io_err(&path, e))?;
                std::fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))?;
            }
            Sink::Video { tmp, mut child } => {
                drop(child.stdin.take());
                let out = child
                    .wait_with_output()
                    .map_err(|e| io_err(&path, format!("ffmpeg: {e}")))?;
                if !out.status.success() {
                    let _ = std::fs::remove_file(&tmp);
                    return Err(io_err(
                        &path,
                        format!("ffmpeg failed: {}", String::from_utf8_lossy(&out.stderr).trim()),
                    ));
                }
                std::fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))?;
            }
        }
        Ok(path)
    }
}

impl Drop for Writer {
    /// An unfinished single file (cancelled, or failed) leaves nothing under any name.
    fn drop(&mut self) {
        match self.sink.take() {
            Some(Sink::Apng { tmp, writer }) => {
                drop(writer);
                let _ = std::fs::remove_file(tmp);
            }
            Some(Sink::Gif { tmp, enc, .. }) => {
                drop(enc);
                let _ = std::fs::remove_file(tmp);
            }
            Some(Sink::Video { tmp, mut child }) => {
                drop(child.stdin.take());
                let _ = child.kill();
                let _ = child.wait();
                let _ = std::fs::remove_file(tmp);
            }
            Some(Sink::Sequence { .. }) | None => {}
        }
    }
}

/// Renders the animation frame by frame into `out`, calling `progress(done, total)` after each
/// frame; stops with [`AnimationError::Cancelled`] (leaving no partial file) once `cancel` is set.
/// Frames are drawn by the GPU ray marcher where it draws the preset, else the CPU reference, as
/// screenshots are.
#[allow(clippy::too_many_arguments)]
pub fn export(
    anim: &Animation,
    base: &Preset,
    vol: &Volume,
    volume_spec: &str,
    size: (usize, usize),
    fps: f64,
    out: Output,
    gpu: Option<&crate::gpu::GpuOptions>,
    cancel: &AtomicBool,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<PathBuf, AnimationError> {
    anim.check(base, vol)?;
    let (w, h) = size;
    if !(1..=16384).contains(&w) || !(1..=16384).contains(&h) {
        return Err(AnimationError::Invalid(format!(
            "size {w}x{h}: width and height must be 1 to 16384"
        )));
    }
    if !(fps.is_finite() && fps > 0.0 && fps <= 240.0) {
        return Err(AnimationError::Invalid(format!("fps {fps}: must be in (0, 240]")));
    }
    let n = anim.frame_count(vol);
    let mut writer = Writer::create(out, n, w, h, fps, volume_spec)?;
    let ctx = gpu.and_then(|o| crate::gpu::GpuContext::new(o).ok());
    let mut rm = crate::gpu::RayMarcher::new();
    let mut scene: Option<(usize, crate::render::Scene)> = None;
    for i in 0..n {
        if cancel.load(Ordering::Relaxed) {
            return Err(AnimationError::Cancelled);
        }
        let (p, t) = anim.frame(base, vol, i)?;
        p.validate()?;
        let params = &p.params;
        // One scene for the run: a new camera moves it, other parameters re-prepare what they
        // change (`set_params`), a new timestep prepares it again.
        match &mut scene {
            Some((st, s)) if *st == t => {
                if i > 0 && matches!(anim.motion, Motion::Turntable { .. } | Motion::Path(_)) {
                    s.set_camera(&params.camera, w, h);
                } else {
                    s.set_params(vol, t, params, w, h);
                }
            }
            _ => {
                // The next timestep is read from the file (where it is mapped) while this one
                // is prepared and drawn.
                if matches!(anim.motion, Motion::Timesteps) {
                    vol.prefetch_timestep(t + 1);
                }
                scene = Some((t, crate::render::Scene::new(vol, t, params, w, h)))
            }
        }
        let s = &scene.as_ref().expect("prepared above").1;
        let img = match &ctx {
            Some(ctx) if crate::gpu::features::Features::of(params).is_ok() => {
                rm.render(ctx, s, params, w, h).unwrap_or_else(|_| s.render(w, h))
            }
            _ => s.render(w, h),
        };
        writer.push(&img, &p)?;
        progress(i + 1, n);
    }
    writer.finish()
}
