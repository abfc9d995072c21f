//! Scene files (TOML): a cloth, its material in KES units, pins or a curtain rod, air, wind,
//! colliders and simulation settings; parsed into a valid [`Scene`] and built into a model and
//! a state. Errors name the file, the line and the field.

use std::path::Path;

use glam::DVec3;
use serde::Deserialize;
use toml::Spanned;

use crate::kes::{BEND_KES_TO_NM, KesValues, SHEAR_KES_TO_N_M_RAD};
use crate::mesh::Grid;
use crate::model::{ClothModel, ClothParams, Environment, Material, Plane, SolverSettings};
use crate::preset::Preset;
use crate::solver::ClothState;
use crate::wind::{Wind, WindowOpening};

/// Why a scene file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}:{line}: {message}")]
    Syntax {
        file: String,
        line: usize,
        message: String,
    },
    #[error("{file}:{line}: `{field}` {reason}")]
    Invalid {
        file: String,
        line: usize,
        field: String,
        reason: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    cloth: RawCloth,
    material: RawMaterial,
    #[serde(default)]
    pin: Option<RawPin>,
    #[serde(default)]
    rod: Option<RawRod>,
    #[serde(default)]
    sim: Option<RawSim>,
    #[serde(default)]
    air: Option<RawAir>,
    #[serde(default)]
    wind: Option<RawWind>,
    #[serde(default)]
    collide: Option<RawCollide>,
    /// The renderer's camera for this scene; read and checked by lacelab-render
    /// (`camera_from_scene`), not by the simulation.
    #[serde(default)]
    #[allow(dead_code)]
    camera: Option<toml::Table>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCloth {
    width_m: Spanned<f64>,
    length_m: Spanned<f64>,
    resolution: Option<Spanned<[i64; 2]>>,
    orientation: Spanned<String>,
    top_m: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMaterial {
    bend_rigidity_kes: Option<Spanned<f64>>,
    bend_warp_kes: Option<Spanned<f64>>,
    bend_weft_kes: Option<Spanned<f64>>,
    shear_rigidity_kes: Spanned<f64>,
    areal_density_gsm: Spanned<f64>,
    tensile_stiffness_n_m: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPin {
    rows: Spanned<Vec<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRod {
    rings: Spanned<i64>,
    fullness: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSim {
    duration_s: Option<Spanned<f64>>,
    preset: Option<Spanned<String>>,
    mode: Option<Spanned<String>>,
    frame_rate_hz: Option<Spanned<f64>>,
    seed: Option<Spanned<i64>>,
    damping_per_s: Option<Spanned<f64>>,
    substeps_per_s: Option<Spanned<f64>>,
    iterations: Option<Spanned<i64>>,
    stretch_sweeps: Option<Spanned<i64>>,
    along_solves: Option<Spanned<i64>>,
    across_solves: Option<Spanned<i64>>,
    bend_solves: Option<Spanned<i64>>,
    threads: Option<Spanned<i64>>,
    gravity_m_s2: Option<Spanned<f64>>,
    tethers: Option<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAir {
    density_kg_m3: Option<Spanned<f64>>,
    drag_coefficient: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWind {
    speed_m_s: Spanned<f64>,
    direction: Option<Spanned<[f64; 3]>>,
    gust_fraction: Option<Spanned<f64>>,
    gust_period_s: Option<Spanned<f64>>,
    window: Option<RawWindow>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWindow {
    x_min_m: Spanned<f64>,
    x_max_m: Spanned<f64>,
    y_min_m: Spanned<f64>,
    y_max_m: Spanned<f64>,
    spread_m: Option<Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCollide {
    wall_z_m: Option<Spanned<f64>>,
    floor_y_m: Option<Spanned<f64>>,
    thickness_m: Option<Spanned<f64>>,
    friction: Option<Spanned<f64>>,
}

/// How the cloth is placed at the start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Orientation {
    /// Lies flat in y = 0, length along +x, width along z (centred).
    Horizontal,
    /// Hangs from its first row at height `top_m`, length down −y, width along x (centred),
    /// in the plane z = 0.
    Hanging,
}

/// A curtain rod: rings pin the top row at equal spacing; the fabric is `fullness` times wider
/// than the rod span, so it starts gathered into alternating pleats between the rings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rod {
    pub rings: usize,
    /// Fabric width / rod span (≥ 1).
    pub fullness: f64,
}

/// What a run computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SimMode {
    /// The motion over `duration_s`, frame by frame (XPBD small steps).
    #[default]
    Dynamic,
    /// The static equilibrium under gravity (`solve_static`): wind, air and damping do not
    /// act on it; the result is written as the last frame.
    Static,
}

impl SimMode {
    pub fn name(self) -> &'static str {
        match self {
            SimMode::Dynamic => "dynamic",
            SimMode::Static => "static",
        }
    }
}

/// A breeze, as given in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindSpec {
    pub speed_m_s: f64,
    pub direction: DVec3,
    pub gust_fraction: f64,
    pub gust_period_s: f64,
    pub window: Option<WindowOpening>,
}

/// A parsed, valid scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub width_m: f64,
    pub length_m: f64,
    /// Explicit (across, along) vertex counts; `None` lets the preset choose from c.
    pub resolution: Option<[usize; 2]>,
    pub orientation: Orientation,
    /// Height of the first row when hanging, m.
    pub top_m: f64,
    pub material: Material,
    /// Rows held fixed (all their vertices).
    pub pin_rows: Vec<usize>,
    pub rod: Option<Rod>,
    pub duration_s: f64,
    pub preset: Preset,
    /// Dynamic motion (default) or the static equilibrium (`[sim] mode`).
    pub mode: SimMode,
    pub frame_rate_hz: f64,
    pub seed: u64,
    pub damping_per_s: f64,
    pub substeps_per_s: Option<f64>,
    pub iterations: Option<u32>,
    /// Extra stretch-only sweeps per substep (`None`: the preset's).
    pub stretch_sweeps: Option<u32>,
    /// Direct chain solves per substep along the columns and across the rows (`None`: the
    /// preset's; see `SolverSettings::along_solves`).
    pub along_solves: Option<u32>,
    pub across_solves: Option<u32>,
    /// Direct bending solves per substep (`None`: 1 where the preset's substep cap leaves the
    /// stiffest bending stencil unresolved, else the preset's; see
    /// `SolverSettings::bend_solves`).
    pub bend_solves: Option<u32>,
    /// Threads that step the cloth (0, the default: one per core); results do not depend on it.
    pub threads: u32,
    pub gravity_m_s2: f64,
    /// Long-range attachments to the pins (see `ClothModel::with_tethers`); `None`: on only
    /// where the solver makes no direct solves along the columns. With those solves the
    /// columns hold their length themselves, and a tether, which pulls its vertex straight
    /// at the pin, stretches the gathered top instead (the bundled curtain's worst gust strain
    /// 1.42 % with tethers, 0.99 % without).
    pub tethers: Option<bool>,
    pub air_density_kg_m3: f64,
    pub drag_coefficient: f64,
    pub wind: Option<WindSpec>,
    pub wall_z_m: Option<f64>,
    pub floor_y_m: Option<f64>,
    pub collision_thickness_m: f64,
    pub friction: f64,
}

/// The resolution a build used and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResolutionChoice {
    pub n_across: usize,
    pub n_along: usize,
    /// Bending length c of the softer direction, m.
    pub bending_length_m: f64,
    /// Largest edge length of the grid, m.
    pub edge_m: f64,
    /// The scene gave the resolution explicitly.
    pub explicit: bool,
    /// The preset's c-derived resolution was coarsened to stay under its vertex budget.
    pub limited_by_cost: bool,
}

/// A scene built for one preset: what `step` needs and where it starts.
#[derive(Debug, Clone, PartialEq)]
pub struct BuiltScene {
    pub params: ClothParams,
    pub state: ClothState,
    pub resolution: ResolutionChoice,
    pub preset: Preset,
}

/// What a run will cost, estimated before it starts from the grid, the substeps and the
/// solver's measured unit costs (one core, release build).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkEstimate {
    pub mode: SimMode,
    /// Dynamic: vertices × substeps over the run; static: multiply-adds of the banded
    /// factorisations over the expected Newton iterations.
    pub units: f64,
    /// Estimated wall time on one core, s.
    pub estimated_s: f64,
}

/// A run whose estimated cost exceeds the budget it was given.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "this run would take about {:.0} s ({}, estimated before starting) — over the budget of {budget_s:.0} s; coarsen the grid (a cheaper preset or a smaller `cloth.resolution`), shorten `sim.duration_s`, or raise the budget",
    estimate.estimated_s,
    describe_units(estimate)
)]
pub struct OverBudget {
    pub estimate: WorkEstimate,
    pub budget_s: f64,
}

