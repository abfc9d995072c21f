//! XPBD with small steps (Macklin et al. 2019): each frame is split into many substeps with one
//! (or a few) Gauss–Seidel constraint iterations each, in f64.
//!
//! One substep of length h: (1) velocities take gravity, viscous damping and the air/wind
//! drag through the triangle normals (applied implicitly, so it cannot overshoot however light
//! the fabric); (2) positions are predicted, x* = x + h·v; (3) the stretch, shear and bending
//! constraints are projected with compliance α̃ = α/h² and their multipliers λ reset each
//! substep, then (optionally) extra sweeps over the stretch constraints alone; (4) collisions
//! with the planes are resolved with Coulomb friction; (5) v = Δx/h.
//! The sweeps run over a fixed partition of the grid into bands of columns (see `Schedule`),
//! the other loops per vertex in fixed chunks, on the threads of a [`Team`]: the order of
//! every floating-point operation depends on the grid alone, so the same input gives bitwise
//! the same frames on any number of cores of any machine with IEEE f64.

use glam::DVec3;

use crate::mesh::{BendConstraint, DistanceConstraint};
use crate::model::{Clamp, ClothModel, ClothParams, Environment, Tether};
use crate::team::{self, Team};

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
    /// The air's momentum change per triangle, shared among its vertices (scratch).
    triangle_share: Vec<DVec3>,
    /// The positions in the sweep's vertex order (scratch).
    sweep_positions: Vec<DVec3>,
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
            triangle_share: Vec::new(),
            sweep_positions: Vec::new(),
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
///
/// Runs on `params.solver.threads` threads (0: one per core); the result is bitwise the same
/// for every thread count.
pub fn step(state: &mut ClothState, params: &ClothParams, dt_s: f64) {
    let threads = match params.solver.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n as usize,
    };
    // A grid too small to hand out does not take threads at all.
    let lease = if state.positions.len() >= 2 * VERTEX_CHUNK {
        team::lease(threads)
    } else {
        None
    };
    step_here(state, params, dt_s, lease.as_deref());
}

fn step_here(state: &mut ClothState, params: &ClothParams, dt_s: f64, team: Option<&Team>) {
    let n_sub = n_substeps(params, dt_s);
    if n_sub == 0 {
        return;
    }
    let h = dt_s / n_sub as f64;
    let chains = Chains {
        along: params.solver.along_solves > 0,
        across: params.solver.across_solves > 0,
        bend: params.solver.bend_solves > 0,
    };
    state
        .schedule
        .update(&params.model, 1.0 / (h * h), chains, team);
    state
        .lambda_distance
        .resize(state.schedule.distance.len(), 0.0);
    state
        .lambda_bend
        .resize(state.schedule.bend.len(), DVec3::ZERO);
    let parallel = state.parallel_vertices(team);
    if let Some(wind) = &params.environment.wind {
        let t_mid = state.time_s + 0.5 * dt_s;
        let x = &state.positions;
        state.wind_m_s.resize(x.len(), DVec3::ZERO);
        for_chunks(parallel, &mut state.wind_m_s, |first, w| {
            for (w, x) in w.iter_mut().zip(&x[first..]) {
                *w = wind.velocity(*x, t_mid);
            }
        });
    }
    for _ in 0..n_sub {
        substep(state, params, h, team);
        state.time_s += h;
    }
}

impl ClothState {
    /// The team the per-vertex loops and the sweeps go to, if the grid is big enough.
    fn parallel_vertices<'a>(&self, team: Option<&'a Team>) -> Option<&'a Team> {
        team.filter(|t| {
            t.size() > 1 && self.positions.len() >= 2 * VERTEX_CHUNK && self.schedule.parallel
        })
    }
}

fn substep(state: &mut ClothState, params: &ClothParams, h: f64, team: Option<&Team>) {
    let model = &params.model;
    let env = &params.environment;
    let parallel = state.parallel_vertices(team);
    // Each pass below is one hand-over to the team's threads, so the per-vertex work rides
    // on the passes that must be there: (1) the air's shares per triangle; (2) the first
    // sweep's even bands, each of which first predicts the positions of its window (air,
    // gravity, damping), straight into the sweep's order; (3) the last sweep's odd bands,
    // which then solve their finished columns along the length; (4) the scatter back,
    // tethers, collisions, the row solves and the new velocities. Every vertex's operations
    // are the same, in the same order, as in one pass each: only the number of hand-overs
    // changes.
    state.schedule.apply_clamps(model, &state.positions);
    let air = air_shares(state, params, h, parallel);
    let damping = (-env.damping_per_s * h).exp();
    let g = env.gravity_m_s2 * h;
    let inv_mass = &model.inv_mass;
    // `previous` takes the positions at the start of the substep; `positions` is written
    // whole by the scatter at the end.
    let n = state.positions.len();
    state.previous.resize(n, DVec3::ZERO);
    std::mem::swap(&mut state.positions, &mut state.previous);
    state.sweep_positions.resize(n, DVec3::ZERO);
    let (along, bend_solves) = (params.solver.along_solves, params.solver.bend_solves);
    {
        let shares = &state.triangle_share;
        let schedule = &state.schedule;
        let (x, v) = (&state.previous, &state.velocities);
        let predict = |first: usize, xs: &mut [DVec3]| {
            for (xs, &i) in xs.iter_mut().zip(&schedule.order[first..]) {
                let i = i as usize;
                if inv_mass[i] == 0.0 {
                    *xs = x[i];
                    continue;
                }
                let mut v = v[i];
                if air {
                    v += air_impulse(schedule, shares, i) * inv_mass[i];
                }
                v = (v + g) * damping;
                *xs = x[i] + v * h;
            }
        };
        let columns = |first: usize, xs: &mut [DVec3]| {
            solve_column_run(xs, first, schedule, along, bend_solves);
        };
        let columns = (along > 0 || bend_solves > 0).then_some(&columns as &SlotHook);
        let passes = params.solver.iterations + params.solver.stretch_sweeps;
        if passes == 0 {
            for_chunks(parallel, &mut state.sweep_positions, predict);
            if let Some(columns) = columns {
                solve_columns(&mut state.sweep_positions, schedule, columns, parallel);
            }
        }
        // The multipliers start each substep at zero: the first sweep writes them without
        // reading.
        for pass in 0..passes {
            let hooks = BandHooks {
                before_even: (pass == 0).then_some(&predict as &SlotHook),
                after: if pass + 1 == passes { columns } else { None },
            };
            let (xs, ld, lb) = (
                &mut state.sweep_positions,
                &mut state.lambda_distance,
                &mut state.lambda_bend,
            );
            if pass >= params.solver.iterations {
                stretch_sweep(xs, schedule, ld, lb, hooks, parallel);
            } else if pass == 0 {
                sweep::<true>(xs, schedule, ld, lb, hooks, parallel);
            } else {
                sweep::<false>(xs, schedule, ld, lb, hooks, parallel);
            }
        }
    }

    let tethers = &model.tethers;
    // The tethers go in the same pass when each vertex's reads no other moving vertex (every
    // anchor pinned, at most one per vertex, sorted); otherwise in order, on this thread.
    let tethers_in_pass = state.schedule.parallel_tethers;
    // Chunks of whole rows, so that each row's solve across the width stays within one.
    let n_across = model.grid.n_across.max(1);
    let chunk = n_across * (VERTEX_CHUNK / n_across).max(1);
    let solves = (params.solver.across_solves, bend_solves);
    let inv_h = 1.0 / h;
    let (schedule, xs, previous) = (&state.schedule, &state.sweep_positions, &state.previous);
    let scatter = |first: usize, x: &mut [DVec3]| {
        for (x, &slot) in x.iter_mut().zip(&schedule.slot_of[first..]) {
            *x = xs[slot as usize];
        }
    };
    let finish =
        |first: usize, x: &mut [DVec3], v: &mut [DVec3], scatter_here: bool, tethers_here: bool| {
            if scatter_here {
                scatter(first, x);
            }
            if tethers_here {
                let lo = tethers.partition_point(|t| (t.vertex as usize) < first);
                let hi = tethers.partition_point(|t| (t.vertex as usize) < first + x.len());
                for t in &tethers[lo..hi] {
                    let p = &mut x[t.vertex as usize - first];
                    let d = *p - previous[t.anchor as usize];
                    let len = d.length();
                    if len > t.max_m {
                        *p -= d * ((len - t.max_m) / len);
                    }
                }
            }
            for (k, x) in x.iter_mut().enumerate() {
                if inv_mass[first + k] != 0.0 {
                    resolve_collisions(env, x, previous[first + k]);
                }
            }
            solve_rows(x, first, schedule, inv_mass, n_across, solves);
            for (k, (x, v)) in x.iter_mut().zip(v.iter_mut()).enumerate() {
                let i = first + k;
                *v = if inv_mass[i] != 0.0 {
                    (*x - previous[i]) * inv_h
                } else {
                    DVec3::ZERO
                };
            }
        };
    if tethers_in_pass || tethers.is_empty() {
        for_chunks2_of(
            chunk,
            parallel,
            &mut state.positions,
            &mut state.velocities,
            |first, x, v| finish(first, x, v, true, tethers_in_pass),
        );
    } else {
        for_chunks(parallel, &mut state.positions, scatter);
        for t in tethers {
            let (i, a) = (t.vertex as usize, t.anchor as usize);
            let d = state.positions[i] - state.positions[a];
            let len = d.length();
            if len > t.max_m {
                state.positions[i] -= d * ((len - t.max_m) / len);
            }
        }
        for_chunks2_of(
            chunk,
            parallel,
            &mut state.positions,
            &mut state.velocities,
            |first, x, v| finish(first, x, v, false, false),
        );
    }
}

