//! `lacelab analyze`: Scheffé analysis of a responses CSV (a thin layer over lacelab-analysis).

use std::path::PathBuf;

use anyhow::Context;
use lacelab_analysis::{
    AnalysisOptions, BootstrapOptions, DuplicatePolicy, FeatureTable, Method, ReadOptions, Scale,
    WordPairBootstrap, analyse, bootstrap_scale_values, fit_impression_models, read_feature_table,
    read_responses_csv, write_analysis_json, write_outputs,
};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Responses CSV (`participant,trial,first,second,word_pair,rating`, header required).
    pub responses: PathBuf,
    /// Scheffé method; default: from --experiment, else inferred from the design.
    #[arg(long, value_parser = parse_method)]
    pub method: Option<Method>,
    /// Experiment folder: supplies the method, the scale, the stimulus list and each stimulus's
    /// bend/shear (then regressed on as impression models).
    #[arg(long)]
    pub experiment: Option<PathBuf>,
    /// Rating scale half-width (2 for −2..+2); default: from --experiment, else inferred.
    #[arg(long)]
    pub scale: Option<i32>,
    /// Duplicate judgements: error (default), keep-last, keep-all.
    #[arg(long, default_value = "error", value_parser = parse_duplicates)]
    pub duplicates: DuplicatePolicy,
    /// CSV of stimulus attributes (`stimulus,<attr>,…`) to regress the scale values on.
    #[arg(long)]
    pub stimulus_attributes: Option<PathBuf>,
    /// Attributes to regress on (comma-separated); default: every attribute column.
    #[arg(long, value_delimiter = ',')]
    pub predictors: Vec<String>,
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
    attributes: FeatureTable,
}

fn load_experiment(dir: &std::path::Path) -> anyhow::Result<FromExperiment> {
    let experiment = lacelab_session::Experiment::load_dir(dir)
        .with_context(|| format!("reading experiment {}", dir.display()))?;
    let method: Method = experiment.method().name().parse()?;
    let stimuli: Vec<String> = experiment.stimuli().iter().map(|s| s.id.clone()).collect();
    let mut bend = Vec::new();
    let mut shear = Vec::new();
    for i in 0..stimuli.len() {
        let (b, g) = experiment.stimulus_kes(i);
        bend.push(b);
        shear.push(g);
    }
    // Stimuli whose bend/shear come from the optic→motion model have no value here: leave the
    // column out rather than invent one.
    let mut names = Vec::new();
    let mut columns = Vec::new();
    for (name, column) in [("bend_gf_cm2_per_cm", bend), ("shear_gf_per_cm_deg", shear)] {
        if let Some(values) = column.into_iter().collect::<Option<Vec<f64>>>() {
            names.push(name.to_owned());
            columns.push(values);
        }
    }
    Ok(FromExperiment {
        method,
        scale: Scale {
            half_width: experiment.scale().max(),
        },
        attributes: FeatureTable {
            source: dir.display().to_string(),
            ids: stimuli.clone(),
            names,
            columns,
        },
        stimuli,
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let experiment = args
        .experiment
        .as_deref()
        .map(load_experiment)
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
    let attributes = match &args.stimulus_attributes {
        Some(path) => Some(read_feature_table(path)?),
        None => experiment
            .map(|e| e.attributes)
            .filter(|t| !t.names.is_empty()),
    };
    if let Some(table) = attributes {
        let predictors = if args.predictors.is_empty() {
            table.names.clone()
        } else {
            args.predictors.clone()
        };
        match fit_impression_models(&analysis, &table, &predictors) {
            Ok((_, regressions)) => analysis.regressions = regressions,
            Err(e) => analysis
                .notes
                .push(format!("no impression regression: {e}")),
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
