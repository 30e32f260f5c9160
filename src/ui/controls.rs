//! The left panel's controls: renderer and quality level, the optical model, classification and
//! compositing, gradient-opacity modulation, shading and lights, and every illustration
//! coefficient with its symbol, meaning and formula.

use super::StudioApp;
use crate::render::params::*;
use eframe::egui;

/// A slider for one coefficient: symbol and meaning in the label, the formula in the tooltip.
fn coef_ui(
    ui: &mut egui::Ui,
    symbol: &str,
    meaning: &str,
    formula: &str,
    v: &mut f64,
    range: std::ops::RangeInclusive<f64>,
) {
    ui.add(egui::Slider::new(v, range).text(format!("{symbol} · {meaning}")))
        .on_hover_text(formula);
}

/// A labelled colour button for a linear-RGB preset colour.
fn color_ui(ui: &mut egui::Ui, label: &str, color: &mut [f64; 3]) {
    ui.horizontal(|ui| {
        ui.label(label);
        let mut c = color.map(|x| x as f32);
        if ui.color_edit_button_rgb(&mut c).changed() {
            *color = c.map(|x| x as f64);
        }
    });
}

/// The phase function and its parameter (tabulated and mixture phases are edited in the preset).
fn phase_ui(ui: &mut egui::Ui, ph: &mut crate::optics::phase::Phase) {
    use crate::optics::phase::{Phase, MAX_HG_G};
    let name = match ph {
        Phase::Isotropic => "isotropic",
        Phase::Linear { .. } => "linear 1 + x·cos θ",
        Phase::LambertSphere => "Lambert sphere",
        Phase::Rayleigh => "Rayleigh",
        Phase::HenyeyGreenstein { .. } => "Henyey–Greenstein",
        Phase::Tabulated { .. } => "tabulated",
        Phase::Mixture { .. } => "mixture",
    };
    egui::ComboBox::from_label("phase function")
        .selected_text(name)
        .show_ui(ui, |ui| {
            for (label, v) in [
                ("isotropic", Phase::Isotropic),
                ("linear 1 + x·cos θ", Phase::Linear { x1: 0.5 }),
                ("Lambert sphere", Phase::LambertSphere),
                ("Rayleigh", Phase::Rayleigh),
                ("Henyey–Greenstein", Phase::HenyeyGreenstein { g: 0.5 }),
            ] {
                if ui.selectable_label(name == label, label).clicked() && name != label {
                    *ph = v;
                }
            }
        });
    match ph {
        Phase::HenyeyGreenstein { g } => {
            ui.add(egui::Slider::new(g, -MAX_HG_G..=MAX_HG_G).text("g · anisotropy"))
                .on_hover_text("p(θ) = (1 − g²) / (4π (1 + g² − 2g cos θ)^{3/2}); g > 0 scatters forward");
        }
        Phase::Linear { x1 } => {
            ui.add(egui::Slider::new(x1, -1.0..=1.0).text("x · linear coefficient"))
                .on_hover_text("p(θ) = (1 + x cos θ) / 4π");
        }
        _ => {}
    }
}

fn enum_ui<T: PartialEq + Copy + std::fmt::Debug>(ui: &mut egui::Ui, label: &str, v: &mut T, options: &[T]) {
    egui::ComboBox::from_label(label)
        .selected_text(format!("{v:?}"))
        .show_ui(ui, |ui| {
            for o in options {
                ui.selectable_value(v, *o, format!("{o:?}"));
            }
        });
}

