//! Bricked volumes on the device: a volume over the GPU's 3D-texture limit or its memory budget
//! is drawn at full resolution through a brick pool. The volume is cut into bricks of `B³` voxels;
//! each brick the frame shows occupies a slot of `(B + 2·POOL_HALO)³` texels in pool textures
//! (values, and gradients and halos where the frame uses them), its halo holding the neighbours'
//! voxels, so every reconstruction stays within the slot of its point's brick. A page table gives
//! each level-0 brick's slot (`texel_point` in shaders/lib/sample.wgsl). Bricks the transfer
//! function leaves empty are never uploaded: they share one slot of a value it maps to zero
//! opacity. Where the pool cannot hold every occupied brick, a level of detail is chosen: bricks
//! of the volume averaged 2^L to a voxel, refined where their voxels cover the most pixels, as
//! the budget allows ([`choose`]); the report says which level each part shows.

use super::features::{Feature, Features};
use super::*;
use crate::render::scene::Scene;
use crate::volume::bricks::BrickGrid;
use glam::DVec3;
use rayon::prelude::*;
use std::collections::{BinaryHeap, HashMap, HashSet};

/// Texels of a slot's halo on each side: a trilinear sample reads one voxel past its cell and a
/// tricubic one two, so two serve every reconstruction (and the texture filter).
pub const POOL_HALO: usize = 2;

/// Entries of the page table in a uniform buffer (`BRICKED_UNIFORM`): 64 KiB, a header and
/// 4095 bricks (a volume of 540 × 540 × 2700 voxels in bricks of 60³).
pub const PAGES_UNIFORM_VECS: usize = 4096;

/// Whether a page table of `bricks` bricks goes in a uniform buffer on `ctx`: where it fits, on a
/// CPU device (lavapipe), as [`skip_uniform`] decides for the occupancy bits.
pub fn pages_uniform(ctx: &GpuContext, bricks: usize) -> bool {
    ctx.adapter_info.device_type == wgpu::DeviceType::Cpu
        && bricks < PAGES_UNIFORM_VECS
        && ctx.device.limits().max_uniform_buffer_binding_size as usize >= PAGES_UNIFORM_VECS * 16
}

/// The GPU memory the volume textures may take where `VOLSTUDIO_GPU_BUDGET_MIB` sets none, on a
/// CPU device (lavapipe, whose textures are in the machine's RAM) and on a hardware GPU (wgpu
/// does not say how much memory it has: a quarter of a 16 GiB card, half of an 8 GiB one).
pub const DEFAULT_BUDGET_MIB: u64 = 2048;
pub const DEFAULT_GPU_BUDGET_MIB: u64 = 4096;

/// A slot's edge in texels for a device whose 3D textures hold `limit` texels a side: 64 (bricks
/// of 60³, 21 % of the pool in halos) where the pool can be four slots a side or more, else 32
/// (bricks of 28³), else 16.
pub fn slot_edge(limit: usize) -> usize {
    if limit >= 256 {
        64
    } else if limit >= 128 {
        32
    } else {
        16
    }
}

/// Bytes a voxel of the values texture takes in `format`.
fn texel_bytes(format: wgpu::TextureFormat) -> usize {
    match format {
        wgpu::TextureFormat::R8Unorm => 1,
        wgpu::TextureFormat::R16Unorm => 2,
        _ => 4,
    }
}

/// Bytes of the volume textures a frame of features `f` needs per voxel, values in `format`.
pub fn bytes_per_voxel(f: &Features, format: wgpu::TextureFormat) -> u64 {
    (texel_bytes(format) + if f.has(Feature::GRADIENTS) { 16 } else { 0 } + if f.has(Feature::HALOS) { 4 } else { 0 })
        as u64
}

/// Whether a frame of `f` draws `scene` through the brick pool: where the volume is over the 3D
/// texture limit on some axis, or its textures over the memory budget, or where asked (`force`).
pub fn wants_bricks(ctx: &GpuContext, scene: &Scene, f: &Features, format: wgpu::TextureFormat, force: bool) -> bool {
    let limit = ctx.texture_limit_3d();
    let voxels: usize = scene.dims().iter().product();
    force
        || scene.stream().is_some()
        || scene.dims().iter().any(|&d| d > limit)
        || voxels as u64 * bytes_per_voxel(f, format) > ctx.gpu_budget_bytes()
}

/// One level of the pyramid: the volume averaged 2^L to a voxel (level 0 is the scene's own
/// samples, not copied; a streamed scene's levels hold no samples, [`level_block`] makes the
/// bricks it uploads), and per brick the range of the level-0 data it covers.
struct Level {
    dims: [usize; 3],
    values: Vec<f32>,
    grads: Vec<[f32; 3]>,
    grid: BrickGrid,
}

/// Halves a field of `dims` voxels: each voxel of the result averages the (up to) 2³ voxels it
/// covers.
fn halve<const N: usize>(src: &[[f32; N]], dims: [usize; 3]) -> (Vec<[f32; N]>, [usize; 3]) {
    let nd = dims.map(|d| d.div_ceil(2));
    let out = (0..nd[0] * nd[1] * nd[2])
        .into_par_iter()
        .map(|i| {
            let c = [i % nd[0], (i / nd[0]) % nd[1], i / (nd[0] * nd[1])];
            let mut sum = [0f64; N];
            let mut n = 0usize;
            for z in 2 * c[2]..(2 * c[2] + 2).min(dims[2]) {
                for y in 2 * c[1]..(2 * c[1] + 2).min(dims[1]) {
                    for x in 2 * c[0]..(2 * c[0] + 2).min(dims[0]) {
                        let s = &src[x + dims[0] * (y + dims[1] * z)];
                        for k in 0..N {
                            sum[k] += s[k] as f64;
                        }
                        n += 1;
                    }
                }
            }
            sum.map(|s| (s / n as f64) as f32)
        })
        .collect();
    (out, nd)
}

