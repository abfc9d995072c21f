//! What a simulation is made of: the material in SI, the cloth model built once from a grid
//! and a rest placement, the environment (gravity, air, wind, colliders) and solver settings.

use glam::DVec3;

use crate::mesh::{BendConstraint, DistanceConstraint, Grid};
use crate::wind::Wind;

/// Multiplier on the grid-line bending stiffness k = B·width/l³. Calibrated, not trusted: the
/// exact cantilever elastica (l/c = 1.5, 2, 3) at three resolutions, `examples/calibrate.rs`,
/// and a cylinder energy test agree with 1.0 within their discretisation error; see
/// ARCHITECTURE.md for the numbers.
pub const BENDING_SCALE: f64 = 1.0;

/// Fabric mechanics in SI, converted once from KES values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Bending rigidity per unit width for curvature along the length (warp), N·m.
    pub bend_along_nm: f64,
    /// Bending rigidity per unit width for curvature across the width (weft), N·m.
    pub bend_across_nm: f64,
    /// In-plane shear rigidity per unit width, N/m per radian.
    pub shear_n_m: f64,
    /// Areal density, kg/m².
    pub areal_density_kg_m2: f64,
    /// Tensile stiffness per unit width, N/m. Default 1e4 N/m: a lace curtain then stretches
    /// about 0.1 mm under its own weight (docs/reference-values.md), i.e. near-inextensible.
    pub tensile_n_m: f64,
}

impl Material {
    /// The default tensile stiffness per unit width, N/m (see [`Material::tensile_n_m`]).
    pub const DEFAULT_TENSILE_N_M: f64 = 1.0e4;

    /// Bending length c = (B/(w·g))^(1/3) in metres, from the softer direction.
    pub fn bending_length_m(&self, gravity_m_s2: f64) -> f64 {
        let bend = self.bend_along_nm.min(self.bend_across_nm);
        (bend / (self.areal_density_kg_m2 * gravity_m_s2)).cbrt()
    }
}

/// The static part of a simulation: topology, masses, pins and constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct ClothModel {
    pub grid: Grid,
    pub material: Material,
    /// Triangles for rendering, normals and aerodynamics.
    pub triangles: Vec<[u32; 3]>,
    /// Lumped vertex masses in kg.
    pub mass_kg: Vec<f64>,
    /// Inverse masses; 0 for pinned vertices.
    pub inv_mass: Vec<f64>,
    /// Structural edges (along and across), ordered row by row from the first row.
    pub stretch: Vec<DistanceConstraint>,
    /// The two diagonals of every quad, carrying the in-plane shear rigidity.
    pub shear: Vec<DistanceConstraint>,
    /// Second-difference bending stencils along every row and column.
    pub bend: Vec<BendConstraint>,
    /// Long-range attachments (Kim et al. 2012): each free vertex may be no farther from its
    /// nearest pinned vertex than in the flat material. Unilateral; empty when switched off.
    pub tethers: Vec<Tether>,
}

/// A bending stencil at a clamp (two pinned vertices on one side, the middle one the clamp's
/// edge) and the next stencil along the same line, whose curvature the clamp's stiffness
/// follows (see [`ClothModel::clamp_compliance_scale`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clamp {
    /// The clamp's stencil, an index into [`ClothModel::bend`].
    pub stencil: usize,
    /// The next stencil along the line, away from the clamp (an index into `bend`).
    pub next: usize,
    /// The next stencil's stiffness over the clamp's plain (unscaled) stiffness.
    pub stiffness_ratio: f64,
}

/// A unilateral distance limit |x_i − x_anchor| ≤ max_m to a pinned anchor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tether {
    pub vertex: u32,
    pub anchor: u32,
    pub max_m: f64,
}

