//! Speed/accuracy measurements of each stage's quality knob, all in one run so that the ratios
//! compare (`lacelab tradeoff`): [`measure`] returns a [`Report`], [`write_report`] writes it as
//! `tradeoff.json`, `tradeoff.md` and the renderer's error map.
//!
//! Sections (each a knob, its cost and its error against a reference):
//! 1. BTDF LUT size N: bake time and bytes against the relative error of the table vs the
//!    analytic model, for the lace-like and shade-like truths, over the curtain-scene and
//!    uniform direction sets.
//! 2. BTDF fit points: fit time (median of repeats) against the RMSE over all 2400 samples of a
//!    seeded synthetic measurement (2 % noise) of the lace-like truth, and the error of each
//!    identifiable product/parameter vs the truth, also in units of its reported standard error.
//! 3. Cloth presets: the exact-elastica cantilever (l/c = 2.0 → 41.487°) chord-angle error and
//!    cost; on the bundled curtain over a short run, the wall time per simulated second, the
//!    stretch residual, and the displacement vs the reference preset at tracked material points.
//! 4. Scheffé analysis (no accuracy knob): cost by design size, closed form vs least squares,
//!    and how far the two paths' scale values differ.
//! 5. Renderer: the accurate path's samples and the realtime path's LUT size and MSAA on one
//!    frame of the bundled curtain, against an accurate reference (lacelab-stimuli's
//!    `render_tradeoff`); without a GPU adapter the realtime rows are left out.
//!
//! The presets choose different grids, so vertex-by-vertex comparison is impossible: the
//! curtain is compared at a fixed lattice of material points (u, v) — 5 across × 4 down the
//! drop, down to the hem — whose world positions are bilinear interpolations in each preset's
//! own (u, v) grid. A windy curtain is a chaotic system, so part of that difference is
//! divergence of trajectories, not discretisation error; the report says so.
//!
//! Timings are wall-clock on this machine; only ratios within one run compare.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use lacelab_btdf::{
    BtdfFit, BtdfLut, DirectionSet, FitOptions, GonioSample, SynthOptions, WovenModel, fit_btdf,
    lace_like_truth, measure_lut_error, select_subset, shade_like_truth, synth_measurement,
};
use lacelab_cloth::validation::cantilever_chord_angle_deg;
use lacelab_cloth::{Grid, Preset, Scene, step, stretch_residual};
use serde::Serialize;

/// The bundled curtain scene, embedded so a run does not depend on the source tree.
const CURTAIN_TOML: &str = include_str!("../../../experiments/lace-curtain/scenes/curtain.toml");

/// Cantilever overhang in bending lengths and its exact elastica chord angle
/// (docs/reference-values.md).
const CANTILEVER_L_OVER_C: f64 = 2.0;
const CANTILEVER_EXACT_DEG: f64 = 41.487;

/// Tracked material points: fractions of the width and of the drop.
const TRACK_U: [f64; 5] = [0.05, 0.275, 0.5, 0.725, 0.95];
const TRACK_V: [f64; 4] = [0.25, 0.5, 0.75, 1.0];

/// What to measure.
#[derive(Debug, Clone, Copy, Default)]
pub struct TradeoffOptions {
    /// Fewer, smaller measurements (seconds rather than minutes).
    pub quick: bool,
}

/// The measurement sections, in the order they run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Section {
    Lut,
    Fit,
    Cloth,
    Analysis,
    Render,
}

impl Section {
    /// What the section measures, for a progress line.
    pub fn description(self) -> &'static str {
        match self {
            Section::Lut => "BTDF LUT sizes",
            Section::Fit => "BTDF fit points",
            Section::Cloth => "cloth presets",
            Section::Analysis => "Scheffé analysis sizes",
            Section::Render => "renderer paths, samples and LUT sizes",
        }
    }
}

/// What a running measurement reports to its caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TradeoffProgress {
    /// A section starts.
    Section(Section),
    /// No GPU adapter was found: the renderer's realtime rows are left out.
    NoGpuAdapter,
}

#[derive(Debug, Serialize)]
pub struct Report {
    pub quick: bool,
    pub nproc: usize,
    pub profile: &'static str,
    pub note: &'static str,
    pub total_wall_s: f64,
    pub lut: LutSection,
    pub fit: FitSection,
    pub cloth: ClothSection,
    pub analysis: AnalysisSection,
    pub render: lacelab_stimuli::RenderTradeoff,
}

#[derive(Debug, Serialize)]
pub struct AnalysisSection {
    pub repeats: usize,
    pub rows: Vec<AnalysisRow>,
}

#[derive(Debug, Serialize)]
pub struct AnalysisRow {
    pub design: String,
    pub method: String,
    pub judgements: usize,
    pub closed_form_ms: f64,
    /// None when the analysis refuses least squares at this size (`least_squares_note` says).
    pub least_squares_ms: Option<f64>,
    /// max |α̂_closed − α̂_least-squares| over stimuli and word pairs (the two must agree on
    /// complete balanced data).
    pub max_scale_value_difference: Option<f64>,
    pub least_squares_note: Option<String>,
}

