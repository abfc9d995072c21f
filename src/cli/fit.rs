//! `lacelab fit` (being built under issue 2).

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`fit` is not built yet (issue 2)")
}
