//! `RenderParams`: the one plain description of a frame that every renderer, the GUI and the CLI
//! share, and the body of a preset. Every field has a default (`#[serde(default)]`), so older
//! presets keep loading; every illustration coefficient's default is its identity.
//!
//! World frame: the volume's box, centred on the origin and scaled so that its largest side spans
//! [-1, 1] (a phantom on [-1, 1]³ keeps its own coordinates). Distances in world units refer to
//! this frame, so presets carry over between volumes of any size.

use crate::optics::phase::Phase;
use crate::transfer::{DataRange, TransferFunction1D, TransferFunction2D};
use crate::volume::gradient::GradientMethod;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct RenderParams {
    pub camera: Camera,
    pub transfer: Transfer,
    pub optics: Optics,
    pub shading: Shading,
    pub illustration: Illustration,
    pub quality: Quality,
    /// Background colour (linear RGB); the image is composited over it last.
    pub background: [f64; 3],
    /// Leave the background transparent (alpha = accumulated opacity) in exported images.
    pub transparent_background: bool,
    /// What of the volume is drawn: a crop box and clip planes.
    pub clip: Clip,
}

/// Most clip planes a frame keeps.
pub const MAX_CLIP_PLANES: usize = 6;

/// The part of the volume a frame draws: the crop box intersected with the clip planes'
/// half-spaces. Outside it the volume is empty for every ray, shadow ray and path, as if it had
/// been cut away; inside, values, gradients and the illustration terms are the uncut volume's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Clip {
    /// The box kept, per axis x, y, z: [lo, hi] in the volume's normalised coordinates (0 at its
    /// first voxel, 1 at its last).
    pub crop: [[f64; 2]; 3],
    /// Half-spaces kept, at most [`MAX_CLIP_PLANES`]: the points x with normal·x ≥ offset (world
    /// units), the side the normal points to.
    pub planes: Vec<ClipPlane>,
}

/// A clip plane: it keeps the points x with normal·x ≥ offset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct ClipPlane {
    /// The side kept (world frame; normalised where used, never zero).
    pub normal: [f64; 3],
    /// Signed distance of the plane from the origin along the normal (world units).
    pub offset: f64,
}

impl Default for ClipPlane {
    fn default() -> Self {
        ClipPlane {
            normal: [1.0, 0.0, 0.0],
            offset: 0.0,
        }
    }
}

impl Default for Clip {
    fn default() -> Self {
        Clip {
            crop: [[0.0, 1.0]; 3],
            planes: Vec::new(),
        }
    }
}

impl Clip {
    /// Whether anything is cut away (else the renderers do nothing of it).
    pub fn is_active(&self) -> bool {
        self.crop != [[0.0, 1.0]; 3] || !self.planes.is_empty()
    }
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            camera: Camera::default(),
            transfer: Transfer::default(),
            optics: Optics::default(),
            shading: Shading::default(),
            illustration: Illustration::default(),
            quality: Quality::default(),
            background: [0.0, 0.0, 0.0],
            transparent_background: false,
            clip: Clip::default(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Projection {
    Perspective,
    Orthographic,
}

/// An orbit camera around `target`, view-up +z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Camera {
    /// Degrees about +z from +x toward +y: the eye is at
    /// `target + distance · (cos e cos a, cos e sin a, sin e)`.
    pub azimuth_deg: f64,
    /// Degrees above the xy plane.
    pub elevation_deg: f64,
    /// Eye distance from the target (world units).
    pub distance: f64,
    pub target: [f64; 3],
    pub projection: Projection,
    /// Vertical field of view for perspective (degrees).
    pub fov_y_deg: f64,
    /// Height of the view for orthographic projection (world units).
    pub ortho_height: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            azimuth_deg: 35.0,
            elevation_deg: 25.0,
            distance: 5.0,
            target: [0.0; 3],
            projection: Projection::Perspective,
            fov_y_deg: 30.0,
            ortho_height: 2.4,
        }
    }
}

