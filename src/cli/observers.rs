//! `lacelab observers simulate|power`: simulated observers with known latent impressions write the
//! responses CSV a real session writes (same schedules), and the truth beside it as JSON
//! and the power of each factor's test by simulation (both lacelab-pipeline's `observers`).

use std::path::PathBuf;

use lacelab_pipeline::observers;
use lacelab_session::{Experiment, SpecularReading};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Simulate observers on an experiment and write their responses CSV and the truth JSON.
    Simulate(SimulateArgs),
    /// Power by simulation: how many observers detect each factor of the impression regression
    /// (t-test of its coefficient in the main-effects model, α = 0.05) with power 0.8.
    Power(PowerArgs),
}

#[derive(Debug, clap::Args)]
pub struct PowerArgs {
    /// Experiment folder; default: the bundled lace-curtain experiment.
    pub experiment: Option<PathBuf>,
    /// Numbers of observers to try (comma-separated, ascending).
    #[arg(long, value_delimiter = ',', default_value = "2,4,6,8,10,14,20,30,40")]
    pub observers: Vec<usize>,
    /// Simulated experiments per number of observers.
    #[arg(long, default_value_t = 100)]
    pub replications: usize,
    /// Seed of replication 0 (replication r uses seed + r, the same for every number of
    /// observers, so the curves share their random numbers).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Which reading of the paper sets the sign of specular reflectance in the flexibility and
    /// weight impressions: text or caption.
    #[arg(long, default_value = "text")]
    pub specular_reading: SpecularReading,
    /// Candidate predictors (default: the five features the observers respond to).
    #[arg(long, value_delimiter = ',')]
    pub predictors: Vec<String>,
    /// Significance level of each test.
    #[arg(long, default_value_t = 0.05)]
    pub alpha: f64,
    /// Power wanted.
    #[arg(long, default_value_t = 0.8)]
    pub target: f64,
    /// Write the study as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Experiment folder; default: the bundled lace-curtain experiment.
    pub experiment: Option<PathBuf>,
    /// Number of observers (P001, P002, …).
    #[arg(short = 'n', long = "observers", default_value_t = 10)]
    pub n: usize,
    /// Seed of the observers' draws (the schedules use the experiment's own seed).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Responses CSV to write.
    #[arg(short = 'o', long = "output", value_name = "RESPONSES.csv")]
    pub output: PathBuf,
    /// Truth JSON to write; default: beside the CSV, `<stem>.truth.json`.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// Which reading of the paper sets the sign of specular reflectance in the flexibility and
    /// weight impressions: text (the bundled fabrics follow it) or caption (Fig. 8).
    #[arg(long, default_value = "text")]
    pub specular_reading: SpecularReading,
    /// How the observers use the rating scale: even (thresholds at ±½, ±1½, …), compressed
    /// (never the ends), extreme (only 0 and the ends), shifted (thresholds moved ¾ step, up
    /// for odd observers, down for even ones) or mixed (the four in turn). A two-point forced
    /// choice gives ±1 with any of them.
    #[arg(long, default_value = "even")]
    pub scale_use: lacelab_session::ScaleUse,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Simulate(args) => simulate(args),
        Command::Power(args) => power(args),
    }
}

fn simulate(args: SimulateArgs) -> anyhow::Result<()> {
    let experiment = super::session::load_experiment(args.experiment.as_deref())?;
    let options = simulate_options(args);
    let outcome = observers::simulate(&experiment, &options)?;
    print_simulated(&experiment, &options, &outcome);
    Ok(())
}

/// The library's options for `observers simulate`'s arguments (the experiment is loaded apart).
fn simulate_options(args: SimulateArgs) -> observers::SimulateOptions {
    observers::SimulateOptions {
        n_observers: args.n,
        seed: args.seed,
        output: args.output,
        truth: args.truth,
        specular_reading: args.specular_reading,
        scale_use: args.scale_use,
    }
}

/// What `observers simulate` prints, to stderr (the demo prints it too).
pub fn print_simulated(
    experiment: &Experiment,
    options: &observers::SimulateOptions,
    outcome: &observers::SimulateOutcome,
) {
    if let Some(note) = &outcome.unbalanced_note {
        eprintln!("warning: {note}");
    }
    eprintln!(
        "{} observers, {} judgements ({}, {}) → {}; truth → {}",
        options.n_observers,
        outcome.n_judgements,
        experiment.id(),
        experiment.method(),
        options.output.display(),
        outcome.truth_path.display()
    );
}

fn power(args: PowerArgs) -> anyhow::Result<()> {
    let experiment = super::session::load_experiment(args.experiment.as_deref())?;
    let source = args
        .experiment
        .as_deref()
        .map_or("bundled lace-curtain".to_owned(), |p| {
            p.display().to_string()
        });
    let options = observers::PowerStudyOptions {
        observers: args.observers.clone(),
        n_replications: args.replications,
        seed: args.seed,
        specular_reading: args.specular_reading,
        predictors: args.predictors.clone(),
        alpha: args.alpha,
        target: args.target,
        json: args.json.clone(),
    };
    let outcome = observers::power(&experiment, &source, &options, &mut |p| {
        eprintln!(
            "simulating {} experiments of {} observers",
            p.n_replications, p.n_observers
        );
    })?;
    for note in &outcome.notes {
        println!("note: {note}");
    }
    let study = &outcome.study;
    println!(
        "{}: {} replications per number of observers, {} observers' specular reading; t-test of each coefficient in the regression on {} (α = {}), power wanted {}",
        experiment.id(),
        args.replications,
        args.specular_reading.name(),
        study.aliasing.identifiable.join(", "),
        study.alpha,
        study.target
    );
    for a in &study.aliasing.aliased {
        println!("  aliased: {}", a.relation());
    }
    let grid: Vec<String> = args.observers.iter().map(|n| format!("{n:>5}")).collect();
    println!(
        "{:<20} {:<27} {:>7} {} needed",
        "word pair",
        "predictor",
        "truth β",
        grid.join("")
    );
    for (f, truth) in study.factors.iter().zip(&outcome.truth_betas) {
        let beta = truth.map_or("–".to_owned(), |t| {
            format!("{:+.2}{}", t.beta, if t.group { "*" } else { "" })
        });
        let curve: Vec<String> = f.power.iter().map(|(_, p)| format!("{p:>5.2}")).collect();
        println!(
            "{:<20} {:<27} {:>7} {} {}",
            f.word_pair,
            f.predictor,
            beta,
            curve.join(""),
            f.needed
                .map_or(format!("> {}", args.observers.last().unwrap_or(&0)), |n| n
                    .to_string())
        );
    }
    if !study.aliasing.aliased.is_empty() {
        println!(
            "* the truth's β of the group: this predictor's own plus ± that of each feature aliased with it"
        );
    }
    if let Some(path) = &args.json {
        println!("wrote {}", path.display());
    }
    Ok(())
}
