//! `lacelab analyze`: Scheffé analysis of a responses CSV (lacelab-pipeline's `analyze`).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_analysis::{DuplicatePolicy, Method, ModelChoice};
use lacelab_pipeline::analyze;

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
    /// Leave out the trials whose presentation the participants' metadata (`<id>.json` beside
    /// the CSV) flags for dropped frames.
    #[arg(long)]
    pub drop_flagged: bool,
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

/// Prints the model choice: aliasing and VIF once, then one line per word pair.
pub fn print_model_choice(choices: &[ModelChoice]) {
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

/// Trials flagged for dropped frames: (participant, 1-based trial) from every participant
/// metadata file (`*.json` that reads as one) in `dir`.
fn flagged_in(dir: &Path) -> BTreeSet<(String, usize)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return BTreeSet::new();
    };
    let mut flagged = BTreeSet::new();
    for path in entries.flatten().map(|e| e.path()) {
        if path.extension().is_none_or(|e| e != "json") {
            continue;
        }
        let Some(meta) = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str::<lacelab_session::SessionMetadata>(&t).ok())
        else {
            continue;
        };
        for trial in lacelab_session::flagged_trials(&meta) {
            flagged.insert((meta.participant.clone(), trial));
        }
    }
    flagged
}

/// Counts the flagged trials the CSV holds and, with `drop`, writes the CSV without them to a
/// temporary file (returned; the caller removes it). Participant and trial are the first two
/// columns.
fn flagged_trials(csv: &Path, drop: bool) -> anyhow::Result<Option<PathBuf>> {
    let dir = csv
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let flagged = flagged_in(dir);
    let text =
        std::fs::read_to_string(csv).with_context(|| format!("reading {}", csv.display()))?;
    let key = |line: &str| {
        let mut cells = line.split(',').map(|c| c.trim().trim_matches('"'));
        let participant = cells.next()?.to_owned();
        let trial = cells.next()?.parse::<usize>().ok()?;
        Some((participant, trial))
    };
    let mut kept = String::with_capacity(text.len());
    let mut hit = BTreeSet::new();
    for (k, line) in text.lines().enumerate() {
        match key(line).filter(|t| k > 0 && flagged.contains(t)) {
            Some(t) => {
                hit.insert(t);
            }
            None => {
                kept.push_str(line);
                kept.push('\n');
            }
        }
    }
    println!(
        "presentation: {} trial(s) flagged for dropped frames in the metadata beside {}{}",
        hit.len(),
        csv.display(),
        if drop && !hit.is_empty() {
            " (left out)"
        } else {
            ""
        }
    );
    if !drop || hit.is_empty() {
        return Ok(None);
    }
    let path = std::env::temp_dir().join(format!(
        "lacelab-analyze-{}-unflagged.csv",
        std::process::id()
    ));
    std::fs::write(&path, kept).with_context(|| format!("writing {}", path.display()))?;
    Ok(Some(path))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let filtered = flagged_trials(&args.responses, args.drop_flagged)?;
    let options = analyze::AnalyzeOptions {
        responses: filtered.clone().unwrap_or(args.responses),
        method: args.method,
        experiment: args.experiment,
        model: args.model,
        scale: args.scale,
        duplicates: args.duplicates,
        stimulus_attributes: args.stimulus_attributes,
        predictors: args.predictors,
        max_predictors: args.max_predictors,
        bootstrap: args.bootstrap,
        seed: args.seed,
        json: args.json,
        out: args.out,
    };
    let outcome = analyze::analyze(&options);
    if let Some(path) = filtered {
        let _ = std::fs::remove_file(path);
    }
    print_outcome(&options, &outcome?);
    Ok(())
}

/// What `lacelab analyze` prints (the demo prints it too).
pub fn print_outcome(options: &analyze::AnalyzeOptions, outcome: &analyze::AnalyzeOutcome) {
    let analysis = &outcome.analysis;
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
    if let Some(path) = &options.json {
        println!("wrote {}", path.display());
    }
    if let (Some(dir), Some(n)) = (&options.out, outcome.n_output_files) {
        println!("wrote {n} files into {}", dir.display());
    }
}
