//! `lacelab model export|predict`: the optic→motion model (a thin layer over lacelab-analysis;
//! optical features of a fabric come from `lacelab_btdf::optical_summary`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use lacelab_analysis::{
    AnalysisOptions, DEFAULT_IMPRESSION_PREDICTORS, ModelSpec, ReadOptions, analyse,
    choose_impression_models_from_values, fit_motion_model, read_feature_table, read_model_json,
    read_scale_values_json, write_model_json, write_regression_plot,
};

use super::analyze::{
    candidate_predictors, experiment_attribute_names, print_model_choice, stimulus_attributes,
};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Fit bend/shear on optical features from a fabric table and write the model JSON.
    Export(ExportArgs),
    /// Predict bend/shear of a fabric from its optics.
    Predict(PredictArgs),
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Fabric table CSV (`fabric,<optical features>,…,bend_gf_cm2_per_cm,shear_gf_per_cm_deg`).
    #[arg(long)]
    pub fabrics: PathBuf,
    /// Optical features to fit on (comma-separated); default: specular_reflectance,
    /// diffuse_transmittance (the paper's finding).
    #[arg(long, value_delimiter = ',')]
    pub inputs: Vec<String>,
    /// Analysis JSON (from `lacelab analyze --json`) or responses CSV whose scale values become
    /// impression models (needs --experiment or --stimulus-attributes for the attributes).
    #[arg(long)]
    pub impressions: Option<PathBuf>,
    /// Experiment folder: each stimulus's bend, shear and optical summary for the impression
    /// models (a `"model"` bend or shear is predicted by the motion model fitted here).
    #[arg(long)]
    pub experiment: Option<PathBuf>,
    /// CSV of stimulus attributes (`stimulus,<attr>,…`) for the impression models.
    #[arg(long)]
    pub stimulus_attributes: Option<PathBuf>,
    /// Candidate attributes of the impression models (comma-separated; `all`: every one);
    /// default as `lacelab analyze`: the paper's four with --experiment, every column with
    /// --stimulus-attributes. Each word pair keeps the subset with the best AICc.
    #[arg(long, value_delimiter = ',')]
    pub predictors: Vec<String>,
    /// Largest number of attributes in an impression model (default: n − 4).
    #[arg(long)]
    pub max_predictors: Option<usize>,
    /// Output model JSON.
    #[arg(short = 'o', long = "out")]
    pub out: PathBuf,
    /// Also write observed-vs-predicted plots (PNG + SVG) of each fit into this folder.
    #[arg(long)]
    pub plots: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// Model JSON written by `lacelab model export`.
    pub model: PathBuf,
    /// The fabric: a JSON written by `lacelab fit` (top-level "btdf", optional "brdf"), a
    /// fabric TOML (`[optics.btdf]`, `[optics.brdf]`), or a JSON object of named features.
    #[arg(long)]
    pub optics: PathBuf,
    /// Also write the prediction (outputs, impressions, warnings) as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Export(a) => export(a),
        Command::Predict(a) => predict(a),
    }
}

fn export(args: ExportArgs) -> anyhow::Result<()> {
    let table = read_feature_table(&args.fabrics)?;
    let mut spec = ModelSpec::default();
    if !args.inputs.is_empty() {
        spec.inputs = args.inputs.clone();
    }
    let (mut model, mut regressions) = fit_motion_model(&table, &spec)?;
    if let Some(source) = &args.impressions {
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
        let (attributes, candidates, notes) = match (&args.stimulus_attributes, &args.experiment) {
            (Some(path), _) => {
                let table = read_feature_table(path)?;
                let candidates =
                    candidate_predictors(&args.predictors, &table.names, &table.names)?;
                (table, candidates, Vec::new())
            }
            (None, Some(dir)) => {
                let experiment = lacelab_session::Experiment::load_dir(dir)
                    .with_context(|| format!("reading experiment {}", dir.display()))?;
                let default: Vec<String> = DEFAULT_IMPRESSION_PREDICTORS
                    .iter()
                    .map(|s| (*s).to_owned())
                    .collect();
                let candidates = candidate_predictors(
                    &args.predictors,
                    &experiment_attribute_names(),
                    &default,
                )?;
                let attributes =
                    stimulus_attributes(&experiment, &dir.display().to_string(), Some(&model));
                let (table, mut notes) = attributes.table(&candidates);
                notes.splice(0..0, attributes.notes);
                (table, candidates, notes)
            }
            (None, None) => bail!("--impressions needs --experiment or --stimulus-attributes"),
        };
        for note in &notes {
            println!("note: {note}");
        }
        let (impressions, choices) = choose_impression_models_from_values(
            &values,
            &attributes,
            &candidates,
            args.max_predictors,
        )?;
        print_model_choice(&choices);
        model.impressions = impressions;
        regressions.extend(choices.into_iter().map(|c| c.chosen));
    }
    write_model_json(&model, &args.out)?;
    for o in &model.outputs {
        let r2 = o.r_squared.map_or("null".to_owned(), |v| format!("{v:.3}"));
        let sd = o
            .residual_sd
            .map_or("null".to_owned(), |v| format!("{v:.4}"));
        let terms: Vec<String> = o
            .coefficients
            .iter()
            .map(|(k, v)| format!("{v:+.4}·{k}"))
            .collect();
        println!(
            "{} [{}] = {:.4} {}  (R² {r2}, residual SD {sd}, n {})",
            o.name,
            o.unit,
            o.intercept,
            terms.join(" "),
            o.n
        );
    }
    println!("wrote {}", args.out.display());
    if let Some(dir) = &args.plots {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for r in &regressions {
            write_regression_plot(r, dir)?;
        }
        println!(
            "wrote {} plots into {}",
            2 * regressions.len(),
            dir.display()
        );
    }
    Ok(())
}

fn predict(args: PredictArgs) -> anyhow::Result<()> {
    let model = read_model_json(&args.model)?;
    let features = lacelab_pipeline::features::fabric_features(&args.optics)?;
    let listed: Vec<String> = features
        .iter()
        .map(|(k, v)| format!("{k}={v:.5}"))
        .collect();
    println!("features: {}", listed.join(" "));
    let prediction = model.predict(&features)?;
    for w in &prediction.warnings {
        eprintln!("warning: {w}");
    }
    for o in &prediction.outputs {
        let band = o
            .residual_sd
            .map_or(String::new(), |sd| format!(" ± {sd:.4} (residual SD)"));
        println!("{} = {:.5} {}{band}", o.name, o.value, o.unit);
    }
    for m in &prediction.impressions {
        let band = m
            .residual_sd
            .map_or(String::new(), |sd| format!(" ± {sd:.3} (residual SD)"));
        let from = if m.from_motion_model.is_empty() {
            String::new()
        } else {
            format!(" ({} predicted above)", m.from_motion_model.join(", "))
        };
        println!("impression {} = {:+.3}{band}{from}", m.word_pair, m.value);
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "model": args.model.display().to_string(),
            "optics": args.optics.display().to_string(),
            "features": features,
            "outputs": prediction.outputs,
            "impressions": prediction.impressions,
            "warnings": prediction.warnings,
        }))?;
        lacelab_pipeline::write_atomic(path, text.as_bytes())?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