pub fn controls_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let before = app.renderer;
    {
        use super::ViewRenderer::*;
        enum_ui(ui, "renderer", &mut app.renderer, &[RayMarch, Slices, Cpu]);
    }
    if app.renderer != before {
        app.request_render();
    }
    // The measured levels (docs/accuracy.md, "Quality levels"); the preset's own settings until a
    // knob moves (with what they are), "custom" after.
    let current = app.quality_level();
    let mut shown = app.quality_name();
    if current.is_none() && app.quality_as_loaded() {
        let q = &app.preset.params.quality;
        shown = format!(
            "{shown} ({} voxel{})",
            crate::design::fit::show(q.step_voxels),
            if q.jitter { ", jittered" } else { "" }
        );
    }
    let p = &mut app.preset.params;
    egui::ComboBox::from_label("quality level")
        .selected_text(shown)
        .show_ui(ui, |ui| {
            for l in QualityLevel::ALL {
                let target = l.target_psnr().map(|t| format!(" (≥ {t:.0} dB)")).unwrap_or_default();
                if ui
                    .selectable_label(current == Some(l), format!("{}{target}", l.name()))
                    .clicked()
                {
                    l.apply(p);
                }
            }
        });
    egui::CollapsingHeader::new("Difference view")
        .default_open(false)
        .show(ui, |ui| super::difference::difference_ui(app, ui));
    let p = &mut app.preset.params;
    egui::CollapsingHeader::new("Optics").default_open(true).show(ui, |ui| {
        use OpticalModel::*;
        enum_ui(
            ui,
            "optical model",
            &mut p.optics.model,
            &[
                EmissionAbsorption,
                AbsorptionOnly,
                EmissionOnly,
                SingleScattering,
                SingleScatteringShadows,
                MultipleScattering,
                Mip,
                Minip,
                Average,
                Isosurface,
            ],
        );
        use Classification::*;
        enum_ui(
            ui,
            "classification",
            &mut p.optics.classification,
            &[PostClassified, PreSeparate, PreOpacityWeighted, PreIntegrated],
        );
        enum_ui(
            ui,
            "compositing",
            &mut p.optics.compositing,
            &[Compositing::FrontToBack, Compositing::BackToFront],
        );
        ui.checkbox(
            &mut p.optics.opacity_correction,
            "opacity correction 1 − (1 − α)^(ds/ds0)",
        );
        ui.add(egui::Slider::new(&mut p.optics.albedo, 0.0..=1.0).text("albedo"));
        phase_ui(ui, &mut p.optics.phase);
        ui.add(
            egui::Slider::new(
                &mut p.optics.isovalue,
                app.histogram.lo..=app.histogram.hi.max(app.histogram.lo + 1e-9),
            )
            .text("isovalue"),
        );
    });
    egui::CollapsingHeader::new("Gradient-opacity modulation")
        .default_open(false)
        .show(ui, |ui| gradient_opacity_ui(ui, &mut p.transfer.one_d));
    egui::CollapsingHeader::new("Shading").show(ui, |ui| {
        enum_ui(
            ui,
            "shading",
            &mut p.shading.model,
            &[ShadingModel::None, ShadingModel::BlinnPhong, ShadingModel::BlinnGaseous],
        );
        ui.add(egui::Slider::new(&mut p.shading.ambient, 0.0..=1.0).text("ambient"));
        ui.add(egui::Slider::new(&mut p.shading.diffuse, 0.0..=1.0).text("diffuse"));
        ui.add(egui::Slider::new(&mut p.shading.specular, 0.0..=1.0).text("specular"));
        ui.add(egui::Slider::new(&mut p.shading.specular_power, 0.0..=200.0).text("specular power"));
        // Lights: each a headlight (view space) or fixed in the world, with direction,
        // intensity and colour; up to four reach the GPU.
        let mut remove = None;
        for (i, l) in p.shading.lights.iter_mut().enumerate() {
            ui.separator();
            ui.horizontal(|ui| {
                ui.label(format!("light {}", i + 1));
                ui.checkbox(&mut l.headlight, "headlight");
                if ui.button(format!("remove light {}", i + 1)).clicked() {
                    remove = Some(i);
                }
            });
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                ui.add(
                    egui::Slider::new(&mut l.direction[k], -1.0..=1.0)
                        .text(format!("light {} direction {axis}", i + 1)),
                );
            }
            ui.add(egui::Slider::new(&mut l.intensity, 0.0..=4.0).text(format!("light {} intensity", i + 1)));
            color_ui(ui, &format!("light {} colour", i + 1), &mut l.color);
        }
        if let Some(i) = remove {
            p.shading.lights.remove(i);
        }
        if p.shading.lights.len() < 4 && ui.button("add a light").clicked() {
            p.shading.lights.push(Light::default());
        }
    });
    egui::CollapsingHeader::new("Illustration")
        .default_open(true)
        .show(ui, |ui| {
            let il = &mut p.illustration;
            ui.checkbox(&mut il.boundary, "Boundary enhancement");
            coef_ui(
                ui,
                "k_gc",
                "retained opacity",
                "o_g = o_v (k_gc + k_gs |∇f|^k_ge)",
                &mut il.k_gc,
                0.0..=2.0,
            );
            coef_ui(
                ui,
                "k_gs",
                "gradient scale",
                "o_g = o_v (k_gc + k_gs |∇f|^k_ge)",
                &mut il.k_gs,
                0.0..=20.0,
            );
            coef_ui(
                ui,
                "k_ge",
                "gradient exponent",
                "o_g = o_v (k_gc + k_gs |∇f|^k_ge)",
                &mut il.k_ge,
                0.0..=5.0,
            );
            ui.separator();
            ui.checkbox(&mut il.silhouette, "Silhouette enhancement");
            coef_ui(
                ui,
                "k_sc",
                "retained opacity",
                "o_s = o_v (k_sc + k_ss (1 − |∇f_n·V|)^k_se)",
                &mut il.k_sc,
                0.0..=2.0,
            );
            coef_ui(
                ui,
                "k_ss",
                "silhouette scale",
                "o_s = o_v (k_sc + k_ss (1 − |∇f_n·V|)^k_se)",
                &mut il.k_ss,
                0.0..=100.0,
            );
            coef_ui(
                ui,
                "k_se",
                "silhouette exponent",
                "o_s = o_v (k_sc + k_ss (1 − |∇f_n·V|)^k_se)",
                &mut il.k_se,
                0.0..=5.0,
            );
            ui.checkbox(&mut il.oriented_fading, "Oriented fading");
            coef_ui(
                ui,
                "k_oe",
                "fading exponent",
                "o = o_v (1 − |∇f_n·V|)^k_oe",
                &mut il.k_oe,
                0.0..=5.0,
            );
            ui.separator();
            ui.checkbox(&mut il.boundary_color, "Boundary saturation / value");
            coef_ui(
                ui,
                "k_bs",
                "saturation change",
                "S' = S + k_bs |∇f|^k_be",
                &mut il.k_bs,
                -1.0..=1.0,
            );
            coef_ui(
                ui,
                "k_bv",
                "value change",
                "V' = V + k_bv |∇f|^k_be",
                &mut il.k_bv,
                -1.0..=1.0,
            );
            coef_ui(
                ui,
                "k_be",
                "boundary exponent",
                "w = |∇f|^k_be",
                &mut il.k_be,
                0.0..=5.0,
            );
            ui.separator();
            ui.checkbox(&mut il.distance_color, "Distance colour blending");
            coef_ui(
                ui,
                "k_ds",
                "blend amount",
                "c_d = (1 − k_ds d^k_de) c_v + k_ds d^k_de c_b",
                &mut il.k_ds,
                0.0..=1.0,
            );
            coef_ui(
                ui,
                "k_de",
                "blend rate",
                "c_d = (1 − k_ds d^k_de) c_v + k_ds d^k_de c_b",
                &mut il.k_de,
                0.0..=4.0,
            );
            color_ui(ui, "c_b · background colour", &mut il.c_b);
            ui.separator();
            ui.checkbox(&mut il.halos, "Feature halos");
            coef_ui(
                ui,
                "k_hpe",
                "direction exponent",
                "h_n = (∇f_n·(P_i − P_n)/|P_i − P_n|)^k_hpe (1 − ∇f_n·V)^k_hse",
                &mut il.k_hpe,
                0.0..=5.0,
            );
            coef_ui(
                ui,
                "k_hse",
                "view exponent",
                "h_n = (∇f_n·(P_i − P_n)/|P_i − P_n|)^k_hpe (1 − ∇f_n·V)^k_hse",
                &mut il.k_hse,
                0.0..=5.0,
            );
            coef_ui(
                ui,
                "k_h",
                "halo strength",
                "o_h = min(1, h_i k_h)",
                &mut il.halo_strength,
                0.0..=5.0,
            );
            color_ui(ui, "halo colour", &mut il.halo_color);
            ui.separator();
            ui.checkbox(&mut il.tone, "Tone shading");
            coef_ui(
                ui,
                "k_ta",
                "gaseous amount",
                "c = k_ta I_G + Σ (I_t + k_td I_o)",
                &mut il.k_ta,
                0.0..=1.0,
            );
            coef_ui(
                ui,
                "k_td",
                "directed amount",
                "c = k_ta I_G + Σ (I_t + k_td I_o)",
                &mut il.k_td,
                0.0..=1.0,
            );
            coef_ui(
                ui,
                "k_ty",
                "warm yellow",
                "c_w = (k_ty, k_ty, 0)",
                &mut il.k_ty,
                0.0..=1.0,
            );
            coef_ui(ui, "k_tb", "cool blue", "c_c = (0, 0, k_tb)", &mut il.k_tb, 0.0..=1.0);
            if ui.button("Reset illustration to identity").clicked() {
                *il = Illustration::default();
            }
        });
    let handles = &mut app.crop_handles;
    egui::CollapsingHeader::new("Crop and clip planes")
        .default_open(false)
        .show(ui, |ui| {
            ui.checkbox(handles, "drag the box's faces in the view");
            clip_ui(ui, p)
        });
    egui::CollapsingHeader::new("Quality")
        .default_open(true)
        .show(ui, |ui| {
            ui.add(
                egui::Slider::new(&mut p.quality.step_voxels, 0.05..=4.0)
                    .logarithmic(true)
                    .text("step (voxels)"),
            );
            enum_ui(
                ui,
                "reconstruction",
                &mut p.quality.reconstruction,
                &[
                    Reconstruction::Trilinear,
                    Reconstruction::TricubicBSpline,
                    Reconstruction::CatmullRom,
                ],
            );
            {
                use crate::volume::gradient::GradientMethod::*;
                enum_ui(
                    ui,
                    "gradient estimator",
                    &mut p.quality.gradient,
                    &[CentralDifference, Sobel, BSpline],
                );
            }
            ui.checkbox(&mut p.quality.jitter, "jitter");
            ui.add(egui::Slider::new(&mut p.quality.early_termination, 0.0..=0.1).text("early termination (T)"));
        });
}

