//! The optic→motion model: motion parameters (KES bend and shear) of fabrics as linear functions
//! of their optical features, fitted on a catalogue of fabrics and exported as JSON with
//! coefficients, units, residual SD, R² and the range of each input it was fitted on; plus
//! impression models (scale value of a word pair ~ stimulus attributes) in the same file.
//!
//! Features are plain named f64 values: this crate knows nothing of the btdf crate. The
//! optical feature names used by default are those of `lacelab_btdf::OpticalSummary`.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::analysis::Analysis;
use crate::error::AnalysisError;
use crate::regression::{INTERCEPT, Regression, fit_linear};
use crate::selection::{Alias, CandidateModel, ModelChoice, select_model};

/// The optical features of `lacelab_btdf::OpticalSummary`, in its field order.
pub const OPTICAL_FEATURES: [&str; 4] = [
    "specular_reflectance",
    "diffuse_reflectance",
    "directional_transmittance",
    "diffuse_transmittance",
];

/// The motion features of a stimulus, as named in feature tables and the model JSON: KES bend
/// B (gf·cm²/cm) and shear G (gf/(cm·deg)).
pub const MOTION_FEATURES: [&str; 2] = ["bend_gf_cm2_per_cm", "shear_gf_per_cm_deg"];

/// The impression predictors used when none are named: the paper's — bend, shear, specular
/// reflectance and diffuse transmittance.
pub const DEFAULT_IMPRESSION_PREDICTORS: [&str; 4] = [
    "bend_gf_cm2_per_cm",
    "shear_gf_per_cm_deg",
    "specular_reflectance",
    "diffuse_transmittance",
];

/// A table of named numeric columns keyed by an id column (fabrics, stimuli).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureTable {
    /// File name, for messages.
    pub source: String,
    /// Row ids (first column).
    pub ids: Vec<String>,
    /// Column names after the id, in file order.
    pub names: Vec<String>,
    /// `columns[k][row]`.
    pub columns: Vec<Vec<f64>>,
}

impl FeatureTable {
    /// A column by name.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|k| self.columns[k].as_slice())
    }

    /// The value of `name` for row `id`.
    pub fn value(&self, id: &str, name: &str) -> Option<f64> {
        let row = self.ids.iter().position(|i| i == id)?;
        self.column(name).map(|c| c[row])
    }
}

/// Reads a feature table CSV: a header whose first column is the id (e.g. `fabric` or
/// `stimulus`), then numeric columns; `#` lines are comments.
pub fn read_feature_table(path: &Path) -> Result<FeatureTable, AnalysisError> {
    let file = std::fs::File::open(path).map_err(|e| AnalysisError::io(path, e))?;
    parse_feature_table(std::io::BufReader::new(file), &path.display().to_string())
}

/// Parses a feature table from any reader.
pub fn parse_feature_table(reader: impl Read, source: &str) -> Result<FeatureTable, AnalysisError> {
    let mut csv = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(reader);
    let header = csv
        .headers()
        .map_err(|e| AnalysisError::csv(source, 1, "header", e.to_string()))?
        .clone();
    if header.len() < 2 {
        return Err(AnalysisError::csv(
            source,
            1,
            "header",
            "needs an id column and at least one numeric column",
        ));
    }
    let names: Vec<String> = header.iter().skip(1).map(str::to_owned).collect();
    let mut table = FeatureTable {
        source: source.to_owned(),
        ids: Vec::new(),
        names: names.clone(),
        columns: vec![Vec::new(); names.len()],
    };
    for record in csv.records() {
        let record = record.map_err(|e| {
            AnalysisError::csv(
                source,
                e.position().map_or(0, |p| p.line()),
                "record",
                e.to_string(),
            )
        })?;
        let line = record.position().map_or(0, |p| p.line());
        let id = record.get(0).unwrap_or("");
        if id.is_empty() {
            return Err(AnalysisError::csv(source, line, &header[0], "empty id"));
        }
        if table.ids.iter().any(|i| i == id) {
            return Err(AnalysisError::csv(
                source,
                line,
                &header[0],
                format!("`{id}` appears twice"),
            ));
        }
        table.ids.push(id.to_owned());
        for (k, name) in names.iter().enumerate() {
            let text = record.get(k + 1).unwrap_or("");
            let value: f64 = text
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    AnalysisError::csv(
                        source,
                        line,
                        name,
                        format!("`{text}` is not a finite number"),
                    )
                })?;
            table.columns[k].push(value);
        }
    }
    if table.ids.is_empty() {
        return Err(AnalysisError::csv(source, 0, "record", "no rows"));
    }
    Ok(table)
}