impl ClothModel {
    /// Builds the model for `grid` with `material`; `pinned[i]` holds vertex i fixed.
    /// Rest lengths and bending weights come from the flat material coordinates.
    pub fn new(grid: Grid, material: Material, pinned: &[bool]) -> Self {
        let n = grid.n_vertices();
        debug_assert_eq!(pinned.len(), n);
        let du = grid.du_m();
        let dv = grid.dv_m();
        let flat: Vec<DVec3> = (0..n)
            .map(|i| {
                let (u, v) = grid.material_uv(i);
                DVec3::new(u, v, 0.0)
            })
            .collect();
        let triangles = grid.triangles();

        let mut mass_kg = vec![0.0; n];
        for t in &triangles {
            let [a, b, c] = t.map(|k| flat[k as usize]);
            let area = 0.5 * (b - a).cross(c - a).length();
            for &k in t {
                mass_kg[k as usize] += material.areal_density_kg_m2 * area / 3.0;
            }
        }
        let inv_mass = (0..n)
            .map(|i| if pinned[i] { 0.0 } else { 1.0 / mass_kg[i] })
            .collect();

        // Stretch: an edge stands for a strip of fabric as wide as its share of the grid
        // (half at the boundary), so k = Y · share / length.
        let mut stretch = Vec::new();
        for row in 0..grid.n_along {
            for col in 0..grid.n_across - 1 {
                let share = if row == 0 || row == grid.n_along - 1 {
                    0.5 * dv
                } else {
                    dv
                };
                stretch.push(DistanceConstraint {
                    i: grid.index(row, col) as u32,
                    j: grid.index(row, col + 1) as u32,
                    rest_m: du,
                    compliance: du / (material.tensile_n_m * share),
                });
            }
            if row + 1 < grid.n_along {
                for col in 0..grid.n_across {
                    let edge_col = col == 0 || col == grid.n_across - 1;
                    let share = if edge_col { 0.5 * du } else { du };
                    stretch.push(DistanceConstraint {
                        i: grid.index(row, col) as u32,
                        j: grid.index(row + 1, col) as u32,
                        rest_m: dv,
                        compliance: dv / (material.tensile_n_m * share),
                    });
                }
            }
        }

        // Shear: a quad a×b sheared by γ changes each diagonal d by ±a·b·γ/d, so two diagonal
        // springs of stiffness k store k·a²b²γ²/d²; equal to ½·G·γ²·a·b when k = G·d²/(2ab).
        let diag = (du * du + dv * dv).sqrt();
        let shear_compliance = 2.0 * du * dv / (material.shear_n_m * diag * diag);
        let mut shear = Vec::new();
        for row in 0..grid.n_along - 1 {
            for col in 0..grid.n_across - 1 {
                let a = grid.index(row, col) as u32;
                let b = grid.index(row, col + 1) as u32;
                let c = grid.index(row + 1, col) as u32;
                let d = grid.index(row + 1, col + 1) as u32;
                for (i, j) in [(a, d), (b, c)] {
                    shear.push(DistanceConstraint {
                        i,
                        j,
                        rest_m: diag,
                        compliance: shear_compliance,
                    });
                }
            }
        }

        // Bending: second differences along every row and column. A stencil along the length
        // stands for a strip as wide as its column's share (half at the free edges), so
        // ½·k·(κl²)² = ½·B·κ²·(share·l) when k = B·share/l³.
        let mut bend = Vec::new();
        for row in 1..grid.n_along - 1 {
            for col in 0..grid.n_across {
                let share = if col == 0 || col == grid.n_across - 1 {
                    0.5 * du
                } else {
                    du
                };
                let k = BENDING_SCALE * material.bend_along_nm * share / (dv * dv * dv);
                bend.push(BendConstraint {
                    vertices: [
                        grid.index(row - 1, col),
                        grid.index(row, col),
                        grid.index(row + 1, col),
                    ]
                    .map(|v| v as u32),
                    compliance: 1.0 / k,
                });
            }
        }
        for row in 0..grid.n_along {
            for col in 1..grid.n_across - 1 {
                let share = if row == 0 || row == grid.n_along - 1 {
                    0.5 * dv
                } else {
                    dv
                };
                let k = BENDING_SCALE * material.bend_across_nm * share / (du * du * du);
                bend.push(BendConstraint {
                    vertices: [
                        grid.index(row, col - 1),
                        grid.index(row, col),
                        grid.index(row, col + 1),
                    ]
                    .map(|v| v as u32),
                    compliance: 1.0 / k,
                });
            }
        }
        // A stencil with two pinned vertices on one side sits at a clamp (zero slope there).
        // Its hinge stands for only the free half cell, where the curvature is the mirrored
        // (ghost-node) second difference 2·v/l²: energy ½·B·(2v/l²)²·(l/2) = 2 × the plain
        // stencil's. Without this the clamp acts half a cell further back (measured: a 5-segment
        // cantilever droops 1.44× the exact linear deflection, ≈ ((l + l/2)/l)⁴ at 5 segments).
        // The stepping and the static solve raise it further by the state's clamp law
        // (`clamp_compliance_scale`).
        for c in &mut bend {
            let [a, b, d] = c.vertices.map(|k| pinned[k as usize]);
            if b && (a ^ d) {
                c.compliance *= 0.5;
            }
        }
        // A bending-free cloth has no bending stencils (an infinite compliance would give NaN).
        bend.retain(|c| c.compliance.is_finite());

        Self {
            grid,
            material,
            triangles,
            mass_kg,
            inv_mass,
            stretch,
            shear,
            bend,
            tethers: Vec::new(),
        }
    }

