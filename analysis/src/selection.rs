//! Which predictors a design can tell apart, and which of them a response depends on.
//!
//! [`alias_report`] walks the candidate predictors in the order given and keeps one only if it
//! is not, to round-off, an affine combination of the intercept and the predictors kept before
//! it; every predictor it drops is reported with that combination (an exact linear relation of
//! the design, e.g. two optical features that take two values because the stimuli have two
//! looks). The kept predictors get their variance inflation factors. [`select_model`] fits every
//! subset of the kept predictors up to the size n allows and ranks them by AICc, with the
//! leave-one-out error beside it.
//!
//! Criteria, for n observations and a model with p predictors (K = p + 2 estimated parameters:
//! intercept, p slopes, residual variance):
//!
//! - AICc = n·ln(2π·RSS/n) + n + 2K + 2K(K+1)/(n − K − 1): the Gaussian −2 ln L at the
//!   maximum-likelihood variance (what R's `AIC(lm)` reports) plus the small-sample correction
//!   of Hurvich & Tsai (1989). It needs n − K − 1 > 0, so subsets stop at p = n − 4.
//! - LOO RMSE = √(PRESS/n), PRESS = Σ (e_i/(1 − h_ii))² with h the hat matrix: exactly the
//!   error of refitting without observation i and predicting it, without n refits; undefined
//!   when some h_ii = 1 (an observation that alone fixes a coefficient).
//!
//! The chosen model's t-tests ignore that the model was chosen on the same data, so its p
//! values are optimistic; read them as descriptive. (The power study in `power.rs` tests the
//! full main-effects model, which involves no choice.)

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::error::AnalysisError;
use crate::regression::{Regression, design, fit_linear, mean_sd, r_squared_of, solve_qr};

/// A predictor's residual after projection on the intercept and the kept predictors, relative
/// to its own centred norm, below which it counts as aliased: 1e-8 (a VIF above 1e16, where
/// the coefficients are numerically meaningless anyway). Exact relations in the data leave
/// round-off near 1e-15.
pub const ALIAS_TOLERANCE: f64 = 1e-8;

/// One term of an alias relation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AliasTerm {
    /// A kept (identifiable) predictor.
    pub name: String,
    /// Its coefficient in the relation.
    pub coefficient: f64,
}

/// A predictor the design cannot tell apart from others:
/// `name = intercept + Σ coefficient·term` exactly (to round-off) on the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alias {
    /// The dropped predictor.
    pub name: String,
    /// The relation's constant.
    pub intercept: f64,
    /// The kept predictors it is a combination of; empty when it is constant (aliased with the
    /// intercept alone).
    pub combination: Vec<AliasTerm>,
}

impl Alias {
    /// `name = c + b·x + …`, for messages.
    pub fn relation(&self) -> String {
        let mut s = format!("{} = {:.6}", self.name, self.intercept);
        for t in &self.combination {
            s.push_str(&format!(" {:+.6}·{}", t.coefficient, t.name));
        }
        s
    }
}

/// Variance inflation factor of a kept predictor among the kept set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictorVif {
    /// The predictor.
    pub name: String,
    /// 1/(1 − R²) of the predictor on the other kept ones (1 when it is alone).
    pub vif: f64,
}

/// What the design can estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AliasReport {
    /// The candidate predictors, in the order they were considered.
    pub candidates: Vec<String>,
    /// Those kept: linearly independent of the intercept and of each other.
    pub identifiable: Vec<String>,
    /// Those dropped, each with its relation to the kept ones.
    pub aliased: Vec<Alias>,
    /// VIF of each kept predictor.
    pub vif: Vec<PredictorVif>,
}

impl AliasReport {
    /// The dropped predictors whose relation involves the kept predictor `name`: what a
    /// coefficient of `name` also stands for.
    pub fn aliases_of(&self, name: &str) -> Vec<&str> {
        self.aliased
            .iter()
            .filter(|a| a.combination.iter().any(|t| t.name == name))
            .map(|a| a.name.as_str())
            .collect()
    }
}