/// The range an input was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputRange {
    /// Feature name.
    pub name: String,
    /// Smallest value in the fitting data.
    pub min: f64,
    /// Largest value in the fitting data.
    pub max: f64,
}

/// One fitted output: `value = intercept + Σ coefficients[name] · feature[name]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedOutput {
    /// Output name, e.g. `bend`.
    pub name: String,
    /// The table column it was fitted to.
    pub column: String,
    /// Its unit, e.g. `gf·cm²/cm`.
    pub unit: String,
    /// Intercept, in `unit`.
    pub intercept: f64,
    /// Coefficient per input, in `unit` per unit of the input.
    pub coefficients: BTreeMap<String, f64>,
    /// Residual standard deviation, in `unit` (null with no residual df).
    pub residual_sd: Option<f64>,
    /// R² of the fit.
    pub r_squared: Option<f64>,
    /// Adjusted R².
    pub adj_r_squared: Option<f64>,
    /// Leave-one-out cross-validated RMSE, in `unit`: each fabric predicted by the fit without
    /// it (null where a fabric has leverage 1).
    #[serde(default)]
    pub loo_rmse: Option<f64>,
    /// Number of fabrics it was fitted on.
    pub n: usize,
    /// Ranges of the inputs it was fitted on.
    pub inputs: Vec<InputRange>,
}

impl FittedOutput {
    fn from_regression(
        name: &str,
        column: &str,
        unit: &str,
        fit: &Regression,
        inputs: Vec<InputRange>,
        loo_rmse: Option<f64>,
    ) -> Self {
        Self {
            name: name.to_owned(),
            column: column.to_owned(),
            unit: unit.to_owned(),
            intercept: fit.coefficient(INTERCEPT).map_or(0.0, |c| c.estimate),
            coefficients: fit
                .coefficients
                .iter()
                .skip(1)
                .map(|c| (c.name.clone(), c.estimate))
                .collect(),
            residual_sd: fit.residual_sd,
            r_squared: fit.r_squared,
            adj_r_squared: fit.adj_r_squared,
            loo_rmse,
            n: fit.n,
            inputs,
        }
    }

    /// Evaluates the output at named feature values, with a warning per input outside the
    /// fitted range. Errors when an input is missing.
    pub fn predict(
        &self,
        features: &BTreeMap<String, f64>,
    ) -> Result<(f64, Vec<String>), AnalysisError> {
        let mut value = self.intercept;
        let mut warnings = Vec::new();
        for (name, coefficient) in &self.coefficients {
            let x = *features.get(name).ok_or_else(|| AnalysisError::Invalid {
                name: name.clone(),
                message: format!("the model of {} needs input `{name}`", self.name),
            })?;
            value += coefficient * x;
            if let Some(range) = self.inputs.iter().find(|r| &r.name == name)
                && !(range.min..=range.max).contains(&x)
            {
                warnings.push(format!(
                    "{}: input {name} = {x} lies outside the fitted range [{}, {}]: extrapolating",
                    self.name, range.min, range.max
                ));
            }
        }
        Ok((value, warnings))
    }
}

/// What to fit: outputs (name, table column, unit) and the input features.
#[derive(Debug, Clone)]
pub struct ModelSpec {
    /// (output name, column in the fabric table, unit).
    pub outputs: Vec<(String, String, String)>,
    /// Input feature columns.
    pub inputs: Vec<String>,
}

impl Default for ModelSpec {
    /// Bend and shear from specular reflectance and diffuse transmittance, the two optical
    /// features the paper found flexibility and weight impressions to depend on.
    fn default() -> Self {
        Self {
            outputs: vec![
                (
                    "bend".into(),
                    "bend_gf_cm2_per_cm".into(),
                    "gf·cm²/cm".into(),
                ),
                (
                    "shear".into(),
                    "shear_gf_per_cm_deg".into(),
                    "gf/(cm·deg)".into(),
                ),
            ],
            inputs: vec![
                "specular_reflectance".into(),
                "diffuse_transmittance".into(),
            ],
        }
    }
}

