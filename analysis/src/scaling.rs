//! Scale values by the ordinal models beside Scheffé's: the cumulative link model of the ratings
//! (optionally with a random participant location effect), Thurstone Case V and Bradley–Terry
//! of the preferences, and the rank agreement between the scalings of each word pair.
//!
//! Every model is fitted per word pair on the stimuli shown in it, with α of the first shown
//! stimulus (analysis order) fixed at 0; the reported `scale_values` are centred to sum to zero
//! (comparable with Scheffé's), `contrast` is α − α_reference; standard errors of both come from
//! the inverse of the negative Hessian of the log-likelihood at the optimum.

use std::collections::BTreeMap;

use nalgebra::DMatrix;
use serde::Serialize;

use crate::error::AnalysisError;
use crate::ordinal::{
    Layout, Link, NewtonFit, PairedData, PairedObs, fit_fixed, loglik_fixed, n_components, newton,
    unanimous_set,
};
use crate::ordinal_mixed::{Effects, Mixed, Quadrature};
use crate::responses::Responses;
use crate::scheffe::WordPairAnalysis;

/// The standard deviation τ of the weak Gaussian prior on the centred scale values, used only
/// when the judgements are unanimous somewhere and the maximum-likelihood estimate does not
/// exist (in units of the latent difference's spread: a difference of 2τ = 6 is a preference
/// probability of 1 − 10⁻⁹ under probit).
pub const UNANIMOUS_PRIOR_SD: f64 = 3.0;

/// χ²₁ 0.95 quantile: the profile-likelihood interval is where 2(ℓ̂ − ℓ_profile) ≤ this.
const CHI2_1_95: f64 = 3.841_458_820_694_124;

/// Which scaling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scaling {
    /// Scheffé's analysis of variance (the ratings as interval numbers).
    Scheffe,
    /// The cumulative link model of the ratings.
    Ordinal,
    /// Thurstone Case V (probit) of the preferences.
    Thurstone,
    /// Bradley–Terry (logit) of the preferences.
    BradleyTerry,
}

impl Scaling {
    /// All four, in the order of the CLI's help.
    pub const ALL: [Scaling; 4] = [
        Scaling::Scheffe,
        Scaling::Ordinal,
        Scaling::Thurstone,
        Scaling::BradleyTerry,
    ];

    /// The command-line and JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Scaling::Scheffe => "scheffe",
            Scaling::Ordinal => "ordinal",
            Scaling::Thurstone => "thurstone",
            Scaling::BradleyTerry => "bradley-terry",
        }
    }
}

impl std::fmt::Display for Scaling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Scaling {
    type Err = AnalysisError;

    fn from_str(s: &str) -> Result<Scaling, AnalysisError> {
        Scaling::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| AnalysisError::Invalid {
                name: "scaling".into(),
                message: format!("`{s}`: expected scheffe, ordinal, thurstone or bradley-terry"),
            })
    }
}

/// Participant effects of the ordinal models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Participants {
    /// Judgements independent given the scale values.
    #[default]
    None,
    /// A random location effect per participant, `(1 | participant)`.
    Location,
    /// Random per-participant scale values around α (each participant's own α_s + σ_a u_{p,s})
    /// beside the random location effect (which per-participant thresholds hold instead).
    ScaleValues,
}

impl Participants {
    /// The command-line and JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Participants::None => "none",
            Participants::Location => "location",
            Participants::ScaleValues => "scale-values",
        }
    }
}

impl std::str::FromStr for Participants {
    type Err = AnalysisError;

    fn from_str(s: &str) -> Result<Participants, AnalysisError> {
        match s {
            "none" => Ok(Participants::None),
            "location" => Ok(Participants::Location),
            "scale-values" => Ok(Participants::ScaleValues),
            _ => Err(AnalysisError::Invalid {
                name: "participants".into(),
                message: format!("`{s}`: expected none, location or scale-values"),
            }),
        }
    }
}

/// Whose category thresholds the ordinal models fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Thresholds {
    /// One set θ_1 < … < θ_{K−1} for everyone.
    #[default]
    Common,
    /// Each participant's own thresholds, between the categories that participant used
    /// (fixed effects: `nominal = ~ participant` in R's `clm`). A participant's location
    /// effect is then part of their thresholds.
    Participant,
}

impl Thresholds {
    /// The command-line and JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Thresholds::Common => "common",
            Thresholds::Participant => "participant",
        }
    }
}

impl std::str::FromStr for Thresholds {
    type Err = AnalysisError;

    fn from_str(s: &str) -> Result<Thresholds, AnalysisError> {
        match s {
            "common" => Ok(Thresholds::Common),
            "participant" => Ok(Thresholds::Participant),
            _ => Err(AnalysisError::Invalid {
                name: "thresholds".into(),
                message: format!("`{s}`: expected common or participant"),
            }),
        }
    }
}

