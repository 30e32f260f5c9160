//! The number of connected components of every isosurface of the piecewise-linear field, after
//! the contour tree (Carr, Snoeyink & Axen 2003): the join tree's sweep down and the split tree's
//! sweep up with union–find. [`components`] only counts the components of the super- and
//! sublevel sets during those sweeps (see there why that gives the isosurface's components);
//! [`contour_tree`] builds the whole augmented tree, merged leaf by leaf, where each arc (a, b)
//! with f(a) < w ≤ f(b) is one component of {f = w}. Ties between equal values are broken by
//! vertex index (simulation of simplicity), so flat regions and integer data need no special case.
//!
//! The mesh is the five-tetrahedron decomposition used for the geometry: every vertex joins its 6
//! axis neighbours, and a vertex of even parity also the 12 face-diagonal ones. NaN and infinite
//! voxels are left out.

use super::{small_sample_table, Control, SpectrumError, SMALL_KEY_BASE};
use crate::volume::{Sample, Volume};
use rayon::prelude::*;
use std::sync::atomic::Ordering;

const NONE: u32 = u32::MAX;

/// Vertices swept between progress updates and cancellation checks.
const PROGRESS_STEP: usize = 1 << 16;

/// Components of the isosurface at each of `isovalues` (sorted ascending) for timestep `t`.
///
/// Cutting the contour tree at level w leaves one piece per component of {f ≥ w} and one per
/// component of {f < w}, and a tree with k edges cut falls into k + 1 pieces. So the number of
/// arcs crossing w, the components of {f = w}, is β₀(f ≥ w) + β₀(f < w) − 1 (− C for a domain
/// of C parts, where NaN voxels cut it). Two union–find sweeps — the ones that build the join
/// and split trees — count those β₀ at every isovalue, in parallel, with no tree or merge:
/// O(n α(n)) after one counting pass, 12 bytes per voxel. [`contour_tree`] builds the whole
/// tree (the tests check the two agree). Exact when each part of the finite voxels is simply
/// connected (a box is; NaN voxels that tunnel through it make a loop, counted once too few).
pub fn components(vol: &Volume, t: usize, isovalues: &[f64], ctl: &Control) -> Result<Vec<u64>, SpectrumError> {
    let n = vol.voxel_count();
    if n > NONE as usize - 1 {
        return Err(SpectrumError::Invalid {
            volume: vol.name.clone(),
            field: "components",
            expected: format!("at most {} voxels for the contour tree", NONE - 1),
            found: n.to_string(),
        });
    }
    crate::with_samples!(&vol.data, v => count_components(&v[t * n..(t + 1) * n], t * n, vol, isovalues, ctl))
}

/// The components of `src`, the samples from `base` on of `vol`'s data.
fn count_components<T: Sample>(
    src: &[T],
    base: usize,
    vol: &Volume,
    isovalues: &[f64],
    ctl: &Control,
) -> Result<Vec<u64>, SpectrumError> {
    // Progress: the bucketing as one unit, then one per PROGRESS_STEP vertices of each sweep.
    ctl.total
        .fetch_add(1 + 2 * src.len().div_ceil(PROGRESS_STEP), Ordering::Relaxed);
    // The grouping is the one pass over the samples: it lets their pages go as it reads them.
    let release = |r: std::ops::Range<usize>| vol.data.release(base + r.start..base + r.end);
    let (order, below) = finite_in_bucket_order(src, vol.value_scale, vol.value_offset, isovalues, &release, ctl)?;
    ctl.done.fetch_add(
        1 + 2 * (src.len().div_ceil(PROGRESS_STEP) - order.len().div_ceil(PROGRESS_STEP)),
        Ordering::Relaxed,
    );
    let m = order.len();
    let nb = Neighbours::new(vol.dims);
    let n = src.len();
    // The sublevel sweep visits the order from the bottom, the superlevel sweep from the top.
    let up_marks: Vec<usize> = below.iter().rev().map(|d| m - d).collect();
    let (sub, sup) = rayon::join(
        || sweep_count(&order, false, &below, n, &nb, ctl),
        || sweep_count(&order, true, &up_marks, n, &nb, ctl),
    );
    let ((sub, parts), (mut sup, _)) = (sub?, sup?);
    sup.reverse();
    Ok(sub
        .iter()
        .zip(&sup)
        .map(|(&a, &b)| (a + b).saturating_sub(parts))
        .collect())
}

