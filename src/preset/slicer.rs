//! 3D Slicer's volume properties: `presets.xml` (an MRML document of `VolumeProperty` nodes, the
//! form Slicer ships its presets in) and the single-property `.vp` file Slicer saves (nine lines:
//! interpolation, shade, diffuse, ambient, specular, specular power, then the scalar opacity,
//! gradient opacity and colour functions as "count v a …" and "count v r g b …").
//!
//! Slicer's functions are VTK's: values in data units (Hounsfield for CT), colours interpolated
//! in VTK's RGB on display values, opacity per 1 mm (VTK's default scalar opacity unit distance,
//! which neither file carries), gradient opacity over absolute |∇f| in data units per mm.
//! volstudio's gradient opacity is over |∇f| divided by the volume's largest, and its opacity unit
//! distance is in world units: both convert with the [`Target`] volume.

use super::peer::{no_volume_note, per_distance, resample_at, Imported, PeerError, Target};
use super::Preset;
use crate::render::params::{Reconstruction, ShadingModel, TransferKind};
use crate::transfer::{vtk_color, ColorPoint, ColorSpace, DataRange, OpacityPoint, TransferFunction1D};

/// One `VolumeProperty` as Slicer writes it.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeProperty {
    pub name: String,
    /// 0 nearest, 1 linear.
    pub interpolation: i64,
    pub shade: bool,
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub specular_power: f64,
    /// (value, opacity) in data units.
    pub scalar_opacity: Vec<[f64; 2]>,
    /// (|∇f| in data units per mm, opacity).
    pub gradient_opacity: Vec<[f64; 2]>,
    /// (value, r, g, b) display colours.
    pub color: Vec<[f64; 4]>,
}

/// Samples a resampled (curved) function is written at, beside its points.
const RESAMPLE: usize = 256;

/// Parses Slicer's "count v1 a1 v2 a2 …" into `width`-tuples, checking the count.
fn nodes<const W: usize>(s: &str, path: &str, field: &str) -> Result<Vec<[f64; W]>, PeerError> {
    let bad = |m: String| PeerError::invalid(path, field, m);
    let mut it = s.split_whitespace();
    let Some(count) = it.next() else {
        return Ok(Vec::new());
    };
    let count: usize = count
        .parse()
        .map_err(|_| bad(format!("the count {count:?} is not a whole number")))?;
    let vals: Vec<f64> = it
        .map(|t| {
            t.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("{t:?} is not a finite number")))
        })
        .collect::<Result<_, _>>()?;
    if vals.len() != count {
        return Err(bad(format!("the count says {count} numbers, {} follow", vals.len())));
    }
    if count % W != 0 {
        return Err(bad(format!("{count} numbers are not whole points of {W}")));
    }
    let pts: Vec<[f64; W]> = vals.chunks(W).map(|c| std::array::from_fn(|i| c[i])).collect();
    if let Some(i) = pts.windows(2).position(|w| w[1][0] < w[0][0]) {
        return Err(bad(format!("point {} is below the one before it", i + 1)));
    }
    Ok(pts)
}

fn number(s: &str, path: &str, field: &str) -> Result<f64, PeerError> {
    s.trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| PeerError::invalid(path, field, format!("{s:?} is not a finite number")))
}

