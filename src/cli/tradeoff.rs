//! `lacelab tradeoff [--quick] [-o DIR]`: speed/accuracy measurements of each stage's quality
//! knob (being built).

use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Fewer, smaller measurements.
    #[arg(long)]
    pub quick: bool,
    /// Folder for the report.
    #[arg(short = 'o', long = "out", default_value = "tradeoff-out")]
    pub out: PathBuf,
}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`tradeoff` is being built")
}
