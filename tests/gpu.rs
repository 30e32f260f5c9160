//! The GPU ray marcher: every composed shader variant validated by naga, the uniform mirror
//! against naga's layout, feature-off variants free of the feature's code, and GPU vs CPU reference
//! images on whatever adapter there is (lavapipe in CI). GPU tests skip loudly without an adapter
//! and fail when `CI` is set.

use volstudio::gpu::compose::{self, Features};
use volstudio::gpu::uniforms::Uniforms;
use volstudio::gpu::{GpuContext, RayMarcher};
use volstudio::preset::Preset;
use volstudio::render::cpu::{render as cpu_render, Scene};
use volstudio::render::image::compare;
use volstudio::render::params::*;
use volstudio::volume::{load, LoadOptions, Volume};

fn validate(src: &str) -> naga::Module {
    let module =
        naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("WGSL parse error: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .unwrap_or_else(|e| panic!("WGSL validation error: {e:?}"));
    module
}

/// Feature sets covering every model, classification, term and blend mode, one at a time and all
/// together.
fn variants() -> Vec<RenderParams> {
    let mut out = Vec::new();
    for model in [
        OpticalModel::EmissionAbsorption,
        OpticalModel::AbsorptionOnly,
        OpticalModel::EmissionOnly,
        OpticalModel::Mip,
        OpticalModel::Minip,
        OpticalModel::Average,
        OpticalModel::Isosurface,
    ] {
        for class in [
            Classification::PostClassified,
            Classification::PreSeparate,
            Classification::PreOpacityWeighted,
        ] {
            let mut p = RenderParams::default();
            p.optics.model = model;
            p.optics.classification = class;
            out.push(p);
        }
    }
    let terms: [fn(&mut RenderParams); 12] = [
        |p| p.illustration.boundary = true,
        |p| p.illustration.silhouette = true,
        |p| p.illustration.oriented_fading = true,
        |p| p.illustration.boundary_color = true,
        |p| p.illustration.distance_color = true,
        |p| p.illustration.halos = true,
        |p| p.illustration.tone = true,
        |p| p.shading.model = ShadingModel::BlinnPhong,
        |p| p.optics.compositing = Compositing::BackToFront,
        |p| p.quality.early_termination = 0.02,
        |p| p.quality.jitter = true,
        |p| p.optics.opacity_correction = false,
    ];
    // Single scattering with and without shadow rays, each classification, and Henyey–Greenstein
    // and a mixture for the phase table.
    for model in [OpticalModel::SingleScattering, OpticalModel::SingleScatteringShadows] {
        for class in [
            Classification::PostClassified,
            Classification::PreSeparate,
            Classification::PreOpacityWeighted,
        ] {
            let mut p = RenderParams::default();
            p.optics.model = model;
            p.optics.classification = class;
            p.optics.albedo = 0.8;
            out.push(p);
        }
    }
    let mut p = RenderParams::default();
    p.optics.model = OpticalModel::SingleScatteringShadows;
    p.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g: 0.6 };
    out.push(p.clone());
    p.optics.phase = volstudio::optics::phase::Phase::Mixture {
        terms: vec![
            volstudio::optics::phase::WeightedPhase {
                weight: 1.0,
                phase: volstudio::optics::phase::Phase::Rayleigh,
            },
            volstudio::optics::phase::WeightedPhase {
                weight: 2.0,
                phase: volstudio::optics::phase::Phase::HenyeyGreenstein { g: -0.4 },
            },
        ],
    };
    p.optics.compositing = Compositing::BackToFront;
    out.push(p);
    // Pre-integration for each integral model, with shading and an opacity-modulating term.
    for model in [
        OpticalModel::EmissionAbsorption,
        OpticalModel::AbsorptionOnly,
        OpticalModel::EmissionOnly,
        OpticalModel::SingleScattering,
    ] {
        let mut p = RenderParams::default();
        p.optics.model = model;
        p.optics.classification = Classification::PreIntegrated;
        out.push(p);
    }
    let mut p = RenderParams::default();
    p.optics.classification = Classification::PreIntegrated;
    p.shading.model = ShadingModel::BlinnPhong;
    p.illustration.boundary = true;
    p.optics.compositing = Compositing::BackToFront;
    out.push(p);
    // 2D transfer functions (widgets set by the image test) in each classification order, and
    // gradient-opacity modulation of a 1D one.
    for class in [
        Classification::PostClassified,
        Classification::PreSeparate,
        Classification::PreOpacityWeighted,
    ] {
        let mut p = RenderParams::default();
        p.transfer.kind = TransferKind::TwoD;
        p.optics.classification = class;
        out.push(p);
    }
    let mut p = RenderParams::default();
    p.transfer.kind = TransferKind::TwoD;
    p.optics.model = OpticalModel::SingleScatteringShadows;
    p.shading.model = ShadingModel::BlinnPhong;
    out.push(p);
    let mut p = RenderParams::default();
    p.transfer.one_d.gradient_opacity = Some(vec![]);
    out.push(p);
    // Tricubic reconstruction (B-spline and Catmull–Rom) for the integral, the isosurface and
    // with shading; Blinn's gaseous layer with a forward-scattering phase function, and under tone
    // shading (which takes precedence).
    for r in [Reconstruction::TricubicBSpline, Reconstruction::CatmullRom] {
        for model in [OpticalModel::EmissionAbsorption, OpticalModel::Isosurface] {
            let mut p = RenderParams::default();
            p.quality.reconstruction = r;
            p.optics.model = model;
            p.shading.model = ShadingModel::BlinnPhong;
            out.push(p);
        }
    }
    let mut p = RenderParams::default();
    p.shading.model = ShadingModel::BlinnGaseous;
    p.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g: 0.5 };
    p.optics.albedo = 0.9;
    out.push(p.clone());
    p.illustration.tone = true;
    out.push(p);
    // Two, three and four lights, a headlight and world lights of other colours (the count is a
    // constant of the variant).
    for k in 2..=4 {
        let mut p = RenderParams::default();
        p.shading.model = ShadingModel::BlinnPhong;
        p.shading.lights = (0..k)
            .map(|i| Light {
                headlight: i == 0,
                direction: [[0.0, 0.0, 1.0], [1.0, 0.5, 0.2], [-0.3, 1.0, 0.4], [0.2, -0.6, -1.0]][i],
                color: [[1.0; 3], [1.0, 0.6, 0.3], [0.3, 0.6, 1.0], [0.5, 1.0, 0.5]][i],
                intensity: 0.6,
            })
            .collect();
        out.push(p);
    }
    // Multiple scattering, with a 1D and a 2D transfer function (compared statistically in
    // `multiple_scattering_on_the_gpu_…`).
    for kind in [TransferKind::OneD, TransferKind::TwoD] {
        let mut p = RenderParams::default();
        p.optics.model = OpticalModel::MultipleScattering;
        p.transfer.kind = kind;
        out.push(p);
    }
    let mut all = RenderParams::default();
    for t in terms {
        let mut p = RenderParams::default();
        t(&mut p);
        out.push(p);
        t(&mut all);
    }
    all.optics.compositing = Compositing::FrontToBack;
    out.push(all);
    out
}

/// Every ray-marcher feature set the tests compose: each of `variants()` with the shader's own
/// trilinear filter and with the texture units', with empty-space skipping where it applies, with
/// the values from the texture or from the packed buffer of each width where trilinear values are
/// read, and with the classification table in a uniform or a storage buffer.
fn raymarch_feature_sets() -> std::collections::BTreeSet<Features> {
    let vs = variants();
    assert!(vs.len() > 30, "the variant list must not be empty");
    let mut seen = std::collections::BTreeSet::new();
    for p in &vs {
        let f = Features::of(p).unwrap();
        let skips = if volstudio::gpu::skip_applies(&f) {
            vec![false, true]
        } else {
            vec![false]
        };
        let packs: &[u32] = if f.has("TRICUBIC") || f.has("CLASS_PRE") {
            &[0]
        } else {
            &[0, 8, 16, 32]
        };
        for hw in [false, true] {
            for &skip in &skips {
                for &bits in packs {
                    // The table in a uniform buffer (as on a CPU device) with the 8-bit packed
                    // values and with the texture units' filter, in a storage buffer otherwise;
                    // a 1D table even or knotted, each in either buffer.
                    let lut_uniform = bits == 8 || (bits == 0 && hw);
                    let even = (hw != (bits == 8)) && (!f.has("TF2D") || f.has("TF_SEPARABLE"));
                    seen.insert(
                        f.clone()
                            .with("HW_FILTER", hw)
                            .with("SKIP", skip)
                            .with("SKIP_UNIFORM", skip && lut_uniform)
                            .with("PACKED", bits > 0)
                            .with("PACKED8", bits == 8)
                            .with("PACKED16", bits == 16)
                            .with("LUT_UNIFORM", lut_uniform)
                            .with("LUT_EVEN", even),
                    );
                }
            }
        }
    }
    seen
}

#[test]
fn every_composed_shader_variant_parses_and_validates() {
    let seen = raymarch_feature_sets();
    for f in &seen {
        validate(&compose::raymarch_source(f));
    }
    // Every feature name in the shader is exercised by some variant.
    let used: std::collections::BTreeSet<String> =
        seen.iter().flat_map(|f| f.0.iter().map(|s| s.to_string())).collect();
    for name in compose::feature_names() {
        if name != "CLASS_PRE" || used.contains("CLASS_PRE") {
            assert!(used.contains(&name), "no variant enables {name}");
        }
    }
}

