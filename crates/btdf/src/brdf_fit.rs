//! Fitting the reflection side, [`BrdfParams`] (Cook–Torrance GGX or Beckmann + Lambert), to
//! reflection observations: the same shape as the BTDF fit.
//!
//! Free parameters: `diffuse_reflectance` ρ_d ≥ 0, `specular_rate` k_s ≥ 0 (the paper's specular
//! reflection rate) and `roughness` α ∈ [[`ROUGHNESS_MIN`], 1]. The model is linear in (ρ_d, k_s)
//! for fixed α, so the global search is a 1-D scan of α (log-uniform) with the exact
//! non-negative amplitudes of [`crate::scan`]; LM on all three runs from the best local minima,
//! then the weights are taken from the fitted values as in the BTDF fit (`Weighting`). With no
//! distribution given both are fitted and the lower RSS is kept (same number of parameters).

use serde::Serialize;

use crate::fit::{FitError, FittedValue, Weighting};
use crate::fit_common::{
    FitQuality, ObservationData, better, reweight_by_fit, weights, weights_floored,
};
use crate::gonio::{GonioSample, SampleKind};
use crate::lm::{self, Bound, LeastSquares, LmOptions, LmReport, Termination};
use crate::observe::Observation;
use crate::params::{BrdfParams, MicrofacetDistribution};
use crate::scan::nnls3;
use crate::trust::{BoundWarning, IncidenceResiduals, bound_warnings, residuals_by_incidence};

/// Smallest roughness the fit considers (a near-mirror).
pub const ROUGHNESS_MIN: f64 = 1e-3;

/// Settings of [`fit_brdf`].
#[derive(Debug, Clone, PartialEq)]
pub struct BrdfFitOptions {
    /// The microfacet distribution; `None` fits both and keeps the better.
    pub distribution: Option<MicrofacetDistribution>,
    pub weighting: Weighting,
    pub lm: LmOptions,
    /// Roughness values in the scan (log-uniform over [ROUGHNESS_MIN, 1]).
    pub scan_size: usize,
    /// LM runs from this many of the best scan minima.
    pub n_full_starts: usize,
}

impl Default for BrdfFitOptions {
    fn default() -> Self {
        Self {
            distribution: None,
            weighting: Weighting::RelativeToFit,
            lm: LmOptions {
                ftol: 1e-10,
                xtol: 1e-10,
                gtol: 1e-10,
                max_evaluations: 400,
                ..LmOptions::default()
            },
            scan_size: 40,
            n_full_starts: 2,
        }
    }
}

/// The result of [`fit_brdf`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BrdfFit {
    pub params: BrdfParams,
    /// ρ_d, k_s, α with standard errors.
    pub fitted: Vec<FittedValue>,
    pub report: LmReport,
    pub weighting: Weighting,
    pub n_points: usize,
    /// √(mean of (f − y)²), 1/sr.
    pub rmse_abs: f64,
    /// √(mean of ((f − y)/y)²) over y > 0.
    pub rmse_rel: f64,
    /// √(mean of ((f − y)/y)²) over y > 10⁻³·max y.
    pub rms_rel_floored: f64,
    pub bic: f64,
    pub per_incidence: Vec<IncidenceResiduals>,
    pub at_bounds: Vec<BoundWarning>,
    /// RSS of each distribution tried (the kept one included).
    pub compared: Vec<(MicrofacetDistribution, f64)>,
}

impl BrdfFit {
    pub fn converged(&self) -> bool {
        self.report.converged()
    }
}

/// The BRDF fit as a least-squares problem over (ρ_d, k_s, α).
#[derive(Debug, Clone)]
pub struct BrdfProblem {
    distribution: MicrofacetDistribution,
    data: ObservationData,
    weight: Vec<f64>,
}

const NAMES: [&str; 3] = ["diffuse_reflectance", "specular_rate", "roughness"];

fn bounds() -> Vec<Bound> {
    vec![
        Bound::at_least(0.0),
        Bound::at_least(0.0),
        Bound::between(ROUGHNESS_MIN, 1.0),
    ]
}

