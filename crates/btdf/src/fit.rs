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
//! Relative by default, matching the multiplicative noise of goniophotometers (and of
//! [`crate::synth`]) and giving the dim diffuse samples a say next to a peak two orders of
//! magnitude brighter. `Weighting::Relative` divides by the data, r = (f − y)/max(|y|, 10⁻³·max|y|);
//! the default `Weighting::RelativeToFit` searches with those weights and then re-solves twice
//! with the weights 1/max(f̂, 10⁻³·max f̂) of the fitted values f̂ (iteratively reweighted least
//! squares). Dividing by the noisy data favours samples whose noise came out low and biases
//! the amplitudes by about −2σ² (for σ = 2 %: −0.08 %, comparable to the standard error of a_s
//! on 2400 samples); the fitted values carry no noise. `Weighting::Absolute` uses r = f − y.
//!
//! # Global search, then LM
//!
//! The model is linear in the amplitudes (I_D, k_d, k_s) for fixed lobe asymmetries, so the fit
//! first maps the *projected* RSS — the RSS with the best non-negative amplitudes — over a
//! dense grid of (g_diff, g_spec) ∈ [−0.95, 0.999]² ([`crate::scan`], variable projection; for
//! the extensions at a few values of the gap aspect and τ as well). This uses every sample,
//! whatever the layout (goniometer grid, Klems patches), and needs no start. LM then runs on all
//! parameters from the [`FitOptions::n_full_starts`] best local minima of that map, however far
//! behind the first (a sharp lobe between grid values can hide its basin's true depth); the run
//! with the lowest RSS wins, and its report says whether it met a convergence test. The
//! paper's 40-point subset is an option of the caller (`lacelab fit --points 40`), not part of
//! the search.
//!
//! The two lobes are interchangeable (swapping (k_d, g_diff) with (k_s, g_spec) gives the same
//! BTDF), so after the fit they are labelled such that g_spec ≥ g_diff: the directional lobe is
//! the narrower forward one.

use serde::Serialize;

use crate::fit_common::{
    FitQuality, ObservationData, better, reweight_by_fit, weights, weights_floored,
};
use crate::gonio::{GonioSample, SampleKind};
use crate::hg::one_minus_cos;
use crate::lm::{self, Bound, LeastSquares, LmOptions, LmReport, Termination, Uncertainty};
use crate::observe::Observation;
use crate::params::WovenBtdfParams;
use crate::scan;
use crate::trust::{BoundWarning, IncidenceResiduals, bound_warnings, residuals_by_incidence};
use crate::woven::is_transmission;
use crate::woven::{DirectModel, GapModel, MAX_PARAMS, PathLength, WovenModel};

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

    /// Indices into the parameter vector of `template` (a model of this kind) that are fitted:
    /// the amplitudes, τ with the secant path, the lobe asymmetries, and every extension
    /// parameter the template has.
    fn free(self, template: &WovenModel) -> Vec<usize> {
        let names = template.param_names();
        names
            .iter()
            .enumerate()
            .filter(|(_, n)| **n != "rho" && (**n != "tau" || self.secant()))
            .map(|(i, _)| i)
            .collect()
    }
}

/// Whether the fit includes the direct (unscattered) transmission term ([`crate::DirectModel`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DirectFit {
    /// Fitted when some observation can see it (a Klems patch average, a detector aperture
    /// around straight through), left out for point samples, which cannot.
    #[default]
    Auto,
    /// Always fitted; an error when no observation can see it.
    Fit,
    /// Never fitted (the paper's model).
    Off,
}

/// How residuals are weighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// Relative to the fitted values (iteratively reweighted, see the module doc).
    #[default]
    RelativeToFit,
    /// Relative to the measured values.
    Relative,
    Absolute,
}

/// What the relative weightings do with the values at or below the floor 10⁻³·max y.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BelowFloor {
    /// Weighted 1/floor: their absolute error counts, at the scale of the floor.
    #[default]
    Floored,
    /// Left out of the fit (weight 0): the fit minimises exactly the floored relative RMS
    /// ([`BtdfFit::rms_rel_floored`]). Values that small are the noise floor of a dark
    /// measurement (a dark screen's Klems file holds thousands at 10⁻⁴ of its peak).
    Excluded,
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
    /// LM runs from this many of the best basins the global scan finds.
    pub n_full_starts: usize,
    /// Grid values of g per axis in the global scan ([`crate::scan::g_grid`]). Default 48.
    pub scan_size: usize,
    /// The direct transmission term. Default [`DirectFit::Auto`].
    pub direct: DirectFit,
    /// Values at or below the floor, with the relative weightings. Default
    /// [`BelowFloor::Floored`].
    pub below_floor: BelowFloor,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            model: FitModel::Baseline,
            fixed_tau: 0.0,
            fixed_rho: 1.0,
            weighting: Weighting::RelativeToFit,
            lm: LmOptions {
                ftol: 1e-10,
                xtol: 1e-10,
                gtol: 1e-10,
                max_evaluations: 400,
                ..LmOptions::default()
            },
            n_full_starts: 2,
            scan_size: 48,
            direct: DirectFit::Auto,
            below_floor: BelowFloor::Floored,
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