/// The branch and loop conditions of a shader that its uniforms decide alone: what lavapipe
/// (Mesa's `lvp_find_inlinable_uniforms`) looks for. Where it finds one, it compiles the shader
/// again at every dispatch with the uniforms' values folded in, so each new camera cost a
/// compilation (0.17–0.3 s on a 2-core Xeon). An over-approximation of its search: a condition is
/// flagged when it reads a uniform and every leaf it is computed from is a constant, a
/// uniform-buffer load, a local or private variable only ever assigned such values (loop counters
/// included), or an argument some call passes such a value (the calls are inlined).
fn uniform_decided_conditions(module: &naga::Module) -> Vec<String> {
    use naga::{AddressSpace, Block, Expression as E, Function, Handle, Statement as S};
    use std::collections::HashMap;
    type Ex = Handle<naga::Expression>;
    // Of a value: whether the uniforms and constants decide it (d), and whether it reads a
    // uniform (r). A value is decided if all its operands are and reads a uniform if any does.
    #[derive(Clone, Copy, PartialEq, Debug)]
    struct L {
        d: bool,
        r: bool,
    }
    const NO: L = L { d: false, r: false };
    const CONST: L = L { d: true, r: false };
    const UNIFORM: L = L { d: true, r: true };
    fn join(a: L, b: L) -> L {
        L {
            d: a.d && b.d,
            r: a.r || b.r,
        }
    }
    // What one of several call sites contributes to an argument.
    fn either(a: L, b: L) -> L {
        L {
            d: a.d || b.d,
            r: a.r || b.r,
        }
    }

    fn walk(block: &Block, visit: &mut dyn FnMut(&S)) {
        for st in block.iter() {
            visit(st);
            match st {
                S::Block(b) => walk(b, visit),
                S::If { accept, reject, .. } => {
                    walk(accept, visit);
                    walk(reject, visit);
                }
                S::Switch { cases, .. } => cases.iter().for_each(|c| walk(&c.body, visit)),
                S::Loop { body, continuing, .. } => {
                    walk(body, visit);
                    walk(continuing, visit);
                }
                _ => {}
            }
        }
    }
    // The variable a pointer expression points into.
    enum Var {
        Local(Handle<naga::LocalVariable>),
        Global(Handle<naga::GlobalVariable>),
        Other,
    }
    fn root(f: &Function, mut h: Ex) -> Var {
        loop {
            match f.expressions[h] {
                E::Access { base, .. } | E::AccessIndex { base, .. } => h = base,
                E::LocalVariable(l) => return Var::Local(l),
                E::GlobalVariable(g) => return Var::Global(g),
                _ => return Var::Other,
            }
        }
    }
    struct Ctx<'a> {
        module: &'a naga::Module,
        private: &'a HashMap<Handle<naga::GlobalVariable>, L>,
        returns: &'a HashMap<Handle<Function>, L>,
    }
    struct Fun<'a> {
        f: &'a Function,
        args: &'a [L],
        locals: HashMap<Handle<naga::LocalVariable>, L>,
        calls: HashMap<Ex, (Handle<Function>, Vec<Ex>)>,
    }
    fn level(cx: &Ctx, fu: &Fun, memo: &mut HashMap<Ex, L>, h: Ex) -> L {
        if let Some(&v) = memo.get(&h) {
            return v;
        }
        let mut q = |e: Ex| level(cx, fu, memo, e);
        let all = |q: &mut dyn FnMut(Ex) -> L, xs: &[Ex]| xs.iter().fold(CONST, |acc, &x| join(acc, q(x)));
        let v = match &fu.f.expressions[h] {
            E::Literal(_) | E::Constant(_) | E::Override(_) | E::ZeroValue(_) => CONST,
            E::GlobalVariable(g) => match cx.module.global_variables[*g].space {
                AddressSpace::Uniform => UNIFORM,
                AddressSpace::Private => cx.private.get(g).copied().unwrap_or(CONST),
                _ => NO,
            },
            E::LocalVariable(l) => fu.locals[l],
            E::FunctionArgument(i) => fu.args[*i as usize],
            E::Load { pointer } => q(*pointer),
            E::Access { base, index } => all(&mut q, &[*base, *index]),
            E::AccessIndex { base, .. } => q(*base),
            E::Splat { value, .. } => q(*value),
            E::Swizzle { vector, .. } => q(*vector),
            E::Unary { expr, .. } | E::As { expr, .. } => q(*expr),
            E::Relational { argument, .. } => q(*argument),
            E::Binary { left, right, .. } => all(&mut q, &[*left, *right]),
            E::Select {
                condition,
                accept,
                reject,
            } => all(&mut q, &[*condition, *accept, *reject]),
            E::Compose { components, .. } => all(&mut q, components),
            E::Math {
                arg, arg1, arg2, arg3, ..
            } => {
                let xs: Vec<Ex> = [Some(*arg), *arg1, *arg2, *arg3].into_iter().flatten().collect();
                all(&mut q, &xs)
            }
            E::CallResult(_) => match fu.calls.get(&h) {
                Some((callee, a)) => join(cx.returns.get(callee).copied().unwrap_or(CONST), all(&mut q, a)),
                None => NO,
            },
            _ => NO,
        };
        memo.insert(h, v);
        v
    }
    // The level of every expression of `f`, given its arguments': a local variable is decided if
    // every value it is given is (the greatest fixed point: a loop counter is), and reads a
    // uniform if any does.
    fn levels(cx: &Ctx, f: &Function, args: &[L]) -> Vec<L> {
        let mut calls = HashMap::new();
        let mut stores = Vec::new();
        walk(&f.body, &mut |st| match st {
            S::Call {
                function,
                arguments,
                result: Some(r),
            } => {
                calls.insert(*r, (*function, arguments.clone()));
            }
            S::Store { pointer, value } => stores.push((*pointer, *value)),
            _ => {}
        });
        let locals = f.local_variables.iter().map(|(h, _)| (h, CONST)).collect();
        let mut fu = Fun { f, args, locals, calls };
        loop {
            let mut memo = HashMap::new();
            let lv: Vec<L> = f
                .expressions
                .iter()
                .map(|(h, _)| level(cx, &fu, &mut memo, h))
                .collect();
            let mut next: HashMap<Handle<naga::LocalVariable>, L> = f
                .local_variables
                .iter()
                .map(|(h, v)| (h, join(fu.locals[&h], v.init.map_or(CONST, |i| lv[i.index()]))))
                .collect();
            for &(pointer, value) in &stores {
                if let Var::Local(l) = root(f, pointer) {
                    let e = next.get_mut(&l).unwrap();
                    *e = join(*e, lv[value.index()]);
                }
            }
            if next == fu.locals {
                return lv;
            }
            fu.locals = next;
        }
    }

    let mut args: HashMap<Handle<Function>, Vec<L>> = module
        .functions
        .iter()
        .map(|(h, f)| (h, vec![NO; f.arguments.len()]))
        .collect();
    let mut private: HashMap<Handle<naga::GlobalVariable>, L> = HashMap::new();
    let mut returns: HashMap<Handle<Function>, L> = HashMap::new();
    let mut reports = Vec::new();
    for round in 0..64 {
        assert!(round < 63, "the analysis did not settle");
        let cx = Ctx {
            module,
            private: &private,
            returns: &returns,
        };
        let (mut new_args, mut new_private, mut new_returns) = (args.clone(), HashMap::new(), HashMap::new());
        reports.clear();
        let mut every: Vec<(String, &Function, Vec<L>, Option<Handle<Function>>)> = module
            .functions
            .iter()
            .map(|(h, f)| (f.name.clone().unwrap_or_default(), f, args[&h].clone(), Some(h)))
            .collect();
        every.extend(module.entry_points.iter().map(|ep| {
            (
                ep.name.clone(),
                &ep.function,
                vec![NO; ep.function.arguments.len()],
                None,
            )
        }));
        for (name, f, a, handle) in every {
            let lv = levels(&cx, f, &a);
            walk(&f.body, &mut |st| match st {
                S::Call {
                    function, arguments, ..
                } => {
                    for (i, x) in arguments.iter().enumerate() {
                        let e = &mut new_args.get_mut(function).unwrap()[i];
                        *e = either(*e, lv[x.index()]);
                    }
                }
                S::Store { pointer, value } => {
                    if let Var::Global(g) = root(f, *pointer) {
                        let e = new_private.entry(g).or_insert(CONST);
                        *e = join(*e, lv[value.index()]);
                    }
                }
                S::If { condition, .. } if lv[condition.index()] == UNIFORM => {
                    reports.push(format!("{name}: if {:?}", f.expressions[*condition]))
                }
                S::Switch { selector, .. } if lv[selector.index()] == UNIFORM => {
                    reports.push(format!("{name}: switch {:?}", f.expressions[*selector]))
                }
                S::Loop { break_if: Some(c), .. } if lv[c.index()] == UNIFORM => {
                    reports.push(format!("{name}: break if {:?}", f.expressions[*c]))
                }
                _ => {}
            });
            // What a call gives whose arguments the uniforms decide.
            if let Some(h) = handle {
                let lv = levels(&cx, f, &vec![UNIFORM; f.arguments.len()]);
                let mut r = if f.result.is_some() { CONST } else { NO };
                walk(&f.body, &mut |st| {
                    if let S::Return { value: Some(v) } = st {
                        r = join(r, lv[v.index()]);
                    }
                });
                new_returns.insert(h, r);
            }
        }
        if new_args == args && new_private == private && new_returns == returns {
            break;
        }
        (args, private, returns) = (new_args, new_private, new_returns);
    }
    reports.sort();
    reports.dedup();
    reports
}

#[test]
fn no_branch_of_any_shader_variant_is_decided_by_the_uniforms_alone() {
    // The analysis finds the conditions it must: a branch and a loop on uniforms, one through a
    // local, one through an argument and a loop counter; and leaves a branch on a pixel alone.
    let probe = "struct U { a: vec4<f32>, n: vec4<f32> };
        @group(0) @binding(0) var<uniform> u: U;
        @group(0) @binding(1) var<storage, read_write> o: array<f32>;
        fn f(k: f32) -> f32 { if (k > 1.0) { return 1.0; } return 0.0; }
        @compute @workgroup_size(1) fn main(@builtin(global_invocation_id) g: vec3<u32>) {
            var s = 0.0;
            if (u.a.x > 0.5) { s = 1.0; }
            let m = u.a.y * 2.0;
            for (var i = 0u; i < u32(u.n.x); i++) { s += f(m); }
            if (f32(g.x) > u.a.z) { s += 1.0; }
            o[g.x] = s;
        }";
    let found = uniform_decided_conditions(&validate(probe));
    assert_eq!(
        found.iter().filter(|r| r.starts_with("main: if")).count(),
        2,
        "{found:#?}"
    );
    assert_eq!(found.iter().filter(|r| r.starts_with("f: if")).count(), 1, "{found:#?}");
    let mut shaders: Vec<(String, String)> = raymarch_feature_sets()
        .iter()
        .map(|f| (format!("{:?}", f.0), compose::raymarch_source(f)))
        .collect();
    for p in variants() {
        if let Ok(f) = compose::slices_features(&p) {
            for hw in [false, true] {
                shaders.push((
                    format!("slices {:?}", f.0),
                    compose::slices_source(&f.clone().with("HW_FILTER", hw).with("LUT_EVEN", hw)),
                ));
            }
        }
    }
    let mut bad = Vec::new();
    for (name, src) in &shaders {
        let found = uniform_decided_conditions(&validate(src));
        if !found.is_empty() {
            bad.push(format!("{name}:\n  {}", found.join("\n  ")));
        }
    }
    assert!(
        bad.is_empty(),
        "{} of {} shaders branch on the uniforms alone (lavapipe recompiles them every dispatch):\n{}",
        bad.len(),
        shaders.len(),
        bad.join("\n")
    );
}

#[test]
fn uniform_mirror_matches_nagas_layout() {
    let f = Features::of(&RenderParams::default()).unwrap();
    let module = validate(&compose::raymarch_source(&f));
    let ty = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("Uniforms"))
        .map(|(_, t)| t)
        .expect("struct Uniforms");
    let naga::TypeInner::Struct { members, span } = &ty.inner else {
        panic!("Uniforms is not a struct")
    };
    assert_eq!(
        *span as usize,
        std::mem::size_of::<Uniforms>(),
        "keep src/gpu/uniforms.rs in sync with shaders/raymarch.wgsl"
    );
    assert_eq!(members.len(), 29);
    assert_eq!(
        members
            .iter()
            .find(|m| m.name.as_deref() == Some("lights"))
            .map(|m| m.offset),
        Some(14 * 16)
    );
    assert_eq!(
        members
            .iter()
            .find(|m| m.name.as_deref() == Some("rows"))
            .map(|m| m.offset as usize),
        Some(std::mem::offset_of!(Uniforms, rows))
    );
}

/// The ray marcher marches its rows of 8 × 8 tiles in the order r ↦ (r · stride) mod rows: every
/// row once, and any contiguous share of the workgroup rows (what each of a software GPU's threads
/// takes) spread over the whole image, where image order would give one thread the top and the
/// other the bottom (a view with the volume in one half then left a core idle: measured 0.29–0.31 s
/// against 0.38–0.48 s a frame at 917 × 486). Image-level equality with the reference is the GPU
/// tests' part.
#[test]
fn the_workgroup_rows_march_every_row_once_with_each_share_spread_over_the_image() {
    use volstudio::gpu::uniforms::row_stride;
    for rows in 1..=300u32 {
        let s = row_stride(rows);
        let mut order: Vec<u32> = (0..rows).map(|r| (r * s) % rows).collect();
        // The share of each of 2 and 4 threads: how much of it lies in the top half of the image.
        for threads in [2u32, 4] {
            if rows < 32 && threads == 4 || rows < 8 {
                continue;
            }
            let n = (rows / threads) as usize;
            for share in order.chunks(n).take(threads as usize) {
                let top = share.iter().filter(|&&r| (r as f64) < rows as f64 / 2.0).count() as f64 / share.len() as f64;
                let allowed = if rows < 32 {
                    0.17
                } else if threads == 2 {
                    0.13
                } else {
                    0.17
                };
                assert!(
                    (top - 0.5).abs() <= allowed,
                    "{rows} rows, stride {s}, {threads} threads: a share {:.0} % in the top half",
                    top * 100.0
                );
            }
        }
        order.sort_unstable();
        assert!(
            order.iter().enumerate().all(|(i, &r)| r == i as u32),
            "{rows} rows, stride {s}: not every row once"
        );
    }
}

