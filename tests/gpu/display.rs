//! The viewport's display pipeline shows the image as egui's texture did.

use super::*;

/// Draws `display` over a `w`×`h` target of `format` cleared to `under` (in the target's own
/// encoding) and reads it back.
fn draw_display(
    ctx: &GpuContext,
    display: &volstudio::gpu::display::ImageDisplay,
    format: wgpu::TextureFormat,
    w: u32,
    h: u32,
    under: f64,
) -> Vec<u8> {
    let target = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = target.create_view(&Default::default());
    let row = (4 * w).div_ceil(256) * 256;
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * h) as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut e = ctx.device.create_command_encoder(&Default::default());
    {
        let clear = wgpu::Color {
            r: under,
            g: under,
            b: under,
            a: 1.0,
        };
        let mut pass = e.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                resolve_target: None,
                depth_slice: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(clear),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        display.draw(&mut pass);
    }
    e.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &target,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    ctx.queue.submit([e.finish()]);
    buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let data = buffer.slice(..).get_mapped_range().expect("the mapped readback");
    (0..h as usize)
        .flat_map(|y| data[y * row as usize..y * row as usize + 4 * w as usize].to_vec())
        .collect()
}

/// The studio's viewport on the window is drawn by a pipeline of its own (`gpu::display`, on
/// lavapipe 6× cheaper than egui's shader). It must show what egui showed: the same texels, the
/// image exactly at its own size, a transparent background blended over the panel, and a preview
/// scaled up smoothly.
#[test]
fn the_viewport_display_shows_the_image_as_egui_did() {
    use volstudio::gpu::display::{premultiplied_rgba8, ImageDisplay};
    validate(volstudio::gpu::display::DISPLAY_WGSL);
    // Opaque colours, partial coverage and a transparent background.
    let (w, h) = (37usize, 23usize);
    let mut img = volstudio::render::Image {
        width: w,
        height: h,
        pixels: vec![[0.0; 4]; w * h],
    };
    for (i, p) in img.pixels.iter_mut().enumerate() {
        let (x, y) = ((i % w) as f64 / w as f64, (i / w) as f64 / h as f64);
        let a = if i % 3 == 0 {
            1.0
        } else if i % 3 == 1 {
            0.5 * x
        } else {
            0.0
        };
        *p = [a * x, a * y, a * (1.0 - x), a];
    }
    let rgba = premultiplied_rgba8(&img);
    let egui_texels: Vec<u8> = eframe::egui::ColorImage::from_rgba_unmultiplied([w, h], &img.to_rgba8())
        .pixels
        .iter()
        .flat_map(|c| c.to_array())
        .collect();
    assert_eq!(rgba, egui_texels, "the texels of egui's own texture");
    let Some(ctx) = device() else { return };
    let mut display = ImageDisplay::new(&ctx.device, wgpu::TextureFormat::Rgba8Unorm);
    assert!(
        draw_display(&ctx, &display, wgpu::TextureFormat::Rgba8Unorm, 8, 8, 0.25)
            .chunks(4)
            .all(|p| p == [64, 64, 64, 255]),
        "nothing before an image"
    );
    display.upload(&ctx.device, &ctx.queue, 7, w as u32, h as u32, &rgba);
    assert_eq!(display.serial(), Some(7));
    // At its own size: premultiplied over the grey beneath, to within rounding (1 of 255).
    let shown = draw_display(
        &ctx,
        &display,
        wgpu::TextureFormat::Rgba8Unorm,
        w as u32,
        h as u32,
        0.25,
    );
    let mut worst = 0i32;
    for (s, t) in shown.chunks(4).zip(rgba.chunks(4)) {
        let a = t[3] as f64 / 255.0;
        for c in 0..3 {
            let want = t[c] as f64 + 64.0 * (1.0 - a);
            worst = worst.max((s[c] as f64 - want).abs().round() as i32);
        }
    }
    assert!(worst <= 1, "the image at its own size differs by {worst} of 255");
    // A preview scaled 4×: bilinear, so between two texels' values and nowhere a block edge.
    let opaque: Vec<u8> = (0..w * h)
        .flat_map(|i| [((i % w) * 255 / (w - 1)) as u8, 0, 0, 255])
        .collect();
    display.upload(&ctx.device, &ctx.queue, 8, w as u32, h as u32, &opaque);
    let big = draw_display(
        &ctx,
        &display,
        wgpu::TextureFormat::Rgba8Unorm,
        4 * w as u32,
        4 * h as u32,
        0.0,
    );
    let reds: Vec<i32> = big[..16 * w].chunks(4).map(|p| p[0] as i32).collect();
    assert!(
        reds.windows(2).all(|d| d[1] >= d[0] && d[1] - d[0] <= 4),
        "a smooth ramp, not steps of 7: {reds:?}"
    );
    // The same serial again is not uploaded again (the window repaints without new images).
    display.upload(&ctx.device, &ctx.queue, 8, w as u32, h as u32, &rgba);
    assert_eq!(
        draw_display(
            &ctx,
            &display,
            wgpu::TextureFormat::Rgba8Unorm,
            4 * w as u32,
            4 * h as u32,
            0.0
        ),
        big
    );
    // An sRGB framebuffer (where a window offers no other): decoded in the shader and encoded on
    // store, an opaque image comes back as it went in, to within rounding.
    let srgb = wgpu::TextureFormat::Rgba8UnormSrgb;
    let mut display = ImageDisplay::new(&ctx.device, srgb);
    display.upload(&ctx.device, &ctx.queue, 1, w as u32, h as u32, &opaque);
    let shown = draw_display(&ctx, &display, srgb, w as u32, h as u32, 0.0);
    let worst = shown
        .iter()
        .zip(&opaque)
        .map(|(a, b)| (*a as i32 - *b as i32).abs())
        .max()
        .unwrap();
    assert!(worst <= 1, "on an sRGB framebuffer the image differs by {worst} of 255");
}
