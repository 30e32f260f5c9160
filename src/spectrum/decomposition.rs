//! The alternating five-tetrahedron decomposition of grid cells (libcontour's `Datareg3`): in each
//! cell the four corners of even global parity ((i + j + k) even) form a central tetrahedron of a
//! third of the cell, and each odd corner with its three axis neighbours a corner tetrahedron of a
//! sixth. Every face diagonal joins two even vertices, so neighbouring cells agree on it and the
//! mesh is conforming (no cracks).
//!
//! Chosen over the six Kuhn tetrahedra because every Kuhn tetrahedron contains the cell's long
//! diagonal, so each spans the cell's whole value range along it; the five-tetrahedron split spans
//! about a third as many isovalues per cell for diagonal gradients, which is most of the cost of
//! the spectrum.
//!
//! Corners are numbered `b = dx + 2·dy + 4·dz`.

/// The tetrahedra of a cell whose corner 000 has global parity 0 (`[0]`) or 1 (`[1]`).
pub const CELL_TETS: [[[usize; 4]; 5]; 2] = [
    // Corner 000 even: even corners 0, 3, 5, 6; odd corners 1, 2, 4, 7.
    [[1, 0, 3, 5], [2, 3, 0, 6], [4, 5, 6, 0], [7, 6, 5, 3], [0, 3, 5, 6]],
    // Corner 000 odd: even corners 1, 2, 4, 7; odd corners 0, 3, 5, 6.
    [[0, 1, 2, 4], [3, 2, 1, 7], [5, 4, 7, 1], [6, 7, 4, 2], [1, 2, 4, 7]],
];

/// The index of the central tetrahedron in [`CELL_TETS`].
pub const CENTRAL: [usize; 2] = [4, 4];

/// |∇f|² of the linear interpolant on tetrahedron `t` of a cell with corner values `c`, for grid
/// spacing `1/inv_h`. Corner tetrahedra are listed corner first, so their three edges run along
/// x, y and z; the central one is solved from its three face diagonals.
#[inline(always)]
pub fn gradient_squared(c: &[f64; 8], t: &[usize; 4], central: bool, inv_h: [f64; 3]) -> f64 {
    let d = if !central {
        // t[0] is the corner; t[1..] differ from it in bit 0, 1 and 2 respectively.
        let o = t[0];
        [
            (c[o ^ 1] - c[o]) * inv_h[0],
            (c[o ^ 2] - c[o]) * inv_h[1],
            (c[o ^ 4] - c[o]) * inv_h[2],
        ]
    } else {
        // Vertices P, P^3, P^5, P^6 (differing in bits {0,1}, {0,2}, {1,2}): with s_x = ±g_x h_x
        // etc., f(P^3) − f(P) = s_x + s_y and so on.
        let p = t[0];
        let sgn = |bit: usize| if p & bit == 0 { 1.0 } else { -1.0 };
        let (a, b, e) = (c[p ^ 3] - c[p], c[p ^ 5] - c[p], c[p ^ 6] - c[p]);
        // a = s_x + s_y, b = s_x + s_z, e = s_y + s_z (s = signed steps from P).
        let sx = 0.5 * (a + b - e);
        let sy = 0.5 * (a - b + e);
        let sz = 0.5 * (-a + b + e);
        [sx * sgn(1) * inv_h[0], sy * sgn(2) * inv_h[1], sz * sgn(4) * inv_h[2]]
    };
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}
