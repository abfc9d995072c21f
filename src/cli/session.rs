//! `lacelab session`: run a rating session. Without `--answers` it opens the rating window
//! (crates/app); headless with `--answers FILE` (line k holds trial k's ratings, one per word
//! pair in the experiment file's order). Logging, resume and repair are the session crate's
//! `ResponseLog` either way.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_session::{Experiment, ParticipantId, ParticipantInfo, ResponseLog, Schedule, bundled};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Experiment folder (experiment.toml + fabrics/); default: the bundled lace-curtain one.
    pub experiment: Option<PathBuf>,
    /// Anonymous participant id, e.g. P07 (letters, digits, - and _; methods other than Ura
    /// use its trailing number to deal out pairs and counterbalance sides). Needed with
    /// --answers; the window asks for it (and pre-fills it from here).
    #[arg(long)]
    pub participant: Option<String>,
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
    /// Baked stimulus set the window shows (default: baked/ in the experiment folder). Baked
    /// first (with a progress bar) when missing or out of date.
    #[arg(long, value_name = "DIR")]
    pub stimuli: Option<PathBuf>,
    /// Bake missing stimuli at the quick settings (small frames, draft cloth) instead of the
    /// standard ones.
    #[arg(long)]
    pub quick_bake: bool,
    /// Show the practice pair looping and record nothing (to check the stimuli and the
    /// display before a session).
    #[arg(long)]
    pub preview: bool,
    /// Save a PNG screenshot of the window here once the animations have played a while, then
    /// close (with --preview: for documentation and display checks).
    #[arg(long, value_name = "PNG")]
    pub screenshot: Option<PathBuf>,
    /// Write frame-time statistics (JSON: mean, median, p95, max ms; peak memory) here when
    /// the window closes.
    #[arg(long, value_name = "JSON")]
    pub frame_stats: Option<PathBuf>,
    /// Start full screen (F11 toggles).
    #[arg(long)]
    pub fullscreen: bool,
    /// Close the window by itself after this many seconds (with --preview and --frame-stats:
    /// a display measurement).
    #[arg(long, value_name = "SECONDS")]
    pub close_after: Option<f64>,
}

/// The window: the experiment folder (the bundled experiment is written to
/// `DATA/lace-curtain/` so that its scenes can be baked), errors shown in the window.
fn run_window(args: Args) -> anyhow::Result<()> {
    if cfg!(target_os = "linux")
        && std::env::var_os("DISPLAY").is_none()
        && std::env::var_os("WAYLAND_DISPLAY").is_none()
    {
        anyhow::bail!(
            "no display to open the rating window on (DISPLAY and WAYLAND_DISPLAY are unset): \
             run it on the lab machine's desktop or under xvfb-run, or headless with \
             --answers FILE"
        );
    }
    let (experiment_dir, experiment) = match &args.experiment {
        Some(dir) => (
            dir.clone(),
            Experiment::load_dir(dir).map_err(|e| format!("{e:#}")),
        ),
        None => {
            let dir = args.data.join("lace-curtain");
            let loaded = bundled::write_to(&dir)
                .map_err(|e| format!("writing the bundled experiment to {}: {e}", dir.display()))
                .and_then(|()| Experiment::load_dir(&dir).map_err(|e| format!("{e:#}")));
            (dir, loaded)
        }
    };
    let stimuli_dir = args
        .stimuli
        .clone()
        .unwrap_or_else(|| experiment_dir.join("baked"));
    let config = lacelab_app::AppConfig {
        experiment,
        experiment_dir,
        stimuli_dir,
        bake: if args.quick_bake {
            lacelab_app::BakeQuality::Quick
        } else {
            lacelab_app::BakeQuality::Standard
        },
        data_dir: args.data,
        participant: args.participant,
        preview: args.preview,
        screenshot: args.screenshot,
        frame_stats: args.frame_stats,
        close_after_s: args.close_after,
        fullscreen: args.fullscreen,
    };
    lacelab_app::run(config)
}

/// The experiment in `dir`, or the bundled default.
pub fn load_experiment(dir: Option<&Path>) -> anyhow::Result<Experiment> {
    match dir {
        Some(dir) => Experiment::load_dir(dir)
            .with_context(|| format!("loading the experiment in {}", dir.display())),
        None => Ok(bundled::lace_curtain()),
    }
}

/// Prints what the rating window would report about the experiment's `[text] font` (a file
/// egui cannot read, characters no font has), so that headless runs and bakes show it before
/// a participant's window does. Warnings only: no text is drawn here.
pub fn warn_about_font(experiment: &Experiment, dir: &Path) {
    match lacelab_session::font::check_experiment_font(experiment, dir) {
        Err(e) => eprintln!("warning: {e}; the rating window will show this and use egui's fonts"),
        Ok(font) => {
            if let Some(warning) = font.and_then(|f| f.missing_warning()) {
                eprintln!("warning: {warning}");
            }
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let Some(answers_path) = args.answers.as_deref() else {
        return run_window(args);
    };
    let experiment = load_experiment(args.experiment.as_deref())?;
    if let Some(dir) = args.experiment.as_deref() {
        warn_about_font(&experiment, dir);
    }
    let participant_arg = args
        .participant
        .as_deref()
        .context("--answers needs --participant ID (the window asks for it instead)")?;
    let participant = ParticipantId::new(participant_arg)?;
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