fn describe_units(e: &WorkEstimate) -> String {
    match e.mode {
        SimMode::Dynamic => format!(
            "{:.2e} vertex-substeps at {:.0} ns each",
            e.units,
            e.estimated_s / e.units.max(1.0) * 1e9
        ),
        SimMode::Static => format!(
            "{:.2e} multiply-adds of banded factorisation at {:.1} ns each",
            e.units,
            WorkEstimate::STATIC_S_PER_UNIT * 1e9
        ),
    }
}

impl WorkEstimate {
    /// Seconds per vertex and substep on one core of a substep with one sweep and no chain
    /// solves (air, prediction, collisions, tethers and the scatter included), and what each
    /// further sweep, stretch-only sweep, chain solve of the stretch (along or across) and
    /// chain solve of the bending adds. Measured with `--example costs` (the fastest of 7
    /// interleaved rounds of 30 frames): on the bundled curtain at the standard preset 104,
    /// +49, +22, +12 / +10 and +21 ns; on the 64×64 bench sheet 98, +44, +22, +10 / +11 and
    /// +24 ns.
    pub const DYNAMIC_S_BASE: f64 = 104e-9;
    pub const DYNAMIC_S_PER_SWEEP: f64 = 48e-9;
    pub const DYNAMIC_S_PER_STRETCH_SWEEP: f64 = 22e-9;
    pub const DYNAMIC_S_PER_CHAIN_SOLVE: f64 = 11e-9;
    pub const DYNAMIC_S_PER_BEND_SOLVE: f64 = 23e-9;

