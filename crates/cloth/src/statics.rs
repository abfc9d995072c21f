//! Static equilibrium: the configuration where the elastic forces of the stretch, shear and
//! bending springs balance gravity (and the colliders' contact forces), found directly rather
//! than by waiting for a swinging cloth to settle.
//!
//! The potential E(x) = Σ ½k(|xᵢ − xⱼ| − l)² (stretch, shear) + Σ ½k|x₀ − 2x₁ + x₂|²
//! (bending) − Σ mᵢ g·xᵢ + Σ ½k_c·max(0, depth)² (colliders, frictionless) is minimised by
//! damped Newton: (H + μM)Δ = −∇E with H the exact Hessian (a failed factorisation, i.e. an
//! indefinite H + μM, retries with a larger μ), a backtracking line search on the change of E
//! summed term by term, and μ (1/s², a pseudo-time step τ = 1/√μ) shrunk after each full step
//! and grown after each cut one, so far from equilibrium a step is an implicit-Euler step of a
//! heavily damped motion and near it a plain Newton step. The stretch and shear stiffness are
//! raised to the model's in stages by factors of 10 (see `MIN_IN_PLANE_SCALE`). The linear system
//! is solved by a banded Cholesky factorisation in the vertex order (rows or columns of the
//! grid, whichever gives the narrower band). Unlike the XPBD stepping, the answer does not
//! depend on any substep: it is the minimiser of the discrete energy, so refining the grid
//! converges to the continuum (second order, measured on the cantilever elastica).
//!
//! Wind, air drag, viscous damping, tethers and friction do not act on an equilibrium at rest
//! and are ignored.

use glam::DVec3;

use crate::model::{Clamp, ClothParams};
use crate::solver::ClothState;

/// How hard the static solve works and when it stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticSettings {
    /// Stop when the largest residual force on a free vertex is at most this fraction of the
    /// heaviest free vertex's weight (default 1e-7: far below anything visible, and well above
    /// the round-off of the stiff stretch springs, ≈ 1e-9 of a vertex weight on fine grids).
    pub residual_tolerance: f64,
    /// Newton iterations at most (default 200; a large cantilever droop takes 15–40).
    pub max_iterations: usize,
}

impl Default for StaticSettings {
    fn default() -> Self {
        Self {
            residual_tolerance: 1e-7,
            max_iterations: 200,
        }
    }
}

/// How settled a static solve left the cloth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StaticReport {
    /// The residual reached `tolerance_n`.
    pub converged: bool,
    /// Newton iterations taken.
    pub iterations: usize,
    /// Largest residual force on a free vertex, N.
    pub max_residual_n: f64,
    /// `max_residual_n` over the heaviest free vertex's weight (dimensionless).
    pub relative_residual: f64,
    /// The potential energy at the end, J (gravity relative to the world origin).
    pub energy_j: f64,
    /// The residual the solve stopped at or below, N: the tolerance, or the round-off floor
    /// of the stiffest spring's force where that is larger (fine grids of a stiff fabric).
    pub tolerance_n: f64,
    /// Half-bandwidth of the factorised system, in unknowns (its cost is n·b²/2).
    pub half_bandwidth: usize,
}

/// The stretch and shear stiffness are scaled by 10⁻ᵏ, …, 0.1, 1 in stages. A Newton step
/// turns a strip along its tangents, which lengthens its edges to second order; with
/// near-inextensible edges (1e4 N/m against a bending stiffness of 0.1 N/m per stencil) the
/// line search then allows only a sliver of the turn per step (measured: a 3 bending-length
/// cantilever still 30° short of its droop after 200 steps). Softened edges let the first
/// stages turn the strip in a few steps; each later stage starts close to its answer.
/// The softest stage is chosen per cloth (a gravity strain of 1 %) but never below this.
const MIN_IN_PLANE_SCALE: f64 = 1e-6;

/// Residual (in heaviest-vertex weights) at which a softened stage hands over.
const STAGE_TOLERANCE: f64 = 1e-3;

