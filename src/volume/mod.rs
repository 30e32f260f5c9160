//! The volume model: a regular grid of scalar samples kept in its native voxel type, with spacing,
//! orientation, timesteps and value statistics; plus readers, phantoms and derived fields.
//!
//! Layout: x varies fastest, then y, then z, then the timestep. Values in *data units* are
//! `raw · value_scale + value_offset` (DICOM RescaleSlope/Intercept, NIfTI scl_slope/scl_inter);
//! the raw samples are never widened behind the user's back (a 512³ u16 volume stays 256 MiB).

pub mod bricks;
mod error;
pub mod filter;
pub mod from_bytes;
pub mod gradient;
pub mod histogram;
pub mod io;
mod load;
pub mod resample;
pub mod samples;
pub mod synth;

pub use error::VolumeError;
pub use load::{dicom_series, load, read_one, regional, LoadOptions, RawOptions};
pub use samples::Samples;

use serde::Serialize;

/// The voxel types volstudio keeps natively in memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VoxelType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl VoxelType {
    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            VoxelType::U8 | VoxelType::I8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::U32 | VoxelType::I32 | VoxelType::F32 => 4,
            VoxelType::F64 => 8,
        }
    }

    /// The short name used on the command line and in JSON (`"u8"`, `"i16"`, `"f32"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::I8 => "i8",
            VoxelType::U16 => "u16",
            VoxelType::I16 => "i16",
            VoxelType::U32 => "u32",
            VoxelType::I32 => "i32",
            VoxelType::F32 => "f32",
            VoxelType::F64 => "f64",
        }
    }

    /// Parses a short name as accepted by `--raw TYPE`.
    pub fn parse(s: &str) -> Option<VoxelType> {
        Some(match s.to_ascii_lowercase().as_str() {
            "u8" | "uint8" | "uchar" => VoxelType::U8,
            "i8" | "int8" | "char" => VoxelType::I8,
            "u16" | "uint16" | "ushort" => VoxelType::U16,
            "i16" | "int16" | "short" => VoxelType::I16,
            "u32" | "uint32" | "uint" => VoxelType::U32,
            "i32" | "int32" | "int" => VoxelType::I32,
            "f32" | "float32" | "float" => VoxelType::F32,
            "f64" | "float64" | "double" => VoxelType::F64,
            _ => return None,
        })
    }

    pub fn is_float(self) -> bool {
        matches!(self, VoxelType::F32 | VoxelType::F64)
    }

    pub const ALL: [VoxelType; 8] = [
        VoxelType::U8,
        VoxelType::I8,
        VoxelType::U16,
        VoxelType::I16,
        VoxelType::U32,
        VoxelType::I32,
        VoxelType::F32,
        VoxelType::F64,
    ];
}

/// Byte order of multi-byte samples in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endian {
    Little,
    Big,
}

impl Endian {
    pub fn native() -> Endian {
        if cfg!(target_endian = "little") {
            Endian::Little
        } else {
            Endian::Big
        }
    }
}

/// A scalar sample type that volstudio stores natively.
pub trait Sample: bytemuck::Pod + Send + Sync + PartialOrd + std::fmt::Debug {
    const TYPE: VoxelType;
    fn to_f64(self) -> f64;
    fn to_f32(self) -> f32;
    /// Reverses the byte order in place (no-op for single bytes).
    fn swap_bytes(&mut self);
    /// An order-preserving map to u64: `a < b` ⇒ `a.order_key() < b.order_key()` for every
    /// non-NaN pair (−0.0 sorts just below +0.0), for radix sorting samples in their native type.
    fn order_key(self) -> u64;
}

