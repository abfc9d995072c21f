//! Measurements against exact mechanics (docs/reference-values.md, "Cloth"): the cantilever
//! elastica, the hanging sheet's stretch and the hanging chain's swing. The tests assert them;
//! `examples/calibrate.rs` prints them per preset.

use glam::DVec3;

use crate::preset::Preset;
use crate::scene::{BuiltScene, Scene};
use crate::solver::step;
use crate::statics::{StaticReport, StaticSettings, solve_static};

/// Exact inextensible-elastica cantilever: (l/c, chord angle below horizontal in degrees).
pub const CANTILEVER_EXACT_DEG: [(f64, f64); 9] = [
    (0.5, 0.895),
    (1.0, 7.100),
    (1.5, 22.176),
    (1.8, 33.906),
    (2.0, 41.487),
    (2.2, 48.334),
    (2.5, 56.892),
    (3.0, 66.959),
    (4.0, 77.191),
];

/// Zeros of J₀ used for the hanging chain's modes.
pub const BESSEL_J0_ZEROS: [f64; 2] = [2.404_825_557_695_773, 5.520_078_110_286_311];

fn build(toml: &str, preset: Preset) -> BuiltScene {
    let scene = Scene::from_toml_str(toml, "validation").expect("validation scenes are valid");
    scene.build(preset).expect("validation scenes build")
}

fn run(built: &mut BuiltScene, duration_s: f64, frame_dt_s: f64) {
    let frames = (duration_s / frame_dt_s).round() as usize;
    for _ in 0..frames {
        step(&mut built.state, &built.params, frame_dt_s);
    }
}

/// The cantilever strip of the issue (2.5 cm wide, 100 g/m², clamped by rows 0 and 1) with B
/// chosen so that the overhang l (from the clamp edge, row 1, to the tip) is `l_over_c`
/// bending lengths; settled under heavy viscous damping (which does not change the
/// equilibrium). Returns the chord angle below horizontal in degrees and the vertices along.
pub fn cantilever_chord_angle_deg(l_over_c: f64, preset: Preset) -> (f64, usize) {
    let length_m: f64 = 0.06;
    let areal = 0.1;
    let g = 9.80665;
    // The preset's resolution depends on c, and the overhang on the resolution (l = L − dv):
    // iterate to the fixed point (converges in a few rounds).
    let mut overhang = length_m;
    let mut toml = String::new();
    for _ in 0..6 {
        let c = overhang / l_over_c;
        let bend_kes = areal * g * c.powi(3) / crate::kes::BEND_KES_TO_NM;
        toml = format!(
            "[cloth]\nwidth_m = 0.025\nlength_m = {length_m}\norientation = \"horizontal\"\n\
             [material]\nbend_rigidity_kes = {bend_kes}\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n\
             [pin]\nrows = [0, 1]\n[sim]\nduration_s = 3.0\ndamping_per_s = 15.0\n[air]\ndrag_coefficient = 0.0\n"
        );
        let scene = Scene::from_toml_str(&toml, "cantilever").expect("valid");
        let r = scene.resolution_for(preset);
        overhang = length_m - length_m / (r.n_along - 1) as f64;
    }
    let mut built = build(&toml, preset);
    run(&mut built, 3.0, 1.0 / 30.0);
    let grid = &built.params.model.grid;
    let mid = |row: usize| -> DVec3 {
        (0..grid.n_across)
            .map(|col| built.state.positions[grid.index(row, col)])
            .sum::<DVec3>()
            / grid.n_across as f64
    };
    let d = mid(grid.n_along - 1) - mid(1);
    ((-d.y).atan2(d.x).to_degrees(), grid.n_along)
}

/// The exact chord angle for a tabulated l/c, degrees.
pub fn cantilever_exact_deg(l_over_c: f64) -> Option<f64> {
    CANTILEVER_EXACT_DEG
        .iter()
        .find(|(lc, _)| *lc == l_over_c)
        .map(|&(_, deg)| deg)
}

/// One static cantilever solve of the refinement study.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StaticCantilever {
    /// Chord angle below horizontal from the clamp edge to the tip (mid-width), degrees.
    pub chord_angle_deg: f64,
    /// Edge length along the strip over the bending length c.
    pub edge_per_c: f64,
    pub n_across: usize,
    pub n_along: usize,
    pub report: StaticReport,
}