fn check_columns(
    what: &str,
    n: usize,
    names: &[String],
    columns: &[Vec<f64>],
) -> Result<(), AnalysisError> {
    let fail = |message: String| AnalysisError::Fit {
        what: what.to_owned(),
        message,
    };
    if names.len() != columns.len() || columns.iter().any(|c| c.len() != n) {
        return Err(fail("columns and names do not match in length".into()));
    }
    for (name, column) in names.iter().zip(columns) {
        if let Some(v) = column.iter().find(|v| !v.is_finite()) {
            return Err(fail(format!("non-finite value {v} in predictor `{name}`")));
        }
    }
    for (k, name) in names.iter().enumerate() {
        if names[..k].contains(name) {
            return Err(fail(format!("predictor `{name}` is listed twice")));
        }
    }
    Ok(())
}

/// Finds the identifiable predictors among `names` (columns of equal length n), in order, and
/// the exact relations of the others. Errors on mismatched lengths, non-finite values,
/// repeated names, or fewer than 2 observations.
pub fn alias_report(names: &[String], columns: &[Vec<f64>]) -> Result<AliasReport, AnalysisError> {
    let n = columns.first().map_or(0, Vec::len);
    let what = "aliasing of the predictors";
    check_columns(what, n, names, columns)?;
    if n < 2 {
        return Err(AnalysisError::Fit {
            what: what.to_owned(),
            message: format!("{n} observations cannot show how predictors relate"),
        });
    }
    // Orthonormal basis of span{1, kept predictors}, by modified Gram–Schmidt with one
    // re-orthogonalisation pass (enough to hold orthogonality to round-off here).
    let mut basis: Vec<DVector<f64>> = vec![DVector::from_element(n, 1.0 / (n as f64).sqrt())];
    let mut kept: Vec<usize> = Vec::new();
    let mut aliased = Vec::new();
    for (k, column) in columns.iter().enumerate() {
        let x = DVector::from_column_slice(column);
        let (mean, _) = mean_sd(column);
        let centred_norm = x.map(|v| v - mean).norm();
        let mut r = x.clone();
        for _ in 0..2 {
            for q in &basis {
                let c = q.dot(&r);
                r.axpy(-c, q, 1.0);
            }
        }
        // A constant column has centred norm of round-off size only; compare it with the
        // column's magnitude instead.
        let scale = x.norm().max(f64::MIN_POSITIVE);
        let constant = centred_norm <= 1e-12 * scale;
        if !constant && r.norm() > ALIAS_TOLERANCE * centred_norm {
            basis.push(&r / r.norm());
            kept.push(k);
            continue;
        }
        // The relation: least squares of the column on [1, kept], which is exact here.
        let refs: Vec<&[f64]> = kept.iter().map(|&j| columns[j].as_slice()).collect();
        let (beta, _) = if constant {
            (
                DVector::from_element(1, mean),
                nalgebra::DMatrix::zeros(1, 1),
            )
        } else {
            solve_qr(&design(&refs, n), &x, what)?
        };
        let (_, sd_k) = mean_sd(column);
        let combination = if constant {
            Vec::new()
        } else {
            kept.iter()
                .enumerate()
                .filter_map(|(m, &j)| {
                    let b = beta[m + 1];
                    let (_, sd_j) = mean_sd(&columns[j]);
                    // Terms that contribute nothing beyond round-off are not part of the relation.
                    (b.abs() * sd_j > 1e-9 * sd_k).then(|| AliasTerm {
                        name: names[j].clone(),
                        coefficient: b,
                    })
                })
                .collect()
        };
        aliased.push(Alias {
            name: names[k].clone(),
            intercept: beta[0],
            combination,
        });
    }
    let mut vif = Vec::with_capacity(kept.len());
    for &k in &kept {
        let others: Vec<&[f64]> = kept
            .iter()
            .filter(|&&j| j != k)
            .map(|&j| columns[j].as_slice())
            .collect();
        let value = if others.is_empty() {
            1.0
        } else {
            let r2 = r_squared_of(&others, &columns[k], what)?.unwrap_or(0.0);
            1.0 / (1.0 - r2)
        };
        vif.push(PredictorVif {
            name: names[k].clone(),
            vif: value,
        });
    }
    Ok(AliasReport {
        candidates: names.to_vec(),
        identifiable: kept.iter().map(|&k| names[k].clone()).collect(),
        aliased,
        vif,
    })
}