/// The round-off floor of the residual, in ulps of the largest coordinate times the stiffest
/// spring (measured: solves stall between 4 and 60 ulps, the sum of several springs at a vertex).
const ROUND_OFF_ULPS: f64 = 128.0;

/// Newton steps at most per softened stage.
const STAGE_MAX_ITERATIONS: usize = 40;

/// What the energy is made of in one stage of the solve.
#[derive(Debug, Clone)]
struct Terms {
    /// Collider penalty stiffness, N/m.
    contact_k: f64,
    /// Factor on the stretch and shear stiffness (1 = the model's).
    in_plane_scale: f64,
    /// Each bending stencil's compliance: the model's, the clamps' by the clamp law at the
    /// positions last given to [`Terms::set_clamps`].
    bend_compliance: Vec<f64>,
    clamps: Vec<Clamp>,
}

impl Terms {
    /// The terms of `params` with the clamp law evaluated at `x`.
    fn new(params: &ClothParams, x: &[DVec3], contact_k: f64, in_plane_scale: f64) -> Self {
        let model = &params.model;
        let mut terms = Self {
            contact_k,
            in_plane_scale,
            bend_compliance: model.bend.iter().map(|c| c.compliance).collect(),
            clamps: model.clamps(),
        };
        terms.set_clamps(params, x);
        terms
    }

    /// Evaluates the clamp law at `x`.
    fn set_clamps(&mut self, params: &ClothParams, x: &[DVec3]) {
        params
            .model
            .apply_clamp_law(&self.clamps, x, &mut self.bend_compliance);
    }
}

/// Penalty stiffness of a collider, per metre of penetration, in units of the heaviest free
/// vertex's weight: a vertex resting on a plane sinks into its thickness by about 1 µm.
const CONTACT_STIFFNESS_PER_WEIGHT: f64 = 1e6;

