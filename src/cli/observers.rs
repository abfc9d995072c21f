//! `lacelab observers` (being built under issue 5).

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`observers` is not built yet (issue 5)")
}