/// The cantilever of the refinement study: a strip of the lace-like fabric (B = 0.02
/// gf·cm²/cm, W = 60 g/m², so c = 1.49 cm), `width_m` wide, clamped flat by its first two
/// rows with an overhang of `l_over_c`·c, at edges of about `edge_per_c`·c in both directions
/// (the overhang is a whole number of edges, so the edge used is reported), solved for its
/// static equilibrium at the reference preset (`[sim] mode = "static"`). The elastica is per
/// unit width, so the width changes the cost and not the exact answer.
pub fn cantilever_static(l_over_c: f64, edge_per_c: f64, width_m: f64) -> StaticCantilever {
    let (mut built, c) = refinement_cantilever(l_over_c, edge_per_c, width_m, "static");
    let report = solve_static(&mut built.state, &built.params, &StaticSettings::default());
    let grid = &built.params.model.grid;
    StaticCantilever {
        chord_angle_deg: strip_chord_angle_deg(&built),
        edge_per_c: grid.length_m / (grid.n_along - 1) as f64 / c,
        n_across: grid.n_across,
        n_along: grid.n_along,
        report,
    }
}

/// The refinement study's cantilever (as [`cantilever_static`]) run dynamically at the
/// reference preset under heavy viscous damping (15/s, which does not change the equilibrium)
/// for `duration_s`. Returns the chord angle in degrees and the built scene's solver settings
/// (where the substep cap binds, the preset solves the bending directly).
pub fn cantilever_dynamic(
    l_over_c: f64,
    edge_per_c: f64,
    width_m: f64,
    duration_s: f64,
) -> (f64, crate::model::SolverSettings) {
    let (mut built, _) = refinement_cantilever(l_over_c, edge_per_c, width_m, "dynamic");
    run(&mut built, duration_s, 1.0 / 30.0);
    (strip_chord_angle_deg(&built), built.params.solver)
}

/// The refinement cantilever in `mode`, and the bending length c in metres.
fn refinement_cantilever(
    l_over_c: f64,
    edge_per_c: f64,
    width_m: f64,
    mode: &str,
) -> (BuiltScene, f64) {
    let (bend_kes, gsm) = (0.02, 60.0);
    let c = (bend_kes * crate::kes::BEND_KES_TO_NM / (gsm * 1e-3 * 9.80665)).cbrt();
    let overhang = l_over_c * c;
    let segments = (l_over_c / edge_per_c).round().max(1.0);
    let dv = overhang / segments;
    let n_along = segments as usize + 2;
    let n_across = ((width_m / dv).round() as usize + 1).max(2);
    let toml = format!(
        "[cloth]\nwidth_m = {width_m}\nlength_m = {}\nresolution = [{n_across}, {n_along}]\n\
         orientation = \"horizontal\"\n[material]\nbend_rigidity_kes = {bend_kes}\n\
         shear_rigidity_kes = 0.3\nareal_density_gsm = {gsm}\n[pin]\nrows = [0, 1]\n\
         [sim]\nmode = \"{mode}\"\npreset = \"reference\"\ndamping_per_s = 15.0\n\
         [air]\ndrag_coefficient = 0.0\n",
        overhang + dv
    );
    (build(&toml, Preset::Reference), c)
}

/// Chord angle below horizontal from the clamp edge (row 1) to the tip, mid-width, degrees.
fn strip_chord_angle_deg(built: &BuiltScene) -> f64 {
    let grid = &built.params.model.grid;
    let mid = |row: usize| -> DVec3 {
        (0..grid.n_across)
            .map(|col| built.state.positions[grid.index(row, col)])
            .sum::<DVec3>()
            / grid.n_across as f64
    };
    let d = mid(grid.n_along - 1) - mid(1);
    (-d.y).atan2(d.x).to_degrees()
}