/// How to fit the ordinal models.
#[derive(Debug, Clone, Copy)]
pub struct ScalingOptions {
    /// The link of the cumulative link model (Thurstone is always probit, Bradley–Terry logit).
    pub link: Link,
    /// Participant effects.
    pub participants: Participants,
    /// Common or per-participant thresholds.
    pub thresholds: Thresholds,
    /// The approximation of the random-effect integral.
    pub quadrature: Quadrature,
    /// Profile-likelihood intervals of the contrasts of the fixed-effect models.
    pub profile: bool,
    /// Profile-likelihood intervals also under random participant effects (each end is a
    /// handful of random-effect refits: several times the fit's cost).
    pub profile_random: bool,
    /// With per-participant thresholds and no random effect, report the split-panel jackknife
    /// bias correction of the maximum-likelihood values (off: the ML values, as R's `clm`).
    pub bias_correction: bool,
}

impl Default for ScalingOptions {
    fn default() -> Self {
        Self {
            link: Link::Probit,
            participants: Participants::None,
            thresholds: Thresholds::Common,
            quadrature: Quadrature::Laplace,
            profile: true,
            profile_random: false,
            bias_correction: true,
        }
    }
}

/// An estimate with its standard error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub value: f64,
    pub se: Option<f64>,
}

/// One stimulus's scale value under an ordinal model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StimulusScale {
    pub stimulus: String,
    /// The centred value (the values of the shown stimuli sum to zero); null when not shown.
    pub value: Option<f64>,
    pub se: Option<f64>,
    /// α − α_reference (0 for the reference).
    pub contrast: Option<f64>,
    pub contrast_se: Option<f64>,
    /// 95 % profile-likelihood interval of the contrast (fixed-effect models).
    pub profile_low: Option<f64>,
    pub profile_high: Option<f64>,
}

/// A threshold between two adjacent rating categories.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Threshold {
    /// The rating just below the threshold.
    pub below: i32,
    /// The rating just above.
    pub above: i32,
    pub value: f64,
    pub se: Option<f64>,
}

/// The random participant effects.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParticipantEffect {
    /// `location` (b_p added to α_first − α_second) or `scale-values` (each participant's own
    /// scale values α_s + a_{p,s}, with b_p unless the thresholds are per participant).
    pub kind: String,
    /// `laplace` or `agq:N`.
    pub quadrature: String,
    /// σ of b_p (null when per-participant thresholds hold the location).
    pub sd: Option<f64>,
    /// Delta-method standard error of σ.
    pub sd_se: Option<f64>,
    /// σ².
    pub variance: Option<f64>,
    /// σ_a of the participants' scale-value deviations a_{p,s} (`scale-values`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale_values_sd: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale_values_sd_se: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale_values_variance: Option<f64>,
    /// Number of participants.
    pub n_participants: usize,
    /// Conditional modes σ û_p of the location per participant.
    pub modes: BTreeMap<String, f64>,
    /// Conditional modes of each participant's deviations σ_a û_{p,s} by stimulus, centred over
    /// the stimuli shown (`scale-values`).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub scale_value_modes: BTreeMap<String, BTreeMap<String, f64>>,
}

impl ParticipantEffect {
    /// The variance components in words: `participant σ 0.380, scale-value σ_a 0.210 (laplace)`.
    pub fn summary(&self) -> String {
        let mut parts = Vec::new();
        if let Some(sd) = self.sd {
            parts.push(format!("participant σ {sd:.3}"));
        }
        if let Some(sd) = self.scale_values_sd {
            parts.push(format!("scale-value σ_a {sd:.3}"));
        }
        format!("{} ({})", parts.join(", "), self.quadrature)
    }
}

/// One word pair's fit of an ordinal model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScalingFit {
    pub word_pair: String,
    pub scaling: Scaling,
    pub link: Link,
    /// `sum_to_zero` (`value`); `contrast` is against `reference`.
    pub constraint: String,
    pub reference: String,
    /// The centred values by stimulus (null: not shown), as Scheffé's `scale_values`.
    pub scale_values: BTreeMap<String, Option<f64>>,
    /// Per stimulus, in analysis order.
    pub stimuli: Vec<StimulusScale>,
    /// `common` or `participant`.
    pub threshold_kind: String,
    /// θ_1 < … < θ_{K−1} between the observed rating categories (common thresholds; empty
    /// when each participant has their own).
    pub thresholds: Vec<Threshold>,
    /// Each participant's thresholds, between the categories they used.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub participant_thresholds: BTreeMap<String, Vec<Threshold>>,
    /// Two-category models: the first position's advantage −θ.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub order_effect: Option<Estimate>,
    /// The random participant effect, when fitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub participants: Option<ParticipantEffect>,
    /// The (approximate marginal) log-likelihood; with a prior, the penalised value.
    pub log_likelihood: f64,
    pub n_parameters: usize,
    pub n_observations: usize,
    pub aic: f64,
    pub bic: f64,
    /// τ of the prior on the centred values, when unanimous judgements needed one.
    pub prior_sd: Option<f64>,
    pub iterations: usize,
    pub notes: Vec<String>,
    /// Covariance of the centred values over `stimuli` (NaN rows for stimuli not shown).
    #[serde(skip)]
    pub covariance: Vec<Vec<f64>>,
}