/// An impression model: a word pair's scale values regressed on stimulus attributes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImpressionModel {
    /// The word pair.
    pub word_pair: String,
    /// `scale value = intercept + Σ coefficients · attribute`.
    pub intercept: f64,
    /// Coefficient per attribute.
    pub coefficients: BTreeMap<String, f64>,
    /// R².
    pub r_squared: Option<f64>,
    /// Adjusted R².
    pub adj_r_squared: Option<f64>,
    /// Residual SD in scale-value units.
    pub residual_sd: Option<f64>,
    /// Stimuli used.
    pub n: usize,
    /// Attribute ranges.
    pub inputs: Vec<InputRange>,
    /// Standardised β (coefficient · sd(attribute)/sd(scale value)) per attribute.
    #[serde(default)]
    pub standardized_betas: BTreeMap<String, f64>,
    /// How the attributes were chosen; absent when they were given as a fixed list.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<SelectionSummary>,
}

/// The evidence behind an impression model's attributes (see [`crate::select_model`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionSummary {
    /// Always `AICc` (the ranking criterion).
    pub criterion: String,
    /// The candidate attributes.
    pub candidates: Vec<String>,
    /// The candidates the design can tell apart.
    pub identifiable: Vec<String>,
    /// The others, each with its exact relation to the identifiable ones: a coefficient of an
    /// identifiable attribute also stands for the attributes aliased with it.
    pub aliased: Vec<Alias>,
    /// AICc of the chosen model.
    pub aicc: Option<f64>,
    /// Its Akaike weight among all subsets fitted.
    pub akaike_weight: Option<f64>,
    /// Its leave-one-out RMSE, in scale-value units.
    pub loo_rmse: Option<f64>,
    /// The second-best model by AICc.
    pub runner_up: Option<CandidateModel>,
    /// The attributes of the model with the smallest leave-one-out error.
    pub loo_best: Option<Vec<String>>,
}

impl ImpressionModel {
    fn from_regression(fit: &Regression, inputs: Vec<InputRange>) -> Self {
        Self {
            word_pair: fit.response.clone(),
            intercept: fit.coefficients[0].estimate,
            coefficients: fit
                .coefficients
                .iter()
                .skip(1)
                .map(|c| (c.name.clone(), c.estimate))
                .collect(),
            r_squared: fit.r_squared,
            adj_r_squared: fit.adj_r_squared,
            residual_sd: fit.residual_sd,
            n: fit.n,
            inputs,
            standardized_betas: fit
                .coefficients
                .iter()
                .skip(1)
                .filter_map(|c| c.standardized_beta.map(|b| (c.name.clone(), b)))
                .collect(),
            selection: None,
        }
    }

    /// The predicted scale value at named attribute values, with a warning per attribute
    /// outside the range the model was fitted on. Errors when an attribute is missing.
    pub fn predict(
        &self,
        features: &BTreeMap<String, f64>,
    ) -> Result<(f64, Vec<String>), AnalysisError> {
        let mut value = self.intercept;
        let mut warnings = Vec::new();
        for (name, coefficient) in &self.coefficients {
            let x = *features.get(name).ok_or_else(|| AnalysisError::Invalid {
                name: name.clone(),
                message: format!("the impression model of {} needs `{name}`", self.word_pair),
            })?;
            value += coefficient * x;
            if let Some(range) = self.inputs.iter().find(|r| &r.name == name)
                && !(range.min..=range.max).contains(&x)
            {
                warnings.push(format!(
                    "{}: {name} = {x} lies outside the fitted range [{}, {}]: extrapolating",
                    self.word_pair, range.min, range.max
                ));
            }
        }
        Ok((value, warnings))
    }
}

/// The exported model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OpticMotionModel {
    /// Always `lacelab optic-motion model`.
    pub kind: String,
    /// Format version (1).
    pub version: u32,
    /// The fabric table it was fitted on.
    pub fitted_on: String,
    /// Motion outputs.
    pub outputs: Vec<FittedOutput>,
    /// Impression models, if analysis results were given.
    #[serde(default)]
    pub impressions: Vec<ImpressionModel>,
}

fn ranges(table: &FeatureTable, inputs: &[String], rows: Option<&[usize]>) -> Vec<InputRange> {
    inputs
        .iter()
        .map(|name| {
            let column = table.column(name).unwrap_or(&[]);
            let values: Vec<f64> = match rows {
                Some(rows) => rows.iter().map(|&r| column[r]).collect(),
                None => column.to_vec(),
            };
            InputRange {
                name: name.clone(),
                min: values.iter().copied().fold(f64::INFINITY, f64::min),
                max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            }
        })
        .collect()
}