#[derive(Debug, Serialize)]
pub struct LutSection {
    pub n_directions: usize,
    pub seed: u64,
    pub rows: Vec<LutRow>,
}

#[derive(Debug, Serialize)]
pub struct LutRow {
    pub truth: &'static str,
    pub size: usize,
    pub bake_ms: f64,
    pub bytes: usize,
    pub curtain_max_rel: f64,
    pub curtain_mean_rel: f64,
    pub uniform_max_rel: f64,
    pub uniform_mean_rel: f64,
}

#[derive(Debug, Serialize)]
pub struct FitSection {
    pub n_samples: usize,
    pub relative_noise: f64,
    pub seed: u64,
    pub repeats: usize,
    pub rows: Vec<FitRow>,
}

#[derive(Debug, Serialize)]
pub struct FitRow {
    pub points: usize,
    pub fit_ms_median: f64,
    pub converged: bool,
    /// √(mean ((f − y)/y)²) over all samples y of the noisy measurement.
    pub rmse_rel_vs_data: f64,
    /// √(mean ((f − f_true)/f_true)²) over all sample directions (noise-free truth).
    pub rmse_rel_vs_truth: f64,
    pub params: Vec<ParamError>,
}

#[derive(Debug, Serialize)]
pub struct ParamError {
    pub name: &'static str,
    pub estimate: f64,
    pub truth: f64,
    pub error: f64,
    pub standard_error: Option<f64>,
    /// error / standard_error.
    pub z: Option<f64>,
}

#[derive(Debug, Serialize)]
pub struct ClothSection {
    pub cantilever_l_over_c: f64,
    pub cantilever_exact_deg: f64,
    pub cantilever: Vec<CantileverRow>,
    /// The static solver (`[sim] mode = "static"`) on the same overhang, by edge/c.
    pub static_cantilever: Vec<lacelab_cloth::validation::StaticCantilever>,
    pub curtain_duration_s: f64,
    pub curtain_frame_dt_s: f64,
    pub curtain: Vec<CurtainRow>,
    pub comparison: &'static str,
    /// The solver's knobs (threads, iterations, stretch sweeps, substeps) on the curtain at the
    /// standard preset, worst strain over every frame.
    pub knobs: Vec<KnobRow>,
}

#[derive(Debug, Serialize)]
pub struct KnobRow {
    pub knob: &'static str,
    pub threads: u32,
    pub iterations: u32,
    pub stretch_sweeps: u32,
    pub substeps_per_s: f64,
    pub wall_s: f64,
    pub strain: lacelab_cloth::validation::StrainOverRun,
}

#[derive(Debug, Serialize)]
pub struct CantileverRow {
    pub preset: &'static str,
    pub n_along: usize,
    pub chord_angle_deg: f64,
    pub error_deg: f64,
    pub wall_s: f64,
}

#[derive(Debug, Serialize)]
pub struct CurtainRow {
    pub preset: &'static str,
    pub n_across: usize,
    pub n_along: usize,
    pub substeps_per_s: f64,
    pub wall_s: f64,
    /// Wall seconds per simulated second (1 = real time).
    pub wall_per_sim_s: f64,
    pub max_strain: f64,
    pub rms_strain: f64,
    /// RMS distance to the reference preset at the tracked material points, m.
    pub tracked_rms_vs_reference_m: f64,
    pub tracked_max_vs_reference_m: f64,
    /// RMS over all vertices, only when the grid equals the reference's.
    pub vertex_rms_vs_reference_m: Option<f64>,
}

/// Runs every section and returns the report; `on_progress` hears when each section starts.
/// Fails when a measurement fails or when the report holds a number that is not finite.
pub fn measure(
    options: &TradeoffOptions,
    on_progress: &mut dyn FnMut(TradeoffProgress),
) -> anyhow::Result<Report> {
    let started = Instant::now();
    let quick = options.quick;
    let nproc = std::thread::available_parallelism().map_or(1, |n| n.get());

    on_progress(TradeoffProgress::Section(Section::Lut));
    let lut = lut_section(quick)?;
    on_progress(TradeoffProgress::Section(Section::Fit));
    let fit = fit_section(quick)?;
    on_progress(TradeoffProgress::Section(Section::Cloth));
    let cloth = cloth_section(quick)?;
    on_progress(TradeoffProgress::Section(Section::Analysis));
    let analysis = analysis_section(quick)?;
    on_progress(TradeoffProgress::Section(Section::Render));
    let render = render_section(quick, on_progress)?;

    let report = Report {
        quick,
        nproc,
        profile: if cfg!(debug_assertions) {
            "dev"
        } else {
            "release"
        },
        note: "timings are wall-clock on this machine; only ratios within one run compare",
        total_wall_s: started.elapsed().as_secs_f64(),
        lut,
        fit,
        cloth,
        analysis,
        render,
    };
    check_finite(&serde_json::to_value(&report)?, "report")?;
    Ok(report)
}

