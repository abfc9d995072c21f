//! `lacelab analyze`: Scheffé analysis of a responses CSV (a thin layer over lacelab-analysis).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use lacelab_analysis::{
    AnalysisOptions, BootstrapOptions, DEFAULT_IMPRESSION_PREDICTORS, DuplicatePolicy,
    FeatureTable, MOTION_FEATURES, Method, ModelChoice, OPTICAL_FEATURES, OpticMotionModel,
    ReadOptions, Scale, WordPairBootstrap, analyse, bootstrap_scale_values,
    choose_impression_models, read_feature_table, read_model_json, read_responses_csv,
    write_analysis_json, write_outputs,
};
use lacelab_session::Experiment;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Responses CSV (`participant,trial,first,second,word_pair,rating`, header required).
    pub responses: PathBuf,
    /// Scheffé method; default: from --experiment, else inferred from the design.
    #[arg(long, value_parser = parse_method)]
    pub method: Option<Method>,
    /// Experiment folder: supplies the method, the scale, the stimulus list and each stimulus's
    /// attributes — bend, shear and the optical summary of its fabric — on which the scale
    /// values are regressed (impression models chosen per word pair).
    #[arg(long)]
    pub experiment: Option<PathBuf>,
    /// Optic→motion model JSON (`lacelab model export`): gives stimuli whose bend or shear is
    /// `"model"` in the experiment their predicted value.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Rating scale half-width (2 for −2..+2); default: from --experiment, else inferred.
    #[arg(long)]
    pub scale: Option<i32>,
    /// Duplicate judgements: error (default), keep-last, keep-all.
    #[arg(long, default_value = "error", value_parser = parse_duplicates)]
    pub duplicates: DuplicatePolicy,
    /// CSV of stimulus attributes (`stimulus,<attr>,…`) to regress the scale values on.
    #[arg(long)]
    pub stimulus_attributes: Option<PathBuf>,
    /// Candidate attributes of the impression models (comma-separated; `all`: every attribute);
    /// default with --experiment: the paper's bend_gf_cm2_per_cm, shear_gf_per_cm_deg,
    /// specular_reflectance, diffuse_transmittance; with --stimulus-attributes: every column.
    /// Each word pair gets the subset with the best AICc.
    #[arg(long, value_delimiter = ',')]
    pub predictors: Vec<String>,
    /// Largest number of attributes in a chosen impression model (default: as many as the
    /// number of stimuli allows, n − 4).
    #[arg(long)]
    pub max_predictors: Option<usize>,
    /// Bootstrap resamples of participants for intervals of the scale values (0: none).
    #[arg(long, default_value_t = 0)]
    pub bootstrap: usize,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the analysis JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write report.md, analysis.json and plots (PNG + SVG) into this folder.
    #[arg(short = 'o', long = "out")]
    pub out: Option<PathBuf>,
}

fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
        .map_err(|e: lacelab_analysis::AnalysisError| e.to_string())
}

fn parse_duplicates(s: &str) -> Result<DuplicatePolicy, String> {
    match s {
        "error" => Ok(DuplicatePolicy::Error),
        "keep-last" => Ok(DuplicatePolicy::KeepLast),
        "keep-all" => Ok(DuplicatePolicy::KeepAll),
        _ => Err(format!("`{s}`: expected error, keep-last or keep-all")),
    }
}

/// What the experiment file contributes.
struct FromExperiment {
    method: Method,
    scale: Scale,
    stimuli: Vec<String>,
    attributes: StimulusAttributes,
}

/// Per-stimulus attributes computed from an experiment: a value is absent where it cannot be
/// computed, and a note says which and why.
pub(crate) struct StimulusAttributes {
    pub source: String,
    /// (stimulus id, attribute → value), in the experiment's stimulus order.
    pub rows: Vec<(String, BTreeMap<String, f64>)>,
    pub notes: Vec<String>,
}

/// Every attribute name an experiment supplies: motion, then optics.
pub(crate) fn experiment_attribute_names() -> Vec<String> {
    MOTION_FEATURES
        .iter()
        .chain(OPTICAL_FEATURES.iter())
        .map(|s| (*s).to_owned())
        .collect()
}

