//! `lacelab observers simulate`: simulated observers with known latent impressions write the
//! responses CSV a real session writes (same schedules), and the truth beside it as JSON.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;
use lacelab_session::{ObserverConfig, simulate_observers, write_responses_csv};

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Simulate observers on an experiment and write their responses CSV and the truth JSON.
    Simulate(SimulateArgs),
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
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Simulate(args) => simulate(args),
    }
}

fn simulate(args: SimulateArgs) -> anyhow::Result<()> {
    let experiment = super::session::load_experiment(args.experiment.as_deref())?;
    let sim = simulate_observers(&experiment, &ObserverConfig::new(args.n, args.seed))?;
    let truth_path = args
        .truth
        .unwrap_or_else(|| args.output.with_extension("truth.json"));
    if let Some(dir) = args.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let file = std::fs::File::create(&args.output)
        .with_context(|| format!("creating {}", args.output.display()))?;
    let mut out = std::io::BufWriter::new(file);
    write_responses_csv(&sim.rows, &mut out)
        .and_then(|()| out.flush())
        .with_context(|| format!("writing {}", args.output.display()))?;
    let mut json = serde_json::to_string_pretty(&sim.truth)?;
    json.push('\n');
    std::fs::write(&truth_path, json)
        .with_context(|| format!("writing {}", truth_path.display()))?;
    if !sim.truth.design_balanced {
        eprintln!("warning: {}", sim.truth.design_note);
    }
    eprintln!(
        "{} observers, {} judgements ({}, {}) → {}; truth → {}",
        args.n,
        sim.rows.len(),
        experiment.id(),
        experiment.method(),
        args.output.display(),
        truth_path.display()
    );
    Ok(())
}