/// The judgements of one word pair mapped for a model: the categories and the stimuli shown.
struct Prepared {
    data: PairedData,
    /// Rating of each category.
    ratings: Vec<i32>,
    /// Analysis-order index of each local stimulus.
    stim_of: Vec<usize>,
    participant_names: Vec<String>,
    notes: Vec<String>,
}

fn prepare(
    responses: &Responses,
    word_pair: u32,
    stimuli: &[String],
    binary: bool,
) -> Result<Prepared, AnalysisError> {
    let wp_name = &responses.word_pairs[word_pair as usize];
    let mut notes = Vec::new();
    let position: Vec<Option<usize>> = responses
        .stimuli
        .iter()
        .map(|s| stimuli.iter().position(|d| d == s))
        .collect();
    let mut shown = vec![false; stimuli.len()];
    let mut rows = Vec::new();
    let mut n_ties = 0usize;
    for j in responses.of_word_pair(word_pair) {
        let (Some(a), Some(b)) = (position[j.first as usize], position[j.second as usize]) else {
            return Err(AnalysisError::Design {
                word_pair: wp_name.clone(),
                message: "a judged stimulus is missing from the stimulus list".into(),
            });
        };
        let rating = if binary {
            if j.rating == 0 {
                n_ties += 1;
                continue;
            }
            j.rating.signum()
        } else {
            j.rating
        };
        shown[a] = true;
        shown[b] = true;
        rows.push((j.participant, a, b, rating));
    }
    if n_ties > 0 {
        notes.push(format!(
            "{n_ties} judgement(s) rated 0 left out: the preference models use the sign of the rating"
        ));
    }
    let mut ratings: Vec<i32> = rows.iter().map(|r| r.3).collect();
    ratings.sort_unstable();
    ratings.dedup();
    if ratings.len() < 2 {
        return Err(AnalysisError::Design {
            word_pair: wp_name.clone(),
            message: "fewer than two different ratings: no ordinal model can be fitted".into(),
        });
    }
    let h = responses.scale.half_width;
    if !binary {
        let unused: Vec<String> = (-h..=h)
            .filter(|r| !ratings.contains(r))
            .map(|r| r.to_string())
            .collect();
        if !unused.is_empty() {
            notes.push(format!(
                "rating(s) {} never given: their categories are merged with the neighbours",
                unused.join(", ")
            ));
        }
    }
    let stim_of: Vec<usize> = (0..stimuli.len()).filter(|&s| shown[s]).collect();
    let mut local = vec![usize::MAX; stimuli.len()];
    for (k, &s) in stim_of.iter().enumerate() {
        local[s] = k;
    }
    let mut participant_local = vec![usize::MAX; responses.participants.len()];
    let mut participant_names = Vec::new();
    let obs = rows
        .iter()
        .map(|&(p, a, b, r)| {
            if participant_local[p as usize] == usize::MAX {
                participant_local[p as usize] = participant_names.len();
                participant_names.push(responses.participants[p as usize].clone());
            }
            PairedObs {
                cat: ratings.binary_search(&r).expect("collected above"),
                first: local[a],
                second: local[b],
                group: participant_local[p as usize],
            }
        })
        .collect();
    Ok(Prepared {
        data: PairedData {
            n_cat: ratings.len(),
            n_stim: stim_of.len(),
            n_groups: participant_names.len(),
            obs,
        },
        ratings,
        stim_of,
        participant_names,
        notes,
    })
}

/// Fits one scaling (not Scheffé) to every word pair of `responses`. `stimuli` is the analysis
/// order (a stimulus not shown in a word pair gets null). A word pair whose data cannot support
/// the model (one rating only, stimuli never compared with each other) is left out; the second
/// list says which and why.
pub fn fit_scaling(
    responses: &Responses,
    stimuli: &[String],
    scaling: Scaling,
    options: &ScalingOptions,
) -> Result<(Vec<ScalingFit>, Vec<String>), AnalysisError> {
    let (link, binary) = match scaling {
        Scaling::Scheffe => {
            return Err(AnalysisError::Invalid {
                name: "scaling".into(),
                message: "Scheffé's values come from the analysis of variance, not fit_scaling"
                    .into(),
            });
        }
        Scaling::Ordinal => (options.link, false),
        Scaling::Thurstone => (Link::Probit, true),
        Scaling::BradleyTerry => (Link::Logit, true),
    };
    let mut fits = Vec::new();
    let mut left_out = Vec::new();
    for w in 0..responses.word_pairs.len() as u32 {
        match fit_word_pair(responses, w, stimuli, scaling, link, binary, options) {
            Ok(fit) => fits.push(fit),
            Err(e @ AnalysisError::Design { .. }) => {
                left_out.push(format!("{scaling} scaling left out: {e}"));
            }
            Err(e) => return Err(e),
        }
    }
    Ok((fits, left_out))
}

