//! ParaView's colour-map presets (the JSON its "Save preset" writes and vtk.js reads): a list of
//! entries (or one), each with `Name`, `ColorSpace` (RGB, Lab, HSV, Diverging), `RGBPoints`
//! (x, r, g, b, display colours), optionally `Points` (x, opacity, midpoint, sharpness),
//! `NanColor`, and for label maps `IndexedColors` (r, g, b per label) with `Annotations` (value,
//! name pairs). Positions are normalised to the map's own range, which ParaView stretches over the
//! data's range, unless the entry says `"AbsoluteRange": true` (vtk.js's mark of data units).
//! volstudio writes data units with that mark, so both programs place the points where it did.

use super::peer::{no_volume_note, per_distance, resample_at, Imported, PeerError, Target};
use super::Preset;
use crate::render::params::TransferKind;
use crate::transfer::{vtk_color, ColorPoint, ColorSpace, DataRange, OpacityPoint};
use serde_json::{json, Value};

/// Samples a resampled (curved) colour function is written at, beside its points.
const RESAMPLE: usize = 256;

fn space_of(name: &str) -> Option<ColorSpace> {
    match name {
        "RGB" => Some(ColorSpace::VtkRgb),
        "Lab" | "CIELAB" => Some(ColorSpace::VtkLab),
        "HSV" => Some(ColorSpace::VtkHsv),
        "Diverging" => Some(ColorSpace::VtkDiverging),
        _ => None,
    }
}

fn space_name(s: ColorSpace) -> Option<&'static str> {
    match s {
        ColorSpace::VtkRgb => Some("RGB"),
        ColorSpace::VtkLab => Some("Lab"),
        ColorSpace::VtkHsv => Some("HSV"),
        ColorSpace::VtkDiverging => Some("Diverging"),
        ColorSpace::Rgb | ColorSpace::Lab => None,
    }
}

/// A list of finite numbers of an entry's field, in whole groups of `w`.
fn numbers(e: &Value, key: &str, w: usize, path: &str, field: &str) -> Result<Option<Vec<Vec<f64>>>, PeerError> {
    let Some(v) = e.get(key) else { return Ok(None) };
    let bad = |m: String| PeerError::invalid(path, format!("{field}.{key}"), m);
    let arr = v
        .as_array()
        .ok_or_else(|| bad(format!("expected a list of numbers, found {v}")))?;
    let vals: Vec<f64> = arr
        .iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("entry {i} ({x}) is not a finite number")))
        })
        .collect::<Result<_, _>>()?;
    if vals.len() % w != 0 {
        return Err(bad(format!("{} numbers are not whole groups of {w}", vals.len())));
    }
    Ok(Some(vals.chunks(w).map(|c| c.to_vec()).collect()))
}

fn sorted(pts: &[Vec<f64>], path: &str, field: &str) -> Result<(), PeerError> {
    match pts.windows(2).position(|w| w[1][0] < w[0][0]) {
        Some(i) => Err(PeerError::invalid(
            path,
            field,
            format!("point {} is below the one before it", i + 1),
        )),
        None => Ok(()),
    }
}

/// Imports every entry of a ParaView preset file that has colours (`RGBPoints` or
/// `IndexedColors`); the rest of each preset is `base`'s.
pub fn import(text: &str, origin: &str, base: &Preset, target: Option<&Target>) -> Result<Imported, PeerError> {
    let v: Value = serde_json::from_str(text).map_err(|e| PeerError::invalid(origin, "(JSON)", e.to_string()))?;
    let entries: Vec<&Value> = match &v {
        Value::Array(a) => a.iter().collect(),
        Value::Object(_) => vec![&v],
        _ => {
            return Err(PeerError::invalid(
                origin,
                "(top level)",
                "expected a list of colour maps or one",
            ))
        }
    };
    let mut out = Imported::default();
    for (i, e) in entries.iter().enumerate() {
        let name = e
            .get("Name")
            .and_then(Value::as_str)
            .map_or_else(|| format!("map {}", i + 1), str::to_string);
        let field = format!("[{i}] {name:?}");
        if let Some(p) = entry(e, &name, &field, origin, base, target, &mut out.notes)? {
            out.presets.push(p);
        }
    }
    if out.presets.is_empty() {
        return Err(PeerError::invalid(
            origin,
            "RGBPoints",
            "no entry has RGBPoints or IndexedColors",
        ));
    }
    Ok(out)
}

