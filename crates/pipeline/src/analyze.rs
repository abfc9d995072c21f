//! The analysis stage: a responses CSV → the Scheffé analysis (with the experiment's method,
//! scale and stimuli where one is given), bootstrap intervals, the impression models chosen per
//! word pair on the stimuli's attributes, and the files that show it.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_analysis::{
    Analysis, AnalysisOptions, BootstrapOptions, DEFAULT_IMPRESSION_PREDICTORS, DuplicatePolicy,
    Method, OpticMotionModel, ReadOptions, Scale, WordPairBootstrap, analyse,
    bootstrap_scale_values, choose_impression_models, read_feature_table, read_model_json,
    read_responses_csv, write_analysis_json, write_outputs,
};
use lacelab_analysis::{
    ScaleValues, Scaling, ScalingOptions, choose_impression_models_from_values, compare_scalings,
    fit_scaling,
};
use lacelab_session::Experiment;

use crate::attributes::{
    StimulusAttributes, candidate_predictors, experiment_attribute_names, stimulus_attributes,
};

/// What to analyse and what to write.
#[derive(Debug, Clone)]
pub struct AnalyzeOptions {
    /// Responses CSV.
    pub responses: PathBuf,
    /// Scheffé method; `None`: the experiment's, else inferred from the design.
    pub method: Option<Method>,
    /// Experiment folder: method, scale, stimulus list and each stimulus's attributes.
    pub experiment: Option<PathBuf>,
    /// Optic→motion model JSON giving `"model"` bend or shear its predicted value.
    pub model: Option<PathBuf>,
    /// Rating scale half-width; `None`: the experiment's, else inferred.
    pub scale: Option<i32>,
    pub duplicates: DuplicatePolicy,
    /// CSV of stimulus attributes to regress the scale values on (before the experiment's).
    pub stimulus_attributes: Option<PathBuf>,
    /// Candidate attributes of the impression models (`all`: every one); empty: the default.
    pub predictors: Vec<String>,
    /// Largest number of attributes in a chosen impression model.
    pub max_predictors: Option<usize>,
    /// Bootstrap resamples of participants (0: none).
    pub bootstrap: usize,
    /// Seed of the bootstrap.
    pub seed: u64,
    /// Analysis JSON to write.
    pub json: Option<PathBuf>,
    /// Folder for report.md, analysis.json and plots.
    pub out: Option<PathBuf>,
    /// Ordinal scalings beside Scheffé's and the values the impression models regress on.
    pub scaling: ScalingRequest,
}

/// Which scalings to fit beside Scheffé's analysis, and how.
#[derive(Debug, Clone, Default)]
pub struct ScalingRequest {
    /// Scalings wanted (Scheffé's analysis is always made); with two or more, their rank
    /// agreement per word pair is reported too.
    pub scalings: Vec<Scaling>,
    /// Link, participant effect and quadrature of the ordinal models.
    pub options: ScalingOptions,
    /// The scaling whose values the impression models regress on (default Scheffé's).
    pub regress_on: Option<Scaling>,
}

/// The analysis and what was written.
#[derive(Debug)]
pub struct AnalyzeOutcome {
    pub analysis: Analysis,
    /// Number of files written into `out`, when it was given.
    pub n_output_files: Option<usize>,
}

/// What the experiment file contributes.
struct FromExperiment {
    method: Method,
    scale: Scale,
    /// The scale is a two-point forced choice (ratings ±1, no midpoint).
    forced_choice: bool,
    stimuli: Vec<String>,
    attributes: StimulusAttributes,
}

fn load_experiment(dir: &Path, model: Option<&OpticMotionModel>) -> anyhow::Result<FromExperiment> {
    let experiment = Experiment::load_dir(dir)
        .with_context(|| format!("reading experiment {}", dir.display()))?;
    let method: Method = experiment.method();
    let stimuli: Vec<String> = experiment.stimuli().iter().map(|s| s.id.clone()).collect();
    Ok(FromExperiment {
        method,
        scale: Scale {
            half_width: experiment.scale().max(),
        },
        forced_choice: experiment.scale().is_forced_choice(),
        attributes: stimulus_attributes(&experiment, &dir.display().to_string(), model),
        stimuli,
    })
}

