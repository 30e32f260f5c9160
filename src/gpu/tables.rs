//! The tables a frame uploads beside the volume: the classification table of its transfer function
//! ([`ClassTable`], baked in `transfer::lut`) in a uniform or storage buffer, the phase function
//! and its inverse CDF, the pre-integration table.

use super::*;
use crate::render::params::{RenderParams, TransferKind};
use crate::render::scene::Scene;
use wgpu::util::DeviceExt;

impl ClassTable {
    /// The table of `p`'s transfer function over [lo, hi]: a 1D function in at least
    /// `quality.lut_size` cells and as many more as its knots need ([`table_cells`]), exact at
    /// every knot, or in the fewest cells up to twice that number on whose boundaries all its
    /// knots lie; a gradient-opacity factor is tabulated on its own, and the shader multiplies
    /// α(v)·γ(g) as the CPU reference does. A 2D function in `quality.lut_size` values (at most
    /// [`MAX_VALUE_ENTRIES_2D`]) by [`GRADIENT_ENTRIES`].
    pub fn of(p: &RenderParams, lo: f64, hi: f64) -> ClassTable {
        match p.transfer.kind {
            TransferKind::OneD => ClassTable::one_d(&p.transfer.one_d, lo, hi, p.quality.lut_size),
            TransferKind::TwoD => ClassTable::two_d(&p.transfer.two_d, lo, hi, p.quality.lut_size),
        }
    }
}

/// Entries of the phase-function table of single scattering, over cos θ ∈ [−1, 1]: Henyey–
/// Greenstein at g = 0.9 varies by 1 % between neighbours.
pub const PHASE_ENTRIES: usize = 4096;

/// Φ = 4π p(cos θ) at [`PHASE_ENTRIES`] cosines evenly over [−1, 1].
pub fn phase_table(p: &RenderParams) -> Vec<f32> {
    let n = PHASE_ENTRIES;
    (0..n)
        .map(|k| (4.0 * std::f64::consts::PI * p.optics.phase.p(-1.0 + 2.0 * k as f64 / (n - 1) as f64)) as f32)
        .collect()
}

/// The pre-integration table of a frame for a full step, as the shader reads it: n =
/// `quality.preintegration_size` values v_i over the scene's range. The table's window for
/// (s_f, s_b) composites the cells between the grid values, each as one constant, so the
/// function is baked at the cells' midpoints v_i + Δ/2 (the midpoint rule, second order, where
/// entries at v_i would shift every segment by half a cell); the diagonal s_f = s_b, a
/// homogeneous segment, takes the function at v_i itself.
pub fn preint_table(p: &RenderParams, scene: &Scene) -> Vec<[f32; 4]> {
    use crate::transfer::preintegration::{corrected, PreIntegrationTable};
    let (lo, hi) = scene.value_range();
    let n = p.quality.preintegration_size.max(2);
    let tf = &p.transfer.one_d;
    let span = hi - lo;
    let cells: Vec<[f32; 4]> = (0..n)
        .map(|i| {
            let (c, a) = tf.eval(lo + span * (i as f64 + 0.5) / (n - 1) as f64);
            [c[0] as f32, c[1] as f32, c[2] as f32, a as f32]
        })
        .collect();
    let r = scene.step() / scene.opacity_unit();
    let mut t = PreIntegrationTable::incremental(&cells, r);
    for i in 0..n {
        let (c, a) = tf.eval(lo + span * i as f64 / (n - 1) as f64);
        let a = corrected(a, r);
        t.entries[i + n * i] = [c[0] * a, c[1] * a, c[2] * a, a];
    }
    t.entries.iter().map(|e| e.map(|c| c as f32)).collect()
}

/// The phase function's inverse CDF: cos θ at [`PHASE_ENTRIES`] values of ξ evenly over [0, 1],
/// as multiple scattering draws new directions (read linearly).
pub fn phase_inverse_cdf(p: &RenderParams) -> Vec<f32> {
    let n = PHASE_ENTRIES;
    (0..n)
        .map(|k| p.optics.phase.sample_cos(k as f64 / (n - 1) as f64) as f32)
        .collect()
}

/// Entries of the classification table in a uniform buffer (`LUT_UNIFORM` in
/// shaders/lib/common.wgsl): 64 KiB.
pub const LUT_UNIFORM_ENTRIES: usize = 4096;

/// Whether `table` goes in a uniform buffer: where it fits, on a CPU device (lavapipe), whose
/// storage-buffer loads are a loop over the lanes with a bounds check per component (uniform
/// ones, by gallivm's source, a gather without those branches), unless
/// [`GpuOptions::lut_storage`].
pub fn lut_uniform(ctx: &GpuContext, table: &ClassTable) -> bool {
    ctx.adapter_info.device_type == wgpu::DeviceType::Cpu
        && table.entries.len() <= LUT_UNIFORM_ENTRIES
        && ctx.device.limits().max_uniform_buffer_binding_size as usize >= LUT_UNIFORM_ENTRIES * 16
        && !ctx.options.lut_storage
}

/// The classification table's buffer: a uniform buffer padded to [`LUT_UNIFORM_ENTRIES`], or a
/// storage buffer.
pub(crate) fn lut_buffer(ctx: &GpuContext, table: &ClassTable, uniform: bool) -> wgpu::Buffer {
    let dev = &ctx.device;
    if uniform {
        let mut e = table.entries.clone();
        e.resize(LUT_UNIFORM_ENTRIES, [0.0; 4]);
        dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("lut"),
            contents: bytemuck::cast_slice(&e),
            usage: wgpu::BufferUsages::UNIFORM,
        })
    } else {
        dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("lut"),
            contents: bytemuck::cast_slice(&table.entries),
            usage: wgpu::BufferUsages::STORAGE,
        })
    }
}
