//! Opening the studio's window.

use super::*;

/// Opens the studio window.
pub fn run(
    volume: Volume,
    spec: &str,
    preset: Preset,
    preset_path: &str,
    memory: Option<(std::path::PathBuf, crate::session::Memory, Option<String>)>,
    gpu_options: GpuOptions,
) -> anyhow::Result<()> {
    let mut app = StudioApp::with_gpu_options(volume, spec, preset, preset_path, RenderMode::Background, gpu_options);
    app.dicom_series = jobs::series_choices(spec);
    // A preset designed on another range follows the volume (one undo step, on the first frame).
    app.follow_volume();
    let size = memory
        .as_ref()
        .and_then(|m| m.1.window)
        .filter(|s| s[0] >= 400.0 && s[1] >= 300.0 && s[0] <= 10000.0 && s[1] <= 10000.0)
        .unwrap_or([1280.0, 800.0]);
    if let Some((path, m, note)) = memory {
        app = app.with_memory(path, m);
        if let Some(n) = note {
            app.status = n;
        }
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size(size)
            .with_title("volstudio"),
        ..Default::default()
    };
    eframe::run_native(
        "volstudio",
        options,
        Box::new(move |cc| {
            // The viewport's image is drawn by a pipeline of its own on the window's device.
            if let Some(rs) = &cc.wgpu_render_state {
                rs.renderer
                    .write()
                    .callback_resources
                    .insert(crate::gpu::display::ImageDisplay::new(&rs.device, rs.target_format));
                app.display_on_window = true;
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the studio window could not open: {e}"))
}
