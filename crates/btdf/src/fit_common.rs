//! What the BTDF and the BRDF fits share: the observations flattened into probe lists, the
//! residual weights, the choice between solver runs, the reweighting passes and the fit
//! statistics.

use crate::fit::{FitError, Weighting, check_values};
use crate::gonio::SampleKind;
use crate::lm::{self, LeastSquares, LmOptions, LmReport, Termination};
use crate::observe::{DirectProbe, Observation, Probe};

/// The observations of one kind, flattened: observation k averages
/// `probes[obs_start[k]..obs_start[k + 1]]` and sees the direct term through
/// `direct[direct_start[k]..direct_start[k + 1]]`.
#[derive(Debug, Clone)]
pub(crate) struct ObservationData {
    pub probes: Vec<Probe>,
    pub obs_start: Vec<usize>,
    pub direct: Vec<DirectProbe>,
    pub direct_start: Vec<usize>,
    pub y: Vec<f64>,
    pub theta_i_deg: Vec<f64>,
}

impl ObservationData {
    /// The observations of `kind` in `observations`, checked (some, finite, ≥ 0, not all zero,
    /// more than `n_params`); direct probes kept only when `keep_direct`.
    pub fn gather(
        observations: &[Observation],
        kind: SampleKind,
        n_params: usize,
        keep_direct: bool,
    ) -> Result<Self, FitError> {
        let data: Vec<&Observation> = observations.iter().filter(|o| o.kind == kind).collect();
        if data.is_empty() {
            let n_total = observations.len();
            return Err(match kind {
                SampleKind::Transmission => FitError::NoTransmissionSamples { n_total },
                SampleKind::Reflection => FitError::NoReflectionSamples { n_total },
            });
        }
        check_values(data.iter().map(|o| o.value))?;
        if data.len() <= n_params {
            return Err(FitError::TooFewPoints {
                n_points: data.len(),
                n_params,
            });
        }
        let mut out = Self {
            probes: Vec::new(),
            obs_start: vec![0],
            direct: Vec::new(),
            direct_start: vec![0],
            y: data.iter().map(|o| o.value).collect(),
            theta_i_deg: data.iter().map(|o| o.theta_i_deg).collect(),
        };
        for o in &data {
            out.probes.extend(o.probes.iter().copied());
            out.obs_start.push(out.probes.len());
            if keep_direct {
                out.direct.extend(o.direct.iter().copied());
            }
            out.direct_start.push(out.direct.len());
        }
        Ok(out)
    }

    /// The probes of observation `k`.
    pub fn probes(&self, k: usize) -> &[Probe] {
        &self.probes[self.obs_start[k]..self.obs_start[k + 1]]
    }

    /// The direct probes of observation `k`.
    pub fn direct(&self, k: usize) -> &[DirectProbe] {
        &self.direct[self.direct_start[k]..self.direct_start[k + 1]]
    }
}

/// Residual weights for `values` (data or fitted values): 1, or 1/max(|v|, 10⁻³·max|v|).
pub(crate) fn weights(values: &[f64], weighting: Weighting) -> Vec<f64> {
    match weighting {
        Weighting::Absolute => vec![1.0; values.len()],
        Weighting::Relative | Weighting::RelativeToFit => {
            let vmax = values.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let floor = (1e-3 * vmax).max(f64::MIN_POSITIVE);
            values.iter().map(|x| 1.0 / x.abs().max(floor)).collect()
        }
    }
}

/// Relative weights 1/max(|f|, 10⁻³·max|y|) of fitted values `f` with the floor of the data
/// `y`. (A floor from the fitted values themselves would let a pass lower every weight by
/// sharpening the model's peak.)
pub(crate) fn weights_floored(f: &[f64], y: &[f64]) -> Vec<f64> {
    let ymax = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let floor = (1e-3 * ymax).max(f64::MIN_POSITIVE);
    f.iter().map(|v| 1.0 / v.abs().max(floor)).collect()
}

/// Whether the run `rep` beats the best so far: the lower RSS wins — a point that fits better
/// is the better answer whether or not its run met a convergence test (its report says which);
/// on a tie (within 10⁻¹² relative) a converged run beats one that did not converge. (Preferring
/// any converged run lost an exact fit, RSS 5·10⁻¹⁵ after the evaluation budget, to a converged
/// one at RSS 8 from a worse basin.)
pub(crate) fn better(rep: &LmReport, best: Option<&LmReport>) -> bool {
    match best {
        None => true,
        Some(b) => {
            let tie = (rep.rss - b.rss).abs() <= 1e-12 * rep.rss.abs().max(b.rss.abs());
            if tie {
                rep.converged() && !b.converged()
            } else {
                rep.rss < b.rss
            }
        }
    }
}

