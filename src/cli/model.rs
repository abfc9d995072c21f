//! `lacelab model export|predict`: the optic→motion model (a thin layer over lacelab-analysis;
//! optical features of a fabric come from `lacelab_btdf::optical_summary`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use lacelab_analysis::{
    AnalysisOptions, ModelSpec, OPTICAL_FEATURES, ReadOptions, analyse,
    fit_impression_models_from_values, fit_motion_model, read_feature_table, read_model_json,
    read_scale_values_json, write_model_json, write_regression_plot,
};
use lacelab_btdf::{BrdfParams, WovenBtdfParams, optical_summary};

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
    /// Experiment folder (stimulus bend/shear for the impression models).
    #[arg(long)]
    pub experiment: Option<PathBuf>,
    /// CSV of stimulus attributes (`stimulus,<attr>,…`) for the impression models.
    #[arg(long)]
    pub stimulus_attributes: Option<PathBuf>,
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
        let attributes = match (&args.stimulus_attributes, &args.experiment) {
            (Some(path), _) => read_feature_table(path)?,
            (None, Some(dir)) => stimulus_kes_table(dir)?,
            (None, None) => bail!("--impressions needs --experiment or --stimulus-attributes"),
        };
        let (impressions, fits) =
            fit_impression_models_from_values(&values, &attributes, &attributes.names)?;
        model.impressions = impressions;
        regressions.extend(fits);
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

fn stimulus_kes_table(dir: &Path) -> anyhow::Result<lacelab_analysis::FeatureTable> {
    let experiment = lacelab_session::Experiment::load_dir(dir)
        .with_context(|| format!("reading experiment {}", dir.display()))?;
    let ids: Vec<String> = experiment.stimuli().iter().map(|s| s.id.clone()).collect();
    let (mut bend, mut shear) = (Vec::new(), Vec::new());
    for (i, id) in ids.iter().enumerate() {
        match experiment.stimulus_kes(i) {
            (Some(b), Some(g)) => {
                bend.push(b);
                shear.push(g);
            }
            _ => bail!("stimulus `{id}` takes its bend/shear from the model itself"),
        }
    }
    Ok(lacelab_analysis::FeatureTable {
        source: dir.display().to_string(),
        ids,
        names: vec!["bend_gf_cm2_per_cm".into(), "shear_gf_per_cm_deg".into()],
        columns: vec![bend, shear],
    })
}

/// Named optical features of a fabric file.
fn fabric_features(path: &Path) -> anyhow::Result<BTreeMap<String, f64>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let from_params = |btdf: WovenBtdfParams, brdf: Option<BrdfParams>| {
        let s = optical_summary(&btdf, brdf.as_ref());
        let values = [
            s.specular_reflectance,
            s.diffuse_reflectance,
            s.directional_transmittance,
            s.diffuse_transmittance,
        ];
        OPTICAL_FEATURES
            .iter()
            .map(|n| (*n).to_owned())
            .zip(values)
            .collect::<BTreeMap<_, _>>()
    };
    if path.extension().is_some_and(|e| e == "toml") {
        let value: toml::Value =
            toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let optics = value
            .get("optics")
            .with_context(|| format!("{}: no [optics]", path.display()))?;
        let btdf: WovenBtdfParams = optics
            .get("btdf")
            .with_context(|| format!("{}: no [optics.btdf]", path.display()))?
            .clone()
            .try_into()
            .with_context(|| format!("{}: [optics.btdf]", path.display()))?;
        let brdf: Option<BrdfParams> = optics
            .get("brdf")
            .map(|b| b.clone().try_into())
            .transpose()
            .with_context(|| format!("{}: [optics.brdf]", path.display()))?;
        return Ok(from_params(btdf, brdf));
    }
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if let Some(btdf) = value.get("btdf") {
        let btdf: WovenBtdfParams = serde_json::from_value(btdf.clone())
            .with_context(|| format!("{}: \"btdf\"", path.display()))?;
        let brdf: Option<BrdfParams> = value
            .get("brdf")
            .filter(|b| !b.is_null())
            .map(|b| serde_json::from_value(b.clone()))
            .transpose()
            .with_context(|| format!("{}: \"brdf\"", path.display()))?;
        return Ok(from_params(btdf, brdf));
    }
    let object = value
        .as_object()
        .with_context(|| format!("{}: expected a JSON object", path.display()))?;
    object
        .iter()
        .filter_map(|(k, v)| v.as_f64().map(|v| Ok((k.clone(), v))))
        .collect::<anyhow::Result<_>>()
}

fn predict(args: PredictArgs) -> anyhow::Result<()> {
    let model = read_model_json(&args.model)?;
    let features = fabric_features(&args.optics)?;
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
    Ok(())
}