fn entry(
    e: &Value,
    name: &str,
    field: &str,
    origin: &str,
    base: &Preset,
    target: Option<&Target>,
    notes: &mut Vec<String>,
) -> Result<Option<Preset>, PeerError> {
    let rgb = numbers(e, "RGBPoints", 4, origin, field)?;
    let indexed = numbers(e, "IndexedColors", 3, origin, field)?;
    if rgb.is_none() && indexed.is_none() {
        return Ok(None);
    }
    let space = match e.get("ColorSpace") {
        None => ColorSpace::VtkRgb,
        Some(Value::String(s)) => space_of(s).ok_or_else(|| {
            PeerError::invalid(
                origin,
                format!("{field}.ColorSpace"),
                format!("{s:?} is not RGB, Lab, HSV or Diverging"),
            )
        })?,
        Some(o) => {
            return Err(PeerError::invalid(
                origin,
                format!("{field}.ColorSpace"),
                format!("expected a name, found {o}"),
            ))
        }
    };
    let absolute = e.get("AbsoluteRange").and_then(Value::as_bool).unwrap_or(false);
    let mut p = base.clone();
    p.name = name.to_string();
    p.volume = None;
    p.params.transfer.kind = TransferKind::OneD;
    let tf = &mut p.params.transfer.one_d;
    if let Some(ix) = indexed {
        label_map(tf, &ix, e, origin, field)?;
        notes.push(format!(
            "{name}: a label map of {} colours, one per label value",
            ix.len()
        ));
    } else if let Some(pts) = rgb {
        if pts.is_empty() {
            return Err(PeerError::invalid(origin, format!("{field}.RGBPoints"), "no points"));
        }
        sorted(&pts, origin, &format!("{field}.RGBPoints"))?;
        let (a, b) = (pts[0][0], pts[pts.len() - 1][0]);
        // Normalised positions stretch over the volume's range, as ParaView stretches them.
        let map = |x: f64| -> f64 {
            match (absolute, target) {
                (false, Some(t)) if b > a => t.range.0 + (x - a) / (b - a) * (t.range.1 - t.range.0),
                _ => x,
            }
        };
        if !absolute && target.is_none() {
            notes.push(no_volume_note(&format!(
                "{name}: its positions stay on the map's own range [{a}, {b}]"
            )));
        }
        tf.color.clear();
        for q in &pts {
            let c = ColorPoint::new(
                map(q[0]),
                [q[1], q[2], q[3]].map(|c| vtk_color::decode(c.clamp(0.0, 1.0))),
            );
            // A second point at the same position replaces the first, as VTK's AddRGBPoint does.
            match tf.color.last_mut() {
                Some(last) if last.value == c.value => *last = c,
                _ => tf.color.push(c),
            }
        }
        tf.color_space = space;
        if let Some(op) = numbers(e, "Points", 4, origin, field)? {
            sorted(&op, origin, &format!("{field}.Points"))?;
            tf.opacity = op
                .iter()
                .map(|q| OpacityPoint {
                    value: map(q[0]),
                    opacity: q[1].clamp(0.0, 1.0),
                    midpoint: q[2].clamp(0.0, 1.0),
                    sharpness: q[3].clamp(0.0, 1.0),
                })
                .collect();
            match target {
                Some(t) => tf.opacity_unit_distance = t.cell_length * t.world_per_unit,
                None => notes.push(no_volume_note(&format!(
                    "{name}: opacity holds per ParaView's cell length of the volume; kept per {} world units",
                    tf.opacity_unit_distance
                ))),
            }
        }
        // A colour map alone keeps base's opacity.
    }
    p.params.transfer.data_range = match target {
        Some(t) => Some(DataRange {
            lo: t.range.0,
            hi: t.range.1,
            unit: t.unit.clone(),
        }),
        None => p
            .params
            .transfer
            .one_d
            .knot_span()
            .map(|(lo, hi)| DataRange { lo, hi, unit: None }),
    };
    if let Some(n) = numbers(e, "NanColor", 3, origin, field)?.and_then(|v| v.first().cloned()) {
        p.description = format!(
            "ParaView's {name} ({origin}); its NaN colour ({}, {}, {}) is kept for export (volstudio shows NaN samples as empty space)",
            n[0], n[1], n[2]
        );
        p.params.transfer.nan_color = Some([n[0], n[1], n[2]]);
    } else {
        p.description = format!("ParaView's {name} ({origin})");
    }
    if let Some(t) = target {
        p.description.push_str(&format!(", imported for {}", t.name));
    }
    Ok(Some(p))
}