/// Hanging-sheet stretch: a 0.3 m wide, 0.5 m long sheet (100 g/m², soft tensile stiffness
/// `tensile_n_m`, long-range attachments on or off, almost no shear stiffness: the shear
/// diagonals would carry part of the load, which the closed form leaves out) hangs from its
/// first row and settles. Returns (measured total stretch of the
/// middle column, exact w·g·L²/(2Y)) in metres.
pub fn hanging_stretch_m(tensile_n_m: f64, tethers: bool, preset: Preset) -> (f64, f64) {
    let length_m = 0.5;
    let toml = format!(
        "[cloth]\nwidth_m = 0.3\nlength_m = {length_m}\nresolution = [7, 21]\norientation = \"hanging\"\n\
         [material]\nbend_rigidity_kes = 0.05\nshear_rigidity_kes = 1e-4\nareal_density_gsm = 100.0\n\
         tensile_stiffness_n_m = {tensile_n_m}\n[pin]\nrows = [0]\n[sim]\ndamping_per_s = 10.0\ntethers = {tethers}\n[air]\ndrag_coefficient = 0.0\n"
    );
    let mut built = build(&toml, preset);
    run(&mut built, 2.0, 1.0 / 30.0);
    let grid = &built.params.model.grid;
    let col = grid.n_across / 2;
    let x = &built.state.positions;
    let total: f64 = (0..grid.n_along - 1)
        .map(|r| (x[grid.index(r + 1, col)] - x[grid.index(r, col)]).length())
        .sum();
    let exact = 0.1 * 9.80665 * length_m * length_m / (2.0 * tensile_n_m);
    (total - length_m, exact)
}

/// J₀ by its power series (ample for |x| ≤ 6 in f64).
pub fn bessel_j0(x: f64) -> f64 {
    let q = -0.25 * x * x;
    let mut term = 1.0;
    let mut sum = 1.0;
    for k in 1..60 {
        term *= q / (k * k) as f64;
        sum += term;
        if term.abs() < 1e-17 * sum.abs() {
            break;
        }
    }
    sum
}

/// A swing of the bending-free hanging chain, measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainSwing {
    /// Measured frequency of the mode, Hz.
    pub frequency_hz: f64,
    /// Exact chain frequency (j₀,n/2)·√(g/L)/(2π), Hz.
    pub exact_hz: f64,
    /// Mean logarithmic decrement per period (numerical damping; 0 for none).
    pub log_decrement: f64,
}

/// Swings a 1 m bending-free strip (2 cm wide, `n_along` vertices) from the shape of chain mode
/// `mode` (1 or 2) with 5 mm amplitude, no air and no damping, and measures the modal
/// coordinate's frequency (zero crossings) and decay (successive peaks).
pub fn chain_swing(mode: usize, n_along: usize, preset: Preset) -> ChainSwing {
    let length_m = 1.0;
    let toml = format!(
        "[cloth]\nwidth_m = 0.02\nlength_m = {length_m}\nresolution = [2, {n_along}]\norientation = \"hanging\"\n\
         top_m = 1.0\n[material]\nbend_rigidity_kes = 1e-5\nshear_rigidity_kes = 0.5\nareal_density_gsm = 100.0\n\
         [pin]\nrows = [0]\n[sim]\ndamping_per_s = 0.0\n[air]\ndrag_coefficient = 0.0\n"
    );
    let mut built = build(&toml, preset);
    let j = BESSEL_J0_ZEROS[mode - 1];
    let g = 9.80665;
    let grid = built.params.model.grid.clone();
    // Mode shape u(s) = J₀(j·√(s/L)), s measured up from the free end; 0 at the pin.
    let shape: Vec<f64> = (0..grid.n_vertices())
        .map(|i| {
            let (_, v) = grid.material_uv(i);
            bessel_j0(j * ((length_m - v).max(0.0) / length_m).sqrt())
        })
        .collect();
    let amplitude = 0.005;
    for (i, p) in built.state.positions.iter_mut().enumerate() {
        if !built.params.model.is_pinned(i) {
            p.z = amplitude * shape[i];
        }
    }
    let mass = built.params.model.mass_kg.clone();
    let modal = |positions: &[DVec3]| -> f64 {
        positions
            .iter()
            .zip(&shape)
            .zip(&mass)
            .map(|((p, s), m)| m * s * p.z)
            .sum()
    };
    let exact_hz = 0.5 * j * (g / length_m).sqrt() / std::f64::consts::TAU;
    let frame_dt = 1.0 / 240.0;
    let periods = 6.0;
    let frames = (periods / exact_hz / frame_dt).ceil() as usize;
    let mut samples = Vec::with_capacity(frames + 1);
    samples.push(modal(&built.state.positions));
    for _ in 0..frames {
        step(&mut built.state, &built.params, frame_dt);
        samples.push(modal(&built.state.positions));
    }
    // Zero crossings with linear interpolation.
    let mut crossings = Vec::new();
    for k in 1..samples.len() {
        let (a, b) = (samples[k - 1], samples[k]);
        if a != b && (a <= 0.0) != (b <= 0.0) {
            crossings.push((k - 1) as f64 * frame_dt + a / (a - b) * frame_dt);
        }
    }
    let frequency_hz = if crossings.len() >= 3 {
        let half_periods = (crossings.len() - 1) as f64;
        0.5 * half_periods / (crossings[crossings.len() - 1] - crossings[0])
    } else {
        f64::NAN
    };
    // Peaks: the largest |q| between consecutive crossings; decrement between peaks a period apart.
    let mut peaks = Vec::new();
    let mut start = 0usize;
    for c in &crossings {
        let end = ((c / frame_dt).floor() as usize).min(samples.len() - 1);
        if end > start {
            let peak = samples[start..=end]
                .iter()
                .fold(0.0f64, |m, q| m.max(q.abs()));
            peaks.push(peak);
        }
        start = end + 1;
    }
    let decrements: Vec<f64> = peaks.windows(3).map(|w| (w[0] / w[2]).ln()).collect();
    let log_decrement = if decrements.is_empty() {
        f64::NAN
    } else {
        decrements.iter().sum::<f64>() / decrements.len() as f64
    };
    ChainSwing {
        frequency_hz,
        exact_hz,
        log_decrement,
    }
}