fn fit_word_pair(
    responses: &Responses,
    word_pair: u32,
    stimuli: &[String],
    scaling: Scaling,
    link: Link,
    binary: bool,
    options: &ScalingOptions,
) -> Result<ScalingFit, AnalysisError> {
    let wp_name = responses.word_pairs[word_pair as usize].clone();
    let prepared = prepare(responses, word_pair, stimuli, binary)?;
    let data = &prepared.data;
    let mut notes = prepared.notes.clone();
    let design_error = |message: String| AnalysisError::Design {
        word_pair: wp_name.clone(),
        message,
    };
    if data.n_stim < 2 {
        return Err(design_error("fewer than two stimuli shown".into()));
    }
    if n_components(data) > 1 {
        return Err(design_error(
            "the stimuli fall into groups never compared with each other: their scale values \
             have no common origin"
                .into(),
        ));
    }
    let name = |k: usize| stimuli[prepared.stim_of[k]].clone();
    let prior_sd = unanimous_set(data).map(|set| {
        let names: Vec<String> = set.iter().map(|&k| name(k)).collect();
        notes.push(format!(
            "unanimous judgements: {} always met the other stimuli on the extreme category, so \
             the maximum-likelihood values do not exist; fitted with a N(0, {UNANIMOUS_PRIOR_SD}²) \
             prior on the centred values",
            names.join(", ")
        ));
        UNANIMOUS_PRIOR_SD
    });
    let layout = match options.thresholds {
        Thresholds::Common => Layout::new(data, 0),
        Thresholds::Participant => {
            if options.participants == Participants::Location {
                return Err(AnalysisError::Invalid {
                    name: "participants".into(),
                    message: "a location effect is part of per-participant thresholds: use \
                              --participants none with --thresholds participant"
                        .into(),
                });
            }
            Layout::per_group(data, 0)
        }
    };
    let fixed = fit_fixed(link, &layout, data, prior_sd)?;
    let n_fixed = layout.n_fixed();
    let effects = match (options.participants, options.thresholds) {
        (Participants::None, _) => None,
        (Participants::Location, _) => Some(Effects::Location),
        (Participants::ScaleValues, t) => Some(Effects::ScaleValues {
            location: t == Thresholds::Common,
        }),
    };
    let mixed = match effects {
        None => None,
        Some(effects) => Some(Mixed::new(
            link,
            &layout,
            data,
            effects,
            options.quadrature,
            prior_sd,
        )?),
    };
    let (fit, modes) = match &mixed {
        None => (fixed, Vec::new()),
        Some(mixed) => mixed.fit(&fixed.params)?,
    };
    // Per-participant thresholds are incidental parameters: the ML scale values are inflated by
    // O(1/n_p) (n_p judgements per participant), so the fixed-effect fit reports the split-panel
    // jackknife 2θ̂ − (θ̂_A + θ̂_B)/2 of the fits to the two halves of each participant's
    // judgements, which removes that term.
    let mut estimate = fit.params.clone();
    if options.bias_correction && options.thresholds == Thresholds::Participant && effects.is_none()
    {
        match split_panel_jackknife(link, &layout, data, prior_sd, &fit.params) {
            Ok(corrected) => {
                estimate = corrected;
                notes.push(
                    "scale values and thresholds bias-corrected by the split-panel jackknife \
                     over each participant's judgements; log-likelihood, AIC and BIC are the \
                     maximum-likelihood ones"
                        .into(),
                );
            }
            Err(e) => notes.push(format!(
                "no split-panel bias correction ({e}): the per-participant thresholds inflate \
                 the maximum-likelihood scale values by a term of order 1 / judgements per \
                 participant"
            )),
        }
    }
    let n_params = fit.params.len();
    let covariance = match covariance_of(&fit.hessian, n_fixed) {
        Some((c, flat)) => {
            if flat > 0 {
                notes.push(format!(
                    "{flat} variance component(s) at the boundary (σ → 0, a flat direction of \
                     the likelihood): no standard error for them; the others' standard errors \
                     hold them fixed"
                ));
            }
            Some(c)
        }
        None => {
            notes.push(
                "the Hessian is singular at the optimum: no standard errors (a flat direction \
                 of the likelihood)"
                    .into(),
            );
            None
        }
    };
    let se = |i: usize| {
        covariance
            .as_ref()
            .map(|c| c[(i, i)].sqrt())
            .filter(|v| v.is_finite())
    };
    // Centred values c = C α_full, α_full = E β (β: the non-reference α).
    let t = data.n_stim;
    let alpha: Vec<f64> = (0..t)
        .map(|s| layout.stim_param[s].map_or(0.0, |k| estimate[k]))
        .collect();
    let mean = alpha.iter().sum::<f64>() / t as f64;
    let mut transform = DMatrix::zeros(t, n_params);
    for s in 0..t {
        for r in 0..t {
            if let Some(k) = layout.stim_param[r] {
                transform[(s, k)] = if r == s { 1.0 } else { 0.0 } - 1.0 / t as f64;
            }
        }
    }
    // The α block never holds the NaN of a component held fixed; the transform is zero there.
    let centred_cov = covariance.as_ref().map(|c| {
        let c = c.map(|v| if v.is_nan() { 0.0 } else { v });
        &transform * c * transform.transpose()
    });

    let profile = match (options.profile, &mixed) {
        (false, None) => None,
        (_, Some(_)) if !options.profile_random => None,
        (_, None) => Some(profile_intervals(&layout, &fit, 1e-9, |i, v| {
            fixed_profile(link, &layout, data, prior_sd, &fit, i, v)
        })?),
        // The marginal likelihood is maximised numerically (gradient below 1e-6): its signed
        // root is good to about 1e-6.
        (_, Some(mixed)) => Some(profile_intervals(&layout, &fit, 1e-6, |i, v| {
            Ok(mixed.profile(&fit, &modes, i, v))
        })?),
    };

    let mut stimulus_rows = Vec::with_capacity(stimuli.len());
    let mut scale_values = BTreeMap::new();
    let mut full_cov = vec![vec![f64::NAN; stimuli.len()]; stimuli.len()];
    for (d, id) in stimuli.iter().enumerate() {
        let local = prepared.stim_of.iter().position(|&s| s == d);
        let row = match local {
            None => StimulusScale {
                stimulus: id.clone(),
                value: None,
                se: None,
                contrast: None,
                contrast_se: None,
                profile_low: None,
                profile_high: None,
            },
            Some(k) => {
                if let Some(c) = &centred_cov {
                    for (l, &e) in prepared.stim_of.iter().enumerate() {
                        full_cov[d][e] = c[(k, l)];
                    }
                }
                // A bias-corrected estimate moves its profile interval with it.
                let (low, high) = match (&profile, layout.stim_param[k]) {
                    (Some(p), Some(i)) => {
                        let shift = estimate[i] - fit.params[i];
                        let (low, high) = p[i - layout.n_theta];
                        (low.map(|v| v + shift), high.map(|v| v + shift))
                    }
                    _ => (None, None),
                };
                StimulusScale {
                    stimulus: id.clone(),
                    value: Some(alpha[k] - mean),
                    se: centred_cov
                        .as_ref()
                        .map(|c| c[(k, k)].max(0.0).sqrt())
                        .filter(|v| v.is_finite()),
                    contrast: Some(alpha[k]),
                    contrast_se: layout.stim_param[k].and_then(se),
                    profile_low: low,
                    profile_high: high,
                }
            }
        };
        scale_values.insert(id.clone(), row.value);
        stimulus_rows.push(row);
    }
    let block_thresholds = |k: usize| -> Vec<Threshold> {
        let b = &layout.blocks[k];
        b.between
            .iter()
            .enumerate()
            .map(|(c, &(below, above))| Threshold {
                below: prepared.ratings[below],
                above: prepared.ratings[above],
                value: estimate[b.start + c],
                se: se(b.start + c),
            })
            .collect()
    };
    let (thresholds, participant_thresholds) = match options.thresholds {
        Thresholds::Common => (block_thresholds(0), BTreeMap::new()),
        Thresholds::Participant => (
            Vec::new(),
            prepared
                .participant_names
                .iter()
                .enumerate()
                .map(|(g, p)| (p.clone(), block_thresholds(layout.block_of_group[g])))
                .collect(),
        ),
    };
    let order_effect = (binary && options.thresholds == Thresholds::Common).then(|| Estimate {
        value: -fit.params[0],
        se: se(0),
    });
    let participants = effects.map(|effects| {
        let component = |k: usize| {
            let sigma = fit.params[n_fixed + k].exp();
            (sigma, se(n_fixed + k).map(|s| s * sigma))
        };
        let (location, scale) = match effects {
            Effects::Location => (Some(component(0)), None),
            Effects::ScaleValues { location: true } => (Some(component(0)), Some(component(1))),
            Effects::ScaleValues { location: false } => (None, Some(component(0))),
        };
        let q = modes.len() / data.n_groups.max(1);
        let mut location_modes = BTreeMap::new();
        let mut scale_value_modes = BTreeMap::new();
        for (g, p) in prepared.participant_names.iter().enumerate() {
            let u = &modes[g * q..(g + 1) * q];
            if let Some((sigma, _)) = location {
                location_modes.insert(p.clone(), sigma * u[0]);
            }
            if let Some((sigma, _)) = scale {
                let offset = usize::from(location.is_some());
                let dev = &u[offset..];
                let mean = dev.iter().sum::<f64>() / dev.len() as f64;
                scale_value_modes.insert(
                    p.clone(),
                    dev.iter()
                        .enumerate()
                        .map(|(k, d)| (name(k), sigma * (d - mean)))
                        .collect(),
                );
            }
        }
        ParticipantEffect {
            kind: options.participants.name().into(),
            quadrature: options.quadrature.name(),
            sd: location.map(|l| l.0),
            sd_se: location.and_then(|l| l.1),
            variance: location.map(|l| l.0 * l.0),
            scale_values_sd: scale.map(|l| l.0),
            scale_values_sd_se: scale.and_then(|l| l.1),
            scale_values_variance: scale.map(|l| l.0 * l.0),
            n_participants: data.n_groups,
            modes: location_modes,
            scale_value_modes,
        }
    });
    let n = data.obs.len();
    Ok(ScalingFit {
        word_pair: wp_name,
        scaling,
        link,
        constraint: "sum_to_zero".into(),
        reference: name(0),
        scale_values,
        stimuli: stimulus_rows,
        threshold_kind: options.thresholds.name().into(),
        thresholds,
        participant_thresholds,
        order_effect,
        participants,
        log_likelihood: fit.loglik,
        n_parameters: n_params,
        n_observations: n,
        aic: -2.0 * fit.loglik + 2.0 * n_params as f64,
        bic: -2.0 * fit.loglik + n_params as f64 * (n as f64).ln(),
        prior_sd,
        iterations: fit.iterations,
        notes,
        covariance: full_cov,
    })
}