fn require<'a>(table: &'a FeatureTable, name: &str) -> Result<&'a [f64], AnalysisError> {
    table.column(name).ok_or_else(|| AnalysisError::Fit {
        what: table.source.clone(),
        message: format!("no column `{name}` (columns: {})", table.names.join(", ")),
    })
}

/// Fits the motion outputs of `spec` on a fabric table; returns the model and the full
/// regressions (for reports and observed-vs-predicted plots).
pub fn fit_motion_model(
    table: &FeatureTable,
    spec: &ModelSpec,
) -> Result<(OpticMotionModel, Vec<Regression>), AnalysisError> {
    let columns: Vec<Vec<f64>> = spec
        .inputs
        .iter()
        .map(|n| require(table, n).map(<[f64]>::to_vec))
        .collect::<Result<_, _>>()?;
    let mut outputs = Vec::new();
    let mut regressions = Vec::new();
    for (name, column, unit) in &spec.outputs {
        let y = require(table, column)?;
        let fit = fit_linear(name, y, &spec.inputs, &columns, &table.ids)?;
        let refs: Vec<&[f64]> = columns.iter().map(Vec::as_slice).collect();
        let loo = crate::selection::loo_rmse(y, &refs, &format!("{name} on {}", table.source))?;
        outputs.push(FittedOutput::from_regression(
            name,
            column,
            unit,
            &fit,
            ranges(table, &spec.inputs, None),
            loo,
        ));
        regressions.push(fit);
    }
    Ok((
        OpticMotionModel {
            kind: "lacelab optic-motion model".into(),
            version: 1,
            fitted_on: table.source.clone(),
            outputs,
            impressions: Vec::new(),
        },
        regressions,
    ))
}

/// Scale values per word pair: `(word_pair, stimulus → value or null)`.
pub type ScaleValues = Vec<(String, BTreeMap<String, Option<f64>>)>;

/// Regresses each word pair's scale values on the stimulus attributes `inputs` (rows of
/// `attributes` are stimuli). Stimuli with a null scale value are left out.
pub fn fit_impression_models(
    analysis: &Analysis,
    attributes: &FeatureTable,
    inputs: &[String],
) -> Result<(Vec<ImpressionModel>, Vec<Regression>), AnalysisError> {
    let values: ScaleValues = analysis
        .scales
        .iter()
        .map(|w| (w.word_pair.clone(), w.scale_values.clone()))
        .collect();
    fit_impression_models_from_values(&values, attributes, inputs)
}

/// [`fit_impression_models`] on scale values read back from an analysis JSON
/// ([`read_scale_values_json`]).
pub fn fit_impression_models_from_values(
    values: &ScaleValues,
    attributes: &FeatureTable,
    inputs: &[String],
) -> Result<(Vec<ImpressionModel>, Vec<Regression>), AnalysisError> {
    for name in inputs {
        require(attributes, name)?;
    }
    let mut models = Vec::new();
    let mut regressions = Vec::new();
    for (word_pair, scale_values) in values {
        let (rows, y, labels) = rows_with_values(scale_values, attributes);
        let columns: Vec<Vec<f64>> = inputs
            .iter()
            .map(|n| {
                let c = attributes.column(n).expect("checked above");
                rows.iter().map(|&r| c[r]).collect()
            })
            .collect();
        let fit = fit_linear(word_pair, &y, inputs, &columns, &labels)?;
        models.push(ImpressionModel::from_regression(
            &fit,
            ranges(attributes, inputs, Some(&rows)),
        ));
        regressions.push(fit);
    }
    Ok((models, regressions))
}

/// Rows of `attributes` with a scale value: (rows, values, stimulus ids).
pub(crate) fn rows_with_values(
    scale_values: &BTreeMap<String, Option<f64>>,
    attributes: &FeatureTable,
) -> (Vec<usize>, Vec<f64>, Vec<String>) {
    let mut rows = Vec::new();
    let mut y = Vec::new();
    let mut labels = Vec::new();
    for (stimulus, value) in scale_values {
        if let (Some(v), Some(row)) = (value, attributes.ids.iter().position(|i| i == stimulus)) {
            rows.push(row);
            y.push(*v);
            labels.push(stimulus.clone());
        }
    }
    (rows, y, labels)
}