#[test]
fn a_feature_that_is_off_contains_none_of_its_code() {
    let base = RenderParams::default();
    let off = compose::raymarch_source(&Features::of(&base).unwrap());
    for (set, needle) in [
        (|p: &mut RenderParams| p.illustration.boundary = true, "u.boundary.y"),
        (|p: &mut RenderParams| p.illustration.halos = true, "halo_at("),
        (|p: &mut RenderParams| p.illustration.tone = true, "u.tone.z"),
        (
            |p: &mut RenderParams| p.shading.model = ShadingModel::BlinnPhong,
            "c = blinn_phong(c, n, v)",
        ),
        (|p: &mut RenderParams| p.quality.jitter = true, "pcg_hash(u32(px)"),
    ] as [(fn(&mut RenderParams), &str); 5]
    {
        let mut p = base.clone();
        set(&mut p);
        let on = compose::raymarch_source(&Features::of(&p).unwrap());
        assert!(on.contains(needle), "{needle} missing when on");
        assert!(!off.contains(needle), "{needle} present when off");
    }
    // Gradients are bound only when a term needs them.
    assert!(!off.contains("var grads"));
    // Unsupported features are refused by name, never substituted.
    let mut p = base.clone();
    p.shading.lights = vec![p.shading.lights[0].clone(); 5];
    assert!(Features::of(&p).unwrap_err().to_string().contains("more than 4 lights"));
}

/// A device, or a loud skip (a failure when `CI` is set).
fn device() -> Option<GpuContext> {
    match GpuContext::new() {
        Ok(c) => {
            eprintln!(
                "GPU tests on {} ({:?})",
                c.adapter_info.name, c.adapter_info.device_type
            );
            Some(c)
        }
        Err(e) if std::env::var_os("CI").is_some() => panic!("CI is set but there is no GPU adapter: {e}"),
        Err(e) => {
            eprintln!("SKIPPED (no GPU adapter): {e}");
            None
        }
    }
}

#[test]
fn the_texture_filter_is_used_only_where_exact_and_matches_the_shaders_own() {
    let Some(mut ctx) = device() else { return };
    let filterable = ctx.device.features().contains(wgpu::Features::FLOAT32_FILTERABLE);
    let forced = std::env::var("VOLSTUDIO_FILTER").is_ok_and(|v| v.eq_ignore_ascii_case("manual"));
    if filterable {
        let e = volstudio::gpu::filter_error(&ctx).unwrap();
        eprintln!(
            "texture filter error on {}: {e:.2e} (exact below {:.0e})",
            ctx.adapter_info.name,
            volstudio::gpu::FILTER_EXACT
        );
        assert_eq!(ctx.exact_filtering, !forced && e < volstudio::gpu::FILTER_EXACT);
    } else {
        assert!(
            !ctx.exact_filtering,
            "no float32 filtering, yet the texture filter is in use"
        );
    }
    if !ctx.exact_filtering {
        eprintln!("SKIPPED the comparison: this device reconstructs in the shader only");
        return;
    }
    // Where the texture filter is exact, both paths give the same image (f32 rounding apart),
    // for values, gradients and halos, in the ray marcher and the slicer.
    let v = open("synth:tissue-bone:24");
    let mut p = RenderParams::default();
    p.shading.model = ShadingModel::BlinnPhong;
    p.illustration.halos = true;
    p.illustration.boundary = true;
    p.camera.distance = 5.0;
    let scene = Scene::new(&v, 0, &p, 48, 40);
    let mut images = Vec::new();
    for exact in [true, false] {
        ctx.exact_filtering = exact;
        let mut rm = RayMarcher::new();
        let mut sl = volstudio::gpu::slicer::Slicer::new();
        images.push((
            rm.render(&ctx, &scene, &p, 48, 40).unwrap(),
            sl.render(&ctx, &scene, &p, 48, 40).unwrap(),
        ));
    }
    for (a, b, what) in [
        (&images[0].0, &images[1].0, "ray march"),
        (&images[0].1, &images[1].1, "slices"),
    ] {
        let e = compare(a, b);
        // f32 rounding of the texture coordinates and of the weights, over ~100 samples.
        assert!(
            e.mean_abs < 1e-5 && e.max_abs < 1e-3,
            "{what}: texture filter vs shader filter {e:?}"
        );
        assert!(a.pixels.iter().any(|q| q[0] > 0.05), "{what}: the image is not blank");
    }
}

/// On a CPU device a classification table of up to `LUT_UNIFORM_ENTRIES` goes in a uniform
/// buffer (a gather on lavapipe, where a storage-buffer load is a loop over the lanes): the same
/// table, so the same pixels as from the storage buffer, for 1D, separable and 2D tables and the
/// pre-classified orders; a table too large for it stays in the storage buffer.
#[test]
fn the_classification_table_in_a_uniform_buffer_changes_no_pixel() {
    let Some(ctx) = device() else { return };
    let v = open("synth:tissue-bone:24");
    let mut on = RayMarcher::new();
    let mut off = RayMarcher::new();
    off.lut_uniform = false;
    let mut uniform = 0;
    for p in variants() {
        let Ok(f) = Features::of(&p) else { continue };
        if f.has("MODEL_PATH") {
            continue; // Monte Carlo: compared statistically elsewhere
        }
        let scene = Scene::new(&v, 0, &p, 24, 20);
        let (lo, hi) = scene.value_range();
        let table = volstudio::gpu::ClassTable::of(&p, lo, hi);
        let used = volstudio::gpu::lut_uniform(&ctx, &table);
        assert_eq!(
            used,
            ctx.adapter_info.device_type == wgpu::DeviceType::Cpu
                && table.entries.len() <= volstudio::gpu::LUT_UNIFORM_ENTRIES,
            "{} entries",
            table.entries.len()
        );
        uniform += used as usize;
        let a = on.render(&ctx, &scene, &p, 24, 20).unwrap();
        let b = off.render(&ctx, &scene, &p, 24, 20).unwrap();
        assert!(
            a.pixels
                .iter()
                .flatten()
                .zip(b.pixels.iter().flatten())
                .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())),
            "{:?}: the uniform buffer's table changed pixels",
            f.0
        );
    }
    if ctx.adapter_info.device_type == wgpu::DeviceType::Cpu {
        assert!(
            uniform > 30,
            "only {uniform} variants put the table in the uniform buffer"
        );
    }
    // A table of more entries than fit stays in the storage buffer.
    let mut p = RenderParams::default();
    p.quality.lut_size = volstudio::gpu::LUT_UNIFORM_ENTRIES + 1;
    assert!(!volstudio::gpu::lut_uniform(
        &ctx,
        &volstudio::gpu::ClassTable::of(&p, 0.0, 1.0)
    ));
}

