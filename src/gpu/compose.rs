//! Shader composition: the WGSL in `shaders/` is specialised per feature set by a line-level
//! preprocessor (`// #if NAME`, `// #else`, `// #endif`, nestable), so a variant with a feature off
//! contains none of its code, and each variant is one cached pipeline.

use crate::render::params::*;
use std::collections::BTreeSet;

/// The ray marcher's WGSL source, as shipped.
pub const RAYMARCH_WGSL: &str = include_str!("../../shaders/raymarch.wgsl");
/// The texture-slicing renderer's entry points, appended to the ray marcher's shared functions.
pub const SLICES_WGSL: &str = include_str!("../../shaders/slices.wgsl");

/// The features a frame needs: the names tested by `// #if` in the shader.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Features(pub BTreeSet<&'static str>);

/// Why a frame cannot run on the GPU ray marcher (yet); never silently substituted.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{0}")]
pub struct Unsupported(pub String);

impl Features {
    /// The feature set of a frame.
    pub fn of(p: &RenderParams) -> Result<Features, Unsupported> {
        let mut f = BTreeSet::new();
        let no = |what: &str| {
            Err(Unsupported(format!(
                "the GPU ray marcher does not support {what} yet; use --renderer cpu"
            )))
        };
        match p.optics.model {
            OpticalModel::EmissionAbsorption => {
                f.insert("MODEL_INTEGRAL");
                f.insert("MODEL_EA");
            }
            OpticalModel::AbsorptionOnly => {
                f.insert("MODEL_INTEGRAL");
                f.insert("MODEL_ABSORPTION");
            }
            OpticalModel::EmissionOnly => {
                f.insert("MODEL_INTEGRAL");
                f.insert("MODEL_EMISSION");
            }
            OpticalModel::Mip => {
                f.insert("MODEL_PROJECTION");
                f.insert("MODEL_MIP");
            }
            OpticalModel::Minip => {
                f.insert("MODEL_PROJECTION");
                f.insert("MODEL_MINIP");
            }
            OpticalModel::Average => {
                f.insert("MODEL_PROJECTION");
                f.insert("MODEL_AVERAGE");
            }
            OpticalModel::Isosurface => {
                f.insert("MODEL_ISO");
            }
            OpticalModel::SingleScattering | OpticalModel::SingleScatteringShadows => {
                f.insert("MODEL_INTEGRAL");
                f.insert("MODEL_EA");
                f.insert("SCATTER");
                if p.optics.model == OpticalModel::SingleScatteringShadows {
                    f.insert("SHADOWS");
                }
            }
            OpticalModel::MultipleScattering => {
                // Delta tracking classifies post-interpolation values, whatever the order.
                f.insert("MODEL_PATH");
                f.insert("SCATTER");
            }
        }
        match p.optics.classification {
            Classification::PostClassified => {}
            Classification::PreSeparate => {
                f.insert("CLASS_PRE");
            }
            Classification::PreOpacityWeighted => {
                f.insert("CLASS_PRE");
                f.insert("CLASS_OW");
            }
            Classification::PreIntegrated => {
                f.insert("PREINT");
            }
        }
        if f.contains("MODEL_PATH") {
            for name in ["CLASS_PRE", "CLASS_OW", "PREINT"] {
                f.remove(name);
            }
        }
        let two_d = p.transfer.kind == TransferKind::TwoD || p.transfer.one_d.gradient_opacity.is_some();
        if two_d {
            if f.contains("PREINT") {
                return no(
                    "pre-integration with a 2D transfer function or gradient-opacity modulation (its table is 1D)",
                );
            }
            f.insert("TF2D");
            if p.transfer.kind == TransferKind::OneD {
                // α(v)·γ(|∇f|): two 1D tables instead of one 2D one.
                f.insert("TF_SEPARABLE");
            }
        }
        match p.quality.reconstruction {
            Reconstruction::Trilinear => {}
            Reconstruction::TricubicBSpline => {
                f.insert("TRICUBIC");
            }
            Reconstruction::CatmullRom => {
                f.insert("TRICUBIC");
                f.insert("CATMULL_ROM");
            }
        }
        if p.shading.lights.len() > 4 {
            return no("more than 4 lights");
        }
        let integral = f.contains("MODEL_INTEGRAL");
        if !integral {
            // The projections and the isosurface classify single values.
            f.remove("PREINT");
        }
        if integral {
            let il = &p.illustration;
            for (on, name) in [
                (il.boundary, "BOUNDARY"),
                (il.silhouette, "SILHOUETTE"),
                (il.oriented_fading, "FADING"),
                (il.boundary_color, "BCOLOR"),
                (il.distance_color, "DISTANCE"),
                (il.halos, "HALOS"),
                (il.tone, "TONE"),
            ] {
                if on {
                    f.insert(name);
                }
            }
            if p.shading.model == ShadingModel::BlinnPhong {
                f.insert("PHONG");
            }
            // Tone shading takes precedence over the gaseous layer, as in the reference.
            if p.shading.model == ShadingModel::BlinnGaseous && !il.tone {
                f.insert("GASEOUS");
            }
            // A pre-integrated segment's opacity is always for its length.
            if p.optics.opacity_correction || f.contains("PREINT") {
                f.insert("OPACITY_CORRECTION");
            }
            if p.optics.compositing == Compositing::BackToFront && f.contains("MODEL_EA") {
                f.insert("BTF");
            }
            if p.quality.early_termination > 0.0 && !f.contains("BTF") {
                f.insert("EARLY_TERMINATION");
            }
        }
        if f.contains("SCATTER") || f.contains("GASEOUS") {
            f.insert("PHASE");
        }
        if p.quality.jitter && !f.contains("MODEL_PATH") {
            f.insert("JITTER");
        }
        if p.needs_gradients() && (integral || f.contains("MODEL_ISO")) {
            f.insert("GRADIENTS");
        }
        // Where the lights shade or scatter, their count is a constant of the variant (the
        // shader's `light_count`): a loop to a count from the uniforms cost half of Blinn–Phong's
        // time on lavapipe. At most 4 (refused above).
        if ["PHONG", "TONE", "GASEOUS", "SCATTER", "MODEL_ISO"]
            .iter()
            .any(|n| f.contains(n))
        {
            if let Some(&name) =
                ["LIGHTS_1", "LIGHTS_2", "LIGHTS_3", "LIGHTS_4"].get(p.shading.lights.len().wrapping_sub(1))
            {
                f.insert(name);
            }
        }
        Ok(Features(f))
    }