/// The stretch of a whole run: the worst relative edge strain of any frame and the mean over
/// frames of the per-frame rms strain (`stretch_residual` after every frame).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StrainOverRun {
    pub frames: usize,
    /// Largest |l − l₀|/l₀ of a stretch edge over all frames.
    pub worst_strain: f64,
    /// The frame (1-based) where it happened.
    pub worst_frame: usize,
    /// Mean over frames of the rms edge strain.
    pub mean_rms_strain: f64,
}

/// Steps `state` through `frames` frames of `frame_dt_s`, tracking the stretch after each
/// (for the gust study and `lacelab tradeoff`; the caller times it).
pub fn run_tracking_strain(
    state: &mut crate::solver::ClothState,
    params: &crate::model::ClothParams,
    frames: usize,
    frame_dt_s: f64,
) -> StrainOverRun {
    let mut out = StrainOverRun {
        frames,
        worst_strain: 0.0,
        worst_frame: 0,
        mean_rms_strain: 0.0,
    };
    for frame in 1..=frames {
        step(state, params, frame_dt_s);
        let r = crate::solver::stretch_residual(state, &params.model);
        out.mean_rms_strain += r.rms_strain;
        if r.max_strain > out.worst_strain {
            out.worst_strain = r.max_strain;
            out.worst_frame = frame;
        }
    }
    out.mean_rms_strain /= frames.max(1) as f64;
    out
}

/// The solver knobs measured by `lacelab tradeoff` on a scene's own settings `base`: as the
/// preset sets it on one thread and on all cores (the same frames), and with more work per
/// substep (2 iterations, an extra stretch sweep, a direct bending solve), without the direct
/// chain solves, or with more substeps (1.5×).
pub fn solver_variants(
    base: &crate::model::SolverSettings,
) -> Vec<(&'static str, crate::model::SolverSettings)> {
    use crate::model::SolverSettings;
    vec![
        (
            "preset, 1 thread",
            SolverSettings {
                threads: 1,
                ..*base
            },
        ),
        (
            "preset, all cores",
            SolverSettings {
                threads: 0,
                ..*base
            },
        ),
        (
            "iterations = 2",
            SolverSettings {
                iterations: base.iterations * 2,
                threads: 0,
                ..*base
            },
        ),
        (
            "stretch_sweeps + 1",
            SolverSettings {
                stretch_sweeps: base.stretch_sweeps + 1,
                threads: 0,
                ..*base
            },
        ),
        (
            "no chain solves",
            SolverSettings {
                along_solves: 0,
                across_solves: 0,
                threads: 0,
                ..*base
            },
        ),
        (
            "bend_solves = 1",
            SolverSettings {
                bend_solves: 1,
                threads: 0,
                ..*base
            },
        ),
        (
            "substeps × 1.5",
            SolverSettings {
                substeps_per_s: (base.substeps_per_s * 1.5).round(),
                threads: 0,
                ..*base
            },
        ),
    ]
}