impl Report {
    /// The report as `tradeoff.json` holds it (pretty JSON and a final newline); the planner
    /// reads this shape.
    pub fn to_json(&self) -> anyhow::Result<String> {
        Ok(serde_json::to_string_pretty(self)? + "\n")
    }

    /// The report as `tradeoff.md` holds it.
    pub fn markdown(&self) -> String {
        markdown(self)
    }
}

/// The files [`write_report`] wrote.
#[derive(Debug, Clone)]
pub struct TradeoffFiles {
    pub json: PathBuf,
    pub markdown: PathBuf,
    /// The realtime renderer's error map; `None` where no realtime row was measured.
    pub error_map: Option<PathBuf>,
}

/// Writes `render-error-map.png` (where there is one), `tradeoff.json` and `tradeoff.md` into
/// `out` (created if missing), each through a temporary file renamed into place.
pub fn write_report(report: &Report, out: &Path) -> anyhow::Result<TradeoffFiles> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let r = &report.render;
    let error_map = if r.error_map.is_empty() {
        None
    } else {
        let path = out.join("render-error-map.png");
        let tmp = out.join(format!(
            ".render-error-map.png.partial-{}",
            std::process::id()
        ));
        let written = lacelab_render::write_png(&tmp, r.width, r.height, &r.error_map)
            .map_err(anyhow::Error::from)
            .and_then(|()| {
                std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))
            });
        if written.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        written?;
        Some(path)
    };
    let json = out.join("tradeoff.json");
    crate::write_atomic(&json, report.to_json()?.as_bytes())?;
    let markdown = out.join("tradeoff.md");
    crate::write_atomic(&markdown, report.markdown().as_bytes())?;
    Ok(TradeoffFiles {
        json,
        markdown,
        error_map,
    })
}

fn lut_section(quick: bool) -> anyhow::Result<LutSection> {
    let sizes: &[usize] = if quick {
        &[32, 128]
    } else {
        &[32, 64, 128, 256, 512]
    };
    let n_directions = if quick { 20_000 } else { 200_000 };
    let seed = 1;
    let mut rows = Vec::new();
    for (truth, model) in [
        ("lace-like", lace_like_truth()),
        ("shade-like", shade_like_truth()),
    ] {
        for &size in sizes {
            let start = Instant::now();
            let lut = BtdfLut::bake(&model, size)
                .with_context(|| format!("baking the {truth} LUT at N = {size}"))?;
            let bake_ms = start.elapsed().as_secs_f64() * 1e3;
            let curtain =
                measure_lut_error(&model, &lut, DirectionSet::CurtainScene, n_directions, seed);
            let uniform =
                measure_lut_error(&model, &lut, DirectionSet::Uniform, n_directions, seed);
            rows.push(LutRow {
                truth,
                size,
                bake_ms,
                bytes: lut.to_raw_bytes().len(),
                curtain_max_rel: curtain.max_relative_error,
                curtain_mean_rel: curtain.mean_relative_error,
                uniform_max_rel: uniform.max_relative_error,
                uniform_mean_rel: uniform.mean_relative_error,
            });
        }
    }
    Ok(LutSection {
        n_directions,
        seed,
        rows,
    })
}

fn fit_section(quick: bool) -> anyhow::Result<FitSection> {
    let truth = lace_like_truth();
    let synth = SynthOptions::default();
    let data = synth_measurement(&truth, &synth);
    let truth_values: Vec<f64> = data.iter().map(|s| truth.eval(s.wi(), s.wo())).collect();
    let points: &[usize] = if quick {
        &[40, usize::MAX]
    } else {
        &[20, 40, 80, 200, usize::MAX]
    };
    let repeats = if quick { 3 } else { 5 };
    let options = FitOptions::default();
    let mut rows = Vec::new();
    for &n in points {
        let subset: Vec<GonioSample> = if n >= data.len() {
            data.clone()
        } else {
            select_subset(&data, n)
                .iter()
                .map(|&i| data[i].clone())
                .collect()
        };
        let mut times = Vec::with_capacity(repeats);
        let mut fit: Option<BtdfFit> = None;
        for _ in 0..repeats {
            let start = Instant::now();
            let f = fit_btdf(&subset, &options)
                .with_context(|| format!("fitting {} points", subset.len()))?;
            times.push(start.elapsed().as_secs_f64() * 1e3);
            fit = Some(f);
        }
        let fit = fit.context("at least one repeat")?;
        times.sort_by(f64::total_cmp);
        let rel_rmse = |reference: &mut dyn Iterator<Item = (f64, f64)>| {
            let (sum, n) = reference
                .filter(|(_, y)| *y > 0.0)
                .fold((0.0, 0usize), |(s, n), (f, y)| {
                    (s + ((f - y) / y).powi(2), n + 1)
                });
            (sum / n.max(1) as f64).sqrt()
        };
        let fitted: Vec<f64> = data
            .iter()
            .map(|s| fit.model.eval(s.wi(), s.wo()))
            .collect();
        let rmse_rel_vs_data = rel_rmse(&mut fitted.iter().zip(&data).map(|(&f, s)| (f, s.value)));
        let rmse_rel_vs_truth = rel_rmse(&mut fitted.iter().copied().zip(truth_values.clone()));
        rows.push(FitRow {
            points: subset.len(),
            fit_ms_median: times[times.len() / 2],
            converged: fit.converged(),
            rmse_rel_vs_data,
            rmse_rel_vs_truth,
            params: param_errors(&fit, &truth)?,
        });
    }
    Ok(FitSection {
        n_samples: data.len(),
        relative_noise: synth.relative_noise,
        seed: synth.seed,
        repeats,
        rows,
    })
}