    pub fn has(&self, name: &str) -> bool {
        self.0.contains(name)
    }

    /// This set with feature `name` switched on or off (for what the device decides, such as
    /// `HW_FILTER`, rather than the frame).
    pub fn with(mut self, name: &'static str, on: bool) -> Features {
        if on {
            self.0.insert(name);
        } else {
            self.0.remove(name);
        }
        self
    }
}

/// Keeps the lines of `src` whose `// #if` conditions hold for `enabled`.
pub fn preprocess(src: &str, enabled: &dyn Fn(&str) -> bool) -> Result<String, String> {
    let mut out = String::with_capacity(src.len());
    // Each open #if: (this branch active, parent active).
    let mut stack: Vec<(bool, bool)> = Vec::new();
    for (n, line) in src.lines().enumerate() {
        let t = line.trim();
        let active = stack.last().map(|s| s.0 && s.1).unwrap_or(true);
        if let Some(name) = t.strip_prefix("// #if ") {
            stack.push((enabled(name.trim()), active));
        } else if t == "// #else" {
            let top = stack.last_mut().ok_or(format!("line {}: #else without #if", n + 1))?;
            top.0 = !top.0;
        } else if t == "// #endif" {
            stack.pop().ok_or(format!("line {}: #endif without #if", n + 1))?;
        } else if active {
            out.push_str(line);
            out.push('\n');
        }
    }
    if !stack.is_empty() {
        return Err("unterminated #if".into());
    }
    Ok(out)
}

/// The WGSL of the ray marcher for a feature set.
pub fn raymarch_source(f: &Features) -> String {
    preprocess(RAYMARCH_WGSL, &|name| name == "RAYMARCH" || f.has(name))
        .expect("shaders/raymarch.wgsl has balanced #if blocks")
}