    /// Seconds per vertex and substep of stepping with `solver` on one core.
    pub fn dynamic_s_per_vertex_substep(solver: &SolverSettings) -> f64 {
        Self::DYNAMIC_S_BASE
            + Self::DYNAMIC_S_PER_SWEEP * f64::from(solver.iterations.saturating_sub(1))
            + Self::DYNAMIC_S_PER_STRETCH_SWEEP * f64::from(solver.stretch_sweeps)
            + Self::DYNAMIC_S_PER_CHAIN_SOLVE
                * f64::from(solver.along_solves.saturating_add(solver.across_solves))
            + Self::DYNAMIC_S_PER_BEND_SOLVE * f64::from(solver.bend_solves)
    }
    /// Seconds per multiply-add of the banded Cholesky factorisation, assembly included
    /// (measured: 2.0 ns of user CPU time over the whole static refinement study).
    pub const STATIC_S_PER_UNIT: f64 = 2.0e-9;
    /// Newton iterations a static solve is expected to take (measured 15–39 on the
    /// refinement study).
    pub const STATIC_EXPECTED_ITERATIONS: f64 = 30.0;

    /// Ok when the estimate is within `budget_s`.
    pub fn check(self, budget_s: f64) -> Result<WorkEstimate, OverBudget> {
        if self.estimated_s > budget_s {
            Err(OverBudget {
                estimate: self,
                budget_s,
            })
        } else {
            Ok(self)
        }
    }
}

impl BuiltScene {
    /// h·ω of the stiffest bending stencil at the substep a frame of `frame_dt_s` gets. One
    /// Gauss–Seidel sweep per substep resolves the bending only where this is small; the
    /// presets aim at `bend_h_omega` (0.1 at the reference) up to their substep cap.
    pub fn bending_h_omega(&self, frame_dt_s: f64) -> f64 {
        let n = crate::solver::n_substeps(&self.params, frame_dt_s).max(1) as f64;
        self.params.model.max_bending_omega() * frame_dt_s / n
    }

    /// `Some(h·ω)` where the substep is coarser than the preset's aim for the bending (the
    /// substep cap binds, or `substeps_per_s` was set lower) and the bending is left to the
    /// sweep (`bend_solves = 0`, which a scene has to ask for there). Measured on the
    /// cantilever at the reference preset (aim 0.1) with the bending swept: 21 vertices along
    /// (resolved) +1.54° after 10 s, 31 (h·ω ≈ 0.2, capped) +1.71°, 61 (h·ω ≈ 0.8) +3.8° and
    /// still +3.7° after 40 s — less accurate than a coarser grid, so `lacelab simulate`
    /// warns; with the direct bending solves the same 61 vertices give +0.01°.
    pub fn unresolved_bending(&self, frame_dt_s: f64) -> Option<f64> {
        let h_omega = self.bending_h_omega(frame_dt_s);
        (self.params.solver.bend_solves == 0
            && h_omega > self.preset.settings().bend_h_omega * 1.01)
            .then_some(h_omega)
    }