macro_rules! impl_sample {
    ($t:ty, $v:ident, int) => {
        impl Sample for $t {
            const TYPE: VoxelType = VoxelType::$v;
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn swap_bytes(&mut self) {
                *self = <$t>::swap_bytes(*self);
            }
            #[inline]
            fn order_key(self) -> u64 {
                // Two's complement with the sign bit flipped orders like the integers.
                (self as i64 as u64) ^ (1 << 63)
            }
        }
    };
    ($t:ty, $v:ident, $bits:ty) => {
        impl Sample for $t {
            const TYPE: VoxelType = VoxelType::$v;
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn swap_bytes(&mut self) {
                *self = <$t>::from_bits(<$bits>::swap_bytes(self.to_bits()));
            }
            #[inline]
            fn order_key(self) -> u64 {
                // IEEE bits: flip every bit of a negative number, only the sign bit of a positive one.
                let bits = self.to_bits();
                let sign = bits >> (<$bits>::BITS - 1);
                (bits ^ (sign.wrapping_neg() | (1 << (<$bits>::BITS - 1)))) as u64
            }
        }
    };
}
impl_sample!(u8, U8, int);
impl_sample!(i8, I8, int);
impl_sample!(u16, U16, int);
impl_sample!(i16, I16, int);
impl_sample!(u32, U32, int);
impl_sample!(i32, I32, int);
impl_sample!(f32, F32, u32);
impl_sample!(f64, F64, u64);

/// The samples of a volume in their native type (all timesteps, x fastest).
#[derive(Clone, Debug, PartialEq)]
pub enum VoxelData {
    U8(Samples<u8>),
    I8(Samples<i8>),
    U16(Samples<u16>),
    I16(Samples<i16>),
    U32(Samples<u32>),
    I32(Samples<i32>),
    F32(Samples<f32>),
    F64(Samples<f64>),
}

/// Runs `$body` with `$v` bound to the typed sample slice of a [`VoxelData`].
#[macro_export]
macro_rules! with_samples {
    ($data:expr, $v:ident => $body:expr) => {
        match $data {
            $crate::volume::VoxelData::U8($v) => $body,
            $crate::volume::VoxelData::I8($v) => $body,
            $crate::volume::VoxelData::U16($v) => $body,
            $crate::volume::VoxelData::I16($v) => $body,
            $crate::volume::VoxelData::U32($v) => $body,
            $crate::volume::VoxelData::I32($v) => $body,
            $crate::volume::VoxelData::F32($v) => $body,
            $crate::volume::VoxelData::F64($v) => $body,
        }
    };
}

impl VoxelData {
    pub fn voxel_type(&self) -> VoxelType {
        match self {
            VoxelData::U8(_) => VoxelType::U8,
            VoxelData::I8(_) => VoxelType::I8,
            VoxelData::U16(_) => VoxelType::U16,
            VoxelData::I16(_) => VoxelType::I16,
            VoxelData::U32(_) => VoxelType::U32,
            VoxelData::I32(_) => VoxelType::I32,
            VoxelData::F32(_) => VoxelType::F32,
            VoxelData::F64(_) => VoxelType::F64,
        }
    }