/// The split-panel jackknife 2θ̂ − (θ̂_A + θ̂_B)/2 of the fixed-effect model with per-participant
/// thresholds (Dhaene and Jochmans 2015): half A holds every participant's 1st, 3rd, 5th, …
/// judgement in data order, half B the others. A threshold whose participant used different
/// categories in a half (so the halves have no such threshold) keeps its full-data value.
fn split_panel_jackknife(
    link: Link,
    layout: &Layout,
    data: &PairedData,
    prior_sd: Option<f64>,
    full: &[f64],
) -> Result<Vec<f64>, AnalysisError> {
    let mut seen = vec![0usize; data.n_groups];
    let mut halves = [Vec::new(), Vec::new()];
    for o in &data.obs {
        halves[seen[o.group] % 2].push(*o);
        seen[o.group] += 1;
    }
    let mut corrected = full.to_vec();
    let mut sums = vec![0.0; full.len()];
    let mut counts = vec![0usize; full.len()];
    for obs in halves {
        let half = PairedData {
            obs,
            ..data.clone()
        };
        if n_components(&half) > 1 || unanimous_set(&half).is_some() && prior_sd.is_none() {
            return Err(AnalysisError::Fit {
                what: "split-panel jackknife".into(),
                message: "a half of the judgements does not bound the scale values".into(),
            });
        }
        let half_layout = Layout::per_group(&half, 0);
        let fit = fit_fixed(link, &half_layout, &half, prior_sd)?;
        for (b, hb) in layout.blocks.iter().zip(&half_layout.blocks) {
            if b.between == hb.between {
                for c in 0..b.len {
                    sums[b.start + c] += fit.params[hb.start + c];
                    counts[b.start + c] += 1;
                }
            }
        }
        for (k, hk) in layout.stim_param.iter().zip(&half_layout.stim_param) {
            if let (Some(k), Some(hk)) = (k, hk) {
                sums[*k] += fit.params[*hk];
                counts[*k] += 1;
            }
        }
    }
    for i in 0..full.len() {
        if counts[i] == 2 {
            corrected[i] = 2.0 * full[i] - 0.5 * sums[i];
        }
    }
    Ok(corrected)
}