/// The finite vertices grouped by how many of the (ascending) `isovalues` lie at or below their
/// value, in index order within a group, and `below[k]`, the number of vertices below `w_k` (the
/// groups before k + 1).
///
/// A sweep counts components only at the isovalues, and the components of a set of vertices do
/// not depend on the order they were added in: so the sweeps need the vertices in the order of
/// their group, not of their value. One counting pass instead of a sort, and a group's vertices in
/// index order, near each other in memory, where a sorted order jumps about the grid.
fn finite_in_bucket_order<T: Sample>(
    src: &[T],
    scale: f64,
    offset: f64,
    isovalues: &[f64],
    release: &(dyn Fn(std::ops::Range<usize>) + Sync),
    ctl: &Control,
) -> Result<(Vec<u32>, Vec<usize>), SpectrumError> {
    let k = isovalues.len();
    let buckets = Buckets::new(isovalues);
    // 8- and 16-bit samples take their group from a table of every sample value.
    let table = small_sample_table::<T>(scale, offset, |v| buckets.of(v));
    let group = |x: T| -> u32 {
        if table.is_empty() {
            buckets.of(x.to_f64() * scale + offset)
        } else {
            table[(x.order_key() - SMALL_KEY_BASE) as usize]
        }
    };
    // Group of each vertex (NONE where not finite), then the size of each group, chunk by chunk.
    const CHUNK: usize = 1 << 16;
    let mut groups = vec![0u32; src.len()];
    groups
        .par_chunks_mut(CHUNK)
        .zip(src.par_chunks(CHUNK))
        .enumerate()
        .for_each(|(i, (g, x))| {
            g.iter_mut().zip(x).for_each(|(g, &x)| *g = group(x));
            release(i * CHUNK..i * CHUNK + x.len());
        });
    if ctl.cancelled() {
        return Err(SpectrumError::Cancelled);
    }
    let counts = groups
        .par_chunks(CHUNK)
        .fold(
            || vec![0usize; k + 1],
            |mut c, ch| {
                ch.iter().filter(|&&g| g != NONE).for_each(|&g| c[g as usize] += 1);
                c
            },
        )
        .reduce(
            || vec![0usize; k + 1],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        );
    let mut start = Vec::with_capacity(k + 1);
    let mut sum = 0;
    for c in &counts {
        start.push(sum);
        sum += c;
    }
    // below[k] = the vertices of groups 0..=k.
    let below: Vec<usize> = (0..k).map(|i| start[i] + counts[i]).collect();
    let mut order = vec![0u32; sum];
    for (i, &g) in groups.iter().enumerate() {
        if g != NONE {
            order[start[g as usize]] = i as u32;
            start[g as usize] += 1;
        }
    }
    Ok((order, below))
}

/// The group of a value: how many isovalues lie at or below it (NONE for NaN and infinities), by
/// a branch-free binary search over the isovalues padded with +∞ to a power of two.
struct Buckets {
    padded: Vec<f64>,
}

impl Buckets {
    fn new(isovalues: &[f64]) -> Buckets {
        let mut padded = isovalues.to_vec();
        padded.resize(isovalues.len().next_power_of_two(), f64::INFINITY);
        Buckets { padded }
    }
    #[inline]
    fn of(&self, v: f64) -> u32 {
        if !v.is_finite() {
            return NONE;
        }
        // Invariant: the first `pos` isovalues are ≤ v.
        let mut pos = 0;
        let mut step = self.padded.len();
        while step > 0 {
            if pos + step <= self.padded.len() && self.padded[pos + step - 1] <= v {
                pos += step;
            }
            step /= 2;
        }
        pos as u32
    }
}

/// Sweeps `order` (backwards if `reverse`) adding each vertex and its edges to the already swept
/// ones in a union–find, and returns the number of components after each of `marks` vertices
/// (ascending), with the number at the end (the parts of the whole domain).
fn sweep_count(
    order: &[u32],
    reverse: bool,
    marks: &[usize],
    n: usize,
    nb: &Neighbours,
    ctl: &Control,
) -> Result<(Vec<u64>, u64), SpectrumError> {
    // NONE: not swept yet (or never: a NaN vertex).
    let mut uf = vec![NONE; n];
    let mut counts = Vec::with_capacity(marks.len());
    let mut next = 0;
    let mut count = 0u64;
    let m = order.len();
    for p in 0..m {
        while next < marks.len() && marks[next] == p {
            counts.push(count);
            next += 1;
        }
        if p % PROGRESS_STEP == 0 {
            if ctl.cancelled() {
                return Err(SpectrumError::Cancelled);
            }
            if p > 0 {
                ctl.done.fetch_add(1, Ordering::Relaxed);
            }
        }
        let v = order[if reverse { m - 1 - p } else { p }];
        // The sweep jumps around the grid in value order, so fetch the union–find entries of a
        // vertex a few steps ahead while this one is joined (its 6 or 18 neighbours lie on 9
        // cache lines).
        const AHEAD: usize = 16;
        if p + AHEAD < m {
            nb.prefetch(&uf, order[if reverse { m - 1 - p - AHEAD } else { p + AHEAD }]);
        }
        uf[v as usize] = v;
        count += 1;
        let mut root = v;
        nb.for_each(v, |u| {
            if uf[u as usize] != NONE {
                let r = find(&mut uf, u);
                if r != root {
                    uf[root as usize] = r;
                    root = r;
                    count -= 1;
                }
            }
        });
    }
    counts.resize(marks.len(), count);
    if m > 0 {
        ctl.done.fetch_add(1, Ordering::Relaxed);
    }
    Ok((counts, count))
}