/// A distance constraint with the constants of the current step folded in. `i` and `j` count
/// from the first vertex of the constraint's band.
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

/// A bending stencil with the constants of the current step folded in (vertices counted from
/// the first vertex of its band).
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

/// Vertices (or triangles) per work item of the per-vertex loops. Those loops are independent
/// per vertex, so how the items are spread over threads cannot change a result.
const VERTEX_CHUNK: usize = 512;

/// The most bands of columns a sweep is split into.
const MAX_BANDS: usize = 16;

/// Below this many constraints a sweep runs its bands on the calling thread, in the same
/// order (so with the same result): handing work to other threads costs a few microseconds
/// per phase, more than a small grid's whole sweep.
const PARALLEL_MIN_CONSTRAINTS: usize = 4096;

/// One Gauss–Seidel sweep over a fixed partition of the grid into bands of whole columns.
///
/// Every stretch, shear and bending constraint spans at most `band_columns` + 1 consecutive
/// columns and belongs to the band of its lowest column, so a band's constraints touch only
/// its own columns and the first columns of the next band: two bands of the same parity never
/// share a vertex. A sweep projects all even bands (in any order, or at once on several
/// threads), then all odd bands; each band in the model's order (stretch, shear, bending, row
/// after row from the top), so the result is that of one sequential sweep in band order and
/// does not depend on how many threads ran it (tested for 1, 2 and 4 threads). Bands of
/// columns, not rows, keep the top-to-bottom order of a hanging cloth within a sweep: a pull
/// from the pinned top travels down a whole band in one sweep (bands of rows, tried first,
/// pass it on only two bands per sweep, and the bundled curtain's worst gust strain went from
/// 7.5 % to 12 %). The band width depends on the grid alone, never on the threads.
///
/// The sweeps run on the positions gathered column after column (`order`), so a band's
/// vertices are one contiguous slice; the constraints hold indices into it, counted from the
/// band's first slot.
///
/// Within a band the constraints are sorted into wavefronts: a constraint's level is one more
/// than the highest level of the band's constraints before it that share a vertex with it.
/// Constraints of one level share no vertex, so the sweep by increasing level performs every
/// vertex's updates in the band's order, bitwise (tested against the plain sweep below), while
/// the processor overlaps the independent projections of a level.
#[derive(Debug, Clone, Default, PartialEq)]
struct Schedule {
    /// All bands' distance constraints, band after band (band-local vertex indices).
    distance: Vec<PackedDistance>,
    /// All bands' bending stencils, band after band.
    bend: Vec<PackedBend>,
    /// Per band, the positions (from the band's first distance constraint) of its stretch
    /// constraints, ascending; band after band.
    stretch_slots: Vec<u32>,
    bands: Vec<Band>,
    /// Columns per band (the narrowest band's; the others have one more or the same).
    band_columns: usize,
    /// The sweep's vertex order: `order[slot]` is the vertex at `slot`, column after column;
    /// `slot_of` is its inverse. The sweeps run on the positions gathered into this order.
    order: Vec<u32>,
    slot_of: Vec<u32>,
    /// Whether the sweeps and per-vertex loops are big enough to hand to other threads.
    parallel: bool,
    /// Vertices per column (each column is one contiguous run of the sweep order).
    n_along: usize,
    /// The edge along the length below each slot of the sweep order (none below a column's
    /// last slot) and the inverse mass at each slot: the columns' chains.
    column_edges: Vec<ChainEdge>,
    slot_inv_mass: Vec<f64>,
    /// α̃ of the bending stencil starting at each slot along its column, and at each vertex
    /// along its row (−1: none; filled only when the chain solves take the bending).
    column_bends: Vec<f64>,
    row_bends: Vec<f64>,
    /// The edge across the width right of each vertex (row-major; none right of a row's last
    /// vertex): the rows' chains.
    row_edges: Vec<ChainEdge>,
    /// Triangles of each vertex (ascending), as a compressed list: those of vertex v are
    /// `vertex_triangles[vertex_triangle_ends[v − 1] .. vertex_triangle_ends[v]]`.
    vertex_triangle_ends: Vec<u32>,
    vertex_triangles: Vec<u32>,
    /// Whether the tethers can be projected in parallel: sorted by vertex, at most one per
    /// vertex, every anchor pinned (it does not move during the pass).
    parallel_tethers: bool,
    /// What the schedule was built from, so a step with the same model and substep reuses it.
    built_from: Option<ScheduleSource>,
    /// The clamp stencils, whose compliance follows the state (see
    /// [`ClothModel::clamp_compliance_scale`]): set at the start of every substep.
    clamps: Vec<ClampSlot>,
}

/// A clamp stencil's place in the schedule and its constants at the stored compliance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ClampSlot {
    clamp: Clamp,
    /// α̃ at the stored compliance.
    alpha: f64,
    /// w₀ + 4w₁ + w₂.
    weights: f64,
    at: ClampAt,
}

/// Where a clamp stencil's α̃ is: a packed stencil of the sweep, or the chain solves' α̃ at a
/// slot of a column or a vertex of a row.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ClampAt {
    Sweep(usize),
    Column(usize),
    Row(usize),
}

/// A band of columns: its slices of the schedule's arrays end where the next band's begin.
#[derive(Debug, Clone, Default, PartialEq)]
struct Band {
    /// Its first slot in the sweep order (the top of its first column): the band-local vertex
    /// indices count from here.
    first_vertex: u32,
    /// End (exclusive, in the schedule's arrays) of its distance constraints, bending
    /// stencils and stretch slots.
    distance_end: u32,
    bend_end: u32,
    stretch_end: u32,
    /// Per level, the end of its distance constraints and of its bending stencils (in the
    /// schedule's arrays).
    level_ends: Vec<(u32, u32)>,
}

/// One band's share of a sweep: its window of the sweep-ordered positions (from its first slot
/// up to the first slot of the next band of its parity) and its slices of the constraints and
/// multipliers.
struct BandWork<'a> {
    x: &'a mut [DVec3],
    band: &'a Band,
    distance_start: usize,
    bend_start: usize,
    distance: &'a [PackedDistance],
    bend: &'a [PackedBend],
    stretch_slots: &'a [u32],
    lambda_distance: &'a mut [f64],
    lambda_bend: &'a mut [DVec3],
}

/// Work on a run of the sweep-ordered positions starting at a slot.
type SlotHook<'a> = dyn Fn(usize, &mut [DVec3]) + Sync + 'a;