    /// The bending stencils at clamps that have a next stencil along their line, in the order
    /// of `bend`. A clamp stencil [p, c, q] has p and c pinned and q free (or the reverse);
    /// its next stencil is the one centred on q with c at one end.
    pub fn clamps(&self) -> Vec<Clamp> {
        let pinned = |v: u32| self.inv_mass[v as usize] == 0.0;
        // Stencils by middle vertex (at most one along and one across each vertex).
        let mut by_middle: Vec<Vec<usize>> = vec![Vec::new(); self.inv_mass.len()];
        for (k, c) in self.bend.iter().enumerate() {
            by_middle[c.vertices[1] as usize].push(k);
        }
        let mut clamps = Vec::new();
        for (k, c) in self.bend.iter().enumerate() {
            let [a, b, d] = c.vertices;
            if !pinned(b) || pinned(a) == pinned(d) {
                continue;
            }
            let free = if pinned(a) { d } else { a };
            let next = by_middle[free as usize].iter().copied().find(|&n| {
                let [na, _, nd] = self.bend[n].vertices;
                na == b || nd == b
            });
            if let Some(next) = next {
                // The stored clamp compliance is the plain one halved (see `new`).
                let stiffness_ratio = 2.0 * c.compliance / self.bend[next].compliance;
                if stiffness_ratio.is_finite() && stiffness_ratio > 0.0 {
                    clamps.push(Clamp {
                        stencil: k,
                        next,
                        stiffness_ratio,
                    });
                }
            }
        }
        clamps
    }

    /// The factor on a clamp stencil's stored compliance at positions `x`, in [2/3, 1]: the
    /// clamp's stiffness is f times the plain stencil's, f = 3 − ρ/2 with ρ the next stencil's
    /// bending moment over the clamp's plain one, (k_next/k)·(v_next·v)/|v|² for the stencils'
    /// second differences v, bounded to [0, 2] (so f ∈ [2, 3]; f = 2 for a straight strip).
    ///
    /// Why: with the plain mirrored clamp (f = 2) the first free vertex misses the κ′(0)·l³/6
    /// term of its Taylor series, a clamp rotation of V·l²/(6B) for the shear force V there,
    /// which makes a coarse cantilever droop too far (the tip by (l/L)² under its own weight,
    /// 4 % at five edges). The clamp stiffness that cancels it is f = 2/(1 − l·V/(3M)), and
    /// l·V/M ≈ 1 − M_next/M_clamp from the two stencils, which gives f = 3 − ρ/2; under a tip
    /// load it makes the linear cantilever exact (`scripts/cantilever_chain.py`). The law
    /// depends on the state, so the dynamic step evaluates it at the start of each substep
    /// and the static solve at each Newton iterate.
    pub fn clamp_compliance_scale(&self, clamp: &Clamp, x: &[DVec3]) -> f64 {
        let second_difference = |k: usize| {
            let [a, b, d] = self.bend[k].vertices.map(|v| x[v as usize]);
            a - b * 2.0 + d
        };
        let v = second_difference(clamp.stencil);
        let v_next = second_difference(clamp.next);
        let vv = v.length_squared();
        let rho = clamp.stiffness_ratio * v_next.dot(v) / vv;
        if !(vv > 0.0 && rho.is_finite()) {
            return 1.0;
        }
        2.0 / (3.0 - 0.5 * rho.clamp(0.0, 2.0))
    }

    /// Sets the compliance of each of `clamps`' stencils in `compliance` (one per stencil of
    /// `bend`) to its stored one scaled by the clamp law at `x`; the others are left as they
    /// are.
    pub fn apply_clamp_law(&self, clamps: &[Clamp], x: &[DVec3], compliance: &mut [f64]) {
        for clamp in clamps {
            compliance[clamp.stencil] =
                self.bend[clamp.stencil].compliance * self.clamp_compliance_scale(clamp, x);
        }
    }

    /// Slack of the long-range attachments: a vertex may be 1 % farther from its anchor than in
    /// the flat material. Tight tethers (0 %) project every vertex of a swinging strip radially
    /// and shift a chain's first frequency by 6 % (measured); with 1 % slack they stay inactive
    /// whenever the solver's own stretch error is below 1 % (the reference preset's is 0.07 %)
    /// and only cap the coarse presets' stretch.
    pub const TETHER_SLACK: f64 = 0.01;