/// Chooses, per word pair, the attributes among `candidates` that its scale values depend on
/// ([`crate::select_model`]: aliasing report, all subsets up to the size n allows ranked by
/// AICc, leave-one-out error beside it, `max_predictors` an optional further limit). Returns
/// the chosen models (for the model JSON) and the full choices (for the report).
pub fn choose_impression_models(
    analysis: &Analysis,
    attributes: &FeatureTable,
    candidates: &[String],
    max_predictors: Option<usize>,
) -> Result<(Vec<ImpressionModel>, Vec<ModelChoice>), AnalysisError> {
    let values: ScaleValues = analysis
        .scales
        .iter()
        .map(|w| (w.word_pair.clone(), w.scale_values.clone()))
        .collect();
    choose_impression_models_from_values(&values, attributes, candidates, max_predictors)
}

/// [`choose_impression_models`] on scale values read back from an analysis JSON.
pub fn choose_impression_models_from_values(
    values: &ScaleValues,
    attributes: &FeatureTable,
    candidates: &[String],
    max_predictors: Option<usize>,
) -> Result<(Vec<ImpressionModel>, Vec<ModelChoice>), AnalysisError> {
    for name in candidates {
        require(attributes, name)?;
    }
    let mut models = Vec::new();
    let mut choices = Vec::new();
    for (word_pair, scale_values) in values {
        let (rows, y, labels) = rows_with_values(scale_values, attributes);
        let columns: Vec<Vec<f64>> = candidates
            .iter()
            .map(|n| {
                let c = attributes.column(n).expect("checked above");
                rows.iter().map(|&r| c[r]).collect()
            })
            .collect();
        let choice = select_model(word_pair, &y, candidates, &columns, &labels, max_predictors)?;
        let chosen: Vec<String> = choice
            .chosen_predictors()
            .into_iter()
            .map(str::to_owned)
            .collect();
        let mut model = ImpressionModel::from_regression(
            &choice.chosen,
            ranges(attributes, &chosen, Some(&rows)),
        );
        let best = &choice.ranking[0];
        model.selection = Some(SelectionSummary {
            criterion: "AICc".into(),
            candidates: candidates.to_vec(),
            identifiable: choice.aliasing.identifiable.clone(),
            aliased: choice.aliasing.aliased.clone(),
            aicc: best.aicc,
            akaike_weight: best.akaike_weight,
            loo_rmse: best.loo_rmse,
            runner_up: choice.runner_up.clone(),
            loo_best: choice.loo_best.clone(),
        });
        models.push(model);
        choices.push(choice);
    }
    Ok((models, choices))
}

/// One predicted output.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictedValue {
    /// Output name.
    pub name: String,
    /// Predicted value.
    pub value: f64,
    /// Unit.
    pub unit: String,
    /// Residual SD of the fit (a rough ±1σ band).
    pub residual_sd: Option<f64>,
}

/// One predicted impression.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictedImpression {
    /// The word pair.
    pub word_pair: String,
    /// Predicted scale value.
    pub value: f64,
    /// Residual SD of the impression model, in scale-value units.
    pub residual_sd: Option<f64>,
    /// Attributes that were not given and were taken from the motion outputs predicted here.
    pub from_motion_model: Vec<String>,
}

/// Predictions of every motion output (and impression) with the out-of-range warnings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Prediction {
    /// One per output.
    pub outputs: Vec<PredictedValue>,
    /// One per impression model, from the given features plus, where a motion attribute is not
    /// given, the motion output predicted for it.
    pub impressions: Vec<PredictedImpression>,
    /// Inputs outside the fitted ranges.
    pub warnings: Vec<String>,
}