/// The identifiable quantities of the baseline fit (docs/reference-values.md: I_D, the products
/// a_d and a_s, and the two asymmetry parameters) against the truth.
fn param_errors(fit: &BtdfFit, truth: &WovenModel) -> anyhow::Result<Vec<ParamError>> {
    let t = truth.params;
    let by_name = |n: &str| {
        fit.fitted
            .iter()
            .find(|v| v.name == n)
            .with_context(|| format!("the fit reports no {n}"))
    };
    let mut out = Vec::new();
    for (v, want) in [
        (by_name("gap_transmittance")?, t.gap_transmittance),
        (&fit.a_d, t.a_d()),
        (&fit.a_s, t.a_s()),
        (by_name("g_diff")?, t.g_diff),
        (by_name("g_spec")?, t.g_spec),
    ] {
        let error = v.value - want;
        out.push(ParamError {
            name: v.name,
            estimate: v.value,
            truth: want,
            error,
            standard_error: v.standard_error,
            z: v.standard_error.filter(|se| *se > 0.0).map(|se| error / se),
        });
    }
    Ok(out)
}

fn cloth_section(quick: bool) -> anyhow::Result<ClothSection> {
    let mut cantilever = Vec::new();
    for preset in Preset::ALL {
        let start = Instant::now();
        let (angle, n_along) = cantilever_chord_angle_deg(CANTILEVER_L_OVER_C, preset);
        cantilever.push(CantileverRow {
            preset: preset.name(),
            n_along,
            chord_angle_deg: angle,
            error_deg: angle - CANTILEVER_EXACT_DEG,
            wall_s: start.elapsed().as_secs_f64(),
        });
    }

    let edges: &[f64] = if quick {
        &[0.4, 0.2]
    } else {
        &[0.4, 0.2, 0.1, 0.05]
    };
    let static_cantilever = edges
        .iter()
        .map(|&e| lacelab_cloth::validation::cantilever_static(CANTILEVER_L_OVER_C, e, 0.02))
        .collect();

    let scene = Scene::from_toml_str(CURTAIN_TOML, "experiments/lace-curtain/scenes/curtain.toml")
        .context("the bundled curtain scene")?;
    let duration_s = if quick { 0.5 } else { 3.0 };
    let frame_dt_s = 1.0 / scene.frame_rate_hz;
    let frames = (duration_s / frame_dt_s).round() as usize;
    struct Run {
        preset: Preset,
        grid: Grid,
        substeps_per_s: f64,
        wall_s: f64,
        positions: Vec<[f64; 3]>,
        tracked: Vec<[f64; 3]>,
        max_strain: f64,
        rms_strain: f64,
    }
    let mut runs = Vec::new();
    for preset in Preset::ALL {
        let mut built = scene
            .build(preset)
            .with_context(|| format!("building the curtain at {preset}"))?;
        let start = Instant::now();
        for _ in 0..frames {
            step(&mut built.state, &built.params, frame_dt_s);
        }
        let wall_s = start.elapsed().as_secs_f64();
        let residual = stretch_residual(&built.state, &built.params.model);
        let grid = built.params.model.grid.clone();
        // Plain arrays from here on: the comparison needs no vector type.
        let positions: Vec<[f64; 3]> = built.state.positions.iter().map(|p| p.to_array()).collect();
        let tracked = tracked_points(&grid, &positions);
        runs.push(Run {
            preset,
            substeps_per_s: built.params.solver.substeps_per_s,
            grid,
            wall_s,
            positions,
            tracked,
            max_strain: residual.max_strain,
            rms_strain: residual.rms_strain,
        });
    }
    let reference = runs
        .iter()
        .find(|r| r.preset == Preset::Reference)
        .context("the reference preset ran")?;
    let curtain = runs
        .iter()
        .map(|r| {
            let d: Vec<f64> = r
                .tracked
                .iter()
                .zip(&reference.tracked)
                .map(|(a, b)| distance(a, b))
                .collect();
            let vertex_rms = (r.grid == reference.grid).then(|| {
                rms(r
                    .positions
                    .iter()
                    .zip(&reference.positions)
                    .map(|(a, b)| distance(a, b)))
            });
            CurtainRow {
                preset: r.preset.name(),
                n_across: r.grid.n_across,
                n_along: r.grid.n_along,
                substeps_per_s: r.substeps_per_s,
                wall_s: r.wall_s,
                wall_per_sim_s: r.wall_s / (frames as f64 * frame_dt_s),
                max_strain: r.max_strain,
                rms_strain: r.rms_strain,
                tracked_rms_vs_reference_m: rms(d.iter().copied()),
                tracked_max_vs_reference_m: d.iter().copied().fold(0.0, f64::max),
                vertex_rms_vs_reference_m: vertex_rms,
            }
        })
        .collect();
    let standard = scene.build(Preset::Standard)?;
    let mut knobs = Vec::new();
    for (knob, solver) in lacelab_cloth::validation::solver_variants(&standard.params.solver) {
        let (mut state, mut params) = (standard.state.clone(), standard.params.clone());
        params.solver = solver;
        let start = Instant::now();
        let strain =
            lacelab_cloth::validation::run_tracking_strain(&mut state, &params, frames, frame_dt_s);
        let s = params.solver;
        knobs.push(KnobRow {
            knob,
            threads: s.threads,
            iterations: s.iterations,
            stretch_sweeps: s.stretch_sweeps,
            substeps_per_s: s.substeps_per_s,
            wall_s: start.elapsed().as_secs_f64(),
            strain,
        });
    }
    Ok(ClothSection {
        knobs,
        cantilever_l_over_c: CANTILEVER_L_OVER_C,
        cantilever_exact_deg: CANTILEVER_EXACT_DEG,
        cantilever,
        static_cantilever,
        curtain_duration_s: frames as f64 * frame_dt_s,
        curtain_frame_dt_s: frame_dt_s,
        curtain,
        comparison: "the presets use different grids, so the curtain is compared at 20 material \
                     points (u = 5 %, 27.5 %, 50 %, 72.5 %, 95 % of the width × v = 25 %, 50 %, \
                     75 %, 100 % of the drop), each interpolated bilinearly in its preset's own \
                     (u, v) grid; a windy curtain is chaotic, so part of the difference is \
                     divergence of trajectories, not discretisation error alone",
    })
}

