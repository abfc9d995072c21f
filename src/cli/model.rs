//! `lacelab model export|predict`: the optic→motion model (lacelab-pipeline's `model`; optical
//! features of a fabric come from `lacelab_btdf::optical_summary`).

use std::path::PathBuf;

use anyhow::bail;
use lacelab_pipeline::model;

use super::analyze::print_model_choice;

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
        Command::Export(a) => {
            let options = export_options(a)?;
            let outcome = model::export(&options)?;
            print_export(&options, &outcome);
            Ok(())
        }
        Command::Predict(a) => {
            let options = model::PredictOptions {
                model: a.model,
                optics: a.optics,
                json: a.json,
            };
            let outcome = model::predict(&options)?;
            print_prediction(&options, &outcome);
            Ok(())
        }
    }
}

fn export_options(args: ExportArgs) -> anyhow::Result<model::ExportOptions> {
    let impressions = match args.impressions {
        None => None,
        Some(source) => {
            let attributes = match (args.stimulus_attributes, args.experiment) {
                (Some(path), _) => model::ImpressionAttributes::Table(path),
                (None, Some(dir)) => model::ImpressionAttributes::Experiment(dir),
                (None, None) => {
                    bail!("--impressions needs --experiment or --stimulus-attributes")
                }
            };
            Some(model::ImpressionOptions {
                source,
                attributes,
                predictors: args.predictors,
                max_predictors: args.max_predictors,
            })
        }
    };
    Ok(model::ExportOptions {
        fabrics: args.fabrics,
        inputs: args.inputs,
        impressions,
        out: args.out,
        plots: args.plots,
    })
}

/// What `lacelab model export` prints (the demo prints it too).
pub fn print_export(options: &model::ExportOptions, outcome: &model::ExportOutcome) {
    for note in &outcome.notes {
        println!("note: {note}");
    }
    print_model_choice(&outcome.choices);
    for o in &outcome.model.outputs {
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
    println!("wrote {}", options.out.display());
    if let (Some(dir), Some(n)) = (&options.plots, outcome.n_plots) {
        println!("wrote {n} plots into {}", dir.display());
    }
}

/// What `lacelab model predict` prints (the demo prints it too).
pub fn print_prediction(options: &model::PredictOptions, outcome: &model::PredictOutcome) {
    let listed: Vec<String> = outcome
        .features
        .iter()
        .map(|(k, v)| format!("{k}={v:.5}"))
        .collect();
    println!("features: {}", listed.join(" "));
    let prediction = &outcome.prediction;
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
    if let Some(path) = &options.json {
        println!("wrote {}", path.display());
    }
}