    /// The cost of running this scene in `mode` for `duration_s` (dynamic) at frames of
    /// `frame_dt_s`, before any of it is done.
    pub fn work_estimate(&self, mode: SimMode, duration_s: f64, frame_dt_s: f64) -> WorkEstimate {
        let n_vertices = self.params.model.inv_mass.len() as f64;
        match mode {
            SimMode::Dynamic => {
                let frames = (duration_s / frame_dt_s).round().max(0.0);
                let substeps = crate::solver::n_substeps(&self.params, frame_dt_s) as f64;
                let units = n_vertices * substeps * frames;
                WorkEstimate {
                    mode,
                    units,
                    estimated_s: units
                        * WorkEstimate::dynamic_s_per_vertex_substep(&self.params.solver),
                }
            }
            SimMode::Static => {
                let grid = &self.params.model.grid;
                // The factorised band: two rows (or columns) of vertices, three unknowns each.
                let b = 3.0 * (2 * grid.n_across.min(grid.n_along)) as f64 + 2.0;
                let units =
                    WorkEstimate::STATIC_EXPECTED_ITERATIONS * 3.0 * n_vertices * b * b / 2.0;
                WorkEstimate {
                    mode,
                    units,
                    estimated_s: units * WorkEstimate::STATIC_S_PER_UNIT,
                }
            }
        }
    }
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn line(&self, offset: usize) -> usize {
        1 + self.text[..offset.min(self.text.len())]
            .bytes()
            .filter(|&b| b == b'\n')
            .count()
    }

    fn invalid<T>(
        &self,
        span: std::ops::Range<usize>,
        field: &str,
        reason: &str,
    ) -> Result<T, SceneError> {
        Err(SceneError::Invalid {
            file: self.file.to_owned(),
            line: self.line(span.start),
            field: field.to_owned(),
            reason: reason.to_owned(),
        })
    }

    /// A finite number in [lo, hi].
    fn range(&self, v: &Spanned<f64>, field: &str, lo: f64, hi: f64) -> Result<f64, SceneError> {
        let x = *v.get_ref();
        if !x.is_finite() || x < lo || x > hi {
            return self.invalid(
                v.span(),
                field,
                &format!("must be in [{lo}, {hi}], got {x}"),
            );
        }
        Ok(x)
    }

    fn opt_range(
        &self,
        v: &Option<Spanned<f64>>,
        field: &str,
        lo: f64,
        hi: f64,
        default: f64,
    ) -> Result<f64, SceneError> {
        v.as_ref()
            .map_or(Ok(default), |v| self.range(v, field, lo, hi))
    }
}