/// The crop box (a range per axis in the volume's normalised coordinates) and up to six clip
/// planes (a normal picked from the axes or the view direction, an offset), each kept side
/// saying what is drawn. Every change is one undo step (a drag joins one), as every control's.
pub fn clip_ui(ui: &mut egui::Ui, p: &mut RenderParams) {
    ui.label("crop box (0 = first voxel, 1 = last)");
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let [mut lo, mut hi] = p.clip.crop[k];
        ui.add(egui::Slider::new(&mut lo, 0.0..=1.0).text(format!("{axis} from")));
        ui.add(egui::Slider::new(&mut hi, 0.0..=1.0).text(format!("{axis} to")));
        // The end moved last pushes the other: the range never turns inside out.
        if lo != p.clip.crop[k][0] && lo > hi {
            hi = lo;
        } else if hi != p.clip.crop[k][1] && hi < lo {
            lo = hi;
        }
        p.clip.crop[k] = [lo, hi];
    }
    if ui.button("whole volume").clicked() {
        p.clip.crop = [[0.0, 1.0]; 3];
    }
    ui.separator();
    ui.label("clip planes (each keeps the side its normal points to)");
    let forward = crate::render::camera::View::new(&p.camera, 1, 1).forward.to_array();
    let named: [(&str, [f64; 3]); 6] = [
        ("+x", [1.0, 0.0, 0.0]),
        ("−x", [-1.0, 0.0, 0.0]),
        ("+y", [0.0, 1.0, 0.0]),
        ("−y", [0.0, -1.0, 0.0]),
        ("+z", [0.0, 0.0, 1.0]),
        ("−z", [0.0, 0.0, -1.0]),
    ];
    let mut remove = None;
    for (i, plane) in p.clip.planes.iter_mut().enumerate() {
        ui.horizontal(|ui| {
            if ui.small_button("remove").clicked() {
                remove = Some(i);
            }
            let shown = named
                .iter()
                .find(|(_, n)| *n == plane.normal)
                .map(|(name, _)| format!("keep {name}"))
                .unwrap_or_else(|| {
                    let n = plane.normal;
                    format!("keep ({:.2}, {:.2}, {:.2})", n[0], n[1], n[2])
                });
            egui::ComboBox::from_id_salt(("clip normal", i))
                .selected_text(shown)
                .show_ui(ui, |ui| {
                    for (name, n) in named {
                        if ui.selectable_label(plane.normal == n, format!("keep {name}")).clicked() {
                            plane.normal = n;
                        }
                    }
                    if ui
                        .selectable_label(false, "along the view (cuts away the near side)")
                        .clicked()
                    {
                        plane.normal = forward;
                    }
                });
        });
        ui.add(egui::Slider::new(&mut plane.offset, -1.8..=1.8).text("offset"))
            .on_hover_text("kept: normal · x ≥ offset (world units; the box's longest side spans [−1, 1])");
    }
    if let Some(i) = remove {
        p.clip.planes.remove(i);
    }
    if p.clip.planes.len() < MAX_CLIP_PLANES && ui.button("add a clip plane").clicked() {
        p.clip.planes.push(ClipPlane {
            normal: forward,
            offset: 0.0,
        });
    }
}

