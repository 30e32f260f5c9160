//! The shipped presets (`presets/*.json`), built into the binary: an installed studio (`cargo
//! install --path .`) lists them from any folder, and `builtin:NAME.json` names one anywhere a
//! preset path goes. A test checks this list against the folder.

use super::{Loaded, Preset, PresetError};

/// Every shipped preset: its file name and its text.
pub const SHIPPED: &[(&str, &str)] = &[
    ("bench-ml.json", include_str!("../../presets/bench-ml.json")),
    ("ct-bone.json", include_str!("../../presets/ct-bone.json")),
    ("ct-skin.json", include_str!("../../presets/ct-skin.json")),
    ("ct-soft-tissue.json", include_str!("../../presets/ct-soft-tissue.json")),
    ("default.json", include_str!("../../presets/default.json")),
    (
        "illustration-boundary-color-down.json",
        include_str!("../../presets/illustration-boundary-color-down.json"),
    ),
    (
        "illustration-boundary-color-up.json",
        include_str!("../../presets/illustration-boundary-color-up.json"),
    ),
    (
        "illustration-boundary.json",
        include_str!("../../presets/illustration-boundary.json"),
    ),
    (
        "illustration-distance.json",
        include_str!("../../presets/illustration-distance.json"),
    ),
    (
        "illustration-halos.json",
        include_str!("../../presets/illustration-halos.json"),
    ),
    (
        "illustration-silhouette-boundary.json",
        include_str!("../../presets/illustration-silhouette-boundary.json"),
    ),
    (
        "illustration-sketch.json",
        include_str!("../../presets/illustration-sketch.json"),
    ),
    (
        "illustration-tone.json",
        include_str!("../../presets/illustration-tone.json"),
    ),
    ("mri-brain.json", include_str!("../../presets/mri-brain.json")),
    (
        "optics-absorption.json",
        include_str!("../../presets/optics-absorption.json"),
    ),
    ("optics-average.json", include_str!("../../presets/optics-average.json")),
    (
        "optics-blinn-gaseous.json",
        include_str!("../../presets/optics-blinn-gaseous.json"),
    ),
    (
        "optics-emission-absorption.json",
        include_str!("../../presets/optics-emission-absorption.json"),
    ),
    (
        "optics-emission.json",
        include_str!("../../presets/optics-emission.json"),
    ),
    (
        "optics-isosurface.json",
        include_str!("../../presets/optics-isosurface.json"),
    ),
    ("optics-minip.json", include_str!("../../presets/optics-minip.json")),
    ("optics-mip.json", include_str!("../../presets/optics-mip.json")),
    (
        "optics-multiple-scattering.json",
        include_str!("../../presets/optics-multiple-scattering.json"),
    ),
    (
        "optics-preintegrated.json",
        include_str!("../../presets/optics-preintegrated.json"),
    ),
    (
        "optics-single-scattering-shadows.json",
        include_str!("../../presets/optics-single-scattering-shadows.json"),
    ),
    (
        "optics-single-scattering.json",
        include_str!("../../presets/optics-single-scattering.json"),
    ),
    (
        "tissue-bone-opacity-weighted.json",
        include_str!("../../presets/tissue-bone-opacity-weighted.json"),
    ),
    (
        "tissue-bone-separate.json",
        include_str!("../../presets/tissue-bone-separate.json"),
    ),
];

/// The prefix that names a built-in preset.
pub const PREFIX: &str = "builtin:";

/// A built-in preset by its file name (`ct-bone.json`, with or without `builtin:` and `.json`).
pub fn load(name: &str) -> Result<Loaded, PresetError> {
    let bare = name.strip_prefix(PREFIX).unwrap_or(name);
    let file = if bare.ends_with(".json") {
        bare.to_string()
    } else {
        format!("{bare}.json")
    };
    let (_, text) = SHIPPED
        .iter()
        .find(|(f, _)| *f == file)
        .ok_or_else(|| PresetError::Io {
            path: name.to_string(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!(
                    "no built-in preset of that name; `volstudio preset --list` lists the {}",
                    SHIPPED.len()
                ),
            ),
        })?;
    let mut l = Preset::from_json(text, &format!("{PREFIX}{file}"))?;
    // A volume named relative to `presets/` is found from the source tree, where it is there.
    if let Some(spec) = &l.preset.volume {
        let beside = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("presets")
            .join(spec);
        if !spec.starts_with("synth:") && std::path::Path::new(spec).is_relative() && beside.exists() {
            l.preset.volume = Some(beside.display().to_string());
        }
    }
    Ok(l)
}

/// Every built-in preset, loaded (a failure is named by file and field).
pub fn all() -> Vec<(String, Result<Preset, String>)> {
    SHIPPED
        .iter()
        .map(|(f, text)| {
            let origin = format!("{PREFIX}{f}");
            (
                origin.clone(),
                Preset::from_json(text, &origin)
                    .map(|l| l.preset)
                    .map_err(|e| e.to_string()),
            )
        })
        .collect()
}
