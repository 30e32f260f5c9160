//! The k-d decomposition of a volume over N ranks, shaped by the compositing schedule: N is
//! factored into radices k₀ k₁ … (all 2 for a power of two: binary swap; a prime factor k > 2
//! is one radix-k round of k), the root splits the volume into k_{m−1} slabs along its longest
//! axis, each slab into k_{m−2}, and so on down to k₀. Rank r's digits in that mixed radix
//! (r = d₀ + k₀·(d₁ + k₁·(d₂ + …))) are its path from the root, so the ranks of compositing round
//! i (those differing only in dᵢ) are the children of one node, ordered front to back by that
//! node's split.

use crate::render::brick::Owned;

/// One node's split: `cuts.len() + 1` slabs along `axis`, child j holding voxels
/// [cuts[j − 1], cuts[j]) (the node's own ends outside).
#[derive(Clone, Debug, PartialEq)]
pub struct Split {
    pub axis: usize,
    pub cuts: Vec<usize>,
}

/// Which bricks the ranks own and how they were split.
#[derive(Clone, Debug)]
pub struct Decomposition {
    pub dims: [usize; 3],
    /// The radix of each compositing round, the first round (the deepest split) first.
    pub radices: Vec<usize>,
    /// Per rank: the voxels [lo, hi) it owns.
    pub bricks: Vec<([usize; 3], [usize; 3])>,
    /// Per rank and round i: the split of the node whose children round i composites.
    pub splits: Vec<Vec<Split>>,
}

/// The prime factors of n, smallest first (1 has none).
pub fn factor(mut n: usize) -> Vec<usize> {
    let mut f = Vec::new();
    let mut p = 2;
    while p * p <= n {
        while n % p == 0 {
            f.push(p);
            n /= p;
        }
        p += 1;
    }
    if n > 1 {
        f.push(n);
    }
    f
}

impl Decomposition {
    /// Splits a volume of `dims` voxels over `ranks` ranks, or says why it cannot (a slab
    /// needs a voxel of its own on its axis).
    pub fn new(dims: [usize; 3], ranks: usize) -> Result<Decomposition, String> {
        if ranks == 0 {
            return Err("no ranks".into());
        }
        let radices = factor(ranks);
        let mut d = Decomposition {
            dims,
            radices,
            bricks: vec![([0; 3], [0; 3]); ranks],
            splits: vec![Vec::new(); ranks],
        };
        let m = d.radices.len();
        d.split([0; 3], dims, m, 0, Vec::new())?;
        for s in &mut d.splits {
            // Stored root first; rounds go deepest first.
            s.reverse();
        }
        Ok(d)
    }

    fn split(
        &mut self,
        lo: [usize; 3],
        hi: [usize; 3],
        level: usize,
        rank: usize,
        path: Vec<Split>,
    ) -> Result<(), String> {
        if level == 0 {
            self.bricks[rank] = (lo, hi);
            self.splits[rank] = path;
            return Ok(());
        }
        let i = level - 1;
        let k = self.radices[i];
        let stride: usize = self.radices[..i].iter().product();
        let axis = (0..3).max_by_key(|&a| (hi[a] - lo[a], a == 0)).unwrap_or(0);
        let len = hi[axis] - lo[axis];
        if len < k {
            return Err(format!(
                "{} ranks cannot split a volume of {}×{}×{} voxels: a slab of {len} voxels into {k}",
                self.bricks.len(),
                self.dims[0],
                self.dims[1],
                self.dims[2]
            ));
        }
        let cuts: Vec<usize> = (1..k).map(|j| lo[axis] + (len * j + k / 2) / k).collect();
        for j in 0..k {
            let (mut a, mut b) = (lo, hi);
            if j > 0 {
                a[axis] = cuts[j - 1];
            }
            if j + 1 < k {
                b[axis] = cuts[j];
            }
            let mut p = path.clone();
            p.push(Split {
                axis,
                cuts: cuts.clone(),
            });
            self.split(a, b, i, rank + j * stride, p)?;
        }
        Ok(())
    }

    pub fn ranks(&self) -> usize {
        self.bricks.len()
    }

    /// Rank r's digit in round i.
    pub fn digit(&self, r: usize, i: usize) -> usize {
        let stride: usize = self.radices[..i].iter().product();
        (r / stride) % self.radices[i]
    }

    /// The rank that differs from r only in having digit j in round i.
    pub fn with_digit(&self, r: usize, i: usize, j: usize) -> usize {
        let stride: usize = self.radices[..i].iter().product();
        r - self.digit(r, i) * stride + j * stride
    }

    /// The samples rank r composites, in continuous voxel coordinates (unbounded at the
    /// volume's faces, so that nothing is owned by no one).
    pub fn owned(&self, r: usize) -> Owned {
        let (lo, hi) = self.bricks[r];
        Owned {
            lo: [0, 1, 2].map(|k| if lo[k] == 0 { f64::NEG_INFINITY } else { lo[k] as f64 }),
            hi: [0, 1, 2].map(|k| {
                if hi[k] >= self.dims[k] {
                    f64::INFINITY
                } else {
                    hi[k] as f64
                }
            }),
        }
    }

    /// The voxels [lo, hi) rank r reads: its brick and `halo` voxels around it, within the volume.
    pub fn read_box(&self, r: usize, halo: usize) -> ([usize; 3], [usize; 3]) {
        let (lo, hi) = self.bricks[r];
        (
            lo.map(|x| x.saturating_sub(halo)),
            [0, 1, 2].map(|k| (hi[k] + halo).min(self.dims[k])),
        )
    }

    /// The image rows rank r holds after the last round, of an image `height` rows tall: round i
    /// splits what a rank holds into `radices[i]` pieces and keeps piece dᵢ.
    pub fn final_rows(&self, r: usize, height: usize) -> std::ops::Range<usize> {
        let mut rows = 0..height;
        for i in 0..self.radices.len() {
            rows = piece(rows, self.radices[i], self.digit(r, i));
        }
        rows
    }
}

/// Piece j of `k` near-equal pieces of a row range.
pub fn piece(rows: std::ops::Range<usize>, k: usize, j: usize) -> std::ops::Range<usize> {
    let len = rows.end - rows.start;
    rows.start + len * j / k..rows.start + len * (j + 1) / k
}

/// The children of a node with `split` in front-to-back order for a view: for a perspective eye
/// at voxel coordinate `eye` on the split's axis, the slab holding it first, then outward on
/// both sides alternately (a ray leaves the eye's slab toward one side only, and the slabs on
/// the other side leave its pixel empty, which composites as nothing); for parallel rays with
/// component `dir` on the axis, along it.
pub fn front_to_back(split: &Split, eye: Option<f64>, dir: f64) -> Vec<usize> {
    let k = split.cuts.len() + 1;
    match eye {
        Some(e) => {
            let c = split.cuts.iter().filter(|&&cut| e >= cut as f64).count();
            let mut order = vec![c];
            for s in 1..k {
                if c + s < k {
                    order.push(c + s);
                }
                if s <= c {
                    order.push(c - s);
                }
            }
            order
        }
        None if dir >= 0.0 => (0..k).collect(),
        None => (0..k).rev().collect(),
    }
}