impl BrdfProblem {
    /// The problem on the reflection observations of `observations`.
    pub fn from_observations(
        observations: &[Observation],
        distribution: MicrofacetDistribution,
        weighting: Weighting,
    ) -> Result<Self, FitError> {
        let data = ObservationData::gather(observations, SampleKind::Reflection, 3, false)?;
        let weight = weights(&data.y, weighting);
        Ok(Self {
            distribution,
            data,
            weight,
        })
    }

    /// The BRDF for the parameter vector (ρ_d, k_s, α).
    pub fn params(&self, x: &[f64]) -> BrdfParams {
        BrdfParams {
            diffuse_reflectance: x[0],
            specular_rate: x[1],
            roughness: x[2],
            distribution: self.distribution,
        }
    }

    /// What `brdf` predicts for observation `k`.
    pub fn predict(&self, brdf: &BrdfParams, k: usize) -> f64 {
        self.data
            .probes(k)
            .iter()
            .map(|p| p.weight * brdf.eval(p.wi, p.wo))
            .sum()
    }

    fn weighted_by(&self, brdf: &BrdfParams) -> Self {
        let f: Vec<f64> = (0..self.data.y.len())
            .map(|k| self.predict(brdf, k))
            .collect();
        Self {
            weight: weights_floored(&f, &self.data.y),
            ..self.clone()
        }
    }

    /// Local minima of the projected RSS over the roughness grid, best first: (x0, RSS).
    fn scan(&self, n: usize) -> Vec<(Vec<f64>, f64)> {
        let n = n.max(2);
        let alphas: Vec<f64> = (0..n)
            .map(|i| ROUGHNESS_MIN * (1.0 / ROUGHNESS_MIN).powf(i as f64 / (n - 1) as f64))
            .collect();
        let m = self.data.y.len();
        let wy: Vec<f64> = self
            .data
            .y
            .iter()
            .zip(&self.weight)
            .map(|(a, b)| a * b)
            .collect();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let lambert = BrdfParams {
            diffuse_reflectance: 1.0,
            specular_rate: 0.0,
            roughness: 1.0,
            distribution: self.distribution,
        };
        let col_of = |b: &BrdfParams| -> Vec<f64> {
            (0..m)
                .map(|k| self.weight[k] * self.predict(b, k))
                .collect()
        };
        let c0 = col_of(&lambert);
        let yy = dot(&wy, &wy);
        let rss: Vec<([f64; 3], f64)> = alphas
            .iter()
            .map(|&a| {
                let c1 = col_of(&BrdfParams {
                    diffuse_reflectance: 0.0,
                    specular_rate: 1.0,
                    roughness: a,
                    distribution: self.distribution,
                });
                let g01 = dot(&c0, &c1);
                let gram = [
                    [dot(&c0, &c0), g01, 0.0],
                    [g01, dot(&c1, &c1), 0.0],
                    [0.0, 0.0, 0.0],
                ];
                nnls3(&gram, &[dot(&c0, &wy), dot(&c1, &wy), 0.0], yy)
            })
            .collect();
        let mut out: Vec<(Vec<f64>, f64)> = (0..n)
            .filter(|&i| {
                (i == 0 || rss[i - 1].1 >= rss[i].1) && (i + 1 == n || rss[i + 1].1 >= rss[i].1)
            })
            .map(|i| (vec![rss[i].0[0], rss[i].0[1], alphas[i]], rss[i].1))
            .collect();
        out.sort_by(|a, b| a.1.total_cmp(&b.1));
        out
    }
}

impl LeastSquares for BrdfProblem {
    fn n_params(&self) -> usize {
        3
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
        let b = self.params(x);
        for (k, rk) in r.iter_mut().enumerate() {
            *rk = self.weight[k] * (self.predict(&b, k) - self.data.y[k]);
        }
        Some(())
    }
}