/// A label map: label k (the k-th `Annotations` value, else k itself) gets the k-th colour, as a
/// step at the midpoint between labels, so that interpolated values take the nearest label's
/// colour; label 0 (the background) is transparent, the others opaque enough to show.
fn label_map(
    tf: &mut crate::transfer::TransferFunction1D,
    colors: &[Vec<f64>],
    e: &Value,
    origin: &str,
    field: &str,
) -> Result<(), PeerError> {
    let mut labels: Vec<f64> = (0..colors.len()).map(|k| k as f64).collect();
    if let Some(a) = e.get("Annotations") {
        let arr = a.as_array().ok_or_else(|| {
            PeerError::invalid(
                origin,
                format!("{field}.Annotations"),
                "expected a list of value, name pairs",
            )
        })?;
        let values: Vec<f64> = arr
            .chunks(2)
            .map(|c| match &c[0] {
                Value::Number(n) => n.as_f64(),
                Value::String(s) => s.trim().parse().ok(),
                _ => None,
            })
            .collect::<Option<_>>()
            .ok_or_else(|| PeerError::invalid(origin, format!("{field}.Annotations"), "a value is not a number"))?;
        labels = values.into_iter().take(colors.len()).collect();
    }
    let mut pairs: Vec<(f64, [f64; 3])> = labels
        .iter()
        .zip(colors)
        .map(|(&v, c)| (v, [c[0], c[1], c[2]].map(|x| vtk_color::decode(x.clamp(0.0, 1.0)))))
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    pairs.dedup_by(|a, b| a.0 == b.0);
    tf.color = pairs
        .iter()
        .map(|&(v, c)| ColorPoint {
            value: v,
            color: c,
            midpoint: 0.5,
            sharpness: 1.0,
        })
        .collect();
    tf.color_space = ColorSpace::VtkRgb;
    tf.opacity = pairs
        .iter()
        .map(|&(v, _)| OpacityPoint {
            value: v,
            opacity: if v == 0.0 { 0.0 } else { 0.5 },
            midpoint: 0.5,
            sharpness: 1.0,
        })
        .collect();
    tf.gradient_opacity = None;
    Ok(())
}

/// Presets as a ParaView preset list (data units, `"AbsoluteRange": true`), with notes on what
/// had to change.
pub fn export(presets: &[&Preset], target: Option<&Target>) -> Result<(String, Vec<String>), String> {
    let mut notes = Vec::new();
    let mut list = Vec::new();
    for p in presets {
        if p.params.transfer.kind == TransferKind::TwoD {
            return Err(format!(
                "{}: a 2D transfer function has no ParaView colour-map form",
                p.name
            ));
        }
        let tf = &p.params.transfer.one_d;
        let exact = space_name(tf.color_space).is_some()
            && crate::transfer::all_linear(tf.color.iter().map(|c| (c.midpoint, c.sharpness)));
        let (space, values) = if exact {
            (
                space_name(tf.color_space).unwrap_or("RGB"),
                tf.color.iter().map(|c| c.value).collect::<Vec<_>>(),
            )
        } else {
            notes.push(format!(
                "{}: colours interpolated in {} resampled at {RESAMPLE} points",
                p.name,
                tf.color_space.name()
            ));
            let s = if tf.color_space == ColorSpace::Lab {
                "Lab"
            } else {
                "RGB"
            };
            (s, resample_at(tf.color.iter().map(|c| c.value), RESAMPLE))
        };
        let mut rgb = Vec::new();
        for v in values {
            let c = if exact {
                tf.color
                    .iter()
                    .find(|c| c.value == v)
                    .map_or_else(|| tf.color_at(v), |c| c.color)
            } else {
                tf.color_at(v)
            };
            rgb.push(json!(v));
            rgb.extend(c.map(|x| json!(vtk_color::written(x))));
        }
        let unit = match target {
            Some(t) => t.cell_length * t.world_per_unit,
            None => {
                notes.push(no_volume_note(&format!(
                    "{}: opacity written per {} world units, not ParaView's cell length",
                    p.name, tf.opacity_unit_distance
                )));
                tf.opacity_unit_distance
            }
        };
        let mut points = Vec::new();
        for q in &tf.opacity {
            let a = per_distance(q.opacity.clamp(0.0, 1.0), tf.opacity_unit_distance, unit);
            points.extend([json!(q.value), json!(a), json!(q.midpoint), json!(q.sharpness)]);
        }
        if tf.gradient_opacity.is_some() {
            notes.push(format!(
                "{}: ParaView's colour-map presets carry no gradient opacity; left out",
                p.name
            ));
        }
        let mut e = json!({
            "Name": p.name,
            "Creator": "volstudio",
            "ColorSpace": space,
            "AbsoluteRange": true,
            "RGBPoints": rgb,
            "Points": points,
        });
        if let Some(n) = p.params.transfer.nan_color {
            e["NanColor"] = json!(n);
        }
        list.push(e);
    }
    Ok((
        serde_json::to_string_pretty(&Value::Array(list)).unwrap_or_default() + "\n",
        notes,
    ))
}
