//! Deterministic random numbers: a per-pixel hash for jitter and a PCG stream per pixel for
//! Monte Carlo, so parallel renders are reproducible and the GPU can draw the same jitter.

/// A small PCG32 generator seeded per pixel and sample, so renders are deterministic in parallel.
pub struct Pcg {
    state: u64,
    inc: u64,
}

impl Pcg {
    pub fn new(seed: u64, stream: u64) -> Pcg {
        let mut p = Pcg {
            state: 0,
            inc: (stream << 1) | 1,
        };
        p.step();
        p.state = p.state.wrapping_add(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        p.step();
        p
    }
    fn step(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6364136223846793005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.step() as f64 / 4294967296.0
    }
}

/// The PCG hash of one 32-bit word (shared with `shaders/lib/common.wgsl`, which computes the same).
#[inline]
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277803737);
    (word >> 22) ^ word
}

/// A deterministic per-pixel value in [0, 1) (24 bits, exact in f32 on the GPU as well).
pub fn hash01(x: u64, y: u64, s: u64) -> f64 {
    let h = pcg_hash((x as u32).wrapping_add(pcg_hash((y as u32).wrapping_add(pcg_hash(s as u32)))));
    (h >> 8) as f64 / 16777216.0
}