/// Fit the BRDF to the reflection samples of `samples` (point samples).
pub fn fit_brdf(samples: &[GonioSample], options: &BrdfFitOptions) -> Result<BrdfFit, FitError> {
    let obs: Vec<Observation> = samples
        .iter()
        .filter(|s| s.kind == SampleKind::Reflection)
        .map(Observation::point)
        .collect();
    if obs.is_empty() {
        return Err(FitError::NoReflectionSamples {
            n_total: samples.len(),
        });
    }
    fit_brdf_observations(&obs, options)
}

/// Fit the BRDF to the reflection observations of `observations`.
pub fn fit_brdf_observations(
    observations: &[Observation],
    options: &BrdfFitOptions,
) -> Result<BrdfFit, FitError> {
    let distributions = match options.distribution {
        Some(d) => vec![d],
        None => vec![
            MicrofacetDistribution::Ggx,
            MicrofacetDistribution::Beckmann,
        ],
    };
    let mut best: Option<BrdfFit> = None;
    let mut compared = Vec::new();
    for d in distributions {
        let f = fit_one(observations, d, options)?;
        compared.push((d, f.report.rss));
        if better(&f.report, best.as_ref().map(|b| &b.report)) {
            best = Some(f);
        }
    }
    let mut best = best.expect("at least one distribution");
    best.compared = compared;
    Ok(best)
}

