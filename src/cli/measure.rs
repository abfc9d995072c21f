//! `lacelab measure synth`: a synthetic OGM-3-like goniophotometer measurement (2400 samples,
//! seeded noise) written as goniometric CSV, so the fit can be exercised without an instrument.

use std::path::PathBuf;

use anyhow::{Context, bail};
use lacelab_btdf::{
    SynthOptions, lace_like_truth, shade_like_truth, synth_measurement, write_gonio_csv,
};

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
    let model = match &args.model {
        Some(path) => super::lut::read_model(path)?,
        None => match args.truth {
            Truth::Lace => lace_like_truth(),
            Truth::Shade => shade_like_truth(),
        },
    };
    model
        .params
        .validate()
        .context("the model's parameters are out of range")?;
    let options = SynthOptions {
        relative_noise: args.noise,
        seed: args.seed,
        ..SynthOptions::default()
    };
    let samples = synth_measurement(&model, &options);
    write_gonio_csv(&args.output, &samples)?;
    println!(
        "wrote {} samples to {} (relative noise {}, seed {})",
        samples.len(),
        args.output.display(),
        args.noise,
        args.seed
    );
    Ok(())
}
