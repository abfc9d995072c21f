//! Fitting the woven BTDF to goniometric samples with [`crate::lm`].
//!
//! # What is fitted (identifiability, docs/reference-values.md)
//!
//! In eq. (3) k_d, k_s, τ and ρ enter only through a_d = k_d·e^{−τ}·ρ and a_s = k_s·e^{−τ}·ρ, so
//! τ and ρ are **held fixed** ([`FitOptions::fixed_tau`], [`FitOptions::fixed_rho`]; defaults 0
//! and 1, which makes k_d, k_s the products themselves) and k_d, k_s are fitted. The free
//! parameters of each [`FitModel`]:
//!
//! | model | free | fixed |
//! |---|---|---|
//! | `Baseline` (the paper) | I_D, k_d, k_s, g_diff, g_spec | τ, ρ |
//! | `OccludedGap` | + gap aspect | τ, ρ |
//! | `SecantPath` | + τ (separable through e^{−τ/cosθi}) | ρ |
//! | `OccludedSecant` | + aspect, τ | ρ |
//!
//! Bounds (MINUIT reparameterisation in the solver): I_D, k, τ ≥ 0, aspect ∈ [0, 10],
//! g ∈ [−0.9995, 0.9995].
//!
//! # Residuals
//!
//! Relative by default: r = (f(wi, wo) − y)/max(|y|, 10⁻³·max|y|), matching the multiplicative
//! noise of goniophotometers (and of [`crate::synth`]) and giving the dim diffuse samples a say
//! next to a peak two orders of magnitude brighter. `Weighting::Absolute` uses r = f − y.
//!
//! # Multi-start
//!
//! Six starts on a grid g_diff ∈ {−0.2, 0.3} × g_spec ∈ {0.6, 0.85, 0.95}; at each, the
//! amplitudes (I_D, k_d, k_s) come from a linear least-squares solve with the g's held (the model
//! is linear in them), floored at a small positive value. The starts are ranked by their RSS and
//! LM runs from the best [`FitOptions::n_full_starts`]. With more than
//! [`FitOptions::subset_above`] samples, the starts run on a 40-point [`crate::select_subset`]
//! and the winner is then polished on all samples (the full-data RSS is what is reported). The
//! best converged run wins (the best of all when none converged — then the report says so).
//!
//! The two lobes are interchangeable (swapping (k_d, g_diff) with (k_s, g_spec) gives the same
//! BTDF), so after the fit they are labelled such that g_spec ≥ g_diff: the directional lobe is
//! the narrower forward one.

use glam::DVec3;
use serde::Serialize;

use crate::gonio::{GonioSample, SampleKind};
use crate::lm::{self, Bound, LeastSquares, LmOptions, LmReport, Termination, Uncertainty};
use crate::params::WovenBtdfParams;
use crate::woven::{GapModel, PathLength, WovenModel};

/// Which model to fit (see the module doc for the free parameters).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitModel {
    Baseline,
    OccludedGap,
    SecantPath,
    OccludedSecant,
}

impl FitModel {
    pub const ALL: [Self; 4] = [
        Self::Baseline,
        Self::OccludedGap,
        Self::SecantPath,
        Self::OccludedSecant,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::OccludedGap => "occluded_gap",
            Self::SecantPath => "secant_path",
            Self::OccludedSecant => "occluded_secant",
        }
    }

    fn occluded(self) -> bool {
        matches!(self, Self::OccludedGap | Self::OccludedSecant)
    }

    fn secant(self) -> bool {
        matches!(self, Self::SecantPath | Self::OccludedSecant)
    }

    /// Indices into [`WovenModel::param_vector`] that are fitted.
    fn free(self) -> Vec<usize> {
        let mut f = vec![0, 1, 2];
        if self.secant() {
            f.push(3);
        }
        f.extend([5, 6]);
        if self.occluded() {
            f.push(7);
        }
        f
    }
}

/// How residuals are weighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    #[default]
    Relative,
    Absolute,
}

