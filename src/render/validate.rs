//! Validation of [`RenderParams`]: every value against its allowed range, with the offending
//! field's dotted path (as in a preset file) in a typed error.

use crate::render::params::*;

/// A value outside its allowed range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("field `{field}`: {message}")]
pub struct InvalidParam {
    /// The dotted path of the field, as in a preset file (`transfer.one_d.opacity.2.value`).
    pub field: String,
    /// What was expected and what was found.
    pub message: String,
}

impl RenderParams {
    /// Checks every value against its allowed range.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        check(self).map_err(|(field, message)| InvalidParam { field, message })
    }
}

/// The checks, each returning the offending field's dotted path and what was wrong.
fn check(p: &RenderParams) -> Result<(), (String, String)> {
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
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let [lo, hi] = p.clip.crop[k];
        range(&format!("clip.crop.{k}.0"), lo, 0.0, 1.0)?;
        range(&format!("clip.crop.{k}.1"), hi, 0.0, 1.0)?;
        if lo > hi {
            return Err((
                format!("clip.crop.{k}"),
                format!("the {axis} range must have its lower end first, found [{lo}, {hi}]"),
            ));
        }
    }
    if p.clip.planes.len() > MAX_CLIP_PLANES {
        return Err((
            "clip.planes".into(),
            format!("at most {MAX_CLIP_PLANES} clip planes, found {}", p.clip.planes.len()),
        ));
    }
    for (i, q) in p.clip.planes.iter().enumerate() {
        for k in 0..3 {
            range(&format!("clip.planes.{i}.normal.{k}"), q.normal[k], -1e6, 1e6)?;
        }
        if q.normal.iter().map(|x| x * x).sum::<f64>() < 1e-24 {
            return Err((
                format!("clip.planes.{i}.normal"),
                "must not be zero (it says which side of the plane is kept)".into(),
            ));
        }
        range(&format!("clip.planes.{i}.offset"), q.offset, -1e6, 1e6)?;
    }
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
        range(&format!("transfer.one_d.color.{i}.midpoint"), q.midpoint, 0.0, 1.0)?;
        range(&format!("transfer.one_d.color.{i}.sharpness"), q.sharpness, 0.0, 1.0)?;
    }
    for (i, q) in t1.opacity.iter().enumerate() {
        finite(&format!("transfer.one_d.opacity.{i}.value"), q.value)?;
        range(&format!("transfer.one_d.opacity.{i}.opacity"), q.opacity, 0.0, 1.0)?;
        range(&format!("transfer.one_d.opacity.{i}.midpoint"), q.midpoint, 0.0, 1.0)?;
        range(&format!("transfer.one_d.opacity.{i}.sharpness"), q.sharpness, 0.0, 1.0)?;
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
            range(
                &format!("transfer.one_d.gradient_opacity.{i}.midpoint"),
                q.midpoint,
                0.0,
                1.0,
            )?;
            range(
                &format!("transfer.one_d.gradient_opacity.{i}.sharpness"),
                q.sharpness,
                0.0,
                1.0,
            )?;
        }
    }
    if let Some(r) = &p.transfer.data_range {
        finite("transfer.data_range.lo", r.lo)?;
        finite("transfer.data_range.hi", r.hi)?;
        if !(r.hi > r.lo) {
            return Err((
                "transfer.data_range.hi".into(),
                format!("must be greater than lo ({}), found {}", r.lo, r.hi),
            ));
        }
        if r.unit.as_ref().is_some_and(|u| u.is_empty() || u.len() > 32) {
            return Err((
                "transfer.data_range.unit".into(),
                "must be 1 to 32 characters (e.g. \"HU\"), or absent".into(),
            ));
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

/// Every illustration coefficient with its preset path and valid range (the validation's table;
/// the studio's sliders and the stress cases use it too).
pub fn illustration_ranges(il: &mut Illustration) -> [(&'static str, &mut f64, f64, f64); 19] {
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