/// The ranges of the bricks of a level whose children (the level below, `child`) have theirs:
/// the union of the up to 2³ children's, so a brick is empty exactly where all the level-0 data it
/// covers is.
fn union_grid(child: &BrickGrid, dims: [usize; 3]) -> BrickGrid {
    let b = child.brick;
    let bricks = BrickGrid::bricks_per_axis(dims, b);
    let cb = child.bricks;
    let ranges = (0..bricks[0] * bricks[1] * bricks[2])
        .map(|i| {
            let c = [i % bricks[0], (i / bricks[0]) % bricks[1], i / (bricks[0] * bricks[1])];
            let mut r = [f32::INFINITY, f32::NEG_INFINITY];
            for z in 2 * c[2]..(2 * c[2] + 2).min(cb[2]) {
                for y in 2 * c[1]..(2 * c[1] + 2).min(cb[1]) {
                    for x in 2 * c[0]..(2 * c[0] + 2).min(cb[0]) {
                        let q = child.ranges[x + cb[0] * (y + cb[1] * z)];
                        r = [r[0].min(q[0]), r[1].max(q[1])];
                    }
                }
            }
            r
        })
        .collect();
    BrickGrid {
        brick: b,
        halo: child.halo,
        bricks,
        ranges,
    }
}

/// A node of the pyramid: (level, brick index in that level's grid, x fastest).
pub type Node = (usize, usize);

/// The bricks a frame shows: every occupied level-0 brick where at most `capacity` are, else a
/// cover of the occupied part by bricks of several levels, at most `capacity` of them. It starts
/// from the occupied bricks of the coarsest level (`occupied.len() − 1`) and, in decreasing
/// `priority` (a brick's pixels per voxel on screen), replaces a brick by its occupied children
/// where the capacity allows. `occupied[l]` flags the bricks of level l over its grid `bricks[l]`.
/// `None` where even the coarsest level's occupied bricks are more than the capacity.
pub fn choose(
    occupied: &[Vec<bool>],
    bricks: &[[usize; 3]],
    capacity: usize,
    priority: impl Fn(Node) -> f64,
) -> Option<Vec<Node>> {
    let all = |l: usize| -> Vec<Node> {
        (0..occupied[l].len())
            .filter(|&i| occupied[l][i])
            .map(|i| (l, i))
            .collect()
    };
    let level0 = all(0);
    if level0.len() <= capacity {
        return Some(level0);
    }
    let top = occupied.len() - 1;
    let mut chosen: HashSet<Node> = all(top).into_iter().collect();
    if chosen.len() > capacity {
        return None;
    }
    #[derive(PartialEq)]
    struct Ranked(f64, Node);
    impl Eq for Ranked {}
    impl PartialOrd for Ranked {
        fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Ranked {
        fn cmp(&self, o: &Self) -> std::cmp::Ordering {
            // The larger priority first; ties by the lower level and index, so the choice is
            // the same on every run.
            self.0.total_cmp(&o.0).then_with(|| o.1.cmp(&self.1))
        }
    }
    let mut heap: BinaryHeap<Ranked> = chosen
        .iter()
        .filter(|n| n.0 > 0)
        .map(|&n| Ranked(priority(n), n))
        .collect();
    let mut used = chosen.len();
    while let Some(Ranked(_, (l, i))) = heap.pop() {
        let g = bricks[l];
        let c = [i % g[0], (i / g[0]) % g[1], i / (g[0] * g[1])];
        let cg = bricks[l - 1];
        let mut kids = Vec::with_capacity(8);
        for z in 2 * c[2]..(2 * c[2] + 2).min(cg[2]) {
            for y in 2 * c[1]..(2 * c[1] + 2).min(cg[1]) {
                for x in 2 * c[0]..(2 * c[0] + 2).min(cg[0]) {
                    let k = x + cg[0] * (y + cg[1] * z);
                    if occupied[l - 1][k] {
                        kids.push((l - 1, k));
                    }
                }
            }
        }
        if used + kids.len() <= capacity + 1 {
            used = used + kids.len() - 1;
            chosen.remove(&(l, i));
            for k in kids {
                chosen.insert(k);
                if k.0 > 0 {
                    heap.push(Ranked(priority(k), k));
                }
            }
        }
    }
    let mut v: Vec<Node> = chosen.into_iter().collect();
    v.sort_unstable();
    Some(v)
}

/// [`BrickReport::level_of`] of a brick left out as empty.
pub const EMPTY: u8 = u8::MAX;

/// What a bricked frame shows: the bricking, and how many level-0 bricks each level covers.
#[derive(Clone, Debug, PartialEq)]
pub struct BrickReport {
    /// Voxels per brick edge.
    pub brick: usize,
    /// Level-0 bricks per axis.
    pub bricks: [usize; 3],
    /// Level-0 bricks left empty by the transfer function (never uploaded).
    pub empty: usize,
    /// Per level L, the level-0 bricks shown at level L (averaged 2^L to a voxel).
    pub shown: Vec<usize>,
    /// Per level-0 brick (x fastest), the level it shows at; [`EMPTY`] where it is left out.
    pub level_of: Vec<u8>,
    /// Slots in the pool and its textures' bytes.
    pub slots: usize,
    pub pool_bytes: u64,
    /// Why the volume is bricked: the limit and the budget it is over.
    pub limit: usize,
    pub budget: u64,
    /// Bricks uploaded for this frame (0 where every one it shows was resident).
    pub uploaded: usize,
}

impl BrickReport {
    /// Whether every occupied brick shows at full resolution.
    pub fn full_resolution(&self) -> bool {
        self.shown.iter().skip(1).all(|&n| n == 0)
    }

    /// A line for the view's header and the CLI: the bricking and the level of each part.
    pub fn line(&self) -> String {
        let total: usize = self.bricks.iter().product();
        let levels = if self.full_resolution() {
            "all at full resolution".to_string()
        } else {
            let parts: Vec<String> = self
                .shown
                .iter()
                .enumerate()
                .filter(|(_, &n)| n > 0)
                .map(|(l, &n)| match l {
                    0 => format!("{n} at full resolution"),
                    _ => format!("{n} at level {l} (1/{} resolution)", 1 << l),
                })
                .collect();
            format!("more than the pool holds, so a level of detail: {}", parts.join(", "))
        };
        format!(
            "bricked: {total} bricks of {b}³ ({empty} empty, not uploaded), {levels}; pool of {} slots, {:.0} MiB (3D texture limit {}, budget {} MiB)",
            self.slots,
            self.pool_bytes as f64 / (1 << 20) as f64,
            self.limit,
            self.budget >> 20,
            b = self.brick,
            empty = self.empty,
        )
    }
}

/// The frame's value that the transfer function (`lut` over [lo, hi], as [`occupancy`] reads it)
/// maps to zero opacity, as it will read back from the values texture (`decode(encode(v))`), for
/// the slot that empty bricks share: the middle of the longest run of transparent entries, or
/// `None` where no value is transparent.
fn transparent_value(lut: &[[f32; 4]], lo: f64, hi: f64, round_trip: impl Fn(f32) -> f32) -> Option<f32> {
    let n = lut.len();
    let transparent = |v: f32| {
        let g = BrickGrid {
            brick: 1,
            halo: 0,
            bricks: [1, 1, 1],
            ranges: vec![[v, v]],
        };
        occupancy(&g, lut, lo, hi)[0] == 0
    };
    let mut runs = Vec::new();
    let mut start = None;
    for k in 0..=n {
        match (k < n && lut[k][3] <= 0.0, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                runs.push((k - s, s, k - 1));
                start = None;
            }
            _ => {}
        }
    }
    runs.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    runs.into_iter().find_map(|(_, a, b)| {
        let t = (a + b) as f64 / 2.0 / (n.max(2) - 1) as f64;
        let v = round_trip((lo + t * (hi - lo)) as f32);
        transparent(v).then_some(v)
    })
}