/// Per-slot work that a sweep's band jobs do besides their constraints (see
/// [`Schedule::for_each_band`]), so that it costs no hand-over of its own.
#[derive(Clone, Copy, Default)]
struct BandHooks<'a> {
    before_even: Option<&'a SlotHook<'a>>,
    after: Option<&'a SlotHook<'a>>,
}

/// What the chain solves take out of the sweeps: the stretch edges along the length (columns),
/// those across the width (rows), and the bending stencils (both).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Chains {
    along: bool,
    across: bool,
    bend: bool,
}

impl Chains {
    #[cfg(test)]
    const NONE: Chains = Chains {
        along: false,
        across: false,
        bend: false,
    };
}

/// The inputs of a [`Schedule`].
#[derive(Debug, Clone, PartialEq)]
struct ScheduleSource {
    inv_h2: f64,
    chains: Chains,
    inv_mass: Vec<f64>,
    n_across: usize,
    stretch: Vec<DistanceConstraint>,
    shear: Vec<DistanceConstraint>,
    bend: Vec<BendConstraint>,
    triangles: Vec<[u32; 3]>,
    tethers: Vec<Tether>,
}

impl ScheduleSource {
    /// Whether `model` is what the schedule was built from. The lists are compared in pieces,
    /// on `team` when there is one: the comparison runs at every step.
    fn matches(
        &self,
        model: &ClothModel,
        inv_h2: f64,
        chains: Chains,
        team: Option<&Team>,
    ) -> bool {
        let lists = [
            (self.inv_mass.len(), model.inv_mass.len()),
            (self.stretch.len(), model.stretch.len()),
            (self.shear.len(), model.shear.len()),
            (self.bend.len(), model.bend.len()),
            (self.triangles.len(), model.triangles.len()),
            (self.tethers.len(), model.tethers.len()),
        ];
        if self.inv_h2 != inv_h2
            || self.chains != chains
            || self.n_across != model.grid.n_across
            || lists.iter().any(|(a, b)| a != b)
        {
            return false;
        }
        const PIECE: usize = 4096;
        let pieces: Vec<(usize, std::ops::Range<usize>)> = lists
            .iter()
            .enumerate()
            .flat_map(|(list, &(n, _))| {
                (0..n.div_ceil(PIECE)).map(move |k| (list, k * PIECE..((k + 1) * PIECE).min(n)))
            })
            .collect();
        let same = |(list, r): &(usize, std::ops::Range<usize>)| {
            let r = r.clone();
            match list {
                0 => self.inv_mass[r.clone()] == model.inv_mass[r],
                1 => self.stretch[r.clone()] == model.stretch[r],
                2 => self.shear[r.clone()] == model.shear[r],
                3 => self.bend[r.clone()] == model.bend[r],
                4 => self.triangles[r.clone()] == model.triangles[r],
                _ => self.tethers[r.clone()] == model.tethers[r],
            }
        };
        match team {
            Some(team) => {
                let differs = std::sync::atomic::AtomicBool::new(false);
                team.for_each(
                    pieces,
                    |(_, r)| r.len(),
                    |piece| {
                        if !same(&piece) {
                            differs.store(true, std::sync::atomic::Ordering::Relaxed);
                        }
                    },
                );
                !differs.into_inner()
            }
            None => pieces.iter().all(same),
        }
    }
}

impl Schedule {
    /// Makes the schedule for `model` at α̃ = α·`inv_h2`, reusing the last one when its
    /// inputs are unchanged.
    fn update(&mut self, model: &ClothModel, inv_h2: f64, chains: Chains, team: Option<&Team>) {
        if self
            .built_from
            .as_ref()
            .is_some_and(|s| s.matches(model, inv_h2, chains, team))
        {
            return;
        }
        self.build(model, inv_h2, chains);
        self.built_from = Some(ScheduleSource {
            inv_h2,
            chains,
            inv_mass: model.inv_mass.clone(),
            n_across: model.grid.n_across,
            stretch: model.stretch.clone(),
            shear: model.shear.clone(),
            bend: model.bend.clone(),
            triangles: model.triangles.clone(),
            tethers: model.tethers.clone(),
        });
    }

