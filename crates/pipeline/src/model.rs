//! The model stage: the optic→motion model fitted on a fabric table (with impression models
//! chosen on an experiment's or a table's stimulus attributes, when scale values are given),
//! written as model JSON with observed-vs-predicted plots; and its prediction for one fabric.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context as _;
use lacelab_analysis::{
    AnalysisOptions, DEFAULT_IMPRESSION_PREDICTORS, ModelChoice, ModelSpec, OpticMotionModel,
    Prediction, ReadOptions, analyse, choose_impression_models_from_values, fit_motion_model,
    read_feature_table, read_model_json, read_scale_values_json, write_model_json,
    write_regression_plot,
};

use crate::attributes::{candidate_predictors, experiment_attribute_names, stimulus_attributes};
use crate::features::fabric_features;
use crate::write_atomic;

/// Where the impression models' stimulus attributes come from.
#[derive(Debug, Clone)]
pub enum ImpressionAttributes {
    /// A CSV of stimulus attributes (`stimulus,<attr>,…`).
    Table(PathBuf),
    /// An experiment folder (a `"model"` bend or shear is predicted by the motion model).
    Experiment(PathBuf),
}

/// Impression models to add to the motion model.
#[derive(Debug, Clone)]
pub struct ImpressionOptions {
    /// Analysis JSON (`.json`) or responses CSV whose scale values are regressed.
    pub source: PathBuf,
    pub attributes: ImpressionAttributes,
    /// Candidate attributes (`all`: every one); empty: the default.
    pub predictors: Vec<String>,
    /// Largest number of attributes in an impression model.
    pub max_predictors: Option<usize>,
}

/// What to fit and where to write it.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Fabric table CSV.
    pub fabrics: PathBuf,
    /// Optical features to fit on; empty: the model's default inputs.
    pub inputs: Vec<String>,
    pub impressions: Option<ImpressionOptions>,
    /// Model JSON to write.
    pub out: PathBuf,
    /// Folder for observed-vs-predicted plots (PNG + SVG of each fit).
    pub plots: Option<PathBuf>,
}

/// The fitted model and what was written.
#[derive(Debug)]
pub struct ExportOutcome {
    pub model: OpticMotionModel,
    /// Notes on the impression models' attributes (stimuli left out, missing values).
    pub notes: Vec<String>,
    /// The impression models' choice per word pair (empty without impressions).
    pub choices: Vec<ModelChoice>,
    /// Number of plot files written, when plots were asked for.
    pub n_plots: Option<usize>,
}

/// Fits the model, writes its JSON and, where asked, the plots.
pub fn export(options: &ExportOptions) -> anyhow::Result<ExportOutcome> {
    let table = read_feature_table(&options.fabrics)?;
    let mut spec = ModelSpec::default();
    if !options.inputs.is_empty() {
        spec.inputs = options.inputs.clone();
    }
    let (mut model, mut regressions) = fit_motion_model(&table, &spec)?;
    let mut notes = Vec::new();
    let mut choices = Vec::new();
    if let Some(impressions) = &options.impressions {
        let source = &impressions.source;
        let values: lacelab_analysis::ScaleValues =
            if source.extension().is_some_and(|e| e == "json") {
                read_scale_values_json(source)?
            } else {
                let responses =
                    lacelab_analysis::read_responses_csv(source, &ReadOptions::default())?;
                let analysis = analyse(&responses, &AnalysisOptions::default())?;
                analysis
                    .scales
                    .into_iter()
                    .map(|w| (w.word_pair, w.scale_values))
                    .collect()
            };
        let (attributes, candidates) = match &impressions.attributes {
            ImpressionAttributes::Table(path) => {
                let table = read_feature_table(path)?;
                let candidates =
                    candidate_predictors(&impressions.predictors, &table.names, &table.names)?;
                (table, candidates)
            }
            ImpressionAttributes::Experiment(dir) => {
                let experiment = lacelab_session::Experiment::load_dir(dir)
                    .with_context(|| format!("reading experiment {}", dir.display()))?;
                let default: Vec<String> = DEFAULT_IMPRESSION_PREDICTORS
                    .iter()
                    .map(|s| (*s).to_owned())
                    .collect();
                let candidates = candidate_predictors(
                    &impressions.predictors,
                    &experiment_attribute_names(),
                    &default,
                )?;
                let attributes =
                    stimulus_attributes(&experiment, &dir.display().to_string(), Some(&model));
                let (table, table_notes) = attributes.table(&candidates);
                notes = attributes.notes;
                notes.extend(table_notes);
                (table, candidates)
            }
        };
        let (impression_models, chosen) = choose_impression_models_from_values(
            &values,
            &attributes,
            &candidates,
            impressions.max_predictors,
        )?;
        model.impressions = impression_models;
        regressions.extend(chosen.iter().map(|c| c.chosen.clone()));
        choices = chosen;
    }
    write_model_json(&model, &options.out)?;
    let n_plots = match &options.plots {
        Some(dir) => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
            for r in &regressions {
                write_regression_plot(r, dir)?;
            }
            Some(2 * regressions.len())
        }
        None => None,
    };
    Ok(ExportOutcome {
        model,
        notes,
        choices,
        n_plots,
    })
}

/// Which model predicts which fabric, and where the prediction goes.
#[derive(Debug, Clone)]
pub struct PredictOptions {
    /// Model JSON written by [`export`].
    pub model: PathBuf,
    /// The fabric: a fit JSON, a fabric TOML, or a JSON object of named features.
    pub optics: PathBuf,
    /// Prediction JSON to write (outputs, impressions, warnings).
    pub json: Option<PathBuf>,
}

/// The fabric's features and the model's prediction from them.
#[derive(Debug)]
pub struct PredictOutcome {
    pub features: BTreeMap<String, f64>,
    pub prediction: Prediction,
}

/// Predicts the fabric's motion and impressions and writes the JSON where asked.
pub fn predict(options: &PredictOptions) -> anyhow::Result<PredictOutcome> {
    let model = read_model_json(&options.model)?;
    let features = fabric_features(&options.optics)?;
    let prediction = model.predict(&features)?;
    if let Some(path) = &options.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "model": options.model.display().to_string(),
            "optics": options.optics.display().to_string(),
            "features": features,
            "outputs": prediction.outputs,
            "impressions": prediction.impressions,
            "warnings": prediction.warnings,
        }))?;
        write_atomic(path, text.as_bytes())?;
    }
    Ok(PredictOutcome {
        features,
        prediction,
    })
}