/// The brick pool of one scene on a device.
pub struct BrickPool {
    /// (scene id, gradients, forced f32): the data the pool was filled from.
    key: (u64, bool, bool),
    brick: usize,
    slot: usize,
    levels: Vec<Level>,
    format: wgpu::TextureFormat,
    /// The pool's slots a side and its textures.
    slots: [usize; 3],
    values: wgpu::Texture,
    grads: Option<wgpu::Texture>,
    halos: Option<wgpu::Texture>,
    /// (level, brick) → slot, for the bricks in the pool; slot 0 is the empty bricks'.
    resident: HashMap<Node, usize>,
    free: Vec<usize>,
    /// The value slot 0 holds.
    empty_value: Option<f32>,
    pages: Option<(wgpu::Buffer, usize, bool)>,
}

impl BrickPool {
    fn capacity(&self) -> usize {
        self.slots.iter().product()
    }

    fn slot_origin(&self, s: usize) -> [usize; 3] {
        let [sx, sy, _] = self.slots;
        [s % sx, (s / sx) % sy, s / (sx * sy)].map(|c| c * self.slot)
    }
}

/// The most slots a pool may have on `ctx` for features `f` with values in `format`: within the
/// 3D texture limit and the budget, and a number of slots a box of slots can have.
fn max_slots(ctx: &GpuContext, f: &Features, format: wgpu::TextureFormat, slot: usize) -> usize {
    let per_axis = ctx.texture_limit_3d() / slot;
    let by_budget = ctx.gpu_budget_bytes() / ((slot.pow(3) as u64) * bytes_per_voxel(f, format));
    let most = per_axis.pow(3).min(by_budget as usize);
    shapes(per_axis)
        .map(|s| s.iter().product::<usize>())
        .filter(|&n| n <= most)
        .max()
        .unwrap_or(0)
}

/// Every box of slots within `per_axis` a side.
fn shapes(per_axis: usize) -> impl Iterator<Item = [usize; 3]> {
    (1..=per_axis).flat_map(move |x| (1..=per_axis).flat_map(move |y| (1..=per_axis).map(move |z| [x, y, z])))
}

