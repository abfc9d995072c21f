//! XPBD with small steps (Macklin et al. 2019): each frame is split into many substeps with one
//! (or a few) Gauss–Seidel constraint iterations each, in f64.
//!
//! One substep of length h: (1) velocities take gravity, viscous damping and the air/wind
//! drag through the triangle normals (applied implicitly, so it cannot overshoot however light
//! the fabric); (2) positions are predicted, x* = x + h·v; (3) the stretch, shear and bending
//! constraints are projected with compliance α̃ = α/h² and their multipliers λ reset each
//! substep; (4) collisions with the planes are resolved with Coulomb friction; (5) v = Δx/h.
//! Everything runs on one thread in a fixed order, so the same input gives bitwise the same
//! frames on every machine with IEEE f64.

use glam::DVec3;

use crate::mesh::{BendConstraint, DistanceConstraint};
use crate::model::{ClothModel, ClothParams};

/// The changing part of a simulation: plain data, stepped by [`step`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClothState {
    /// Vertex positions in world space, m (index = row · n_across + col).
    pub positions: Vec<DVec3>,
    /// Vertex velocities, m/s.
    pub velocities: Vec<DVec3>,
    /// Simulated time, s.
    pub time_s: f64,
    /// Positions at the start of the current substep (scratch).
    pub previous: Vec<DVec3>,
    /// Multipliers of the distance constraints (stretch then shear), scratch.
    pub lambda_distance: Vec<f64>,
    /// Multipliers of the bending constraints, scratch.
    pub lambda_bend: Vec<DVec3>,
    /// Wind velocity at each vertex for the current step, m/s (scratch; sampled once per
    /// `step` at its mid time — gusts vary over seconds, a frame is 1/24 s or less).
    pub wind_m_s: Vec<DVec3>,
}

impl ClothState {
    /// A state at rest at `positions`.
    pub fn at_rest(positions: Vec<DVec3>, model: &ClothModel) -> Self {
        let n = positions.len();
        Self {
            velocities: vec![DVec3::ZERO; n],
            previous: positions.clone(),
            positions,
            time_s: 0.0,
            lambda_distance: vec![0.0; model.stretch.len() + model.shear.len()],
            lambda_bend: vec![DVec3::ZERO; model.bend.len()],
            wind_m_s: vec![DVec3::ZERO; n],
        }
    }
}

/// Number of substeps `step` uses for a step of `dt_s`.
pub fn n_substeps(params: &ClothParams, dt_s: f64) -> usize {
    if dt_s <= 0.0 {
        return 0;
    }
    // The tolerance keeps 1/60 s × 600/s at 10 substeps despite rounding.
    (dt_s * params.solver.substeps_per_s * (1.0 - 1e-12))
        .ceil()
        .max(1.0) as usize
}

/// Advances `state` by `dt_s` seconds. A zero (or negative) `dt_s` leaves the state untouched.
pub fn step(state: &mut ClothState, params: &ClothParams, dt_s: f64) {
    let n_sub = n_substeps(params, dt_s);
    if n_sub == 0 {
        return;
    }
    let h = dt_s / n_sub as f64;
    if let Some(wind) = &params.environment.wind {
        let t_mid = state.time_s + 0.5 * dt_s;
        for (w, x) in state.wind_m_s.iter_mut().zip(&state.positions) {
            *w = wind.velocity(*x, t_mid);
        }
    }
    for _ in 0..n_sub {
        substep(state, params, h);
        state.time_s += h;
    }
}

fn substep(state: &mut ClothState, params: &ClothParams, h: f64) {
    let model = &params.model;
    let env = &params.environment;
    apply_air(state, params, h);
    let damping = (-env.damping_per_s * h).exp();
    let g = env.gravity_m_s2 * h;
    state.previous.copy_from_slice(&state.positions);
    for i in 0..state.positions.len() {
        if model.inv_mass[i] == 0.0 {
            state.velocities[i] = DVec3::ZERO;
            continue;
        }
        let v = (state.velocities[i] + g) * damping;
        state.velocities[i] = v;
        state.positions[i] += v * h;
    }

    state.lambda_distance.fill(0.0);
    state.lambda_bend.fill(DVec3::ZERO);
    let inv_h2 = 1.0 / (h * h);
    let n_stretch = model.stretch.len();
    for _ in 0..params.solver.iterations {
        let (lambda_stretch, lambda_shear) = state.lambda_distance.split_at_mut(n_stretch);
        project_distances(
            &mut state.positions,
            &model.inv_mass,
            &model.stretch,
            lambda_stretch,
            inv_h2,
        );
        project_distances(
            &mut state.positions,
            &model.inv_mass,
            &model.shear,
            lambda_shear,
            inv_h2,
        );
        project_bending(
            &mut state.positions,
            &model.inv_mass,
            &model.bend,
            &mut state.lambda_bend,
            inv_h2,
        );
    }

    for t in &model.tethers {
        let (i, a) = (t.vertex as usize, t.anchor as usize);
        let d = state.positions[i] - state.positions[a];
        let len = d.length();
        if len > t.max_m {
            state.positions[i] -= d * ((len - t.max_m) / len);
        }
    }
    resolve_collisions(state, params);
    let inv_h = 1.0 / h;
    for i in 0..state.positions.len() {
        if model.inv_mass[i] != 0.0 {
            state.velocities[i] = (state.positions[i] - state.previous[i]) * inv_h;
        }
    }
}

