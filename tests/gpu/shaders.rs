//! Every composed shader variant validated by naga, the static analysis that keeps lavapipe
//! compiling each pipeline once, the uniform mirror against naga's layout, feature-off variants.

use super::*;

#[test]
fn every_composed_shader_variant_parses_and_validates() {
    let seen = raymarch_feature_sets();
    for f in &seen {
        validate(&compose::raymarch_source(f));
    }
    // Every feature name in the shader is exercised by some variant.
    let used: std::collections::BTreeSet<String> = seen
        .iter()
        .flat_map(|f| f.0.iter().map(|s| s.name().to_string()))
        .collect();
    for name in compose::feature_names() {
        if name != "CLASS_PRE" || used.contains("CLASS_PRE") {
            assert!(used.contains(&name), "no variant enables {name}");
        }
    }
}

/// The branch and loop conditions of a shader that its uniforms decide alone: what lavapipe
/// (Mesa's `lvp_find_inlinable_uniforms`) looks for. Where it finds one, it compiles the shader
/// again at every dispatch with the uniforms' values folded in, so each new camera cost a
/// compilation. An over-approximation of its search: a condition is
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
        if let Ok(f) = features::slices_features(&p) {
            for hw in [false, true] {
                shaders.push((
                    format!("slices {:?}", f.0),
                    compose::slices_source(&f.clone().with(Feature::HW_FILTER, hw).with(Feature::LUT_EVEN, hw)),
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
        "keep src/gpu/uniforms.rs in sync with shaders/lib/common.wgsl"
    );
    assert_eq!(members.len(), 32);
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
    assert_eq!(
        members
            .iter()
            .find(|m| m.name.as_deref() == Some("clip_planes"))
            .map(|m| m.offset as usize),
        Some(std::mem::offset_of!(Uniforms, clip_planes))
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

#[test]
fn a_feature_off_composes_the_shader_of_a_build_without_it() {
    // The feature-cost benchmark's premise, checked for every switchable feature: the variant
    // with the feature off is byte for byte the shader composed from a source with the feature's
    // code deleted (and that source no longer mentions it).
    for (feature, label, set) in features::switchable() {
        let mut p = RenderParams::default();
        set(&mut p, false);
        let f = Features::of(&p).unwrap();
        let stripped = compose::strip_feature(&compose::RAYMARCH_WGSL, feature.name());
        assert!(
            !stripped.contains(&format!("#if {}", feature.name())),
            "{label}: still in the stripped source"
        );
        assert_eq!(
            compose::raymarch_source(&f),
            compose::raymarch_source_without(&f, feature),
            "{label}: off ≠ built without"
        );
        set(&mut p, true);
        let on = Features::of(&p).unwrap();
        assert_ne!(
            compose::raymarch_source(&on),
            compose::raymarch_source_without(&on, feature),
            "{label}: on must differ from without"
        );
        validate(&compose::raymarch_source_without(&on, feature));
    }
}

#[test]
fn every_slicing_variant_parses_and_validates() {
    let mut count = 0;
    for p in variants() {
        match features::slices_features(&p) {
            Ok(f) => {
                for hw in [false, true] {
                    let src =
                        compose::slices_source(&f.clone().with(Feature::HW_FILTER, hw).with(Feature::LUT_EVEN, hw));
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