/// The 1D function's gradient-opacity modulation: α(v)·γ(|∇f|) with γ piecewise linear over the
/// normalised gradient magnitude (0 to 1), off by default. Two shapes one click away
/// (suppressing boundaries, Levoy's emphasising them), and each point's |∇f| and factor.
pub fn gradient_opacity_ui(ui: &mut egui::Ui, tf: &mut crate::transfer::TransferFunction1D) {
    use crate::transfer::OpacityPoint;
    let mut on = tf.gradient_opacity.is_some();
    if ui
        .checkbox(&mut on, "modulate opacity by |grad f|")
        .on_hover_text("α(v) · γ(|grad f|), γ piecewise linear over |grad f| normalised to [0, 1]")
        .changed()
    {
        tf.gradient_opacity = on.then(|| vec![OpacityPoint::new(0.0, 1.0), OpacityPoint::new(1.0, 1.0)]);
    }
    let Some(points) = &mut tf.gradient_opacity else { return };
    ui.horizontal(|ui| {
        if ui.button("suppress boundaries").on_hover_text("γ = 1 in homogeneous regions, falling to 0 at |grad f| ≥ 0.12 (as the default preset): thin shells at material boundaries vanish").clicked() {
            // Knots on the GPU table's rows (k/255), where its bilinear reading is exact.
            *points = vec![OpacityPoint::new(0.0, 1.0), OpacityPoint::new(10.0 / 255.0, 1.0), OpacityPoint::new(31.0 / 255.0, 0.0)];
        }
        if ui.button("emphasise boundaries").on_hover_text("γ rising from 0 to 1 over |grad f| in [0, 0.1] (Levoy 1988): homogeneous regions vanish").clicked() {
            *points = vec![OpacityPoint::new(0.0, 0.0), OpacityPoint::new(0.1, 1.0)];
        }
    });
    let mut remove = None;
    for (i, q) in points.iter_mut().enumerate() {
        ui.horizontal(|ui| {
            ui.add(
                egui::DragValue::new(&mut q.value)
                    .range(0.0..=1.0)
                    .speed(0.005)
                    .prefix("|grad f| "),
            );
            ui.add(
                egui::DragValue::new(&mut q.opacity)
                    .range(0.0..=4.0)
                    .speed(0.01)
                    .prefix("γ "),
            );
            if ui.small_button("remove").clicked() {
                remove = Some(i);
            }
        });
    }
    if let Some(i) = remove.filter(|_| points.len() > 1) {
        points.remove(i);
    }
    if ui.small_button("add point").clicked() {
        let last = points.last().map(|q| (q.value, q.opacity)).unwrap_or((0.0, 1.0));
        points.push(OpacityPoint::new((last.0 + 0.1).min(1.0), last.1));
    }
    // Evaluated over sorted points: sorted once a drag ends (not during it, which would hand
    // the drag to another row).
    if !ui.input(|i| i.pointer.any_down()) {
        points.sort_by(|a, b| a.value.total_cmp(&b.value));
    }
}