    fn build(&mut self, model: &ClothModel, inv_h2: f64, chains: Chains) {
        let inv_mass = &model.inv_mass;
        let n_vertices = inv_mass.len();
        let n_across = model.grid.n_across.max(1);
        let column = |v: u32| v as usize % n_across;
        // The sweep's own vertex order is column after column (top to bottom within each), so
        // that a band of whole columns is one contiguous run of it.
        self.order.clear();
        self.order.extend(0..n_vertices as u32);
        self.order.sort_by_key(|&v| (column(v), v));
        self.slot_of.clear();
        self.slot_of.resize(n_vertices, 0);
        for (slot, &v) in self.order.iter().enumerate() {
            self.slot_of[v as usize] = slot as u32;
        }
        let mut column_start = vec![0u32; n_across + 1];
        for v in 0..n_vertices as u32 {
            column_start[column(v) + 1] += 1;
        }
        for c in 0..n_across {
            column_start[c + 1] += column_start[c];
        }
        // The widest span of columns of any constraint sets the least band width (2 for the
        // grid's stencils). Up to 16 bands of as equal widths as the columns allow: 8 per
        // phase share out evenly on 2, 4 or 8 threads, and a band's work stays large against
        // the hand-over.
        let span = |vs: &[u32]| {
            let (lo, hi) = vs.iter().fold((usize::MAX, 0), |(lo, hi), &v| {
                (lo.min(column(v)), hi.max(column(v)))
            });
            (lo, hi - lo)
        };
        let least_width = model
            .stretch
            .iter()
            .chain(&model.shear)
            .map(|c| span(&[c.i, c.j]).1)
            .chain(model.bend.iter().map(|c| span(&c.vertices).1))
            .fold(2, usize::max);
        let n_bands = (n_across / least_width).clamp(1, MAX_BANDS);
        // Band k holds the columns [k·n/n_bands, (k+1)·n/n_bands).
        let band_first_column = |k: usize| k * n_across / n_bands;
        self.band_columns = n_across / n_bands;
        let mut band_of_column = vec![0; n_across];
        for k in 0..n_bands {
            band_of_column[band_first_column(k)..band_first_column(k + 1)].fill(k);
        }
        let band_of = |vs: &[u32]| band_of_column[span(vs).0];
        // The clamp stencils, by their first two vertices (which name a stencil).
        let clamps = model.clamps();
        let clamp_at: std::collections::HashMap<(u32, u32), usize> = clamps
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let [a, b, _] = model.bend[c.stencil].vertices;
                ((a, b), k)
            })
            .collect();
        let mut clamp_place = vec![None; clamps.len()];
        let slot_of_vertex = std::mem::take(&mut self.slot_of);
        let slot_of = |v: u32| slot_of_vertex[v as usize];

        // Each band's constraints in the model's order; stretch ones flagged.
        let mut band_distance: Vec<Vec<(DistanceConstraint, bool)>> = vec![Vec::new(); n_bands];
        let mut band_bend: Vec<Vec<BendConstraint>> = vec![Vec::new(); n_bands];
        for (k, c) in model.stretch.iter().chain(&model.shear).enumerate() {
            // Both ends pinned: the sweep would not move anything.
            if inv_mass[c.i as usize] + inv_mass[c.j as usize] == 0.0 {
                continue;
            }
            // Edges that the chain solves project are theirs alone.
            let is_stretch = k < model.stretch.len();
            if is_stretch
                && ((chains.along && c.j as usize == c.i as usize + n_across)
                    || (chains.across && c.j == c.i + 1))
            {
                continue;
            }
            band_distance[band_of(&[c.i, c.j])].push((*c, is_stretch));
        }
        for c in &model.bend {
            let [a, b, d] = c.vertices.map(|k| inv_mass[k as usize]);
            if a + 4.0 * b + d == 0.0 {
                continue;
            }
            // Bending stencils that the chain solves project are theirs alone.
            if chains.bend {
                continue;
            }
            band_bend[band_of(&c.vertices)].push(*c);
        }

        self.distance.clear();
        self.bend.clear();
        self.stretch_slots.clear();
        self.bands.clear();
        let mut next_level = vec![0u32; n_vertices];
        let mut distance_level = Vec::new();
        let mut bend_level = Vec::new();
        for (k, (distances, bends)) in band_distance.iter().zip(&band_bend).enumerate() {
            let first = column_start[band_first_column(k)];
            distance_level.clear();
            bend_level.clear();
            for (c, _) in distances {
                let (i, j) = (c.i as usize, c.j as usize);
                let level = next_level[i].max(next_level[j]);
                next_level[i] = level + 1;
                next_level[j] = level + 1;
                distance_level.push(level);
            }
            for c in bends {
                let [a, b, d] = c.vertices.map(|v| v as usize);
                let level = next_level[a].max(next_level[b]).max(next_level[d]);
                for v in [a, b, d] {
                    next_level[v] = level + 1;
                }
                bend_level.push(level);
            }
            // The levels of the next band start afresh.
            for (c, _) in distances {
                next_level[c.i as usize] = 0;
                next_level[c.j as usize] = 0;
            }
            for c in bends {
                for v in c.vertices {
                    next_level[v as usize] = 0;
                }
            }
            let n_levels = distance_level
                .iter()
                .chain(&bend_level)
                .map(|&l| l as usize + 1)
                .max()
                .unwrap_or(0);
            // Counting sort by level, stable within a level.
            let (d_base, b_base) = (self.distance.len(), self.bend.len());
            let mut distance_start = vec![0usize; n_levels + 1];
            let mut bend_start = vec![0usize; n_levels + 1];
            for &l in &distance_level {
                distance_start[l as usize + 1] += 1;
            }
            for &l in &bend_level {
                bend_start[l as usize + 1] += 1;
            }
            for l in 0..n_levels {
                distance_start[l + 1] += distance_start[l];
                bend_start[l + 1] += bend_start[l];
            }
            let level_ends = distance_start[1..]
                .iter()
                .zip(&bend_start[1..])
                .map(|(&d, &b)| ((d_base + d) as u32, (b_base + b) as u32))
                .collect();
            let mut packed_distance = vec![None; distances.len()];
            let mut band_stretch = Vec::new();
            for ((c, is_stretch), &l) in distances.iter().zip(&distance_level) {
                let slot = &mut distance_start[l as usize];
                let (i, j) = (c.i as usize, c.j as usize);
                let alpha = c.compliance * inv_h2;
                packed_distance[*slot] = Some(PackedDistance {
                    i: slot_of(c.i) - first,
                    j: slot_of(c.j) - first,
                    rest_m: c.rest_m,
                    alpha,
                    inv_denom: 1.0 / (inv_mass[i] + inv_mass[j] + alpha),
                    w_i: inv_mass[i],
                    w_j: inv_mass[j],
                });
                if *is_stretch {
                    band_stretch.push(*slot as u32);
                }
                *slot += 1;
            }
            band_stretch.sort_unstable();
            self.stretch_slots.extend(band_stretch);
            self.distance.extend(packed_distance.into_iter().flatten());
            let mut packed_bend = vec![None; bends.len()];
            for (c, &l) in bends.iter().zip(&bend_level) {
                let slot = &mut bend_start[l as usize];
                let [wa, wb, wd] = c.vertices.map(|v| inv_mass[v as usize]);
                let alpha = c.compliance * inv_h2;
                if let Some(&k) = clamp_at.get(&(c.vertices[0], c.vertices[1])) {
                    clamp_place[k] = Some(ClampAt::Sweep(b_base + *slot));
                }
                // Gradient weights (1, −2, 1): Σ wᵢKᵢ² = w₀ + 4w₁ + w₂.
                packed_bend[*slot] = Some(PackedBend {
                    vertices: c.vertices.map(|v| slot_of(v) - first),
                    alpha,
                    inv_denom: 1.0 / (wa + 4.0 * wb + wd + alpha),
                    w_a: wa,
                    w_b2: 2.0 * wb,
                    w_d: wd,
                });
                *slot += 1;
            }
            self.bend.extend(packed_bend.into_iter().flatten());
            self.bands.push(Band {
                first_vertex: first,
                distance_end: self.distance.len() as u32,
                bend_end: self.bend.len() as u32,
                stretch_end: self.stretch_slots.len() as u32,
                level_ends,
            });
        }
        self.n_along = n_vertices / n_across;
        self.slot_inv_mass.clear();
        self.slot_inv_mass
            .extend(self.order.iter().map(|&v| inv_mass[v as usize]));
        self.column_edges.clear();
        self.column_edges.resize(n_vertices, ChainEdge::NONE);
        self.row_edges.clear();
        self.row_edges.resize(n_vertices, ChainEdge::NONE);
        self.column_bends.clear();
        self.column_bends.resize(n_vertices, -1.0);
        self.row_bends.clear();
        self.row_bends.resize(n_vertices, -1.0);
        if chains.bend {
            for c in &model.bend {
                let [a, b, d] = c.vertices.map(|v| v as usize);
                let alpha = c.compliance * inv_h2;
                let place = if b == a + n_across && d == b + n_across {
                    self.column_bends[slot_of_vertex[a] as usize] = alpha;
                    ClampAt::Column(slot_of_vertex[a] as usize)
                } else if b == a + 1 && d == b + 1 {
                    self.row_bends[a] = alpha;
                    ClampAt::Row(a)
                } else {
                    continue;
                };
                if let Some(&k) = clamp_at.get(&(c.vertices[0], c.vertices[1])) {
                    clamp_place[k] = Some(place);
                }
            }
        }
        for c in &model.stretch {
            let edge = ChainEdge {
                rest_m: c.rest_m,
                alpha: c.compliance * inv_h2,
            };
            if c.j as usize == c.i as usize + n_across {
                self.column_edges[slot_of_vertex[c.i as usize] as usize] = edge;
            } else if c.j == c.i + 1 {
                self.row_edges[c.i as usize] = edge;
            }
        }
        self.slot_of = slot_of_vertex;
        self.clamps.clear();
        for (clamp, place) in clamps.into_iter().zip(clamp_place) {
            let Some(at) = place else { continue };
            let c = &model.bend[clamp.stencil];
            let [wa, wb, wd] = c.vertices.map(|v| inv_mass[v as usize]);
            self.clamps.push(ClampSlot {
                clamp,
                alpha: c.compliance * inv_h2,
                weights: wa + 4.0 * wb + wd,
                at,
            });
        }
        self.parallel =
            self.distance.len() + self.bend.len() >= PARALLEL_MIN_CONSTRAINTS && n_bands >= 4;

        let mut counts = vec![0u32; n_vertices];
        for t in &model.triangles {
            for &v in t {
                counts[v as usize] += 1;
            }
        }
        self.vertex_triangle_ends.clear();
        let mut end = 0;
        for c in &counts {
            end += c;
            self.vertex_triangle_ends.push(end);
        }
        self.vertex_triangles.clear();
        self.vertex_triangles.resize(end as usize, 0);
        let mut fill: Vec<u32> = std::iter::once(0)
            .chain(self.vertex_triangle_ends.iter().copied())
            .take(n_vertices)
            .collect();
        for (k, t) in model.triangles.iter().enumerate() {
            for &v in t {
                self.vertex_triangles[fill[v as usize] as usize] = k as u32;
                fill[v as usize] += 1;
            }
        }
        self.parallel_tethers = model.tethers.windows(2).all(|w| w[0].vertex < w[1].vertex)
            && model
                .tethers
                .iter()
                .all(|t| inv_mass[t.anchor as usize] == 0.0);
    }

    /// Sets each clamp stencil's α̃ by the clamp law at positions `x` (vertex order).
    fn apply_clamps(&mut self, model: &ClothModel, x: &[DVec3]) {
        for slot in &self.clamps {
            let alpha = slot.alpha * model.clamp_compliance_scale(&slot.clamp, x);
            match slot.at {
                ClampAt::Sweep(k) => {
                    let c = &mut self.bend[k];
                    c.alpha = alpha;
                    c.inv_denom = 1.0 / (slot.weights + alpha);
                }
                ClampAt::Column(k) => self.column_bends[k] = alpha,
                ClampAt::Row(k) => self.row_bends[k] = alpha,
            }
        }
    }

    /// The start of band `k`'s slices of the distance constraints, bending stencils and
    /// stretch slots.
    fn band_starts(&self, k: usize) -> (usize, usize, usize) {
        match k.checked_sub(1).map(|p| &self.bands[p]) {
            Some(b) => (
                b.distance_end as usize,
                b.bend_end as usize,
                b.stretch_end as usize,
            ),
            None => (0, 0, 0),
        }
    }

    /// Runs `work` on every band: the even bands (at once, on `team`'s threads, when the
    /// schedule is big enough), then the odd bands. `hooks.before_even`
    /// runs in each even band's job before its work, on the band's whole window: the even
    /// windows cover every slot once, and nothing else in that phase touches them.
    /// `hooks.after` runs on every slot once, after the last work that touches it, in the
    /// same jobs: on an odd band's window after its work (no later job reaches into it), and
    /// on the first band's own columns after its work (no odd window reaches them).
    fn for_each_band<F>(
        &self,
        x: &mut [DVec3],
        ld: &mut [f64],
        lb: &mut [DVec3],
        hooks: BandHooks<'_>,
        team: Option<&Team>,
        work: F,
    ) where
        F: Fn(&mut BandWork<'_>) + Sync,
    {
        let n = x.len();
        let team = team.filter(|_| self.parallel);
        for parity in 0..2 {
            let mut jobs = Vec::with_capacity(self.bands.len() / 2 + 1);
            let (mut x_rest, mut x_at) = (&mut *x, 0);
            let (mut ld_rest, mut ld_at) = (&mut *ld, 0);
            let (mut lb_rest, mut lb_at) = (&mut *lb, 0);
            for k in (parity..self.bands.len()).step_by(2) {
                let band = &self.bands[k];
                let (d0, b0, s0) = self.band_starts(k);
                let first = band.first_vertex as usize;
                let window_end = self.bands.get(k + 2).map_or(n, |b| b.first_vertex as usize);
                let (window, rest) =
                    std::mem::take(&mut x_rest)[first - x_at..].split_at_mut(window_end - first);
                (x_rest, x_at) = (rest, window_end);
                let d1 = band.distance_end as usize;
                let (lambda_distance, rest) =
                    std::mem::take(&mut ld_rest)[d0 - ld_at..].split_at_mut(d1 - d0);
                (ld_rest, ld_at) = (rest, d1);
                let b1 = band.bend_end as usize;
                let (lambda_bend, rest) =
                    std::mem::take(&mut lb_rest)[b0 - lb_at..].split_at_mut(b1 - b0);
                (lb_rest, lb_at) = (rest, b1);
                jobs.push(BandWork {
                    x: window,
                    band,
                    distance_start: d0,
                    bend_start: b0,
                    distance: &self.distance[d0..d1],
                    bend: &self.bend[b0..b1],
                    stretch_slots: &self.stretch_slots[s0..band.stretch_end as usize],
                    lambda_distance,
                    lambda_bend,
                });
            }
            let first_band_end = self.bands.get(1).map_or(n, |b| b.first_vertex as usize);
            let job = |mut w: BandWork<'_>| {
                let first = w.band.first_vertex as usize;
                if parity == 0
                    && let Some(before) = hooks.before_even
                {
                    before(first, w.x);
                }
                work(&mut w);
                if let Some(after) = hooks.after {
                    if parity == 1 {
                        after(first, w.x);
                    } else if first == 0 {
                        after(0, &mut w.x[..first_band_end]);
                    }
                }
            };
            match team {
                // A band's work: its constraints and the slots its hooks visit.
                Some(team) => {
                    team.for_each(jobs, |w| w.distance.len() + w.bend.len() + w.x.len(), job)
                }
                None => jobs.into_iter().for_each(job),
            }
        }
    }
}