    pub fn len(&self) -> usize {
        with_samples!(self, v => v.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether the samples are mapped from their file rather than held in memory.
    pub fn is_mapped(&self) -> bool {
        with_samples!(self, v => v.is_mapped())
    }

    /// Lets the system drop the pages of samples `range` of mapped data that a pass has read
    /// (see [`Samples::release`]).
    pub fn release(&self, range: std::ops::Range<usize>) {
        with_samples!(self, v => v.release(range))
    }

    /// Starts reading samples `range` of mapped data from the file in the background (see
    /// [`Samples::will_need`]); whether it did.
    pub fn will_need(&self, range: std::ops::Range<usize>) -> bool {
        with_samples!(self, v => v.will_need(range))
    }

    /// `n` samples of `ty` in `file` from byte `offset` on, mapped (native byte order); `None`
    /// where they cannot be (misaligned for the type, or the mapping fails).
    pub fn map(file: &std::fs::File, offset: u64, ty: VoxelType, n: usize) -> Option<VoxelData> {
        Some(match ty {
            VoxelType::U8 => VoxelData::U8(Samples::map(file, offset, n)?),
            VoxelType::I8 => VoxelData::I8(Samples::map(file, offset, n)?),
            VoxelType::U16 => VoxelData::U16(Samples::map(file, offset, n)?),
            VoxelType::I16 => VoxelData::I16(Samples::map(file, offset, n)?),
            VoxelType::U32 => VoxelData::U32(Samples::map(file, offset, n)?),
            VoxelType::I32 => VoxelData::I32(Samples::map(file, offset, n)?),
            VoxelType::F32 => VoxelData::F32(Samples::map(file, offset, n)?),
            VoxelType::F64 => VoxelData::F64(Samples::map(file, offset, n)?),
        })
    }

    /// Memory held by the samples, in bytes.
    pub fn byte_len(&self) -> usize {
        self.len() * self.voxel_type().size()
    }

    /// The raw sample `i` as f64 (no rescale).
    pub fn get_f64(&self, i: usize) -> f64 {
        with_samples!(self, v => v[i].to_f64())
    }

    /// Zero-filled samples of a type, reporting allocation failure instead of aborting.
    pub fn zeroed(ty: VoxelType, n: usize) -> Result<VoxelData, std::collections::TryReserveError> {
        fn z<T: bytemuck::Zeroable + Clone>(n: usize) -> Result<Vec<T>, std::collections::TryReserveError> {
            let mut v = Vec::new();
            v.try_reserve_exact(n)?;
            v.resize(n, T::zeroed());
            Ok(v)
        }
        Ok(match ty {
            VoxelType::U8 => VoxelData::U8(z(n)?.into()),
            VoxelType::I8 => VoxelData::I8(z(n)?.into()),
            VoxelType::U16 => VoxelData::U16(z(n)?.into()),
            VoxelType::I16 => VoxelData::I16(z(n)?.into()),
            VoxelType::U32 => VoxelData::U32(z(n)?.into()),
            VoxelType::I32 => VoxelData::I32(z(n)?.into()),
            VoxelType::F32 => VoxelData::F32(z(n)?.into()),
            VoxelType::F64 => VoxelData::F64(z(n)?.into()),
        })
    }

    /// The samples as bytes in native byte order.
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        with_samples!(self, v => bytemuck::cast_slice_mut(v.as_mut_slice()))
    }

    pub fn as_bytes(&self) -> &[u8] {
        with_samples!(self, v => bytemuck::cast_slice(v.as_slice()))
    }

    /// Converts samples that were copied from a file of byte order `from` to native order.
    pub fn fix_endian(&mut self, from: Endian) {
        if from != Endian::native() {
            with_samples!(self, v => v.iter_mut().for_each(|s| s.swap_bytes()))
        }
    }
}

/// Value statistics over all timesteps, in data units. NaN and ±Inf samples are counted and excluded
/// from the range.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ValueStats {
    pub min: f64,
    pub max: f64,
    pub nan_count: u64,
    pub inf_count: u64,
}

/// A scalar volume.
#[derive(Clone, Debug)]
pub struct Volume {
    /// A short human-readable name (file or phantom name).
    pub name: String,
    /// Samples per axis (x, y, z).
    pub dims: [usize; 3],
    /// Number of timesteps (1 for a 3D volume).
    pub timesteps: usize,
    /// World units per voxel along each index axis (positive).
    pub spacing: [f64; 3],
    /// World position of voxel (0, 0, 0), in RAS+ patient/world coordinates.
    pub origin: [f64; 3],
    /// Unit direction in world (RAS+) of increasing i, j and k: `axes[0]` is the direction of x.
    pub axes: [[f64; 3]; 3],
    /// Data units per raw unit (DICOM RescaleSlope, NIfTI scl_slope); 1 if none.
    pub value_scale: f64,
    /// Data units at raw 0 (DICOM RescaleIntercept, NIfTI scl_inter); 0 if none.
    pub value_offset: f64,
    /// Unit of the values where the format says (`"HU"` after a CT rescale).
    pub value_unit: Option<String>,
    /// Unit of the spacing where the format says (`"mm"`).
    pub spacing_unit: Option<String>,
    /// Seconds between timesteps where the format says.
    pub time_step_s: Option<f64>,
    /// The raw samples.
    pub data: VoxelData,
    /// Value statistics in data units.
    pub stats: ValueStats,
    /// Things the reader noticed and the user should know (a series chosen among several, uneven
    /// slice spacing, a downsampling).
    pub notes: Vec<String>,
}

/// [`Volume::extent`] of a volume of `dims` and `spacing`.
pub fn extent_of(dims: [usize; 3], spacing: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|a| (dims[a].saturating_sub(1)).max(1) as f64 * spacing[a])
}

