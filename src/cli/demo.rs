//! `lacelab demo`: the bundled experiment end to end, headless.

use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder for everything the demo writes.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Smaller, faster settings (for tests and a first look).
    #[arg(long)]
    pub quick: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)?;
    anyhow::bail!("the demo pipeline is being assembled")
}
