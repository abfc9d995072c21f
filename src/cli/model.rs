//! `lacelab model` (being built under issue 3).

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`model` is not built yet (issue 3)")
}