/// One subset of the identifiable predictors, fitted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateModel {
    /// Its predictors, in candidate order (empty: intercept only).
    pub predictors: Vec<String>,
    /// Residual sum of squares.
    pub rss: f64,
    /// R² (`None` for a constant response).
    pub r_squared: Option<f64>,
    /// AICc; `None` for an exact fit (RSS = 0 leaves the likelihood unbounded).
    pub aicc: Option<f64>,
    /// AICc − the best AICc.
    pub delta_aicc: Option<f64>,
    /// Akaike weight exp(−Δ/2)/Σ exp(−Δ/2) over the ranked models.
    pub akaike_weight: Option<f64>,
    /// Leave-one-out root-mean-square prediction error; `None` where an observation has
    /// leverage 1.
    pub loo_rmse: Option<f64>,
}

/// The model choice for one response.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelChoice {
    /// The response (a word pair).
    pub response: String,
    /// Observations.
    pub n: usize,
    /// What the design can estimate.
    pub aliasing: AliasReport,
    /// Largest subset size fitted: min(identifiable predictors, n − 4, the caller's limit).
    pub max_predictors: usize,
    /// Every subset fitted, best AICc first (exact fits last).
    pub ranking: Vec<CandidateModel>,
    /// The AICc-best model, fitted with its inference (standardised betas, VIF).
    pub chosen: Regression,
    /// The second-best model by AICc.
    pub runner_up: Option<CandidateModel>,
    /// The predictors of the model with the smallest leave-one-out error.
    pub loo_best: Option<Vec<String>>,
    /// What a reader should know (aliasing, disagreement of the criteria, a close runner-up).
    pub notes: Vec<String>,
}

impl ModelChoice {
    /// The chosen model's predictors.
    pub fn chosen_predictors(&self) -> Vec<&str> {
        self.chosen.coefficients[1..]
            .iter()
            .map(|c| c.name.as_str())
            .collect()
    }
}

/// Fits `y ~ 1 + subset` and returns (RSS, AICc, LOO RMSE).
fn score(
    y: &[f64],
    columns: &[&[f64]],
    tss: f64,
    what: &str,
) -> Result<(f64, Option<f64>, Option<f64>), AnalysisError> {
    let n = y.len();
    let x = design(columns, n);
    let yv = DVector::from_column_slice(y);
    let (beta, inverse_gram) = solve_qr(&x, &yv, what)?;
    let residuals = &yv - &x * &beta;
    let rss = residuals.norm_squared();
    // Round-off of an exact fit is not a residual.
    let rss = if rss <= 1e-24 * tss.max(f64::MIN_POSITIVE) {
        0.0
    } else {
        rss
    };
    let (nf, k) = (n as f64, (columns.len() + 2) as f64);
    let aicc = (rss > 0.0).then(|| {
        nf * (2.0 * std::f64::consts::PI * rss / nf).ln()
            + nf
            + 2.0 * k
            + 2.0 * k * (k + 1.0) / (nf - k - 1.0)
    });
    let mut press = 0.0;
    let mut loo_defined = true;
    for i in 0..n {
        let row = x.row(i);
        let h = (row * &inverse_gram * row.transpose())[(0, 0)];
        if h >= 1.0 - 1e-10 {
            loo_defined = false;
            break;
        }
        press += (residuals[i] / (1.0 - h)).powi(2);
    }
    let loo = loo_defined.then(|| (press / nf).sqrt());
    Ok((rss, aicc, loo))
}

