//! The shader features a frame needs: a typed [`Feature`] for every name the WGSL tests with
//! `// #if NAME` (the variants are spelled as the shader spells them, so one search finds both),
//! the bindings the ones that add a resource declare, and the set of a frame's parameters
//! ([`Features::of`]), for the ray marcher and the slicer.

use crate::render::params::*;
use std::collections::BTreeSet;

/// A feature's binding, where its arm names one.
macro_rules! binding {
    () => {
        None
    };
    ($b:literal) => {
        Some($b)
    };
}

macro_rules! features {
    ($($(#[doc = $doc:expr])* $name:ident $(= $binding:literal)?),* $(,)?) => {
        /// A feature of the shaders: the code under `// #if NAME` in `shaders/`.
        #[allow(non_camel_case_types)]
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Feature {
            $($(#[doc = $doc])* $name,)*
        }

        impl Feature {
            /// Every feature, in the order of their names.
            pub const ALL: &'static [Feature] = &[$(Feature::$name,)*];

            /// The name the shader tests.
            pub fn name(self) -> &'static str {
                match self {
                    $(Feature::$name => stringify!($name),)*
                }
            }

            /// The binding the feature's resource takes in group 0, where it adds one.
            pub fn binding(self) -> Option<u32> {
                match self {
                    $(Feature::$name => binding!($($binding)?),)*
                }
            }
        }
    };
}

features! {
    /// Boundary colour (Rheingans & Ebert: saturation and value toward the boundary).
    BCOLOR,
    /// Boundary enhancement (opacity by gradient magnitude).
    BOUNDARY,
    /// The volume in a brick pool (`src/gpu/bricked.rs`): its page table.
    BRICKED = 15,
    /// The page table in a uniform buffer (with `BRICKED`).
    BRICKED_UNIFORM,
    /// Back-to-front compositing.
    BTF,
    /// Catmull–Rom reconstruction (with `TRICUBIC`).
    CATMULL_ROM,
    /// The crop box and clip planes (`RenderParams::clip`), where anything is cut away.
    CLIP,
    /// Wittenbrink's opacity-weighted interpolation (with `CLASS_PRE`).
    CLASS_OW,
    /// Pre-classified interpolation: the eight voxels classified, then interpolated.
    CLASS_PRE,
    /// Distance colour blending.
    DISTANCE,
    /// Early ray termination.
    EARLY_TERMINATION,
    /// Oriented fading.
    FADING,
    /// Blinn's gaseous layer as the shading model.
    GASEOUS,
    /// The gradient texture (shading, the terms that read |∇f|, 2D classification).
    GRADIENTS = 4,
    /// Feature halos: the halo field's texture.
    HALOS = 5,
    /// Reconstruction by the texture units' filter, where a probe found it exact: its sampler.
    HW_FILTER = 7,
    /// Per-pixel jitter of the first sample.
    JITTER,
    /// One light: where lights shade or scatter, their count is the pipeline constant
    /// `LIGHT_COUNT` ([`Features::light_count`]), not a block of the shader.
    LIGHTS_1,
    /// Two lights.
    LIGHTS_2,
    /// Three lights.
    LIGHTS_3,
    /// Four lights.
    LIGHTS_4,
    /// An even 1D classification table (every knot on a cell boundary).
    LUT_EVEN,
    /// The classification table in a uniform buffer.
    LUT_UNIFORM,
    /// Absorption only.
    MODEL_ABSORPTION,
    /// The average of the visible samples.
    MODEL_AVERAGE,
    /// Emission and absorption.
    MODEL_EA,
    /// Emission only.
    MODEL_EMISSION,
    /// The optical integral's family (absorption, emission, both, single scattering).
    MODEL_INTEGRAL,
    /// The first-hit isosurface.
    MODEL_ISO,
    /// Minimum intensity projection.
    MODEL_MINIP,
    /// Maximum intensity projection.
    MODEL_MIP,
    /// Multiple scattering by path tracing.
    MODEL_PATH,
    /// The projections' family (MIP, MinIP, average).
    MODEL_PROJECTION,
    /// Opacity correction for the step.
    OPACITY_CORRECTION,
    /// The values from the packed storage buffer instead of the texture.
    PACKED = 11,
    /// 16-bit packed values (with `PACKED`).
    PACKED16,
    /// 8-bit packed values (with `PACKED`).
    PACKED8,
    /// The phase function's table (scattering, the gaseous layer).
    PHASE = 9,
    /// Blinn–Phong shading.
    PHONG,
    /// Pre-integrated classification: its table.
    PREINT = 10,
    /// The ray marcher's compute entry point and its output buffer (not the slicer's).
    RAYMARCH = 3,
    /// Single or multiple scattering.
    SCATTER,
    /// Shadow rays toward the lights.
    SHADOWS,
    /// Silhouette enhancement.
    SILHOUETTE,
    /// Empty-space skipping: the bricks' occupancy bits.
    SKIP = 8,
    /// The occupancy bits in a uniform buffer (with `SKIP`).
    SKIP_UNIFORM,
    /// A 2D transfer function (or a 1D one with gradient-opacity modulation).
    TF2D,
    /// The gradient-opacity modulation's two 1D tables (with `TF2D`).
    TF_SEPARABLE,
    /// Tone shading.
    TONE,
    /// Tricubic reconstruction (B-spline, or Catmull–Rom with `CATMULL_ROM`).
    TRICUBIC,
}

impl Feature {
    /// The features that set a pipeline constant instead of naming a block of the shader.
    pub const PIPELINE_CONSTANTS: [Feature; 4] = [
        Feature::LIGHTS_1,
        Feature::LIGHTS_2,
        Feature::LIGHTS_3,
        Feature::LIGHTS_4,
    ];

    /// The feature a shader name stands for.
    pub fn from_name(name: &str) -> Option<Feature> {
        Feature::ALL.iter().copied().find(|f| f.name() == name)
    }

    /// The binding of a feature that adds a resource; asking it of one that does not is a bug.
    pub(crate) fn slot(self) -> u32 {
        self.binding()
            .unwrap_or_else(|| panic!("{} adds no binding", self.name()))
    }
}

/// The features a frame needs: the names tested by `// #if` in the shader.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Features(pub BTreeSet<Feature>);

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
                f.insert(Feature::MODEL_INTEGRAL);
                f.insert(Feature::MODEL_EA);
            }
            OpticalModel::AbsorptionOnly => {
                f.insert(Feature::MODEL_INTEGRAL);
                f.insert(Feature::MODEL_ABSORPTION);
            }
            OpticalModel::EmissionOnly => {
                f.insert(Feature::MODEL_INTEGRAL);
                f.insert(Feature::MODEL_EMISSION);
            }
            OpticalModel::Mip => {
                f.insert(Feature::MODEL_PROJECTION);
                f.insert(Feature::MODEL_MIP);
            }
            OpticalModel::Minip => {
                f.insert(Feature::MODEL_PROJECTION);
                f.insert(Feature::MODEL_MINIP);
            }
            OpticalModel::Average => {
                f.insert(Feature::MODEL_PROJECTION);
                f.insert(Feature::MODEL_AVERAGE);
            }
            OpticalModel::Isosurface => {
                f.insert(Feature::MODEL_ISO);
            }
            OpticalModel::SingleScattering | OpticalModel::SingleScatteringShadows => {
                f.insert(Feature::MODEL_INTEGRAL);
                f.insert(Feature::MODEL_EA);
                f.insert(Feature::SCATTER);
                if p.optics.model == OpticalModel::SingleScatteringShadows {
                    f.insert(Feature::SHADOWS);
                }
            }
            OpticalModel::MultipleScattering => {
                // Delta tracking classifies post-interpolation values, whatever the order.
                f.insert(Feature::MODEL_PATH);
                f.insert(Feature::SCATTER);
            }
        }
        if p.clip.is_active() {
            f.insert(Feature::CLIP);
        }
        match p.optics.classification {
            Classification::PostClassified => {}
            Classification::PreSeparate => {
                f.insert(Feature::CLASS_PRE);
            }
            Classification::PreOpacityWeighted => {
                f.insert(Feature::CLASS_PRE);
                f.insert(Feature::CLASS_OW);
            }
            Classification::PreIntegrated => {
                f.insert(Feature::PREINT);
            }
        }
        if f.contains(&Feature::MODEL_PATH) {
            for name in [Feature::CLASS_PRE, Feature::CLASS_OW, Feature::PREINT] {
                f.remove(&name);
            }
        }
        let two_d = p.transfer.kind == TransferKind::TwoD || p.transfer.one_d.gradient_opacity.is_some();
        if two_d {
            if f.contains(&Feature::PREINT) {
                return no(
                    "pre-integration with a 2D transfer function or gradient-opacity modulation (its table is 1D)",
                );
            }
            f.insert(Feature::TF2D);
            if p.transfer.kind == TransferKind::OneD {
                // α(v)·γ(|∇f|): two 1D tables instead of one 2D one.
                f.insert(Feature::TF_SEPARABLE);
            }
        }
        match p.quality.reconstruction {
            Reconstruction::Trilinear => {}
            Reconstruction::TricubicBSpline => {
                f.insert(Feature::TRICUBIC);
            }
            Reconstruction::CatmullRom => {
                f.insert(Feature::TRICUBIC);
                f.insert(Feature::CATMULL_ROM);
            }
        }
        if p.shading.lights.len() > 4 {
            return no("more than 4 lights");
        }
        let integral = f.contains(&Feature::MODEL_INTEGRAL);
        if !integral {
            // The projections and the isosurface classify single values.
            f.remove(&Feature::PREINT);
        }
        if integral {
            let il = &p.illustration;
            for (on, name) in [
                (il.boundary, Feature::BOUNDARY),
                (il.silhouette, Feature::SILHOUETTE),
                (il.oriented_fading, Feature::FADING),
                (il.boundary_color, Feature::BCOLOR),
                (il.distance_color, Feature::DISTANCE),
                (il.halos, Feature::HALOS),
                (il.tone, Feature::TONE),
            ] {
                if on {
                    f.insert(name);
                }
            }
            if p.shading.model == ShadingModel::BlinnPhong {
                f.insert(Feature::PHONG);
            }
            // Tone shading takes precedence over the gaseous layer, as in the reference.
            if p.shading.model == ShadingModel::BlinnGaseous && !il.tone {
                f.insert(Feature::GASEOUS);
            }
            // A pre-integrated segment's opacity is always for its length.
            if p.optics.opacity_correction || f.contains(&Feature::PREINT) {
                f.insert(Feature::OPACITY_CORRECTION);
            }
            if p.optics.compositing == Compositing::BackToFront && f.contains(&Feature::MODEL_EA) {
                f.insert(Feature::BTF);
            }
            if p.quality.early_termination > 0.0 && !f.contains(&Feature::BTF) {
                f.insert(Feature::EARLY_TERMINATION);
            }
        }
        if f.contains(&Feature::SCATTER) || f.contains(&Feature::GASEOUS) {
            f.insert(Feature::PHASE);
        }
        if p.quality.jitter && !f.contains(&Feature::MODEL_PATH) {
            f.insert(Feature::JITTER);
        }
        if p.needs_gradients() && (integral || f.contains(&Feature::MODEL_ISO)) {
            f.insert(Feature::GRADIENTS);
        }
        // Where the lights shade or scatter, their count is a constant of the variant (the
        // shader's `light_count`): a loop to a count from the uniforms cost half of Blinn–Phong's
        // time on lavapipe. At most 4 (refused above).
        if [
            Feature::PHONG,
            Feature::TONE,
            Feature::GASEOUS,
            Feature::SCATTER,
            Feature::MODEL_ISO,
        ]
        .iter()
        .any(|n| f.contains(n))
        {
            if let Some(&name) = [
                Feature::LIGHTS_1,
                Feature::LIGHTS_2,
                Feature::LIGHTS_3,
                Feature::LIGHTS_4,
            ]
            .get(p.shading.lights.len().wrapping_sub(1))
            {
                f.insert(name);
            }
        }
        Ok(Features(f))
    }

    pub fn has(&self, feature: Feature) -> bool {
        self.0.contains(&feature)
    }

    /// This set with `feature` switched on or off (for what the device decides, such as
    /// `HW_FILTER`, rather than the frame).
    pub fn with(mut self, feature: Feature, on: bool) -> Features {
        if on {
            self.0.insert(feature);
        } else {
            self.0.remove(&feature);
        }
        self
    }

    /// The number of lights the pipeline's `LIGHT_COUNT` is set to: k for `LIGHTS_k`, else 0.
    pub fn light_count(&self) -> u32 {
        Feature::PIPELINE_CONSTANTS
            .iter()
            .position(|f| self.has(*f))
            .map_or(0, |i| i as u32 + 1)
    }

    /// The pipeline-overridable constants of a pipeline of this set, as wgpu takes them.
    pub fn pipeline_constants(&self) -> [(&'static str, f64); 1] {
        [("LIGHT_COUNT", self.light_count() as f64)]
    }

    /// The names of the features on, in order, as the shader spells them.
    pub fn names(&self) -> Vec<&'static str> {
        self.0.iter().map(|f| f.name()).collect()
    }
}