/// Finds the static equilibrium of `params` starting from `state.positions`, writes it into
/// `state` (velocities zero, time unchanged) and reports how settled it is.
pub fn solve_static(
    state: &mut ClothState,
    params: &ClothParams,
    settings: &StaticSettings,
) -> StaticReport {
    let model = &params.model;
    let n_vertices = state.positions.len();
    let order = VertexOrder::narrowest(params);
    let n = 3 * n_vertices;
    let b = 3 * order.vertex_bandwidth + 2;
    let g = params.environment.gravity_m_s2;
    let force_scale = force_scale_n(params);
    let contact_k = CONTACT_STIFFNESS_PER_WEIGHT * force_scale;
    // The residual cannot go below the round-off of the stiffest spring's force: a length
    // known to a few ulps of the coordinates, times its stiffness.
    let extent = state
        .positions
        .iter()
        .fold(0.0f64, |m, p| m.max(p.abs().max_element()));
    let k_max = model
        .stretch
        .iter()
        .chain(&model.shear)
        .map(|c| 1.0 / c.compliance)
        .fold(0.0, f64::max);
    let round_off_n = ROUND_OFF_ULPS * f64::EPSILON * k_max * extent.max(1e-3);
    let tolerance_n = (settings.residual_tolerance * force_scale).max(round_off_n);

    let mut x = state.positions.clone();
    let mut gradient = vec![DVec3::ZERO; n_vertices];
    let mut band = Band::new(n, b);
    let mut rhs = vec![0.0; n];
    let mut trial = x.clone();
    let mut iterations = 0;
    let mut residual = f64::INFINITY;
    let mut converged = false;
    // μ starts as a pseudo-time step of 0.1 s (a cloth falls 5 cm in it) and adapts.
    let mut mu = 100.0;
    // Soften no further than a gravity strain of 1 %: softer, the first stage would let the
    // cloth sag far and the later ones spend their steps pulling it back.
    let tensile = model.material.tensile_n_m;
    let length = model.grid.length_m.max(model.grid.width_m);
    let softest = (100.0 * model.material.areal_density_kg_m2 * g.length() * length / tensile)
        .clamp(MIN_IN_PLANE_SCALE, 1.0);
    let mut stages = vec![1.0];
    while stages[0] / 10.0 >= softest {
        stages.insert(0, stages[0] / 10.0);
    }
    for (stage, &in_plane_scale) in stages.iter().enumerate() {
        let last = stage + 1 == stages.len();
        let mut terms = Terms::new(params, &x, contact_k, in_plane_scale);
        // The softened stages only need to bring the shape close: a loose stop.
        let stage_tolerance = if last {
            tolerance_n
        } else {
            (STAGE_TOLERANCE * force_scale).max(tolerance_n)
        };
        let mut stage_iterations = 0;
        residual = gradient_into(&x, params, &terms, &mut gradient);
        converged = residual <= stage_tolerance;
        while !converged
            && iterations < settings.max_iterations
            && (last || stage_iterations < STAGE_MAX_ITERATIONS)
        {
            iterations += 1;
            stage_iterations += 1;
            // Solve (H + μM)Δ = −∇E; a failed factorisation (an indefinite H far from the
            // equilibrium) retries with a larger μ.
            let solved = loop {
                band.clear();
                assemble(&x, params, &terms, mu, &order, &mut band);
                if band.factor() {
                    break true;
                }
                mu = (mu * 10.0).max(1e-6);
                if mu > 1e15 {
                    break false;
                }
            };
            if !solved {
                break;
            }
            for (v, g) in gradient.iter().enumerate() {
                let p = 3 * order.position[v];
                rhs[p] = -g.x;
                rhs[p + 1] = -g.y;
                rhs[p + 2] = -g.z;
            }
            band.solve(&mut rhs);
            let slope: f64 = (0..n_vertices)
                .map(|v| {
                    let p = 3 * order.position[v];
                    gradient[v].dot(DVec3::new(rhs[p], rhs[p + 1], rhs[p + 2]))
                })
                .sum();
            if slope >= 0.0 {
                // Not a descent direction (round-off at the bottom of the valley).
                mu = (mu * 10.0).max(1e-6);
                continue;
            }
            let mut step_length = 1.0;
            let accepted = loop {
                for v in 0..n_vertices {
                    let p = 3 * order.position[v];
                    trial[v] = x[v] + DVec3::new(rhs[p], rhs[p + 1], rhs[p + 2]) * step_length;
                }
                let change = potential_change(&x, &trial, params, &terms);
                if change <= 1e-4 * step_length * slope {
                    break true;
                }
                step_length *= 0.5;
                if step_length < 1e-3 {
                    break false;
                }
            };
            if accepted {
                std::mem::swap(&mut x, &mut trial);
                mu = if step_length == 1.0 {
                    mu / 8.0
                } else {
                    mu * 4.0
                };
            } else {
                mu = (mu * 10.0).max(1e-6);
            }
            // The clamps' stiffness follows the state: the residual is that of the clamp law
            // at the new iterate, so a converged solve is its fixed point.
            terms.set_clamps(params, &x);
            residual = gradient_into(&x, params, &terms, &mut gradient);
            converged = residual <= stage_tolerance;
        }
    }
    let energy_j = potential(&x, params, &Terms::new(params, &x, contact_k, 1.0));
    state.positions = x;
    state.previous.copy_from_slice(&state.positions);
    state.velocities.fill(DVec3::ZERO);
    StaticReport {
        converged,
        iterations,
        max_residual_n: residual,
        relative_residual: residual / force_scale,
        energy_j,
        tolerance_n,
        half_bandwidth: b,
    }
}

/// The force the residuals and the contact stiffness are measured against: the heaviest free
/// vertex's weight, N (with no gravity there is no weight: the heaviest vertex's mass per
/// m/s²).
fn force_scale_n(params: &ClothParams) -> f64 {
    let model = &params.model;
    let g = params.environment.gravity_m_s2.length();
    let max_weight = (0..model.mass_kg.len())
        .filter(|&i| !model.is_pinned(i))
        .map(|i| model.mass_kg[i] * g)
        .fold(0.0, f64::max);
    if max_weight > 0.0 {
        max_weight
    } else {
        model
            .mass_kg
            .iter()
            .copied()
            .fold(0.0, f64::max)
            .max(1e-300)
    }
}