/// Reads every `VolumeProperty` of a Slicer MRML/presets.xml document.
pub fn parse_xml(text: &str, path: &str) -> Result<Vec<VolumeProperty>, PeerError> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    let mut out = Vec::new();
    loop {
        let event = reader.read_event().map_err(|e| {
            PeerError::invalid(
                path,
                "(XML)",
                format!("malformed at byte {}: {e}", reader.error_position()),
            )
        })?;
        match event {
            Event::Start(e) | Event::Empty(e) if e.name().as_ref() == b"VolumeProperty" => {
                let mut attrs = std::collections::HashMap::new();
                for a in e.attributes() {
                    let a = a.map_err(|err| PeerError::invalid(path, "VolumeProperty", err.to_string()))?;
                    let v = a
                        .unescape_value()
                        .map_err(|err| PeerError::invalid(path, "VolumeProperty", err.to_string()))?;
                    attrs.insert(String::from_utf8_lossy(a.key.as_ref()).into_owned(), v.into_owned());
                }
                let name = attrs
                    .get("name")
                    .cloned()
                    .unwrap_or_else(|| format!("VolumeProperty {}", out.len() + 1));
                let field = |k: &str| format!("VolumeProperty {name:?} {k}");
                let get = |k: &str| attrs.get(k).map(String::as_str);
                let num = |k: &str, d: f64| get(k).map_or(Ok(d), |s| number(s, path, &field(k)));
                out.push(VolumeProperty {
                    interpolation: num("interpolation", 1.0)? as i64,
                    shade: num("shade", 0.0)? != 0.0,
                    ambient: num("ambient", 0.0)?,
                    diffuse: num("diffuse", 1.0)?,
                    specular: num("specular", 0.0)?,
                    specular_power: num("specularPower", 1.0)?,
                    scalar_opacity: nodes(get("scalarOpacity").unwrap_or(""), path, &field("scalarOpacity"))?,
                    gradient_opacity: nodes(get("gradientOpacity").unwrap_or(""), path, &field("gradientOpacity"))?,
                    color: nodes(get("colorTransfer").unwrap_or(""), path, &field("colorTransfer"))?,
                    name,
                });
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if out.is_empty() {
        return Err(PeerError::invalid(path, "VolumeProperty", "the document has none"));
    }
    Ok(out)
}

/// Reads a `.vp` file (Slicer's line order: interpolation, shade, diffuse, ambient, specular,
/// specular power, scalar opacity, gradient opacity, colour).
pub fn parse_vp(text: &str, path: &str, name: &str) -> Result<VolumeProperty, PeerError> {
    let lines: Vec<&str> = text.lines().collect();
    if lines.len() < 9 {
        return Err(PeerError::invalid(
            path,
            "(file)",
            format!(
                "a .vp file has 9 lines (interpolation … colour transfer), this one {}",
                lines.len()
            ),
        ));
    }
    let field = |i: usize, what: &str| format!("line {} ({what})", i + 1);
    Ok(VolumeProperty {
        name: name.to_string(),
        interpolation: number(lines[0], path, &field(0, "interpolation"))? as i64,
        shade: number(lines[1], path, &field(1, "shade"))? != 0.0,
        diffuse: number(lines[2], path, &field(2, "diffuse"))?,
        ambient: number(lines[3], path, &field(3, "ambient"))?,
        specular: number(lines[4], path, &field(4, "specular"))?,
        specular_power: number(lines[5], path, &field(5, "specular power"))?,
        scalar_opacity: nodes(lines[6], path, &field(6, "scalar opacity"))?,
        gradient_opacity: nodes(lines[7], path, &field(7, "gradient opacity"))?,
        color: nodes(lines[8], path, &field(8, "colour transfer"))?,
    })
}

impl VolumeProperty {
    /// This property as a volstudio preset on `base`, for `target` (notes on what converted how).
    pub fn to_preset(&self, base: &Preset, origin: &str, target: Option<&Target>, notes: &mut Vec<String>) -> Preset {
        let mut p = base.clone();
        p.name = self.name.clone();
        p.volume = None;
        let ct = self.name.starts_with("CT-");
        let tf = &mut p.params.transfer.one_d;
        *tf = TransferFunction1D {
            color: self
                .color
                .iter()
                .map(|c| ColorPoint::new(c[0], [c[1], c[2], c[3]].map(vtk_color::decode)))
                .collect(),
            color_space: ColorSpace::VtkRgb,
            opacity: self
                .scalar_opacity
                .iter()
                .map(|q| OpacityPoint::new(q[0], q[1].clamp(0.0, 1.0)))
                .collect(),
            opacity_unit_distance: base.params.transfer.one_d.opacity_unit_distance,
            gradient_opacity: None,
        };
        match target {
            // 1 mm, Slicer's (VTK's) scalar opacity unit distance, in world units.
            Some(t) => tf.opacity_unit_distance = t.world_per_unit,
            None => notes.push(no_volume_note(&format!(
                "{}: its opacity holds per 1 mm; kept per {} world units until a volume gives the millimetre",
                self.name, tf.opacity_unit_distance
            ))),
        }
        let constant = self.gradient_opacity.iter().all(|q| q[1] == 1.0);
        if !self.gradient_opacity.is_empty() && !constant {
            let (scale, how) = match target {
                Some(t) if t.max_gradient > 0.0 => (t.max_gradient, format!("{}'s largest |∇f|", t.name)),
                _ => {
                    let last = self.gradient_opacity.last().map_or(1.0, |q| q[0]).max(1e-12);
                    notes.push(no_volume_note(&format!(
                        "{}: gradient opacity scaled by its last point ({last}) instead of the volume's largest |∇f|",
                        self.name
                    )));
                    (last, "its last point".to_string())
                }
            };
            tf.gradient_opacity = Some(unit_gradient(&self.gradient_opacity, scale));
            notes.push(format!(
                "{}: gradient opacity over |∇f| / {scale} ({how}) data units per mm",
                self.name
            ));
        }
        let sh = &mut p.params.shading;
        sh.model = if self.shade {
            ShadingModel::BlinnPhong
        } else {
            ShadingModel::None
        };
        (sh.ambient, sh.diffuse, sh.specular, sh.specular_power) =
            (self.ambient, self.diffuse, self.specular, self.specular_power.max(0.0));
        if self.interpolation == 0 {
            notes.push(format!(
                "{}: Slicer's nearest-neighbour interpolation has no volstudio counterpart; trilinear",
                self.name
            ));
        }
        p.params.quality.reconstruction = Reconstruction::Trilinear;
        p.params.transfer.kind = TransferKind::OneD;
        // Slicer's values are absolute: a CT preset is in Hounsfield units on every CT.
        let span = p.params.transfer.one_d.knot_span();
        p.params.transfer.data_range = match (ct, target) {
            (true, _) => span.map(|(lo, hi)| DataRange {
                lo,
                hi,
                unit: Some("HU".into()),
            }),
            (false, Some(t)) => Some(DataRange {
                lo: t.range.0,
                hi: t.range.1,
                unit: t.unit.clone(),
            }),
            (false, None) => span.map(|(lo, hi)| DataRange { lo, hi, unit: None }),
        };
        p.description = format!(
            "3D Slicer's {} ({origin}){}",
            self.name,
            target.map(|t| format!(", imported for {}", t.name)).unwrap_or_default()
        );
        p
    }

    /// A volstudio preset as a Slicer property for `target` (notes on what had to change).
    pub fn from_preset(p: &Preset, target: Option<&Target>, notes: &mut Vec<String>) -> Result<VolumeProperty, String> {
        if p.params.transfer.kind == TransferKind::TwoD {
            return Err(format!("{}: a 2D transfer function has no 3D Slicer form", p.name));
        }
        let tf = &p.params.transfer.one_d;
        let mm = match target {
            Some(t) => t.world_per_unit,
            None => {
                notes.push(no_volume_note(&format!(
                    "{}: opacity written per {} world units, not converted to Slicer's 1 mm",
                    p.name, tf.opacity_unit_distance
                )));
                tf.opacity_unit_distance
            }
        };
        let linear_opacity = crate::transfer::all_linear(tf.opacity.iter().map(|q| (q.midpoint, q.sharpness)));
        let opacity_values: Vec<f64> = if linear_opacity {
            tf.opacity.iter().map(|q| q.value).collect()
        } else {
            notes.push(format!(
                "{}: curved opacity segments resampled at {RESAMPLE} points",
                p.name
            ));
            resample_at(tf.opacity.iter().map(|q| q.value), RESAMPLE)
        };
        let scalar_opacity = opacity_values
            .iter()
            .map(|&v| {
                let a = crate::transfer::opacity_at(&tf.opacity, v).clamp(0.0, 1.0);
                [v, per_distance(a, tf.opacity_unit_distance, mm)]
            })
            .collect();
        let exact_color = tf.color_space == ColorSpace::VtkRgb
            && crate::transfer::all_linear(tf.color.iter().map(|c| (c.midpoint, c.sharpness)));
        let color = if exact_color {
            tf.color
                .iter()
                .map(|c| {
                    let [r, g, b] = c.color.map(vtk_color::written);
                    [c.value, r, g, b]
                })
                .collect()
        } else {
            notes.push(format!(
                "{}: colours interpolated in {} resampled at {RESAMPLE} points for Slicer's RGB",
                p.name,
                tf.color_space.name()
            ));
            resample_at(tf.color.iter().map(|c| c.value), RESAMPLE)
                .into_iter()
                .map(|v| {
                    let c = tf.color_at(v).map(vtk_color::written);
                    [v, c[0], c[1], c[2]]
                })
                .collect()
        };
        let gradient_opacity = match &tf.gradient_opacity {
            None => vec![[0.0, 1.0], [255.0, 1.0]],
            Some(g) => {
                let scale = match target {
                    Some(t) if t.max_gradient > 0.0 => t.max_gradient,
                    _ => {
                        notes.push(no_volume_note(&format!(
                            "{}: gradient opacity written over normalised |∇f| (0 to 1), not data units per mm",
                            p.name
                        )));
                        1.0
                    }
                };
                g.iter().map(|q| [q.value * scale, q.opacity.clamp(0.0, 1.0)]).collect()
            }
        };
        let sh = &p.params.shading;
        if sh.model == ShadingModel::BlinnGaseous {
            notes.push(format!(
                "{}: Blinn's gaseous shading has no Slicer form; written unshaded",
                p.name
            ));
        }
        if p.params.quality.reconstruction != Reconstruction::Trilinear {
            notes.push(format!(
                "{}: Slicer interpolates linearly; the cubic reconstruction is not kept",
                p.name
            ));
        }
        Ok(VolumeProperty {
            name: p.name.clone(),
            interpolation: 1,
            shade: sh.model == ShadingModel::BlinnPhong,
            ambient: sh.ambient,
            diffuse: sh.diffuse,
            specular: sh.specular,
            specular_power: sh.specular_power,
            scalar_opacity,
            gradient_opacity,
            color,
        })
    }

    fn series<const W: usize>(pts: &[[f64; W]]) -> String {
        let mut s = (pts.len() * W).to_string();
        for p in pts {
            for x in p {
                s.push(' ');
                s.push_str(&x.to_string());
            }
        }
        s
    }

    /// The `.vp` text.
    pub fn to_vp(&self) -> String {
        format!(
            "{}\n{}\n{}\n{}\n{}\n{}\n{}\n{}\n{}\n",
            self.interpolation,
            self.shade as u8,
            self.diffuse,
            self.ambient,
            self.specular,
            self.specular_power,
            Self::series(&self.scalar_opacity),
            Self::series(&self.gradient_opacity),
            Self::series(&self.color)
        )
    }

    /// One `VolumeProperty` element, as Slicer writes its presets.
    fn to_xml_element(&self, id: usize) -> String {
        let esc = |s: &str| quick_xml::escape::escape(s).into_owned();
        format!(
            "  <VolumeProperty selected=\"false\" hideFromEditors=\"false\" name=\"{}\" gradientOpacity=\"{}\" userTags=\"\" specularPower=\"{}\" scalarOpacity=\"{}\" id=\"vtkMRMLVolumePropertyNode{id}\" specular=\"{}\" shade=\"{}\" ambient=\"{}\" colorTransfer=\"{}\" selectable=\"true\" diffuse=\"{}\" interpolation=\"{}\"/>\n",
            esc(&self.name),
            Self::series(&self.gradient_opacity),
            self.specular_power,
            Self::series(&self.scalar_opacity),
            self.specular,
            self.shade as u8,
            self.ambient,
            Self::series(&self.color),
            self.diffuse,
            self.interpolation
        )
    }
}

/// A presets.xml document of these properties.
pub fn to_xml(props: &[VolumeProperty]) -> String {
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<MRML>\n");
    for (i, p) in props.iter().enumerate() {
        s.push_str(&p.to_xml_element(i + 1));
    }
    s.push_str("</MRML>\n");
    s
}

/// Gradient-opacity points over absolute |∇f| as points over |∇f| / `scale`, cut at 1 (the
/// largest |∇f| of the volume) with the function's value there.
fn unit_gradient(pts: &[[f64; 2]], scale: f64) -> Vec<OpacityPoint> {
    let abs: Vec<OpacityPoint> = pts
        .iter()
        .map(|q| OpacityPoint::new(q[0] / scale, q[1].max(0.0)))
        .collect();
    let mut out: Vec<OpacityPoint> = abs.iter().filter(|q| q.value <= 1.0).cloned().collect();
    if abs.last().is_some_and(|q| q.value > 1.0) {
        out.push(OpacityPoint::new(1.0, crate::transfer::opacity_at(&abs, 1.0)));
    }
    for q in &mut out {
        q.value = q.value.clamp(0.0, 1.0);
    }
    out
}

/// Imports every property of a presets.xml.
pub fn import_xml(text: &str, origin: &str, base: &Preset, target: Option<&Target>) -> Result<Imported, PeerError> {
    let mut notes = Vec::new();
    let presets = parse_xml(text, origin)?
        .iter()
        .map(|vp| vp.to_preset(base, origin, target, &mut notes))
        .collect();
    Ok(Imported { presets, notes })
}

/// Imports a `.vp` file (named `name`: the file says no name).
pub fn import_vp(
    text: &str,
    origin: &str,
    name: &str,
    base: &Preset,
    target: Option<&Target>,
) -> Result<Imported, PeerError> {
    let mut notes = Vec::new();
    let vp = parse_vp(text, origin, name)?;
    Ok(Imported {
        presets: vec![vp.to_preset(base, origin, target, &mut notes)],
        notes,
    })
}