/// One LM run from a basin of the global scan, for the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StartOutcome {
    /// The start (free parameters, fit order).
    pub start: Vec<f64>,
    /// Projected RSS of the scan at the start.
    pub scan_rss: f64,
    /// RSS at the end of the run.
    pub rss: f64,
    pub termination: Termination,
    pub n_evaluations: usize,
}

/// The global scan, for the record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanSummary {
    /// Grid values per g axis.
    pub grid_size: usize,
    /// Extension parameter values scanned (aspect, τ), one scan each.
    pub n_extension_values: usize,
    /// Local minima of the projected RSS found on the grid (all extension values together).
    pub n_basins: usize,
    /// The lowest projected RSS on the grid.
    pub best_rss: f64,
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
    /// What the relative weighting did with the values at or below the floor.
    pub below_floor: BelowFloor,
    pub n_points: usize,
    /// √(mean of (f − y)²) in the data's units (1/sr), whatever the weighting.
    pub rmse_abs: f64,
    /// √(mean of ((f − y)/y)²) over samples with y > 0.
    pub rmse_rel: f64,
    /// √(mean of ((f − y)/y)²) over the samples above the floor, y > 10⁻³·max y: the relative
    /// error of the values that carry light, blind to the near-zero ones that dominate
    /// `rmse_rel` on dark data.
    pub rms_rel_floored: f64,
    /// Bayesian information criterion m·ln(RSS/m) + p·ln m of the weighted residuals: lower is
    /// better; compares models fitted to the same samples.
    pub bic: f64,
    /// Residual summary per nominal incidence.
    pub per_incidence: Vec<IncidenceResiduals>,
    /// Free parameters that ended on a bound.
    pub at_bounds: Vec<BoundWarning>,
    pub scan: ScanSummary,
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
    #[error("no reflection samples to fit ({n_total} samples given)")]
    NoReflectionSamples { n_total: usize },
    #[error("{n_points} samples cannot determine {n_params} parameters")]
    TooFewPoints { n_points: usize, n_params: usize },
    #[error("fixed {field} = {value} is invalid (must be finite and ≥ 0{extra})")]
    BadFixed {
        field: &'static str,
        value: f64,
        extra: &'static str,
    },
    #[error("sample {index} has the value {value}: {reason}")]
    BadValue {
        index: usize,
        value: f64,
        reason: &'static str,
    },
    #[error("every one of the {n_points} values is zero: there is nothing to fit")]
    AllZero { n_points: usize },
    #[error(
        "the direct transmission term was requested, but none of the {n_points} observations \
         can see it (point samples do not; a Klems patch average or a detector aperture does)"
    )]
    DirectUnobservable { n_points: usize },
    #[error("every start was rejected by the model (first: {first:?})")]
    AllStartsInvalid { first: Vec<f64> },
}

/// The values of observations to be fitted: finite, not negative, not all zero.
pub(crate) fn check_values(values: impl Iterator<Item = f64>) -> Result<usize, FitError> {
    let mut n = 0;
    let mut any_nonzero = false;
    for (index, value) in values.enumerate() {
        if !value.is_finite() {
            return Err(FitError::BadValue {
                index,
                value,
                reason: "not a finite number",
            });
        }
        if value < 0.0 {
            return Err(FitError::BadValue {
                index,
                value,
                reason: "negative (a BSDF is ≥ 0)",
            });
        }
        any_nonzero |= value > 0.0;
        n += 1;
    }
    if n > 0 && !any_nonzero {
        return Err(FitError::AllZero { n_points: n });
    }
    Ok(n)
}

/// Bounds of the lobe asymmetries in the LM polish.
pub const G_BOUND: f64 = 0.9995;

/// The BTDF fit as a [`LeastSquares`] problem over the free parameters of a [`FitModel`]
/// (weighted residuals as in the module doc). [`fit_btdf`] builds and solves it; it is public so
/// that other solvers (benchmarks, the scipy comparison) can be run on exactly the same problem.
#[derive(Debug, Clone)]
pub struct BtdfProblem {
    template: WovenModel,
    free: Vec<usize>,
    data: ObservationData,
    weight: Vec<f64>,
    /// Whether each observation is fitted (false: a value below the floor, excluded).
    fitted: Vec<bool>,
}

impl BtdfProblem {
    /// The fit problem of `options.model` on the transmission samples of `samples` (point
    /// samples), with the template (fixed τ, ρ; extension starting values) [`fit_btdf`] uses.
    pub fn new(samples: &[GonioSample], options: &FitOptions) -> Result<Self, FitError> {
        let obs: Vec<Observation> = samples
            .iter()
            .filter(|s| s.kind == SampleKind::Transmission)
            .map(Observation::point)
            .collect();
        if obs.is_empty() {
            return Err(FitError::NoTransmissionSamples {
                n_total: samples.len(),
            });
        }
        Self::from_observations(&obs, options)
    }