/// Bend and shear (KES, or from `model` where the experiment says `"model"`) and the optical
/// summary (`lacelab_btdf::optical_summary` of the fabric's BTDF and BRDF) of every stimulus.
pub(crate) fn stimulus_attributes(
    experiment: &Experiment,
    source: &str,
    model: Option<&OpticMotionModel>,
) -> StimulusAttributes {
    let mut rows = Vec::new();
    let mut notes = Vec::new();
    for (i, stimulus) in experiment.stimuli().iter().enumerate() {
        let mut values = BTreeMap::new();
        match experiment.fabric(&stimulus.fabric) {
            Some(fabric) => {
                let s =
                    lacelab_btdf::optical_summary(&fabric.optics.btdf, Some(&fabric.optics.brdf));
                let optics = [
                    s.specular_reflectance,
                    s.diffuse_reflectance,
                    s.directional_transmittance,
                    s.diffuse_transmittance,
                ];
                for (name, v) in OPTICAL_FEATURES.iter().zip(optics) {
                    if v.is_finite() {
                        values.insert((*name).to_owned(), v);
                    } else {
                        notes.push(format!(
                            "stimulus {}: fabric `{}` gives {name} = {v}: left out",
                            stimulus.id, stimulus.fabric
                        ));
                    }
                }
            }
            None => notes.push(format!(
                "stimulus {}: fabric `{}` has no optics here: its optical attributes are missing",
                stimulus.id, stimulus.fabric
            )),
        }
        let (bend, shear) = experiment.stimulus_kes(i);
        for (column, value) in MOTION_FEATURES.iter().zip([bend, shear]) {
            match value {
                Some(v) => {
                    values.insert((*column).to_owned(), v);
                }
                None => match model.map(|m| predict_motion(m, column, &values)) {
                    Some(Ok((v, warnings))) => {
                        for w in warnings {
                            notes.push(format!(
                                "stimulus {}: {column} from the optic→motion model: {w}",
                                stimulus.id
                            ));
                        }
                        values.insert((*column).to_owned(), v);
                    }
                    Some(Err(e)) => notes.push(format!(
                        "stimulus {}: {column} is \"model\" and the model cannot predict it ({e}): missing",
                        stimulus.id
                    )),
                    None => notes.push(format!(
                        "stimulus {}: {column} is \"model\" in the experiment and no --model was given: missing",
                        stimulus.id
                    )),
                },
            }
        }
        rows.push((stimulus.id.clone(), values));
    }
    StimulusAttributes {
        source: source.to_owned(),
        rows,
        notes,
    }
}

/// The model's prediction of the output fitted to table column `column`.
fn predict_motion(
    model: &OpticMotionModel,
    column: &str,
    features: &BTreeMap<String, f64>,
) -> anyhow::Result<(f64, Vec<String>)> {
    let output = model
        .outputs
        .iter()
        .find(|o| o.column == column)
        .with_context(|| format!("the model has no output for `{column}`"))?;
    Ok(output.predict(features)?)
}

impl StimulusAttributes {
    /// The table of the stimuli that have every one of `names`; a stimulus missing one is left
    /// out and named in the returned notes (never filled with a made-up value).
    pub(crate) fn table(&self, names: &[String]) -> (FeatureTable, Vec<String>) {
        let mut table = FeatureTable {
            source: self.source.clone(),
            ids: Vec::new(),
            names: names.to_vec(),
            columns: vec![Vec::new(); names.len()],
        };
        let mut notes = Vec::new();
        for (id, values) in &self.rows {
            let missing: Vec<&str> = names
                .iter()
                .filter(|n| !values.contains_key(*n))
                .map(String::as_str)
                .collect();
            if !missing.is_empty() {
                notes.push(format!(
                    "stimulus {id} is left out of the impression models: no {}",
                    missing.join(", ")
                ));
                continue;
            }
            table.ids.push(id.clone());
            for (k, n) in names.iter().enumerate() {
                table.columns[k].push(values[n]);
            }
        }
        (table, notes)
    }
}

