//! From [`Responses`] to an [`Analysis`]: one Scheffé analysis per word pair.

use serde::Serialize;

use crate::error::AnalysisError;
use crate::responses::{Responses, Scale};
use crate::scheffe::{self, Method, PairData, WordPairAnalysis};

/// What to analyse and how.
#[derive(Debug, Clone, Default)]
pub struct AnalysisOptions {
    /// The method; `None`: infer it from the design (the result says what was inferred).
    pub method: Option<Method>,
    /// Declared stimuli in the order wanted (e.g. from the experiment file); a declared stimulus
    /// never shown gets a null scale value. `None`: every id seen in the file, sorted.
    pub stimuli: Option<Vec<String>>,
    /// Fit by least squares even when the closed form applies (to cross-check the two paths).
    pub force_least_squares: bool,
}

/// How the method was chosen.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MethodSource {
    /// Given by the caller (`--method` or the experiment file).
    Given,
    /// Inferred from the design.
    Inferred,
}

/// The analysis of a responses file; serialises to the analysis JSON of docs/formats.md.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Analysis {
    /// The Scheffé method used.
    pub method: Method,
    /// One analysis per word pair, in order of first appearance.
    pub scales: Vec<WordPairAnalysis>,
    /// Whether the method was given or inferred.
    pub method_source: MethodSource,
    /// The rating scale.
    pub scale: Scale,
    /// The responses file.
    pub source: String,
    /// Whole-file notes (what the reader inferred, what the method inference saw).
    pub notes: Vec<String>,
    /// Regressions of scale values on stimulus attributes, when attributes were supplied
    /// (see [`crate::fit_impression_models`]); omitted from the JSON when empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub regressions: Vec<crate::regression::Regression>,
    /// The model choice behind each regression, when the predictors were chosen (see
    /// [`crate::choose_impression_models`]): aliasing, VIF, every subset ranked by AICc with
    /// its leave-one-out error, the runner-up; omitted from the JSON when empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub model_choice: Vec<crate::selection::ModelChoice>,
    /// Bootstrap intervals of the scale values per word pair, when requested (see
    /// [`crate::bootstrap_scale_values`]); omitted from the JSON when empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub bootstrap: Vec<WordPairBootstrap>,
    /// Ordinal scalings beside Scheffé's (see [`crate::fit_scaling`]), when requested; omitted
    /// from the JSON when empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub scalings: Vec<crate::scaling::ScalingFit>,
    /// Rank agreement between the scalings of each word pair (see
    /// [`crate::compare_scalings`]); omitted from the JSON when empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub scaling_comparisons: Vec<crate::scaling::ScalingComparison>,
}

/// Bootstrap intervals of one word pair's scale values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WordPairBootstrap {
    /// The word pair.
    pub word_pair: String,
    /// Coverage of the intervals.
    pub level: f64,
    /// Resamples drawn.
    pub n_resamples: usize,
    /// Seed used.
    pub seed: u64,
    /// One interval per stimulus.
    pub intervals: Vec<ScaleInterval>,
}

/// A bootstrap percentile interval of one scale value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaleInterval {
    /// Stimulus id.
    pub stimulus: String,
    /// Lower percentile bound.
    pub low: Option<f64>,
    /// Upper percentile bound.
    pub high: Option<f64>,
    /// Bootstrap standard error.
    pub se: Option<f64>,
}

impl Analysis {
    /// The analysis of a word pair by id.
    pub fn word_pair(&self, word_pair: &str) -> Option<&WordPairAnalysis> {
        self.scales.iter().find(|s| s.word_pair == word_pair)
    }
}

/// Analyses every word pair of `responses`.
pub fn analyse(
    responses: &Responses,
    options: &AnalysisOptions,
) -> Result<Analysis, AnalysisError> {
    let mut notes = responses.notes.clone();
    let (method, method_source) = match options.method {
        Some(m) => (m, MethodSource::Given),
        None => {
            let (m, why) = scheffe::infer_method(responses);
            notes.push(format!("method inferred: {m} — {why}"));
            (m, MethodSource::Inferred)
        }
    };
    let stimuli: Vec<String> = match &options.stimuli {
        Some(list) => {
            if let Some(unknown) = responses
                .stimuli
                .iter()
                .find(|s| !list.iter().any(|d| d == *s))
            {
                return Err(AnalysisError::Invalid {
                    name: "stimuli".into(),
                    message: format!(
                        "stimulus `{unknown}` appears in {} but not in the declared stimuli",
                        responses.source
                    ),
                });
            }
            list.clone()
        }
        None => {
            let mut list = responses.stimuli.clone();
            list.sort();
            list
        }
    };
    // Global stimulus index → position in `stimuli`.
    let position: Vec<usize> = responses
        .stimuli
        .iter()
        .map(|s| stimuli.iter().position(|d| d == s).expect("checked above"))
        .collect();

    // Copy judgements into per-word-pair buckets of compact rows in one sequential pass; each
    // bucket is then mapped to local indices in place (no gathers through index lists).
    let n_word_pairs = responses.word_pairs.len();
    let mut counts = vec![0usize; n_word_pairs];
    for j in &responses.judgements {
        counts[j.word_pair as usize] += 1;
    }
    let mut buckets: Vec<Vec<(u32, u32, u32, i32)>> =
        counts.iter().map(|&n| Vec::with_capacity(n)).collect();
    for j in &responses.judgements {
        buckets[j.word_pair as usize].push((j.participant, j.first, j.second, j.rating));
    }
    let mut scales = Vec::with_capacity(n_word_pairs);
    for (w, mut rows) in buckets.into_iter().enumerate() {
        let mut shown = vec![false; stimuli.len()];
        let mut participant_local = vec![u32::MAX; responses.participants.len()];
        let mut n_participants = 0u32;
        let mut participant_names = Vec::new();
        for &(participant, first, second, _) in &rows {
            shown[position[first as usize]] = true;
            shown[position[second as usize]] = true;
            if participant_local[participant as usize] == u32::MAX {
                participant_local[participant as usize] = n_participants;
                n_participants += 1;
                participant_names.push(responses.participants[participant as usize].clone());
            }
        }
        // Local stimulus index: rank among the shown stimuli, in declared order.
        let mut local = vec![u32::MAX; stimuli.len()];
        let mut t = 0u32;
        for (d, s) in shown.iter().enumerate() {
            if *s {
                local[d] = t;
                t += 1;
            }
        }
        let global_to_local: Vec<u32> = position.iter().map(|&d| local[d]).collect();
        for row in &mut rows {
            row.0 = participant_local[row.0 as usize];
            row.1 = global_to_local[row.1 as usize];
            row.2 = global_to_local[row.2 as usize];
        }
        let data = PairData {
            t: t as usize,
            n_participants: n_participants as usize,
            rows,
        };
        scales.push(scheffe::analyse_pair_data(
            method,
            &responses.word_pairs[w],
            &stimuli,
            &shown,
            &data,
            &participant_names,
            options.force_least_squares,
        )?);
    }
    Ok(Analysis {
        method,
        scales,
        method_source,
        scale: responses.scale,
        source: responses.source.clone(),
        notes,
        regressions: Vec::new(),
        model_choice: Vec::new(),
        bootstrap: Vec::new(),
        scalings: Vec::new(),
        scaling_comparisons: Vec::new(),
    })
}