/// The residual force of `state` under `params` (gravity, springs, colliders): the largest
/// |∇E| on a free vertex, N. Independent of the solver, for checking an equilibrium.
pub fn max_residual_force_n(state: &ClothState, params: &ClothParams) -> f64 {
    let force_scale = force_scale_n(params);
    let mut gradient = vec![DVec3::ZERO; state.positions.len()];
    gradient_into(
        &state.positions,
        params,
        &Terms::new(
            params,
            &state.positions,
            CONTACT_STIFFNESS_PER_WEIGHT * force_scale,
            1.0,
        ),
        &mut gradient,
    )
}

/// The potential energy E(x), J.
fn potential(x: &[DVec3], params: &ClothParams, terms: &Terms) -> f64 {
    let model = &params.model;
    let env = &params.environment;
    let mut e = 0.0;
    for c in model.stretch.iter().chain(&model.shear) {
        let s = (x[c.i as usize] - x[c.j as usize]).length() - c.rest_m;
        e += 0.5 * s * s * terms.in_plane_scale / c.compliance;
    }
    for (c, compliance) in model.bend.iter().zip(&terms.bend_compliance) {
        let [a, b, d] = c.vertices.map(|k| k as usize);
        e += 0.5 * (x[a] - x[b] * 2.0 + x[d]).length_squared() / compliance;
    }
    for (i, p) in x.iter().enumerate() {
        if model.is_pinned(i) {
            continue;
        }
        e -= model.mass_kg[i] * env.gravity_m_s2.dot(*p);
        for plane in &env.colliders {
            let depth = env.collision_thickness_m - (*p - plane.point).dot(plane.normal);
            if depth > 0.0 {
                e += 0.5 * terms.contact_k * depth * depth;
            }
        }
    }
    e
}

/// E(`to`) − E(`from`), J, summed term by term from differences (each term's change is
/// computed without forming the two large values), so that the line search still sees the
/// decrease near the equilibrium, where it is far below the round-off of E itself.
fn potential_change(from: &[DVec3], to: &[DVec3], params: &ClothParams, terms: &Terms) -> f64 {
    let model = &params.model;
    let env = &params.environment;
    let mut change = 0.0;
    for c in model.stretch.iter().chain(&model.shear) {
        let (i, j) = (c.i as usize, c.j as usize);
        let (d0, d1) = (from[i] - from[j], to[i] - to[j]);
        let (l0, l1) = (d0.length(), d1.length());
        // s₁² − s₀² = (l₁ − l₀)(l₁ + l₀ − 2l), with l₁ − l₀ = (d₁ − d₀)·(d₁ + d₀)/(l₁ + l₀).
        let dl = if l0 + l1 > 0.0 {
            (d1 - d0).dot(d1 + d0) / (l1 + l0)
        } else {
            0.0
        };
        change += 0.5 * dl * (l1 + l0 - 2.0 * c.rest_m) * terms.in_plane_scale / c.compliance;
    }
    for (c, compliance) in model.bend.iter().zip(&terms.bend_compliance) {
        let [a, b, d] = c.vertices.map(|k| k as usize);
        let v0 = from[a] - from[b] * 2.0 + from[d];
        let dv = (to[a] - from[a]) - (to[b] - from[b]) * 2.0 + (to[d] - from[d]);
        change += 0.5 * dv.dot(v0 * 2.0 + dv) / compliance;
    }
    for i in 0..from.len() {
        if model.is_pinned(i) {
            continue;
        }
        change -= model.mass_kg[i] * env.gravity_m_s2.dot(to[i] - from[i]);
        for plane in &env.colliders {
            let depth = |p: DVec3| {
                (env.collision_thickness_m - (p - plane.point).dot(plane.normal)).max(0.0)
            };
            let (a, b) = (depth(from[i]), depth(to[i]));
            change += 0.5 * terms.contact_k * (b - a) * (b + a);
        }
    }
    change
}