fn project_distances(
    x: &mut [DVec3],
    inv_mass: &[f64],
    constraints: &[DistanceConstraint],
    lambda: &mut [f64],
    inv_h2: f64,
) {
    for (c, lambda) in constraints.iter().zip(lambda.iter_mut()) {
        let (i, j) = (c.i as usize, c.j as usize);
        let w = inv_mass[i] + inv_mass[j];
        if w == 0.0 {
            continue;
        }
        let d = x[i] - x[j];
        let len = d.length();
        // Coincident vertices have no direction to push along; the next substep separates them.
        if len < 1e-12 {
            continue;
        }
        let alpha = c.compliance * inv_h2;
        let violation = len - c.rest_m;
        let dlambda = (-violation - alpha * *lambda) / (w + alpha);
        *lambda += dlambda;
        let correction = d * (dlambda / len);
        x[i] += correction * inv_mass[i];
        x[j] -= correction * inv_mass[j];
    }
}

fn project_bending(
    x: &mut [DVec3],
    inv_mass: &[f64],
    constraints: &[BendConstraint],
    lambda: &mut [DVec3],
    inv_h2: f64,
) {
    for (c, lambda) in constraints.iter().zip(lambda.iter_mut()) {
        let [a, b, d] = c.vertices.map(|k| k as usize);
        let (wa, wb, wd) = (inv_mass[a], inv_mass[b], inv_mass[d]);
        // Gradient weights (1, −2, 1): Σ wᵢKᵢ² = w₀ + 4w₁ + w₂.
        let denom_w = wa + 4.0 * wb + wd;
        if denom_w == 0.0 {
            continue;
        }
        // The energy ½k|v|² with v = x₀ − 2x₁ + x₂ is linear in x: three decoupled scalar
        // constraints (the components of v) with the same gradient norm, solved together.
        let v = x[a] - x[b] * 2.0 + x[d];
        let alpha = c.compliance * inv_h2;
        let dlambda = (-v - *lambda * alpha) / (denom_w + alpha);
        *lambda += dlambda;
        x[a] += dlambda * wa;
        x[b] -= dlambda * (2.0 * wb);
        x[d] += dlambda * wd;
    }
}

/// Air drag on each triangle along its normal, relative to the wind: the pressure
/// ½·ρ·C_d·|v_n|·v_n relaxes the triangle's normal velocity towards the wind's at the rate
/// β = ½·ρ·C_d·|v_n|/w (area cancels), applied implicitly as v_n·βh/(1+βh) so it is stable
/// for any fabric weight and wind speed. Each vertex receives the momentum of a third of its
/// triangles' change.
fn apply_air(state: &mut ClothState, params: &ClothParams, h: f64) {
    let env = &params.environment;
    if env.drag_coefficient == 0.0 || env.air_density_kg_m3 == 0.0 {
        return;
    }
    let model = &params.model;
    let areal = model.material.areal_density_kg_m2;
    let x = &state.positions;
    let mut impulse = std::mem::take(&mut state.previous);
    impulse.fill(DVec3::ZERO);
    for t in &model.triangles {
        let [a, b, c] = t.map(|k| k as usize);
        let cross = (x[b] - x[a]).cross(x[c] - x[a]);
        let twice_area = cross.length();
        if twice_area < 1e-18 {
            continue;
        }
        let normal = cross / twice_area;
        let velocity = (state.velocities[a] + state.velocities[b] + state.velocities[c]) / 3.0;
        let air = if env.wind.is_some() {
            (state.wind_m_s[a] + state.wind_m_s[b] + state.wind_m_s[c]) / 3.0
        } else {
            DVec3::ZERO
        };
        let relative_n = (air - velocity).dot(normal);
        let beta = 0.5 * env.air_density_kg_m3 * env.drag_coefficient * relative_n.abs() / areal;
        let dv = normal * (relative_n * (beta * h / (1.0 + beta * h)));
        // Momentum of the triangle's change, a third to each vertex.
        let share = dv * (areal * 0.5 * twice_area / 3.0);
        impulse[a] += share;
        impulse[b] += share;
        impulse[c] += share;
    }
    for (i, p) in impulse.iter().enumerate() {
        if model.inv_mass[i] != 0.0 {
            state.velocities[i] += *p * model.inv_mass[i];
        }
    }
    state.previous = impulse;
}