/// Leave-one-out cross-validated RMSE of `y ~ 1 + columns` (each observation predicted by the
/// fit without it, from the hat matrix: e_i / (1 − h_ii)); `None` where an observation has
/// leverage 1 (its left-out fit is undetermined).
pub fn loo_rmse(y: &[f64], columns: &[&[f64]], what: &str) -> Result<Option<f64>, AnalysisError> {
    let tss = {
        let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
        y.iter().map(|v| (v - mean).powi(2)).sum::<f64>()
    };
    Ok(score(y, columns, tss, what)?.2)
}

/// Ranks every subset of the identifiable predictors (up to `max_predictors`, default and at
/// most n − 4) for `y ~ 1 + subset` by AICc; the best is refitted with full inference as
/// [`ModelChoice::chosen`]. `labels` name the observations.
pub fn select_model(
    response: &str,
    y: &[f64],
    names: &[String],
    columns: &[Vec<f64>],
    labels: &[String],
    max_predictors: Option<usize>,
) -> Result<ModelChoice, AnalysisError> {
    let what = format!("model choice for {response}");
    let n = y.len();
    let fail = |message: String| AnalysisError::Fit {
        what: what.clone(),
        message,
    };
    if labels.len() != n {
        return Err(fail("labels and responses do not match in length".into()));
    }
    check_columns(&what, n, names, columns)?;
    if let Some(v) = y.iter().find(|v| !v.is_finite()) {
        return Err(fail(format!("non-finite response value {v}")));
    }
    if n < 4 {
        return Err(fail(format!(
            "{n} observations: AICc needs at least 4 (intercept, variance and n − K − 1 > 0)"
        )));
    }
    let aliasing = alias_report(names, columns)?;
    let kept: Vec<usize> = aliasing
        .identifiable
        .iter()
        .map(|name| names.iter().position(|m| m == name).expect("from names"))
        .collect();
    const MAX_CANDIDATES: usize = 16;
    if kept.len() > MAX_CANDIDATES {
        return Err(fail(format!(
            "{} identifiable predictors: all-subsets choice is limited to {MAX_CANDIDATES}",
            kept.len()
        )));
    }
    let limit = kept.len().min(n - 4);
    let max_size = max_predictors.map_or(limit, |m| m.min(limit));
    let (y_mean, _) = mean_sd(y);
    let tss: f64 = y.iter().map(|v| (v - y_mean).powi(2)).sum();
    let mut ranking = Vec::new();
    for mask in 0u32..(1 << kept.len()) {
        if mask.count_ones() as usize > max_size {
            continue;
        }
        let subset: Vec<usize> = (0..kept.len())
            .filter(|b| mask & (1 << b) != 0)
            .map(|b| kept[b])
            .collect();
        let refs: Vec<&[f64]> = subset.iter().map(|&j| columns[j].as_slice()).collect();
        let (rss, aicc, loo_rmse) = score(y, &refs, tss, &what)?;
        ranking.push(CandidateModel {
            predictors: subset.iter().map(|&j| names[j].clone()).collect(),
            rss,
            r_squared: (tss > 0.0).then(|| 1.0 - rss / tss),
            aicc,
            delta_aicc: None,
            akaike_weight: None,
            loo_rmse,
        });
    }
    // Best AICc first; exact fits (no AICc) last; ties to the smaller model, then to the
    // enumeration order (candidate order), so the ranking is deterministic.
    ranking.sort_by(|a, b| {
        let key = |m: &CandidateModel| m.aicc.unwrap_or(f64::INFINITY);
        key(a)
            .total_cmp(&key(b))
            .then(a.predictors.len().cmp(&b.predictors.len()))
    });
    let mut notes = Vec::new();
    if let Some(best) = ranking.first().and_then(|m| m.aicc) {
        let total: f64 = ranking
            .iter()
            .filter_map(|m| m.aicc)
            .map(|a| (-(a - best) / 2.0).exp())
            .sum();
        for m in &mut ranking {
            m.delta_aicc = m.aicc.map(|a| a - best);
            m.akaike_weight = m.delta_aicc.map(|d| (-d / 2.0).exp() / total);
        }
    } else {
        notes.push("every model fits exactly (RSS = 0): AICc cannot rank them".to_owned());
    }
    if ranking.iter().any(|m| m.aicc.is_none()) && ranking[0].aicc.is_some() {
        notes.push("models that fit exactly have no AICc and are ranked last".to_owned());
    }
    let best = ranking[0].predictors.clone();
    let best_columns: Vec<Vec<f64>> = best
        .iter()
        .map(|name| {
            let j = names.iter().position(|m| m == name).expect("from names");
            columns[j].clone()
        })
        .collect();
    let chosen = fit_linear(response, y, &best, &best_columns, labels)?;
    let runner_up = ranking.get(1).cloned();
    let loo_best = ranking
        .iter()
        .filter(|m| m.loo_rmse.is_some())
        .min_by(|a, b| {
            a.loo_rmse
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.loo_rmse.unwrap_or(f64::INFINITY))
                .then(a.predictors.len().cmp(&b.predictors.len()))
        })
        .map(|m| m.predictors.clone());
    for a in &aliasing.aliased {
        notes.push(if a.combination.is_empty() {
            format!("{} is constant over the stimuli: not estimable", a.name)
        } else {
            format!(
                "{} is aliased with {} ({}): its effect cannot be told apart from theirs",
                a.name,
                a.combination
                    .iter()
                    .map(|t| t.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                a.relation()
            )
        });
    }
    if max_size < kept.len() {
        notes.push(format!(
            "subsets limited to {max_size} of the {} identifiable predictors (n = {n})",
            kept.len()
        ));
    }
    if let Some(r) = runner_up.as_ref().and_then(|r| r.delta_aicc)
        && r < 2.0
    {
        notes.push(format!(
            "the runner-up is within {r:.2} AICc units: the data barely prefer the chosen model"
        ));
    }
    if let Some(loo) = &loo_best
        && *loo != best
    {
        notes.push(format!(
            "leave-one-out error prefers {{{}}} to the AICc choice {{{}}}",
            loo.join(", "),
            best.join(", ")
        ));
    }
    Ok(ModelChoice {
        response: response.to_owned(),
        n,
        aliasing,
        max_predictors: max_size,
        ranking,
        chosen,
        runner_up,
        loo_best,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn a_combination_of_earlier_columns_is_reported_with_its_exact_relation() {
        // x3 = 1 + 2·x1 − 0.5·x2 exactly; x4 constant; x5 independent.
        let x1 = vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let x2 = vec![1.0, 0.0, 1.0, 0.0, 2.0, 3.0];
        let x3: Vec<f64> = x1
            .iter()
            .zip(&x2)
            .map(|(a, b)| 1.0 + 2.0 * a - 0.5 * b)
            .collect();
        let x4 = vec![0.7; 6];
        let x5 = vec![1.0, -1.0, 0.0, 2.0, -3.0, 1.0];
        let report = alias_report(
            &names(&["x1", "x2", "x3", "x4", "x5"]),
            &[x1, x2, x3, x4, x5],
        )
        .expect("report");
        assert_eq!(report.identifiable, names(&["x1", "x2", "x5"]));
        assert_eq!(report.aliased.len(), 2);
        let a = &report.aliased[0];
        assert_eq!(a.name, "x3");
        assert!((a.intercept - 1.0).abs() < 1e-12, "{a:?}");
        assert_eq!(a.combination.len(), 2);
        assert_eq!(a.combination[0].name, "x1");
        assert!((a.combination[0].coefficient - 2.0).abs() < 1e-12);
        assert!((a.combination[1].coefficient + 0.5).abs() < 1e-12);
        let c = &report.aliased[1];
        assert_eq!(c.name, "x4");
        assert!(c.combination.is_empty());
        assert!((c.intercept - 0.7).abs() < 1e-15);
        assert_eq!(report.aliases_of("x1"), ["x3"]);
        assert!(report.aliases_of("x5").is_empty());
    }
}
