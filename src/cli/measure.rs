//! `lacelab measure synth`: a synthetic OGM-3-like goniophotometer measurement (2400 samples,
//! seeded noise) written as goniometric CSV, so the fit can be exercised without an instrument.

use std::path::PathBuf;

use anyhow::bail;
use lacelab_pipeline::measure;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Synthetic goniophotometer data from a woven BTDF model (8 incidences × 15 × 20 outgoing
    /// directions = 2400 samples, multiplicative Gaussian noise).
    Synth(SynthArgs),
}

/// Built-in truths for `--truth`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Truth {
    /// The paper's eq. (3) with lace-like yarn parameters.
    Lace,
    /// A fabric shade: gap light lost toward grazing incidence, slant-path attenuation.
    Shade,
}

#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    /// Model to measure: a fabric JSON (its `model` or `btdf` entry) or a bare WovenModel /
    /// WovenBtdfParams object. Overrides --truth.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Built-in truth when no --model is given.
    #[arg(long, value_enum, default_value_t = Truth::Lace)]
    pub truth: Truth,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Relative noise σ: each value is multiplied by (1 + σ·N(0,1)).
    #[arg(long, default_value_t = 0.02)]
    pub noise: f64,
    /// Output goniometric CSV.
    #[arg(short, long)]
    pub output: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        Command::Synth(a) => synth(a),
    }
}

fn synth(args: SynthArgs) -> anyhow::Result<()> {
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise must be a finite number ≥ 0 (got {})", args.noise);
    }
    let options = measure::MeasureOptions {
        model: args.model,
        truth: match args.truth {
            Truth::Lace => measure::BuiltinTruth::Lace,
            Truth::Shade => measure::BuiltinTruth::Shade,
        },
        seed: args.seed,
        noise: args.noise,
        output: args.output,
    };
    let outcome = measure::synth(&options)?;
    print_outcome(&options, &outcome);
    Ok(())
}

/// The line `lacelab measure synth` prints (the demo prints it too).
pub fn print_outcome(options: &measure::MeasureOptions, outcome: &measure::MeasureOutcome) {
    println!(
        "wrote {} samples to {} (relative noise {}, seed {})",
        outcome.n_samples,
        options.output.display(),
        options.noise,
        options.seed
    );
}