/// The inverse of the negative Hessian. When it is not positive definite, the variance
/// components (parameters from `n_fixed` on, log σ) whose curvature is nil (σ → 0, the
/// likelihood flat in log σ) are held fixed: their rows and columns are left out of the
/// inverse and come back NaN. Returns the covariance and the number of components held.
fn covariance_of(hessian: &DMatrix<f64>, n_fixed: usize) -> Option<(DMatrix<f64>, usize)> {
    let n = hessian.nrows();
    if let Some(ch) = (-hessian.clone()).cholesky() {
        return Some((ch.inverse(), 0));
    }
    let scale = (0..n).map(|i| hessian[(i, i)].abs()).fold(0.0f64, f64::max);
    let keep: Vec<usize> = (0..n)
        .filter(|&i| i < n_fixed || -hessian[(i, i)] > 1e-6 * scale)
        .collect();
    if keep.len() == n {
        return None;
    }
    let reduced = -hessian.select_rows(&keep).select_columns(&keep);
    let inverse = reduced.cholesky()?.inverse();
    let mut full = DMatrix::from_element(n, n, f64::NAN);
    for (a, &i) in keep.iter().enumerate() {
        for (b, &j) in keep.iter().enumerate() {
            full[(i, j)] = inverse[(a, b)];
        }
    }
    Some((full, n - keep.len()))
}

