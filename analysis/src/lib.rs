//! lacelab-analysis: from paired-comparison ratings to publishable results.
//!
//! [`Responses`] (read from the responses CSV by [`read_responses_csv`]) go into [`analyse`],
//! which returns an [`Analysis`]: one [`WordPairAnalysis`] per word pair with Scheffé scale
//! values, the ANOVA table and yardsticks from the [`studentized_range`]. The analysis
//! serialises to the JSON interface of docs/formats.md.
//!
//! Beside Scheffé's values, [`fit_scaling`] fits the ordinal models per word pair — the
//! cumulative link model of the ratings ([`Scaling::Ordinal`], [`Link`] probit or logit,
//! optionally with a random participant location effect, [`Participants`], by Laplace or
//! adaptive Gauss–Hermite, [`Quadrature`]) and Thurstone Case V / Bradley–Terry of the
//! preferences — and [`compare_scalings`] gives their rank agreement (Kendall τ_b) and the pairs
//! they order oppositely beyond their uncertainty.
//!
//! Sign convention (docs/formats.md): a rating r > 0 of the ordered pair (first, second) means the
//! first-presented stimulus shows more of the word pair's positive pole; so a stimulus that wins
//! its comparisons gets a positive scale value.
//!
//! The crate is pure: no printing, no terminal, no clock; file IO only in the explicit
//! `read_*`/`write_*` functions.

mod analysis;
mod consistency;
mod error;
mod extras;
mod model;
mod ordinal;
mod ordinal_mixed;
mod output;
mod power;
mod regression;
mod responses;
mod scaling;
mod scheffe;
mod selection;
mod sequential;
mod simulate;
pub mod studentized_range;

pub use analysis::{
    Analysis, AnalysisOptions, MethodSource, ScaleInterval, WordPairBootstrap, analyse,
};
pub use consistency::ParticipantConsistency;
pub use error::AnalysisError;
pub use extras::{BootstrapOptions, bootstrap_scale_values, power_by_simulation};
pub use model::{
    BUNDLED_ANCHORS, CatalogAnchor, DEFAULT_IMPRESSION_PREDICTORS, FeatureTable, FittedOutput,
    ImpressionModel, InputRange, MOTION_FEATURES, ModelSpec, OPTICAL_FEATURES, OpticMotionModel,
    PredictedImpression, PredictedValue, Prediction, ScaleValues, SelectionSummary,
    choose_impression_models, choose_impression_models_from_values, fit_impression_models,
    fit_impression_models_from_values, fit_motion_model, parse_feature_table, read_feature_table,
    read_model_json, read_scale_values_json, synthetic_fabric_catalog_csv, write_model_json,
};
pub use ordinal::Link;
pub use ordinal_mixed::{Quadrature, gauss_hermite};
pub use output::{
    plot_file_stem, report_markdown, write_analysis_json, write_outputs, write_plots,
    write_regression_plot, write_report_markdown,
};
pub use power::{FactorPower, PowerOptions, PowerStudy, factor_power};
pub use regression::{Coefficient, INTERCEPT, Regression, fit_linear};
pub use responses::{
    DuplicatePolicy, Judgement, ReadOptions, Responses, Scale, parse_responses_csv,
    read_responses_csv,
};
pub use scaling::{
    Estimate, ParticipantEffect, Participants, Scaling, ScalingComparison, ScalingFit,
    ScalingOptions, StimulusScale, Threshold, Thresholds, UNANIMOUS_PRIOR_SD, compare_scalings,
    fit_scaling, kendall_tau_b,
};
pub use scheffe::{
    AnovaRow, Difference, Method, PerLevel, SolvePath, WordPairAnalysis, infer_method,
};
pub use selection::{
    ALIAS_TOLERANCE, Alias, AliasReport, AliasTerm, CandidateModel, ModelChoice, PredictorVif,
    alias_report, select_model,
};
pub use simulate::{SimulationSpec, simulate};