/// The smallest box of slots within `per_axis` a side that holds `n` (the squarest of those;
/// `n` at most [`max_slots`], which is such a box's).
fn pool_shape(n: usize, per_axis: usize) -> [usize; 3] {
    shapes(per_axis)
        .filter(|s| s.iter().product::<usize>() >= n)
        .min_by_key(|s| (s.iter().product::<usize>(), s.iter().max().copied()))
        .unwrap_or([per_axis; 3])
}

/// The pool textures and page table of one bricked frame.
pub struct BrickedFrame {
    pub uploaded: Uploaded,
    pub pages: wgpu::Buffer,
    /// Whether `pages` is a uniform buffer (`BRICKED_UNIFORM`).
    pub uniform: bool,
    pub report: BrickReport,
}

/// What a bricked frame needs besides the scene: the features, the value-opacity table over the
/// value range, whether empty bricks may be left out, and the image size (for the footprints).
pub struct BrickRequest<'a> {
    pub features: &'a Features,
    pub lut: &'a [[f32; 4]],
    pub empties: bool,
    pub width: usize,
    pub height: usize,
    pub force_f32: bool,
    /// Whether the page table may go in a uniform buffer where [`pages_uniform`] allows.
    pub uniform: bool,
}

/// Builds, fills and keeps the brick pool of the scene drawn last.
#[derive(Default)]
pub struct Bricks {
    pool: Option<BrickPool>,
}

