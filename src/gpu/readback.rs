//! Reading a buffer back from the device.

use super::*;

/// Maps a readback buffer (its copy already submitted) and waits for it.
pub(crate) fn map_read<'a>(ctx: &GpuContext, staging: &'a wgpu::Buffer) -> Result<wgpu::BufferSlice<'a>, GpuError> {
    let slice = staging.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    rx.recv()
        .map_err(|e| GpuError::Readback(e.to_string()))?
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    Ok(slice)
}