/// One Gauss–Seidel sweep over all constraints, band by band in wavefront order; `FIRST`: the
/// multipliers are zero (not read).
fn sweep<const FIRST: bool>(
    x: &mut [DVec3],
    schedule: &Schedule,
    lambda_distance: &mut [f64],
    lambda_bend: &mut [DVec3],
    hooks: BandHooks<'_>,
    team: Option<&Team>,
) {
    schedule.for_each_band(x, lambda_distance, lambda_bend, hooks, team, |w| {
        let (mut d0, mut b0) = (0, 0);
        for &(d1, b1) in &w.band.level_ends {
            let (d1, b1) = (d1 as usize - w.distance_start, b1 as usize - w.bend_start);
            project_distances::<FIRST>(w.x, &w.distance[d0..d1], &mut w.lambda_distance[d0..d1]);
            project_bending::<FIRST>(w.x, &w.bend[b0..b1], &mut w.lambda_bend[b0..b1]);
            (d0, b0) = (d1, b1);
        }
    });
}

/// One more Gauss–Seidel pass over the stretch constraints alone, band by band, continuing
/// their multipliers.
fn stretch_sweep(
    x: &mut [DVec3],
    schedule: &Schedule,
    lambda_distance: &mut [f64],
    lambda_bend: &mut [DVec3],
    hooks: BandHooks<'_>,
    team: Option<&Team>,
) {
    schedule.for_each_band(x, lambda_distance, lambda_bend, hooks, team, |w| {
        project_distance_slots(w.x, w.distance, w.stretch_slots, w.lambda_distance);
    });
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

/// Runs `f(first index, chunk)` over `a` in chunks of [`VERTEX_CHUNK`], on `team` when there
/// is one. Only for loops whose items are independent.
fn for_chunks<A: Send>(team: Option<&Team>, a: &mut [A], f: impl Fn(usize, &mut [A]) + Sync) {
    for_chunks_of(VERTEX_CHUNK, team, a, f);
}

/// [`for_chunks`] in chunks of `chunk` items.
fn for_chunks_of<A: Send>(
    chunk: usize,
    team: Option<&Team>,
    a: &mut [A],
    f: impl Fn(usize, &mut [A]) + Sync,
) {
    match team {
        Some(team) => team.for_chunks(a, chunk, f),
        None => a
            .chunks_mut(chunk)
            .enumerate()
            .for_each(|(k, a)| f(k * chunk, a)),
    }
}

/// One edge of a chain (a column along the length or a row across the width).
#[derive(Debug, Clone, Copy, PartialEq)]
struct ChainEdge {
    rest_m: f64,
    /// α̃ = α/h².
    alpha: f64,
}

impl ChainEdge {
    /// The filler below a column's last vertex or right of a row's last vertex (never read).
    const NONE: ChainEdge = ChainEdge {
        rest_m: 0.0,
        alpha: 0.0,
    };
}

/// Scratch of one chain solve, per edge.
#[derive(Debug, Clone, Copy, Default)]
struct ChainRow {
    n: DVec3,
    diag: f64,
    upper: f64,
    rhs: f64,
}

/// Solves the stretch constraints of one chain of vertices `x[0] – x[1] – …` (edge k joins
/// k and k + 1) together, by one linearised XPBD step: (∇C·W·∇Cᵀ + α̃)·Δλ = −C − α̃·λ, with
/// C the edge's length minus its rest length and λ the multipliers so far this substep
/// (updated). These constraints are in no sweep, so λ is theirs alone, as XPBD needs for a
/// compliant constraint to keep its compliance. Neighbouring edges share one vertex, so the system is
/// tridiagonal, symmetric and diagonally dominant (off-diagonal −w·n_k·n_{k+1}), and the
/// Thomas algorithm solves it exactly in O(n) without pivoting. A Gauss–Seidel sweep passes a
/// hanging column's load up by one edge per sweep; this passes it through the whole chain at
/// once. A row with zero pivot (both ends pinned, no compliance) is left alone.
fn solve_chain(
    x: &mut [DVec3],
    edges: &[ChainEdge],
    w: &[f64],
    lambda: &mut [f64],
    rows: &mut Vec<ChainRow>,
) {
    let m = x.len().saturating_sub(1);
    if m == 0 {
        return;
    }
    rows.clear();
    rows.resize(m, ChainRow::default());
    // Forward: each edge's normal and residual, eliminated against the edge before it.
    for k in 0..m {
        let d = x[k + 1] - x[k];
        let len = d.length();
        let n = if len > 0.0 { d / len } else { DVec3::ZERO };
        let mut diag = w[k] + w[k + 1] + edges[k].alpha;
        let mut rhs = edges[k].rest_m - len - edges[k].alpha * lambda[k];
        if k > 0 {
            let prev = rows[k - 1];
            let upper = -w[k] * prev.n.dot(n);
            rows[k - 1].upper = upper;
            if prev.diag > 0.0 {
                let f = upper / prev.diag;
                diag -= f * upper;
                rhs -= f * prev.rhs;
            }
        }
        rows[k] = ChainRow {
            n,
            diag,
            upper: 0.0,
            rhs,
        };
    }
    // Back substitution, moving each edge's two vertices as its Δλ is known.
    let mut next = 0.0;
    for k in (0..m).rev() {
        let r = rows[k];
        let dl = if r.diag > 0.0 {
            (r.rhs - r.upper * next) / r.diag
        } else {
            0.0
        };
        x[k] -= r.n * (dl * w[k]);
        x[k + 1] += r.n * (dl * w[k + 1]);
        lambda[k] += dl;
        next = dl;
    }
}

/// Scratch of one chain's bending solve, per stencil.
#[derive(Debug, Clone, Copy, Default)]
struct BendRow {
    d: f64,
    l1: f64,
    l2: f64,
    y: DVec3,
}

/// Solves the bending stencils x_s − 2x_{s+1} + x_{s+2} of one chain together (stencil s has
/// compliance-times-1/h² `alpha[s]`; a negative value marks a missing stencil). The stencils
/// are linear in x with the constant gradient (1, −2, 1), so the XPBD system
/// (J·W·Jᵀ + α̃)·Δλ = −C − α̃·λ is exact, pentadiagonal, symmetric positive definite and the
/// same for x, y and z: one banded LDLᵀ solves it in O(n). A Gauss–Seidel sweep does not
/// resolve a stiff strip whose substep is coarser than its bending period (h·ω > 1): it
/// droops like a chain; the direct solve has no such limit.
fn solve_chain_bending(
    x: &mut [DVec3],
    alpha: &[f64],
    w: &[f64],
    lambda: &mut [DVec3],
    rows: &mut Vec<BendRow>,
) {
    let m = x.len().saturating_sub(2);
    if m == 0 {
        return;
    }
    rows.clear();
    rows.resize(m, BendRow::default());
    // Matrix bands: A[s][s] = w_s + 4w_{s+1} + w_{s+2} + α̃_s, A[s][s+1] = −2(w_{s+1} + w_{s+2}),
    // A[s][s+2] = w_{s+2}; a missing stencil is a row of the identity with zero right side.
    let present = |s: usize| alpha[s] >= 0.0;
    let a0 = |s: usize| {
        if present(s) {
            w[s] + 4.0 * w[s + 1] + w[s + 2] + alpha[s]
        } else {
            1.0
        }
    };
    let a1 = |s: usize| {
        if present(s) && present(s + 1) {
            -2.0 * (w[s + 1] + w[s + 2])
        } else {
            0.0
        }
    };
    let a2 = |s: usize| {
        if present(s) && present(s + 2) {
            w[s + 2]
        } else {
            0.0
        }
    };
    for k in 0..m {
        let b = if present(k) {
            -(x[k] - 2.0 * x[k + 1] + x[k + 2]) - lambda[k] * alpha[k]
        } else {
            DVec3::ZERO
        };
        let l2 = if k >= 2 {
            a2(k - 2) / rows[k - 2].d
        } else {
            0.0
        };
        let l1 = if k >= 1 {
            let carry = if k >= 2 {
                l2 * rows[k - 2].d * rows[k - 1].l1
            } else {
                0.0
            };
            (a1(k - 1) - carry) / rows[k - 1].d
        } else {
            0.0
        };
        let mut d = a0(k);
        let mut y = b;
        if k >= 1 {
            d -= l1 * l1 * rows[k - 1].d;
            y -= rows[k - 1].y * l1;
        }
        if k >= 2 {
            d -= l2 * l2 * rows[k - 2].d;
            y -= rows[k - 2].y * l2;
        }
        rows[k] = BendRow { d, l1, l2, y };
    }
    // Back substitution: Δλ_k = y_k/d_k − l1_{k+1}·Δλ_{k+1} − l2_{k+2}·Δλ_{k+2}.
    let (mut next, mut next2) = (DVec3::ZERO, DVec3::ZERO);
    for k in (0..m).rev() {
        let mut dl = rows[k].y / rows[k].d;
        if k + 1 < m {
            dl -= next * rows[k + 1].l1;
        }
        if k + 2 < m {
            dl -= next2 * rows[k + 2].l2;
        }
        if present(k) {
            x[k] += dl * w[k];
            x[k + 1] -= dl * (2.0 * w[k + 1]);
            x[k + 2] += dl * w[k + 2];
            lambda[k] += dl;
        }
        (next2, next) = (next, dl);
    }
}

/// The direct solves of consecutive chains of `len` vertices each (the sweep order's columns,
/// or the rows): `x`, `edges`, `bends` and `w` hold the same run of vertices. Per chain,
/// `bend_solves` times its bending, each followed by its stretch, then the stretch alone up to
/// `solves` stretch solves in all; without stretch solves the chain's stretch stays in the
/// sweep, and the bending solves run alone.
fn solve_chain_run(
    x: &mut [DVec3],
    len: usize,
    edges: &[ChainEdge],
    bends: &[f64],
    w: &[f64],
    (solves, bend_solves): (u32, u32),
) {
    let stretch_in_chain = solves > 0;
    let (mut rows, mut bend_rows) = (Vec::with_capacity(len), Vec::with_capacity(len));
    let (mut lambda, mut bend_lambda) = (vec![0.0; len], vec![DVec3::ZERO; len]);
    for (k, x) in x.chunks_mut(len).enumerate() {
        let chain = k * len..(k + 1) * len;
        let (edges, bends, w) = (&edges[chain.clone()], &bends[chain.clone()], &w[chain]);
        lambda.fill(0.0);
        bend_lambda.fill(DVec3::ZERO);
        for _ in 0..bend_solves {
            solve_chain_bending(x, bends, w, &mut bend_lambda, &mut bend_rows);
            if stretch_in_chain {
                solve_chain(x, edges, w, &mut lambda, &mut rows);
            }
        }
        if stretch_in_chain {
            for _ in bend_solves..solves {
                solve_chain(x, edges, w, &mut lambda, &mut rows);
            }
        }
    }
}

/// The chain solves of the columns along the length in a run of the sweep-ordered positions
/// (whole columns, each one contiguous run) starting at slot `first`. Columns share no along
/// edge or stencil, so how the columns are grouped into runs cannot change a bit.
fn solve_column_run(
    xs: &mut [DVec3],
    first: usize,
    schedule: &Schedule,
    solves: u32,
    bend_solves: u32,
) {
    let n_along = schedule.n_along;
    if n_along < 2 {
        return;
    }
    let run = first..first + xs.len();
    solve_chain_run(
        xs,
        n_along,
        &schedule.column_edges[run.clone()],
        &schedule.column_bends[run.clone()],
        &schedule.slot_inv_mass[run],
        (solves, bend_solves),
    );
}

/// `columns` over all the sweep-ordered positions in groups of whole columns (for a substep
/// without sweeps, whose band jobs would otherwise do it).
fn solve_columns(
    xs: &mut [DVec3],
    schedule: &Schedule,
    columns: &SlotHook<'_>,
    team: Option<&Team>,
) {
    let group = schedule.n_along.max(1) * (VERTEX_CHUNK / schedule.n_along.max(1)).max(1);
    for_chunks_of(group, team, xs, columns);
}

/// The chain solves of each row across the width, in a chunk of whole rows starting at vertex
/// `first` (row-major).
fn solve_rows(
    x: &mut [DVec3],
    first: usize,
    schedule: &Schedule,
    inv_mass: &[f64],
    n_across: usize,
    (solves, bend_solves): (u32, u32),
) {
    if (solves == 0 && bend_solves == 0) || n_across < 2 {
        return;
    }
    let run = first..first + x.len();
    solve_chain_run(
        x,
        n_across,
        &schedule.row_edges[run.clone()],
        &schedule.row_bends[run.clone()],
        &inv_mass[run],
        (solves, bend_solves),
    );
}

/// [`for_chunks`] over two slices at once, in chunks of `chunk` items (a multiple of a row,
/// so that a row never spans two).
fn for_chunks2_of<A: Send, B: Send>(
    chunk: usize,
    team: Option<&Team>,
    a: &mut [A],
    b: &mut [B],
    f: impl Fn(usize, &mut [A], &mut [B]) + Sync,
) {
    match team {
        Some(team) => team.for_chunks2(a, b, chunk, f),
        None => a
            .chunks_mut(chunk)
            .zip(b.chunks_mut(chunk))
            .enumerate()
            .for_each(|(k, (a, b))| f(k * chunk, a, b)),
    }
}

/// Air drag on each triangle along its normal, relative to the wind: the pressure
/// ½·ρ·C_d·|v_n|·v_n relaxes the triangle's normal velocity towards the wind's at the rate
/// β = ½·ρ·C_d·|v_n|/w (area cancels), applied implicitly as v_n·βh/(1+βh) so it is stable
/// for any fabric weight and wind speed. This pass computes each triangle's momentum change
/// into `triangle_share`; each vertex then receives a third of its triangles'
/// ([`air_impulse`]). Returns whether there is air drag at all.
fn air_shares(state: &mut ClothState, params: &ClothParams, h: f64, team: Option<&Team>) -> bool {
    let env = &params.environment;
    if env.drag_coefficient == 0.0 || env.air_density_kg_m3 == 0.0 {
        return false;
    }
    let model = &params.model;
    let areal = model.material.areal_density_kg_m2;
    // β·h = rate_h·|v_n|; a vertex's share of a triangle's mass is areal·(twice area)/6.
    let rate_h = 0.5 * env.air_density_kg_m3 * env.drag_coefficient / areal * h;
    let mass_per_twice_area = areal / 6.0;
    let x = &state.positions;
    let v = &state.velocities;
    let triangles = &model.triangles;
    // The wind at a triangle is its vertices' mean (none in still air).
    let wind = params.environment.wind.is_some().then_some(&state.wind_m_s);
    state.triangle_share.resize(triangles.len(), DVec3::ZERO);
    for_chunks(team, &mut state.triangle_share, |first, shares| {
        for (k, share) in shares.iter_mut().enumerate() {
            let t = first + k;
            let [a, b, c] = triangles[t].map(|k| k as usize);
            let cross = (x[b] - x[a]).cross(x[c] - x[a]);
            let twice_area = cross.length();
            if twice_area < 1e-18 {
                *share = DVec3::ZERO;
                continue;
            }
            let inv_twice_area = 1.0 / twice_area;
            let velocity = (v[a] + v[b] + v[c]) * (1.0 / 3.0);
            let air = wind.map_or(DVec3::ZERO, |w| (w[a] + w[b] + w[c]) * (1.0 / 3.0));
            let relative_n = (air - velocity).dot(cross) * inv_twice_area;
            let beta_h = rate_h * relative_n.abs();
            // dv = n·v_n·βh/(1+βh) and the share is dv·mass: n·(twice area) is the cross
            // product.
            *share = cross * (relative_n * (beta_h / (1.0 + beta_h)) * mass_per_twice_area);
        }
    });
    true
}

/// The air's momentum change at vertex `i`: its triangles' shares summed in ascending order.
fn air_impulse(schedule: &Schedule, shares: &[DVec3], i: usize) -> DVec3 {
    let start = match i {
        0 => 0,
        _ => schedule.vertex_triangle_ends[i - 1] as usize,
    };
    let end = schedule.vertex_triangle_ends[i] as usize;
    schedule.vertex_triangles[start..end]
        .iter()
        .fold(DVec3::ZERO, |p, &t| p + shares[t as usize])
}

/// Pushes a vertex out of every collider plane it is within `collision_thickness_m` of, with
/// Coulomb friction on its tangential displacement over the substep (from `previous`).
fn resolve_collisions(env: &Environment, x: &mut DVec3, previous: DVec3) {
    for plane in &env.colliders {
        let depth = env.collision_thickness_m - (*x - plane.point).dot(plane.normal);
        if depth <= 0.0 {
            continue;
        }
        *x += plane.normal * depth;
        let moved = *x - previous;
        let tangential = moved - plane.normal * moved.dot(plane.normal);
        let t_len = tangential.length();
        if t_len > 0.0 {
            let cut = (env.friction * depth / t_len).min(1.0);
            *x -= tangential * cut;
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
/// With the clamp law the clamps' stiffness depends on the state, so at a clamp this is the
/// stencils' energy at the present stiffness, not a conserved quantity.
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
    // The clamp stencils at the clamp law's stiffness for this state (as the step uses it).
    let mut bend_compliance: Vec<f64> = model.bend.iter().map(|c| c.compliance).collect();
    model.apply_clamp_law(&model.clamps(), x, &mut bend_compliance);
    let bend_j = model
        .bend
        .iter()
        .zip(&bend_compliance)
        .map(|(c, compliance)| {
            let [a, b, d] = c.vertices.map(|k| k as usize);
            let v = x[a] - x[b] * 2.0 + x[d];
            0.5 * v.length_squared() / compliance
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
    /// Largest stretch (l − l₀)/l₀ of an edge longer than at rest (0 if none is).
    pub max_tension: f64,
    /// Largest shortening (l₀ − l)/l₀ of an edge shorter than at rest (0 if none is). A
    /// fabric buckles under compression at almost no force, below the grid's scale here.
    pub max_compression: f64,
    /// Root-mean-square relative edge strain.
    pub rms_strain: f64,
    /// Mean relative strain of the edges along the length (positive = longer than rest).
    pub mean_along_strain: f64,
}

/// Measures the stretch residual of `state`.
pub fn stretch_residual(state: &ClothState, model: &ClothModel) -> StretchResidual {
    let x = &state.positions;
    let n_across = model.grid.n_across as u32;
    let (mut max_tension, mut max_compression) = (0.0f64, 0.0f64);
    let mut sum_sq = 0.0;
    let mut along_sum = 0.0;
    let mut n_along = 0usize;
    for c in &model.stretch {
        let strain = ((x[c.i as usize] - x[c.j as usize]).length() - c.rest_m) / c.rest_m;
        max_tension = max_tension.max(strain);
        max_compression = max_compression.max(-strain);
        sum_sq += strain * strain;
        if c.j == c.i + n_across {
            along_sum += strain;
            n_along += 1;
        }
    }
    StretchResidual {
        max_strain: max_tension.max(max_compression),
        max_tension,
        max_compression,
        rms_strain: (sum_sq / model.stretch.len().max(1) as f64).sqrt(),
        mean_along_strain: along_sum / n_along.max(1) as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Grid;
    use crate::model::Material;

    /// The plain Gauss–Seidel sweep over bands of columns: the even bands, then the odd ones,
    /// each band's constraints in model order (stretch, shear, bending), with the same
    /// arithmetic per constraint as the scheduled one.
    fn plain_sweep(x: &mut [DVec3], model: &ClothModel, inv_h2: f64) {
        let w = &model.inv_mass;
        let n_across = model.grid.n_across as u32;
        // Bands of as equal widths as possible, at least 2 columns, at most 16 bands.
        let n_bands = (n_across / 2).min(16);
        let band = |vs: &[u32]| {
            let c = vs.iter().map(|v| v % n_across).min().unwrap_or(0);
            (0..n_bands)
                .rev()
                .find(|&k| k * n_across / n_bands <= c)
                .unwrap_or(0)
        };
        for parity in 0..2 {
            for k in (parity..n_bands).step_by(2) {
                for c in model.stretch.iter().chain(&model.shear) {
                    if band(&[c.i, c.j]) != k {
                        continue;
                    }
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
                    if band(&c.vertices) != k {
                        continue;
                    }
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
        }
    }

    /// A sheet of `n_across` × `n_along` vertices pinned along its top, and a crumpled
    /// placement of it (vertex order), so that every constraint is violated.
    fn crumpled_sheet(n_across: usize, n_along: usize) -> (ClothModel, Vec<DVec3>) {
        let grid = Grid {
            n_across,
            n_along,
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
        let x0 = (0..grid.n_vertices())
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
        (ClothModel::new(grid, material, &pinned), x0)
    }

    #[test]
    fn wavefront_sweep_is_bitwise_the_plain_sweep() {
        let (model, x0) = crumpled_sheet(9, 7);
        let grid = &model.grid;
        let inv_h2 = 600.0f64 * 600.0;
        let mut expected = x0.clone();
        plain_sweep(&mut expected, &model, inv_h2);

        let mut schedule = Schedule::default();
        schedule.update(&model, inv_h2, Chains::NONE, None);
        // The reordering is real: more than one constraint per level on average.
        let n_levels: usize = schedule.bands.iter().map(|b| b.level_ends.len()).sum();
        assert!(n_levels * 2 < schedule.distance.len() + schedule.bend.len());
        // Within a level no vertex is touched twice (what makes the reordering exact), and
        // no two bands of one parity share a vertex (what makes the parallel sweep exact).
        assert_eq!(schedule.band_columns, 2);
        let mut owner = vec![usize::MAX; 2 * grid.n_vertices()];
        for (k, band) in schedule.bands.iter().enumerate() {
            let (mut d0, mut b0, _) = schedule.band_starts(k);
            let first = band.first_vertex;
            for &(d1, b1) in &band.level_ends {
                let (d1, b1) = (d1 as usize, b1 as usize);
                let mut touched: Vec<u32> = schedule.distance[d0..d1]
                    .iter()
                    .flat_map(|c| [c.i, c.j])
                    .chain(schedule.bend[b0..b1].iter().flat_map(|c| c.vertices))
                    .map(|v| v + first)
                    .collect();
                let n = touched.len();
                touched.sort_unstable();
                touched.dedup();
                assert_eq!(touched.len(), n);
                for v in touched {
                    let slot = &mut owner[2 * v as usize + k % 2];
                    assert!(
                        *slot == usize::MAX || *slot == k,
                        "vertex {v} in bands {slot} and {k}"
                    );
                    *slot = k;
                }
                (d0, b0) = (d1, b1);
            }
        }
        assert!(schedule.bands.len() >= 3);
        let mut x: Vec<DVec3> = schedule.order.iter().map(|&v| x0[v as usize]).collect();
        let mut lambda_distance = vec![0.0; schedule.distance.len()];
        let mut lambda_bend = vec![DVec3::ZERO; schedule.bend.len()];
        sweep::<true>(
            &mut x,
            &schedule,
            &mut lambda_distance,
            &mut lambda_bend,
            BandHooks::default(),
            None,
        );
        assert_ne!(expected, x0);
        let x: Vec<DVec3> = schedule.slot_of.iter().map(|&s| x[s as usize]).collect();
        for (a, b) in x.iter().zip(&expected) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
    }

    /// The work a sweep's band jobs do besides their constraints gives bitwise what it gives
    /// as passes of its own (one before the sweep, one after), for one band and for odd and
    /// even numbers of bands, on one thread and on two; each hook sees every slot once.
    #[test]
    fn band_hooks_do_bitwise_the_passes_they_replace() {
        use std::sync::atomic::{AtomicU32, Ordering};
        let team = Team::new(2).expect("threads");
        for n_across in [2, 4, 6, 9, 33] {
            let (model, x0) = crumpled_sheet(n_across, 5);
            let mut schedule = Schedule::default();
            schedule.update(&model, 600.0f64 * 600.0, Chains::NONE, None);
            let n = model.grid.n_vertices();
            let x0: Vec<DVec3> = schedule.order.iter().map(|&v| x0[v as usize]).collect();
            let visits = [(); 2].map(|_| (0..n).map(|_| AtomicU32::new(0)).collect::<Vec<_>>());
            // Depends on the slot (so `first` must be right) and, along a column, on the
            // slots before it (so the runs must be whole columns and the sweep finished).
            let before = |first: usize, xs: &mut [DVec3]| {
                for (k, x) in xs.iter_mut().enumerate() {
                    visits[0][first + k].fetch_add(1, Ordering::Relaxed);
                    *x = *x * 1.5 + DVec3::splat((first + k) as f64 * 1e-3);
                }
            };
            let after = |first: usize, xs: &mut [DVec3]| {
                assert_eq!(first % 5, 0);
                for visit in &visits[1][first..first + xs.len()] {
                    visit.fetch_add(1, Ordering::Relaxed);
                }
                for column in xs.chunks_mut(5) {
                    for j in 1..column.len() {
                        column[j] += column[j - 1] * 0.25;
                    }
                }
            };
            let lambdas = || {
                (
                    vec![0.0; schedule.distance.len()],
                    vec![DVec3::ZERO; schedule.bend.len()],
                )
            };
            let mut expected = x0.clone();
            before(0, &mut expected);
            let (mut ld, mut lb) = lambdas();
            sweep::<true>(
                &mut expected,
                &schedule,
                &mut ld,
                &mut lb,
                BandHooks::default(),
                None,
            );
            after(0, &mut expected);
            for two_threads in [false, true] {
                for v in visits.iter().flatten() {
                    v.store(0, Ordering::Relaxed);
                }
                let mut schedule = schedule.clone();
                schedule.parallel = two_threads;
                let mut x = x0.clone();
                let (mut ld, mut lb) = lambdas();
                let hooks = BandHooks {
                    before_even: Some(&before),
                    after: Some(&after),
                };
                let team = two_threads.then_some(&team);
                sweep::<true>(&mut x, &schedule, &mut ld, &mut lb, hooks, team);
                for (a, b) in x.iter().zip(&expected) {
                    assert_eq!(
                        a.to_array().map(f64::to_bits),
                        b.to_array().map(f64::to_bits)
                    );
                }
                for v in visits.iter().flatten() {
                    assert_eq!(v.load(Ordering::Relaxed), 1, "{n_across} across");
                }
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
        schedule.update(&model, 1.0, Chains::NONE, None);
        let before = schedule.distance.clone();
        schedule.update(&model, 1.0, Chains::NONE, None);
        assert_eq!(schedule.distance, before);
        model.stretch[0].compliance *= 2.0;
        schedule.update(&model, 1.0, Chains::NONE, None);
        assert_ne!(schedule.distance, before);
        schedule.update(&model, 4.0, Chains::NONE, None);
        assert!(
            schedule
                .built_from
                .as_ref()
                .is_some_and(|s| s.inv_h2 == 4.0)
        );
    }

    /// The comparison in pieces finds a change in any list, in the first and the last piece,
    /// alone and on a team.
    #[test]
    fn a_change_anywhere_in_a_big_model_is_seen_on_any_team() {
        let (model, _) = crumpled_sheet(70, 70);
        let mut schedule = Schedule::default();
        schedule.update(&model, 1.0, Chains::NONE, None);
        let team = Team::new(2).expect("threads");
        let source = schedule.built_from.clone().expect("built");
        for team in [None, Some(&team)] {
            assert!(source.matches(&model, 1.0, Chains::NONE, team));
            for list in 0..5 {
                for at_end in [false, true] {
                    let mut changed = model.clone();
                    let pick = |n: usize| if at_end { n - 1 } else { 0 };
                    match list {
                        0 => {
                            let k = pick(changed.inv_mass.len());
                            changed.inv_mass[k] += 1.0;
                        }
                        1 => {
                            let k = pick(changed.stretch.len());
                            changed.stretch[k].rest_m *= 1.01;
                        }
                        2 => {
                            let k = pick(changed.shear.len());
                            changed.shear[k].compliance *= 2.0;
                        }
                        3 => {
                            let k = pick(changed.bend.len());
                            changed.bend[k].compliance *= 2.0;
                        }
                        _ => {
                            let k = pick(changed.triangles.len());
                            changed.triangles[k].swap(0, 1);
                        }
                    }
                    assert!(
                        !source.matches(&changed, 1.0, Chains::NONE, team),
                        "list {list}, at the end {at_end}, on a team {}",
                        team.is_some()
                    );
                }
            }
        }
        assert!(model.stretch.len() > 4096, "more than one piece");
    }
}