fn fit_one(
    observations: &[Observation],
    distribution: MicrofacetDistribution,
    options: &BrdfFitOptions,
) -> Result<BrdfFit, FitError> {
    let problem = BrdfProblem::from_observations(observations, distribution, options.weighting)?;
    let lm_options = LmOptions {
        bounds: Some(bounds()),
        uncertainty: false,
        ..options.lm.clone()
    };
    let mean_y = problem.data.y.iter().sum::<f64>() / problem.data.y.len() as f64;
    let floor = 1e-6 * mean_y.max(f64::MIN_POSITIVE);
    let mut best: Option<LmReport> = None;
    for (mut x0, _) in problem
        .scan(options.scan_size)
        .into_iter()
        .take(options.n_full_starts.max(1))
    {
        x0[0] = x0[0].max(floor);
        x0[1] = x0[1].max(floor);
        let rep = lm::minimize(&problem, &x0, &lm_options);
        if better(&rep, best.as_ref()) {
            best = Some(rep);
        }
    }
    let Some(mut report) = best else {
        return Err(FitError::AllStartsInvalid { first: Vec::new() });
    };
    if report.termination == Termination::InvalidStart {
        return Err(FitError::AllStartsInvalid {
            first: report.params.clone(),
        });
    }
    let reweighted = reweight_by_fit(
        &problem,
        &mut report,
        options.weighting,
        &lm_options,
        |p, x| p.weighted_by(&p.params(x)),
    );
    let weighting = match (options.weighting, &reweighted) {
        (Weighting::RelativeToFit, None) => Weighting::Relative,
        (w, _) => w,
    };
    let problem = reweighted.as_ref().unwrap_or(&problem);
    if options.lm.uncertainty {
        report.uncertainty = lm::uncertainty_at(problem, &report.params, Some(&bounds()));
    }
    let params = problem.params(&report.params);
    let se = report.uncertainty.standard_errors().map(<[f64]>::to_vec);
    let fitted = NAMES
        .iter()
        .enumerate()
        .map(|(j, &name)| FittedValue {
            name,
            value: report.params[j],
            standard_error: se.as_ref().map(|s| s[j]),
        })
        .collect();
    let y = &problem.data.y;
    let predicted: Vec<f64> = (0..y.len()).map(|k| problem.predict(&params, k)).collect();
    let quality = FitQuality::new(y, &predicted, report.rss, 3);
    Ok(BrdfFit {
        params,
        fitted,
        per_incidence: residuals_by_incidence(&problem.data.theta_i_deg, y, &predicted),
        at_bounds: bound_warnings(&NAMES, &report.params, &bounds()),
        weighting,
        n_points: y.len(),
        rmse_abs: quality.rmse_abs,
        rmse_rel: quality.rmse_rel,
        rms_rel_floored: quality.rms_rel_floored,
        bic: quality.bic,
        report,
        compared: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::klems::{KlemsBasis, KlemsDirection, KlemsMatrix};
    use crate::synth::with_relative_noise;
    use crate::woven::{Side, direction_from_angles};

    /// Reflection samples of `brdf` on the goniometer grid (θi 0..84° by 12°, θo 0..84° by 6°,
    /// φo by 18°), with 2 % multiplicative noise.
    fn gonio_reflection(brdf: &BrdfParams, seed: u64) -> Vec<GonioSample> {
        let mut s = Vec::new();
        for i in 0..8 {
            let ti = 12.0 * i as f64;
            let wi = direction_from_angles(ti, 0.0, Side::Front);
            for k in 0..15 {
                for j in 0..20 {
                    let (to, po) = (6.0 * k as f64, 18.0 * j as f64);
                    let wo = direction_from_angles(to, po, Side::Front);
                    s.push(GonioSample {
                        kind: SampleKind::Reflection,
                        ..GonioSample::transmission(ti, 0.0, to, po, brdf.eval(wi, wo))
                    });
                }
            }
        }
        with_relative_noise(s, 0.02, seed)
    }

    fn assert_within_3se(f: &BrdfFit, truth: &BrdfParams) {
        let want = [
            truth.diffuse_reflectance,
            truth.specular_rate,
            truth.roughness,
        ];
        for (v, w) in f.fitted.iter().zip(want) {
            let se = v.standard_error.expect("covariance");
            assert!(
                (v.value - w).abs() < 3.0 * se,
                "{}: {} vs {w} (se {se})",
                v.name,
                v.value
            );
        }
    }

    #[test]
    fn goniometer_reflection_recovers_ggx_and_beckmann_truths() {
        for (d, rough) in [
            (MicrofacetDistribution::Ggx, 0.23),
            (MicrofacetDistribution::Beckmann, 0.41),
            (MicrofacetDistribution::Ggx, 0.07),
        ] {
            let truth = BrdfParams {
                diffuse_reflectance: 0.31,
                specular_rate: 0.12,
                roughness: rough,
                distribution: d,
            };
            let data = gonio_reflection(&truth, 5);
            let f = fit_brdf(&data, &BrdfFitOptions::default()).expect("fit");
            assert!(f.converged(), "{:?}", f.report.termination);
            assert_eq!(
                f.params.distribution, d,
                "the truth's distribution fits better"
            );
            assert_within_3se(&f, &truth);
            assert!((f.rmse_rel - 0.02).abs() < 0.003, "{}", f.rmse_rel);
        }
    }

    #[test]
    fn klems_reflection_patches_of_a_brdf_are_fitted_exactly() {
        let truth = BrdfParams {
            diffuse_reflectance: 0.2,
            specular_rate: 0.3,
            roughness: 0.35,
            distribution: MicrofacetDistribution::Ggx,
        };
        let m = KlemsMatrix::from_fn(
            "Visible",
            KlemsDirection::ReflectionFront,
            &KlemsBasis::quarter(),
            |wi, wo| truth.eval(wi, wo),
        );
        let f = fit_brdf(&m.to_gonio_samples(), &BrdfFitOptions::default()).expect("fit");
        assert!(
            f.converged(),
            "{:?} {:?} rss {}",
            f.report.termination,
            f.report.optimality,
            f.report.rss
        );
        assert!(f.rmse_rel < 1e-6, "{}", f.rmse_rel);
        assert!((f.params.roughness - 0.35).abs() < 1e-6);
        assert!((f.params.specular_rate - 0.3).abs() < 1e-6);
    }

    #[test]
    fn no_reflection_rows_is_an_error() {
        let t = vec![GonioSample::transmission(0.0, 0.0, 10.0, 0.0, 1.0); 10];
        assert!(matches!(
            fit_brdf(&t, &BrdfFitOptions::default()),
            Err(FitError::NoReflectionSamples { n_total: 10 })
        ));
    }
}