/// Which transfer function classifies samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum TransferKind {
    /// 1D over value (optionally modulated by gradient magnitude).
    OneD,
    /// 2D over (value, |∇f|) widgets.
    TwoD,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Transfer {
    pub kind: TransferKind,
    pub one_d: TransferFunction1D,
    pub two_d: TransferFunction2D,
    /// The value range the functions were designed on (the volume's, when the preset was
    /// saved); `None` in presets older than the field, whose range is taken from their points.
    /// Opening a volume of another range rescales the functions onto it, except where both
    /// carry the same calibrated unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_range: Option<DataRange>,
    /// The colour a ParaView colour map gives NaN samples (display RGB), kept so that exporting
    /// the preset gives it back; volstudio's renderers show NaN samples as empty space.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nan_color: Option<[f64; 3]>,
}

impl Default for Transfer {
    fn default() -> Self {
        Transfer {
            kind: TransferKind::OneD,
            one_d: TransferFunction1D::default(),
            two_d: TransferFunction2D::default(),
            data_range: None,
            nan_color: None,
        }
    }
}

/// The optical model (Max 1995) or a projection mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum OpticalModel {
    /// I = I0 · T: the background seen through an absorbing medium.
    AbsorptionOnly,
    /// I = I0 + ∫ g ds: glow without attenuation (may exceed 1).
    EmissionOnly,
    /// I = I0 T + ∫ g T ds, the standard DVR model.
    EmissionAbsorption,
    /// External light scattered once toward the eye, lit without shadows (i = i0).
    SingleScattering,
    /// Single scattering with shadows: the light ray is marched through the volume.
    SingleScatteringShadows,
    /// Full transport by progressive Monte Carlo path tracing (delta tracking).
    MultipleScattering,
    /// Maximum intensity projection.
    Mip,
    /// Minimum intensity projection.
    Minip,
    /// Average intensity along the ray.
    Average,
    /// The first crossing of `optics.isovalue`, shaded as a surface.
    Isosurface,
}

/// How samples are classified and interpolated (SPEC §1, §2, §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Classification {
    /// Interpolate the value, then classify it.
    PostClassified,
    /// Levoy 1988: classify at voxels, interpolate colour and opacity separately (for reproduction:
    /// colour bleeds from transparent voxels).
    PreSeparate,
    /// Wittenbrink et al. 1998: classify at voxels, interpolate α and αC.
    PreOpacityWeighted,
    /// Engel et al. 2001 segment integrals from an exact (Lum-style incremental) table.
    PreIntegrated,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Compositing {
    FrontToBack,
    BackToFront,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Optics {
    pub model: OpticalModel,
    pub classification: Classification,
    pub compositing: Compositing,
    /// Apply α' = 1 − (1 − α)^(ds/ds0) (SPEC §3); off uses the transfer function's α per sample.
    pub opacity_correction: bool,
    /// Phase function for the scattering models.
    pub phase: Phase,
    /// Single-scattering albedo in [0, 1].
    pub albedo: f64,
    /// Isovalue of the isosurface model, in data units.
    pub isovalue: f64,
    /// Samples per pixel for multiple scattering (progressive renders add to these).
    pub samples_per_pixel: u32,
    /// Maximum scattering events per path.
    pub max_bounces: u32,
}

impl Default for Optics {
    fn default() -> Self {
        Optics {
            model: OpticalModel::EmissionAbsorption,
            classification: Classification::PostClassified,
            compositing: Compositing::FrontToBack,
            opacity_correction: true,
            phase: Phase::Isotropic,
            albedo: 1.0,
            isovalue: 0.5,
            samples_per_pixel: 16,
            max_bounces: 8,
        }
    }
}

/// A directional light.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Light {
    /// Attached to the camera (a headlight): `direction` is in view space (x right, y up, z back
    /// toward the eye); otherwise in world space. Points toward the light.
    pub headlight: bool,
    pub direction: [f64; 3],
    pub color: [f64; 3],
    pub intensity: f64,
}