/// Fit settings.
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    pub model: FitModel,
    /// τ when it is not fitted (all models without the secant path). Default 0.
    pub fixed_tau: f64,
    /// ρ, never fitted (only k·ρ is identifiable). Default 1.
    pub fixed_rho: f64,
    pub weighting: Weighting,
    /// Solver tolerances and budget (bounds are set by the fit).
    pub lm: LmOptions,
    /// LM runs from this many of the best-ranked starts (of 6).
    pub n_full_starts: usize,
    /// Above this many samples the multi-start runs on a 40-point subset first.
    pub subset_above: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            model: FitModel::Baseline,
            fixed_tau: 0.0,
            fixed_rho: 1.0,
            weighting: Weighting::Relative,
            lm: LmOptions {
                ftol: 1e-10,
                xtol: 1e-10,
                gtol: 1e-10,
                max_evaluations: 400,
                ..LmOptions::default()
            },
            n_full_starts: 2,
            subset_above: 200,
        }
    }
}

/// A fitted parameter with its standard error (None when the covariance is unavailable).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FittedValue {
    pub name: &'static str,
    pub value: f64,
    pub standard_error: Option<f64>,
}

/// One start of the multi-start, for the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StartOutcome {
    pub start: Vec<f64>,
    pub rss: f64,
    pub termination: Termination,
    pub n_evaluations: usize,
}

/// The result of [`fit_btdf`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BtdfFit {
    pub fit_model: FitModel,
    /// The fitted model (fixed τ, ρ included; extensions as fitted).
    pub model: WovenModel,
    /// Free parameters, in fit order, with standard errors.
    pub fitted: Vec<FittedValue>,
    /// a_d = k_d·e^{−τ}·ρ and a_s (for the secant path: at normal incidence), with SEs.
    pub a_d: FittedValue,
    pub a_s: FittedValue,
    /// Report of the winning start (params = free parameters; RSS weighted as `weighting`).
    pub report: LmReport,
    pub weighting: Weighting,
    pub n_points: usize,
    /// √(mean of (f − y)²) in the data's units (1/sr), whatever the weighting.
    pub rmse_abs: f64,
    /// √(mean of ((f − y)/y)²) over samples with y > 0.
    pub rmse_rel: f64,
    /// Bayesian information criterion m·ln(RSS/m) + p·ln m of the weighted residuals: lower is
    /// better; compares models fitted to the same samples.
    pub bic: f64,
    pub starts: Vec<StartOutcome>,
}

impl BtdfFit {
    pub fn converged(&self) -> bool {
        self.report.converged()
    }
    /// The paper's parameter record (what `FABRIC.json`'s "btdf" key holds).
    pub fn params(&self) -> WovenBtdfParams {
        self.model.params
    }
}

/// Why a fit could not even start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("no transmission samples to fit ({n_total} samples given)")]
    NoTransmissionSamples { n_total: usize },
    #[error("{n_points} transmission samples cannot determine {n_params} parameters")]
    TooFewPoints { n_points: usize, n_params: usize },
    #[error("fixed {field} = {value} is invalid (must be finite and ≥ 0{extra})")]
    BadFixed {
        field: &'static str,
        value: f64,
        extra: &'static str,
    },
    #[error("every start was rejected by the model (first: {first:?})")]
    AllStartsInvalid { first: Vec<f64> },
}

const G_BOUND: f64 = 0.9995;

/// The BTDF fit as a [`LeastSquares`] problem over the free parameters of a [`FitModel`]
/// (weighted residuals as in the module doc). [`fit_btdf`] builds and solves it; it is public so
/// that other solvers (benchmarks, the scipy comparison) can be run on exactly the same problem.
#[derive(Debug, Clone)]
pub struct BtdfProblem {
    template: WovenModel,
    free: Vec<usize>,
    dirs: Vec<(DVec3, DVec3)>,
    y: Vec<f64>,
    weight: Vec<f64>,
}