fn load_experiment(dir: &Path, model: Option<&OpticMotionModel>) -> anyhow::Result<FromExperiment> {
    let experiment = Experiment::load_dir(dir)
        .with_context(|| format!("reading experiment {}", dir.display()))?;
    let method: Method = experiment.method().name().parse()?;
    let stimuli: Vec<String> = experiment.stimuli().iter().map(|s| s.id.clone()).collect();
    Ok(FromExperiment {
        method,
        scale: Scale {
            half_width: experiment.scale().max(),
        },
        attributes: stimulus_attributes(&experiment, &dir.display().to_string(), model),
        stimuli,
    })
}

/// The candidate predictors: `requested` (`all` = every available name), checked against
/// `available`; `default` when none are requested.
pub(crate) fn candidate_predictors(
    requested: &[String],
    available: &[String],
    default: &[String],
) -> anyhow::Result<Vec<String>> {
    let list = match requested {
        [] => default.to_vec(),
        [all] if all == "all" => available.to_vec(),
        list => list.to_vec(),
    };
    for name in &list {
        if !available.contains(name) {
            bail!(
                "unknown predictor `{name}` (available: {})",
                available.join(", ")
            );
        }
    }
    Ok(list)
}

/// Prints the model choice: aliasing and VIF once, then one line per word pair.
pub(crate) fn print_model_choice(choices: &[ModelChoice]) {
    let Some(first) = choices.first() else {
        return;
    };
    let a = &first.aliasing;
    println!(
        "impression models: AICc over all subsets of {} (up to {} of them, n = {}); leave-one-out beside it",
        a.identifiable.join(", "),
        first.max_predictors,
        first.n
    );
    for alias in &a.aliased {
        if alias.combination.is_empty() {
            println!("  aliased: {} is constant over the stimuli", alias.name);
        } else {
            println!(
                "  aliased: {} — cannot be told apart from {}",
                alias.relation(),
                alias
                    .combination
                    .iter()
                    .map(|t| t.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    let vif: Vec<String> = a
        .vif
        .iter()
        .map(|v| format!("{} {:.2}", v.name, v.vif))
        .collect();
    println!("  VIF: {}", vif.join(", "));
    let set = |p: &[String]| {
        if p.is_empty() {
            "(intercept only)".to_owned()
        } else {
            p.join(" + ")
        }
    };
    for c in choices {
        let terms: Vec<String> = c.chosen.coefficients[1..]
            .iter()
            .map(|k| {
                let also = c.aliasing.aliases_of(&k.name);
                let also = if also.is_empty() {
                    String::new()
                } else {
                    format!(" [≡ {}]", also.join(", "))
                };
                let beta = k
                    .standardized_beta
                    .map_or("null".to_owned(), |b| format!("{b:+.2}"));
                let p = k.p.map_or("null".to_owned(), |p| format!("{p:.3}"));
                format!("{} β {beta} p {p}{also}", k.name)
            })
            .collect();
        let r2 = c
            .chosen
            .r_squared
            .map_or("null".to_owned(), |v| format!("{v:.3}"));
        let weight = c.ranking[0]
            .akaike_weight
            .map_or("null".to_owned(), |v| format!("{v:.2}"));
        let runner = c.runner_up.as_ref().map_or("none".to_owned(), |r| {
            format!(
                "{} (ΔAICc {})",
                set(&r.predictors),
                r.delta_aicc
                    .map_or("null".to_owned(), |d| format!("{d:.2}"))
            )
        });
        let loo = c.loo_best.as_deref().map_or("undefined".to_owned(), set);
        println!(
            "{}: {}  R² {r2}, weight {weight}; runner-up {runner}; LOO best {loo}",
            c.response,
            if terms.is_empty() {
                "(intercept only)".to_owned()
            } else {
                terms.join(", ")
            }
        );
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let model = args.model.as_deref().map(read_model_json).transpose()?;
    let experiment = args
        .experiment
        .as_deref()
        .map(|dir| load_experiment(dir, model.as_ref()))
        .transpose()?;
    let scale = args
        .scale
        .map(|h| Scale { half_width: h })
        .or(experiment.as_ref().map(|e| e.scale));
    let read = ReadOptions {
        scale,
        duplicates: args.duplicates,
    };
    let responses = read_responses_csv(&args.responses, &read)?;
    let options = AnalysisOptions {
        method: args.method.or(experiment.as_ref().map(|e| e.method)),
        stimuli: experiment.as_ref().map(|e| e.stimuli.clone()),
        force_least_squares: false,
    };
    let mut analysis = analyse(&responses, &options)?;
    if args.bootstrap > 0 {
        let boot = BootstrapOptions {
            n_resamples: args.bootstrap,
            seed: args.seed,
            level: 0.95,
        };
        let fixed = AnalysisOptions {
            method: Some(analysis.method),
            ..options.clone()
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
    let attributes = match (&args.stimulus_attributes, &experiment) {
        (Some(path), _) => {
            let table = read_feature_table(path)?;
            let predictors = candidate_predictors(&args.predictors, &table.names, &table.names)?;
            Some((table, predictors))
        }
        (None, Some(e)) => {
            let available = experiment_attribute_names();
            let default: Vec<String> = DEFAULT_IMPRESSION_PREDICTORS
                .iter()
                .map(|s| (*s).to_owned())
                .collect();
            let predictors = candidate_predictors(&args.predictors, &available, &default)?;
            analysis.notes.extend(e.attributes.notes.iter().cloned());
            let (table, notes) = e.attributes.table(&predictors);
            analysis.notes.extend(notes);
            Some((table, predictors))
        }
        (None, None) => None,
    };
    if let Some((table, predictors)) = attributes {
        match choose_impression_models(&analysis, &table, &predictors, args.max_predictors) {
            Ok((_, choices)) => {
                analysis.regressions = choices.iter().map(|c| c.chosen.clone()).collect();
                analysis.model_choice = choices;
            }
            Err(e) => analysis.notes.push(format!("no impression models: {e}")),
        }
    }

    for note in &analysis.notes {
        println!("note: {note}");
    }
    println!("method: {} ({:?})", analysis.method, analysis.method_source);
    for w in &analysis.scales {
        let mut values: Vec<(&String, &Option<f64>)> = w.scale_values.iter().collect();
        values.sort_by(|a, b| {
            b.1.unwrap_or(f64::NEG_INFINITY)
                .total_cmp(&a.1.unwrap_or(f64::NEG_INFINITY))
        });
        let shown: Vec<String> = values
            .iter()
            .map(|(k, v)| v.map_or(format!("{k}=null"), |v| format!("{k}={v:+.3}")))
            .collect();
        let y = |v: Option<f64>| v.map_or("null".to_owned(), |v| format!("{v:.3}"));
        println!(
            "{}: {}  Y(0.05)={} Y(0.01)={} [{:?}]",
            w.word_pair,
            shown.join(" "),
            y(w.yardstick.at_05),
            y(w.yardstick.at_01),
            w.path
        );
        for note in &w.notes {
            println!("  note: {note}");
        }
        for p in w.participants.iter().filter(|p| p.flagged) {
            println!(
                "  flagged participant {}: r with group {}, {} of {} triads circular",
                p.participant,
                p.correlation_with_group
                    .map_or("null".to_owned(), |r| format!("{r:.2}")),
                p.circular_triads,
                p.max_circular_triads
            );
        }
    }
    print_model_choice(&analysis.model_choice);
    for c in &analysis.model_choice {
        // Aliasing notes are the same for every word pair and printed above.
        for note in c.notes.iter().filter(|n| {
            !c.aliasing
                .aliased
                .iter()
                .any(|a| n.starts_with(&format!("{} is ", a.name)))
        }) {
            println!("  note ({}): {note}", c.response);
        }
    }
    if let Some(path) = &args.json {
        write_analysis_json(&analysis, path)?;
        println!("wrote {}", path.display());
    }
    if let Some(dir) = &args.out {
        let files = write_outputs(&analysis, dir)?;
        println!("wrote {} files into {}", files.len(), dir.display());
    }
    Ok(())
}