#[test]
fn skipping_empty_bricks_changes_no_pixel() {
    let Some(ctx) = device() else { return };
    // Two scenes where most bricks are empty: tissue and bone with the tissue transparent, and a
    // slab of ones in zeros whose faces sit one voxel past a brick boundary, so that the first
    // sample after an empty brick already counts (a skip that goes one sample too far shows).
    // Every compositing order, classification, both projections and jitter: skipping must leave
    // each pixel as it was (the same samples are taken, less those that add exactly nothing).
    let tissue = open("synth:tissue-bone:40");
    let n = 32;
    let slab: Vec<f32> = (0..n * n * n)
        .map(|i| {
            if (9..=22).contains(&(i % n)) && (5..=26).contains(&(i / n % n)) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let mut slab = Volume::new("slab", [n; 3], 1, volstudio::volume::VoxelData::F32(slab));
    slab.update_stats();
    let ramp = |lo: f64, peak: f64| {
        vec![
            volstudio::transfer::OpacityPoint {
                value: 0.0,
                opacity: 0.0,
            },
            volstudio::transfer::OpacityPoint {
                value: lo,
                opacity: 0.0,
            },
            volstudio::transfer::OpacityPoint {
                value: 1.0,
                opacity: peak,
            },
        ]
    };
    // One with skipping, one without, and one skipping with the occupancy bits in a storage
    // buffer (on a CPU device the first has them in a uniform buffer, `skip_uniform`), each
    // keeping its pipelines across the variants.
    let mut marchers = [RayMarcher::new(), RayMarcher::new(), RayMarcher::new()];
    marchers[1].skip_empty = false;
    marchers[2].skip_uniform = false;
    let cpu_device = ctx.adapter_info.device_type == wgpu::DeviceType::Cpu;
    assert_eq!(volstudio::gpu::skip_uniform(&ctx, 125), cpu_device);
    assert!(
        !volstudio::gpu::skip_uniform(&ctx, volstudio::gpu::SKIP_UNIFORM_WORDS * 32 + 1),
        "more bricks than the uniform buffer holds"
    );
    // Brick k's flag is bit k % 32 of word k / 32.
    assert_eq!(
        volstudio::gpu::occupancy_bits(&[
            1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1
        ]),
        vec![0x8000_0009, 1]
    );
    let mut count = 0;
    // The slab is faint, so that what lies behind it (in either direction) shows.
    for (v, opacity) in [(&tissue, ramp(0.8, 0.6)), (&slab, ramp(0.05, 0.05))] {
        let orders = variants().into_iter().flat_map(|p| {
            let mut q = p.clone();
            q.optics.compositing = Compositing::BackToFront;
            [p, q]
        });
        for (i, mut p) in orders.enumerate() {
            if !volstudio::gpu::skip_applies(&Features::of(&p).unwrap()) {
                continue;
            }
            p.transfer.one_d.opacity = opacity.clone();
            if p.transfer.one_d.gradient_opacity.is_some() {
                p.transfer.one_d.gradient_opacity = Some(vec![
                    volstudio::transfer::OpacityPoint {
                        value: 0.0,
                        opacity: 0.5,
                    },
                    volstudio::transfer::OpacityPoint {
                        value: 0.5,
                        opacity: 1.0,
                    },
                ]);
            }
            // A 2D function with the same empty range: a box and a triangle over the top values.
            use volstudio::transfer::{Widget, WidgetShape};
            let lo = opacity[1].value;
            p.transfer.two_d.widgets = vec![
                Widget {
                    shape: WidgetShape::Box {
                        value_min: lo,
                        value_max: 1.0,
                        gradient_min: 0.0,
                        gradient_max: 1.0,
                    },
                    color: [0.9, 0.4, 0.2],
                    opacity: opacity[2].opacity * 0.5,
                },
                Widget {
                    shape: WidgetShape::Triangle {
                        value: 1.0,
                        half_width: 1.0 - lo,
                        gradient_min: 0.0,
                        gradient_max: 0.5,
                    },
                    color: [0.2, 0.5, 1.0],
                    opacity: opacity[2].opacity,
                },
            ];
            p.camera.distance = 4.0;
            // All round, so that rays cross the slab's faces both ways along each axis.
            p.camera.azimuth_deg = 45.0 * (i / 2 % 8) as f64;
            // Grey, so that absorption-only images are not black on black.
            p.background = [0.5, 0.5, 0.5];
            p.quality.jitter = i % 2 == 0;
            if i % 3 == 0 {
                p.camera.projection = Projection::Orthographic;
            }
            let scene = Scene::new(v, 0, &p, 40, 36);
            let images: Vec<_> = marchers
                .iter_mut()
                .map(|rm| rm.render(&ctx, &scene, &p, 40, 36).unwrap())
                .collect();
            let e = compare(&images[0], &images[1]);
            // The same samples in the same order: equal up to the f32 rounding of a skipped
            // brick's exit parameter, which cannot move a sample that counts.
            assert!(
                e.max_abs < 1e-6,
                "{} variant {i}: skipping changed the image: {e:?}",
                v.name
            );
            // The same bits from either buffer.
            assert!(
                images[0]
                    .pixels
                    .iter()
                    .flatten()
                    .zip(images[2].pixels.iter().flatten())
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{} variant {i}: the uniform buffer's occupancy changed pixels",
                v.name
            );
            assert!(
                images[0].pixels.iter().any(|q| (q[0] - 0.5).abs() > 0.02),
                "{} variant {i}: nothing but background",
                v.name
            );
            count += 1;
        }
    }
    assert!(count >= 40, "only {count} variants skip");
}

fn open(spec: &str) -> Volume {
    load(spec, &LoadOptions::default()).unwrap().reoriented_to_ras()
}

/// Compares GPU and CPU images; on failure writes both and their difference under target/.
fn check(ctx: &GpuContext, rm: &mut RayMarcher, v: &Volume, p: &RenderParams, name: &str, mean_tol: f64, p99_tol: f64) {
    let (w, h) = (32, 32);
    let scene = Scene::new(v, 0, p, w, h);
    let gpu = rm.render(ctx, &scene, p, w, h).unwrap();
    let cpu = cpu_render(v, 0, p, w, h);
    assert_images_close(&gpu, &cpu, name, mean_tol, p99_tol);
}

/// Asserts a GPU image within `mean_tol` and `p99_tol` of the reference; on failure writes both
/// and their difference (×10) under target/gpu-test-failures.
fn assert_images_close(
    gpu: &volstudio::render::Image,
    cpu: &volstudio::render::Image,
    name: &str,
    mean_tol: f64,
    p99_tol: f64,
) {
    let (w, h) = (gpu.width, gpu.height);
    assert!(gpu.is_finite(), "{name}: NaN on the GPU");
    let first = cpu.pixels[0];
    assert!(
        cpu.pixels
            .iter()
            .any(|q| (0..3).any(|k| (q[k] - first[k]).abs() > 1e-3)),
        "{name}: the reference image is empty"
    );
    let e = compare(&gpu, &cpu);
    eprintln!(
        "{name}: mean |Δ| {:.2e}, p99 {:.2e}, max {:.2e}",
        e.mean_abs, e.p99, e.max_abs
    );
    if e.mean_abs > mean_tol || e.p99 > p99_tol {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/gpu-test-failures");
        std::fs::create_dir_all(&dir).ok();
        let diff = volstudio::render::Image {
            width: w,
            height: h,
            pixels: gpu
                .pixels
                .iter()
                .zip(&cpu.pixels)
                .map(|(a, b)| {
                    [
                        (a[0] - b[0]).abs() * 10.0,
                        (a[1] - b[1]).abs() * 10.0,
                        (a[2] - b[2]).abs() * 10.0,
                        1.0,
                    ]
                })
                .collect(),
        };
        for (img, suffix) in [(gpu, "gpu"), (cpu, "cpu"), (&diff, "diff-x10")] {
            img.save_png(&dir.join(format!("{name}-{suffix}.png")), &[]).ok();
        }
        panic!(
            "{name}: GPU vs CPU mean |Δ| {:.5} (≤ {mean_tol}), p99 {:.5} (≤ {p99_tol}); images in {}",
            e.mean_abs,
            e.p99,
            dir.display()
        );
    }
}

/// Tolerances, with their reasons: the GPU computes in f32 instead of f64 and accumulates over a
/// few hundred samples (measured here: mean |Δ| ≤ 1e-6, p99 ≤ 1e-5 on lavapipe), and classifies
/// through a 1024-entry LUT interpolated linearly while the CPU evaluates the transfer function
/// exactly (no error for the piecewise-linear ramps used here when their knots fall on entries, at
/// most |TF''|·Δ²/8 otherwise). Smooth transfer functions: mean 2e-5, p99 2e-4 (about 20× the
/// measured worst case).
const MEAN: f64 = 2e-5;
const P99: f64 = 2e-4;

#[test]
fn gpu_matches_the_cpu_reference_for_each_model_term_and_blend_mode() {
    let Some(ctx) = device() else { return };
    let mut rm = RayMarcher::new();
    let v = open("synth:tissue-bone:24");
    let smooth = |p: &mut RenderParams| {
        p.transfer.one_d.color = vec![
            volstudio::transfer::ColorPoint {
                value: 0.0,
                color: [0.2, 0.3, 0.9],
            },
            volstudio::transfer::ColorPoint {
                value: 1.0,
                color: [1.0, 0.8, 0.5],
            },
        ];
        p.transfer.one_d.opacity = vec![
            volstudio::transfer::OpacityPoint {
                value: 0.0,
                opacity: 0.0,
            },
            volstudio::transfer::OpacityPoint {
                value: 1.0,
                opacity: 0.3,
            },
        ];
    };
    for (i, mut p) in variants().into_iter().enumerate() {
        if p.optics.model == OpticalModel::MultipleScattering {
            continue; // Monte Carlo: compared within its noise in `multiple_scattering_on_the_gpu_…`
        }
        smooth(&mut p);
        if p.transfer.one_d.gradient_opacity.is_some() {
            // Opacity rising with |∇f| (knots off the table's entries).
            p.transfer.one_d.gradient_opacity = Some(vec![
                volstudio::transfer::OpacityPoint {
                    value: 0.03,
                    opacity: 0.2,
                },
                volstudio::transfer::OpacityPoint {
                    value: 0.61,
                    opacity: 1.3,
                },
            ]);
        }
        if p.transfer.kind == TransferKind::TwoD {
            // Smooth widgets: Gaussians, and a triangle (piecewise linear) over a wide range.
            use volstudio::transfer::{Widget, WidgetShape};
            p.transfer.two_d.widgets = vec![
                Widget {
                    shape: WidgetShape::Gaussian {
                        value: 0.35,
                        gradient: 0.3,
                        sigma_value: 0.15,
                        sigma_gradient: 0.25,
                    },
                    color: [0.9, 0.4, 0.2],
                    opacity: 0.25,
                },
                Widget {
                    shape: WidgetShape::Gaussian {
                        value: 0.8,
                        gradient: 0.1,
                        sigma_value: 0.2,
                        sigma_gradient: 0.4,
                    },
                    color: [0.2, 0.5, 1.0],
                    opacity: 0.2,
                },
                Widget {
                    shape: WidgetShape::Triangle {
                        value: 0.6,
                        half_width: 0.5,
                        gradient_min: 0.0,
                        gradient_max: 1.0,
                    },
                    color: [0.3, 0.9, 0.3],
                    opacity: 0.15,
                },
            ];
        }
        p.camera.distance = 5.0;
        p.optics.isovalue = 0.6;
        // Grey, so that absorption-only images are not black on black.
        p.background = [0.5, 0.5, 0.5];
        if p.optics.classification == Classification::PreIntegrated {
            // The table resolves the transfer function to 1/255 of the range where the CPU
            // integrates it exactly (SPEC §4). Measured with midpoint cells: mean 4e-6, p99 2e-5
            // (emission–absorption); emission only adds every segment's error unattenuated: mean
            // 1.5e-5, p99 3e-4. Allowed: mean 5e-5, p99 1e-3 (a table of entries at the grid
            // values instead of the cells' midpoints gives p99 7e-3).
            check(
                &ctx,
                &mut rm,
                &v,
                &p,
                &format!("variant-{i}-{:?}-preintegrated", p.optics.model),
                5e-5,
                1e-3,
            );
            continue;
        }
        let name = format!(
            "variant-{i}-{:?}-{:?}-{:?}-{:?}",
            p.optics.model, p.optics.classification, p.quality.reconstruction, p.shading.model
        );
        check(&ctx, &mut rm, &v, &p, &name, MEAN, P99);
    }
}

/// A 1D table of `n` cells from entry `base` read at x ∈ [0, 1] as the shader's `knotted`
/// (shaders/raymarch.wgsl) reads it, from the layout `gpu::knotted` and `ClassTable` document,
/// in f64.
fn read_table(t: &volstudio::gpu::ClassTable, base: usize, n: usize, x: f64) -> [f64; 4] {
    let e = &t.entries;
    let x = x.clamp(0.0, 1.0) * n as f64;
    let c = (x.floor() as usize).min(n - 1);
    let f = x - c as f64;
    if t.even {
        return std::array::from_fn(|i| {
            e[base + c][i] as f64 + (e[base + c + 1][i] as f64 - e[base + c][i] as f64) * f
        });
    }
    let p = e[base + 2 * n + 1 + c / 4][c % 4] as f64;
    let knot = base + n + 1 + c;
    let (a, b, s) = if f < p {
        (base + c, knot, f / p)
    } else {
        (knot, base + c + 1, (f - p) / (1.0 - p).max(1e-6))
    };
    let s = s.clamp(0.0, 1.0);
    std::array::from_fn(|i| e[a][i] as f64 + (e[b][i] as f64 - e[a][i] as f64) * s)
}

/// The largest difference between a 1D table's read and the transfer function over [lo, hi]:
/// at 20 001 even values, at every knot and a hair either side of it.
fn table_error(t: &volstudio::gpu::ClassTable, tf: &volstudio::transfer::TransferFunction1D, lo: f64, hi: f64) -> f64 {
    let knots = tf
        .opacity
        .iter()
        .map(|k| k.value)
        .chain(tf.color.iter().map(|k| k.value));
    let xs: Vec<f64> = (0..=20000)
        .map(|i| lo + (hi - lo) * i as f64 / 20000.0)
        .chain(knots.flat_map(|k| [k - 1e-9, k, k + 1e-9]))
        .filter(|v| *v >= lo && *v <= hi)
        .collect();
    let mut worst = 0.0f64;
    for v in xs {
        let got = read_table(t, 0, t.nv, (v - lo) / (hi - lo));
        let (c, a) = tf.eval(v);
        for (g, w) in got.iter().zip([c[0], c[1], c[2], a]) {
            worst = worst.max((g - w).abs());
        }
    }
    worst
}

#[test]
fn the_classification_table_is_exact_at_every_knot_of_the_transfer_function() {
    use volstudio::gpu::{aligned_cells, knotted_len, table_cells, ClassTable, LUT_UNIFORM_ENTRIES, MAX_LUT_CELLS};
    use volstudio::transfer::{ColorPoint, ColorSpace, OpacityPoint};
    // The default preset: Shepp–Logan's regions sit at its knots 0.005 apart over a range of 2.
    // An evenly spaced table read linearly cuts the corner at each knot (27 235 entries, 64 across
    // that gap, measured 45.9 dB on the 256³ phantom). Its knots are multiples of 0.005 and its
    // gradient-opacity knots of 1/255, so 1200 and 510 cells put them all on cell boundaries: the
    // even table reads the function to f32 rounding everywhere, and fits the uniform buffer.
    let p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/default.json"
    )))
    .unwrap()
    .preset
    .params;
    let tf = &p.transfer.one_d;
    let (lo, hi) = (0.0, 2.0);
    let t = ClassTable::of(&p, lo, hi);
    assert!(
        t.separable && t.even && t.nv == 1200 && t.ng == 510,
        "{} + {} cells",
        t.nv,
        t.ng
    );
    assert_eq!(t.entries.len(), t.nv + 1 + t.ng + 1);
    assert!(t.entries.len() <= LUT_UNIFORM_ENTRIES, "{} entries", t.entries.len());
    let e = table_error(&t, tf, lo, hi);
    assert!(e < 1e-6, "the default's table is off by {e}");
    // The same number of entries evenly spaced misses the lesions' opacity at 1.03 by 6e-3.
    let even = tf.bake(lo, hi, t.entries.len());
    let x = (1.03 - lo) / (hi - lo) * (even.len() - 1) as f64;
    let i = x.floor() as usize;
    let read = even[i][3] as f64 + (even[i + 1][3] as f64 - even[i][3] as f64) * (x - i as f64);
    assert!(
        (read - tf.eval(1.03).1).abs() > 1e-3,
        "an even table read {read} at 1.03"
    );
    // γ(|∇f|), in the α of the second table, at its knots and between.
    let base = t.len_of(t.nv);
    for g in (0..=1000)
        .map(|i| i as f64 / 1000.0)
        .chain([10.0 / 255.0, 31.0 / 255.0])
    {
        let got = read_table(&t, base, t.ng, g)[3];
        assert!((got - tf.gradient_factor(g)).abs() < 1e-6, "γ({g}) = {got}");
    }
    // Occupancy's per-entry opacity bounds the product α(v)·γ(g) over each cell: the largest
    // γ is 1.
    let vo = t.value_opacity();
    assert_eq!(vo.len(), t.nv + 1);
    for i in 0..=200_000 {
        let v = lo + (hi - lo) * i as f64 / 200_000.0;
        let c = (((v - lo) / (hi - lo) * t.nv as f64).floor() as usize).min(t.nv - 1);
        let a = tf.eval(v).1;
        assert!(
            a <= vo[c][3].max(vo[c + 1][3]) as f64 + 1e-6,
            "α({v}) = {a} over cell {c}'s {:?}",
            (vo[c][3], vo[c + 1][3])
        );
    }
    // Knots anywhere (a user's dragged points): random values, steps one cell wide, knots on the
    // cells' boundaries and outside the range; RGB and α both exact.
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..40 {
        let (lo, hi) = (-1000.0 + 10.0 * case as f64, 3071.0);
        let mut values: Vec<f64> = (0..3 + case % 9)
            .map(|_| lo - 100.0 + (hi - lo + 200.0) * rnd())
            .collect();
        if case % 4 == 0 {
            let w = values[0];
            values.push(w + (hi - lo) / 1024.0); // exactly one cell of the preset's size apart
            values.push(lo + (hi - lo) * 0.25); // on a boundary
        }
        values.sort_by(f64::total_cmp);
        let mut q = RenderParams::default();
        q.transfer.one_d.opacity = values
            .iter()
            .map(|&v| OpacityPoint {
                value: v,
                opacity: rnd(),
            })
            .collect();
        q.transfer.one_d.color = values
            .iter()
            .rev()
            .step_by(2)
            .map(|&v| ColorPoint {
                value: v + 1.5,
                color: [rnd(), rnd(), rnd()],
            })
            .rev()
            .collect();
        let t = ClassTable::of(&q, lo, hi);
        assert!(
            !t.even && t.entries.len() == knotted_len(t.nv),
            "case {case}: {} cells, even: {}",
            t.nv,
            t.even
        );
        let e = table_error(&t, &q.transfer.one_d, lo, hi);
        assert!(e < 1e-5, "case {case}: off by {e} with knots {values:?}");
        // The same knots moved onto boundaries of 1024 cells: an even table.
        for k in q.transfer.one_d.opacity.iter_mut() {
            k.value = lo + ((k.value - lo) / (hi - lo) * 1024.0).round() / 1024.0 * (hi - lo);
        }
        for k in q.transfer.one_d.color.iter_mut() {
            k.value = lo + ((k.value - lo) / (hi - lo) * 512.0).round() / 512.0 * (hi - lo);
        }
        q.transfer.one_d.opacity.dedup_by(|a, b| a.value == b.value);
        q.transfer.one_d.color.dedup_by(|a, b| a.value == b.value);
        let t = ClassTable::of(&q, lo, hi);
        assert!(t.even && t.nv == 1024, "case {case}: {} cells, even: {}", t.nv, t.even);
        let e = table_error(&t, &q.transfer.one_d, lo, hi);
        assert!(e < 1e-5, "case {case}, even: off by {e}");
    }
    assert_eq!(
        aligned_cells(&[0.5, 0.985, 1.035, 1.7, 2.0, -1.0], 0.0, 2.0, 1024, 2048),
        Some(1200)
    );
    assert_eq!(aligned_cells(&[0.5, 0.9851], 0.0, 2.0, 1024, 2048), None);
    // CIELAB colour is curved between knots: read linearly between 1024 cells it is still close.
    let mut q = RenderParams::default();
    q.transfer.one_d.color_space = ColorSpace::Lab;
    q.transfer.one_d.color = vec![
        ColorPoint {
            value: 0.0,
            color: [0.0, 0.0, 1.0],
        },
        ColorPoint {
            value: 1.0,
            color: [1.0, 1.0, 0.0],
        },
    ];
    let e = table_error(&ClassTable::of(&q, 0.0, 1.0), &q.transfer.one_d, 0.0, 1.0);
    assert!(e < 1e-4, "CIELAB read off by {e}");
    // Cells: at least the preset's, no cell two knots; extreme ranges and gaps capped, never
    // overflowing; knots outside the range or repeated, and NaN, do not count.
    // (2 / 0.005 is 400 and a little in f64, and one cell more.)
    assert_eq!(
        table_cells([0.5, 1.02, 1.03, 1.035, 1.7].into_iter(), 0.0, 2.0, 16),
        402
    );
    assert_eq!(table_cells([0.0, 1.0, 2.0, 2.0, 9.0].into_iter(), 0.0, 2.0, 1024), 1024);
    assert_eq!(table_cells([0.0, 1e-300].into_iter(), 0.0, 1e300, 2), MAX_LUT_CELLS);
    assert_eq!(table_cells([f64::NAN, 0.5].into_iter(), 0.0, 1.0, 16), 16);
    // The largest lut_size a preset may set is honoured.
    let mut q = RenderParams::default();
    q.quality.lut_size = MAX_LUT_CELLS;
    assert_eq!(ClassTable::of(&q, 0.0, 1.0).nv, MAX_LUT_CELLS);
    // Past the cap a cell keeps the knot farthest from its chord, exact there.
    let mut q = RenderParams::default();
    q.transfer.one_d.opacity = vec![
        OpacityPoint {
            value: 0.5,
            opacity: 0.0,
        },
        OpacityPoint {
            value: 0.5 + 1e-9,
            opacity: 0.01,
        },
        OpacityPoint {
            value: 0.5 + 2e-9,
            opacity: 1.0,
        },
    ];
    let t = ClassTable::of(&q, 0.0, 1.0);
    assert_eq!(t.nv, MAX_LUT_CELLS);
    let at = |v: f64| read_table(&t, 0, t.nv, v)[3];
    assert!(
        at(0.5 + 2e-9) > 0.999 && at(0.5) < 1e-3 && at(0.25) == 0.0 && at(0.75) == 1.0,
        "{} {} {}",
        at(0.5),
        at(0.5 + 2e-9),
        at(0.75)
    );
}