impl Bricks {
    /// The pool textures, page table and report of a frame of `scene`: the bricks it shows, the
    /// ones not yet in the pool uploaded, the halo field filled where the frame draws halos.
    pub fn frame(&mut self, ctx: &GpuContext, scene: &Scene, r: &BrickRequest) -> Result<BrickedFrame, GpuError> {
        let f = r.features;
        if scene.stream().is_some() && f.has(Feature::HALOS) {
            return Err(GpuError::Unsupported(Unsupported(
                "halos on a volume streamed from its file: the halo field needs the whole volume's gradients in memory; the CPU reference draws it in bricks".into(),
            )));
        }
        let key = (scene.id(), f.has(Feature::GRADIENTS), r.force_f32);
        let limit = ctx.texture_limit_3d();
        let slot = slot_edge(limit);
        let brick = slot - 2 * POOL_HALO;
        let format = values_format(ctx, scene, r.force_f32);
        let value_map = match scene.stored_width() {
            Some(w) if format != wgpu::TextureFormat::R32Float => {
                let (a, b) = w.texel_map();
                (a as f32, b as f32)
            }
            _ => (1.0, 0.0),
        };
        let max = max_slots(ctx, f, format, slot);
        if max < 2 {
            return Err(GpuError::Unsupported(Unsupported(format!(
                "a brick pool on this device: slots of {slot}³ texels at {} bytes a voxel do not fit two in the GPU budget of {} MiB (VOLSTUDIO_GPU_BUDGET_MIB; on a CPU device at most the memory budget, VOLSTUDIO_CPU_BUDGET_MIB) within the 3D texture limit of {limit}; use --renderer cpu",
                bytes_per_voxel(f, format),
                ctx.gpu_budget_bytes() >> 20
            ))));
        }
        if self
            .pool
            .as_ref()
            .is_none_or(|p| p.key != key || p.slot != slot || p.format != format)
        {
            let level0 = Level {
                dims: scene.dims(),
                values: Vec::new(),
                grads: Vec::new(),
                grid: scene.brick_grid(brick, 1),
            };
            self.pool = Some(new_pool(ctx, key, brick, slot, format, f, vec![level0], 2));
        }
        let pool = self.pool.as_mut().expect("made above");
        if f.has(Feature::HALOS) != pool.halos.is_some() {
            pool.halos = f
                .has(Feature::HALOS)
                .then(|| pool_texture(ctx, "brick pool halos", wgpu::TextureFormat::R32Float, pool.slots, slot));
        }
        let (lo, hi) = scene.value_range();
        let round_trip = |v: f32| match scene.stored_width() {
            Some(w) if format != wgpu::TextureFormat::R32Float => {
                let c = w.code(v) as f32 / w.max_code() as f32;
                c * value_map.0 + value_map.1
            }
            _ => v,
        };
        let empty_value = if r.empties {
            transparent_value(r.lut, lo, hi, round_trip)
        } else {
            None
        };
        let occupied_at = |g: &BrickGrid| -> Vec<bool> {
            match empty_value {
                Some(_) => occupancy(g, r.lut, lo, hi).into_iter().map(|o| o != 0).collect(),
                None => vec![true; g.ranges.len()],
            }
        };
        let capacity = max - 1;
        let mut occupied = vec![occupied_at(&pool.levels[0].grid)];
        let n0 = occupied[0].iter().filter(|&&o| o).count();
        if n0 > capacity {
            // The pyramid, up to a level of one brick.
            while pool.levels.last().expect("level 0").dims.iter().any(|&d| d > brick) {
                let last = pool.levels.last().expect("level 0");
                if scene.stream().is_some() {
                    let dims = last.dims.map(|d| d.div_ceil(2));
                    let grid = union_grid(&last.grid, dims);
                    pool.levels.push(Level {
                        dims,
                        values: Vec::new(),
                        grads: Vec::new(),
                        grid,
                    });
                    continue;
                }
                let (values, dims) = if pool.levels.len() == 1 {
                    halve(bytemuck::cast_slice::<f32, [f32; 1]>(scene.values()), last.dims)
                } else {
                    halve(bytemuck::cast_slice::<f32, [f32; 1]>(&last.values), last.dims)
                };
                let grads = match (pool.levels.len(), scene.gradients()) {
                    (_, None) => Vec::new(),
                    (1, Some(g)) => halve(&g.data, last.dims).0,
                    (_, Some(_)) => halve(&last.grads, last.dims).0,
                };
                let grid = union_grid(&last.grid, dims);
                pool.levels.push(Level {
                    dims,
                    values: bytemuck::cast_slice(&values).to_vec(),
                    grads,
                    grid,
                });
            }
            for l in 1..pool.levels.len() {
                let o = occupied_at(&pool.levels[l].grid);
                occupied.push(o);
            }
        }
        let bricks: Vec<[usize; 3]> = pool.levels.iter().map(|l| l.grid.bricks).collect();
        let view = *scene.view();
        let (half, vw) = (scene.half_extents(), scene.voxel_world());
        let dims0 = scene.dims();
        let priority = |(l, i): Node| -> f64 {
            let g = bricks[l];
            let c = [i % g[0], (i / g[0]) % g[1], i / (g[0] * g[1])];
            let span = brick << l;
            let lo = c.map(|k| (k * span) as f64);
            let hi = [0, 1, 2].map(|a| (((c[a] + 1) * span).min(dims0[a]) as f64 - 1.0).max(lo[a]));
            let (mut a, mut b) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for k in 0..8 {
                let p = [0, 1, 2].map(|a| if k >> a & 1 == 1 { hi[a] } else { lo[a] });
                let x = DVec3::new(p[0] * vw.x - half.x, p[1] * vw.y - half.y, p[2] * vw.z - half.z);
                match view.project(x) {
                    Some(q) => {
                        a = [a[0].min(q[0]), a[1].min(q[1])];
                        b = [b[0].max(q[0]), b[1].max(q[1])];
                    }
                    // At or behind the eye: the nearest there is.
                    None => return f64::INFINITY,
                }
            }
            let px = ((b[0] - a[0]) * r.width as f64).max((b[1] - a[1]) * r.height as f64) / 2.0;
            let on_screen = a[0] <= 1.0 && b[0] >= -1.0 && a[1] <= 1.0 && b[1] >= -1.0;
            // Off screen, only shadow and scattered rays see it: refined last.
            px / brick as f64 * if on_screen { 1.0 } else { 1e-6 }
        };
        let chosen = choose(&occupied, &bricks, capacity, priority).ok_or_else(|| {
            GpuError::Unsupported(Unsupported(format!(
                "a brick pool of {capacity} slots cannot hold even the coarsest level of this volume; raise VOLSTUDIO_GPU_BUDGET_MIB or use --renderer cpu"
            )))
        })?;
        // Grow the pool where this frame needs more slots than it has.
        if chosen.len() + 1 > pool.capacity() {
            let want = (chosen.len() + 1 + chosen.len() / 4).min(max);
            let levels = std::mem::take(&mut pool.levels);
            let mut grown = new_pool(ctx, key, brick, slot, format, f, levels, want);
            grown.halos = pool.halos.is_some().then(|| {
                pool_texture(
                    ctx,
                    "brick pool halos",
                    wgpu::TextureFormat::R32Float,
                    grown.slots,
                    slot,
                )
            });
            *pool = grown;
        }
        // Evict what this frame does not show; upload what it shows and the pool lacks.
        let wanted: HashSet<Node> = chosen.iter().copied().collect();
        let gone: Vec<Node> = pool.resident.keys().filter(|n| !wanted.contains(n)).copied().collect();
        for n in gone {
            let s = pool.resident.remove(&n).expect("resident");
            pool.free.push(s);
        }
        let mut uploaded = 0;
        for &n in &chosen {
            if pool.resident.contains_key(&n) {
                continue;
            }
            let s = pool.free.pop().expect("the pool holds every chosen brick");
            upload_brick(ctx, pool, scene, n, s);
            pool.resident.insert(n, s);
            uploaded += 1;
            if uploaded % FLUSH_SLOTS == 0 {
                // The queue stages every write until a submission: flushed now and then, the
                // staging is let go as it goes, not held the size of the whole pool.
                ctx.queue.submit([]);
                let _ = ctx.device.poll(wgpu::PollType::wait_indefinitely());
            }
        }
        if pool.empty_value != empty_value {
            fill_empty_slot(ctx, pool, empty_value.unwrap_or(lo as f32), scene);
            pool.empty_value = empty_value;
        }
        if let Some(h) = &pool.halos {
            fill_halos(ctx, pool, h, scene);
        }
        // The page table: per level-0 brick, the slot of the brick that shows it.
        let g0 = bricks[0];
        let mut words: Vec<[u32; 4]> = Vec::with_capacity(1 + g0.iter().product::<usize>());
        words.push([brick as u32, g0[0] as u32, g0[1] as u32, g0[2] as u32]);
        let mut shown = vec![0usize; pool.levels.len()];
        let mut empty = 0;
        let mut level_of = Vec::with_capacity(g0.iter().product());
        for i in 0..g0.iter().product::<usize>() {
            let c = [i % g0[0], (i / g0[0]) % g0[1], i / (g0[0] * g0[1])];
            let hit = (0..pool.levels.len()).find_map(|l| {
                let g = bricks[l];
                let k = (c[0] >> l) + g[0] * ((c[1] >> l) + g[1] * (c[2] >> l));
                pool.resident.get(&(l, k)).map(|&s| (l, s))
            });
            let (l, s) = match hit {
                Some((l, s)) => {
                    shown[l] += 1;
                    level_of.push(l as u8);
                    (l, s)
                }
                None => {
                    empty += 1;
                    level_of.push(EMPTY);
                    (0, 0)
                }
            };
            let o = pool.slot_origin(s).map(|v| (v + POOL_HALO) as u32);
            words.push([o[0], o[1], o[2], l as u32]);
        }
        let uniform = r.uniform && pages_uniform(ctx, words.len() - 1);
        if uniform {
            words.resize(PAGES_UNIFORM_VECS, [0; 4]);
        }
        let bytes: &[u8] = bytemuck::cast_slice(&words);
        if pool
            .pages
            .as_ref()
            .is_none_or(|(_, n, u)| *n != bytes.len() || *u != uniform)
        {
            let usage = if uniform {
                wgpu::BufferUsages::UNIFORM
            } else {
                wgpu::BufferUsages::STORAGE
            };
            let b = ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("page table"),
                size: bytes.len() as u64,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            pool.pages = Some((b, bytes.len(), uniform));
        }
        let pages = pool.pages.as_ref().expect("made above").0.clone();
        ctx.queue.write_buffer(&pages, 0, bytes);
        let view_of = |t: &wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor::default());
        let texels = (pool.capacity() * slot.pow(3)) as u64;
        let report = BrickReport {
            brick,
            bricks: g0,
            empty,
            shown,
            level_of,
            slots: pool.capacity(),
            pool_bytes: texels * bytes_per_voxel(f, format),
            limit,
            budget: ctx.gpu_budget_bytes(),
            uploaded,
        };
        Ok(BrickedFrame {
            uploaded: Uploaded {
                values: view_of(&pool.values),
                format,
                value_map,
                grads: pool.grads.as_ref().map(view_of),
                halos: pool.halos.as_ref().map(view_of),
            },
            pages,
            uniform,
            report,
        })
    }
}