/// Writes ∇E into `gradient` (zero on pinned vertices) and returns the largest |∇E| of a
/// free vertex, N.
fn gradient_into(x: &[DVec3], params: &ClothParams, terms: &Terms, gradient: &mut [DVec3]) -> f64 {
    let model = &params.model;
    let env = &params.environment;
    gradient.fill(DVec3::ZERO);
    for c in model.stretch.iter().chain(&model.shear) {
        let (i, j) = (c.i as usize, c.j as usize);
        let d = x[i] - x[j];
        let len = d.length();
        if len < 1e-15 {
            continue;
        }
        let f = d * ((len - c.rest_m) * terms.in_plane_scale / (c.compliance * len));
        gradient[i] += f;
        gradient[j] -= f;
    }
    for (c, compliance) in model.bend.iter().zip(&terms.bend_compliance) {
        let [a, b, d] = c.vertices.map(|k| k as usize);
        let v = (x[a] - x[b] * 2.0 + x[d]) / compliance;
        gradient[a] += v;
        gradient[b] -= v * 2.0;
        gradient[d] += v;
    }
    let mut max = 0.0f64;
    for (i, g) in gradient.iter_mut().enumerate() {
        if model.is_pinned(i) {
            *g = DVec3::ZERO;
            continue;
        }
        *g -= env.gravity_m_s2 * model.mass_kg[i];
        for plane in &env.colliders {
            let depth = env.collision_thickness_m - (x[i] - plane.point).dot(plane.normal);
            if depth > 0.0 {
                *g -= plane.normal * (terms.contact_k * depth);
            }
        }
        max = max.max(g.length());
    }
    max
}

/// Adds H + μM (pinned vertices: identity rows) into `band`.
fn assemble(
    x: &[DVec3],
    params: &ClothParams,
    terms: &Terms,
    mu: f64,
    order: &VertexOrder,
    band: &mut Band,
) {
    let model = &params.model;
    let env = &params.environment;
    let free = |v: usize| !model.is_pinned(v);
    let add_block = |band: &mut Band, vi: usize, vj: usize, h: &[[f64; 3]; 3]| {
        if !free(vi) || !free(vj) {
            return;
        }
        let (pi, pj) = (order.position[vi], order.position[vj]);
        let (hi, lo) = if pi >= pj { (pi, pj) } else { (pj, pi) };
        for (r, h_row) in h.iter().enumerate() {
            for (c, &value) in h_row.iter().enumerate() {
                let (row, col) = (3 * hi + r, 3 * lo + c);
                if row >= col {
                    band.add(row, col, value);
                }
            }
        }
    };
    for c in model.stretch.iter().chain(&model.shear) {
        let (i, j) = (c.i as usize, c.j as usize);
        let d = x[i] - x[j];
        let len = d.length();
        if len < 1e-15 {
            continue;
        }
        let k = terms.in_plane_scale / c.compliance;
        let n = d / len;
        // k·[n nᵀ + (1 − l/|d|)(I − n nᵀ)], the exact Hessian. A compressed spring's
        // transverse term is negative (its tendency to buckle); it is kept, because cutting it
        // at 0 over-stiffens exactly the bending modes (a strain of 1e-4 in a 1e4 N/m spring
        // outweighs a fine grid's bending stiffness) and Newton then crawls. Where the sum is
        // indefinite, the factorisation fails and μ grows.
        let t = 1.0 - c.rest_m / len;
        let mut h = [[0.0; 3]; 3];
        for (r, row) in h.iter_mut().enumerate() {
            for (col, value) in row.iter_mut().enumerate() {
                let nn = n[r] * n[col];
                let id = if r == col { 1.0 } else { 0.0 };
                *value = k * (nn + t * (id - nn));
            }
        }
        let neg = h.map(|row| row.map(|v| -v));
        add_block(band, i, i, &h);
        add_block(band, j, j, &h);
        add_block(band, i, j, &neg);
    }
    for (c, compliance) in model.bend.iter().zip(&terms.bend_compliance) {
        let k = 1.0 / compliance;
        let w = [1.0, -2.0, 1.0];
        for (p, &vp) in c.vertices.iter().enumerate() {
            for (q, &vq) in c.vertices.iter().enumerate().take(p + 1) {
                let s = k * w[p] * w[q];
                let h = [[s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]];
                if p == q {
                    add_block(band, vp as usize, vp as usize, &h);
                } else {
                    // Both (p, q) and (q, p) land on the same lower-triangle entries.
                    add_block(band, vp as usize, vq as usize, &h);
                }
            }
        }
    }
    for (v, &xv) in x.iter().enumerate() {
        let p = 3 * order.position[v];
        if !free(v) {
            for r in 0..3 {
                band.add(p + r, p + r, 1.0);
            }
            continue;
        }
        let m = mu * model.mass_kg[v];
        for r in 0..3 {
            band.add(p + r, p + r, m);
        }
        for plane in &env.colliders {
            let depth = env.collision_thickness_m - (xv - plane.point).dot(plane.normal);
            if depth > 0.0 {
                let nrm = plane.normal;
                for r in 0..3 {
                    for c in 0..=r {
                        band.add(p + r, p + c, terms.contact_k * nrm[r] * nrm[c]);
                    }
                }
            }
        }
    }
}