impl Default for Light {
    fn default() -> Self {
        Light {
            headlight: true,
            direction: [0.0, 0.0, 1.0],
            color: [1.0; 3],
            intensity: 1.0,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ShadingModel {
    /// The classified colour, unlit.
    None,
    /// Blinn–Phong with the normalised gradient as normal (two-sided).
    BlinnPhong,
    /// Blinn 1982's thin-layer brightness for each sample (SPEC §5).
    BlinnGaseous,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Shading {
    pub model: ShadingModel,
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub specular_power: f64,
    pub lights: Vec<Light>,
}

impl Default for Shading {
    fn default() -> Self {
        Shading {
            model: ShadingModel::None,
            ambient: 0.2,
            diffuse: 0.7,
            specular: 0.2,
            specular_power: 10.0,
            lights: vec![Light::default()],
        }
    }
}

/// The volume-illustration terms of Rheingans & Ebert (SPEC §6). Each technique has an on/off
/// switch; a technique that is off costs nothing. Defaults are the identities.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Illustration {
    /// Boundary enhancement: o_g = o_v (k_gc + k_gs |∇f|^k_ge).
    pub boundary: bool,
    pub k_gc: f64,
    pub k_gs: f64,
    pub k_ge: f64,
    /// Silhouette enhancement: o_s = o_v (k_sc + k_ss (1 − |∇f_n·V|)^k_se).
    pub silhouette: bool,
    pub k_sc: f64,
    pub k_ss: f64,
    pub k_se: f64,
    /// Oriented fading: o = o_v (1 − |∇f_n·V|)^k_oe.
    pub oriented_fading: bool,
    pub k_oe: f64,
    /// Boundary saturation/value change in HSV: S += k_bs |∇f|^k_be, V += k_bv |∇f|^k_be.
    pub boundary_color: bool,
    pub k_bs: f64,
    pub k_bv: f64,
    pub k_be: f64,
    /// Distance colour blending: c = (1 − k_ds d^k_de) c_v + k_ds d^k_de c_b.
    pub distance_color: bool,
    pub k_ds: f64,
    pub k_de: f64,
    pub c_b: [f64; 3],
    /// Feature halos (SPEC §6.1): neighbour window radius in voxels, exponents, strength, colour.
    pub halos: bool,
    pub k_hpe: f64,
    pub k_hse: f64,
    pub halo_strength: f64,
    pub halo_color: [f64; 3],
    pub halo_radius_voxels: u32,
    /// Tone shading: c = k_ta c_v + Σ (I_t + k_td I_o), warm (k_ty, k_ty, 0), cool (0, 0, k_tb).
    pub tone: bool,
    pub k_ta: f64,
    pub k_td: f64,
    pub k_ty: f64,
    pub k_tb: f64,
    /// |∇f| normaliser in data units per world unit; the volume's largest |∇f| if `None`.
    pub gradient_normaliser: Option<f64>,
}

impl Default for Illustration {
    fn default() -> Self {
        Illustration {
            boundary: false,
            k_gc: 1.0,
            k_gs: 0.0,
            k_ge: 1.0,
            silhouette: false,
            k_sc: 1.0,
            k_ss: 0.0,
            k_se: 1.0,
            oriented_fading: false,
            k_oe: 1.0,
            boundary_color: false,
            k_bs: 0.0,
            k_bv: 0.0,
            k_be: 1.0,
            distance_color: false,
            k_ds: 0.0,
            k_de: 1.0,
            c_b: [0.0, 0.0, 0.0],
            halos: false,
            k_hpe: 1.0,
            k_hse: 2.0,
            halo_strength: 1.0,
            halo_color: [0.0, 0.0, 0.0],
            halo_radius_voxels: 2,
            tone: false,
            k_ta: 1.0,
            k_td: 0.6,
            k_ty: 0.3,
            k_tb: 0.3,
            gradient_normaliser: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Reconstruction {
    Trilinear,
    /// Tricubic B-spline (approximating, C2).
    TricubicBSpline,
    /// Tricubic Catmull–Rom (interpolating, C1; overshoot clamped to the data range).
    CatmullRom,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct Quality {
    /// Ray step in voxels (of the smallest spacing).
    pub step_voxels: f64,
    /// Stop a ray when its transmittance falls to this (0 = never).
    pub early_termination: f64,
    /// Jitter each ray's first sample by a per-pixel random fraction of a step.
    pub jitter: bool,
    pub gradient: GradientMethod,
    pub reconstruction: Reconstruction,
    /// Pre-integration table resolution per axis.
    pub preintegration_size: usize,
    /// 1D lookup-table resolution used by the GPU (the CPU reference evaluates exactly).
    pub lut_size: usize,
    /// The named level these knobs were last set to, if any (informational: the knobs above are
    /// what renders; the studio shows "custom" once they differ from the level's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub level: Option<QualityLevel>,
}

/// Named quality levels, each a point of the speed/accuracy front measured by `volstudio trade`
/// on the shipped presets (docs/accuracy.md, "Quality levels"): the cheapest setting that reached the
/// level's PSNR against the converged reference on every measured scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum QualityLevel {
    /// ≥ 30 dB: post-classified, step 1 voxel.
    Preview,
    /// ≥ 40 dB: post-classified, step 1/4 voxel.
    Balanced,
    /// ≥ 48 dB: post-classified, step 1/8 voxel.
    High,
    /// The converged reference: pre-integrated, step 1/16 voxel, no jitter or early termination.
    Reference,
}

impl QualityLevel {
    pub const ALL: [QualityLevel; 4] = [
        QualityLevel::Preview,
        QualityLevel::Balanced,
        QualityLevel::High,
        QualityLevel::Reference,
    ];

    /// The level's name as presets spell it.
    pub fn name(self) -> &'static str {
        match self {
            QualityLevel::Preview => "preview",
            QualityLevel::Balanced => "balanced",
            QualityLevel::High => "high",
            QualityLevel::Reference => "reference",
        }
    }

    /// The PSNR (dB) against the converged reference the level was chosen to reach.
    pub fn target_psnr(self) -> Option<f64> {
        match self {
            QualityLevel::Preview => Some(30.0),
            QualityLevel::Balanced => Some(40.0),
            QualityLevel::High => Some(48.0),
            QualityLevel::Reference => None,
        }
    }

    /// Sets the level's knobs: step, classification, jitter, early termination and
    /// reconstruction. Pre-classified scenes keep their classification (it is part of the
    /// look, not of the quality); only the step changes for them.
    pub fn apply(self, p: &mut RenderParams) {
        let pre = matches!(
            p.optics.classification,
            Classification::PreSeparate | Classification::PreOpacityWeighted
        );
        if self == QualityLevel::Reference {
            let level = Some(self);
            *p = p.converged();
            p.quality.level = level;
            return;
        }
        p.quality.step_voxels = match self {
            QualityLevel::Preview => 1.0,
            QualityLevel::Balanced => 0.25,
            _ => 0.125,
        };
        if !pre {
            p.optics.classification = Classification::PostClassified;
        }
        p.quality.jitter = false;
        p.quality.early_termination = 0.0;
        p.quality.reconstruction = Reconstruction::Trilinear;
        p.quality.level = Some(self);
    }

    /// Whether `p`'s knobs are this level's.
    pub fn matches(self, p: &RenderParams) -> bool {
        let mut q = p.clone();
        self.apply(&mut q);
        q.quality.level = p.quality.level;
        q.quality == p.quality && q.optics.classification == p.optics.classification
    }
}

impl Default for Quality {
    fn default() -> Self {
        Quality {
            step_voxels: 0.5,
            early_termination: 0.0,
            jitter: false,
            gradient: GradientMethod::CentralDifference,
            reconstruction: Reconstruction::Trilinear,
            preintegration_size: 256,
            lut_size: 1024,
            level: None,
        }
    }
}

impl RenderParams {
    /// The converged reference of this frame for error measurement: a step of 1/16 voxel, segments
    /// integrated exactly between transfer-function knots (pre-integration), trilinear
    /// reconstruction, no jitter and no early termination; everything else unchanged.
    pub fn converged(&self) -> RenderParams {
        let mut p = self.clone();
        p.quality.step_voxels = 1.0 / 16.0;
        p.quality.jitter = false;
        p.quality.early_termination = 0.0;
        p.quality.reconstruction = Reconstruction::Trilinear;
        if matches!(p.optics.classification, Classification::PostClassified) {
            p.optics.classification = Classification::PreIntegrated;
        }
        p
    }

    /// Whether any enabled term needs gradients (shading, illustration, gradient opacity, a 2D
    /// transfer function, the isosurface normal); gradients are computed only then.
    pub fn needs_gradients(&self) -> bool {
        let il = &self.illustration;
        self.shading.model != ShadingModel::None
            || il.boundary
            || il.silhouette
            || il.oriented_fading
            || il.boundary_color
            || il.halos
            || il.tone
            || self.transfer.kind == TransferKind::TwoD
            || self.transfer.one_d.gradient_opacity.is_some()
            || self.optics.model == OpticalModel::Isosurface
    }
}
