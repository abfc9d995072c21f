//! Simulated observers: the responses CSV a real session writes (same schedules) and the truth
//! they were drawn from as JSON beside it; and the power of each factor of the impression
//! regression by simulating whole experiments of them.

use std::path::PathBuf;

use anyhow::Context as _;
use lacelab_analysis::{
    AnalysisOptions, PowerOptions, PowerStudy, ReadOptions, Scale, factor_power,
    parse_responses_csv,
};
use lacelab_session::{
    Experiment, FEATURES, ObserverConfig, ScaleUse, SpecularReading, simulate_observers,
    write_responses_csv,
};

use crate::attributes::{candidate_predictors, experiment_attribute_names, stimulus_attributes};
use crate::write_atomic;

/// How many observers to simulate and where to write what they did.
#[derive(Debug, Clone)]
pub struct SimulateOptions {
    /// Number of observers (P001, P002, …).
    pub n_observers: usize,
    /// Seed of the observers' draws (the schedules use the experiment's own seed).
    pub seed: u64,
    /// Responses CSV to write.
    pub output: PathBuf,
    /// Truth JSON to write; `None`: beside the CSV, `<stem>.truth.json`.
    pub truth: Option<PathBuf>,
    /// Which reading of the paper sets the sign of specular reflectance in the impressions.
    pub specular_reading: SpecularReading,
    /// How the observers use the rating scale (where their thresholds lie).
    pub scale_use: ScaleUse,
}

/// What a simulation wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateOutcome {
    pub n_judgements: usize,
    pub truth_path: PathBuf,
    /// Why the design is not balanced, when it is not.
    pub unbalanced_note: Option<String>,
}

/// Simulates the observers on `experiment` and writes both files, each through a temporary
/// file (the CSV's folder is created when missing).
pub fn simulate(
    experiment: &Experiment,
    options: &SimulateOptions,
) -> anyhow::Result<SimulateOutcome> {
    let mut config = ObserverConfig::new(options.n_observers, options.seed);
    config.specular_reading = options.specular_reading;
    config.scale_use = options.scale_use;
    let sim = simulate_observers(experiment, &config)?;
    let truth_path = options
        .truth
        .clone()
        .unwrap_or_else(|| options.output.with_extension("truth.json"));
    if let Some(dir) = options
        .output
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut csv = Vec::new();
    write_responses_csv(&sim.rows, &mut csv)
        .with_context(|| format!("writing {}", options.output.display()))?;
    write_atomic(&options.output, &csv)?;
    let mut json = serde_json::to_string_pretty(&sim.truth)?;
    json.push('\n');
    write_atomic(&truth_path, json.as_bytes())?;
    Ok(SimulateOutcome {
        n_judgements: sim.rows.len(),
        truth_path,
        unbalanced_note: (!sim.truth.design_balanced).then(|| sim.truth.design_note.clone()),
    })
}

/// The analysis name of an observer feature: the observers respond to ln B and ln G, which in
/// both bundled designs (two levels each) are affine in the B and G the analysis uses.
pub fn analysis_name(feature: &str) -> &str {
    match feature {
        "log_bend" => "bend_gf_cm2_per_cm",
        "log_shear" => "shear_gf_per_cm_deg",
        other => other,
    }
}

/// A power study's settings.
#[derive(Debug, Clone)]
pub struct PowerStudyOptions {
    /// Numbers of observers to try, ascending.
    pub observers: Vec<usize>,
    /// Simulated experiments per number of observers.
    pub n_replications: usize,
    /// Seed of replication 0 (replication r uses seed + r for every number of observers, so
    /// the curves share their random numbers).
    pub seed: u64,
    pub specular_reading: SpecularReading,
    /// Candidate predictors; empty: the features the observers respond to.
    pub predictors: Vec<String>,
    /// Significance level of each test.
    pub alpha: f64,
    /// Power wanted.
    pub target: f64,
    /// Study JSON to write.
    pub json: Option<PathBuf>,
}

/// The simulation has started the experiments of a number of observers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PowerProgress {
    pub n_observers: usize,
    pub n_replications: usize,
}

/// The simulated observers' true coefficient of a factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthBeta {
    pub beta: f64,
    /// The β of a group: the predictor's own plus ± that of each feature aliased with it.
    pub group: bool,
}

/// A power study and the truth it is compared with.
#[derive(Debug, Clone)]
pub struct PowerOutcome {
    /// Stimuli or attributes left out of the regression.
    pub notes: Vec<String>,
    pub study: PowerStudy,
    /// Per factor of `study.factors`, the truth's β (`None` where the truth has none).
    pub truth_betas: Vec<Option<TruthBeta>>,
}