/// A permutation of the vertices that keeps every constraint's vertices close together.
#[derive(Debug, Clone)]
struct VertexOrder {
    /// Position of each vertex in the factorised order.
    position: Vec<usize>,
    /// Largest distance in that order between two vertices of one constraint.
    vertex_bandwidth: usize,
}

impl VertexOrder {
    /// Row-major (the model's own order) or column-major, whichever has the narrower band.
    fn narrowest(params: &ClothParams) -> Self {
        let grid = &params.model.grid;
        let row_major: Vec<usize> = (0..grid.n_vertices()).collect();
        let column_major: Vec<usize> = (0..grid.n_vertices())
            .map(|i| (i % grid.n_across) * grid.n_along + i / grid.n_across)
            .collect();
        [row_major, column_major]
            .into_iter()
            .map(|position| {
                let vertex_bandwidth = bandwidth(params, &position);
                Self {
                    position,
                    vertex_bandwidth,
                }
            })
            .min_by_key(|o| o.vertex_bandwidth)
            .expect("two candidates")
    }
}

fn bandwidth(params: &ClothParams, position: &[usize]) -> usize {
    let model = &params.model;
    let span = |vs: &[u32]| {
        let p: Vec<usize> = vs.iter().map(|&v| position[v as usize]).collect();
        p.iter().max().unwrap_or(&0) - p.iter().min().unwrap_or(&0)
    };
    model
        .stretch
        .iter()
        .chain(&model.shear)
        .map(|c| span(&[c.i, c.j]))
        .chain(model.bend.iter().map(|c| span(&c.vertices)))
        .max()
        .unwrap_or(0)
}

/// A symmetric band matrix (lower half stored by rows) and its in-place Cholesky factor.
#[derive(Debug, Clone)]
struct Band {
    n: usize,
    /// Half-bandwidth: entry (i, j) is stored for i − b ≤ j ≤ i.
    b: usize,
    /// Row i, column j at `i·(b + 1) + (j + b − i)`.
    values: Vec<f64>,
}

impl Band {
    fn new(n: usize, b: usize) -> Self {
        let b = b.min(n.saturating_sub(1));
        Self {
            n,
            b,
            values: vec![0.0; n * (b + 1)],
        }
    }

    fn clear(&mut self) {
        self.values.fill(0.0);
    }

    fn add(&mut self, i: usize, j: usize, v: f64) {
        debug_assert!(j <= i && i - j <= self.b);
        self.values[i * (self.b + 1) + (j + self.b - i)] += v;
    }