fn analysis_section(quick: bool) -> anyhow::Result<AnalysisSection> {
    use lacelab_analysis::{AnalysisOptions, Method, Scale, SimulationSpec, analyse, simulate};
    let repeats = 3;
    let large_n = if quick { 100 } else { 1000 };
    let designs = [
        (
            "bundled: 8 stimuli × 10 participants × 10 word pairs".to_string(),
            Method::Ura,
            8,
            10,
        ),
        (
            format!("large: 50 stimuli × {large_n} participants × 10 word pairs"),
            Method::Nakaya,
            50,
            large_n,
        ),
    ];
    let mut rows = Vec::new();
    for (design, method, t, n) in designs {
        let spec = SimulationSpec {
            method,
            true_values: (0..t)
                .map(|i| 2.0 * i as f64 / (t - 1) as f64 - 1.0)
                .collect(),
            n_replications: n,
            n_word_pairs: 10,
            noise_sd: 1.0,
            order_effect: 0.1,
            scale: Scale::FIVE_POINT,
            seed: 1,
        };
        let responses = simulate(&spec).with_context(|| format!("simulating {design}"))?;
        let timed = |least_squares: bool| -> anyhow::Result<(f64, lacelab_analysis::Analysis)> {
            let options = AnalysisOptions {
                method: Some(method),
                force_least_squares: least_squares,
                ..Default::default()
            };
            // The first call also fills the studentized-range memo: warm it, then time.
            let mut result = analyse(&responses, &options)?;
            let mut times = Vec::with_capacity(repeats);
            for _ in 0..repeats {
                let start = Instant::now();
                result = analyse(&responses, &options)?;
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
            times.sort_by(f64::total_cmp);
            Ok((times[times.len() / 2], result))
        };
        let (closed_ms, closed) = timed(false)?;
        let (ls_ms, max_diff, note) = match timed(true) {
            Ok((ls_ms, ls)) => {
                let mut max_diff: f64 = 0.0;
                for (a, b) in closed.scales.iter().zip(&ls.scales) {
                    for (id, va) in &a.scale_values {
                        let vb = b.scale_values.get(id).copied().flatten();
                        match (va, vb) {
                            (Some(x), Some(y)) => max_diff = max_diff.max((x - y).abs()),
                            _ => anyhow::bail!(
                                "{design}: stimulus {id} has no scale value on one path"
                            ),
                        }
                    }
                }
                (Some(ls_ms), Some(max_diff), None)
            }
            Err(e) => (None, None, Some(format!("least squares not run: {e:#}"))),
        };
        rows.push(AnalysisRow {
            design,
            method: method.to_string(),
            judgements: responses.judgements.len(),
            closed_form_ms: closed_ms,
            least_squares_ms: ls_ms,
            max_scale_value_difference: max_diff,
            least_squares_note: note,
        });
    }
    Ok(AnalysisSection { repeats, rows })
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v * v, n + 1));
    (sum / n.max(1) as f64).sqrt()
}