/// Identity orientation: i, j, k along world x, y, z.
pub const IDENTITY_AXES: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

impl Volume {
    /// A volume from samples with unit spacing and identity orientation; computes the statistics.
    pub fn new(name: impl Into<String>, dims: [usize; 3], timesteps: usize, data: VoxelData) -> Volume {
        assert_eq!(
            data.len(),
            dims[0] * dims[1] * dims[2] * timesteps,
            "Volume::new: sample count does not match dims"
        );
        let mut v = Volume {
            name: name.into(),
            dims,
            timesteps,
            spacing: [1.0; 3],
            origin: [0.0; 3],
            axes: IDENTITY_AXES,
            value_scale: 1.0,
            value_offset: 0.0,
            value_unit: None,
            spacing_unit: None,
            time_step_s: None,
            data,
            stats: ValueStats {
                min: 0.0,
                max: 0.0,
                nan_count: 0,
                inf_count: 0,
            },
            notes: Vec::new(),
        };
        v.update_stats();
        v
    }

    pub fn voxel_type(&self) -> VoxelType {
        self.data.voxel_type()
    }

    /// Starts reading timestep `t` from the file in the background where the samples are mapped,
    /// so that showing it next finds it in memory (a time series played from disk); whether it
    /// did (not for samples in memory, nor a timestep past the last).
    pub fn prefetch_timestep(&self, t: usize) -> bool {
        let n = self.voxel_count();
        t < self.timesteps && self.data.will_need(t * n..(t + 1) * n)
    }

    /// Samples per timestep.
    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Linear index of voxel (x, y, z) within a timestep.
    #[inline]
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    /// The value of voxel (x, y, z) at timestep t, in data units.
    pub fn value(&self, x: usize, y: usize, z: usize, t: usize) -> f64 {
        let i = self.index(x, y, z) + t * self.voxel_count();
        self.data.get_f64(i) * self.value_scale + self.value_offset
    }

    /// The range of the world box along each index axis: `(dims - 1) · spacing`, from the first
    /// voxel centre to the last; an axis one voxel thick (a single image) spans one spacing, so
    /// that it has a box to render rather than none.
    pub fn extent(&self) -> [f64; 3] {
        extent_of(self.dims, self.spacing)
    }

    /// Recomputes [`ValueStats`] (in parallel).
    pub fn update_stats(&mut self) {
        let (scale, offset) = (self.value_scale, self.value_offset);
        let release = |r: std::ops::Range<usize>| self.data.release(r);
        self.stats = with_samples!(&self.data, v => stats_of(v, scale, offset, &release));
    }

    /// Applies the value rescale to a raw sample value.
    #[inline]
    pub fn to_data_units(&self, raw: f64) -> f64 {
        raw * self.value_scale + self.value_offset
    }

    /// How [`Volume::reoriented_to_ras`] reorders the index axes: `perm[w]` is the index axis
    /// that becomes axis w, flipped where `flip[w]`.
    pub fn ras_permutation(&self) -> ([usize; 3], [bool; 3]) {
        // For each world axis w choose the index axis whose direction has the largest |component| on it.
        let mut perm = [usize::MAX; 3]; // perm[new axis] = old axis
        let mut used = [false; 3];
        for w in 0..3 {
            let mut best = None;
            for a in 0..3 {
                if used[a] {
                    continue;
                }
                let c = self.axes[a][w].abs();
                if best.is_none_or(|(_, bc)| c > bc) {
                    best = Some((a, c));
                }
            }
            let (a, _) = best.unwrap_or((w, 0.0));
            used[a] = true;
            perm[w] = a;
        }
        let flip = [0, 1, 2].map(|w| self.axes[perm[w]][w] < 0.0);
        (perm, flip)
    }