    /// Cholesky L·Lᵀ in place; false if a pivot is not positive (not positive definite).
    fn factor(&mut self) -> bool {
        let (n, b) = (self.n, self.b);
        let w = b + 1;
        for i in 0..n {
            let i0 = i.saturating_sub(b);
            for j in i0..=i {
                // Σ_{k ∈ [max(i0, j − b), j)} L[i][k]·L[j][k]: both rows are contiguous there.
                let k0 = i0.max(j.saturating_sub(b));
                let row_i = i * w + (k0 + b - i);
                let row_j = j * w + (k0 + b - j);
                let len = j - k0;
                let dot: f64 = self.values[row_i..row_i + len]
                    .iter()
                    .zip(&self.values[row_j..row_j + len])
                    .map(|(a, c)| a * c)
                    .sum();
                let at = i * w + (j + b - i);
                let s = self.values[at] - dot;
                if i == j {
                    if s.is_nan() || s <= 0.0 || !s.is_finite() {
                        return false;
                    }
                    self.values[at] = s.sqrt();
                } else {
                    self.values[at] = s / self.values[j * w + b];
                }
            }
        }
        true
    }

    /// Solves L·Lᵀ·y = `rhs` in place (after `factor`).
    fn solve(&self, rhs: &mut [f64]) {
        let (n, b) = (self.n, self.b);
        let w = b + 1;
        for i in 0..n {
            let i0 = i.saturating_sub(b);
            let row = i * w + (i0 + b - i);
            let dot: f64 = self.values[row..row + (i - i0)]
                .iter()
                .zip(&rhs[i0..i])
                .map(|(a, y)| a * y)
                .sum();
            rhs[i] = (rhs[i] - dot) / self.values[i * w + b];
        }
        for i in (0..n).rev() {
            rhs[i] /= self.values[i * w + b];
            let yi = rhs[i];
            let i0 = i.saturating_sub(b);
            let row = i * w + (i0 + b - i);
            for (k, l) in (i0..i).zip(&self.values[row..row + (i - i0)]) {
                rhs[k] -= l * yi;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::mesh::Grid;
    use crate::model::{ClothModel, Environment, Material, Plane, SolverSettings};

    fn small_params() -> (ClothParams, Vec<DVec3>) {
        let grid = Grid {
            n_across: 4,
            n_along: 5,
            width_m: 0.03,
            length_m: 0.04,
        };
        let material = Material {
            bend_along_nm: 2e-6,
            bend_across_nm: 1e-6,
            shear_n_m: 5.0,
            areal_density_kg_m2: 0.06,
            tensile_n_m: 50.0,
        };
        let mut pinned = vec![false; grid.n_vertices()];
        pinned[..grid.n_across].fill(true);
        let model = ClothModel::new(grid.clone(), material, &pinned);
        let x: Vec<DVec3> = (0..grid.n_vertices())
            .map(|i| {
                let (u, v) = grid.material_uv(i);
                let s = i as f64;
                DVec3::new(
                    u + 0.002 * (3.1 * s).sin(),
                    -v + 0.002 * (1.7 * s).cos(),
                    0.003 * (0.9 * s).sin(),
                )
            })
            .collect();
        let environment = Environment {
            colliders: vec![Plane {
                point: DVec3::new(0.0, -0.03, 0.0),
                normal: DVec3::Y,
            }],
            ..Environment::default()
        };
        let params = ClothParams {
            model,
            environment,
            solver: SolverSettings {
                substeps_per_s: 600.0,
                iterations: 1,
                stretch_sweeps: 0,
                along_solves: 0,
                across_solves: 0,
                bend_solves: 0,
                threads: 0,
            },
        };
        (params, x)
    }

    /// ∇E against central differences of E, and H against central differences of ∇E, at a
    /// crumpled placement with springs stretched and compressed and vertices in contact.
    #[test]
    fn gradient_and_hessian_match_finite_differences_of_the_energy() {
        let (params, x) = small_params();
        let k_c = &Terms::new(&params, &x, 3.0, 0.7);
        let n = x.len();
        let mut g = vec![DVec3::ZERO; n];
        gradient_into(&x, &params, k_c, &mut g);
        let h = 1e-7;
        for v in 0..n {
            for axis in 0..3 {
                let mut plus = x.clone();
                let mut minus = x.clone();
                plus[v][axis] += h;
                minus[v][axis] -= h;
                let fd =
                    (potential(&plus, &params, k_c) - potential(&minus, &params, k_c)) / (2.0 * h);
                let exact = g[v][axis];
                if !params.model.is_pinned(v) {
                    assert!(
                        (fd - exact).abs() <= 1e-6 * (1.0 + exact.abs()),
                        "vertex {v} axis {axis}: {exact} vs {fd}"
                    );
                }
                // The energy change from term differences equals the plain difference.
                let change = potential_change(&x, &plus, &params, k_c);
                let plain = potential(&plus, &params, k_c) - potential(&x, &params, k_c);
                assert!((change - plain).abs() <= 1e-9 * (1.0 + plain.abs()) + 1e-15);
            }
        }
        let stretched = x.clone();
        let order = VertexOrder::narrowest(&params);
        let mut band = Band::new(3 * n, 3 * order.vertex_bandwidth + 2);
        assemble(&stretched, &params, k_c, 0.0, &order, &mut band);
        let entry = |band: &Band, r: usize, c: usize| {
            let (i, j) = if r >= c { (r, c) } else { (c, r) };
            if i - j > band.b {
                0.0
            } else {
                band.values[i * (band.b + 1) + (j + band.b - i)]
            }
        };
        let mut gp = vec![DVec3::ZERO; n];
        let mut gm = vec![DVec3::ZERO; n];
        for v in (0..n).filter(|&v| !params.model.is_pinned(v)) {
            for axis in 0..3 {
                let mut plus = stretched.clone();
                let mut minus = stretched.clone();
                plus[v][axis] += h;
                minus[v][axis] -= h;
                gradient_into(&plus, &params, k_c, &mut gp);
                gradient_into(&minus, &params, k_c, &mut gm);
                for w in (0..n).filter(|&w| !params.model.is_pinned(w)) {
                    for b in 0..3 {
                        let fd = (gp[w][b] - gm[w][b]) / (2.0 * h);
                        let exact = entry(
                            &band,
                            3 * order.position[w] + b,
                            3 * order.position[v] + axis,
                        );
                        assert!(
                            (fd - exact).abs() <= 1e-5 * (1.0 + exact.abs()),
                            "H[{w},{b}][{v},{axis}] = {exact} vs {fd}"
                        );
                    }
                }
            }
        }
    }

    /// The band factor against a dense solve of a random SPD band matrix.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn band_cholesky_solves_like_a_dense_elimination() {
        let (n, b) = (23, 4);
        let mut dense = vec![vec![0.0; n]; n];
        let mut s = 12345u64;
        let mut rand = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for i in 0..n {
            for j in i.saturating_sub(b)..i {
                let v = rand();
                dense[i][j] = v;
                dense[j][i] = v;
            }
            dense[i][i] = 3.0 + rand();
        }
        let mut band = Band::new(n, b);
        for i in 0..n {
            for j in i.saturating_sub(b)..=i {
                band.add(i, j, dense[i][j]);
            }
        }
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut rhs: Vec<f64> = (0..n)
            .map(|i| (0..n).map(|j| dense[i][j] * x_true[j]).sum())
            .collect();
        assert!(band.factor());
        band.solve(&mut rhs);
        for (a, e) in rhs.iter().zip(&x_true) {
            assert!((a - e).abs() < 1e-12, "{a} vs {e}");
        }
        // An indefinite matrix is refused, not factorised into NaN.
        let mut bad = Band::new(3, 1);
        bad.add(0, 0, 1.0);
        bad.add(1, 0, 2.0);
        bad.add(1, 1, 1.0);
        bad.add(2, 2, 1.0);
        assert!(!bad.factor());
    }
}