impl BtdfProblem {
    /// The fit problem of `options.model` on the transmission samples of `samples`, with the
    /// template (fixed τ, ρ; extension starting values) [`fit_btdf`] uses.
    pub fn new(samples: &[GonioSample], options: &FitOptions) -> Result<Self, FitError> {
        for (field, value) in [("tau", options.fixed_tau), ("rho", options.fixed_rho)] {
            if !(value.is_finite() && value >= 0.0) || (field == "rho" && value == 0.0) {
                return Err(FitError::BadFixed {
                    field,
                    value,
                    extra: if field == "rho" { ", rho > 0" } else { "" },
                });
            }
        }
        let data: Vec<&GonioSample> = samples
            .iter()
            .filter(|s| s.kind == SampleKind::Transmission)
            .collect();
        if data.is_empty() {
            return Err(FitError::NoTransmissionSamples {
                n_total: samples.len(),
            });
        }
        let free = options.model.free();
        if data.len() <= free.len() {
            return Err(FitError::TooFewPoints {
                n_points: data.len(),
                n_params: free.len(),
            });
        }
        let dirs: Vec<(DVec3, DVec3)> = data.iter().map(|s| (s.wi(), s.wo())).collect();
        let y: Vec<f64> = data.iter().map(|s| s.value).collect();
        let ymax = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let weight: Vec<f64> = match options.weighting {
            Weighting::Relative => {
                let floor = (1e-3 * ymax).max(f64::MIN_POSITIVE);
                y.iter().map(|v| 1.0 / v.abs().max(floor)).collect()
            }
            Weighting::Absolute => vec![1.0; y.len()],
        };
        let template = WovenModel {
            params: WovenBtdfParams {
                gap_transmittance: 0.0,
                k_d: 0.0,
                k_s: 0.0,
                tau: if options.model.secant() {
                    0.3
                } else {
                    options.fixed_tau
                },
                rho: options.fixed_rho,
                g_diff: 0.0,
                g_spec: 0.0,
            },
            gap: if options.model.occluded() {
                GapModel::Occluded { aspect: 0.1 }
            } else {
                GapModel::Uniform
            },
            path_length: if options.model.secant() {
                PathLength::Secant
            } else {
                PathLength::Fixed
            },
        };
        Ok(Self {
            template,
            free,
            dirs,
            y,
            weight,
        })
    }

    fn model_at(&self, x: &[f64]) -> WovenModel {
        let mut full = self.template.param_vector();
        for (&i, &v) in self.free.iter().zip(x) {
            full[i] = v;
        }
        self.template.with_param_vector(&full)
    }

    /// The model for the free-parameter vector `x`.
    pub fn model(&self, x: &[f64]) -> WovenModel {
        self.model_at(x)
    }

    /// Names of the free parameters, in vector order.
    pub fn free_names(&self) -> Vec<&'static str> {
        let names = self.template.param_names();
        self.free.iter().map(|&i| names[i]).collect()
    }

    /// The free-parameter vector of `model` (extension parameters it lacks are taken from the
    /// template).
    pub fn free_vector(&self, model: &WovenModel) -> Vec<f64> {
        let full = model.param_vector();
        let t = self.template.param_vector();
        self.free
            .iter()
            .map(|&i| full.get(i).copied().unwrap_or(t[i]))
            .collect()
    }

    /// The bounds [`fit_btdf`] imposes, in vector order.
    pub fn bounds(&self) -> Vec<Bound> {
        bounds_for(&self.free)
    }

    /// The same problem restricted to the samples at `indices`.
    fn restricted(&self, indices: &[usize]) -> Self {
        Self {
            template: self.template,
            free: self.free.clone(),
            dirs: indices.iter().map(|&i| self.dirs[i]).collect(),
            y: indices.iter().map(|&i| self.y[i]).collect(),
            weight: indices.iter().map(|&i| self.weight[i]).collect(),
        }
    }
}

impl LeastSquares for BtdfProblem {
    fn n_params(&self) -> usize {
        self.free.len()
    }
    fn n_residuals(&self) -> usize {
        self.y.len()
    }
    fn residuals(&self, x: &[f64], r: &mut [f64]) -> Option<()> {
        if x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let model = self.model_at(x);
        for (k, (wi, wo)) in self.dirs.iter().enumerate() {
            r[k] = self.weight[k] * (model.eval(*wi, *wo) - self.y[k]);
        }
        Some(())
    }
    fn jacobian(&self, x: &[f64], jac: &mut [f64]) -> Option<()> {
        let model = self.model_at(x);
        let n = self.free.len();
        let mut grad = [0.0; 8];
        for (k, (wi, wo)) in self.dirs.iter().enumerate() {
            model.eval_with_gradient(*wi, *wo, &mut grad[..model.n_params()]);
            for (j, &i) in self.free.iter().enumerate() {
                jac[k * n + j] = self.weight[k] * grad[i];
            }
        }
        Some(())
    }
}

fn bounds_for(free: &[usize]) -> Vec<Bound> {
    free.iter()
        .map(|&i| match i {
            5 | 6 => Bound::between(-G_BOUND, G_BOUND),
            7 => Bound::between(0.0, 10.0),
            _ => Bound::at_least(0.0),
        })
        .collect()
}

