//! `lacelab analyze`: Scheffé analysis of a responses CSV (lacelab-pipeline's `analyze`).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_analysis::{
    DuplicatePolicy, Link, Method, ModelChoice, Participants, Quadrature, Scaling, ScalingOptions,
    Thresholds,
};
use lacelab_pipeline::analyze;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Responses CSV (`participant,trial,first,second,word_pair,rating`, header required).
    #[arg(required_unless_present = "db")]
    pub responses: Option<PathBuf>,
    /// Read every participant's responses from an online session store (`lacelab serve
    /// --db URL`) instead of a CSV; needs --experiment.
    #[arg(
        long,
        value_name = "URL",
        requires = "experiment",
        conflicts_with = "responses"
    )]
    pub db: Option<String>,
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
    /// Scalings: scheffe, ordinal (cumulative link model of the ratings), thurstone (Case V),
    /// bradley-terry, comma-separated, or all; with two or more, their rank agreement (Kendall
    /// τ) per word pair and the pairs they order oppositely beyond their uncertainty.
    #[arg(long, value_delimiter = ',', default_value = "scheffe", value_parser = parse_scaling_list)]
    pub scaling: Vec<Vec<Scaling>>,
    /// Link of the ordinal model: probit or logit.
    #[arg(long, default_value = "probit", value_parser = parse_from_str::<Link>)]
    pub link: Link,
    /// Participant effect of the ordinal models: none, location (a random participant effect,
    /// `(1 | participant)`) or scale-values (each participant's own scale values, random around
    /// the group's, with the location effect unless the thresholds are per participant).
    #[arg(long, default_value = "none", value_parser = parse_from_str::<Participants>)]
    pub participants: Participants,
    /// Thresholds of the ordinal models: common, or participant (each participant's own
    /// category boundaries, for uneven use of the scale).
    #[arg(long, default_value = "common", value_parser = parse_from_str::<Thresholds>)]
    pub thresholds: Thresholds,
    /// Profile-likelihood intervals of the ordinal contrasts also under the participant effect
    /// (several refits of the random-effect model per interval end; the fixed-effect models
    /// always get them).
    #[arg(long)]
    pub profile_random: bool,
    /// Approximation of the random-effect integral: laplace or agq:N (adaptive Gauss–Hermite
    /// with N nodes).
    #[arg(long, default_value = "laplace", value_parser = parse_from_str::<Quadrature>)]
    pub quadrature: Quadrature,
    /// Regress the impression models on this scaling's values (default scheffe).
    #[arg(long, value_parser = parse_from_str::<Scaling>)]
    pub regress_on: Option<Scaling>,
}

fn parse_from_str<T>(s: &str) -> Result<T, String>
where
    T: std::str::FromStr<Err = lacelab_analysis::AnalysisError>,
{
    s.parse()
        .map_err(|e: lacelab_analysis::AnalysisError| e.to_string())
}

fn parse_scaling_list(s: &str) -> Result<Vec<Scaling>, String> {
    if s == "all" {
        return Ok(Scaling::ALL.to_vec());
    }
    parse_from_str::<Scaling>(s).map(|k| vec![k])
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
        "presentation: {} trial(s) flagged for dropped frames in the participants' metadata{}",
        hit.len(),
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
    let scratch;
    let responses = match (&args.db, &args.experiment, args.responses) {
        (Some(url), Some(experiment), _) => {
            scratch = super::export::Scratch::new()?;
            super::export::combined_csv(experiment, url, &scratch.0)?
        }
        (_, _, Some(csv)) => csv,
        _ => anyhow::bail!("give a responses CSV, or --db URL with --experiment DIR"),
    };
    let filtered = flagged_trials(&responses, args.drop_flagged)?;
    let options = analyze::AnalyzeOptions {
        responses: filtered.clone().unwrap_or(responses),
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
        scaling: analyze::ScalingRequest {
            scalings: {
                let mut list: Vec<Scaling> = Vec::new();
                for k in args.scaling.into_iter().flatten() {
                    if !list.contains(&k) {
                        list.push(k);
                    }
                }
                list
            },
            options: ScalingOptions {
                link: args.link,
                participants: args.participants,
                thresholds: args.thresholds,
                quadrature: args.quadrature,
                profile_random: args.profile_random,
                ..ScalingOptions::default()
            },
            regress_on: args.regress_on,
        },
    };
    let outcome = analyze::analyze(&options);
    if let Some(path) = filtered {
        let _ = std::fs::remove_file(path);
    }
    print_outcome(&options, &outcome?);
    Ok(())
}

/// The ordinal scalings, one line per word pair, and their agreement with the others.
fn print_scalings(analysis: &lacelab_analysis::Analysis) {
    for fit in &analysis.scalings {
        let mut rows: Vec<&lacelab_analysis::StimulusScale> =
            fit.stimuli.iter().filter(|s| s.value.is_some()).collect();
        rows.sort_by(|a, b| b.value.unwrap_or(0.0).total_cmp(&a.value.unwrap_or(0.0)));
        let shown: Vec<String> = rows
            .iter()
            .map(|s| {
                let se = s.se.map_or("null".to_owned(), |v| format!("{v:.3}"));
                format!("{}={:+.3}±{se}", s.stimulus, s.value.unwrap_or(0.0))
            })
            .collect();
        let effect = fit
            .participants
            .as_ref()
            .map_or(String::new(), |p| format!(" {}", p.summary()));
        println!(
            "{} ({}) {}: {}  logLik={:.3} AIC={:.2}{effect}",
            fit.scaling,
            fit.link,
            fit.word_pair,
            shown.join(" "),
            fit.log_likelihood,
            fit.aic
        );
        for note in &fit.notes {
            println!("  note: {note}");
        }
    }
    for c in &analysis.scaling_comparisons {
        let tau = c
            .kendall_tau
            .map_or("undefined".to_owned(), |t| format!("{t:.3}"));
        println!(
            "{}: Kendall τ({}, {}) = {tau} over {} stimuli",
            c.word_pair, c.a, c.b, c.n_stimuli
        );
        for [high, low] in &c.disagreements {
            println!(
                "warning: {}: {} puts {high} above {low}, {} below, both beyond their uncertainty",
                c.word_pair, c.a, c.b
            );
        }
    }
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
    print_scalings(analysis);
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