/// Runs the analysis and writes the files asked for.
pub fn analyze(options: &AnalyzeOptions) -> anyhow::Result<AnalyzeOutcome> {
    let model = options.model.as_deref().map(read_model_json).transpose()?;
    let experiment = options
        .experiment
        .as_deref()
        .map(|dir| load_experiment(dir, model.as_ref()))
        .transpose()?;
    let scale = options
        .scale
        .map(|h| Scale { half_width: h })
        .or(experiment.as_ref().map(|e| e.scale));
    let read = ReadOptions {
        scale,
        duplicates: options.duplicates,
    };
    let responses = read_responses_csv(&options.responses, &read)?;
    let analysis_options = AnalysisOptions {
        method: options.method.or(experiment.as_ref().map(|e| e.method)),
        stimuli: experiment.as_ref().map(|e| e.stimuli.clone()),
        force_least_squares: false,
    };
    let mut analysis = analyse(&responses, &analysis_options)?;
    if options.bootstrap > 0 {
        let boot = BootstrapOptions {
            n_resamples: options.bootstrap,
            seed: options.seed,
            level: 0.95,
        };
        let fixed = AnalysisOptions {
            method: Some(analysis.method),
            ..analysis_options.clone()
        };
        analysis.bootstrap = bootstrap_scale_values(&responses, &fixed, &boot)?
            .into_iter()
            .map(|(word_pair, intervals)| WordPairBootstrap {
                word_pair,
                level: boot.level,
                n_resamples: boot.n_resamples,
                seed: boot.seed,
                intervals,
            })
            .collect();
    }
    let mut request = options.scaling.clone();
    if let Some(e) = experiment.as_ref().filter(|e| e.forced_choice) {
        let preference = request
            .scalings
            .iter()
            .copied()
            .find(|s| matches!(s, Scaling::Thurstone | Scaling::BradleyTerry));
        let Some(preference) = preference.filter(|_| {
            !request.scalings.contains(&Scaling::Scheffe)
                && request.regress_on != Some(Scaling::Scheffe)
        }) else {
            anyhow::bail!(
                "the experiment is a two-point forced choice (ratings −1 or 1, no midpoint): \
                 Scheffé's analysis needs the \"no difference\" point; analyse it with \
                 --scaling thurstone or --scaling bradley-terry"
            );
        };
        if request.regress_on.is_none() {
            request.regress_on = Some(preference);
        }
        debug_assert_eq!(e.scale.half_width, 1);
        analysis.notes.push(
            "a two-point forced choice: the values under `scales` are Scheffé's estimates from \
             the ±1 ratings, used only to order the stimuli; the scale values are the preference \
             models' under `scalings`"
                .to_owned(),
        );
    }
    let request = &request;
    let mut wanted: Vec<Scaling> = request.scalings.clone();
    if let Some(s) = request.regress_on
        && !wanted.contains(&s)
    {
        wanted.push(s);
    }
    let order: Vec<String> = analysis
        .scales
        .first()
        .map(|w| w.stimuli.clone())
        .unwrap_or_default();
    for scaling in wanted.iter().filter(|s| **s != Scaling::Scheffe) {
        let (fits, left_out) = fit_scaling(&responses, &order, *scaling, &request.options)?;
        analysis.scalings.extend(fits);
        analysis.notes.extend(left_out);
    }
    if request.scalings.len() > 1 {
        analysis.scaling_comparisons = compare_scalings(&analysis.scales, &analysis.scalings);
    }
    let attributes = match (&options.stimulus_attributes, &experiment) {
        (Some(path), _) => {
            let table = read_feature_table(path)?;
            let predictors = candidate_predictors(&options.predictors, &table.names, &table.names)?;
            Some((table, predictors))
        }
        (None, Some(e)) => {
            let available = experiment_attribute_names();
            let default: Vec<String> = DEFAULT_IMPRESSION_PREDICTORS
                .iter()
                .map(|s| (*s).to_owned())
                .collect();
            let predictors = candidate_predictors(&options.predictors, &available, &default)?;
            analysis.notes.extend(e.attributes.notes.iter().cloned());
            let (table, notes) = e.attributes.table(&predictors);
            analysis.notes.extend(notes);
            Some((table, predictors))
        }
        (None, None) => None,
    };
    if let Some((table, predictors)) = attributes {
        let chosen = match request.regress_on {
            None | Some(Scaling::Scheffe) => {
                choose_impression_models(&analysis, &table, &predictors, options.max_predictors)
            }
            Some(scaling) => {
                let values: ScaleValues = analysis
                    .scalings
                    .iter()
                    .filter(|f| f.scaling == scaling)
                    .map(|f| (f.word_pair.clone(), f.scale_values.clone()))
                    .collect();
                analysis.notes.push(format!(
                    "impression models regress the {scaling} scale values"
                ));
                choose_impression_models_from_values(
                    &values,
                    &table,
                    &predictors,
                    options.max_predictors,
                )
            }
        };
        match chosen {
            Ok((_, choices)) => {
                analysis.regressions = choices.iter().map(|c| c.chosen.clone()).collect();
                analysis.model_choice = choices;
            }
            Err(e) => analysis.notes.push(format!("no impression models: {e}")),
        }
    }
    if let Some(path) = &options.json {
        write_analysis_json(&analysis, path)?;
    }
    let n_output_files = match &options.out {
        Some(dir) => Some(write_outputs(&analysis, dir)?.len()),
        None => None,
    };
    Ok(AnalyzeOutcome {
        analysis,
        n_output_files,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observers::{SimulateOptions, simulate};

    #[test]
    fn simulated_ratings_of_the_bundled_experiment_give_impression_models() {
        let dir = tempfile::tempdir().expect("test");
        let experiment_dir = dir.path().join("experiment");
        crate::demo::write_bundled_experiment(&experiment_dir).expect("test");
        let experiment = Experiment::load_dir(&experiment_dir).expect("test");
        let responses = dir.path().join("responses.csv");
        simulate(
            &experiment,
            &SimulateOptions {
                n_observers: 4,
                seed: 1,
                output: responses.clone(),
                truth: None,
                specular_reading: lacelab_session::SpecularReading::Text,
                scale_use: lacelab_session::ScaleUse::Even,
            },
        )
        .expect("test");
        let json = dir.path().join("analysis.json");
        let outcome = analyze(&AnalyzeOptions {
            responses,
            method: None,
            experiment: Some(experiment_dir),
            model: None,
            scale: None,
            duplicates: DuplicatePolicy::Error,
            stimulus_attributes: None,
            predictors: Vec::new(),
            max_predictors: None,
            bootstrap: 0,
            seed: 1,
            json: Some(json.clone()),
            out: None,
            scaling: ScalingRequest::default(),
        })
        .expect("test");
        assert_eq!(outcome.analysis.scales.len(), experiment.word_pairs().len());
        assert_eq!(
            outcome.analysis.model_choice.len(),
            experiment.word_pairs().len()
        );
        assert!(outcome.n_output_files.is_none());
        assert!(json.exists());
    }
}