/// Solve the small linear least-squares problem for the amplitudes (I_D, k_d, k_s) with the
/// nonlinear parameters of `model` held; each is floored at `floor`.
fn linear_amplitudes(problem: &BtdfProblem, model: &WovenModel, floor: f64) -> [f64; 3] {
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    let mut grad = [0.0; 8];
    for (k, (wi, wo)) in problem.dirs.iter().enumerate() {
        model.eval_with_gradient(*wi, *wo, &mut grad[..model.n_params()]);
        // ∂f/∂(I_D, k_d, k_s) are the basis functions (f is linear in them).
        let row = [grad[0], grad[1], grad[2]].map(|g| g * problem.weight[k]);
        let yk = problem.y[k] * problem.weight[k];
        for a in 0..3 {
            atb[a] += row[a] * yk;
            for b in 0..3 {
                ata[a][b] += row[a] * row[b];
            }
        }
    }
    // Tiny ridge so a degenerate basis (g_diff = 0 makes the diffuse lobe a constant, like
    // I_D) still solves.
    let tr = (ata[0][0] + ata[1][1] + ata[2][2]).max(f64::MIN_POSITIVE);
    for (a, row) in ata.iter_mut().enumerate() {
        row[a] += 1e-9 * tr;
    }
    let m = nalgebra::Matrix3::from_fn(|i, j| ata[i][j]);
    let v = nalgebra::Vector3::from(atb);
    let sol = m
        .cholesky()
        .map(|c| c.solve(&v))
        .unwrap_or_else(|| nalgebra::Vector3::repeat(floor));
    [sol[0], sol[1], sol[2]].map(|a| if a.is_finite() { a.max(floor) } else { floor })
}

/// Swap (k_d, g_diff) with (k_s, g_spec) in the report when g_diff > g_spec (the BTDF is
/// unchanged; see the module doc). Covariance rows and columns are permuted alike.
fn relabel_lobes(report: &mut LmReport, free: &[usize]) {
    let pos = |i: usize| {
        free.iter()
            .position(|&f| f == i)
            .expect("lobe parameters are free")
    };
    let (kd, ks, gd, gs) = (pos(1), pos(2), pos(5), pos(6));
    if report.params[gd] <= report.params[gs] {
        return;
    }
    let mut perm: Vec<usize> = (0..free.len()).collect();
    perm.swap(kd, ks);
    perm.swap(gd, gs);
    report.params = perm.iter().map(|&j| report.params[j]).collect();
    if let Uncertainty::Estimated {
        covariance,
        standard_errors,
        ..
    } = &mut report.uncertainty
    {
        *covariance = perm
            .iter()
            .map(|&a| perm.iter().map(|&b| covariance[a][b]).collect())
            .collect();
        *standard_errors = perm.iter().map(|&j| standard_errors[j]).collect();
    }
}

