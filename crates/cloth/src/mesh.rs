//! The cloth grid: vertex layout, triangles and the constraint sets built from the rest shape.
//!
//! Vertices form a grid of `n_across × n_along` in material coordinates (u across the width,
//! v along the length). Vertex `(row, col)` — row along the length, col across — has index
//! `row * n_across + col` ("row-major along the length"). Each quad is split along one diagonal,
//! alternating in a checkerboard so the triangulation has no handedness.

/// Grid topology and rest shape in material coordinates (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Vertices across the width (columns).
    pub n_across: usize,
    /// Vertices along the length (rows).
    pub n_along: usize,
    /// Material width in metres.
    pub width_m: f64,
    /// Material length in metres.
    pub length_m: f64,
}

impl Grid {
    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.n_across * self.n_along
    }

    /// Index of vertex (row along the length, column across).
    pub fn index(&self, row: usize, col: usize) -> usize {
        row * self.n_across + col
    }

    /// Edge length across the width.
    pub fn du_m(&self) -> f64 {
        self.width_m / (self.n_across - 1) as f64
    }

    /// Edge length along the length.
    pub fn dv_m(&self) -> f64 {
        self.length_m / (self.n_along - 1) as f64
    }

    /// Material coordinates (u across, v along) of a vertex, in metres.
    pub fn material_uv(&self, index: usize) -> (f64, f64) {
        let row = index / self.n_across;
        let col = index % self.n_across;
        (col as f64 * self.du_m(), row as f64 * self.dv_m())
    }

    /// Triangles (counter-clockwise in the (u, v) plane), alternating diagonals.
    pub fn triangles(&self) -> Vec<[u32; 3]> {
        let mut triangles = Vec::with_capacity(2 * (self.n_across - 1) * (self.n_along - 1));
        for row in 0..self.n_along - 1 {
            for col in 0..self.n_across - 1 {
                let a = self.index(row, col) as u32;
                let b = self.index(row, col + 1) as u32;
                let c = self.index(row + 1, col) as u32;
                let d = self.index(row + 1, col + 1) as u32;
                if (row + col) % 2 == 0 {
                    triangles.push([a, b, d]);
                    triangles.push([a, d, c]);
                } else {
                    triangles.push([a, b, c]);
                    triangles.push([b, d, c]);
                }
            }
        }
        triangles
    }
}

/// A distance constraint |x_i − x_j| = rest with XPBD compliance (m/N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceConstraint {
    pub i: u32,
    pub j: u32,
    pub rest_m: f64,
    /// Compliance α = 1/k in m/N.
    pub compliance: f64,
}

/// Bending along one grid line: the energy ½·k·|x₀ − 2x₁ + x₂|² of three consecutive vertices,
/// a second difference ≈ κ·l² for segments of length l bent to curvature κ. Linear in x, so
/// its gradient is constant and the XPBD projection is exact in one step for a lone stencil.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BendConstraint {
    /// Three consecutive vertices along a row or column, the middle one second.
    pub vertices: [u32; 3],
    /// Compliance α = 1/k in m/N (k = B · strip width / l³).
    pub compliance: f64,
}