#[test]
fn gpu_matches_the_cpu_reference_on_every_preset_it_supports() {
    let Some(ctx) = device() else { return };
    let mut rm = RayMarcher::new();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    let mut count = 0;
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for f in files {
        let p = Preset::load(&f).unwrap().preset;
        // Monte Carlo presets are compared statistically (`multiple_scattering_on_the_gpu_…`).
        if Features::of(&p.params).is_err() || p.params.optics.model == OpticalModel::MultipleScattering {
            continue;
        }
        let Some(spec) = p.volume.as_deref().and_then(|s| s.strip_prefix("synth:")) else {
            continue;
        };
        let v = open(&format!("synth:{}:32", spec.split(':').next().unwrap()));
        // Presets use sharp transfer functions (Shepp–Logan's features 0.01 wide over a range of 2;
        // thin skull ramps). The GPU's knotted table is exact at every knot (`gpu::knotted`); a
        // fixed 1024 entries evenly spaced cut the corners of those features, and the default
        // measured mean 2.3e-3, p99 5.5e-2 (28 dB against the converged reference at 460×250,
        // where the CPU reached 54 dB). With 64 entries across the narrowest gap the largest were
        // the default's, mean 1.6e-4 and p99 4.4e-3; knotted, the default measures mean 4e-7 and
        // p99 1.2e-5. The largest now are MinIP's mean 1.6e-4 (one pixel whose minimum sits on a
        // feature edge, 0.3 off) and the pre-integrated preset's p99 3.1e-3 (its own table, over
        // 256 values). Allowed: mean 3e-4, p99 6e-3.
        check(
            &ctx,
            &mut rm,
            &v,
            &p.params,
            f.file_stem().unwrap().to_str().unwrap(),
            3e-4,
            6e-3,
        );
        count += 1;
    }
    assert!(count >= 15, "only {count} presets ran on the GPU");
}

/// The studio compiles the previews' shader variant while idle after a full frame (a software
/// GPU compiles at the first dispatch: the first preview after start took 0.21–0.35 s with a cold
/// shader cache, 20–50 ms warmed) by rendering the preview's parameters at a few pixels through
/// the full frame's scene: that must build the very pipeline the previews then use, whatever
/// their size and step.
#[test]
fn a_tiny_frame_of_the_previews_parameters_builds_the_previews_pipeline() {
    let Some(ctx) = device() else { return };
    let v = open("synth:shepp-logan:32");
    let preset = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/default.json"
    )))
    .unwrap()
    .preset;
    let mut rm = RayMarcher::new();
    let mut scene = Scene::new(&v, 0, &preset.params, 64, 48);
    rm.render(&ctx, &scene, &preset.params, 64, 48).unwrap();
    assert_eq!(rm.pipelines_built(), 1);
    let warm = volstudio::ui::preview_preset(&preset, preset.params.quality.step_voxels);
    rm.render(
        &ctx,
        &scene,
        &warm.params,
        volstudio::ui::WARM_SIZE,
        volstudio::ui::WARM_SIZE,
    )
    .unwrap();
    assert_eq!(
        rm.pipelines_built(),
        2,
        "the preview's variant is the full frame's (jitter is on in the default)"
    );
    for (step, w, h) in [(1.0, 16, 12), (2.7, 23, 12), (4.0, 8, 8)] {
        let p = volstudio::ui::preview_preset(&preset, step).params;
        scene.set_camera_keeping_halos(&p.camera, w, h);
        let img = rm.render(&ctx, &scene, &p, w, h).unwrap();
        assert!(img.is_finite());
        assert_eq!(
            rm.pipelines_built(),
            2,
            "a preview at step {step}, {w} × {h} needed another pipeline"
        );
    }
}

#[test]
fn large_images_render_in_tiles() {
    let Some(ctx) = device() else { return };
    let v = open("synth:sphere:16");
    let p = RenderParams::default();
    let (w, h) = (volstudio::gpu::MAX_TILE + 37, 40);
    let scene = Scene::new(&v, 0, &p, w, h);
    let img = RayMarcher::new().render(&ctx, &scene, &p, w, h).unwrap();
    let cpu = cpu_render(&v, 0, &p, w, h);
    let e = compare(&img, &cpu);
    assert!(e.mean_abs < MEAN && e.p99 < P99, "tiled render differs: {e:?}");
}

#[test]
fn every_slicing_variant_parses_and_validates() {
    let mut count = 0;
    for p in variants() {
        match compose::slices_features(&p) {
            Ok(f) => {
                for hw in [false, true] {
                    let src = compose::slices_source(&f.clone().with("HW_FILTER", hw).with("LUT_EVEN", hw));
                    assert!(
                        !src.contains("@compute"),
                        "the slicer's shader carries the ray marcher's entry point"
                    );
                    validate(&src);
                }
                count += 1;
            }
            Err(e) => assert!(
                e.to_string().contains("slicing renderer"),
                "refused without naming the renderer: {e}"
            ),
        }
    }
    assert!(count > 15, "only {count} slicing variants");
}