fn resolve_collisions(state: &mut ClothState, params: &ClothParams) {
    let env = &params.environment;
    let model = &params.model;
    for plane in &env.colliders {
        for i in 0..state.positions.len() {
            if model.inv_mass[i] == 0.0 {
                continue;
            }
            let depth =
                env.collision_thickness_m - (state.positions[i] - plane.point).dot(plane.normal);
            if depth <= 0.0 {
                continue;
            }
            state.positions[i] += plane.normal * depth;
            // Coulomb friction on the substep's tangential displacement.
            let moved = state.positions[i] - state.previous[i];
            let tangential = moved - plane.normal * moved.dot(plane.normal);
            let t_len = tangential.length();
            if t_len > 0.0 {
                let cut = (env.friction * depth / t_len).min(1.0);
                state.positions[i] -= tangential * cut;
            }
        }
    }
}

/// Area-weighted vertex normals (unit; zero for a vertex of degenerate triangles only).
pub fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<DVec3> {
    let mut normals = vec![DVec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|k| k as usize);
        let n = (positions[b] - positions[a]).cross(positions[c] - positions[a]);
        normals[a] += n;
        normals[b] += n;
        normals[c] += n;
    }
    for n in &mut normals {
        *n = n.normalize_or_zero();
    }
    normals
}

/// Mechanical energy of a state, J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    pub kinetic_j: f64,
    /// Gravity potential relative to the world origin.
    pub gravity_j: f64,
    pub stretch_j: f64,
    pub shear_j: f64,
    pub bend_j: f64,
}

impl Energy {
    pub fn total_j(&self) -> f64 {
        self.kinetic_j + self.gravity_j + self.stretch_j + self.shear_j + self.bend_j
    }
}

/// The energy stored in `state` under `params` (gravity counted, wind not: it is forcing).
pub fn energy(state: &ClothState, params: &ClothParams) -> Energy {
    let model = &params.model;
    let x = &state.positions;
    let mut kinetic_j = 0.0;
    let mut gravity_j = 0.0;
    for (i, p) in x.iter().enumerate() {
        if model.inv_mass[i] != 0.0 {
            kinetic_j += 0.5 * model.mass_kg[i] * state.velocities[i].length_squared();
            gravity_j -= model.mass_kg[i] * params.environment.gravity_m_s2.dot(*p);
        }
    }
    let distance_energy = |cs: &[DistanceConstraint]| -> f64 {
        cs.iter()
            .map(|c| {
                let e = (x[c.i as usize] - x[c.j as usize]).length() - c.rest_m;
                0.5 * e * e / c.compliance
            })
            .sum()
    };
    let bend_j = model
        .bend
        .iter()
        .map(|c| {
            let [a, b, d] = c.vertices.map(|k| k as usize);
            let v = x[a] - x[b] * 2.0 + x[d];
            0.5 * v.length_squared() / c.compliance
        })
        .sum();
    Energy {
        kinetic_j,
        gravity_j,
        stretch_j: distance_energy(&model.stretch),
        shear_j: distance_energy(&model.shear),
        bend_j,
    }
}

/// How far the stretch constraints are from their rest lengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StretchResidual {
    /// Largest relative edge strain |l − l₀|/l₀.
    pub max_strain: f64,
    /// Root-mean-square relative edge strain.
    pub rms_strain: f64,
    /// Mean relative strain of the edges along the length (positive = longer than rest).
    pub mean_along_strain: f64,
}

/// Measures the stretch residual of `state`.
pub fn stretch_residual(state: &ClothState, model: &ClothModel) -> StretchResidual {
    let x = &state.positions;
    let n_across = model.grid.n_across as u32;
    let mut max_strain: f64 = 0.0;
    let mut sum_sq = 0.0;
    let mut along_sum = 0.0;
    let mut n_along = 0usize;
    for c in &model.stretch {
        let strain = ((x[c.i as usize] - x[c.j as usize]).length() - c.rest_m) / c.rest_m;
        max_strain = max_strain.max(strain.abs());
        sum_sq += strain * strain;
        if c.j == c.i + n_across {
            along_sum += strain;
            n_along += 1;
        }
    }
    StretchResidual {
        max_strain,
        rms_strain: (sum_sq / model.stretch.len().max(1) as f64).sqrt(),
        mean_along_strain: along_sum / n_along.max(1) as f64,
    }
}