    /// Adds long-range attachments from every free vertex to its nearest pinned vertex (in the
    /// material). One Gauss–Seidel sweep per substep lets a long hanging cloth stretch by
    /// percent (measured, see ARCHITECTURE.md); these cap that solver error at
    /// [`ClothModel::TETHER_SLACK`].
    pub fn with_tethers(mut self) -> Self {
        let anchors: Vec<usize> = (0..self.inv_mass.len())
            .filter(|&i| self.is_pinned(i))
            .collect();
        if anchors.is_empty() {
            return self;
        }
        let uv = |i: usize| self.grid.material_uv(i);
        self.tethers = (0..self.inv_mass.len())
            .filter(|&i| !self.is_pinned(i))
            .map(|i| {
                let (u, v) = uv(i);
                let (anchor, max_m) = anchors
                    .iter()
                    .map(|&a| {
                        let (au, av) = uv(a);
                        (a, ((u - au).powi(2) + (v - av).powi(2)).sqrt())
                    })
                    .fold((anchors[0], f64::INFINITY), |best, c| {
                        if c.1 < best.1 { c } else { best }
                    });
                Tether {
                    vertex: i as u32,
                    anchor: anchor as u32,
                    max_m: max_m * (1.0 + Self::TETHER_SLACK),
                }
            })
            .collect();
        self
    }

    /// Whether vertex `i` is pinned.
    pub fn is_pinned(&self, i: usize) -> bool {
        self.inv_mass[i] == 0.0
    }

    /// The highest local angular frequency of the bending stencils, rad/s:
    /// max over stencils of √(k·(w₀ + 4w₁ + w₂)). Substeps must resolve it (h·ω ≪ 1).
    pub fn max_bending_omega(&self) -> f64 {
        self.bend
            .iter()
            .map(|c| {
                let [a, b, d] = c.vertices.map(|k| self.inv_mass[k as usize]);
                ((a + 4.0 * b + d) / c.compliance).sqrt()
            })
            .fold(0.0, f64::max)
    }

    /// Number of constraints of all kinds.
    pub fn n_constraints(&self) -> usize {
        self.stretch.len() + self.shear.len() + self.bend.len()
    }
}

/// A half-space collider: points must stay on the side `normal` points to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub point: DVec3,
    /// Unit normal.
    pub normal: DVec3,
}

/// Everything outside the cloth that acts on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Environment {
    /// Gravity acceleration, m/s² (default (0, −9.80665, 0): y is up).
    pub gravity_m_s2: DVec3,
    /// Viscous velocity damping rate, 1/s (stands for internal friction; 0 = none).
    pub damping_per_s: f64,
    /// Air density, kg/m³ (1.2 at room conditions).
    pub air_density_kg_m3: f64,
    /// Drag coefficient for air flow through the triangle normals (≈1 for a flat plate face on;
    /// 0 switches air off).
    pub drag_coefficient: f64,
    /// The breeze; `None` is still air.
    pub wind: Option<Wind>,
    /// Planes the cloth may not cross (wall/window behind, floor).
    pub colliders: Vec<Plane>,
    /// Distance kept from colliders, m.
    pub collision_thickness_m: f64,
    /// Coulomb friction coefficient against colliders.
    pub friction: f64,
}

impl Default for Environment {
    fn default() -> Self {
        Self {
            gravity_m_s2: DVec3::new(0.0, -9.80665, 0.0),
            damping_per_s: 0.0,
            air_density_kg_m3: 1.2,
            drag_coefficient: 0.0,
            wind: None,
            colliders: Vec::new(),
            collision_thickness_m: 0.002,
            friction: 0.3,
        }
    }
}

/// How hard the solver works: XPBD small steps (many substeps, few iterations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
    /// Substeps per simulated second; a step of dt uses ceil(dt · this) equal substeps.
    pub substeps_per_s: f64,
    /// Constraint iterations per substep.
    pub iterations: u32,
    /// Extra Gauss–Seidel sweeps over the stretch constraints alone after the iterations of
    /// each substep (their multipliers carry on from the full sweeps). Stretch is the stiffest
    /// and the slowest to converge part of a hanging cloth under load; a stretch-only sweep
    /// costs about a third of a full one.
    pub stretch_sweeps: u32,
    /// Direct solves of every column's stretch along the length per substep, after the sweeps
    /// (each one exact for the linearised chain: see the solver's `solve_chain`). One sweep
    /// lets a long hanging column stretch by percent under load; a direct solve does not.
    pub along_solves: u32,
    /// The same for every row's stretch across the width, after the along solves.
    pub across_solves: u32,
    /// Direct solves of every column's and every row's bending per substep, each followed by
    /// the chain's stretch (see the solver's `solve_chain_bending`); the bending then leaves
    /// the sweeps. One sweep only resolves a bending stencil whose period the substep
    /// resolves (h·ω < 1); where the substep cap binds, a fine strip droops like a chain
    /// without these.
    pub bend_solves: u32,
    /// Threads that step the cloth: 0 = one per core. The result is bitwise the same for any
    /// number: the sweep runs over a fixed partition of the grid into bands of columns, not
    /// over the threads.
    pub threads: u32,
}