/// A (low, high) interval; either end `None` when not found.
type Interval = (Option<f64>, Option<f64>);

/// The fixed-effect model's log-likelihood maximised with parameter `i` fixed at `v` (Newton
/// from the optimum over the others).
fn fixed_profile(
    link: Link,
    layout: &Layout,
    data: &PairedData,
    prior_sd: Option<f64>,
    fit: &NewtonFit,
    i: usize,
    v: f64,
) -> Result<f64, AnalysisError> {
    let n = fit.params.len();
    let expand = |reduced: &[f64]| {
        let mut full = Vec::with_capacity(n);
        full.extend_from_slice(&reduced[..i]);
        full.push(v);
        full.extend_from_slice(&reduced[i..]);
        full
    };
    let keep: Vec<usize> = (0..n).filter(|&k| k != i).collect();
    let start: Vec<f64> = keep.iter().map(|&k| fit.params[k]).collect();
    let profile = newton(
        "profile likelihood",
        |r| {
            let (ll, g, h) = loglik_fixed(link, layout, data, &expand(r), None, prior_sd);
            (
                ll,
                g.select_rows(&keep),
                h.select_rows(&keep).select_columns(&keep),
            )
        },
        |r| layout.feasible(&expand(r)),
        start,
    )?;
    Ok(profile.loglik)
}

/// 95 % profile-likelihood intervals of each non-reference α (the contrast with the reference):
/// the two roots of r(v)² = χ²₁(0.95), r the signed root of the likelihood-ratio statistic with
/// α fixed at v and every other parameter re-maximised (`profile(i, v)`: the fixed-effect
/// likelihood, or the approximate marginal one of a random-effect model with the variance
/// components among the re-maximised), found by the secant method on r (nearly linear in v)
/// until |r| is within `tol` of the target.
fn profile_intervals(
    layout: &Layout,
    fit: &NewtonFit,
    tol: f64,
    mut profile: impl FnMut(usize, f64) -> Result<f64, AnalysisError>,
) -> Result<Vec<Interval>, AnalysisError> {
    let cov = covariance_of(&fit.hessian, layout.n_fixed()).map(|c| c.0);
    let target = CHI2_1_95.sqrt();
    let mut out = Vec::new();
    for i in layout.n_theta..layout.n_fixed() {
        let Some(cov) = &cov else {
            out.push((None, None));
            continue;
        };
        let estimate = fit.params[i];
        let se = cov[(i, i)].sqrt();
        let mut signed_root = |v: f64| -> Result<f64, AnalysisError> {
            let lr = (2.0 * (fit.loglik - profile(i, v)?)).max(0.0);
            Ok((v - estimate).signum() * lr.sqrt())
        };
        let mut side = |sign: f64| -> Result<Option<f64>, AnalysisError> {
            let (mut v0, mut r0) = (estimate, 0.0);
            let mut v1 = estimate + sign * 1.96 * se;
            let mut r1 = signed_root(v1)?;
            for _ in 0..40 {
                if (r1.abs() - target).abs() < tol {
                    return Ok(Some(v1));
                }
                let slope = (r1 - r0) / (v1 - v0);
                if !slope.is_finite() || slope <= 0.0 {
                    return Ok(None);
                }
                let v2 = v1 + (sign * target - r1) / slope;
                (v0, r0) = (v1, r1);
                v1 = v2;
                r1 = signed_root(v1)?;
            }
            Ok(None)
        };
        let low = side(-1.0)?;
        let high = side(1.0)?;
        out.push((low, high));
    }
    Ok(out)
}

/// Rank agreement of two scalings of one word pair.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScalingComparison {
    pub word_pair: String,
    pub a: Scaling,
    pub b: Scaling,
    /// Kendall's τ_b between the two orders of the stimuli valued by both.
    pub kendall_tau: Option<f64>,
    pub n_stimuli: usize,
    /// Pairs (higher in a, lower in a) that both scalings separate beyond their uncertainty
    /// but in opposite orders.
    pub disagreements: Vec<[String; 2]>,
}

/// Whether two stimuli's difference is beyond a scaling's uncertainty.
type Clear<'a> = Box<dyn Fn(&str, &str) -> bool + 'a>;

/// A scaling's values and its test of a difference, for the comparison.
struct Side<'a> {
    values: &'a BTreeMap<String, Option<f64>>,
    /// Whether the difference of two stimuli is beyond the uncertainty (95 %).
    clear: Clear<'a>,
}