    /// The fit problem on the transmission observations of `observations` (any observation
    /// model: point samples, apertures, Klems patch averages).
    pub fn from_observations(
        observations: &[Observation],
        options: &FitOptions,
    ) -> Result<Self, FitError> {
        for (field, value) in [("tau", options.fixed_tau), ("rho", options.fixed_rho)] {
            if !(value.is_finite() && value >= 0.0) || (field == "rho" && value == 0.0) {
                return Err(FitError::BadFixed {
                    field,
                    value,
                    extra: if field == "rho" { ", rho > 0" } else { "" },
                });
            }
        }
        let transmission = || {
            observations
                .iter()
                .filter(|o| o.kind == SampleKind::Transmission)
        };
        let sees_direct = transmission().any(|o| !o.direct.is_empty());
        let with_direct = match options.direct {
            DirectFit::Auto => sees_direct,
            DirectFit::Fit if !sees_direct => {
                return Err(FitError::DirectUnobservable {
                    n_points: transmission().count(),
                });
            }
            DirectFit::Fit => true,
            DirectFit::Off => false,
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
            direct: if with_direct {
                DirectModel::Holes {
                    openness: 0.0,
                    aspect: 0.3,
                }
            } else {
                DirectModel::None
            },
        };
        let free = options.model.free(&template);
        let data = ObservationData::gather(
            observations,
            SampleKind::Transmission,
            free.len(),
            with_direct,
        )?;
        let ymax = data.y.iter().fold(0.0f64, |m, v| m.max(*v));
        let fitted: Vec<bool> = data
            .y
            .iter()
            .map(|&v| {
                options.below_floor == BelowFloor::Floored
                    || options.weighting == Weighting::Absolute
                    || v > 1e-3 * ymax
            })
            .collect();
        let mut weight = weights(&data.y, options.weighting);
        for (w, &keep) in weight.iter_mut().zip(&fitted) {
            if !keep {
                *w = 0.0;
            }
        }
        Ok(Self {
            template,
            free,
            data,
            weight,
            fitted,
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
        bounds_for(&self.free_names())
    }

    /// Whether the problem fits the direct transmission term.
    pub fn has_direct(&self) -> bool {
        matches!(self.template.direct, DirectModel::Holes { .. })
    }

    /// Number of observations.
    pub fn n_observations(&self) -> usize {
        self.data.y.len()
    }

    /// Measured values, in observation order.
    pub fn values(&self) -> &[f64] {
        &self.data.y
    }

    /// Nominal incidence polar angles (degrees), in observation order.
    pub fn incidence_deg(&self) -> &[f64] {
        &self.data.theta_i_deg
    }

    /// What `model` predicts for observation `k` (the probe average and the direct term seen).
    pub fn predict(&self, model: &WovenModel, k: usize) -> f64 {
        let scattered: f64 = self
            .data
            .probes(k)
            .iter()
            .map(|p| p.weight * model.eval(p.wi, p.wo))
            .sum();
        let direct: f64 = self
            .data
            .direct(k)
            .iter()
            .map(|d| d.weight * model.direct_transmittance(d.wi.z))
            .sum();
        scattered + direct
    }

    /// The same problem with relative weights 1/max(f_k, 10⁻³·max f) from `model`'s
    /// predictions f_k instead of the data.
    fn weighted_by_model(&self, model: &WovenModel) -> Self {
        let f: Vec<f64> = (0..self.data.y.len())
            .map(|k| self.predict(model, k))
            .collect();
        let mut weight = weights_floored(&f, &self.data.y);
        for (w, &keep) in weight.iter_mut().zip(&self.fitted) {
            if !keep {
                *w = 0.0;
            }
        }
        Self {
            weight,
            ..self.clone()
        }
    }

    /// Local minima of the projected RSS (variable projection, see [`crate::scan`]) over the
    /// g grid and the extension values, best first, as free-parameter start vectors with their
    /// projected RSS; and how many extension values were scanned.
    fn global_basins(&self, scan_size: usize) -> (Vec<(Vec<f64>, f64)>, usize) {
        let grid = scan::g_grid(scan_size);
        let aspects: &[f64] = if matches!(self.template.gap, GapModel::Occluded { .. }) {
            &[0.0, 0.15, 0.4]
        } else {
            &[0.0]
        };
        let taus: Vec<f64> = if self.template.path_length == PathLength::Secant {
            vec![0.0, 0.4, 1.2]
        } else {
            vec![self.template.params.tau]
        };
        // Hole aspects (thickness / diameter) of the direct term: open to 55°, 31°, 17° cut-off.
        let hole_aspects: &[f64] = if self.has_direct() {
            &[0.05, 0.7, 1.6, 3.3]
        } else {
            &[0.0]
        };
        let wy: Vec<f64> = self
            .data
            .y
            .iter()
            .zip(&self.weight)
            .map(|(y, w)| y * w)
            .collect();
        let mut out: Vec<(Vec<f64>, f64)> = Vec::new();
        let mut n_ext = 0;
        for (&aspect, &tau, &hole_aspect) in aspects.iter().flat_map(|a| {
            taus.iter()
                .flat_map(move |t| hole_aspects.iter().map(move |h| (a, t, h)))
        }) {
            {
                n_ext += 1;
                let mut m = self.template;
                m.params.tau = tau;
                if let GapModel::Occluded { .. } = m.gap {
                    m.gap = GapModel::Occluded { aspect };
                }
                if let DirectModel::Holes { .. } = m.direct {
                    m.direct = DirectModel::Holes {
                        openness: 1.0,
                        aspect: hole_aspect,
                    };
                }
                let direct_col: Option<Vec<f64>> = self.has_direct().then(|| {
                    (0..self.data.y.len())
                        .map(|k| {
                            self.weight[k]
                                * self
                                    .data
                                    .direct(k)
                                    .iter()
                                    .map(|d| d.weight * m.direct_transmittance(d.wi.z))
                                    .sum::<f64>()
                        })
                        .collect()
                });
                let rho = m.params.rho;
                let mut sp = Vec::with_capacity(self.data.probes.len());
                for k in 0..self.data.y.len() {
                    for p in self.data.probes(k) {
                        if !is_transmission(p.wi, p.wo) {
                            continue;
                        }
                        let mu = p.wi.z.abs();
                        sp.push(scan::ScanProbe {
                            obs: k,
                            weight: p.weight * self.weight[k],
                            one_minus_cos: one_minus_cos(p.wi, p.wo),
                            gap: m.gap_factor(mu).0,
                            attenuation: rho * (-tau * m.path_factor(mu)).exp(),
                        });
                    }
                }
                for b in scan::scan(&sp, &wy, &grid, direct_col.as_deref()) {
                    let mut mb = m;
                    mb.params.g_diff = b.g_diff;
                    mb.params.g_spec = b.g_spec;
                    [mb.params.gap_transmittance, mb.params.k_d, mb.params.k_s] =
                        [b.amplitudes[0], b.amplitudes[1], b.amplitudes[2]];
                    if let DirectModel::Holes { aspect, .. } = mb.direct {
                        mb.direct = DirectModel::Holes {
                            openness: b.amplitudes[3].min(1.0),
                            aspect,
                        };
                    }
                    out.push((self.free_vector(&mb), b.rss));
                }
            }
        }
        out.sort_by(|a, b| a.1.total_cmp(&b.1));
        (out, n_ext)
    }
}

impl LeastSquares for BtdfProblem {
    fn n_params(&self) -> usize {
        self.free.len()
    }
    fn n_residuals(&self) -> usize {
        self.data.y.len()
    }
    fn data_norm(&self) -> Option<f64> {
        Some(
            self.data
                .y
                .iter()
                .zip(&self.weight)
                .map(|(y, w)| (y * w).powi(2))
                .sum::<f64>()
                .sqrt(),
        )
    }
    fn residuals(&self, x: &[f64], r: &mut [f64]) -> Option<()> {
        if x.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let model = self.model_at(x);
        for (k, rk) in r.iter_mut().enumerate() {
            *rk = self.weight[k] * (self.predict(&model, k) - self.data.y[k]);
        }
        Some(())
    }
    fn jacobian(&self, x: &[f64], jac: &mut [f64]) -> Option<()> {
        let model = self.model_at(x);
        let n = self.free.len();
        let np = model.n_params();
        let mut grad = [0.0; MAX_PARAMS];
        for k in 0..self.data.y.len() {
            let mut acc = [0.0; MAX_PARAMS];
            for p in self.data.probes(k) {
                model.eval_with_gradient(p.wi, p.wo, &mut grad[..np]);
                for (a, g) in acc.iter_mut().zip(&grad[..np]) {
                    *a += p.weight * g;
                }
            }
            for d in self.data.direct(k) {
                model.direct_transmittance_with_gradient(d.wi.z, &mut grad[..np]);
                for (a, g) in acc.iter_mut().zip(&grad[..np]) {
                    *a += d.weight * g;
                }
            }
            for (j, &i) in self.free.iter().enumerate() {
                jac[k * n + j] = self.weight[k] * acc[i];
            }
        }
        Some(())
    }
}

fn bounds_for(free_names: &[&str]) -> Vec<Bound> {
    free_names
        .iter()
        .map(|&name| match name {
            "g_diff" | "g_spec" => Bound::between(-G_BOUND, G_BOUND),
            "gap_aspect" | "hole_aspect" => Bound::between(0.0, 10.0),
            "direct_openness" => Bound::between(0.0, 1.0),
            _ => Bound::at_least(0.0),
        })
        .collect()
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

/// Fit the woven BTDF to the transmission samples of `samples` (point samples).
pub fn fit_btdf(samples: &[GonioSample], options: &FitOptions) -> Result<BtdfFit, FitError> {
    let problem = BtdfProblem::new(samples, options)?;
    fit_problem(&problem, options)
}

/// Fit the woven BTDF to the transmission observations of `observations` (any observation
/// model, e.g. [`crate::KlemsMatrix::to_observations`]).
pub fn fit_btdf_observations(
    observations: &[Observation],
    options: &FitOptions,
) -> Result<BtdfFit, FitError> {
    let problem = BtdfProblem::from_observations(observations, options)?;
    fit_problem(&problem, options)
}

fn fit_problem(problem: &BtdfProblem, options: &FitOptions) -> Result<BtdfFit, FitError> {
    let free = problem.free.clone();
    let free_names = problem.free_names();
    let y = &problem.data.y;
    let lm_options = LmOptions {
        bounds: Some(bounds_for(&free_names)),
        ..options.lm.clone()
    };
    // The starts skip the covariance; the winner gets it below.
    let start_options = LmOptions {
        uncertainty: false,
        ..lm_options.clone()
    };
    let mean_y = y.iter().map(|v| v.abs()).sum::<f64>() / y.len() as f64;
    // Amplitudes the scan put exactly on 0 start just inside: a lobe of amplitude 0 has no
    // gradient in its g, which could then not move; the floor is far below any amplitude that
    // matters.
    let floor = 1e-6 * mean_y.max(f64::MIN_POSITIVE);
    let amp_positions: Vec<usize> = free_names
        .iter()
        .enumerate()
        .filter(|(_, n)| matches!(**n, "gap_transmittance" | "k_d" | "k_s" | "direct_openness"))
        .map(|(j, _)| j)
        .collect();

    let (basins, n_ext) = problem.global_basins(options.scan_size);
    let scan_summary = ScanSummary {
        grid_size: options.scan_size.max(2),
        n_extension_values: n_ext,
        n_basins: basins.len(),
        best_rss: basins.first().map_or(f64::INFINITY, |b| b.1),
    };
    let mut starts = Vec::new();
    let mut best: Option<LmReport> = None;
    // LM from the best basins by grid RSS, however far behind the first: a sharp lobe between
    // two grid values can leave its basin's grid RSS several times the best while LM from it
    // reaches the exact optimum (a backward lobe g = −0.93 on a 48-value grid: 2.3× the best
    // basin's grid RSS, and RSS 0 after LM, where the best basin's LM stays at 0.16).
    for (x0, scan_rss) in basins
        .iter()
        .filter(|b| b.1.is_finite())
        .take(options.n_full_starts.max(1))
    {
        let mut x0 = x0.clone();
        for &j in &amp_positions {
            x0[j] = x0[j].max(floor);
        }
        let rep = lm::minimize(problem, &x0, &start_options);
        starts.push(StartOutcome {
            start: x0,
            scan_rss: *scan_rss,
            rss: rep.rss,
            termination: rep.termination,
            n_evaluations: rep.n_evaluations,
        });
        if better(&rep, best.as_ref()) {
            best = Some(rep);
        }
    }
    let Some(mut report) = best else {
        return Err(FitError::AllStartsInvalid { first: Vec::new() });
    };
    if report.termination == Termination::InvalidStart {
        return Err(FitError::AllStartsInvalid {
            first: starts[0].start.clone(),
        });
    }
    // Relative weighting against the fitted model rather than the noisy data (see the module
    // doc): two reweighted passes from the optimum.
    let reweighted = reweight_by_fit(
        problem,
        &mut report,
        options.weighting,
        &start_options,
        |p, x| p.weighted_by_model(&p.model_at(x)),
    );
    // The weighting the reported fit used: data weights when every reweighting pass was
    // declined (see `reweight_by_fit`).
    let weighting = match (options.weighting, &reweighted) {
        (Weighting::RelativeToFit, None) => Weighting::Relative,
        (w, _) => w,
    };
    let problem = reweighted.as_ref().unwrap_or(problem);
    if options.lm.uncertainty {
        report.uncertainty =
            lm::uncertainty_at(problem, &report.params, Some(&bounds_for(&free_names)));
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
    let predicted: Vec<f64> = (0..y.len()).map(|k| problem.predict(&model, k)).collect();
    let quality = FitQuality::new(y, &predicted, report.rss, free.len());
    let per_incidence = residuals_by_incidence(&problem.data.theta_i_deg, y, &predicted);
    let at_bounds = bound_warnings(&free_names, &report.params, &bounds_for(&free_names));
    Ok(BtdfFit {
        per_incidence,
        at_bounds,
        fit_model: options.model,
        model,
        fitted,
        a_d,
        a_s,
        n_points: y.len(),
        rmse_abs: quality.rmse_abs,
        rmse_rel: quality.rmse_rel,
        rms_rel_floored: quality.rms_rel_floored,
        bic: quality.bic,
        weighting,
        below_floor: options.below_floor,
        report,
        scan: scan_summary,
        starts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::klems::{KlemsBasis, KlemsDirection, KlemsMatrix};
    use crate::subset::select_subset;
    use crate::synth::{
        SynthOptions, lace_like_truth, shade_like_truth, synth_grid, synth_measurement,
    };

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

    /// Truths off the scan grid: a broad backward diffuse lobe, a near-delta peak, no gap light.
    fn hard_truths() -> [(&'static str, WovenModel); 3] {
        let m = |i_d, a_d, a_s, g_d, g_s| {
            WovenModel::baseline(WovenBtdfParams::from_products(i_d, a_d, a_s, g_d, g_s))
        };
        [
            ("backward diffuse lobe", m(0.012, 0.25, 0.40, -0.09, 0.87)),
            ("near-delta peak", m(0.03, 0.30, 0.20, 0.41, 0.998)),
            ("no gap light", m(0.0, 0.35, 0.45, 0.23, 0.93)),
        ]
    }

    fn fit_data_weighted(samples: &[GonioSample]) -> BtdfFit {
        fit_btdf(
            samples,
            &FitOptions {
                weighting: Weighting::Relative,
                ..FitOptions::default()
            },
        )
        .expect("fit runs")
    }

    /// Noisy (2 %) samples of `truth` at the patch centres of a Klems basis.
    fn klems_samples(truth: &WovenModel, basis: &KlemsBasis, seed: u64) -> Vec<GonioSample> {
        let m = KlemsMatrix::from_fn(
            "Visible",
            KlemsDirection::TransmissionFront,
            basis,
            |wi, wo| truth.eval(wi, wo),
        );
        crate::synth::with_relative_noise(m.to_gonio_samples(), 0.02, seed)
    }

    /// Brute force, written independently of the fit: a finer grid of (g_diff, g_spec) (both
    /// orders), basis columns from `WovenModel::eval`, amplitudes by projected coordinate
    /// descent, RSS from the residual vector. The lowest weighted RSS on the grid.
    fn brute_force_rss(samples: &[GonioSample], n: usize) -> f64 {
        let y: Vec<f64> = samples.iter().map(|s| s.value).collect();
        let ymax = y.iter().fold(0.0f64, |a, &b| a.max(b));
        let w: Vec<f64> = y.iter().map(|v| 1.0 / v.max(1e-3 * ymax)).collect();
        let grid: Vec<f64> = (0..n)
            .map(|i| -0.95 + (0.9995 + 0.95) * (i as f64 / (n - 1) as f64).powf(0.35))
            .collect();
        let col = |m: WovenModel| -> Vec<f64> {
            samples
                .iter()
                .zip(&w)
                .map(|(s, wk)| wk * m.eval(s.wi(), s.wo()))
                .collect()
        };
        let lobe = |g: f64| {
            col(WovenModel::baseline(WovenBtdfParams::from_products(
                0.0, 1.0, 0.0, g, 0.0,
            )))
        };
        let gap = col(WovenModel::baseline(WovenBtdfParams::from_products(
            1.0, 0.0, 0.0, 0.0, 0.0,
        )));
        let cols: Vec<Vec<f64>> = grid.iter().map(|&g| lobe(g)).collect();
        let wy: Vec<f64> = y.iter().zip(&w).map(|(a, b)| a * b).collect();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let mut best = f64::INFINITY;
        // The two lobes are interchangeable: a ≤ b covers every model.
        for a in 0..n {
            for b in a..n {
                let basis = [&gap, &cols[a], &cols[b]];
                let mut g = [[0.0; 3]; 3];
                let mut r = [0.0; 3];
                for i in 0..3 {
                    r[i] = dot(basis[i], &wy);
                    for j in 0..3 {
                        g[i][j] = dot(basis[i], basis[j]);
                    }
                }
                let mut c = [0.0f64; 3];
                for _ in 0..300 {
                    for j in 0..3 {
                        if g[j][j] <= 0.0 {
                            continue;
                        }
                        let s: f64 = (0..3).filter(|&k| k != j).map(|k| g[j][k] * c[k]).sum();
                        c[j] = ((r[j] - s) / g[j][j]).max(0.0);
                    }
                }
                let rss: f64 = (0..wy.len())
                    .map(|k| {
                        (c[0] * gap[k] + c[1] * cols[a][k] + c[2] * cols[b][k] - wy[k]).powi(2)
                    })
                    .sum();
                best = best.min(rss);
            }
        }
        best
    }

    #[test]
    fn hard_truths_on_the_goniometer_grid_are_recovered_and_beat_brute_force() {
        for (name, truth) in hard_truths() {
            let data = synth_measurement(
                &truth,
                &SynthOptions {
                    seed: 7,
                    ..SynthOptions::default()
                },
            );
            let f = fit(&data, FitModel::Baseline);
            assert!(f.converged(), "{name}: {:?}", f.report.termination);
            assert_within_3se(&f, &truth);
            // The search objective (weights from the data) against brute force on it.
            let f = fit_data_weighted(&data);
            let brute = brute_force_rss(&data, 90);
            assert!(
                f.report.rss <= brute * (1.0 + 1e-9),
                "{name}: fit RSS {} vs brute force {brute}",
                f.report.rss
            );
        }
    }

    #[test]
    fn hard_truths_on_a_klems_grid_are_recovered_and_beat_brute_force() {
        let basis = KlemsBasis::half();
        for (name, truth) in hard_truths() {
            let data = klems_samples(&truth, &basis, 3);
            let f = fit(&data, FitModel::Baseline);
            assert!(f.converged(), "{name}: {:?}", f.report.termination);
            assert_within_3se(&f, &truth);
            let f = fit_data_weighted(&data);
            let brute = brute_force_rss(&data, 70);
            assert!(
                f.report.rss <= brute * (1.0 + 1e-9),
                "{name}: fit RSS {} vs brute force {brute}",
                f.report.rss
            );
        }
    }

    #[test]
    fn reported_standard_errors_cover_the_truth_95_percent_of_the_time() {
        // 120-point fits of an off-grid truth over many noise seeds: the ±1.96 SE interval of
        // each of I_D, a_d, a_s, g_diff, g_spec should contain the truth about 95 % of the time.
        // (At 40 points the I_D/a_d pair is covered only ~90 % of the time: with so few diffuse
        // samples the estimates of that correlated pair are visibly non-normal.)
        let truth =
            WovenModel::baseline(WovenBtdfParams::from_products(0.03, 0.28, 0.5, 0.17, 0.91));
        let grid = synth_grid(&truth, &SynthOptions::default());
        let idx = select_subset(&grid, 120);
        let n_seeds = 200;
        let mut hits = [0usize; 5];
        for seed in 0..n_seeds {
            let noisy = crate::synth::with_relative_noise(grid.clone(), 0.02, 1000 + seed);
            let subset: Vec<GonioSample> = idx.iter().map(|&i| noisy[i].clone()).collect();
            let f = fit(&subset, FitModel::Baseline);
            let t = truth.params;
            let by_name = |n: &str| {
                f.fitted
                    .iter()
                    .find(|v| v.name == n)
                    .expect("fitted")
                    .clone()
            };
            let vals = [
                (by_name("gap_transmittance"), t.gap_transmittance),
                (f.a_d.clone(), t.a_d()),
                (f.a_s.clone(), t.a_s()),
                (by_name("g_diff"), t.g_diff),
                (by_name("g_spec"), t.g_spec),
            ];
            for (h, (v, want)) in hits.iter_mut().zip(vals) {
                let se = v.standard_error.expect("covariance estimated");
                if (v.value - want).abs() <= 1.96 * se {
                    *h += 1;
                }
            }
        }
        let rates: Vec<f64> = hits.iter().map(|&h| h as f64 / n_seeds as f64).collect();
        let pooled = hits.iter().sum::<usize>() as f64 / (5 * n_seeds) as f64;
        // Binomial sd of one rate at 200 draws is 1.5 %; of the pooled rate about 0.7 %
        // (the five are correlated, so less than √5 better).
        for r in &rates {
            assert!(
                (0.90..=0.99).contains(r),
                "coverage per parameter {rates:?}"
            );
        }
        assert!(
            (0.925..=0.975).contains(&pooled),
            "pooled coverage {pooled} ({rates:?})"
        );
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
        assert!(
            f.converged(),
            "{:?} {:?} rss {}",
            f.report.termination,
            f.report.optimality,
            f.report.rss
        );
        assert!(f.rmse_rel < 1e-6, "rmse_rel {}", f.rmse_rel);
        assert!((f.a_s.value - truth.params.a_s()).abs() < 1e-6);
        assert!((f.params().g_spec - truth.params.g_spec).abs() < 1e-6);
    }

    /// A truth with a direct term through round holes beside the scattered light.
    fn holes_truth() -> WovenModel {
        WovenModel {
            direct: DirectModel::Holes {
                openness: 0.06,
                aspect: 0.5,
            },
            ..WovenModel::baseline(WovenBtdfParams::from_products(0.008, 0.30, 0.35, 0.2, 0.88))
        }
    }

    /// The observations with values `truth` predicts, times seeded 2 % noise.
    fn observed(truth: &WovenModel, mut obs: Vec<Observation>, seed: u64) -> Vec<Observation> {
        let exact: Vec<GonioSample> = obs
            .iter()
            .map(|o| GonioSample::transmission(0.0, 0.0, 0.0, 0.0, o.predict(truth)))
            .collect();
        let noisy = crate::synth::with_relative_noise(exact, 0.02, seed);
        for (o, s) in obs.iter_mut().zip(noisy) {
            o.value = s.value;
        }
        obs
    }

    fn value_of(f: &BtdfFit, name: &str) -> FittedValue {
        f.fitted
            .iter()
            .find(|v| v.name == name)
            .unwrap_or_else(|| panic!("{name} fitted"))
            .clone()
    }

    /// Direct openness, hole aspect, I_D, a_d, a_s and the g's within 3 SE of the truth.
    fn assert_direct_within_3se(f: &BtdfFit, truth: &WovenModel) {
        let DirectModel::Holes { openness, aspect } = truth.direct else {
            unreachable!("truth has holes")
        };
        let t = truth.params;
        for (v, want) in [
            (value_of(f, "direct_openness"), openness),
            (value_of(f, "hole_aspect"), aspect),
            (value_of(f, "gap_transmittance"), t.gap_transmittance),
            (f.a_d.clone(), t.a_d()),
            (f.a_s.clone(), t.a_s()),
            (value_of(f, "g_diff"), t.g_diff),
            (value_of(f, "g_spec"), t.g_spec),
        ] {
            let se = v.standard_error.expect("covariance estimated");
            let z = (v.value - want) / se;
            assert!(
                z.abs() < 3.0,
                "{}: {} vs {want} (se {se}, z {z:.2})",
                v.name,
                v.value
            );
        }
    }

    #[test]
    fn direct_term_in_klems_diagonal_patches_is_recovered_apart_from_the_gap_light() {
        let basis = KlemsBasis::quarter();
        let m = KlemsMatrix::from_fn(
            "Visible",
            KlemsDirection::TransmissionFront,
            &basis,
            |_, _| 1.0,
        );
        let truth = holes_truth();
        let data = observed(&truth, m.to_observations(1, 2), 5);
        let f = fit_btdf_observations(&data, &FitOptions::default()).expect("fit runs");
        assert!(f.converged(), "{:?}", f.report.termination);
        assert!(f.model.direct != DirectModel::None, "{:?}", f.model);
        assert_direct_within_3se(&f, &truth);
        // The residuals are the noise.
        assert!((f.rmse_rel - 0.02).abs() < 0.004, "rmse_rel {}", f.rmse_rel);
        // Normal-incidence transmittance: direct + scattered, each as the truth's.
        let direct = f.model.direct_transmittance(1.0);
        let total = f.model.hemispherical_transmittance(glam::DVec3::Z);
        let truth_total = truth.hemispherical_transmittance(glam::DVec3::Z);
        assert!((direct / 0.06 - 1.0).abs() < 0.05, "direct {direct}");
        assert!(
            (total / truth_total - 1.0).abs() < 0.01,
            "{total} vs {truth_total}"
        );
        // Without the direct term the same data fit far worse: I_D cannot stand in for a
        // delta in the diagonal patches.
        let off = fit_btdf_observations(
            &data,
            &FitOptions {
                direct: DirectFit::Off,
                ..FitOptions::default()
            },
        )
        .expect("fit runs");
        assert_eq!(off.model.direct, DirectModel::None);
        assert!(off.bic > f.bic + 100.0, "{} vs {}", off.bic, f.bic);
    }

    #[test]
    fn direct_term_seen_through_a_detector_aperture_is_recovered() {
        let grid = SynthOptions {
            theta_o_deg: (0..8).map(|k| 12.0 * k as f64).collect(),
            phi_o_deg: (0..10).map(|k| 36.0 * k as f64).collect(),
            ..SynthOptions::default()
        };
        let truth = holes_truth();
        let obs: Vec<Observation> = synth_grid(&truth, &grid)
            .iter()
            .map(|s| Observation::with_aperture(s, 2.5, 2))
            .collect();
        // Every incidence has a straight-through sample (the θo = 0 ring repeats 10 times).
        assert_eq!(obs.iter().filter(|o| !o.direct.is_empty()).count(), 10 + 7);
        let data = observed(&truth, obs, 9);
        let f = fit_btdf_observations(&data, &FitOptions::default()).expect("fit runs");
        assert!(f.converged(), "{:?}", f.report.termination);
        assert_direct_within_3se(&f, &truth);
        // Point samples cannot see a delta: asking for the direct term there is an error.
        let points = synth_measurement(&truth, &grid);
        let err = fit_btdf(
            &points,
            &FitOptions {
                direct: DirectFit::Fit,
                ..FitOptions::default()
            },
        )
        .expect_err("unobservable");
        assert!(matches!(err, FitError::DirectUnobservable { .. }), "{err}");
        assert!(
            fit_btdf(&points, &FitOptions::default())
                .expect("fit")
                .model
                .direct
                == DirectModel::None
        );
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