/// Everything `step` reads: the model, the environment and the solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ClothParams {
    pub model: ClothModel,
    pub environment: Environment,
    pub solver: SolverSettings,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A strip 3 vertices wide and 6 long, clamped by its first two rows.
    fn clamped_strip() -> ClothModel {
        let grid = Grid {
            n_across: 3,
            n_along: 6,
            width_m: 0.02,
            length_m: 0.05,
        };
        let material = Material {
            bend_along_nm: 2e-6,
            bend_across_nm: 1e-6,
            shear_n_m: 5.0,
            areal_density_kg_m2: 0.06,
            tensile_n_m: Material::DEFAULT_TENSILE_N_M,
        };
        let mut pinned = vec![false; grid.n_vertices()];
        pinned[..6].fill(true);
        ClothModel::new(grid, material, &pinned)
    }

    /// Positions of the strip bent along its length by `turn(k)` radians at row k.
    fn bent(model: &ClothModel, turn: impl Fn(usize) -> f64) -> Vec<DVec3> {
        let grid = &model.grid;
        let e = grid.length_m / (grid.n_along - 1) as f64;
        let mut x = vec![DVec3::ZERO; grid.n_vertices()];
        let (mut p, mut angle) = (DVec3::ZERO, 0.0);
        for row in 0..grid.n_along {
            if row >= 2 {
                angle += turn(row - 1);
            }
            if row >= 1 {
                p += DVec3::new(angle.cos(), -angle.sin(), 0.0) * e;
            }
            for col in 0..grid.n_across {
                x[grid.index(row, col)] = p + DVec3::Z * (col as f64 * 0.01);
            }
        }
        x
    }

    #[test]
    fn the_clamp_law_follows_the_next_stencils_curvature() {
        let model = clamped_strip();
        let clamps = model.clamps();
        // One clamp per column, the along stencil over rows 0–2; its next one is rows 1–3.
        assert_eq!(clamps.len(), 3);
        for c in &clamps {
            let [a, b, d] = model.bend[c.stencil].vertices.map(|v| v as usize / 3);
            assert_eq!((a, b, d), (0, 1, 2));
            let [a, b, d] = model.bend[c.next].vertices.map(|v| v as usize / 3);
            assert_eq!((a, b, d), (1, 2, 3));
            assert!((c.stiffness_ratio - 1.0).abs() < 1e-12, "{c:?}");
        }
        let scale = |x: &[DVec3]| model.clamp_compliance_scale(&clamps[1], x);
        // Straight: the mirrored clamp alone (f = 2).
        assert_eq!(scale(&bent(&model, |_| 0.0)), 1.0);
        // Turns t₁ at the clamp and t₂ next: the second differences are 2e·sin(t/2) long and
        // (t₁ + t₂)/2 apart, so ρ = sin(t₂/2)/sin(t₁/2)·cos((t₁ + t₂)/2) and f = 3 − ρ/2.
        let expected = |t1: f64, t2: f64| {
            let rho = (0.5 * t2).sin() / (0.5 * t1).sin() * (0.5 * (t1 + t2)).cos();
            2.0 / (3.0 - 0.5 * rho)
        };
        // An arc (equal turns): ρ ≈ 1, f ≈ 2.5.
        let arc = scale(&bent(&model, |_| 0.1));
        assert!((arc - expected(0.1, 0.1)).abs() < 1e-12, "{arc}");
        assert!((arc - 0.8).abs() < 2e-3);
        // A moment falling off from the clamp, as under a tip load: ρ ≈ 0.8, f ≈ 2.6.
        let falling = scale(&bent(&model, |k| if k == 1 { 0.1 } else { 0.08 }));
        assert!((falling - expected(0.1, 0.08)).abs() < 1e-12, "{falling}");
        // Curvature of the other sign beyond the clamp, or none at the clamp: bounded.
        assert!(
            (scale(&bent(&model, |k| if k == 1 { 0.1 } else { -0.1 })) - 2.0 / 3.0).abs() < 1e-12
        );
        assert_eq!(
            scale(&bent(&model, |k| if k == 1 { 0.0 } else { 0.1 })),
            1.0
        );
        // Never NaN: positions that coincide give the plain clamp.
        assert_eq!(scale(&vec![DVec3::ZERO; 18]), 1.0);
    }
}