/// The arcs of the augmented contour tree (one per vertex but the last), as vertex pairs.
pub fn contour_tree(values: &[f64], dims: [usize; 3], ctl: &Control) -> Result<Vec<(u32, u32)>, SpectrumError> {
    let n = values.len();
    ctl.total.fetch_add(4, Ordering::Relaxed);
    // Order by value, ties by index; NaN/Inf vertices are left out of the graph.
    let mut order: Vec<u32> = (0..n as u32).filter(|&i| values[i as usize].is_finite()).collect();
    order.par_sort_unstable_by(|&a, &b| values[a as usize].total_cmp(&values[b as usize]).then(a.cmp(&b)));
    let mut rank = vec![NONE; n];
    for (r, &v) in order.iter().enumerate() {
        rank[v as usize] = r as u32;
    }
    ctl.done.fetch_add(1, Ordering::Relaxed);
    let neighbours = Neighbours::new(dims);
    let jparent = sweep_tree(&order, &rank, &neighbours, true, ctl)?;
    ctl.done.fetch_add(1, Ordering::Relaxed);
    let sparent = sweep_tree(&order, &rank, &neighbours, false, ctl)?;
    ctl.done.fetch_add(1, Ordering::Relaxed);
    let arcs = merge(&order, jparent, sparent, ctl)?;
    ctl.done.fetch_add(1, Ordering::Relaxed);
    Ok(arcs)
}

/// The mesh neighbours of a grid vertex (see the module comment).
struct Neighbours {
    dims: [usize; 3],
    /// The index offsets of the 6 axis and 12 diagonal neighbours (as i32, added wrapping).
    offsets: [i32; 18],
}

const AXIS: [[i64; 3]; 6] = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];
const DIAGONAL: [[i64; 3]; 12] = [
    [1, 1, 0],
    [1, -1, 0],
    [-1, 1, 0],
    [-1, -1, 0],
    [1, 0, 1],
    [1, 0, -1],
    [-1, 0, 1],
    [-1, 0, -1],
    [0, 1, 1],
    [0, 1, -1],
    [0, -1, 1],
    [0, -1, -1],
];

impl Neighbours {
    fn new(dims: [usize; 3]) -> Self {
        let (row, plane) = (dims[0] as i64, (dims[0] * dims[1]) as i64);
        let offsets = std::array::from_fn(|i| {
            let o = if i < 6 { AXIS[i] } else { DIAGONAL[i - 6] };
            (o[0] + row * o[1] + plane * o[2]) as i32
        });
        Neighbours { dims, offsets }
    }
    /// Hints the cache lines of `v`'s neighbours in `uf`.
    #[inline]
    fn prefetch(&self, uf: &[u32], v: u32) {
        #[cfg(target_arch = "x86_64")]
        {
            let (row, plane) = (self.dims[0] as isize, (self.dims[0] * self.dims[1]) as isize);
            for o in [
                0,
                -row,
                row,
                -plane,
                plane,
                -row - plane,
                row - plane,
                -row + plane,
                row + plane,
            ] {
                // wrapping_offset: a hint may point outside the slice; it is never read.
                let p = uf.as_ptr().wrapping_offset(v as isize + o);
                // SAFETY: a prefetch has no effect on memory or faults, whatever the address.
                unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast()) };
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = (uf, v);
    }
    #[inline]
    fn for_each(&self, v: u32, mut f: impl FnMut(u32)) {
        let [nx, ny, nz] = self.dims;
        // 32-bit divisions (the grid has under 2³² vertices), several times cheaper than 64-bit.
        let (row, plane) = (nx as u32, (nx * ny) as u32);
        let (z, in_plane) = (v / plane, v % plane);
        let (y, x) = (in_plane / row, in_plane % row);
        let (x, y, z) = (x as usize, y as usize, z as usize);
        let even = (x + y + z) % 2 == 0;
        if x > 0 && y > 0 && z > 0 && x + 1 < nx && y + 1 < ny && z + 1 < nz {
            // Inside: every neighbour exists, at a fixed offset.
            let offsets = if even { &self.offsets[..] } else { &self.offsets[..6] };
            for &o in offsets {
                f(v.wrapping_add(o as u32));
            }
            return;
        }
        let diag: &[[i64; 3]] = if even { &DIAGONAL } else { &[] };
        let (x, y, z) = (x as i64, y as i64, z as i64);
        for o in AXIS.iter().chain(diag) {
            let (a, b, c) = (x + o[0], y + o[1], z + o[2]);
            if a >= 0 && b >= 0 && c >= 0 && a < nx as i64 && b < ny as i64 && c < nz as i64 {
                f((a as usize + nx * (b as usize + ny * c as usize)) as u32);
            }
        }
    }
}