fn pool_texture(
    ctx: &GpuContext,
    label: &str,
    format: wgpu::TextureFormat,
    slots: [usize; 3],
    slot: usize,
) -> wgpu::Texture {
    ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: (slots[0] * slot) as u32,
            height: (slots[1] * slot) as u32,
            depth_or_array_layers: (slots[2] * slot) as u32,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D3,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}

#[allow(clippy::too_many_arguments)]
fn new_pool(
    ctx: &GpuContext,
    key: (u64, bool, bool),
    brick: usize,
    slot: usize,
    format: wgpu::TextureFormat,
    f: &Features,
    levels: Vec<Level>,
    n: usize,
) -> BrickPool {
    let slots = pool_shape(n, ctx.texture_limit_3d() / slot);
    let cap: usize = slots.iter().product();
    BrickPool {
        key,
        brick,
        slot,
        levels,
        format,
        slots,
        values: pool_texture(ctx, "brick pool values", format, slots, slot),
        grads: f.has(Feature::GRADIENTS).then(|| {
            pool_texture(
                ctx,
                "brick pool gradients",
                wgpu::TextureFormat::Rgba32Float,
                slots,
                slot,
            )
        }),
        halos: None,
        resident: HashMap::new(),
        // Slot 0 is the empty bricks'; the others are handed out from the low end.
        free: (1..cap).rev().collect(),
        empty_value: None,
        pages: None,
    }
}

/// Writes `bytes` (a slot's texels, x fastest) into slot `s` of texture `t`.
fn write_slot(ctx: &GpuContext, pool: &BrickPool, t: &wgpu::Texture, s: usize, texel: usize, bytes: &[u8]) {
    let o = pool.slot_origin(s);
    let e = pool.slot as u32;
    ctx.queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture: t,
            mip_level: 0,
            origin: wgpu::Origin3d {
                x: o[0] as u32,
                y: o[1] as u32,
                z: o[2] as u32,
            },
            aspect: wgpu::TextureAspect::All,
        },
        bytes,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(e * texel as u32),
            rows_per_image: Some(e),
        },
        wgpu::Extent3d {
            width: e,
            height: e,
            depth_or_array_layers: e,
        },
    );
}

/// The level-`l` voxel indices a slot's texels read for brick `c` (clamped to the level's
/// faces, which is clamp-to-edge addressing), x fastest.
fn slot_voxels(pool: &BrickPool, dims: [usize; 3], c: [usize; 3]) -> Vec<usize> {
    slot_voxels_in(pool, dims, c, ([0; 3], dims))
}

/// [`slot_voxels`] as indices into the box [lo, hi) of the level, which holds every voxel the
/// slot reads ([`slot_box`]).
fn slot_voxels_in(pool: &BrickPool, dims: [usize; 3], c: [usize; 3], (lo, hi): ([usize; 3], [usize; 3])) -> Vec<usize> {
    let e = pool.slot;
    let d = [0, 1, 2].map(|a| hi[a] - lo[a]);
    let at = |a: usize, t: usize| {
        ((c[a] * pool.brick + t) as isize - POOL_HALO as isize).clamp(0, dims[a] as isize - 1) as usize - lo[a]
    };
    let mut v = Vec::with_capacity(e * e * e);
    for z in 0..e {
        for y in 0..e {
            for x in 0..e {
                v.push(at(0, x) + d[0] * (at(1, y) + d[1] * at(2, z)));
            }
        }
    }
    v
}