/// World positions of the tracked material points, bilinear in the (u, v) grid.
fn tracked_points(grid: &Grid, positions: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let cell = |x: f64, n: usize| {
        let x = x.clamp(0.0, (n - 1) as f64);
        let i = (x.floor() as usize).min(n - 2);
        (i, x - i as f64)
    };
    let mut out = Vec::with_capacity(TRACK_U.len() * TRACK_V.len());
    for &fv in &TRACK_V {
        for &fu in &TRACK_U {
            let (col, a) = cell(fu * (grid.n_across - 1) as f64, grid.n_across);
            let (row, b) = cell(fv * (grid.n_along - 1) as f64, grid.n_along);
            let p = |r: usize, c: usize| positions[grid.index(r, c)];
            let w = [
                (p(row, col), (1.0 - a) * (1.0 - b)),
                (p(row, col + 1), a * (1.0 - b)),
                (p(row + 1, col), (1.0 - a) * b),
                (p(row + 1, col + 1), a * b),
            ];
            out.push(std::array::from_fn(|k| {
                w.iter().map(|(x, wt)| x[k] * wt).sum()
            }));
        }
    }
    out
}

/// Every number in the report is finite (a NaN would otherwise pass as a figure).
fn check_finite(value: &serde_json::Value, path: &str) -> anyhow::Result<()> {
    match value {
        serde_json::Value::Number(n) => {
            anyhow::ensure!(
                n.as_f64().is_some_and(f64::is_finite),
                "{path} is not finite"
            );
        }
        // serde_json writes non-finite floats as null; only Option fields may be null.
        serde_json::Value::Null => {
            anyhow::ensure!(
                path.ends_with("standard_error")
                    || path.ends_with(".z")
                    || path.ends_with("vertex_rms_vs_reference_m")
                    || path.ends_with("least_squares_ms")
                    || path.ends_with("max_scale_value_difference")
                    || path.ends_with("least_squares_note"),
                "{path} is null (NaN or ∞?)"
            );
        }
        serde_json::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                check_finite(v, &format!("{path}[{i}]"))?;
            }
        }
        serde_json::Value::Object(o) => {
            for (k, v) in o {
                check_finite(v, &format!("{path}.{k}"))?;
            }
        }
        _ => {}
    }
    Ok(())
}

/// A fraction as a percentage with three decimals.
pub fn pct(x: f64) -> String {
    format!("{:.3} %", 100.0 * x)
}

/// An optional figure, `–` where there is none.
pub fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or_else(|| "–".into(), |v| format!("{v:.digits$}"))
}

/// The renderer's knobs on one frame of the bundled curtain (the error map stays in the result).
fn render_section(
    quick: bool,
    on_progress: &mut dyn FnMut(TradeoffProgress),
) -> anyhow::Result<lacelab_stimuli::RenderTradeoff> {
    let experiment = lacelab_session::bundled::lace_curtain();
    let scene = lacelab_cloth::Scene::from_toml_str(CURTAIN_TOML, "bundled:scenes/curtain.toml")?;
    let gpu = lacelab_render::GpuContext::new()?;
    if gpu.is_none() {
        on_progress(TradeoffProgress::NoGpuAdapter);
    }
    Ok(lacelab_stimuli::render_tradeoff(
        &experiment,
        &scene,
        quick,
        gpu.as_ref(),
    )?)
}

fn markdown_render(s: &mut String, r: &lacelab_stimuli::RenderTradeoff) {
    let _ = writeln!(
        s,
        "\n## Renderer\n\nOne frame of the bundled curtain (middle fabric, window-noon, frontal), {}×{}. \
         Reference: the accurate path at {}×{} supersamples × {} lobe samples ({:.2} s). Differences are \
         per-pixel luminance relative to the reference's mean (linear), and 8-bit sRGB levels after \
         ACES. Adapter: {}.\n",
        r.width,
        r.height,
        r.reference_samples.0,
        r.reference_samples.0,
        r.reference_samples.1,
        r.reference_s,
        r.adapter
            .as_deref()
            .unwrap_or("none (realtime rows left out)")
    );
    let _ = writeln!(
        s,
        "| path | setting | s/frame | mean | p99 | max | mean sRGB | max sRGB |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for row in &r.accurate {
        let d = &row.difference;
        let _ = writeln!(
            s,
            "| accurate | {}×{} spp, {} lobe | {:.3} | {} | {} | {} | {:.2} | {:.0} |",
            row.samples_per_axis,
            row.samples_per_axis,
            row.lobe_samples,
            row.seconds_per_frame,
            pct(d.mean_relative_linear),
            pct(d.p99_relative_linear),
            pct(d.max_relative_linear),
            d.mean_srgb_levels,
            d.max_srgb_levels
        );
    }
    for row in &r.realtime {
        let d = &row.difference;
        let _ = writeln!(
            s,
            "| realtime | LUT {}² ({} B), MSAA {}, shadow map {} | {:.3} (+{:.2} setup) | {} | {} | {} | {:.2} | {:.0} |",
            row.lut_size,
            row.lut_bytes,
            row.msaa,
            if row.shadow_map == 0 {
                "off".to_string()
            } else {
                format!("{}²", row.shadow_map)
            },
            row.seconds_per_frame,
            row.setup_s,
            pct(d.mean_relative_linear),
            pct(d.p99_relative_linear),
            pct(d.max_relative_linear),
            d.mean_srgb_levels,
            d.max_srgb_levels
        );
    }
    if let Some(t) = r.hd_realtime_s {
        let _ = writeln!(s, "\n1280×720 realtime frame: {:.3} s.", t);
    }
    if let Some(t) = r.hd_accurate_s {
        let _ = writeln!(
            s,
            "1280×720 accurate frame at 1×1 spp, 1 lobe sample: {:.2} s.",
            t
        );
    }
    if let Some(t) = &r.tiled {
        let _ = writeln!(
            s,
            "\nAccurate path at the bake's settings ({}×{}, {}×{} spp, {} lobe samples), 16×16 \
             tiles: {:.2} s per frame on 1 thread, {:.2} s on {} ({:.2}× faster){}.",
            t.width,
            t.height,
            t.samples_per_axis,
            t.samples_per_axis,
            t.lobe_samples,
            t.one_thread_s,
            t.all_threads_s,
            t.threads,
            t.one_thread_s / t.all_threads_s,
            match t.realtime_s {
                Some(rt) => format!(
                    "; the realtime frame at that size takes {:.3} s, {:.0}× less than the tiled accurate one",
                    rt,
                    t.all_threads_s / rt
                ),
                None => String::new(),
            }
        );
    }
}