/// Power by simulation of each factor's t-test in the impression regression on `experiment`
/// (named `source` in notes); `on_progress` hears of each number of observers as it starts.
pub fn power(
    experiment: &Experiment,
    source: &str,
    options: &PowerStudyOptions,
    on_progress: &mut dyn FnMut(PowerProgress),
) -> anyhow::Result<PowerOutcome> {
    let attributes = stimulus_attributes(experiment, source, None);
    let default: Vec<String> = FEATURES
        .iter()
        .map(|f| analysis_name(f).to_owned())
        .collect();
    let candidates =
        candidate_predictors(&options.predictors, &experiment_attribute_names(), &default)?;
    let (table, table_notes) = attributes.table(&candidates);
    let mut notes = attributes.notes.clone();
    notes.extend(table_notes);
    let mut config = ObserverConfig::new(1, options.seed);
    config.specular_reading = options.specular_reading;
    let truth = simulate_observers(experiment, &config)?.truth;
    let read = ReadOptions {
        scale: Some(Scale {
            half_width: experiment.scale().max(),
        }),
        ..ReadOptions::default()
    };
    let analysis_options = AnalysisOptions {
        method: Some(experiment.method()),
        stimuli: Some(experiment.stimuli().iter().map(|s| s.id.clone()).collect()),
        force_least_squares: false,
    };
    let settings = PowerOptions {
        participants: options.observers.clone(),
        n_replications: options.n_replications,
        alpha: options.alpha,
        target: options.target,
    };
    let mut last = 0;
    let study = factor_power(&table, &candidates, &settings, &analysis_options, |n, r| {
        if n != last {
            on_progress(PowerProgress {
                n_observers: n,
                n_replications: options.n_replications,
            });
            last = n;
        }
        let mut c = config;
        c.n_observers = n;
        c.seed = options.seed.wrapping_add(r as u64);
        let sim = simulate_observers(experiment, &c).map_err(|e| {
            lacelab_analysis::AnalysisError::Invalid {
                name: "simulated observers".into(),
                message: e.to_string(),
            }
        })?;
        let mut csv = Vec::new();
        write_responses_csv(&sim.rows, &mut csv).map_err(|e| {
            lacelab_analysis::AnalysisError::Invalid {
                name: "simulated observers".into(),
                message: e.to_string(),
            }
        })?;
        parse_responses_csv(csv.as_slice(), "simulated observers", &read)
    })?;
    let truth_betas = study
        .factors
        .iter()
        .map(|f| {
            let coefficient = |name: &str| {
                let k = truth
                    .features
                    .iter()
                    .position(|f| analysis_name(f) == name)?;
                let w = truth.word_pairs.iter().find(|w| w.id == f.word_pair)?;
                Some(w.coefficients[k])
            };
            // A predictor that stands for features aliased with it: the truth's β of the group.
            // A feature affine in this one alone has z = ±z of this one (the observers
            // standardise each feature), so its β adds with the sign of the relation.
            let mut beta = coefficient(&f.predictor);
            let mut group = false;
            for a in study.aliasing.aliased.iter() {
                if let [term] = a.combination.as_slice()
                    && term.name == f.predictor
                    && let (Some(b), Some(own)) = (coefficient(&a.name), beta.as_mut())
                {
                    *own += b * term.coefficient.signum();
                    group = true;
                }
            }
            beta.map(|beta| TruthBeta { beta, group })
        })
        .collect();
    if let Some(path) = &options.json {
        let mut json = serde_json::to_string_pretty(&study)?;
        json.push('\n');
        write_atomic(path, json.as_bytes())?;
    }
    Ok(PowerOutcome {
        notes,
        study,
        truth_betas,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulated_responses_and_truth_are_written_beside_each_other() {
        let dir = tempfile::tempdir().expect("test");
        let output = dir.path().join("ratings").join("responses.csv");
        let experiment = lacelab_session::bundled::lace_curtain();
        let outcome = simulate(
            &experiment,
            &SimulateOptions {
                n_observers: 2,
                seed: 1,
                output: output.clone(),
                truth: None,
                specular_reading: SpecularReading::Text,
                scale_use: ScaleUse::Even,
            },
        )
        .expect("test");
        assert_eq!(outcome.truth_path, output.with_extension("truth.json"));
        assert!(outcome.truth_path.exists());
        let text = std::fs::read_to_string(&output).expect("test");
        assert_eq!(text.lines().count(), outcome.n_judgements + 1);
    }

    #[test]
    fn a_power_study_reports_each_number_of_observers_and_a_truth_per_factor() {
        let experiment = lacelab_session::bundled::lace_curtain();
        let mut started = Vec::new();
        let outcome = power(
            &experiment,
            "bundled",
            &PowerStudyOptions {
                observers: vec![2, 4],
                n_replications: 2,
                seed: 1,
                specular_reading: SpecularReading::Text,
                predictors: Vec::new(),
                alpha: 0.05,
                target: 0.8,
                json: None,
            },
            &mut |p| started.push(p.n_observers),
        )
        .expect("test");
        assert_eq!(started, [2, 4]);
        assert!(!outcome.study.factors.is_empty());
        assert_eq!(outcome.truth_betas.len(), outcome.study.factors.len());
        assert!(outcome.truth_betas.iter().all(Option::is_some));
    }
}
