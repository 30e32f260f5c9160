//! The number of connected components of every isosurface, from the contour tree of the
//! piecewise-linear field (Carr, Snoeyink & Axen 2003): a join tree (sweep down, union–find), a
//! split tree (sweep up), merged leaf by leaf. Each contour-tree arc (a, b) with f(a) < w ≤ f(b) is
//! one component of {f = w}. Ties between equal values are broken by vertex index (simulation of
//! simplicity), so flat regions and integer data need no special case.
//!
//! The mesh is the five-tetrahedron decomposition used for the geometry: every vertex joins its 6
//! axis neighbours, and a vertex of even parity also the 12 face-diagonal ones. NaN and infinite
//! voxels are left out.

use super::{Control, SpectrumError};
use crate::volume::{Sample, Volume};
use rayon::prelude::*;
use std::sync::atomic::Ordering;

const NONE: u32 = u32::MAX;

/// Components of the isosurface at each of `isovalues` (sorted ascending) for timestep `t`.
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
    let values: Vec<f64> = {
        let (s, o) = (vol.value_scale, vol.value_offset);
        crate::with_samples!(&vol.data, v => v[t * n..(t + 1) * n].par_iter().map(|x| x.to_f64() * s + o).collect())
    };
    let arcs = contour_tree(&values, vol.dims, ctl)?;
    let k = isovalues.len();
    let mut diff = vec![0i64; k + 1];
    for (a, b) in arcs {
        let (lo, hi) = if values[a as usize] <= values[b as usize] { (a, b) } else { (b, a) };
        // Isovalues w with f(lo) < w ≤ f(hi).
        let from = isovalues.partition_point(|&w| w <= values[lo as usize]);
        let to = isovalues.partition_point(|&w| w <= values[hi as usize]);
        if from < to {
            diff[from] += 1;
            diff[to] -= 1;
        }
    }
    let mut run = 0i64;
    Ok(diff[..k].iter().map(|d| {
        run += d;
        run.max(0) as u64
    }).collect())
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
}

const AXIS: [[i64; 3]; 6] = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]];
const DIAGONAL: [[i64; 3]; 12] = [
    [1, 1, 0], [1, -1, 0], [-1, 1, 0], [-1, -1, 0],
    [1, 0, 1], [1, 0, -1], [-1, 0, 1], [-1, 0, -1],
    [0, 1, 1], [0, 1, -1], [0, -1, 1], [0, -1, -1],
];

impl Neighbours {
    fn new(dims: [usize; 3]) -> Self {
        Neighbours { dims }
    }
    #[inline]
    fn for_each(&self, v: u32, mut f: impl FnMut(u32)) {
        let [nx, ny, nz] = self.dims;
        let v = v as usize;
        let (x, y, z) = ((v % nx) as i64, ((v / nx) % ny) as i64, (v / (nx * ny)) as i64);
        let even = (x + y + z) % 2 == 0;
        let diag: &[[i64; 3]] = if even { &DIAGONAL } else { &[] };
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
fn sweep_tree(order: &[u32], rank: &[u32], nb: &Neighbours, descending: bool, ctl: &Control) -> Result<Vec<u32>, SpectrumError> {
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
fn merge(order: &[u32], mut jparent: Vec<u32>, mut sparent: Vec<u32>, ctl: &Control) -> Result<Vec<(u32, u32)>, SpectrumError> {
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
    let mut queue: Vec<u32> = order.iter().copied().filter(|&v| up_j[v as usize] as u32 + down_s[v as usize] as u32 == 1).collect();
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