/// `src` with feature `name`'s code deleted: its `// #if name` blocks removed (their `#else`
/// branches kept) and every other directive left in place — the source of a build that never
/// had the feature.
pub fn strip_feature(src: &str, name: &str) -> String {
    let mut out = String::with_capacity(src.len());
    // Open #if blocks: (this block is the feature's, the current branch is kept).
    let mut stack: Vec<(bool, bool)> = Vec::new();
    for line in src.lines() {
        let t = line.trim();
        let kept = stack.iter().all(|&(ours, on)| !ours || on);
        if let Some(n) = t.strip_prefix("// #if ") {
            let ours = n.trim() == name;
            stack.push((ours, !ours));
            if ours {
                continue;
            }
        } else if t == "// #else" {
            if let Some(top) = stack.last_mut() {
                top.1 = !top.1;
                if top.0 {
                    continue;
                }
            }
        } else if t == "// #endif" && stack.pop().is_some_and(|(ours, _)| ours) {
            continue;
        }
        if kept {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// The ray marcher's WGSL for `f` from a source without feature `name` ([`strip_feature`]).
pub fn raymarch_source_without(f: &Features, name: &str) -> String {
    preprocess(&strip_feature(RAYMARCH_WGSL, name), &|n| n == "RAYMARCH" || f.has(n))
        .expect("shaders/raymarch.wgsl has balanced #if blocks")
}

/// The WGSL of the texture-slicing renderer for a feature set: the ray marcher's classification
/// and shading (without its compute entry point) followed by shaders/slices.wgsl.
pub fn slices_source(f: &Features) -> String {
    let enabled = |name: &str| name != "RAYMARCH" && f.has(name);
    let mut s = preprocess(RAYMARCH_WGSL, &enabled).expect("shaders/raymarch.wgsl has balanced #if blocks");
    s.push_str(&preprocess(SLICES_WGSL, &enabled).expect("shaders/slices.wgsl has balanced #if blocks"));
    s
}

/// The feature set of a frame for the slicing renderer: the ray marcher's, less what slices
/// cannot do (refused by name, never substituted).
pub fn slices_features(p: &RenderParams) -> Result<Features, Unsupported> {
    let f = Features::of(p)?;
    if !f.has("MODEL_INTEGRAL") {
        return Err(Unsupported(format!("the slicing renderer composites emission and absorption; it does not support the optical model {:?} (use --renderer gpu or cpu)", p.optics.model)));
    }
    if f.has("SCATTER") {
        return Err(Unsupported(format!("the slicing renderer does not scatter light; it does not support the optical model {:?} (use --renderer gpu or cpu)", p.optics.model)));
    }
    if f.has("PREINT") {
        return Err(Unsupported("the slicing renderer classifies each slice on its own; it does not support pre-integrated classification (use --renderer gpu or cpu)".into()));
    }
    if f.has("GASEOUS") {
        return Err(Unsupported(
            "the slicing renderer does not support Blinn's gaseous shading (use --renderer gpu or cpu)".into(),
        ));
    }
    Ok(f)
}

/// Every feature name the shader tests.
pub fn feature_names() -> Vec<String> {
    let mut v: Vec<String> = RAYMARCH_WGSL
        .lines()
        .chain(SLICES_WGSL.lines())
        .filter(|l| l.trim() != "// #if RAYMARCH")
        .filter_map(|l| l.trim().strip_prefix("// #if ").map(|s| s.trim().to_string()))
        .collect();
    v.sort();
    v.dedup();
    v
}

/// A switchable shader feature: its shader name, its label and what switches it on or off.
pub type Switch = (&'static str, &'static str, fn(&mut RenderParams, bool));

/// The switchable shader features.
pub fn switchable() -> Vec<Switch> {
    use crate::render::params::ShadingModel;
    vec![
        ("BOUNDARY", "boundary enhancement", |p, on| p.illustration.boundary = on),
        ("SILHOUETTE", "silhouettes", |p, on| p.illustration.silhouette = on),
        ("FADING", "oriented fading", |p, on| p.illustration.oriented_fading = on),
        ("BCOLOR", "boundary colour", |p, on| p.illustration.boundary_color = on),
        ("DISTANCE", "distance colour", |p, on| {
            p.illustration.distance_color = on
        }),
        ("HALOS", "halos", |p, on| p.illustration.halos = on),
        ("TONE", "tone shading", |p, on| p.illustration.tone = on),
        ("PHONG", "Blinn–Phong", |p, on| {
            p.shading.model = if on {
                ShadingModel::BlinnPhong
            } else {
                ShadingModel::None
            }
        }),
        ("JITTER", "jitter", |p, on| p.quality.jitter = on),
        ("EARLY_TERMINATION", "early termination", |p, on| {
            p.quality.early_termination = if on { 0.02 } else { 0.0 }
        }),
    ]
}