/// Largest relative rise of the data-weighted RSS a reweighting pass may cost and be kept.
///
/// The passes exist to remove a bias of order σ² (σ the relative noise) that dividing by noisy
/// data puts on the amplitudes; when the model fits to the noise they move the data-weighted RSS
/// by about that much (10⁻³ for σ = 2 %). When the model does not fit the data (a real fabric's
/// Klems file under the paper's model: 6–60 % relative misfit), weights from the fitted values
/// are another objective altogether, which can drift far from the data-weighted optimum (seen:
/// a floored relative RMS of 0.415 became 0.547); that pass is then declined.
pub(crate) const REWEIGHT_MAX_RISE: f64 = 1e-2;

/// With [`Weighting::RelativeToFit`] and a converged `report`: up to two passes that re-solve
/// from the optimum with the weights taken from the fitted values (`reweighted(problem, x)`
/// builds the problem weighted by the model at x). A pass is kept only when the RSS of
/// `problem` (the data weights) at its result stays within [`REWEIGHT_MAX_RISE`] of the
/// data-weighted optimum; otherwise the passes stop and the last kept result stands. Returns
/// the problem of the last kept pass, if any.
pub(crate) fn reweight_by_fit<P: LeastSquares>(
    problem: &P,
    report: &mut LmReport,
    weighting: Weighting,
    options: &LmOptions,
    reweighted: impl Fn(&P, &[f64]) -> P,
) -> Option<P> {
    let mut last: Option<P> = None;
    if weighting != Weighting::RelativeToFit || !report.converged() {
        return last;
    }
    let data_rss = report.rss;
    let mut r = vec![0.0; problem.n_residuals()];
    for _ in 0..2 {
        let p = last.as_ref().unwrap_or(problem);
        let next = reweighted(p, &report.params);
        let rep = lm::minimize(&next, &report.params, options);
        if rep.termination == Termination::InvalidStart {
            break;
        }
        let rise = match problem.residuals(&rep.params, &mut r) {
            Some(()) => r.iter().map(|v| v * v).sum::<f64>() / data_rss - 1.0,
            None => f64::INFINITY,
        };
        // NaN (a zero data RSS over a zero RSS) counts as no rise only when both are zero.
        let kept = rise <= REWEIGHT_MAX_RISE || (rise.is_nan() && data_rss == 0.0);
        if !kept {
            break;
        }
        *report = rep;
        last = Some(next);
    }
    last
}

/// Fit statistics in the data's units: √(mean (f − y)²), √(mean ((f − y)/y)²) over y > 0, the
/// same over the values above the floor 10⁻³·max y only, and the BIC m·ln(RSS/m) + p·ln m of
/// the weighted RSS.
pub(crate) struct FitQuality {
    pub rmse_abs: f64,
    pub rmse_rel: f64,
    pub rms_rel_floored: f64,
    pub bic: f64,
}

/// √(mean ((f − y)/y)²) over the values y > 10⁻³·max y (0 when there are none).
pub(crate) fn rms_rel_floored(y: &[f64], predicted: &[f64]) -> f64 {
    let floor = 1e-3 * y.iter().fold(0.0f64, |m, v| m.max(*v));
    let (mut sq, mut n) = (0.0, 0usize);
    for (&f, &yk) in predicted.iter().zip(y) {
        if yk > floor {
            sq += ((f - yk) / yk).powi(2);
            n += 1;
        }
    }
    if n > 0 { (sq / n as f64).sqrt() } else { 0.0 }
}

impl FitQuality {
    pub fn new(y: &[f64], predicted: &[f64], weighted_rss: f64, n_params: usize) -> Self {
        let m = y.len() as f64;
        let (mut sq_abs, mut sq_rel, mut n_rel) = (0.0, 0.0, 0usize);
        for (&f, &yk) in predicted.iter().zip(y) {
            let d = f - yk;
            sq_abs += d * d;
            if yk > 0.0 {
                sq_rel += (d / yk).powi(2);
                n_rel += 1;
            }
        }
        Self {
            rmse_abs: (sq_abs / m).sqrt(),
            rmse_rel: if n_rel > 0 {
                (sq_rel / n_rel as f64).sqrt()
            } else {
                0.0
            },
            rms_rel_floored: rms_rel_floored(y, predicted),
            bic: m * (weighted_rss.max(f64::MIN_POSITIVE) / m).ln() + n_params as f64 * m.ln(),
        }
    }
}