fn find(uf: &mut [u32], mut a: u32) -> u32 {
    let mut root = a;
    while uf[root as usize] != root {
        root = uf[root as usize];
    }
    while uf[a as usize] != root {
        let next = uf[a as usize];
        uf[a as usize] = root;
        a = next;
    }
    root
}

/// The augmented join tree (`descending`: each vertex's parent is the next vertex down where its
/// superlevel component continues) or split tree (ascending, parents up).
fn sweep_tree(
    order: &[u32],
    rank: &[u32],
    nb: &Neighbours,
    descending: bool,
    ctl: &Control,
) -> Result<Vec<u32>, SpectrumError> {
    let n = rank.len();
    let mut uf: Vec<u32> = (0..n as u32).collect();
    // Per component root: the last vertex swept into it (lowest for the join tree).
    let mut last = vec![NONE; n];
    let mut parent = vec![NONE; n];
    let m = order.len();
    for step in 0..m {
        if step % (1 << 16) == 0 && ctl.cancelled() {
            return Err(SpectrumError::Cancelled);
        }
        let v = order[if descending { m - 1 - step } else { step }];
        let rv = rank[v as usize];
        last[v as usize] = v;
        nb.for_each(v, |u| {
            let ru = rank[u as usize];
            let swept = ru != NONE && if descending { ru > rv } else { ru < rv };
            if !swept {
                return;
            }
            let a = find(&mut uf, u);
            let b = find(&mut uf, v);
            if a != b {
                parent[last[a as usize] as usize] = v;
                uf[a as usize] = b;
                last[b as usize] = v;
            }
        });
        let r = find(&mut uf, v);
        last[r as usize] = v;
    }
    Ok(parent)
}

/// Merges the join and split trees into the contour tree (Carr–Snoeyink–Axen).
fn merge(
    order: &[u32],
    mut jparent: Vec<u32>,
    mut sparent: Vec<u32>,
    ctl: &Control,
) -> Result<Vec<(u32, u32)>, SpectrumError> {
    let n = jparent.len();
    // Up-degree in the join tree, down-degree in the split tree, and the XOR of the children's ids
    // (which names the child when exactly one is left).
    let mut up_j = vec![0u8; n]; // degrees ≤ 18
    let mut down_s = vec![0u8; n];
    let mut jx = vec![0u32; n];
    let mut sx = vec![0u32; n];
    for &v in order {
        let p = jparent[v as usize];
        if p != NONE {
            up_j[p as usize] += 1;
            jx[p as usize] ^= v;
        }
        let q = sparent[v as usize];
        if q != NONE {
            down_s[q as usize] += 1;
            sx[q as usize] ^= v;
        }
    }
    let mut queue: Vec<u32> = order
        .iter()
        .copied()
        .filter(|&v| up_j[v as usize] as u32 + down_s[v as usize] as u32 == 1)
        .collect();
    let mut removed = vec![false; n];
    let mut arcs = Vec::with_capacity(order.len().saturating_sub(1));
    let mut steps = 0usize;
    while let Some(v) = queue.pop() {
        steps += 1;
        if steps % (1 << 16) == 0 && ctl.cancelled() {
            return Err(SpectrumError::Cancelled);
        }
        let vi = v as usize;
        if removed[vi] || up_j[vi] as u32 + down_s[vi] as u32 != 1 {
            continue;
        }
        let w = if up_j[vi] == 0 {
            // Upper leaf: its arc goes down the join tree; splice it out of the split tree.
            let w = jparent[vi];
            if w == NONE {
                continue;
            }
            up_j[w as usize] -= 1;
            jx[w as usize] ^= v;
            let (c, p) = (sx[vi], sparent[vi]);
            sparent[c as usize] = p;
            if p != NONE {
                sx[p as usize] ^= v ^ c;
            }
            w
        } else {
            // Lower leaf: its arc goes up the split tree; splice it out of the join tree.
            let w = sparent[vi];
            if w == NONE {
                continue;
            }
            down_s[w as usize] -= 1;
            sx[w as usize] ^= v;
            let (c, q) = (jx[vi], jparent[vi]);
            jparent[c as usize] = q;
            if q != NONE {
                jx[q as usize] ^= v ^ c;
            }
            w
        };
        removed[vi] = true;
        arcs.push((v, w));
        if up_j[w as usize] as u32 + down_s[w as usize] as u32 == 1 {
            queue.push(w);
        }
    }
    Ok(arcs)
}