/// The slicer samples on view-aligned planes, the ray marcher and the reference along each ray,
/// so at one step their images differ by sampling error, not by a bug. The oracle: against a
/// converged CPU reference (step 1/8 voxel), the slicer at the ray marcher's step is about as
/// accurate as the ray marcher (within 2× its mean error plus the 16-bit target's rounding,
/// 2⁻¹¹ relative), for every model, classification, term and both compositing orders.
#[test]
fn slicing_is_as_accurate_as_ray_marching() {
    let Some(ctx) = device() else { return };
    let (mut rm, mut sl) = (RayMarcher::new(), volstudio::gpu::slicer::Slicer::new());
    let v = open("synth:tissue-bone:24");
    let (w, h) = (40, 40);
    let mut count = 0;
    for (i, mut p) in variants().into_iter().enumerate() {
        if compose::slices_features(&p).is_err() {
            continue;
        }
        p.camera.distance = 5.0;
        p.background = [0.5, 0.5, 0.5];
        p.quality.step_voxels = 1.0;
        let mut fine = p.clone();
        fine.quality.step_voxels = 0.125;
        fine.quality.jitter = false;
        let reference = cpu_render(&v, 0, &fine, w, h);
        let scene = Scene::new(&v, 0, &p, w, h);
        let marched = rm.render(&ctx, &scene, &p, w, h).unwrap();
        let sliced = sl.render(&ctx, &scene, &p, w, h).unwrap();
        assert!(sliced.is_finite(), "variant {i}: NaN from the slicer");
        let (em, es) = (compare(&marched, &reference), compare(&sliced, &reference));
        eprintln!(
            "slicing variant {i} {:?} {:?}: ray march mean {:.2e} p99 {:.2e}; slices mean {:.2e} p99 {:.2e}",
            p.optics.model, p.optics.compositing, em.mean_abs, em.p99, es.mean_abs, es.p99
        );
        assert!(
            es.mean_abs <= 2.0 * em.mean_abs + 5e-4,
            "variant {i}: slices mean error {:.2e} vs ray march {:.2e}",
            es.mean_abs,
            em.mean_abs
        );
        assert!(
            es.p99 <= 2.0 * em.p99 + 5e-3,
            "variant {i}: slices p99 {:.2e} vs ray march {:.2e}",
            es.p99,
            em.p99
        );
        count += 1;
    }
    assert!(count > 15);
}

/// Absorption through a constant medium: T = (1 − α)^(L/ds0) for a ray that crosses L of the box,
/// whatever the step, exactly where a renderer's segments tile the ray, each counted once: a
/// perspective view at an angle to the box, so that the rays' lengths and the slices' spacing
/// along them vary, at three steps, with and without jitter, through the ray marcher and the
/// slicer (whose slices each stand for the ray half way to their neighbours).
#[test]
fn a_constant_medium_absorbs_exactly_through_both_gpu_renderers_at_every_step() {
    let Some(ctx) = device() else { return };
    let v = open("synth:constant:9");
    let (a, ds0) = (0.05, 0.1);
    let mut p = RenderParams {
        background: [1.0; 3],
        ..Default::default()
    };
    p.camera = Camera {
        azimuth_deg: 30.0,
        elevation_deg: 20.0,
        distance: 4.5,
        ..Default::default()
    };
    p.transfer.one_d.color = vec![volstudio::transfer::ColorPoint {
        value: 0.0,
        color: [0.3, 0.6, 0.9],
    }];
    p.transfer.one_d.opacity = vec![volstudio::transfer::OpacityPoint { value: 0.0, opacity: a }];
    p.transfer.one_d.opacity_unit_distance = ds0;
    p.optics.model = OpticalModel::AbsorptionOnly;
    let (w, h) = (40, 32);
    let (mut rm, mut sl) = (RayMarcher::new(), volstudio::gpu::slicer::Slicer::new());
    let mut inside = 0;
    for step in [0.37, 1.0, 3.0] {
        for jitter in [false, true] {
            p.quality.step_voxels = step;
            p.quality.jitter = jitter;
            let scene = Scene::new(&v, 0, &p, w, h);
            let marched = rm.render(&ctx, &scene, &p, w, h).unwrap();
            let sliced = sl.render(&ctx, &scene, &p, w, h).unwrap();
            let (mut worst_m, mut worst_s) = (0.0f64, 0.0f64);
            for py in 0..h {
                for px in 0..w {
                    let (o, d) = scene.view().ray(px as f64, py as f64, w, h);
                    let len = volstudio::render::camera::intersect_box(o, d, scene.half_extents())
                        .map_or(0.0, |(t0, t1)| t1 - t0);
                    inside += (len > 0.1) as usize;
                    let want = (1.0 - a).powf(len / ds0);
                    worst_m = worst_m.max((marched.pixels[px + w * py][0] - want).abs());
                    // The slices are ds apart in depth, ds / cos θ along this ray: a ray that
                    // crosses the box between two of them meets none (the proxy geometry's limit).
                    let along = scene.step() / (0..3).map(|k| d[k] * scene.view().forward[k]).sum::<f64>();
                    if len > 1.05 * along {
                        worst_s = worst_s.max((sliced.pixels[px + w * py][0] - want).abs());
                    }
                }
            }
            // The ray marcher in f32: a product of up to ~100 factors (measured max 1.3e-6). The
            // slicer blends into an Rgba16Float target, 2⁻¹¹ relative a blend over up to ~100
            // slices (measured max 4.0e-3 at step 0.37, 1e-3 at 3). The faults this test found
            // were larger: the jittered ray marcher lost its part of the ray before the first
            // jittered sample (3e-3 at step 0.37, over the tolerance of 1e-5); the slicer lost up
            // to a segment at every ray's entry before its slices stood for the ray around them
            // (1.5e-2), and counted half a segment twice or not at all where a plane cut the ray
            // at the box's surface (3.6e-2 and 1e-1).
            assert!(
                worst_m < 1e-5,
                "ray march, step {step}, jitter {jitter}: max |T − (1 − α)^(L/ds0)| = {worst_m:e}"
            );
            assert!(
                worst_s < 6e-3,
                "slices, step {step}, jitter {jitter}: max |T − (1 − α)^(L/ds0)| = {worst_s:e}"
            );
            eprintln!("constant medium, step {step}, jitter {jitter}: ray march max error {worst_m:.1e}, slices {worst_s:.1e}");
        }
    }
    assert!(inside > 6 * w * h / 4, "too few rays cross the box: {inside}");
}

#[test]
fn slicing_orders_agree_and_tiles_join() {
    let Some(ctx) = device() else { return };
    let v = open("synth:tissue-bone:24");
    let mut p = RenderParams::default();
    p.camera.distance = 5.0;
    let p = p;
    let mut sl = volstudio::gpu::slicer::Slicer::new();
    let (w, h) = (volstudio::gpu::MAX_TILE + 21, 30);
    let scene = Scene::new(&v, 0, &p, w, h);
    let ftb = sl.render(&ctx, &scene, &p, w, h).unwrap();
    let mut pb = p.clone();
    pb.optics.compositing = Compositing::BackToFront;
    let btf = sl.render(&ctx, &Scene::new(&v, 0, &pb, w, h), &pb, w, h).unwrap();
    // The same slices blended in the two orders: equal up to the 16-bit target's rounding, 2⁻¹¹
    // relative per blend, accumulated differently over the ~80 slices of a ray (measured: max
    // 5e-3, mean 1e-5).
    let e = compare(&ftb, &btf);
    assert!(
        e.max_abs < 1.5e-2 && e.mean_abs < 1e-4,
        "front-to-back vs back-to-front slicing: {e:?}"
    );
    // Tiles join: the tiled image equals the ray marcher's within the sampling difference.
    let marched = RayMarcher::new().render(&ctx, &scene, &p, w, h).unwrap();
    let e = compare(&btf, &marched);
    assert!(e.mean_abs < 2e-2, "tiled slices vs ray march: {e:?}");
    // No slice proxy is lost at the tile seam: columns either side of it match the ray marcher.
    let seam = volstudio::gpu::MAX_TILE;
    for y in 0..h {
        for x in [seam - 1, seam] {
            let (a, b) = (btf.pixels[x + w * y], marched.pixels[x + w * y]);
            assert!(
                (0..3).all(|k| (a[k] - b[k]).abs() < 0.1),
                "seam pixel ({x},{y}): {a:?} vs {b:?}"
            );
        }
    }
}

#[test]
fn extreme_cases_render_finite_images_on_the_gpu() {
    let Some(ctx) = device() else { return };
    let mut rm = RayMarcher::new();
    let report = volstudio::render::stress::run(1000, 200, 4, Some((&ctx, &mut rm)));
    eprintln!("GPU stress: {report:?}");
    assert!(report.failures.is_empty(), "{:#?}", report.failures);
    assert!(report.gpu_rendered > 20, "too few cases reached the GPU: {report:?}");
}

#[test]
fn a_feature_off_composes_the_shader_of_a_build_without_it() {
    // The feature-cost benchmark's premise, checked for every switchable feature: the variant
    // with the feature off is byte for byte the shader composed from a source with the feature's
    // code deleted (and that source no longer mentions it).
    for (name, label, set) in compose::switchable() {
        let mut p = RenderParams::default();
        set(&mut p, false);
        let f = Features::of(&p).unwrap();
        let stripped = compose::strip_feature(compose::RAYMARCH_WGSL, name);
        assert!(
            !stripped.contains(&format!("#if {name}")),
            "{label}: still in the stripped source"
        );
        assert_eq!(
            compose::raymarch_source(&f),
            compose::raymarch_source_without(&f, name),
            "{label}: off ≠ built without"
        );
        set(&mut p, true);
        let on = Features::of(&p).unwrap();
        assert_ne!(
            compose::raymarch_source(&on),
            compose::raymarch_source_without(&on, name),
            "{label}: on must differ from without"
        );
        validate(&compose::raymarch_source_without(&on, name));
    }
}

/// The tissue-and-bone phantom as i16 codes with a CT-like rescale (slope 0.5, intercept −1024).
fn ct_like_i16(tb: &Volume) -> Volume {
    let codes: Vec<i16> = (0..tb.voxel_count())
        .map(|i| (tb.data.get_f64(i) * 4000.0 - 1000.0).round() as i16)
        .collect();
    let mut ct = Volume::new("i16", tb.dims, 1, volstudio::volume::VoxelData::I16(codes));
    ct.spacing = tb.spacing;
    ct.value_scale = 0.5;
    ct.value_offset = -1024.0;
    ct.update_stats();
    ct
}