    /// Permutes and flips the index axes so that x, y and z point as nearly as possible along world
    /// +R, +A and +S (the anatomical "right way round"); the samples are reordered to match and the
    /// origin moves to the new first voxel. A volume already aligned is returned unchanged.
    pub fn reoriented_to_ras(self) -> Volume {
        let (perm, flip) = self.ras_permutation();
        if perm == [0, 1, 2] && flip == [false; 3] {
            return self;
        }
        let old_dims = self.dims;
        let new_dims = perm.map(|a| old_dims[a]);
        let n = self.voxel_count();
        let data = with_samples!(&self.data, v => {
            let mut out = Vec::with_capacity(v.len());
            for t in 0..self.timesteps {
                let src = &v[t * n..(t + 1) * n];
                for z in 0..new_dims[2] {
                    for y in 0..new_dims[1] {
                        for x in 0..new_dims[0] {
                            let nc = [x, y, z];
                            let mut oc = [0usize; 3];
                            for w in 0..3 {
                                let c = if flip[w] { new_dims[w] - 1 - nc[w] } else { nc[w] };
                                oc[perm[w]] = c;
                            }
                            out.push(src[oc[0] + old_dims[0] * (oc[1] + old_dims[1] * oc[2])]);
                        }
                    }
                }
            }
            VoxelData::from_vec(out)
        });
        let mut origin = self.origin;
        for w in 0..3 {
            if flip[w] {
                let a = perm[w];
                let len = (old_dims[a] - 1) as f64 * self.spacing[a];
                for c in 0..3 {
                    origin[c] += self.axes[a][c] * len;
                }
            }
        }
        let axes = [0, 1, 2].map(|w| {
            let d = self.axes[perm[w]];
            if flip[w] {
                d.map(|c| -c)
            } else {
                d
            }
        });
        Volume {
            dims: new_dims,
            spacing: perm.map(|a| self.spacing[a]),
            origin,
            axes,
            data,
            ..self
        }
    }
}

impl VoxelData {
    /// Wraps a typed vector in its variant.
    pub fn from_vec<T: Sample>(v: Vec<T>) -> VoxelData {
        // The TYPE constant names the variant; the cast below is between identical types.
        fn cast<T: Sample, U: Sample>(v: Vec<T>) -> Vec<U> {
            bytemuck::allocation::cast_vec(v)
        }
        match T::TYPE {
            VoxelType::U8 => VoxelData::U8(cast(v).into()),
            VoxelType::I8 => VoxelData::I8(cast(v).into()),
            VoxelType::U16 => VoxelData::U16(cast(v).into()),
            VoxelType::I16 => VoxelData::I16(cast(v).into()),
            VoxelType::U32 => VoxelData::U32(cast(v).into()),
            VoxelType::I32 => VoxelData::I32(cast(v).into()),
            VoxelType::F32 => VoxelData::F32(cast(v).into()),
            VoxelType::F64 => VoxelData::F64(cast(v).into()),
        }
    }
}

/// The statistics of samples `v`; `release` is told each range it has read (see
/// [`VoxelData::release`]).
fn stats_of<T: Sample>(
    v: &[T],
    scale: f64,
    offset: f64,
    release: &(dyn Fn(std::ops::Range<usize>) + Sync),
) -> ValueStats {
    use rayon::prelude::*;
    #[derive(Clone, Copy)]
    struct Acc {
        min: f64,
        max: f64,
        nan: u64,
        inf: u64,
    }
    let id = Acc {
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
        nan: 0,
        inf: 0,
    };
    const CHUNK: usize = 1 << 16;
    let acc = v
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(i, c)| {
            let mut a = id;
            for &s in c {
                let x = s.to_f64();
                if x.is_nan() {
                    a.nan += 1;
                } else if x.is_infinite() {
                    a.inf += 1;
                } else {
                    a.min = a.min.min(x);
                    a.max = a.max.max(x);
                }
            }
            release(i * CHUNK..i * CHUNK + c.len());
            a
        })
        .reduce(
            || id,
            |a, b| Acc {
                min: a.min.min(b.min),
                max: a.max.max(b.max),
                nan: a.nan + b.nan,
                inf: a.inf + b.inf,
            },
        );
    let (mut lo, mut hi) = if acc.min <= acc.max {
        (acc.min, acc.max)
    } else {
        (0.0, 0.0)
    };
    lo = lo * scale + offset;
    hi = hi * scale + offset;
    if lo > hi {
        std::mem::swap(&mut lo, &mut hi);
    }
    ValueStats {
        min: lo,
        max: hi,
        nan_count: acc.nan,
        inf_count: acc.inf,
    }
}
