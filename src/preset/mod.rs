//! Versioned JSON presets. A preset is a [`RenderParams`] with a `version`, a name, a description
//! and an optional suggested volume. Every field has a default, so older files keep loading;
//! unknown fields are reported as warnings with their dotted path; validation names the field and
//! the allowed range; saves are atomic (temporary file, then rename).

pub mod paraview;
pub mod peer;
pub mod shipped;
pub mod slicer;

use crate::render::params::*;
use crate::render::InvalidParam;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The preset format version written by this build.
pub const VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Preset {
    /// Format version (1).
    pub version: u32,
    pub name: String,
    pub description: String,
    /// A volume this preset was made for (a path or `synth:NAME[:N]`), if any.
    pub volume: Option<String>,
    #[serde(flatten)]
    pub params: RenderParams,
}

impl Default for Preset {
    fn default() -> Self {
        Preset {
            version: VERSION,
            name: "default".into(),
            description: String::new(),
            volume: None,
            params: RenderParams::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: not valid preset JSON: {message}")]
    Parse { path: String, message: String },
    #[error("{path}: field `{field}`: {message}")]
    Invalid {
        path: String,
        field: String,
        message: String,
    },
    #[error("{path}: --set {field}: {message}")]
    Set {
        path: String,
        field: String,
        message: String,
    },
}

/// A loaded preset and what was noticed on the way.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub preset: Preset,
    /// Unknown fields (dotted paths), ignored.
    pub warnings: Vec<String>,
}

impl Preset {
    /// Parses preset JSON (`origin` names the source in errors), validates it and lists the
    /// unknown fields.
    pub fn from_json(text: &str, origin: &str) -> Result<Loaded, PresetError> {
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| PresetError::Parse {
            path: origin.into(),
            message: e.to_string(),
        })?;
        Self::from_value(value, origin)
    }

    pub fn from_value(value: serde_json::Value, origin: &str) -> Result<Loaded, PresetError> {
        if let Some(v) = value.get("version").and_then(|v| v.as_u64()) {
            if v > VERSION as u64 {
                return Err(PresetError::Invalid {
                    path: origin.into(),
                    field: "version".into(),
                    message: format!("this build reads versions up to {VERSION}, found {v}"),
                });
            }
        }
        let preset = parse(&value).map_err(|(field, message)| PresetError::Invalid {
            path: origin.into(),
            field,
            message,
        })?;
        let known = serde_json::to_value(&preset).map_err(|e| PresetError::Parse {
            path: origin.into(),
            message: e.to_string(),
        })?;
        let mut warnings = Vec::new();
        unknown_fields(&value, &known, "", &mut warnings);
        preset
            .validate()
            .map_err(|InvalidParam { field, message }| PresetError::Invalid {
                path: origin.into(),
                field,
                message,
            })?;
        Ok(Loaded { preset, warnings })
    }

