//! Versioned JSON presets. A preset is a [`RenderParams`] with a `version`, a name, a description
//! and an optional suggested volume. Every field has a default, so older files keep loading;
//! unknown fields are reported as warnings with their dotted path; validation names the field and
//! the allowed range; saves are atomic (temporary file, then rename).

use crate::render::params::*;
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
        preset.validate().map_err(|(field, message)| PresetError::Invalid {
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

    /// Writes the preset atomically: a temporary file beside it, then a rename, so an interrupted
    /// save never leaves a half-written preset.
    pub fn save(&self, path: &Path) -> Result<(), PresetError> {
        let io = |e| PresetError::Io {
            path: path.display().to_string(),
            source: e,
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| PresetError::Parse {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let tmp = path.with_extension(format!("json.tmp{}", std::process::id()));
        std::fs::write(&tmp, text + "\n").map_err(io)?;
        std::fs::rename(&tmp, path).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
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

    /// Checks every value against its allowed range; returns the offending field's dotted path.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let p = &self.params;
        let finite = |f: &str, x: f64| {
            if x.is_finite() {
                Ok(())
            } else {
                Err((f.to_string(), format!("must be a finite number, found {x}")))
            }
        };
        let range = |f: &str, x: f64, lo: f64, hi: f64| {
            if x.is_finite() && x >= lo && x <= hi {
                Ok(())
            } else {
                Err((f.to_string(), format!("must be in [{lo}, {hi}], found {x}")))
            }
        };
        let positive = |f: &str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err((f.to_string(), format!("must be a finite number > 0, found {x}")))
            }
        };
        let color = |f: &str, c: [f64; 3]| -> Result<(), (String, String)> {
            for (k, x) in c.iter().enumerate() {
                range(&format!("{f}.{k}"), *x, 0.0, 1e6)?;
            }
            Ok(())
        };
        let c = &p.camera;
        range("camera.azimuth_deg", c.azimuth_deg, -1e6, 1e6)?;
        range("camera.elevation_deg", c.elevation_deg, -90.0, 90.0)?;
        range("camera.distance", c.distance, 1e-6, 1e6)?;
        for k in 0..3 {
            range(&format!("camera.target.{k}"), c.target[k], -1e6, 1e6)?;
        }
        range("camera.fov_y_deg", c.fov_y_deg, 0.1, 170.0)?;
        range("camera.ortho_height", c.ortho_height, 1e-6, 1e6)?;
        let t1 = &p.transfer.one_d;
        positive("transfer.one_d.opacity_unit_distance", t1.opacity_unit_distance)?;
        for (i, q) in t1.color.iter().enumerate() {
            finite(&format!("transfer.one_d.color.{i}.value"), q.value)?;
            color(&format!("transfer.one_d.color.{i}.color"), q.color)?;
        }
        for (i, q) in t1.opacity.iter().enumerate() {
            finite(&format!("transfer.one_d.opacity.{i}.value"), q.value)?;
            range(&format!("transfer.one_d.opacity.{i}.opacity"), q.opacity, 0.0, 1.0)?;
        }
        for (name, pts) in [
            ("color", t1.color.iter().map(|q| q.value).collect::<Vec<_>>()),
            ("opacity", t1.opacity.iter().map(|q| q.value).collect()),
        ] {
            if let Some(i) = pts.windows(2).position(|w| w[1] < w[0]) {
                return Err((
                    format!("transfer.one_d.{name}.{}.value", i + 1),
                    "points must be sorted by value".into(),
                ));
            }
        }
        if let Some(g) = &t1.gradient_opacity {
            for (i, q) in g.iter().enumerate() {
                range(&format!("transfer.one_d.gradient_opacity.{i}.value"), q.value, 0.0, 1.0)?;
                range(
                    &format!("transfer.one_d.gradient_opacity.{i}.opacity"),
                    q.opacity,
                    0.0,
                    1e3,
                )?;
            }
        }
        let t2 = &p.transfer.two_d;
        positive("transfer.two_d.opacity_unit_distance", t2.opacity_unit_distance)?;
        for (i, w) in t2.widgets.iter().enumerate() {
            range(&format!("transfer.two_d.widgets.{i}.opacity"), w.opacity, 0.0, 1.0)?;
            color(&format!("transfer.two_d.widgets.{i}.color"), w.color)?;
            use crate::transfer::WidgetShape::*;
            let nums: Vec<(&str, f64)> = match w.shape {
                Box {
                    value_min,
                    value_max,
                    gradient_min,
                    gradient_max,
                } => vec![
                    ("value_min", value_min),
                    ("value_max", value_max),
                    ("gradient_min", gradient_min),
                    ("gradient_max", gradient_max),
                ],
                Triangle {
                    value,
                    half_width,
                    gradient_min,
                    gradient_max,
                } => vec![
                    ("value", value),
                    ("half_width", half_width),
                    ("gradient_min", gradient_min),
                    ("gradient_max", gradient_max),
                ],
                Gaussian {
                    value,
                    gradient,
                    sigma_value,
                    sigma_gradient,
                } => {
                    positive(&format!("transfer.two_d.widgets.{i}.shape.sigma_value"), sigma_value)?;
                    positive(
                        &format!("transfer.two_d.widgets.{i}.shape.sigma_gradient"),
                        sigma_gradient,
                    )?;
                    vec![("value", value), ("gradient", gradient)]
                }
            };
            for (n, x) in nums {
                finite(&format!("transfer.two_d.widgets.{i}.shape.{n}"), x)?;
            }
        }
        let o = &p.optics;
        range("optics.albedo", o.albedo, 0.0, 1.0)?;
        finite("optics.isovalue", o.isovalue)?;
        range("optics.samples_per_pixel", o.samples_per_pixel as f64, 1.0, 65536.0)?;
        range("optics.max_bounces", o.max_bounces as f64, 0.0, 1000.0)?;
        validate_phase(&o.phase, "optics.phase")?;
        let s = &p.shading;
        for (f, x) in [
            ("shading.ambient", s.ambient),
            ("shading.diffuse", s.diffuse),
            ("shading.specular", s.specular),
        ] {
            range(f, x, 0.0, 100.0)?;
        }
        range("shading.specular_power", s.specular_power, 0.0, 1e4)?;
        for (i, l) in s.lights.iter().enumerate() {
            range(&format!("shading.lights.{i}.intensity"), l.intensity, 0.0, 1e6)?;
            color(&format!("shading.lights.{i}.color"), l.color)?;
            let d = l.direction;
            if !(d.iter().all(|x| x.is_finite()) && d.iter().any(|x| *x != 0.0)) {
                return Err((
                    format!("shading.lights.{i}.direction"),
                    format!("must be a finite non-zero vector, found {d:?}"),
                ));
            }
        }
        let il = &p.illustration;
        let mut coefficients = il.clone();
        for (f, x, lo, hi) in illustration_ranges(&mut coefficients) {
            range(f, *x, lo, hi)?;
        }
        range(
            "illustration.halo_radius_voxels",
            il.halo_radius_voxels as f64,
            1.0,
            8.0,
        )?;
        color("illustration.c_b", il.c_b)?;
        color("illustration.halo_color", il.halo_color)?;
        if let Some(g) = il.gradient_normaliser {
            positive("illustration.gradient_normaliser", g)?;
        }
        let q = &p.quality;
        range("quality.step_voxels", q.step_voxels, 0.01, 100.0)?;
        range("quality.early_termination", q.early_termination, 0.0, 0.5)?;
        range("quality.preintegration_size", q.preintegration_size as f64, 2.0, 4096.0)?;
        range("quality.lut_size", q.lut_size as f64, 2.0, 65536.0)?;
        color("background", p.background)?;
        Ok(())
    }
}

fn validate_phase(ph: &crate::optics::phase::Phase, f: &str) -> Result<(), (String, String)> {
    use crate::optics::phase::{Phase, MAX_HG_G};
    match ph {
        Phase::Linear { x1 } if !(x1.is_finite() && x1.abs() <= 1.0) => {
            Err((format!("{f}.x1"), format!("must be in [-1, 1], found {x1}")))
        }
        Phase::HenyeyGreenstein { g } if !(g.is_finite() && g.abs() <= MAX_HG_G) => Err((
            format!("{f}.g"),
            format!("must be in [-{MAX_HG_G}, {MAX_HG_G}] (|g| → 1 is a delta), found {g}"),
        )),
        Phase::Tabulated { values } if values.is_empty() || values.iter().any(|v| !(v.is_finite() && *v >= 0.0)) => {
            Err((
                format!("{f}.values"),
                "must be a non-empty list of finite values ≥ 0".into(),
            ))
        }
        Phase::Mixture { terms } => {
            if terms.is_empty() {
                return Err((format!("{f}.terms"), "must not be empty".into()));
            }
            for (i, t) in terms.iter().enumerate() {
                if !(t.weight.is_finite() && t.weight >= 0.0) {
                    return Err((
                        format!("{f}.terms.{i}.weight"),
                        format!("must be finite and ≥ 0, found {}", t.weight),
                    ));
                }
                validate_phase(&t.phase, &format!("{f}.terms.{i}.phase"))?;
            }
            Ok(())
        }
        _ => Ok(()),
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

/// Every illustration coefficient with its preset path and valid range (the validation's table;
/// the studio's sliders and the stress cases use it too).
pub fn illustration_ranges(il: &mut crate::render::params::Illustration) -> [(&'static str, &mut f64, f64, f64); 19] {
    [
        ("illustration.k_gc", &mut il.k_gc, 0.0, 1e3),
        ("illustration.k_gs", &mut il.k_gs, 0.0, 1e3),
        ("illustration.k_ge", &mut il.k_ge, 0.0, 100.0),
        ("illustration.k_sc", &mut il.k_sc, 0.0, 1e3),
        ("illustration.k_ss", &mut il.k_ss, 0.0, 1e3),
        ("illustration.k_se", &mut il.k_se, 0.0, 100.0),
        ("illustration.k_oe", &mut il.k_oe, 0.0, 100.0),
        ("illustration.k_bs", &mut il.k_bs, -1.0, 1.0),
        ("illustration.k_bv", &mut il.k_bv, -1.0, 1.0),
        ("illustration.k_be", &mut il.k_be, 0.0, 100.0),
        ("illustration.k_ds", &mut il.k_ds, 0.0, 1.0),
        ("illustration.k_de", &mut il.k_de, 0.0, 100.0),
        ("illustration.k_hpe", &mut il.k_hpe, 0.0, 100.0),
        ("illustration.k_hse", &mut il.k_hse, 0.0, 100.0),
        ("illustration.halo_strength", &mut il.halo_strength, 0.0, 1e3),
        ("illustration.k_ta", &mut il.k_ta, 0.0, 1.0),
        ("illustration.k_td", &mut il.k_td, 0.0, 1.0),
        ("illustration.k_ty", &mut il.k_ty, 0.0, 1.0),
        ("illustration.k_tb", &mut il.k_tb, 0.0, 1.0),
    ]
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