/// Fit the woven BTDF to the transmission samples of `samples`.
pub fn fit_btdf(samples: &[GonioSample], options: &FitOptions) -> Result<BtdfFit, FitError> {
    let problem = BtdfProblem::new(samples, options)?;
    let free = problem.free.clone();
    let (dirs, y) = (&problem.dirs, &problem.y);
    let lm_options = LmOptions {
        bounds: Some(bounds_for(&free)),
        ..options.lm.clone()
    };
    // The starts skip the covariance; the winner gets it below.
    let start_options = LmOptions {
        uncertainty: false,
        ..lm_options.clone()
    };
    let mean_y = y.iter().map(|v| v.abs()).sum::<f64>() / y.len() as f64;
    let floor = 1e-3 * mean_y.max(f64::MIN_POSITIVE);

    // Stage 1 runs on a subset when the data are large.
    let stage1 = if y.len() > options.subset_above {
        let data: Vec<GonioSample> = samples
            .iter()
            .filter(|s| s.kind == SampleKind::Transmission)
            .cloned()
            .collect();
        let idx = crate::subset::select_subset(&data, 40);
        if idx.len() > free.len() {
            problem.restricted(&idx)
        } else {
            problem.clone()
        }
    } else {
        problem.clone()
    };
    let sub_y = &stage1.y;
    let used_subset = sub_y.len() < y.len();

    // Rank the grid starts by their RSS after the linear amplitude solve.
    let mut ranked: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut r_buf = vec![0.0; sub_y.len()];
    for g_diff in [-0.2, 0.3] {
        for g_spec in [0.6, 0.85, 0.95] {
            let mut m = problem.template;
            m.params.g_diff = g_diff;
            m.params.g_spec = g_spec;
            let [i_d, k_d, k_s] = linear_amplitudes(&stage1, &m, floor);
            m.params.gap_transmittance = i_d;
            m.params.k_d = k_d;
            m.params.k_s = k_s;
            let full = m.param_vector();
            let x0: Vec<f64> = free.iter().map(|&i| full[i]).collect();
            let rss0 = match stage1.residuals(&x0, &mut r_buf) {
                Some(()) => r_buf.iter().map(|v| v * v).sum(),
                None => f64::INFINITY,
            };
            ranked.push((rss0, x0));
        }
    }
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));

    let better = |rep: &LmReport, b: &Option<LmReport>| match b {
        None => true,
        Some(b) => match (rep.converged(), b.converged()) {
            (true, false) => true,
            (false, true) => false,
            _ => rep.rss < b.rss,
        },
    };
    let mut starts = Vec::new();
    let mut best: Option<LmReport> = None;
    for (_, x0) in ranked.iter().take(options.n_full_starts.max(1)) {
        let rep = lm::minimize(&stage1, x0, &start_options);
        starts.push(StartOutcome {
            start: x0.clone(),
            rss: rep.rss,
            termination: rep.termination,
            n_evaluations: rep.n_evaluations,
        });
        if better(&rep, &best) {
            best = Some(rep);
        }
    }
    let mut report = best.expect("at least one start ran");
    if report.termination == Termination::InvalidStart {
        return Err(FitError::AllStartsInvalid {
            first: starts[0].start.clone(),
        });
    }
    if used_subset {
        // Polish on all samples from the subset optimum.
        report = lm::minimize(&problem, &report.params, &lm_options);
        if report.termination == Termination::InvalidStart {
            return Err(FitError::AllStartsInvalid {
                first: starts[0].start.clone(),
            });
        }
    }
    if !used_subset && options.lm.uncertainty {
        report.uncertainty = lm::uncertainty_at(&problem, &report.params, Some(&bounds_for(&free)));
    }
    relabel_lobes(&mut report, &free);
    let model = problem.model_at(&report.params);
    let names = model.param_names();
    let se = report.uncertainty.standard_errors().map(<[f64]>::to_vec);
    let fitted: Vec<FittedValue> = free
        .iter()
        .enumerate()
        .map(|(j, &i)| FittedValue {
            name: names[i],
            value: report.params[j],
            standard_error: se.as_ref().map(|s| s[j]),
        })
        .collect();
    // a = k·e^{−τ}·ρ; with τ free its SE comes from the delta method on (k, τ).
    let att = (-model.params.tau).exp() * model.params.rho;
    let product = |name: &'static str, k_index: usize| {
        let j = free.iter().position(|&i| i == k_index).expect("k is free");
        let k = report.params[j];
        let standard_error = match &report.uncertainty {
            Uncertainty::Estimated { covariance, .. } => {
                let grad_k = att;
                match free.iter().position(|&i| i == 3) {
                    Some(t) => {
                        let grad_t = -k * att;
                        let var = grad_k * grad_k * covariance[j][j]
                            + 2.0 * grad_k * grad_t * covariance[j][t]
                            + grad_t * grad_t * covariance[t][t];
                        Some(var.max(0.0).sqrt())
                    }
                    None => Some(grad_k * covariance[j][j].max(0.0).sqrt()),
                }
            }
            Uncertainty::Unavailable { .. } => None,
        };
        FittedValue {
            name,
            value: k * att,
            standard_error,
        }
    };
    let a_d = product("a_d", 1);
    let a_s = product("a_s", 2);
    let m = y.len() as f64;
    let (mut sq_abs, mut sq_rel, mut n_rel) = (0.0, 0.0, 0usize);
    for ((wi, wo), &yk) in dirs.iter().zip(y) {
        let d = model.eval(*wi, *wo) - yk;
        sq_abs += d * d;
        if yk > 0.0 {
            sq_rel += (d / yk).powi(2);
            n_rel += 1;
        }
    }
    let p = free.len() as f64;
    let bic = m * (report.rss.max(f64::MIN_POSITIVE) / m).ln() + p * m.ln();
    Ok(BtdfFit {
        fit_model: options.model,
        model,
        fitted,
        a_d,
        a_s,
        n_points: y.len(),
        rmse_abs: (sq_abs / m).sqrt(),
        rmse_rel: if n_rel > 0 {
            (sq_rel / n_rel as f64).sqrt()
        } else {
            0.0
        },
        bic,
        weighting: options.weighting,
        report,
        starts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::klems::{KlemsBasis, KlemsDirection, KlemsMatrix};
    use crate::subset::select_subset;
    use crate::synth::{SynthOptions, lace_like_truth, shade_like_truth, synth_measurement};

    fn fit(samples: &[GonioSample], model: FitModel) -> BtdfFit {
        fit_btdf(
            samples,
            &FitOptions {
                model,
                ..FitOptions::default()
            },
        )
        .expect("fit runs")
    }

    /// |estimate − truth| ≤ 3 standard errors for I_D, a_d, a_s, g_diff, g_spec.
    fn assert_within_3se(f: &BtdfFit, truth: &WovenModel) {
        let t = truth.params;
        let se = |v: &FittedValue| v.standard_error.expect("covariance estimated");
        let by_name = |n: &str| f.fitted.iter().find(|v| v.name == n).expect("fitted");
        for (v, want) in [
            (by_name("gap_transmittance"), t.gap_transmittance),
            (&f.a_d, t.a_d()),
            (&f.a_s, t.a_s()),
            (by_name("g_diff"), t.g_diff),
            (by_name("g_spec"), t.g_spec),
        ] {
            let z = (v.value - want) / se(v);
            assert!(
                z.abs() < 3.0,
                "{}: {} vs truth {want} (se {}, z {z:.2})",
                v.name,
                v.value,
                se(v)
            );
        }
    }

    #[test]
    fn forty_well_chosen_points_recover_the_truth_within_the_noise() {
        let truth = lace_like_truth();
        let data = synth_measurement(&truth, &SynthOptions::default());
        let subset: Vec<GonioSample> = select_subset(&data, 40)
            .iter()
            .map(|&i| data[i].clone())
            .collect();
        let f = fit(&subset, FitModel::Baseline);
        assert!(f.converged(), "{:?}", f.report.termination);
        assert_within_3se(&f, &truth);
        // The residuals are the noise: 2 % relative.
        assert!((f.rmse_rel - 0.02).abs() < 0.008, "rmse_rel {}", f.rmse_rel);
        // And the directional lobe is pinned tightly.
        assert!(f.a_s.standard_error.expect("se") < 0.1 * f.a_s.value);
    }

    #[test]
    fn all_2400_points_recover_the_truth_within_the_noise() {
        let truth = lace_like_truth();
        let data = synth_measurement(&truth, &SynthOptions::default());
        let f = fit(&data, FitModel::Baseline);
        assert!(f.converged(), "{:?}", f.report.termination);
        assert_eq!(f.n_points, 2400);
        assert_within_3se(&f, &truth);
        assert!((f.rmse_rel - 0.02).abs() < 0.002, "rmse_rel {}", f.rmse_rel);
    }

    #[test]
    fn the_extensions_help_only_when_the_truth_has_them() {
        // Shade-like truth (occluded gaps + slant path): both extensions together fit to the
        // noise; the paper's model is far off.
        let shade = synth_measurement(&shade_like_truth(), &SynthOptions::default());
        let fits: Vec<BtdfFit> = FitModel::ALL.iter().map(|&m| fit(&shade, m)).collect();
        let best = fits
            .iter()
            .min_by(|a, b| a.bic.total_cmp(&b.bic))
            .expect("four fits");
        assert_eq!(best.fit_model, FitModel::OccludedSecant);
        assert!(best.rmse_rel < 0.025, "{}", best.rmse_rel);
        assert!(
            fits[0].rmse_rel > 0.5,
            "baseline on shade data: {}",
            fits[0].rmse_rel
        );
        for f in &fits[..3] {
            assert!(
                f.bic > best.bic + 1000.0,
                "{:?} bic {} vs {}",
                f.fit_model,
                f.bic,
                best.bic
            );
        }
        let truth = shade_like_truth();
        let aspect = best
            .fitted
            .iter()
            .find(|v| v.name == "gap_aspect")
            .expect("aspect");
        let tau = best.fitted.iter().find(|v| v.name == "tau").expect("tau");
        let GapModel::Occluded {
            aspect: true_aspect,
        } = truth.gap
        else {
            unreachable!("shade truth has occluded gaps")
        };
        assert!((aspect.value - true_aspect).abs() < 3.0 * aspect.standard_error.expect("se"));
        assert!((tau.value - truth.params.tau).abs() < 3.0 * tau.standard_error.expect("se"));

        // The paper's truth: the extensions buy nothing (BIC prefers the baseline).
        let lace = synth_measurement(&lace_like_truth(), &SynthOptions::default());
        let fits: Vec<BtdfFit> = FitModel::ALL.iter().map(|&m| fit(&lace, m)).collect();
        for f in &fits[1..] {
            assert!(
                f.bic > fits[0].bic,
                "{:?}: {} vs baseline {}",
                f.fit_model,
                f.bic,
                fits[0].bic
            );
            assert!(f.report.rss > 0.999 * fits[0].report.rss);
        }
    }

    #[test]
    fn klems_patch_samples_of_a_model_are_fitted_exactly() {
        let truth = lace_like_truth();
        let m = KlemsMatrix::from_fn(
            "Visible",
            KlemsDirection::TransmissionFront,
            &KlemsBasis::quarter(),
            |wi, wo| truth.eval(wi, wo),
        );
        let samples = m.to_gonio_samples();
        assert_eq!(samples.len(), 41 * 41);
        let f = fit(&samples, FitModel::Baseline);
        assert!(f.converged(), "{:?}", f.report.termination);
        assert!(f.rmse_rel < 1e-6, "rmse_rel {}", f.rmse_rel);
        assert!((f.a_s.value - truth.params.a_s()).abs() < 1e-6);
        assert!((f.params().g_spec - truth.params.g_spec).abs() < 1e-6);
    }

    #[test]
    fn lobes_are_labelled_directional_narrower() {
        let data = synth_measurement(&lace_like_truth(), &SynthOptions::default());
        for m in FitModel::ALL {
            let f = fit(&data[..600], m);
            assert!(
                f.params().g_spec >= f.params().g_diff,
                "{m:?}: {:?}",
                f.params()
            );
        }
    }

    #[test]
    fn a_starved_fit_says_it_did_not_converge() {
        let data = synth_measurement(&lace_like_truth(), &SynthOptions::default());
        let opts = FitOptions {
            lm: LmOptions {
                max_evaluations: 3,
                ..FitOptions::default().lm
            },
            ..FitOptions::default()
        };
        let f = fit_btdf(&data, &opts).expect("runs");
        assert!(!f.converged());
        assert_eq!(f.report.termination, Termination::LostPatience);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let refl = vec![
            GonioSample {
                kind: SampleKind::Reflection,
                ..GonioSample::transmission(0.0, 0.0, 10.0, 0.0, 1.0)
            };
            10
        ];
        assert!(matches!(
            fit_btdf(&refl, &FitOptions::default()),
            Err(FitError::NoTransmissionSamples { n_total: 10 })
        ));
        let few = vec![GonioSample::transmission(0.0, 0.0, 10.0, 0.0, 1.0); 3];
        assert!(matches!(
            fit_btdf(&few, &FitOptions::default()),
            Err(FitError::TooFewPoints { .. })
        ));
        let data = synth_measurement(&lace_like_truth(), &SynthOptions::default());
        let bad = FitOptions {
            fixed_rho: 0.0,
            ..FitOptions::default()
        };
        assert!(matches!(
            fit_btdf(&data, &bad),
            Err(FitError::BadFixed { field: "rho", .. })
        ));
    }

    #[test]
    fn fixed_tau_and_rho_only_rescale_k() {
        let data = synth_measurement(&lace_like_truth(), &SynthOptions::default());
        let a = fit(&data[..800], FitModel::Baseline);
        let b = fit_btdf(
            &data[..800],
            &FitOptions {
                fixed_tau: 0.4,
                fixed_rho: 0.8,
                ..FitOptions::default()
            },
        )
        .expect("fit");
        assert!((a.a_d.value - b.a_d.value).abs() < 1e-6 * a.a_d.value);
        assert!((b.params().k_s * (-0.4f64).exp() * 0.8 - a.params().k_s).abs() < 1e-6);
        assert_eq!(b.params().tau, 0.4);
        assert_eq!(b.params().rho, 0.8);
    }
}