/// The box [lo, hi) of the level-`dims` voxels the slot of brick `c` reads, clamped to the level
/// as [`slot_voxels`] clamps.
fn slot_box(pool: &BrickPool, dims: [usize; 3], c: [usize; 3]) -> ([usize; 3], [usize; 3]) {
    let lo = [0, 1, 2].map(|a| (c[a] * pool.brick).saturating_sub(POOL_HALO));
    let hi = [0, 1, 2].map(|a| (c[a] * pool.brick + pool.slot - POOL_HALO).min(dims[a]));
    (lo, hi)
}

/// The values texture's bytes of values `v` (data units) in the pool's format.
fn encode(pool: &BrickPool, scene: &Scene, v: impl Iterator<Item = f32>) -> Vec<u8> {
    match (scene.stored_width(), pool.format) {
        (Some(w), wgpu::TextureFormat::R8Unorm) => v.map(|x| w.code(x) as u8).collect(),
        (Some(w), wgpu::TextureFormat::R16Unorm) => v.flat_map(|x| (w.code(x) as u16).to_le_bytes()).collect(),
        _ => v.flat_map(|x| x.to_le_bytes()).collect(),
    }
}

/// Slots uploaded between flushes of the queue's staged writes (16 slots of 64³ texels are
/// 84 MB of values and gradients).
const FLUSH_SLOTS: usize = 16;

/// Level-0 voxels at most in memory at once while [`level_block`] averages a block: 2^23, some
/// 130 MB of values and gradients.
const BLOCK_VOXELS: usize = 1 << 23;

/// The voxels [lo, hi) of level `l` of a streamed scene's pyramid (level dims `dims[l]`), with
/// gradients where `grads`: level 0 cut from the volume ([`Scene::block`]), each level above
/// averaged from the block of the level below it covers, exactly as [`halve`] averages the whole
/// level, and split along z where the level-0 voxels it covers are more than [`BLOCK_VOXELS`].
fn level_block(
    scene: &Scene,
    dims: &[[usize; 3]],
    l: usize,
    lo: [usize; 3],
    hi: [usize; 3],
    grads: bool,
) -> (Vec<f32>, Vec<[f32; 3]>) {
    if l == 0 {
        return scene.block(lo, hi, grads);
    }
    let covered = (0..3).map(|k| (hi[k] - lo[k]) << l).product::<usize>();
    if covered > BLOCK_VOXELS && hi[2] - lo[2] > 1 {
        let mid = lo[2] + (hi[2] - lo[2]) / 2;
        let (mut v, mut g) = level_block(scene, dims, l, lo, [hi[0], hi[1], mid], grads);
        let (v2, g2) = level_block(scene, dims, l, [lo[0], lo[1], mid], hi, grads);
        v.extend(v2);
        g.extend(g2);
        return (v, g);
    }
    let clo = lo.map(|x| 2 * x);
    let chi = [0, 1, 2].map(|k| (2 * hi[k]).min(dims[l - 1][k]));
    let (v, g) = level_block(scene, dims, l - 1, clo, chi, grads);
    let cd = [0, 1, 2].map(|k| chi[k] - clo[k]);
    let (v, _) = halve(bytemuck::cast_slice::<f32, [f32; 1]>(&v), cd);
    let g = if grads { halve(&g, cd).0 } else { Vec::new() };
    (bytemuck::cast_slice(&v).to_vec(), g)
}

fn upload_brick(ctx: &GpuContext, pool: &BrickPool, scene: &Scene, (l, i): Node, s: usize) {
    let level = &pool.levels[l];
    let g = level.grid.bricks;
    let c = [i % g[0], (i / g[0]) % g[1], i / (g[0] * g[1])];
    if scene.stream().is_some() {
        // The slot's box at this level, made from the volume.
        let (lo, hi) = slot_box(pool, level.dims, c);
        let grads = pool.grads.is_some() && scene.params.needs_gradients();
        let dims: Vec<[usize; 3]> = pool.levels.iter().map(|l| l.dims).collect();
        let (v, gr) = level_block(scene, &dims, l, lo, hi, grads);
        let idx = slot_voxels_in(pool, level.dims, c, (lo, hi));
        write_texels(ctx, pool, scene, s, &idx, &v, (!gr.is_empty()).then_some(gr.as_slice()));
        return;
    }
    let idx = slot_voxels(pool, level.dims, c);
    let values: &[f32] = if l == 0 { scene.values() } else { &level.values };
    let grads: Option<&[[f32; 3]]> = if l == 0 {
        scene.gradients().map(|g| g.data.as_slice())
    } else {
        Some(&level.grads).filter(|g| !g.is_empty()).map(|g| g.as_slice())
    };
    write_texels(ctx, pool, scene, s, &idx, values, grads);
}