    /// Reads a preset file. A relative volume path in it is taken relative to the preset's
    /// folder, where a file is there (a shipped preset names `../../shared/data/…` from
    /// `presets/`), else as it stands (relative to the working directory).
    pub fn load(path: &Path) -> Result<Loaded, PresetError> {
        if let Some(name) = path.to_str().filter(|s| s.starts_with(shipped::PREFIX)) {
            return shipped::load(name);
        }
        let text = std::fs::read_to_string(path).map_err(|e| PresetError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        let mut l = Self::from_json(&text, &path.display().to_string())?;
        if let (Some(spec), Some(dir)) = (&l.preset.volume, path.parent()) {
            let relative = !spec.starts_with("synth:") && Path::new(spec).is_relative();
            let beside = dir.join(spec);
            if relative && !dir.as_os_str().is_empty() && beside.exists() {
                l.preset.volume = Some(beside.display().to_string());
            }
        }
        Ok(l)
    }

    /// Writes the preset atomically ([`crate::atomic_write`]): an interrupted or failed save never
    /// leaves a half-written preset, and the old file stays as it was.
    pub fn save(&self, path: &Path) -> Result<(), PresetError> {
        let io = |e| PresetError::Io {
            path: path.display().to_string(),
            source: e,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| PresetError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        crate::atomic_write::write_atomic(path, |w| {
            w.write_all(text.as_bytes())?;
            w.write_all(b"\n")
        })
        .map_err(io)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Overrides one field by its dotted path with a JSON value (`optics.model="absorption-only"`,
    /// `transfer.one_d.opacity.1.opacity=0.3`). An unknown path is refused.
    pub fn set(&self, path: &str, json: &str, origin: &str) -> Result<Preset, PresetError> {
        let err = |message: String| PresetError::Set {
            path: origin.into(),
            field: path.into(),
            message,
        };
        let new: serde_json::Value =
            serde_json::from_str(json).map_err(|e| err(format!("the value {json:?} is not JSON: {e}")))?;
        let mut v = serde_json::to_value(self).map_err(|e| err(e.to_string()))?;
        let mut cur = &mut v;
        for part in path.split('.') {
            cur = match cur {
                serde_json::Value::Object(m) => {
                    m.get_mut(part).ok_or_else(|| err(format!("no field `{part}` here")))?
                }
                serde_json::Value::Array(a) => {
                    let i: usize = part.parse().map_err(|_| err(format!("`{part}` is not an index")))?;
                    let len = a.len();
                    a.get_mut(i)
                        .ok_or_else(|| err(format!("index {i} is past the end ({len} entries)")))?
                }
                _ => return Err(err(format!("`{part}` is below a plain value"))),
            };
        }
        *cur = new;
        Ok(Self::from_value(v, origin)?.preset)
    }

    /// The JSON Schema of the format.
    pub fn schema() -> serde_json::Value {
        serde_json::to_value(schemars::schema_for!(Preset)).unwrap_or_default()
    }

    /// Checks every value against its allowed range ([`RenderParams::validate`]).
    pub fn validate(&self) -> Result<(), InvalidParam> {
        self.params.validate()
    }
}

/// Deserialises the metadata and the `RenderParams` body separately (serde's `flatten` would lose
/// the path of a bad field), with the dotted path of the first bad field.
fn parse(v: &serde_json::Value) -> Result<Preset, (String, String)> {
    let serde_json::Value::Object(map) = v else {
        return Err(("(top level)".into(), "a preset is a JSON object".into()));
    };
    let mut body = map.clone();
    let d = Preset::default();
    let mut take = |k: &str| body.remove(k);
    let field = |k: &str, e: String| (k.to_string(), e);
    let version = match take("version") {
        None => d.version,
        Some(x) => x
            .as_u64()
            .and_then(|x| u32::try_from(x).ok())
            .ok_or_else(|| field("version", format!("expected a whole number, found {x}")))?,
    };
    let text = |x: Option<serde_json::Value>, k: &str, def: String| -> Result<String, (String, String)> {
        match x {
            None => Ok(def),
            Some(serde_json::Value::String(s)) => Ok(s),
            Some(o) => Err(field(k, format!("expected a string, found {o}"))),
        }
    };
    let name = text(take("name"), "name", d.name)?;
    let description = text(take("description"), "description", d.description)?;
    let volume = match take("volume") {
        None | Some(serde_json::Value::Null) => None,
        Some(serde_json::Value::String(s)) => Some(s),
        Some(o) => return Err(field("volume", format!("expected a string, found {o}"))),
    };
    let params: RenderParams = serde_path_to_error::deserialize(serde_json::Value::Object(body)).map_err(|e| {
        let path = e.path().to_string();
        (
            if path == "." { "(top level)".into() } else { path },
            e.into_inner().to_string(),
        )
    })?;
    Ok(Preset {
        version,
        name,
        description,
        volume,
        params,
    })
}

/// Collects the dotted paths present in `input` but not in `known` (the preset re-serialised).
fn unknown_fields(input: &serde_json::Value, known: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
    match (input, known) {
        (serde_json::Value::Object(a), serde_json::Value::Object(b)) => {
            for (k, v) in a {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match b.get(k) {
                    None => out.push(p),
                    Some(kv) => unknown_fields(v, kv, &p, out),
                }
            }
        }
        (serde_json::Value::Array(a), serde_json::Value::Array(b)) => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                unknown_fields(x, y, &format!("{prefix}.{i}"), out);
            }
        }
        _ => {}
    }
}

/// The shipped `presets/default.json`, built in: the studio's look for its default volume.
pub const DEFAULT_JSON: &str = include_str!("../../presets/default.json");

/// The built-in default preset of the studio (`presets/default.json`).
pub fn studio_default() -> Preset {
    Preset::from_json(DEFAULT_JSON, "presets/default.json")
        .map(|l| l.preset)
        .unwrap_or_default()
}
