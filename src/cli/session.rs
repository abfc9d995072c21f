//! `lacelab session`: run a rating session. Headless with `--answers FILE` (line k holds trial
//! k's ratings, one per word pair in the experiment file's order); the window app is a later
//! issue. Logging, resume and repair are the session crate's `ResponseLog`.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_session::{Experiment, ParticipantId, ParticipantInfo, ResponseLog, Schedule, bundled};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Experiment folder (experiment.toml + fabrics/); default: the bundled lace-curtain one.
    pub experiment: Option<PathBuf>,
    /// Anonymous participant id, e.g. P07 (letters, digits, - and _; methods other than Ura
    /// use its trailing number to deal out pairs and counterbalance sides).
    #[arg(long)]
    pub participant: String,
    /// Run headless: line k of FILE holds trial k's ratings (integers on the scale, separated
    /// by spaces or commas), one per word pair in the experiment file's order.
    #[arg(long, value_name = "FILE")]
    pub answers: Option<PathBuf>,
    /// Folder for responses (<id>.csv) and metadata (<id>.json).
    #[arg(long, value_name = "DIR", default_value = "data")]
    pub data: PathBuf,
    /// Optional age band to store in the metadata, e.g. 20-29.
    #[arg(long)]
    pub age_band: Option<String>,
    /// Optional gender to store in the metadata.
    #[arg(long)]
    pub gender: Option<String>,
}

/// The experiment in `dir`, or the bundled default.
pub fn load_experiment(dir: Option<&Path>) -> anyhow::Result<Experiment> {
    match dir {
        Some(dir) => Experiment::load_dir(dir)
            .with_context(|| format!("loading the experiment in {}", dir.display())),
        None => Ok(bundled::lace_curtain()),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let Some(answers_path) = args.answers.as_deref() else {
        anyhow::bail!(
            "the rating window is not built yet (a later issue); run headless with \
             --answers FILE (line k = trial k's ratings, one per word pair)"
        );
    };
    let experiment = load_experiment(args.experiment.as_deref())?;
    let participant = ParticipantId::new(&args.participant)?;
    let schedule = Schedule::new(&experiment, &participant)?;
    let answers = read_answers(answers_path, &experiment, schedule.len())?;

    let info = ParticipantInfo {
        age_band: args.age_band,
        gender: args.gender,
    };
    let (mut log, report) = ResponseLog::open(&args.data, &experiment, &schedule, &info)
        .with_context(|| format!("opening the response log of {participant}"))?;
    if let Some(pid) = report.took_over_lock_from {
        eprintln!("note: took over the lock left by process {pid}, which is no longer running");
    }
    if let Some(repair) = &report.repair {
        eprintln!("note: repaired {}: {repair}", log.paths().csv.display());
    }
    if report.existed {
        eprintln!(
            "resuming {participant} at trial {} of {} (sitting {})",
            report.resumed_at + 1,
            report.n_trials,
            report.session
        );
    }

    let n_trials = schedule.len();
    while let Some(index) = log.next_trial() {
        let Some(ratings) = answers.get(index) else {
            break;
        };
        log.append(ratings, None)
            .with_context(|| format!("recording trial {}", index + 1))?;
        // Printed only after the trial is fsynced: a line here is an acknowledgement.
        println!("saved trial {}/{n_trials}", index + 1);
    }
    let done = log.next_trial().unwrap_or(n_trials);
    let csv = log.paths().csv.clone();
    log.finish()?;
    if done < n_trials {
        eprintln!(
            "{participant}: {done} of {n_trials} trials answered ({} has no more lines); run \
             again with more answers to resume at trial {}",
            answers_path.display(),
            done + 1
        );
    } else {
        eprintln!(
            "{participant}: all {n_trials} trials answered; responses in {}",
            csv.display()
        );
    }
    Ok(())
}

/// Parse the whole answers file up front, so a bad line is reported before anything is written.
fn read_answers(
    path: &Path,
    experiment: &Experiment,
    n_trials: usize,
) -> anyhow::Result<Vec<Vec<i32>>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the answers file {}", path.display()))?;
    let word_pairs: Vec<&str> = experiment
        .word_pairs()
        .iter()
        .map(|w| w.id.as_str())
        .collect();
    let max = experiment.scale().max();
    let mut answers = Vec::new();
    let lines: Vec<&str> = text.lines().collect();
    // A trailing empty line (or several) at the end of the file is not a trial.
    let n_lines = lines
        .iter()
        .rposition(|l| !l.trim().is_empty())
        .map_or(0, |i| i + 1);
    for (k, line) in lines[..n_lines].iter().enumerate() {
        let at = || format!("{}:{}", path.display(), k + 1);
        if k >= n_trials {
            anyhow::bail!("{}: the schedule has only {n_trials} trials", at());
        }
        let ratings: Vec<i32> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<i32>()
                    .ok()
                    .filter(|r| r.abs() <= max)
                    .with_context(|| format!("{}: `{s}` is not a rating in −{max}..{max}", at()))
            })
            .collect::<anyhow::Result<_>>()?;
        if ratings.len() != word_pairs.len() {
            anyhow::bail!(
                "{}: {} ratings, but trial {} needs {} (one per word pair: {})",
                at(),
                ratings.len(),
                k + 1,
                word_pairs.len(),
                word_pairs.join(", ")
            );
        }
        answers.push(ratings);
    }
    Ok(answers)
}