/// Compares every pair of the scalings of each word pair (Scheffé's `scales` and the ordinal
/// `scalings`): Kendall's τ_b of the orders and the pairs of stimuli both separate clearly in
/// opposite directions (Scheffé: |difference| > Y(0.05); ordinal models: |difference| > 1.96
/// standard errors of the difference).
pub fn compare_scalings(
    scales: &[WordPairAnalysis],
    scalings: &[ScalingFit],
) -> Vec<ScalingComparison> {
    let mut out = Vec::new();
    for w in scales {
        let mut sides: Vec<(Scaling, Side<'_>)> = Vec::new();
        let y05 = w.yardstick.at_05;
        sides.push((
            Scaling::Scheffe,
            Side {
                values: &w.scale_values,
                clear: Box::new(move |a, b| {
                    let (Some(Some(x)), Some(Some(y))) =
                        (w.scale_values.get(a), w.scale_values.get(b))
                    else {
                        return false;
                    };
                    y05.is_some_and(|limit| (x - y).abs() > limit)
                }),
            },
        ));
        for fit in scalings.iter().filter(|f| f.word_pair == w.word_pair) {
            let index = |s: &str| fit.stimuli.iter().position(|r| r.stimulus == s);
            sides.push((
                fit.scaling,
                Side {
                    values: &fit.scale_values,
                    clear: Box::new(move |a, b| {
                        let (Some(i), Some(j)) = (index(a), index(b)) else {
                            return false;
                        };
                        let (Some(x), Some(y)) = (fit.stimuli[i].value, fit.stimuli[j].value)
                        else {
                            return false;
                        };
                        let c = &fit.covariance;
                        let var = c[i][i] + c[j][j] - 2.0 * c[i][j];
                        var.is_finite() && var > 0.0 && (x - y).abs() > 1.96 * var.sqrt()
                    }),
                },
            ));
        }
        for p in 0..sides.len() {
            for q in p + 1..sides.len() {
                let (ka, a) = &sides[p];
                let (kb, b) = &sides[q];
                let common: Vec<(&String, f64, f64)> = a
                    .values
                    .iter()
                    .filter_map(|(s, va)| match (va, b.values.get(s)) {
                        (Some(x), Some(Some(y))) => Some((s, *x, *y)),
                        _ => None,
                    })
                    .collect();
                let mut disagreements = Vec::new();
                for i in 0..common.len() {
                    for j in 0..common.len() {
                        let (si, ai, bi) = common[i];
                        let (sj, aj, bj) = common[j];
                        if ai > aj && bi < bj && (a.clear)(si, sj) && (b.clear)(si, sj) {
                            disagreements.push([si.clone(), sj.clone()]);
                        }
                    }
                }
                out.push(ScalingComparison {
                    word_pair: w.word_pair.clone(),
                    a: *ka,
                    b: *kb,
                    kendall_tau: kendall_tau_b(
                        &common.iter().map(|c| (c.1, c.2)).collect::<Vec<_>>(),
                    ),
                    n_stimuli: common.len(),
                    disagreements,
                });
            }
        }
    }
    out
}

/// Kendall's τ_b of paired values (ties in either variable adjust the denominator);
/// `None` when fewer than two pairs or either variable is constant.
pub fn kendall_tau_b(pairs: &[(f64, f64)]) -> Option<f64> {
    let (mut concordant, mut discordant, mut ties_x, mut ties_y) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..pairs.len() {
        for j in i + 1..pairs.len() {
            let dx = pairs[i].0 - pairs[j].0;
            let dy = pairs[i].1 - pairs[j].1;
            if dx == 0.0 && dy == 0.0 {
                continue;
            } else if dx == 0.0 {
                ties_x += 1.0;
            } else if dy == 0.0 {
                ties_y += 1.0;
            } else if dx * dy > 0.0 {
                concordant += 1.0;
            } else {
                discordant += 1.0;
            }
        }
    }
    let n1: f64 = concordant + discordant + ties_x;
    let n2: f64 = concordant + discordant + ties_y;
    let denominator = (n1 * n2).sqrt();
    (denominator > 0.0).then(|| (concordant - discordant) / denominator)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kendall_tau_of_known_orders() {
        let same: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, 2.0 * i as f64)).collect();
        assert_eq!(kendall_tau_b(&same), Some(1.0));
        let reversed: Vec<(f64, f64)> = (0..5).map(|i| (i as f64, -(i as f64))).collect();
        assert_eq!(kendall_tau_b(&reversed), Some(-1.0));
        // One swap among 4: (6 − 2·1 − 1·0…) 5 concordant, 1 discordant → 4/6.
        let one_swap = [(1.0, 1.0), (2.0, 3.0), (3.0, 2.0), (4.0, 4.0)];
        let tau = kendall_tau_b(&one_swap).expect("defined");
        assert!((tau - 4.0 / 6.0).abs() < 1e-15);
        assert_eq!(kendall_tau_b(&[(1.0, 1.0)]), None);
    }
}
