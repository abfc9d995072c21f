//! How many participants a design needs to detect each factor of the impression regression:
//! power by simulation. For each number of participants in a grid, `n_replications` simulated
//! experiments (the caller's generator, e.g. simulated observers with known truth) are
//! analysed; each word pair's scale values are regressed on every identifiable candidate
//! (the main-effects model of the design), and a factor counts as detected when its
//! coefficient's two-sided t-test has p < α. The power is the fraction of replications that
//! detect it.

use serde::Serialize;

use crate::analysis::{AnalysisOptions, analyse};
use crate::error::AnalysisError;
use crate::model::{FeatureTable, rows_with_values};
use crate::regression::fit_linear;
use crate::responses::Responses;
use crate::selection::{AliasReport, alias_report};

/// The power to detect one factor on one word pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FactorPower {
    /// The word pair.
    pub word_pair: String,
    /// The identifiable predictor tested.
    pub predictor: String,
    /// Candidates aliased with it (its coefficient stands for them too).
    pub aliases: Vec<String>,
    /// (participants, power) for each entry of the grid.
    pub power: Vec<(usize, f64)>,
    /// The smallest number of participants in the grid with power ≥ the target; `None` when
    /// the grid never reaches it.
    pub needed: Option<usize>,
}

/// A power study over a grid of participant numbers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PowerStudy {
    /// Significance level of each t-test.
    pub alpha: f64,
    /// Power wanted.
    pub target: f64,
    /// Simulated experiments per grid entry.
    pub n_replications: usize,
    /// What the design can estimate.
    pub aliasing: AliasReport,
    /// One entry per (word pair, identifiable predictor).
    pub factors: Vec<FactorPower>,
}

/// Settings of [`factor_power`].
#[derive(Debug, Clone)]
pub struct PowerOptions {
    /// Numbers of participants to try, ascending.
    pub participants: Vec<usize>,
    /// Simulated experiments per number.
    pub n_replications: usize,
    /// Significance level (0.05).
    pub alpha: f64,
    /// Power wanted (0.8).
    pub target: f64,
}

/// Runs the power study: `simulate(participants, replication)` returns one simulated
/// experiment's responses; `attributes` holds the stimuli's values of `candidates`.
pub fn factor_power(
    attributes: &FeatureTable,
    candidates: &[String],
    power: &PowerOptions,
    analysis_options: &AnalysisOptions,
    mut simulate: impl FnMut(usize, usize) -> Result<Responses, AnalysisError>,
) -> Result<PowerStudy, AnalysisError> {
    let invalid = |message: &str| AnalysisError::Invalid {
        name: "power study".into(),
        message: message.to_owned(),
    };
    if power.participants.is_empty() || power.n_replications == 0 {
        return Err(invalid("needs participants to try and ≥ 1 replication"));
    }
    if !(power.alpha > 0.0 && power.alpha < 1.0 && power.target > 0.0 && power.target <= 1.0) {
        return Err(invalid(
            "α must lie in (0, 1) and the target power in (0, 1]",
        ));
    }
    let mut columns = Vec::new();
    for name in candidates {
        columns.push(
            attributes
                .column(name)
                .ok_or_else(|| AnalysisError::Fit {
                    what: attributes.source.clone(),
                    message: format!("no column `{name}`"),
                })?
                .to_vec(),
        );
    }
    let aliasing = alias_report(candidates, &columns)?;
    let kept = aliasing.identifiable.clone();
    // hits[word pair][predictor][grid entry]
    let mut word_pairs: Vec<String> = Vec::new();
    let mut hits: Vec<Vec<Vec<usize>>> = Vec::new();
    for (g, &n) in power.participants.iter().enumerate() {
        for r in 0..power.n_replications {
            let analysis = analyse(&simulate(n, r)?, analysis_options)?;
            for w in &analysis.scales {
                let index = match word_pairs.iter().position(|x| *x == w.word_pair) {
                    Some(i) => i,
                    None => {
                        word_pairs.push(w.word_pair.clone());
                        hits.push(vec![vec![0; power.participants.len()]; kept.len()]);
                        word_pairs.len() - 1
                    }
                };
                let (rows, y, labels) = rows_with_values(&w.scale_values, attributes);
                let x: Vec<Vec<f64>> = kept
                    .iter()
                    .map(|name| {
                        let c = attributes.column(name).expect("checked above");
                        rows.iter().map(|&i| c[i]).collect()
                    })
                    .collect();
                let fit = fit_linear(&w.word_pair, &y, &kept, &x, &labels)?;
                for (k, c) in fit.coefficients[1..].iter().enumerate() {
                    if c.p.is_some_and(|p| p < power.alpha) {
                        hits[index][k][g] += 1;
                    }
                }
            }
        }
    }
    let mut factors = Vec::new();
    for (w, word_pair) in word_pairs.iter().enumerate() {
        for (k, predictor) in kept.iter().enumerate() {
            let curve: Vec<(usize, f64)> = power
                .participants
                .iter()
                .zip(&hits[w][k])
                .map(|(&n, &h)| (n, h as f64 / power.n_replications as f64))
                .collect();
            let needed = curve
                .iter()
                .find(|(_, p)| *p >= power.target)
                .map(|(n, _)| *n);
            factors.push(FactorPower {
                word_pair: word_pair.clone(),
                predictor: predictor.clone(),
                aliases: aliasing
                    .aliases_of(predictor)
                    .into_iter()
                    .map(str::to_owned)
                    .collect(),
                power: curve,
                needed,
            });
        }
    }
    Ok(PowerStudy {
        alpha: power.alpha,
        target: power.target,
        n_replications: power.n_replications,
        aliasing,
        factors,
    })
}