impl Scene {
    /// Reads and parses a scene file.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            file: file.clone(),
            source,
        })?;
        Scene::from_toml_str(&text, &file)
    }

    /// Parses scene TOML; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Scene, SceneError> {
        let ctx = Ctx { file, text };
        let raw: RawScene = toml::from_str(text).map_err(|e| SceneError::Syntax {
            file: file.to_owned(),
            line: e.span().map_or(1, |s| ctx.line(s.start)),
            message: e.message().to_owned(),
        })?;
        let c = &raw.cloth;
        let width_m = ctx.range(&c.width_m, "cloth.width_m", 1e-3, 100.0)?;
        let length_m = ctx.range(&c.length_m, "cloth.length_m", 1e-3, 100.0)?;
        let resolution = match &c.resolution {
            Some(r) => {
                let [a, b] = *r.get_ref();
                if !(2..=2000).contains(&a) || !(2..=2000).contains(&b) {
                    return ctx.invalid(
                        r.span(),
                        "cloth.resolution",
                        "needs 2…2000 vertices across and along",
                    );
                }
                Some([a as usize, b as usize])
            }
            None => None,
        };
        let orientation = match c.orientation.get_ref().as_str() {
            "horizontal" => Orientation::Horizontal,
            "hanging" => Orientation::Hanging,
            other => {
                return ctx.invalid(
                    c.orientation.span(),
                    "cloth.orientation",
                    &format!("must be \"horizontal\" or \"hanging\", got \"{other}\""),
                );
            }
        };
        let top_m = match &c.top_m {
            Some(t) => ctx.range(t, "cloth.top_m", -100.0, 100.0)?,
            None => length_m,
        };

        let m = &raw.material;
        let bend_kes = |v: &Spanned<f64>, field: &str| ctx.range(v, field, 1e-5, 1e3);
        let (warp, weft) = match (&m.bend_rigidity_kes, &m.bend_warp_kes, &m.bend_weft_kes) {
            (Some(b), None, None) => {
                let b = bend_kes(b, "material.bend_rigidity_kes")?;
                (b, b)
            }
            (None, Some(w), Some(f)) => (
                bend_kes(w, "material.bend_warp_kes")?,
                bend_kes(f, "material.bend_weft_kes")?,
            ),
            (Some(b), _, _) => {
                return ctx.invalid(
                    b.span(),
                    "material.bend_rigidity_kes",
                    "give either it or bend_warp_kes and bend_weft_kes, not both",
                );
            }
            (None, Some(w), None) => {
                return ctx.invalid(
                    w.span(),
                    "material.bend_weft_kes",
                    "is missing (bend_warp_kes needs it)",
                );
            }
            (None, None, Some(f)) => {
                return ctx.invalid(
                    f.span(),
                    "material.bend_warp_kes",
                    "is missing (bend_weft_kes needs it)",
                );
            }
            (None, None, None) => {
                return ctx.invalid(
                    0..0,
                    "material.bend_rigidity_kes",
                    "is missing (or give bend_warp_kes and bend_weft_kes)",
                );
            }
        };
        let kes = KesValues {
            bend_warp: warp,
            bend_weft: weft,
            shear: ctx.range(
                &m.shear_rigidity_kes,
                "material.shear_rigidity_kes",
                1e-4,
                1e3,
            )?,
            bend_hysteresis: None,
            shear_hysteresis: None,
            weight_mg_cm2: ctx.range(
                &m.areal_density_gsm,
                "material.areal_density_gsm",
                0.1,
                1e4,
            )? / 10.0,
        };
        let material = Material {
            // Warp runs along the length (the drop of a curtain).
            bend_along_nm: kes.bend_warp * BEND_KES_TO_NM,
            bend_across_nm: kes.bend_weft * BEND_KES_TO_NM,
            shear_n_m: kes.shear * SHEAR_KES_TO_N_M_RAD,
            areal_density_kg_m2: kes.areal_density_kg_m2(),
            tensile_n_m: ctx.opt_range(
                &m.tensile_stiffness_n_m,
                "material.tensile_stiffness_n_m",
                1.0,
                1e9,
                Material::DEFAULT_TENSILE_N_M,
            )?,
        };

        let rod = match &raw.rod {
            Some(r) => {
                if orientation != Orientation::Hanging {
                    return ctx.invalid(
                        r.rings.span(),
                        "rod.rings",
                        "a rod needs cloth.orientation = \"hanging\"",
                    );
                }
                let rings = *r.rings.get_ref();
                if !(2..=500).contains(&rings) {
                    return ctx.invalid(r.rings.span(), "rod.rings", "must be 2…500");
                }
                Some(Rod {
                    rings: rings as usize,
                    fullness: ctx.range(&r.fullness, "rod.fullness", 1.0, 4.0)?,
                })
            }
            None => None,
        };
        let pin_rows = match &raw.pin {
            Some(p) => {
                let mut rows = Vec::new();
                for &r in p.rows.get_ref() {
                    if r < 0 {
                        return ctx.invalid(p.rows.span(), "pin.rows", "rows are counted from 0");
                    }
                    rows.push(r as usize);
                }
                if let Some([_, along]) = resolution
                    && let Some(bad) = rows.iter().find(|&&r| r >= along)
                {
                    return ctx.invalid(
                        p.rows.span(),
                        "pin.rows",
                        &format!("row {bad} is past the last row {}", along - 1),
                    );
                }
                rows
            }
            None => Vec::new(),
        };

        let default_sim = RawSim {
            duration_s: None,
            preset: None,
            mode: None,
            frame_rate_hz: None,
            seed: None,
            damping_per_s: None,
            substeps_per_s: None,
            iterations: None,
            stretch_sweeps: None,
            along_solves: None,
            across_solves: None,
            bend_solves: None,
            threads: None,
            gravity_m_s2: None,
            tethers: None,
        };
        let s = raw.sim.as_ref().unwrap_or(&default_sim);
        let preset = match &s.preset {
            Some(p) => p
                .get_ref()
                .parse()
                .or_else(|e: crate::preset::UnknownPreset| {
                    ctx.invalid(p.span(), "sim.preset", &e.to_string())
                })?,
            None => Preset::Standard,
        };
        let mode = match &s.mode {
            Some(m) => match m.get_ref().as_str() {
                "dynamic" => SimMode::Dynamic,
                "static" => SimMode::Static,
                other => {
                    return ctx.invalid(
                        m.span(),
                        "sim.mode",
                        &format!("must be \"dynamic\" or \"static\", got \"{other}\""),
                    );
                }
            },
            None => SimMode::Dynamic,
        };
        let seed = match &s.seed {
            Some(v) if *v.get_ref() < 0 => return ctx.invalid(v.span(), "sim.seed", "must be ≥ 0"),
            Some(v) => *v.get_ref() as u64,
            None => 0,
        };
        let iterations = match &s.iterations {
            Some(v) if !(1..=1000).contains(v.get_ref()) => {
                return ctx.invalid(v.span(), "sim.iterations", "must be 1…1000");
            }
            Some(v) => Some(*v.get_ref() as u32),
            None => None,
        };
        let stretch_sweeps = match &s.stretch_sweeps {
            Some(v) if !(0..=100).contains(v.get_ref()) => {
                return ctx.invalid(v.span(), "sim.stretch_sweeps", "must be 0…100");
            }
            Some(v) => Some(*v.get_ref() as u32),
            None => None,
        };
        let solves = |v: &Option<Spanned<i64>>, key: &str| match v {
            Some(v) if !(0..=100).contains(v.get_ref()) => {
                ctx.invalid(v.span(), key, "must be 0…100")
            }
            Some(v) => Ok(Some(*v.get_ref() as u32)),
            None => Ok(None),
        };
        let along_solves = solves(&s.along_solves, "sim.along_solves")?;
        let across_solves = solves(&s.across_solves, "sim.across_solves")?;
        let bend_solves = solves(&s.bend_solves, "sim.bend_solves")?;
        let threads = match &s.threads {
            Some(v) if !(0..=1024).contains(v.get_ref()) => {
                return ctx.invalid(v.span(), "sim.threads", "must be 0…1024 (0: one per core)");
            }
            Some(v) => *v.get_ref() as u32,
            None => 0,
        };

        let default_air = RawAir {
            density_kg_m3: None,
            drag_coefficient: None,
        };
        let a = raw.air.as_ref().unwrap_or(&default_air);
        let wind = match &raw.wind {
            Some(w) => {
                let direction = match &w.direction {
                    Some(d) => {
                        let v = DVec3::from_array(*d.get_ref());
                        if !v.is_finite() || v.length() < 1e-9 {
                            return ctx.invalid(
                                d.span(),
                                "wind.direction",
                                "must be a non-zero finite vector",
                            );
                        }
                        v.normalize()
                    }
                    None => DVec3::Z,
                };
                let window = match &w.window {
                    Some(o) => {
                        let x_min_m =
                            ctx.range(&o.x_min_m, "wind.window.x_min_m", -100.0, 100.0)?;
                        let x_max_m =
                            ctx.range(&o.x_max_m, "wind.window.x_max_m", x_min_m, 100.0)?;
                        let y_min_m =
                            ctx.range(&o.y_min_m, "wind.window.y_min_m", -100.0, 100.0)?;
                        let y_max_m =
                            ctx.range(&o.y_max_m, "wind.window.y_max_m", y_min_m, 100.0)?;
                        let spread_m =
                            ctx.opt_range(&o.spread_m, "wind.window.spread_m", 0.0, 100.0, 0.3)?;
                        Some(WindowOpening {
                            x_min_m,
                            x_max_m,
                            y_min_m,
                            y_max_m,
                            spread_m,
                        })
                    }
                    None => None,
                };
                Some(WindSpec {
                    speed_m_s: ctx.range(&w.speed_m_s, "wind.speed_m_s", 0.0, 50.0)?,
                    direction,
                    gust_fraction: ctx.opt_range(
                        &w.gust_fraction,
                        "wind.gust_fraction",
                        0.0,
                        2.0,
                        0.4,
                    )?,
                    gust_period_s: ctx.opt_range(
                        &w.gust_period_s,
                        "wind.gust_period_s",
                        0.05,
                        1000.0,
                        3.0,
                    )?,
                    window,
                })
            }
            None => None,
        };
        let default_collide = RawCollide {
            wall_z_m: None,
            floor_y_m: None,
            thickness_m: None,
            friction: None,
        };
        let k = raw.collide.as_ref().unwrap_or(&default_collide);
        let wall_z_m = k
            .wall_z_m
            .as_ref()
            .map(|v| ctx.range(v, "collide.wall_z_m", -100.0, 100.0))
            .transpose()?;
        let floor_y_m = k
            .floor_y_m
            .as_ref()
            .map(|v| ctx.range(v, "collide.floor_y_m", -100.0, 100.0))
            .transpose()?;

        Ok(Scene {
            width_m,
            length_m,
            resolution,
            orientation,
            top_m,
            material,
            pin_rows,
            rod,
            duration_s: ctx.opt_range(&s.duration_s, "sim.duration_s", 0.0, 1e5, 5.0)?,
            preset,
            mode,
            frame_rate_hz: ctx.opt_range(
                &s.frame_rate_hz,
                "sim.frame_rate_hz",
                1.0,
                10_000.0,
                30.0,
            )?,
            seed,
            damping_per_s: ctx.opt_range(&s.damping_per_s, "sim.damping_per_s", 0.0, 1e4, 0.1)?,
            substeps_per_s: s
                .substeps_per_s
                .as_ref()
                .map(|v| ctx.range(v, "sim.substeps_per_s", 10.0, 1e7))
                .transpose()?,
            iterations,
            stretch_sweeps,
            along_solves,
            across_solves,
            bend_solves,
            threads,
            gravity_m_s2: ctx.opt_range(
                &s.gravity_m_s2,
                "sim.gravity_m_s2",
                0.0,
                1000.0,
                9.80665,
            )?,
            tethers: s.tethers,
            air_density_kg_m3: ctx.opt_range(
                &a.density_kg_m3,
                "air.density_kg_m3",
                0.0,
                100.0,
                1.2,
            )?,
            drag_coefficient: ctx.opt_range(
                &a.drag_coefficient,
                "air.drag_coefficient",
                0.0,
                10.0,
                1.0,
            )?,
            wind,
            wall_z_m,
            floor_y_m,
            collision_thickness_m: ctx.opt_range(
                &k.thickness_m,
                "collide.thickness_m",
                0.0,
                1.0,
                0.002,
            )?,
            friction: ctx.opt_range(&k.friction, "collide.friction", 0.0, 10.0, 0.3)?,
        })
    }

    /// Chooses the grid for `preset`: the scene's explicit resolution, or edges of
    /// `edge_per_bending_length × c` within the preset's vertex budget (with rings, the columns
    /// are rounded so every ring sits on a vertex).
    pub fn resolution_for(&self, preset: Preset) -> ResolutionChoice {
        let c = self.material.bending_length_m(self.gravity_m_s2.max(1e-9));
        let settings = preset.settings();
        let (n_across, n_along, limited_by_cost, explicit) = match self.resolution {
            Some([a, b]) => (a, b, false, true),
            None => {
                let mut edge = settings.edge_per_bending_length * c;
                let count = |edge: f64| {
                    let a = (self.width_m / edge).ceil() as usize + 1;
                    let b = (self.length_m / edge).ceil() as usize + 1;
                    (a.max(2), b.max(2))
                };
                let (a, b) = count(edge);
                let mut limited = false;
                if a * b > settings.max_vertices {
                    edge *= ((a * b) as f64 / settings.max_vertices as f64).sqrt();
                    limited = true;
                }
                let (mut a, mut b) = count(edge);
                while a * b > settings.max_vertices && a > 2 && b > 2 {
                    edge *= 1.02;
                    (a, b) = count(edge);
                }
                if let Some(rod) = self.rod {
                    let spans = rod.rings - 1;
                    a = (a - 1).div_ceil(spans) * spans + 1;
                }
                (a, b, limited, false)
            }
        };
        let edge_m =
            (self.width_m / (n_across - 1) as f64).max(self.length_m / (n_along - 1) as f64);
        ResolutionChoice {
            n_across,
            n_along,
            bending_length_m: c,
            edge_m,
            explicit,
            limited_by_cost,
        }
    }

    /// Builds the model, environment, solver settings and initial state for `preset`.
    pub fn build(&self, preset: Preset) -> Result<BuiltScene, SceneError> {
        let resolution = self.resolution_for(preset);
        let grid = Grid {
            n_across: resolution.n_across,
            n_along: resolution.n_along,
            width_m: self.width_m,
            length_m: self.length_m,
        };
        let n = grid.n_vertices();
        let mut pinned = vec![false; n];
        for &row in &self.pin_rows {
            if row >= grid.n_along {
                return Err(SceneError::Invalid {
                    file: String::new(),
                    line: 0,
                    field: "pin.rows".into(),
                    reason: format!(
                        "row {row} is past the last row {} at this resolution",
                        grid.n_along - 1
                    ),
                });
            }
            for col in 0..grid.n_across {
                pinned[grid.index(row, col)] = true;
            }
        }
        let positions = match (self.orientation, self.rod) {
            (Orientation::Horizontal, _) => (0..n)
                .map(|i| {
                    let (u, v) = grid.material_uv(i);
                    DVec3::new(v, 0.0, u - 0.5 * self.width_m)
                })
                .collect(),
            (Orientation::Hanging, None) => (0..n)
                .map(|i| {
                    let (u, v) = grid.material_uv(i);
                    DVec3::new(u - 0.5 * self.width_m, self.top_m - v, 0.0)
                })
                .collect(),
            (Orientation::Hanging, Some(rod)) => {
                let profile = pleat_profile(&grid, rod);
                let cols_per_span = (grid.n_across - 1) / (rod.rings - 1);
                for col in (0..grid.n_across).step_by(cols_per_span) {
                    pinned[grid.index(0, col)] = true;
                }
                (0..n)
                    .map(|i| {
                        let (x, z) = profile[i % grid.n_across];
                        let (_, v) = grid.material_uv(i);
                        DVec3::new(x, self.top_m - v, z)
                    })
                    .collect()
            }
        };
        let mut model = ClothModel::new(grid, self.material, &pinned);
        let settings = preset.settings();
        let along_solves = self.along_solves.unwrap_or(settings.along_solves);
        if self.tethers.unwrap_or(along_solves == 0) {
            model = model.with_tethers();
        }
        let mut colliders = Vec::new();
        if let Some(z) = self.wall_z_m {
            colliders.push(Plane {
                point: DVec3::new(0.0, 0.0, z),
                normal: DVec3::Z,
            });
        }
        if let Some(y) = self.floor_y_m {
            colliders.push(Plane {
                point: DVec3::new(0.0, y, 0.0),
                normal: DVec3::Y,
            });
        }
        let environment = Environment {
            gravity_m_s2: DVec3::new(0.0, -self.gravity_m_s2, 0.0),
            damping_per_s: self.damping_per_s,
            air_density_kg_m3: self.air_density_kg_m3,
            drag_coefficient: self.drag_coefficient,
            wind: self.wind.map(|w| {
                Wind::new(
                    w.direction,
                    w.speed_m_s,
                    w.gust_fraction,
                    w.gust_period_s,
                    w.window,
                    self.seed,
                )
            }),
            colliders,
            collision_thickness_m: self.collision_thickness_m,
            friction: self.friction,
        };
        let resolving = model.max_bending_omega() / settings.bend_h_omega;
        let substeps_per_s = self.substeps_per_s.unwrap_or_else(|| {
            resolving
                .clamp(settings.min_substeps_per_s, settings.max_substeps_per_s)
                .ceil()
        });
        // Where the substep does not resolve the stiffest bending stencil (the cap binds, or a
        // scene sets fewer substeps), the bending is solved directly instead of swept.
        let bend_solves = self.bend_solves.unwrap_or(
            settings
                .bend_solves
                .max(u32::from(substeps_per_s < resolving / 1.01)),
        );
        let solver = SolverSettings {
            substeps_per_s,
            iterations: self.iterations.unwrap_or(settings.iterations),
            stretch_sweeps: self.stretch_sweeps.unwrap_or(settings.stretch_sweeps),
            along_solves,
            across_solves: self.across_solves.unwrap_or(settings.across_solves),
            bend_solves,
            threads: self.threads,
        };
        let state = ClothState::at_rest(positions, &model);
        Ok(BuiltScene {
            params: ClothParams {
                model,
                environment,
                solver,
            },
            state,
            resolution,
            preset,
        })
    }
}

