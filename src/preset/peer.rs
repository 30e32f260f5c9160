//! Presets of the peers: 3D Slicer's volume properties (`presets.xml`, `.vp`) and ParaView's
//! colour-map presets (`.json`), read into volstudio presets and written back. Their functions
//! are in data units and in VTK's colour spaces (kept as such: [`crate::transfer::ColorSpace`]);
//! what depends on the volume (the largest gradient magnitude, the physical size behind the opacity
//! unit distance, the value range a normalised map spans) comes from a [`Target`].

use super::Preset;
use crate::volume::Volume;
use std::path::Path;

/// What an import or export needs to know of the volume the presets are for.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Its name, for the notes.
    pub name: String,
    /// Its value range in data units.
    pub range: (f64, f64),
    /// The unit its values are calibrated in (`"HU"`), if any.
    pub unit: Option<String>,
    /// Its largest gradient magnitude, in data units per physical unit (mm), as volstudio's
    /// normalised |∇f| divides by it.
    pub max_gradient: f64,
    /// volstudio's world units per physical unit (the longest side spans 2).
    pub world_per_unit: f64,
    /// ParaView's default scalar opacity unit distance for it, in physical units: the bounds'
    /// diagonal over the cube root of the number of cells (its `approximate_cell_length`).
    pub cell_length: f64,
}

impl Target {
    /// The target of a volume (its first timestep's gradients, central differences).
    pub fn of(vol: &Volume, name: &str) -> Target {
        let g = crate::volume::gradient::compute(vol, 0, Default::default());
        let (lo, hi) = crate::design::fit::data_range(vol);
        let e = vol.extent();
        let longest = e.iter().cloned().fold(0.0, f64::max);
        let cells: f64 = vol.dims.iter().map(|&n| n.saturating_sub(1).max(1) as f64).product();
        let diagonal = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        Target {
            name: name.to_string(),
            range: (lo, hi),
            unit: vol.value_unit.clone(),
            max_gradient: g.max_magnitude as f64,
            world_per_unit: if longest > 0.0 { 2.0 / longest } else { 1.0 },
            cell_length: diagonal / cells.cbrt(),
        }
    }
}

/// What an import gave: the presets, and what the user should know about the conversion.
#[derive(Clone, Debug, Default)]
pub struct Imported {
    pub presets: Vec<Preset>,
    pub notes: Vec<String>,
}

/// A peer file that cannot be read or written, named by file and field.
#[derive(Debug, thiserror::Error)]
pub enum PeerError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {field}: {message}")]
    Invalid {
        path: String,
        field: String,
        message: String,
    },
}

impl PeerError {
    pub fn invalid(path: &str, field: impl Into<String>, message: impl Into<String>) -> PeerError {
        PeerError::Invalid {
            path: path.into(),
            field: field.into(),
            message: message.into(),
        }
    }
}

/// The peer formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// 3D Slicer's `presets.xml` (any MRML file of `VolumeProperty` nodes).
    SlicerXml,
    /// 3D Slicer's single volume-property file.
    SlicerVp,
    /// ParaView's colour-map preset JSON (a list of entries, or one).
    ParaView,
}

impl Format {
    /// The format of a file by its name and first bytes; `None` where it is volstudio's own
    /// preset JSON or nothing known.
    pub fn detect(path: &Path, text: &str) -> Option<Format> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        let head = text.trim_start();
        match ext.as_str() {
            "xml" | "mrml" => Some(Format::SlicerXml),
            "vp" => Some(Format::SlicerVp),
            "json" if head.starts_with('[') => Some(Format::ParaView),
            "json"
                if head.starts_with('{') && (text.contains("\"RGBPoints\"") || text.contains("\"IndexedColors\"")) =>
            {
                // One ParaView entry; volstudio's presets have neither key.
                serde_json::from_str::<serde_json::Value>(text)
                    .ok()
                    .filter(|v| v.get("RGBPoints").is_some() || v.get("IndexedColors").is_some())
                    .map(|_| Format::ParaView)
            }
            _ => None,
        }
    }
}

/// Reads a peer preset file (of any [`Format`]) into presets built on `base` (what the file does
/// not say is `base`'s).
pub fn import_file(path: &Path, base: &Preset, target: Option<&Target>) -> Result<Imported, PeerError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| PeerError::Io {
        path: origin.clone(),
        source: e,
    })?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    match Format::detect(path, &text) {
        Some(Format::SlicerXml) => super::slicer::import_xml(&text, &origin, base, target),
        Some(Format::SlicerVp) => super::slicer::import_vp(&text, &origin, &stem, base, target),
        Some(Format::ParaView) => super::paraview::import(&text, &origin, base, target),
        None => Err(PeerError::invalid(
            &origin,
            "(file)",
            "not a 3D Slicer presets.xml or .vp, nor a ParaView colour-map .json",
        )),
    }
}

/// The peer formats volstudio writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// 3D Slicer's presets.xml (one VolumeProperty).
    SlicerXml,
    /// 3D Slicer's single-property .vp file.
    SlicerVp,
    /// ParaView's (and vtk.js's) colour-map preset JSON.
    ParaView,
}

impl ExportFormat {
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::SlicerVp => "vp",
            ExportFormat::SlicerXml => "xml",
            ExportFormat::ParaView => "json",
        }
    }
}

/// A preset in a peer's format for `target`: the file's text and notes on what had to change.
pub fn export(format: ExportFormat, p: &Preset, target: Option<&Target>) -> Result<(String, Vec<String>), String> {
    match format {
        ExportFormat::SlicerVp | ExportFormat::SlicerXml => {
            let mut notes = Vec::new();
            let vp = super::slicer::VolumeProperty::from_preset(p, target, &mut notes)?;
            let text = if format == ExportFormat::SlicerVp {
                vp.to_vp()
            } else {
                super::slicer::to_xml(&[vp])
            };
            Ok((text, notes))
        }
        ExportFormat::ParaView => super::paraview::export(&[p], target),
    }
}

/// Notes that a conversion needed the volume and had none.
pub fn no_volume_note(what: &str) -> String {
    format!("no volume is open: {what}")
}

/// A preset name as a file name: letters, digits, `-`, `_` and `.` kept, the rest `_`.
pub fn file_stem(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.trim_matches('_').is_empty() {
        "imported".into()
    } else {
        s
    }
}

/// Values to sample a curved function at when a peer's form has only linear segments: every
/// point's value and `n` more evenly over their span, sorted, without repeats.
pub fn resample_at(values: impl Iterator<Item = f64>, n: usize) -> Vec<f64> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    if let (Some(&lo), Some(&hi)) = (v.first(), v.last()) {
        if hi > lo {
            v.extend((0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1).max(1) as f64));
        }
    }
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// Opacity per reference distance `from` as opacity per distance `to`: 1 − (1 − α)^(to/from)
/// (exactly α where the two are equal).
pub fn per_distance(alpha: f64, from: f64, to: f64) -> f64 {
    if from == to || !(from > 0.0 && to > 0.0) {
        alpha
    } else {
        1.0 - (1.0 - alpha.clamp(0.0, 1.0)).powf(to / from)
    }
}
