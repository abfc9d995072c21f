//! XPBD with small steps (Macklin et al. 2019): each frame is split into many substeps with one
//! (or a few) Gauss–Seidel constraint iterations each, in f64.
//!
//! One substep of length h: (1) velocities take gravity, viscous damping and the air/wind
//! drag through the triangle normals (applied implicitly, so it cannot overshoot however light
//! the fabric); (2) positions are predicted, x* = x + h·v; (3) the stretch, shear and bending
//! constraints are projected with compliance α̃ = α/h² and their multipliers λ reset each
//! substep, then (optionally) extra sweeps over the stretch constraints alone; (4) collisions
//! with the planes are resolved with Coulomb friction; (5) v = Δx/h.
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
    /// Multipliers of the distance constraints (stretch then shear, in the solver's wavefront
    /// order; pinned-to-pinned ones left out), scratch.
    pub lambda_distance: Vec<f64>,
    /// Multipliers of the bending constraints (in the solver's wavefront order), scratch.
    pub lambda_bend: Vec<DVec3>,
    /// Wind velocity at each vertex for the current step, m/s (scratch; sampled once per
    /// `step` at its mid time — gusts vary over seconds, a frame is 1/24 s or less).
    pub wind_m_s: Vec<DVec3>,
    /// The constraints of one iteration in wavefront order with their per-step constants
    /// (scratch, rebuilt by `step` whenever the model or the substep changed).
    schedule: Schedule,
    /// The wind averaged over each triangle's vertices for the current step (scratch; empty
    /// in still air).
    triangle_wind_m_s: Vec<DVec3>,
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
            schedule: Schedule::default(),
            triangle_wind_m_s: Vec::new(),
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
    state.schedule.update(&params.model, 1.0 / (h * h));
    state
        .lambda_distance
        .resize(state.schedule.distance.len(), 0.0);
    state
        .lambda_bend
        .resize(state.schedule.bend.len(), DVec3::ZERO);
    if let Some(wind) = &params.environment.wind {
        let t_mid = state.time_s + 0.5 * dt_s;
        for (w, x) in state.wind_m_s.iter_mut().zip(&state.positions) {
            *w = wind.velocity(*x, t_mid);
        }
        let w = &state.wind_m_s;
        state.triangle_wind_m_s.clear();
        state.triangle_wind_m_s.extend(
            params
                .model
                .triangles
                .iter()
                .map(|&[a, b, c]| (w[a as usize] + w[b as usize] + w[c as usize]) * (1.0 / 3.0)),
        );
    } else {
        state.triangle_wind_m_s.clear();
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

    // The multipliers start each substep at zero: the first sweep writes them without reading.
    for iteration in 0..params.solver.iterations {
        let sweep_fn = if iteration == 0 {
            sweep::<true>
        } else {
            sweep::<false>
        };
        sweep_fn(
            &mut state.positions,
            &state.schedule,
            &mut state.lambda_distance,
            &mut state.lambda_bend,
        );
    }

    for _ in 0..params.solver.stretch_sweeps {
        project_distance_slots(
            &mut state.positions,
            &state.schedule.distance,
            &state.schedule.stretch_slots,
            &mut state.lambda_distance,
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

/// A distance constraint with the constants of the current step folded in.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PackedDistance {
    i: u32,
    j: u32,
    rest_m: f64,
    /// α̃ = α/h².
    alpha: f64,
    /// 1/(w_i + w_j + α̃).
    inv_denom: f64,
    w_i: f64,
    w_j: f64,
}

/// A bending stencil with the constants of the current step folded in.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PackedBend {
    vertices: [u32; 3],
    /// α̃ = α/h².
    alpha: f64,
    /// 1/(w₀ + 4w₁ + w₂ + α̃).
    inv_denom: f64,
    w_a: f64,
    /// 2·w₁.
    w_b2: f64,
    w_d: f64,
}

/// One Gauss–Seidel sweep (stretch, shear, bending, each in model order) reordered into
/// wavefronts: a constraint's level is one more than the highest level of the constraints
/// before it in the sweep that share a vertex with it. Constraints of one level share no
/// vertex, so the sweep by increasing level performs every vertex's updates in the original
/// order and gives bitwise the same positions, while the processor can overlap the
/// independent projections of a level instead of waiting on each row's chain of shared
/// vertices (tested against the plain sweep below).
#[derive(Debug, Clone, Default, PartialEq)]
struct Schedule {
    distance: Vec<PackedDistance>,
    bend: Vec<PackedBend>,
    /// The positions in `distance` of the stretch (not shear) constraints, ascending.
    stretch_slots: Vec<u32>,
    /// Per level, the end of its distance constraints and of its bending stencils.
    level_ends: Vec<(u32, u32)>,
    /// Scratch for the build: per vertex, 1 + the level of the last constraint on it.
    next_level: Vec<u32>,
    distance_level: Vec<u32>,
    bend_level: Vec<u32>,
    unsorted_distance: Vec<PackedDistance>,
    unsorted_bend: Vec<PackedBend>,
    /// How many of `unsorted_distance` are stretch constraints (they come first).
    n_stretch: usize,
    /// What the schedule was built from, so a step with the same model and substep reuses it.
    built_from: Option<ScheduleSource>,
}

/// The inputs of a [`Schedule`].
#[derive(Debug, Clone, PartialEq)]
struct ScheduleSource {
    inv_h2: f64,
    inv_mass: Vec<f64>,
    stretch: Vec<DistanceConstraint>,
    shear: Vec<DistanceConstraint>,
    bend: Vec<BendConstraint>,
}

impl ScheduleSource {
    fn matches(&self, model: &ClothModel, inv_h2: f64) -> bool {
        self.inv_h2 == inv_h2
            && self.inv_mass == model.inv_mass
            && self.stretch == model.stretch
            && self.shear == model.shear
            && self.bend == model.bend
    }
}

impl Schedule {
    /// Makes the schedule for `model` at α̃ = α·`inv_h2`, reusing the last one when its
    /// inputs are unchanged.
    fn update(&mut self, model: &ClothModel, inv_h2: f64) {
        if self
            .built_from
            .as_ref()
            .is_some_and(|s| s.matches(model, inv_h2))
        {
            return;
        }
        self.build(model, inv_h2);
        self.built_from = Some(ScheduleSource {
            inv_h2,
            inv_mass: model.inv_mass.clone(),
            stretch: model.stretch.clone(),
            shear: model.shear.clone(),
            bend: model.bend.clone(),
        });
    }

    fn build(&mut self, model: &ClothModel, inv_h2: f64) {
        let inv_mass = &model.inv_mass;
        self.next_level.clear();
        self.next_level.resize(inv_mass.len(), 0);
        self.distance_level.clear();
        self.bend_level.clear();
        self.unsorted_distance.clear();
        self.unsorted_bend.clear();
        self.n_stretch = 0;
        for (k, c) in model.stretch.iter().chain(&model.shear).enumerate() {
            let (i, j) = (c.i as usize, c.j as usize);
            let w = inv_mass[i] + inv_mass[j];
            // Both ends pinned: the sweep skips it, so it orders nothing.
            if w == 0.0 {
                continue;
            }
            if k < model.stretch.len() {
                self.n_stretch += 1;
            }
            let level = self.next_level[i].max(self.next_level[j]);
            self.next_level[i] = level + 1;
            self.next_level[j] = level + 1;
            self.distance_level.push(level);
            let alpha = c.compliance * inv_h2;
            self.unsorted_distance.push(PackedDistance {
                i: c.i,
                j: c.j,
                rest_m: c.rest_m,
                alpha,
                inv_denom: 1.0 / (w + alpha),
                w_i: inv_mass[i],
                w_j: inv_mass[j],
            });
        }
        for c in &model.bend {
            let [a, b, d] = c.vertices.map(|k| k as usize);
            let (wa, wb, wd) = (inv_mass[a], inv_mass[b], inv_mass[d]);
            // Gradient weights (1, −2, 1): Σ wᵢKᵢ² = w₀ + 4w₁ + w₂.
            let denom_w = wa + 4.0 * wb + wd;
            if denom_w == 0.0 {
                continue;
            }
            let level = self.next_level[a]
                .max(self.next_level[b])
                .max(self.next_level[d]);
            for k in [a, b, d] {
                self.next_level[k] = level + 1;
            }
            self.bend_level.push(level);
            let alpha = c.compliance * inv_h2;
            self.unsorted_bend.push(PackedBend {
                vertices: c.vertices,
                alpha,
                inv_denom: 1.0 / (denom_w + alpha),
                w_a: wa,
                w_b2: 2.0 * wb,
                w_d: wd,
            });
        }
        let n_levels = self.next_level.iter().copied().max().unwrap_or(0) as usize;
        // Counting sort by level, stable within a level.
        let mut distance_start = vec![0u32; n_levels + 1];
        let mut bend_start = vec![0u32; n_levels + 1];
        for &l in &self.distance_level {
            distance_start[l as usize + 1] += 1;
        }
        for &l in &self.bend_level {
            bend_start[l as usize + 1] += 1;
        }
        for l in 0..n_levels {
            distance_start[l + 1] += distance_start[l];
            bend_start[l + 1] += bend_start[l];
        }
        self.level_ends.clear();
        self.level_ends.extend(
            distance_start[1..]
                .iter()
                .zip(&bend_start[1..])
                .map(|(&d, &b)| (d, b)),
        );
        let placeholder_distance = PackedDistance {
            i: 0,
            j: 0,
            rest_m: 0.0,
            alpha: 0.0,
            inv_denom: 0.0,
            w_i: 0.0,
            w_j: 0.0,
        };
        self.distance.clear();
        self.distance
            .resize(self.unsorted_distance.len(), placeholder_distance);
        self.stretch_slots.clear();
        for (k, (c, &l)) in self
            .unsorted_distance
            .iter()
            .zip(&self.distance_level)
            .enumerate()
        {
            let slot = &mut distance_start[l as usize];
            self.distance[*slot as usize] = *c;
            if k < self.n_stretch {
                self.stretch_slots.push(*slot);
            }
            *slot += 1;
        }
        self.stretch_slots.sort_unstable();
        let placeholder_bend = PackedBend {
            vertices: [0; 3],
            alpha: 0.0,
            inv_denom: 0.0,
            w_a: 0.0,
            w_b2: 0.0,
            w_d: 0.0,
        };
        self.bend.clear();
        self.bend.resize(self.unsorted_bend.len(), placeholder_bend);
        for (c, &l) in self.unsorted_bend.iter().zip(&self.bend_level) {
            let slot = &mut bend_start[l as usize];
            self.bend[*slot as usize] = *c;
            *slot += 1;
        }
    }
}

/// One Gauss–Seidel sweep over all constraints in wavefront order; `FIRST`: the multipliers
/// are zero (not read).
fn sweep<const FIRST: bool>(
    x: &mut [DVec3],
    schedule: &Schedule,
    lambda_distance: &mut [f64],
    lambda_bend: &mut [DVec3],
) {
    let (mut d0, mut b0) = (0, 0);
    for &(d1, b1) in &schedule.level_ends {
        let (d1, b1) = (d1 as usize, b1 as usize);
        project_distances::<FIRST>(x, &schedule.distance[d0..d1], &mut lambda_distance[d0..d1]);
        project_bending::<FIRST>(x, &schedule.bend[b0..b1], &mut lambda_bend[b0..b1]);
        (d0, b0) = (d1, b1);
    }
}

fn project_distances<const FIRST: bool>(
    x: &mut [DVec3],
    constraints: &[PackedDistance],
    lambda: &mut [f64],
) {
    for (c, lambda) in constraints.iter().zip(lambda.iter_mut()) {
        let (i, j) = (c.i as usize, c.j as usize);
        let d = x[i] - x[j];
        let len = d.length();
        // Coincident vertices have no direction to push along; the next substep separates them.
        if len < 1e-12 {
            continue;
        }
        let inv_len = 1.0 / len;
        let violation = len - c.rest_m;
        // With λ = 0, −violation − α̃·0 is −violation exactly, and 0 + Δλ is what += stores.
        let dlambda = if FIRST {
            -violation * c.inv_denom
        } else {
            (-violation - c.alpha * *lambda) * c.inv_denom
        };
        *lambda = if FIRST {
            0.0 + dlambda
        } else {
            *lambda + dlambda
        };
        let correction = d * (dlambda * inv_len);
        x[i] += correction * c.w_i;
        x[j] -= correction * c.w_j;
    }
}

/// One more Gauss–Seidel pass over the distance constraints at `slots` (in that order),
/// continuing their multipliers.
fn project_distance_slots(
    x: &mut [DVec3],
    constraints: &[PackedDistance],
    slots: &[u32],
    lambda: &mut [f64],
) {
    for &k in slots {
        let k = k as usize;
        let c = &constraints[k];
        let (i, j) = (c.i as usize, c.j as usize);
        let d = x[i] - x[j];
        let len = d.length();
        if len < 1e-12 {
            continue;
        }
        let dlambda = (-(len - c.rest_m) - c.alpha * lambda[k]) * c.inv_denom;
        lambda[k] += dlambda;
        let correction = d * (dlambda / len);
        x[i] += correction * c.w_i;
        x[j] -= correction * c.w_j;
    }
}

fn project_bending<const FIRST: bool>(
    x: &mut [DVec3],
    constraints: &[PackedBend],
    lambda: &mut [DVec3],
) {
    for (c, lambda) in constraints.iter().zip(lambda.iter_mut()) {
        let [a, b, d] = c.vertices.map(|k| k as usize);
        // The energy ½k|v|² with v = x₀ − 2x₁ + x₂ is linear in x: three decoupled scalar
        // constraints (the components of v) with the same gradient norm, solved together.
        let v = x[a] - x[b] * 2.0 + x[d];
        let dlambda = if FIRST {
            -v * c.inv_denom
        } else {
            (-v - *lambda * c.alpha) * c.inv_denom
        };
        *lambda = if FIRST {
            DVec3::ZERO + dlambda
        } else {
            *lambda + dlambda
        };
        x[a] += dlambda * c.w_a;
        x[b] -= dlambda * c.w_b2;
        x[d] += dlambda * c.w_d;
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
    // β·h = rate_h·|v_n|; a vertex's share of a triangle's mass is areal·(twice area)/6.
    let rate_h = 0.5 * env.air_density_kg_m3 * env.drag_coefficient / areal * h;
    let mass_per_twice_area = areal / 6.0;
    let x = &state.positions;
    let v = &state.velocities;
    let mut impulse = std::mem::take(&mut state.previous);
    impulse.fill(DVec3::ZERO);
    for (k, t) in model.triangles.iter().enumerate() {
        let [a, b, c] = t.map(|k| k as usize);
        let cross = (x[b] - x[a]).cross(x[c] - x[a]);
        let twice_area = cross.length();
        if twice_area < 1e-18 {
            continue;
        }
        let inv_twice_area = 1.0 / twice_area;
        let velocity = (v[a] + v[b] + v[c]) * (1.0 / 3.0);
        let air = state
            .triangle_wind_m_s
            .get(k)
            .copied()
            .unwrap_or(DVec3::ZERO);
        let relative_n = (air - velocity).dot(cross) * inv_twice_area;
        let beta_h = rate_h * relative_n.abs();
        // dv = n·v_n·βh/(1+βh) and the share is dv·mass: n·(twice area) is the cross product.
        let share = cross * (relative_n * (beta_h / (1.0 + beta_h)) * mass_per_twice_area);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Grid;
    use crate::model::Material;

    /// The plain Gauss–Seidel sweep in model order (stretch, shear, bending), with the same
    /// arithmetic per constraint as the scheduled one.
    fn plain_sweep(x: &mut [DVec3], model: &ClothModel, inv_h2: f64) {
        let w = &model.inv_mass;
        for c in model.stretch.iter().chain(&model.shear) {
            let (i, j) = (c.i as usize, c.j as usize);
            let alpha = c.compliance * inv_h2;
            let sum_w = w[i] + w[j];
            if sum_w == 0.0 {
                continue;
            }
            let d = x[i] - x[j];
            let len = d.length();
            if len < 1e-12 {
                continue;
            }
            let dlambda = (-(len - c.rest_m)) * (1.0 / (sum_w + alpha));
            let correction = d * (dlambda * (1.0 / len));
            x[i] += correction * w[i];
            x[j] -= correction * w[j];
        }
        for c in &model.bend {
            let [a, b, d] = c.vertices.map(|k| k as usize);
            let denom_w = w[a] + 4.0 * w[b] + w[d];
            if denom_w == 0.0 {
                continue;
            }
            let alpha = c.compliance * inv_h2;
            let v = x[a] - x[b] * 2.0 + x[d];
            let dlambda = (-v - DVec3::ZERO * alpha) * (1.0 / (denom_w + alpha));
            x[a] += dlambda * w[a];
            x[b] -= dlambda * (2.0 * w[b]);
            x[d] += dlambda * w[d];
        }
    }

    #[test]
    fn wavefront_sweep_is_bitwise_the_plain_sweep() {
        let grid = Grid {
            n_across: 9,
            n_along: 7,
            width_m: 0.8,
            length_m: 0.6,
        };
        let material = Material {
            bend_along_nm: 3e-6,
            bend_across_nm: 1e-6,
            shear_n_m: 5.0,
            areal_density_kg_m2: 0.06,
            tensile_n_m: Material::DEFAULT_TENSILE_N_M,
        };
        let mut pinned = vec![false; grid.n_vertices()];
        pinned[..grid.n_across].fill(true);
        let model = ClothModel::new(grid.clone(), material, &pinned);
        // A crumpled placement, so every constraint is violated.
        let x0: Vec<DVec3> = (0..grid.n_vertices())
            .map(|i| {
                let (u, v) = grid.material_uv(i);
                let s = i as f64;
                DVec3::new(
                    u + 0.01 * (3.1 * s).sin(),
                    -v + 0.01 * (1.7 * s).cos(),
                    0.02 * (0.9 * s).sin(),
                )
            })
            .collect();
        let inv_h2 = 600.0f64 * 600.0;
        let mut expected = x0.clone();
        plain_sweep(&mut expected, &model, inv_h2);

        let mut schedule = Schedule::default();
        schedule.update(&model, inv_h2);
        // The reordering is real: more than one constraint per level on average.
        assert!(schedule.level_ends.len() * 2 < schedule.distance.len() + schedule.bend.len());
        // Within a level no vertex is touched twice (what makes the reordering exact).
        let (mut d0, mut b0) = (0, 0);
        for &(d1, b1) in &schedule.level_ends {
            let (d1, b1) = (d1 as usize, b1 as usize);
            let mut touched: Vec<u32> = schedule.distance[d0..d1]
                .iter()
                .flat_map(|c| [c.i, c.j])
                .chain(schedule.bend[b0..b1].iter().flat_map(|c| c.vertices))
                .collect();
            let n = touched.len();
            touched.sort_unstable();
            touched.dedup();
            assert_eq!(touched.len(), n);
            (d0, b0) = (d1, b1);
        }
        let mut x = x0.clone();
        let mut lambda_distance = vec![0.0; schedule.distance.len()];
        let mut lambda_bend = vec![DVec3::ZERO; schedule.bend.len()];
        sweep::<true>(&mut x, &schedule, &mut lambda_distance, &mut lambda_bend);
        assert_ne!(expected, x0);
        for (a, b) in x.iter().zip(&expected) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
    }

    #[test]
    fn schedule_follows_changes_of_the_model() {
        let grid = Grid {
            n_across: 4,
            n_along: 4,
            width_m: 0.3,
            length_m: 0.3,
        };
        let material = Material {
            bend_along_nm: 1e-6,
            bend_across_nm: 1e-6,
            shear_n_m: 5.0,
            areal_density_kg_m2: 0.06,
            tensile_n_m: Material::DEFAULT_TENSILE_N_M,
        };
        let mut model = ClothModel::new(grid, material, &[false; 16]);
        let mut schedule = Schedule::default();
        schedule.update(&model, 1.0);
        let before = schedule.distance.clone();
        schedule.update(&model, 1.0);
        assert_eq!(schedule.distance, before);
        model.stretch[0].compliance *= 2.0;
        schedule.update(&model, 1.0);
        assert_ne!(schedule.distance, before);
        schedule.update(&model, 4.0);
        assert!(
            schedule
                .built_from
                .as_ref()
                .is_some_and(|s| s.inv_h2 == 4.0)
        );
    }
}