fn markdown(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# lacelab tradeoff{}\n",
        if r.quick { " (--quick)" } else { "" }
    );
    let _ = writeln!(
        s,
        "Machine: nproc = {}; build profile: {}; total {:.1} s.\n\n**Timings are wall-clock on this \
         machine; only ratios within one run compare.** Errors are against a reference stated per \
         section.\n",
        r.nproc, r.profile, r.total_wall_s
    );

    let l = &r.lut;
    let _ = writeln!(
        s,
        "## 1. BTDF LUT size\n\nRelative error |f_lut − f|/f of the baked table vs the analytic \
         model, over {} seeded random direction pairs (seed {}) per set; bytes = the raw f32 file.\n",
        l.n_directions, l.seed
    );
    let _ = writeln!(
        s,
        "| truth | N | bake ms | bytes | curtain max | curtain mean | uniform max | uniform mean |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for row in &l.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.2} | {} | {} | {} | {} | {} |",
            row.truth,
            row.size,
            row.bake_ms,
            row.bytes,
            pct(row.curtain_max_rel),
            pct(row.curtain_mean_rel),
            pct(row.uniform_max_rel),
            pct(row.uniform_mean_rel)
        );
    }

    let f = &r.fit;
    let _ = writeln!(
        s,
        "\n## 2. BTDF fit: number of points\n\nBaseline fit (default options) to a subset \
         (`select_subset`) of a synthetic measurement of the lace-like truth: {} samples, {} % \
         multiplicative noise, seed {}. Time = median of {} fit(s). RMSE is relative, over all {} \
         samples: vs the noisy data (the noise floor is {} %) and vs the noise-free truth.\n",
        f.n_samples,
        100.0 * f.relative_noise,
        f.seed,
        f.repeats,
        f.n_samples,
        100.0 * f.relative_noise
    );
    let _ = writeln!(
        s,
        "| points | fit ms | converged | RMSE vs data | RMSE vs truth |\n|---:|---:|:---:|---:|---:|"
    );
    for row in &f.rows {
        let _ = writeln!(
            s,
            "| {} | {:.1} | {} | {} | {} |",
            row.points,
            row.fit_ms_median,
            if row.converged { "yes" } else { "no" },
            pct(row.rmse_rel_vs_data),
            pct(row.rmse_rel_vs_truth)
        );
    }
    let _ = writeln!(
        s,
        "\nError of each identifiable quantity (estimate − truth; z = error / reported standard \
         error):\n"
    );
    let names: Vec<&str> = f
        .rows
        .first()
        .map(|row| row.params.iter().map(|p| p.name).collect())
        .unwrap_or_default();
    let _ = write!(s, "| points |");
    for n in &names {
        let _ = write!(s, " {n} error (z) |");
    }
    let _ = writeln!(s, "\n|---:|{}", "---:|".repeat(names.len()));
    for row in &f.rows {
        let _ = write!(s, "| {} |", row.points);
        for p in &row.params {
            let _ = write!(s, " {:+.2e} ({}) |", p.error, opt(p.z, 2));
        }
        let _ = writeln!(s);
    }
    if let Some(row) = f.rows.first() {
        let _ = write!(s, "\nTruth:");
        for p in &row.params {
            let _ = write!(s, " {} = {:.4};", p.name, p.truth);
        }
        let _ = writeln!(s);
    }

    let c = &r.cloth;
    let _ = writeln!(
        s,
        "\n## 3. Cloth presets\n\n### Cantilever (exact elastica, l/c = {}: {}°)\n\n| preset | vertices along | chord angle ° | error ° | wall ms |\n|---|---:|---:|---:|---:|",
        c.cantilever_l_over_c, c.cantilever_exact_deg
    );
    for row in &c.cantilever {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:+.3} | {:.1} |",
            row.preset,
            row.n_along,
            row.chord_angle_deg,
            row.error_deg,
            row.wall_s * 1e3
        );
    }
    let _ = writeln!(
        s,
        "\nStatic solver (`mode = \"static\"`, 2 cm strip):\n\n| edge/c | grid | error ° | Newton iterations |\n|---:|---|---:|---:|"
    );
    for row in &c.static_cantilever {
        let _ = writeln!(
            s,
            "| {:.3} | {}×{} | {:+.3} | {} |",
            row.edge_per_c,
            row.n_across,
            row.n_along,
            row.chord_angle_deg - CANTILEVER_EXACT_DEG,
            row.report.iterations
        );
    }
    let _ = writeln!(
        s,
        "\n### Bundled curtain, {:.2} s simulated (frames of {:.4} s)\n\nStrain = |l − l₀|/l₀ \
         over the stretch (structural) edges at the end (`stretch_residual`). Comparison with the reference: {}.\n",
        c.curtain_duration_s, c.curtain_frame_dt_s, c.comparison
    );
    let _ = writeln!(
        s,
        "| preset | grid | substeps/s | wall s | wall s per sim s | max strain | rms strain | tracked rms vs ref mm | tracked max vs ref mm | vertex rms vs ref mm |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for row in &c.curtain {
        let _ = writeln!(
            s,
            "| {} | {}×{} | {:.0} | {:.2} | {:.2} | {} | {} | {:.2} | {:.2} | {} |",
            row.preset,
            row.n_across,
            row.n_along,
            row.substeps_per_s,
            row.wall_s,
            row.wall_per_sim_s,
            pct(row.max_strain),
            pct(row.rms_strain),
            row.tracked_rms_vs_reference_m * 1e3,
            row.tracked_max_vs_reference_m * 1e3,
            opt(row.vertex_rms_vs_reference_m.map(|m| m * 1e3), 2)
        );
    }
    let _ = writeln!(
        s,
        "\nSolver knobs, standard preset, same run (threads 0 = one per core; the frames do not \
         depend on the threads):\n\n| knob | threads | iterations | stretch sweeps | substeps/s | \
         wall s | worst strain (frame) | mean rms strain |\n|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for k in &c.knobs {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.0} | {:.2} | {} ({}) | {} |",
            k.knob,
            k.threads,
            k.iterations,
            k.stretch_sweeps,
            k.substeps_per_s,
            k.wall_s,
            pct(k.strain.worst_strain),
            k.strain.worst_frame,
            pct(k.strain.mean_rms_strain)
        );
    }
    let _ = writeln!(
        s,
        "\n(vertex rms is given only where the grid equals the reference's; – otherwise.)\n\n## 4. Scheffé analysis\n\nThe studentized-range quantile has no quality knob (it is \
         computed to ~1e-10), so this section measures the analysis cost by design size, by the \
         closed form and by least squares (`force_least_squares`), on simulated complete \
         balanced data (seed 1); the two paths must agree. Time = median of {} after a warm-up \
         call.\n\n| design | method | judgements | closed form ms | least squares ms | max \
         \\|Δ scale value\\| |\n|---|---|---:|---:|---:|---:|",
        r.analysis.repeats
    );
    for row in &r.analysis.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} | {} | {} |",
            row.design,
            row.method,
            row.judgements,
            row.closed_form_ms,
            opt(row.least_squares_ms, 2),
            row.max_scale_value_difference
                .map_or_else(|| "–".into(), |d| format!("{d:.1e}"))
        );
    }
    for row in &r.analysis.rows {
        if let Some(note) = &row.least_squares_note {
            let _ = writeln!(s, "\n{}: {note}", row.design);
        }
    }
    markdown_render(&mut s, &r.render);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_null_is_refused_outside_the_optional_fields() {
        let ok = serde_json::json!({"rows": [{"standard_error": null, "z": null, "x": 1.0}]});
        assert!(check_finite(&ok, "report").is_ok());
        let nan = serde_json::json!({"rows": [{"bake_ms": null}]});
        let e = check_finite(&nan, "report").expect_err("test");
        assert!(e.to_string().contains("report.rows[0].bake_ms"), "{e}");
    }

    #[test]
    fn tracked_points_of_a_flat_grid_are_its_bilinear_interpolation() {
        let grid = Grid {
            n_across: 3,
            n_along: 2,
            width_m: 1.0,
            length_m: 1.0,
        };
        // x = column, y = row: a bilinear function is reproduced exactly.
        let positions: Vec<[f64; 3]> = (0..grid.n_along)
            .flat_map(|r| (0..grid.n_across).map(move |c| [c as f64, r as f64, 0.0]))
            .collect();
        let tracked = tracked_points(&grid, &positions);
        assert_eq!(tracked.len(), TRACK_U.len() * TRACK_V.len());
        for (k, p) in tracked.iter().enumerate() {
            let (fu, fv) = (TRACK_U[k % TRACK_U.len()], TRACK_V[k / TRACK_U.len()]);
            assert!(
                (p[0] - 2.0 * fu).abs() < 1e-12 && (p[1] - fv).abs() < 1e-12,
                "{p:?}"
            );
        }
    }
}