/// Slot `s`'s texels: per texel, the index `idx` gives into `values` and `grads` (zero gradients
/// where there are none).
fn write_texels(
    ctx: &GpuContext,
    pool: &BrickPool,
    scene: &Scene,
    s: usize,
    idx: &[usize],
    values: &[f32],
    grads: Option<&[[f32; 3]]>,
) {
    let bytes = encode(pool, scene, idx.iter().map(|&k| values[k]));
    write_slot(ctx, pool, &pool.values, s, texel_bytes(pool.format), &bytes);
    if let Some(t) = &pool.grads {
        let texels: Vec<[f32; 4]> = idx
            .iter()
            .map(|&k| grads.map_or([0.0, 0.0, 0.0, values[k]], |g| [g[k][0], g[k][1], g[k][2], values[k]]))
            .collect();
        write_slot(ctx, pool, t, s, 16, bytemuck::cast_slice(&texels));
    }
}

/// Slot 0, which the empty bricks share: value `v` everywhere, no gradient, no halo.
fn fill_empty_slot(ctx: &GpuContext, pool: &BrickPool, v: f32, scene: &Scene) {
    let n = pool.slot.pow(3);
    let bytes = encode(pool, scene, std::iter::repeat_n(v, n));
    write_slot(ctx, pool, &pool.values, 0, texel_bytes(pool.format), &bytes);
    if let Some(t) = &pool.grads {
        write_slot(ctx, pool, t, 0, 16, bytemuck::cast_slice(&vec![[0.0, 0.0, 0.0, v]; n]));
    }
}

/// The halo field of this frame's view into every resident slot (levels above 0 averaged).
fn fill_halos(ctx: &GpuContext, pool: &BrickPool, t: &wgpu::Texture, scene: &Scene) {
    let zeros;
    let h0: &[f32] = match scene.halo() {
        Some(h) => h,
        None => {
            zeros = vec![0.0; scene.values().len()];
            &zeros
        }
    };
    let top = pool.resident.keys().map(|n| n.0).max().unwrap_or(0);
    let mut levels: Vec<Vec<f32>> = vec![Vec::new()];
    for l in 1..=top {
        let src: &[f32] = if l == 1 { h0 } else { &levels[l - 1] };
        let (h, _) = halve(bytemuck::cast_slice::<f32, [f32; 1]>(src), pool.levels[l - 1].dims);
        levels.push(bytemuck::cast_slice(&h).to_vec());
    }
    write_slot(ctx, pool, t, 0, 4, bytemuck::cast_slice(&vec![0f32; pool.slot.pow(3)]));
    for (&(l, i), &s) in &pool.resident {
        let level = &pool.levels[l];
        let g = level.grid.bricks;
        let c = [i % g[0], (i / g[0]) % g[1], i / (g[0] * g[1])];
        let field: &[f32] = if l == 0 { h0 } else { &levels[l] };
        let texels: Vec<f32> = slot_voxels(pool, level.dims, c).iter().map(|&k| field[k]).collect();
        write_slot(ctx, pool, t, s, 4, bytemuck::cast_slice(&texels));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choose_keeps_level_0_where_it_fits_and_refines_the_largest_footprint_first() {
        // Level 0: 4 × 1 × 1 bricks, level 1: 2 × 1 × 1, level 2: 1.
        let bricks = [[4, 1, 1], [2, 1, 1], [1, 1, 1]];
        let occ = vec![vec![true, true, false, true], vec![true, true], vec![true]];
        let all = choose(&occ, &bricks, 3, |_| 1.0).unwrap();
        assert_eq!(all, vec![(0, 0), (0, 1), (0, 3)]);
        // Two slots: the top brick splits into both level-1 halves, and neither can split
        // further (each has a child more than... left: 2 children → +1, no room).
        // Two slots: the top brick splits into both level-1 halves; the left one's two occupied
        // children would need a third slot, the right one's one occupied child none more.
        assert_eq!(choose(&occ, &bricks, 2, |_| 1.0).unwrap(), vec![(0, 3), (1, 0)]);
        // Every level-0 brick occupied, three slots: the half of larger footprint is refined.
        let full = vec![vec![true; 4], vec![true; 2], vec![true]];
        let left = |n: Node| if n == (1, 0) { 5.0 } else { 1.0 };
        let right = |n: Node| if n == (1, 1) { 5.0 } else { 1.0 };
        assert_eq!(choose(&full, &bricks, 3, left).unwrap(), vec![(0, 0), (0, 1), (1, 1)]);
        assert_eq!(choose(&full, &bricks, 3, right).unwrap(), vec![(0, 2), (0, 3), (1, 0)]);
        // Nothing fits in no slot.
        assert!(choose(&occ, &bricks, 0, |_| 1.0).is_none());
    }

    #[test]
    fn halving_averages_each_cell_and_the_union_grid_covers_the_children() {
        let src: Vec<[f32; 1]> = (0..27).map(|i| [i as f32]).collect();
        let (h, d) = halve(&src, [3, 3, 3]);
        assert_eq!(d, [2, 2, 2]);
        // Cell (0,0,0) averages voxels x,y,z ∈ {0,1}: (0+1+3+4+9+10+12+13)/8 = 6.5.
        assert_eq!(h[0][0], 6.5);
        // Cell (1,1,1) is voxel (2,2,2) alone.
        assert_eq!(h[7][0], 26.0);
        let child = BrickGrid {
            brick: 2,
            halo: 1,
            bricks: [3, 1, 1],
            ranges: vec![[0.0, 1.0], [5.0, 6.0], [-2.0, 3.0]],
        };
        let u = union_grid(&child, [3, 1, 1]);
        assert_eq!(u.bricks, [2, 1, 1]);
        assert_eq!(u.ranges, vec![[0.0, 6.0], [-2.0, 3.0]]);
    }
}