#[test]
fn eight_and_sixteen_bit_volumes_upload_in_their_own_width_with_the_same_image() {
    let Some(mut ctx) = device() else { return };
    // u8 as stored (Marschner–Lobb quantised), and i16 with a CT-like rescale (slope 0.5,
    // intercept −1024) of the tissue-and-bone phantom.
    let ml = open("synth:marschner-lobb-u8:32");
    let tb = open("synth:tissue-bone:32");
    let ct = ct_like_i16(&tb);
    let mut native_seen = 0;
    // With the shader's own filter (as on hardware with 8-bit filter weights) and with the
    // texture units' where this device has them exact on f32: a narrow format is used only where
    // its filter is exact too (lavapipe filters 8-bit textures in fixed point).
    let hw = ctx.exact_filtering;
    for exact in [false, hw] {
        ctx.exact_filtering = exact;
        for (v, bits) in [(&ml, 8), (&ct, 16)] {
            let narrow = if bits == 8 {
                wgpu::TextureFormat::R8Unorm
            } else {
                wgpu::TextureFormat::R16Unorm
            };
            let available = bits == 8 || ctx.norm16;
            let filter_ok = !exact
                || if bits == 8 {
                    ctx.exact_unorm.0
                } else {
                    ctx.exact_unorm.1
                };
            let want = if available && filter_ok {
                narrow
            } else {
                wgpu::TextureFormat::R32Float
            };
            for p in [RenderParams::default(), {
                let mut p = RenderParams::default();
                p.shading.model = ShadingModel::BlinnPhong;
                p.optics.classification = Classification::PreOpacityWeighted;
                p
            }] {
                let (lo, hi) = (v.stats.min, v.stats.max);
                let mut p = p;
                // A smooth ramp over the data range, in data units.
                p.transfer.one_d.opacity = vec![
                    volstudio::transfer::OpacityPoint {
                        value: lo,
                        opacity: 0.0,
                    },
                    volstudio::transfer::OpacityPoint {
                        value: hi,
                        opacity: 0.4,
                    },
                ];
                p.transfer.one_d.color = vec![
                    volstudio::transfer::ColorPoint {
                        value: lo,
                        color: [0.1, 0.2, 0.9],
                    },
                    volstudio::transfer::ColorPoint {
                        value: hi,
                        color: [1.0, 0.9, 0.3],
                    },
                ];
                p.camera.distance = 5.0;
                let scene = Scene::new(v, 0, &p, 40, 32);
                assert_eq!(
                    volstudio::gpu::values_format(&ctx, &scene, false),
                    want,
                    "{} (texture filter {exact})",
                    v.name
                );
                native_seen += usize::from(want == narrow);
                let mut native = RayMarcher::new();
                let mut wide = RayMarcher::new();
                wide.volumes.force_f32 = true;
                let a = native.render(&ctx, &scene, &p, 40, 32).unwrap();
                let b = wide.render(&ctx, &scene, &p, 40, 32).unwrap();
                let e = compare(&a, &b);
                // The texel is code/255 (or /65535) in f32, mapped back to data units: rounding
                // of 1e-7 relative, far below a LUT entry.
                assert!(
                    e.mean_abs < 1e-6 && e.max_abs < 1e-4,
                    "{} {:?} (texture filter {exact}): native vs f32 upload {e:?}",
                    v.name,
                    p.optics.classification
                );
                assert!(
                    a.pixels.iter().any(|q| q[0] > 0.05),
                    "{}: the image is not blank",
                    v.name
                );
                // And both match the CPU reference.
                let cpu = cpu_render(v, 0, &p, 40, 32);
                assert!(
                    compare(&a, &cpu).mean_abs < 2e-5,
                    "{}: vs CPU {:?}",
                    v.name,
                    compare(&a, &cpu)
                );
            }
        }
    }
    assert!(
        native_seen >= 2,
        "8-bit samples always have a narrow path with the shader's filter"
    );
}

#[test]
fn the_packed_values_buffer_renders_as_the_values_texture_for_every_width() {
    use volstudio::gpu::PackedUse;
    let Some(mut ctx) = device() else { return };
    let ml = open("synth:marschner-lobb-u8:32");
    let tb = open("synth:tissue-bone:32");
    let ct = ct_like_i16(&tb);
    // An axis two voxels thick: one cell, whose far face has weight 1.
    let thin_codes: Vec<u8> = (0..24 * 2 * 16).map(|i| ((i * 37) % 251) as u8).collect();
    let mut thin = Volume::new("thin u8", [24, 2, 16], 1, volstudio::volume::VoxelData::U8(thin_codes));
    thin.update_stats();
    // A single image, one voxel thick: a slab one spacing deep (it had no box at all).
    let flat_codes: Vec<u8> = (0..24 * 20).map(|i| ((i * 29) % 239) as u8).collect();
    let mut flat = Volume::new(
        "single image u8",
        [24, 20, 1],
        1,
        volstudio::volume::VoxelData::U8(flat_codes),
    );
    flat.update_stats();
    let mut widths_seen = std::collections::BTreeSet::new();
    for (v, bits) in [(&ml, 8), (&ct, 16), (&tb, 32), (&thin, 8), (&flat, 8)] {
        let mut base = RenderParams::default();
        let (lo, hi) = (v.stats.min, v.stats.max);
        // Transparent a little above the minimum: at the minimum itself, where air lies, f32 and
        // f64 rounding would decide which samples a projection counts.
        let start = lo + 0.05 * (hi - lo);
        base.transfer.one_d.opacity = vec![
            volstudio::transfer::OpacityPoint {
                value: start,
                opacity: 0.0,
            },
            volstudio::transfer::OpacityPoint {
                value: hi,
                opacity: 0.6,
            },
        ];
        base.transfer.one_d.color = vec![
            volstudio::transfer::ColorPoint {
                value: lo,
                color: [0.1, 0.2, 0.9],
            },
            volstudio::transfer::ColorPoint {
                value: hi,
                color: [1.0, 0.9, 0.3],
            },
        ];
        base.camera.distance = 4.0;
        base.camera.elevation_deg = 35.0;
        base.camera.azimuth_deg = 40.0;
        let mut cases = vec![base.clone()];
        for model in [OpticalModel::Mip, OpticalModel::Isosurface] {
            let mut p = base.clone();
            p.optics.model = model;
            p.optics.isovalue = 0.5 * (lo + hi);
            cases.push(p);
        }
        let mut p = base.clone();
        p.optics.classification = Classification::PreIntegrated;
        cases.push(p.clone());
        p.shading.model = ShadingModel::BlinnPhong;
        cases.push(p);
        for p in &cases {
            let scene = Scene::new(v, 0, p, 40, 32);
            assert_eq!(volstudio::gpu::packed_values_bits(&scene, false), bits, "{}", v.name);
            let f = Features::of(p).unwrap();
            let mut images = Vec::new();
            for use_ in [PackedUse::Never, PackedUse::Always] {
                ctx.packed_values = use_;
                assert_eq!(
                    volstudio::gpu::packed_applies(&ctx, &scene, &f, false),
                    use_ == PackedUse::Always,
                    "{}",
                    v.name
                );
                images.push(RayMarcher::new().render(&ctx, &scene, p, 40, 32).unwrap());
            }
            widths_seen.insert(bits);
            let e = compare(&images[1], &images[0]);
            // Both interpolate the same samples in f32 (the buffer the integer codes, mapped
            // afterwards): rounding of 1e-7 relative, far below a LUT entry; the isosurface's
            // bisection may settle one f32 step apart.
            assert!(
                e.mean_abs < 2e-6 && e.max_abs < 2e-3,
                "{} {:?}: packed buffer vs texture {e:?}",
                v.name,
                p.optics.model
            );
            assert!(
                images[1].pixels.iter().any(|q| q[0].max(q[1]).max(q[2]) > 0.05),
                "{} {:?}: the image is not blank",
                v.name,
                p.optics.model
            );
            let cpu = cpu_render(v, 0, p, 40, 32);
            let c = compare(&images[1], &cpu);
            assert!(
                c.mean_abs < 1e-4,
                "{} {:?} {:?}: packed buffer vs CPU {c:?}",
                v.name,
                p.optics.model,
                p.optics.classification
            );
        }
    }
    assert_eq!(widths_seen.len(), 3);
    // By default a CPU device packs 8-bit volumes only (where it measured faster); hardware never.
    let fresh = GpuContext::new().unwrap();
    let forced = std::env::var("VOLSTUDIO_FILTER")
        .unwrap_or_default()
        .to_ascii_lowercase();
    let want = match forced.as_str() {
        "packed" => PackedUse::Always,
        "texture" | "manual" => PackedUse::Never,
        _ if fresh.adapter_info.device_type == wgpu::DeviceType::Cpu => PackedUse::EightBit,
        _ => PackedUse::Never,
    };
    assert_eq!(fresh.packed_values, want);
}

#[test]
fn timestamp_queries_time_the_ray_marcher_where_the_device_has_them() {
    let Some(ctx) = device() else { return };
    let v = open("synth:sphere:24");
    let p = RenderParams::default();
    let scene = Scene::new(&v, 0, &p, 64, 64);
    let mut rm = RayMarcher::new();
    let t = std::time::Instant::now();
    rm.render(&ctx, &scene, &p, 64, 64).unwrap();
    let wall = t.elapsed().as_secs_f64();
    match rm.last_gpu_seconds {
        Some(g) => assert!(g > 0.0 && g <= wall, "GPU time {g} s within the frame's {wall} s"),
        None => assert!(
            !ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY),
            "the device has timestamp queries, yet no GPU time"
        ),
    }
}

#[test]
fn a_volume_over_the_3d_texture_limit_is_refused_by_name_not_a_panic() {
    let Some(ctx) = device() else { return };
    let limit = ctx.device.limits().max_texture_dimension_3d as usize;
    let n = 2 * 2 * (limit + 1);
    let mut v = Volume::new(
        "tall",
        [2, 2, limit + 1],
        1,
        volstudio::volume::VoxelData::F32((0..n).map(|i| (i % 7) as f32).collect()),
    );
    v.update_stats();
    let p = RenderParams::default();
    let scene = Scene::new(&v, 0, &p, 8, 8);
    let e = RayMarcher::new()
        .render(&ctx, &scene, &p, 8, 8)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains(&format!("at most {limit}")) && e.contains(&format!("{}", limit + 1)),
        "{e}"
    );
    let e = volstudio::gpu::slicer::Slicer::new()
        .render(&ctx, &scene, &p, 8, 8)
        .unwrap_err()
        .to_string();
    assert!(e.contains(&format!("at most {limit}")), "{e}");
}

#[test]
fn a_volume_over_the_3d_texture_limit_is_drawn_downsampled_with_a_notice_close_to_the_reference() {
    let Some(ctx) = device() else { return };
    let limit = ctx.device.limits().max_texture_dimension_3d as usize;
    // A slab (limit + 300) samples deep over a cube, smooth along z (four periods): the GPU draws
    // it on `limit` samples; the CPU reference draws every one.
    let dims = [12, 12, limit + 300];
    let h = 2.0 / (dims[2] - 1) as f64;
    let mut data = Vec::with_capacity(dims.iter().product());
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let r = ((x as f64 - 5.5).powi(2) + (y as f64 - 5.5).powi(2)).sqrt() / 5.5;
                data.push(
                    ((0.5 + 0.4 * (4.0 * std::f64::consts::PI * z as f64 * h).sin()) * (1.0 - r).max(0.0)) as f32,
                );
            }
        }
    }
    let mut v = Volume::new("deep", dims, 1, volstudio::volume::VoxelData::F32(data));
    v.spacing = [2.0 / 11.0, 2.0 / 11.0, h];
    v.origin = [-1.0; 3];
    v.update_stats();
    let mut p = RenderParams::default();
    p.camera.azimuth_deg = 90.0;
    p.camera.elevation_deg = 0.0;
    let (gpu, notice) = volstudio::gpu::render(&v, 0, &p, 48, 48).unwrap();
    let notice = notice.expect("a notice of the downsampling");
    assert!(
        notice.contains(&format!("limit of {limit}"))
            && notice.contains(&format!("{}", limit + 300))
            && notice.contains(&format!("12 × 12 × {limit}")),
        "{notice}"
    );
    let cpu = cpu_render(&v, 0, &p, 48, 48);
    // The tent prefilter lowers a sinusoid of k periods over n samples by about
    // (π k / n)² / 3 of its amplitude at a spacing n/limit larger: a few 1e-5 of a level here;
    // the bounds are those of a plain GPU-vs-reference scene, widened ten times for it.
    assert_images_close(&gpu, &cpu, "downsampled", 2e-4, 2e-3);
    assert!(gpu.pixels.iter().any(|q| q[0] > 0.05), "the slab is drawn");
}