/// The feature set of a frame for the slicing renderer: the ray marcher's, less what slices
/// cannot do (refused by name, never substituted).
pub fn slices_features(p: &RenderParams) -> Result<Features, Unsupported> {
    let f = Features::of(p)?;
    if f.has(Feature::MODEL_PATH) {
        return Err(Unsupported("the slicing renderer does not support multiple scattering: a path turns in every direction at every event, which slices swept along one axis cannot follow (use --renderer gpu or cpu)".into()));
    }
    if f.has(Feature::SHADOWS) && p.shading.lights.len() > 1 {
        return Err(Unsupported(format!("the slicing renderer shadows one light by half-angle slicing; this preset has {} lights (use --renderer gpu or cpu, or one light)", p.shading.lights.len())));
    }
    Ok(f)
}

/// A switchable shader feature, its label and what switches it on or off.
pub type Switch = (Feature, &'static str, fn(&mut RenderParams, bool));

/// The switchable shader features.
pub fn switchable() -> Vec<Switch> {
    use crate::render::params::ShadingModel;
    vec![
        (Feature::BOUNDARY, "boundary enhancement", |p, on| {
            p.illustration.boundary = on
        }),
        (Feature::SILHOUETTE, "silhouettes", |p, on| {
            p.illustration.silhouette = on
        }),
        (Feature::FADING, "oriented fading", |p, on| {
            p.illustration.oriented_fading = on
        }),
        (Feature::BCOLOR, "boundary colour", |p, on| {
            p.illustration.boundary_color = on
        }),
        (Feature::DISTANCE, "distance colour", |p, on| {
            p.illustration.distance_color = on
        }),
        (Feature::HALOS, "halos", |p, on| p.illustration.halos = on),
        (Feature::TONE, "tone shading", |p, on| p.illustration.tone = on),
        (Feature::PHONG, "Blinn–Phong", |p, on| {
            p.shading.model = if on {
                ShadingModel::BlinnPhong
            } else {
                ShadingModel::None
            }
        }),
        (Feature::JITTER, "jitter", |p, on| p.quality.jitter = on),
        (Feature::EARLY_TERMINATION, "early termination", |p, on| {
            p.quality.early_termination = if on { 0.02 } else { 0.0 }
        }),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::compose::{RAYMARCH_WGSL, SLICES_WGSL};
    use std::collections::BTreeMap;

    /// Every `// #if NAME` of the shaders, and for each `@binding(N)` the names of the blocks it
    /// is declared in, innermost last.
    fn scan() -> (BTreeSet<String>, BTreeMap<u32, Vec<Vec<String>>>) {
        let (mut names, mut bindings) = (BTreeSet::new(), BTreeMap::<u32, Vec<Vec<String>>>::new());
        for src in [RAYMARCH_WGSL.as_str(), SLICES_WGSL] {
            let mut open: Vec<String> = Vec::new();
            for line in src.lines() {
                let t = line.trim();
                if let Some(n) = t.strip_prefix("// #if ") {
                    names.insert(n.trim().to_string());
                    open.push(n.trim().to_string());
                } else if t == "// #endif" {
                    open.pop();
                } else if let Some(rest) = t.strip_prefix("@group(0) @binding(") {
                    let n: u32 = rest.split(')').next().unwrap().parse().unwrap();
                    bindings.entry(n).or_default().push(open.clone());
                }
            }
        }
        (names, bindings)
    }

    #[test]
    fn every_name_the_shaders_test_is_a_feature_and_every_feature_is_tested() {
        let (names, _) = scan();
        assert!(!names.is_empty());
        for n in &names {
            assert!(
                Feature::from_name(n).is_some(),
                "the shaders test {n}, which is no Feature"
            );
        }
        for f in Feature::ALL {
            let constant = Feature::PIPELINE_CONSTANTS.contains(f);
            assert_eq!(names.contains(f.name()), !constant, "{}: tested by a shader", f.name());
            assert_eq!(Feature::from_name(f.name()), Some(*f));
        }
        assert!(RAYMARCH_WGSL.contains("override LIGHT_COUNT: u32"));
    }

    #[test]
    fn the_light_count_is_the_lights_feature_of_the_set() {
        let mut p = RenderParams::default();
        p.shading.model = ShadingModel::BlinnPhong;
        for n in 1..=4 {
            p.shading.lights = vec![p.shading.lights[0].clone(); n];
            assert_eq!(Features::of(&p).unwrap().light_count(), n as u32);
        }
        // Lights that neither shade nor scatter are no constant of the pipeline.
        p.shading.model = ShadingModel::None;
        assert_eq!(Features::of(&p).unwrap().light_count(), 0);
    }

    #[test]
    fn each_features_binding_is_declared_inside_its_block_and_only_there() {
        let (_, bindings) = scan();
        // The innermost enclosing feature that owns a binding owns this one; none owns the
        // bindings every variant declares.
        for (n, places) in &bindings {
            for open in places {
                let owner = open
                    .iter()
                    .rev()
                    .filter_map(|name| Feature::from_name(name))
                    .find(|f| f.binding().is_some());
                match owner {
                    Some(f) => assert_eq!(f.binding(), Some(*n), "@binding({n}) is inside {}", f.name()),
                    None => assert!(
                        Feature::ALL.iter().all(|f| f.binding() != Some(*n)),
                        "@binding({n}) is declared outside its feature's block"
                    ),
                }
            }
        }
        for f in Feature::ALL.iter().filter(|f| f.binding().is_some()) {
            assert!(
                bindings.contains_key(&f.slot()),
                "{} claims a binding no shader declares",
                f.name()
            );
        }
    }
}