/// The top edge gathered onto the rod: between neighbouring rings the fabric follows a half
/// sine z = ±A·sin(πt) (alternating front/back) whose arc length equals the fabric between
/// them. Returns (x, z) per column, x centred on the rod.
fn pleat_profile(grid: &Grid, rod: Rod) -> Vec<(f64, f64)> {
    let spans = rod.rings - 1;
    let cols_per_span = (grid.n_across - 1) / spans;
    let rod_span = grid.width_m / rod.fullness;
    let s = rod_span / spans as f64;
    let fabric = grid.width_m / spans as f64;
    const N: usize = 256;
    let arc = |a: f64| -> Vec<f64> {
        // Cumulative arc length at t = k/N (midpoint rule per interval).
        let mut acc = vec![0.0; N + 1];
        for k in 0..N {
            let t = (k as f64 + 0.5) / N as f64;
            let dz = a * std::f64::consts::PI * (std::f64::consts::PI * t).cos();
            acc[k + 1] = acc[k] + (s * s + dz * dz).sqrt() / N as f64;
        }
        acc
    };
    // Bisection for the amplitude whose arc length is the fabric width of a span.
    let (mut lo, mut hi) = (0.0, fabric);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if arc(mid)[N] < fabric {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let amplitude = 0.5 * (lo + hi);
    let table = arc(amplitude);
    let scale = fabric / table[N];
    (0..grid.n_across)
        .map(|col| {
            let span = (col / cols_per_span).min(spans - 1);
            let local = (col - span * cols_per_span) as f64 / cols_per_span as f64 * fabric;
            // Invert the arc-length table by linear interpolation.
            let k = table.partition_point(|&l| l * scale < local).clamp(1, N);
            let (l0, l1) = (table[k - 1] * scale, table[k] * scale);
            let frac = if l1 > l0 {
                (local - l0) / (l1 - l0)
            } else {
                0.0
            };
            let t = ((k - 1) as f64 + frac) / N as f64;
            let sign = if span.is_multiple_of(2) { 1.0 } else { -1.0 };
            let x = -0.5 * rod_span + (span as f64 + t) * s;
            (x, sign * amplitude * (std::f64::consts::PI * t).sin())
        })
        .collect()
}