/// Per channel, the largest |mean(a − b)| over blocks of `block` × `block` pixels in units of the
/// block's standard error (the spread of its pixels' differences / √pixels).
fn worst_block_z(a: &volstudio::render::Image, b: &volstudio::render::Image, block: usize) -> f64 {
    let mut worst = 0.0f64;
    for by in (0..a.height).step_by(block) {
        for bx in (0..a.width).step_by(block) {
            for c in 0..3 {
                let d: Vec<f64> = (by..(by + block).min(a.height))
                    .flat_map(|y| (bx..(bx + block).min(a.width)).map(move |x| (x, y)))
                    .map(|(x, y)| a.pixels[x + a.width * y][c] - b.pixels[x + a.width * y][c])
                    .collect();
                let n = d.len() as f64;
                let mean = d.iter().sum::<f64>() / n;
                let var = d.iter().map(|q| (q - mean) * (q - mean)).sum::<f64>() / (n - 1.0);
                // A floor of 1e-4 levels: a block where both are (nearly) noiseless background.
                worst = worst.max(mean.abs() / ((var / n).sqrt() + 1e-4));
            }
        }
    }
    worst
}

#[test]
fn multiple_scattering_on_the_gpu_agrees_with_the_reference_within_its_monte_carlo_noise() {
    let Some(ctx) = device() else { return };
    // The preset's torus (HG g = 0.6, albedo, every bounce) and variants: isotropic with a
    // transparent background (coverage), a back-scattering phase function, and one bounce.
    // The two renderers draw different random numbers, so their images differ by noise alone:
    // per block of 4 × 4 pixels at 64 samples, the mean difference must be within 5 standard
    // errors of that block's own spread (the images are deterministic, so this cannot flake; a
    // biased estimator — a wrong albedo, phase draw, majorant or bounce count — moves whole
    // regions by many standard errors).
    let base = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/optics-multiple-scattering.json"
    )))
    .unwrap()
    .preset
    .params;
    let v = open("synth:torus:32");
    let mut cases = Vec::new();
    cases.push(("preset", base.clone()));
    let mut p = base.clone();
    p.optics.phase = volstudio::optics::phase::Phase::Isotropic;
    p.transparent_background = true;
    cases.push(("isotropic-transparent", p));
    let mut p = base.clone();
    p.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g: -0.5 };
    p.optics.max_bounces = 1;
    cases.push(("back-scattering-one-bounce", p));
    let mut rm = RayMarcher::new();
    for (name, mut p) in cases {
        p.optics.samples_per_pixel = 64;
        let (w, h) = (32, 32);
        let scene = Scene::new(&v, 0, &p, w, h);
        let gpu = rm.render(&ctx, &scene, &p, w, h).unwrap();
        let cpu = cpu_render(&v, 0, &p, w, h);
        assert!(gpu.is_finite(), "{name}: NaN on the GPU");
        let z = worst_block_z(&gpu, &cpu, 4);
        let e = compare(&gpu, &cpu);
        eprintln!(
            "{name}: worst block {z:.2} standard errors; mean |Δ| {:.3e}, p99 {:.3e}",
            e.mean_abs, e.p99
        );
        assert!(
            z < 5.0,
            "{name}: GPU vs CPU multiple scattering differ by {z:.1} standard errors in a block ({e:?})"
        );
        assert!(cpu.pixels.iter().any(|q| q[0] > 0.05), "{name}: the torus is drawn");
        if p.transparent_background {
            assert!(
                gpu.pixels.iter().any(|q| q[3] > 0.2 && q[3] < 0.999) && gpu.pixels[0][3] == 0.0,
                "{name}: coverage as alpha"
            );
        }
    }
}

#[test]
fn multiple_scattering_accumulates_in_passes_and_stops_when_asked() {
    let Some(ctx) = device() else { return };
    let mut p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/optics-multiple-scattering.json"
    )))
    .unwrap()
    .preset
    .params;
    p.optics.samples_per_pixel = 11;
    assert_eq!(
        volstudio::gpu::path_passes(11),
        vec![(0, 1), (1, 1), (2, 2), (4, 4), (8, 3)]
    );
    let v = open("synth:torus:24");
    let scene = Scene::new(&v, 0, &p, 24, 24);
    let mut rm = RayMarcher::new();
    let whole = rm.render(&ctx, &scene, &p, 24, 24).unwrap();
    let mut seen = Vec::new();
    let mut images = Vec::new();
    let all = rm
        .render_progressive(&ctx, &scene, &p, 24, 24, &mut |img, done| {
            seen.push(done);
            images.push(img.clone());
            true
        })
        .unwrap();
    assert_eq!(seen, vec![1, 2, 4, 8, 11]);
    assert_eq!(all.pixels, whole.pixels, "passes are deterministic");
    // Two samples are the mean of the first two one-sample passes, up to f32 sums.
    for k in 0..whole.pixels.len() {
        for c in 0..3 {
            let expect = 0.5 * (images[0].pixels[k][c] + (2.0 * images[1].pixels[k][c] - images[0].pixels[k][c]));
            assert!((images[1].pixels[k][c] - expect).abs() < 1e-5);
        }
    }
    let mut calls = 0;
    let early = rm
        .render_progressive(&ctx, &scene, &p, 24, 24, &mut |_, done| {
            calls += 1;
            done < 2
        })
        .unwrap();
    assert_eq!(calls, 2, "stopped after the pass that returned false");
    assert_eq!(early.pixels, images[1].pixels, "the image of the samples so far");
    // More samples, less noise: the 11-sample image is closer to a converged reference than one sample.
    let mut q = p.clone();
    q.optics.samples_per_pixel = 256;
    let reference = cpu_render(&v, 0, &q, 24, 24);
    assert!(compare(&all, &reference).rmse < 0.6 * compare(&images[0], &reference).rmse);
}

/// Draws `display` over a `w`×`h` target of `format` cleared to `under` (in the target's own
/// encoding) and reads it back.
fn draw_display(
    ctx: &GpuContext,
    display: &volstudio::gpu::display::ImageDisplay,
    format: wgpu::TextureFormat,
    w: u32,
    h: u32,
    under: f64,
) -> Vec<u8> {
    let target = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        view_formats: &[],
    });
    let view = target.create_view(&Default::default());
    let row = (4 * w).div_ceil(256) * 256;
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: None,
        size: (row * h) as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut e = ctx.device.create_command_encoder(&Default::default());
    {
        let clear = wgpu::Color {
            r: under,
            g: under,
            b: under,
            a: 1.0,
        };
        let mut pass = e.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                resolve_target: None,
                depth_slice: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(clear),
                    store: wgpu::StoreOp::Store,
                },
            })],
            ..Default::default()
        });
        display.draw(&mut pass);
    }
    e.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &target,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
    ctx.queue.submit([e.finish()]);
    buffer.slice(..).map_async(wgpu::MapMode::Read, |_| {});
    ctx.device.poll(wgpu::PollType::wait_indefinitely()).unwrap();
    let data = buffer.slice(..).get_mapped_range().expect("the mapped readback");
    (0..h as usize)
        .flat_map(|y| data[y * row as usize..y * row as usize + 4 * w as usize].to_vec())
        .collect()
}

/// The studio's viewport on the window is drawn by a pipeline of its own (`gpu::display`, on
/// lavapipe 6× cheaper than egui's shader). It must show what egui showed: the same texels, the
/// image exactly at its own size, a transparent background blended over the panel, and a preview
/// scaled up smoothly.
#[test]
fn the_viewport_display_shows_the_image_as_egui_did() {
    use volstudio::gpu::display::{premultiplied_rgba8, ImageDisplay};
    validate(volstudio::gpu::display::DISPLAY_WGSL);
    // Opaque colours, partial coverage and a transparent background.
    let (w, h) = (37usize, 23usize);
    let mut img = volstudio::render::Image {
        width: w,
        height: h,
        pixels: vec![[0.0; 4]; w * h],
    };
    for (i, p) in img.pixels.iter_mut().enumerate() {
        let (x, y) = ((i % w) as f64 / w as f64, (i / w) as f64 / h as f64);
        let a = if i % 3 == 0 {
            1.0
        } else if i % 3 == 1 {
            0.5 * x
        } else {
            0.0
        };
        *p = [a * x, a * y, a * (1.0 - x), a];
    }
    let rgba = premultiplied_rgba8(&img);
    let egui_texels: Vec<u8> = eframe::egui::ColorImage::from_rgba_unmultiplied([w, h], &img.to_rgba8())
        .pixels
        .iter()
        .flat_map(|c| c.to_array())
        .collect();
    assert_eq!(rgba, egui_texels, "the texels of egui's own texture");
    let Some(ctx) = device() else { return };
    let mut display = ImageDisplay::new(&ctx.device, wgpu::TextureFormat::Rgba8Unorm);
    assert!(
        draw_display(&ctx, &display, wgpu::TextureFormat::Rgba8Unorm, 8, 8, 0.25)
            .chunks(4)
            .all(|p| p == [64, 64, 64, 255]),
        "nothing before an image"
    );
    display.upload(&ctx.device, &ctx.queue, 7, w as u32, h as u32, &rgba);
    assert_eq!(display.serial(), Some(7));
    // At its own size: premultiplied over the grey beneath, to within rounding (1 of 255).
    let shown = draw_display(
        &ctx,
        &display,
        wgpu::TextureFormat::Rgba8Unorm,
        w as u32,
        h as u32,
        0.25,
    );
    let mut worst = 0i32;
    for (s, t) in shown.chunks(4).zip(rgba.chunks(4)) {
        let a = t[3] as f64 / 255.0;
        for c in 0..3 {
            let want = t[c] as f64 + 64.0 * (1.0 - a);
            worst = worst.max((s[c] as f64 - want).abs().round() as i32);
        }
    }
    assert!(worst <= 1, "the image at its own size differs by {worst} of 255");
    // A preview scaled 4×: bilinear, so between two texels' values and nowhere a block edge.
    let opaque: Vec<u8> = (0..w * h)
        .flat_map(|i| [((i % w) * 255 / (w - 1)) as u8, 0, 0, 255])
        .collect();
    display.upload(&ctx.device, &ctx.queue, 8, w as u32, h as u32, &opaque);
    let big = draw_display(
        &ctx,
        &display,
        wgpu::TextureFormat::Rgba8Unorm,
        4 * w as u32,
        4 * h as u32,
        0.0,
    );
    let reds: Vec<i32> = big[..16 * w].chunks(4).map(|p| p[0] as i32).collect();
    assert!(
        reds.windows(2).all(|d| d[1] >= d[0] && d[1] - d[0] <= 4),
        "a smooth ramp, not steps of 7: {reds:?}"
    );
    // The same serial again is not uploaded again (the window repaints without new images).
    display.upload(&ctx.device, &ctx.queue, 8, w as u32, h as u32, &rgba);
    assert_eq!(
        draw_display(
            &ctx,
            &display,
            wgpu::TextureFormat::Rgba8Unorm,
            4 * w as u32,
            4 * h as u32,
            0.0
        ),
        big
    );
    // An sRGB framebuffer (where a window offers no other): decoded in the shader and encoded on
    // store, an opaque image comes back as it went in, to within rounding.
    let srgb = wgpu::TextureFormat::Rgba8UnormSrgb;
    let mut display = ImageDisplay::new(&ctx.device, srgb);
    display.upload(&ctx.device, &ctx.queue, 1, w as u32, h as u32, &opaque);
    let shown = draw_display(&ctx, &display, srgb, w as u32, h as u32, 0.0);
    let worst = shown
        .iter()
        .zip(&opaque)
        .map(|(a, b)| (*a as i32 - *b as i32).abs())
        .max()
        .unwrap();
    assert!(worst <= 1, "on an sRGB framebuffer the image differs by {worst} of 255");
}