impl OpticMotionModel {
    /// Predicts the motion outputs from named features, then the impressions from the features
    /// and, for a motion attribute the features do not give (its output's table column, e.g.
    /// `bend_gf_cm2_per_cm`), the motion output predicted for it.
    pub fn predict(&self, features: &BTreeMap<String, f64>) -> Result<Prediction, AnalysisError> {
        let mut outputs = Vec::new();
        let mut warnings = Vec::new();
        let mut with_motion = features.clone();
        let mut from_model = Vec::new();
        for o in &self.outputs {
            let (value, w) = o.predict(features)?;
            warnings.extend(w);
            if !features.contains_key(&o.column) {
                with_motion.insert(o.column.clone(), value);
                from_model.push(o.column.clone());
            }
            outputs.push(PredictedValue {
                name: o.name.clone(),
                value,
                unit: o.unit.clone(),
                residual_sd: o.residual_sd,
            });
        }
        let mut impressions = Vec::new();
        for m in &self.impressions {
            let (value, w) = m.predict(&with_motion)?;
            warnings.extend(w);
            impressions.push(PredictedImpression {
                word_pair: m.word_pair.clone(),
                value,
                residual_sd: m.residual_sd,
                from_motion_model: from_model
                    .iter()
                    .filter(|c| m.coefficients.contains_key(*c))
                    .cloned()
                    .collect(),
            });
        }
        Ok(Prediction {
            outputs,
            impressions,
            warnings,
        })
    }
}

/// Writes a model as pretty JSON.
pub fn write_model_json(model: &OpticMotionModel, path: &Path) -> Result<(), AnalysisError> {
    let text = serde_json::to_string_pretty(model).expect("a model always serialises");
    std::fs::write(path, text + "\n").map_err(|e| AnalysisError::io(path, e))
}

/// Reads a model JSON.
pub fn read_model_json(path: &Path) -> Result<OpticMotionModel, AnalysisError> {
    let text = std::fs::read_to_string(path).map_err(|e| AnalysisError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| AnalysisError::Json {
        file: path.display().to_string(),
        message: e.to_string(),
    })
}

/// Reads per-word-pair scale values back from an analysis JSON (the interface in docs/formats.md):
/// `(word_pair, stimulus → value or null)`.
pub fn read_scale_values_json(path: &Path) -> Result<ScaleValues, AnalysisError> {
    let file = path.display().to_string();
    let bad = |message: &str| AnalysisError::Json {
        file: file.clone(),
        message: message.to_owned(),
    };
    let text = std::fs::read_to_string(path).map_err(|e| AnalysisError::io(path, e))?;
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(&e.to_string()))?;
    let scales = value["scales"]
        .as_array()
        .ok_or_else(|| bad("no `scales` array"))?;
    scales
        .iter()
        .map(|s| {
            let word_pair = s["word_pair"]
                .as_str()
                .ok_or_else(|| bad("a scale without `word_pair`"))?;
            let values = s["scale_values"]
                .as_object()
                .ok_or_else(|| bad("a scale without `scale_values`"))?;
            Ok((
                word_pair.to_owned(),
                values
                    .iter()
                    .map(|(k, v)| (k.clone(), v.as_f64()))
                    .collect(),
            ))
        })
        .collect()
}

/// A fabric whose yarn thicknesses and optical summary calibrate the synthetic catalogue.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CatalogAnchor {
    pub name: &'static str,
    pub warp_thickness_mm: f64,
    pub weft_thickness_mm: f64,
    pub specular_reflectance: f64,
    pub diffuse_reflectance: f64,
    pub directional_transmittance: f64,
    pub diffuse_transmittance: f64,
}

/// The three bundled fabrics (`experiments/lace-curtain/fabrics`): their `[yarn]` thicknesses
/// and the optical summary of their `[optics]` (`lacelab_btdf::optical_summary`, 5 decimals; a
/// test in the root package recomputes them from the fabric files).
pub const BUNDLED_ANCHORS: [CatalogAnchor; 3] = [
    CatalogAnchor {
        name: "pliable-light",
        warp_thickness_mm: 0.12,
        weft_thickness_mm: 0.10,
        specular_reflectance: 0.07326,
        diffuse_reflectance: 0.22,
        directional_transmittance: 0.39728,
        diffuse_transmittance: 0.04990,
    },
    CatalogAnchor {
        name: "middle",
        warp_thickness_mm: 0.20,
        weft_thickness_mm: 0.18,
        specular_reflectance: 0.04169,
        diffuse_reflectance: 0.38,
        directional_transmittance: 0.26069,
        diffuse_transmittance: 0.05579,
    },
    CatalogAnchor {
        name: "stiff-heavy",
        warp_thickness_mm: 0.30,
        weft_thickness_mm: 0.28,
        specular_reflectance: 0.02212,
        diffuse_reflectance: 0.55,
        directional_transmittance: 0.13206,
        diffuse_transmittance: 0.05102,
    },
];

/// The quadratic in the weft thickness through the three anchors' values of one feature
/// (Lagrange form).
fn through_anchors(
    anchors: &[CatalogAnchor; 3],
    value: fn(&CatalogAnchor) -> f64,
    weft: f64,
) -> f64 {
    let x: [f64; 3] = anchors.map(|a| a.weft_thickness_mm);
    (0..3)
        .map(|i| {
            let basis: f64 = (0..3)
                .filter(|&j| j != i)
                .map(|j| (weft - x[j]) / (x[i] - x[j]))
                .product();
            value(&anchors[i]) * basis
        })
        .sum()
}

/// The synthetic fabric catalogue shipped as `experiments/lace-curtain/fabric-catalog.csv`.
/// NOT measured data: `n_fabrics` fabrics drawn from stated relations with seeded noise
/// (ChaCha8, `seed`), following the directions the paper reports, and calibrated so that the
/// three bundled fabrics ([`BUNDLED_ANCHORS`]) lie on them: a model fitted on the catalogue then
/// predicts the bundled fabrics by interpolation. Relations (thickness in mm, N an independent
/// standard normal per use, q_f the quadratic in weft thickness through the anchors' values of
/// feature f):
///
/// - warp stratified over [0.09, 0.33], beyond the anchors' 0.12–0.30 on both sides: fabric k
///   (0-based) of n draws warp ~ U(0.09 + 0.24·k/n, 0.09 + 0.24·(k+1)/n), so the catalogue covers
///   the range evenly whatever the seed;
///   weft = warp − 0.02 + U(−0.015, 0.015) (the anchors' warp/weft pairs lie on it);
/// - bend B [gf·cm²/cm] = 0.72·warp^2.2·(1 + 0.05·N) — rises with warp thickness (the anchors'
///   B, the mean of warp and weft, are within 10 % of it);
/// - shear G [gf/(cm·deg)] = (1.67·(warp + weft) − 0.17)·(1 + 0.05·N) (least squares through
///   the anchors);
/// - specular_reflectance = q(weft) + 0.002·N — falls with weft thickness;
/// - directional_transmittance = q(weft) + 0.008·N — falls with weft thickness;
/// - diffuse_reflectance = q(weft) + 0.008·N;
/// - diffuse_transmittance = q(weft) + 0.0015·N (nearly flat, highest near the middle fabric).
///
/// Values are written with 5 decimals.
pub fn synthetic_fabric_catalog_csv(n_fabrics: usize, seed: u64) -> String {
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, StandardNormal};
    let anchors = &BUNDLED_ANCHORS;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = String::from(
        "fabric,specular_reflectance,diffuse_reflectance,directional_transmittance,\
         diffuse_transmittance,warp_thickness_mm,weft_thickness_mm,bend_gf_cm2_per_cm,\
         shear_gf_per_cm_deg\n",
    );
    for k in 0..n_fabrics {
        let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
        let (n1, n2, n3, n4, n5, n6) = (normal(), normal(), normal(), normal(), normal(), normal());
        let warp: f64 = 0.09 + 0.24 * (k as f64 + rng.random_range(0.0..1.0)) / n_fabrics as f64;
        let weft: f64 = warp - 0.02 + rng.random_range(-0.015..0.015);
        let bend = 0.72 * warp.powf(2.2) * (1.0 + 0.05 * n1);
        let shear = (1.67 * (warp + weft) - 0.17) * (1.0 + 0.05 * n2);
        let q = |f: fn(&CatalogAnchor) -> f64| through_anchors(anchors, f, weft);
        let specular = q(|a| a.specular_reflectance) + 0.002 * n3;
        let directional = q(|a| a.directional_transmittance) + 0.008 * n4;
        let diffuse_r = q(|a| a.diffuse_reflectance) + 0.008 * n5;
        let diffuse_t = q(|a| a.diffuse_transmittance) + 0.0015 * n6;
        out.push_str(&format!(
            "F{:02},{specular:.5},{diffuse_r:.5},{directional:.5},{diffuse_t:.5},{warp:.5},{weft:.5},{bend:.5},{shear:.5}\n",
            k + 1
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> FeatureTable {
        // bend = 10 + 100·spec − 20·dt exactly, shear = 1 + spec + dt + small pattern.
        let mut text = String::from(
            "fabric,specular_reflectance,diffuse_transmittance,bend_gf_cm2_per_cm,shear_gf_per_cm_deg\n",
        );
        for i in 0..8 {
            let (s, d) = (
                0.02 + 0.01 * f64::from(i),
                0.3 + 0.05 * f64::from((i * 3) % 5),
            );
            let bend = 10.0 + 100.0 * s - 20.0 * d;
            let shear = 1.0 + s + d + [0.01, -0.01][i as usize % 2];
            text.push_str(&format!("F{i},{s},{d},{bend},{shear}\n"));
        }
        parse_feature_table(text.as_bytes(), "t.csv").expect("valid")
    }

    #[test]
    fn motion_model_recovers_an_exact_relation_and_warns_out_of_range() {
        let (model, _) = fit_motion_model(&table(), &ModelSpec::default()).expect("fits");
        let bend = &model.outputs[0];
        assert!((bend.intercept - 10.0).abs() < 1e-9);
        assert!((bend.coefficients["specular_reflectance"] - 100.0).abs() < 1e-9);
        assert!((bend.coefficients["diffuse_transmittance"] + 20.0).abs() < 1e-9);
        let features: BTreeMap<String, f64> = [
            ("specular_reflectance".to_owned(), 0.05),
            ("diffuse_transmittance".to_owned(), 0.4),
        ]
        .into();
        let p = model.predict(&features).expect("predicts");
        assert!((p.outputs[0].value - (10.0 + 5.0 - 8.0)).abs() < 1e-9);
        assert!(p.warnings.is_empty());
        let far: BTreeMap<String, f64> = [
            ("specular_reflectance".to_owned(), 0.5),
            ("diffuse_transmittance".to_owned(), 0.4),
        ]
        .into();
        let p = model.predict(&far).expect("predicts");
        assert_eq!(p.warnings.len(), 2, "{:?}", p.warnings); // both outputs use specular
        assert!(p.warnings[0].contains("outside the fitted range"));
        let missing: BTreeMap<String, f64> = [("specular_reflectance".to_owned(), 0.05)].into();
        assert!(model.predict(&missing).is_err());
    }

    #[test]
    fn motion_model_loo_error_equals_refitting_without_each_fabric() {
        let table = parse_feature_table(
            synthetic_fabric_catalog_csv(12, 3).as_bytes(),
            "catalog.csv",
        )
        .expect("valid");
        let spec = ModelSpec::default();
        let (model, _) = fit_motion_model(&table, &spec).expect("fits");
        for (o, (_, column, _)) in model.outputs.iter().zip(&spec.outputs) {
            let y = table.column(column).expect("column");
            let mut press = 0.0;
            for left_out in 0..y.len() {
                let keep: Vec<usize> = (0..y.len()).filter(|&r| r != left_out).collect();
                let cols: Vec<Vec<f64>> = spec
                    .inputs
                    .iter()
                    .map(|n| {
                        let c = table.column(n).expect("input");
                        keep.iter().map(|&r| c[r]).collect()
                    })
                    .collect();
                let ys: Vec<f64> = keep.iter().map(|&r| y[r]).collect();
                let ids: Vec<String> = keep.iter().map(|&r| table.ids[r].clone()).collect();
                let fit = fit_linear("y", &ys, &spec.inputs, &cols, &ids).expect("refits");
                let predicted = fit
                    .predict(|n| table.column(n).map(|c| c[left_out]))
                    .expect("predicts");
                press += (y[left_out] - predicted).powi(2);
            }
            let brute = (press / y.len() as f64).sqrt();
            let got = o.loo_rmse.expect("defined");
            assert!(
                (got - brute).abs() <= 1e-9 * brute,
                "{}: hat-matrix LOO {got} vs refits {brute}",
                o.name
            );
            assert!(got >= o.residual_sd.expect("sd") * 0.5, "{}", o.name);
        }
    }

    #[test]
    fn model_json_round_trips() {
        let (model, _) = fit_motion_model(&table(), &ModelSpec::default()).expect("fits");
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("m.json");
        write_model_json(&model, &path).expect("writes");
        assert_eq!(read_model_json(&path).expect("reads"), model);
    }

    #[test]
    fn bad_table_names_line_and_field() {
        let err =
            parse_feature_table("fabric,a\nF1,0.1\nF2,x\n".as_bytes(), "f.csv").expect_err("x");
        assert_eq!(
            err.to_string(),
            "f.csv:3: field `a`: `x` is not a finite number"
        );
    }
}
